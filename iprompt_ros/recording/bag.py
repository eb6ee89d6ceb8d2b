"""rosbag2 (Jazzy) compatible MCAP bags without ROS: a crash-tolerant writer, readers' helpers, recovery.

Layout (what ``ros2 bag record -s mcap`` writes in Jazzy)
---------------------------------------------------------
A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``
(``rosbag2_bagfile_information`` version 9). In the MCAP: profile ``ros2``; one schema per type, named
``pkg/msg/Type``, encoding ``ros2msg``, data the full definition text (:mod:`.definitions`); one channel
per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the YAML list of the publishers'
QoS) and ``topic_type_hash`` (RIHS01); a Message per sample with ``log_time`` = receive time and
``publish_time`` = send time (ns); at close a Metadata record ``rosbag2`` whose ``serialized_metadata``
is the same YAML as ``metadata.yaml`` (without its top-level key).

Crash tolerance
---------------
:class:`BagWriter` decides the chunk boundaries itself (by uncompressed size, and by age with
``flush_period``) and hands each finished chunk, with its message indexes, to the file at once, so a
SIGKILL loses at most the chunk being filled. ``metadata.yaml`` is rewritten every ``metadata_period``
seconds describing exactly what has reached the file so far. :func:`recover` turns a file without
footer (killed recorder, full disk) into a complete bag holding every message of every complete chunk.

Memory
------
The ``mcap`` Writer keeps the message index of the current chunk only (one ``(log_time, offset)`` pair
per message, cleared at each chunk), the schemas, the channels, per-channel message counts and one
ChunkIndex per chunk written (for the summary at the end). Memory therefore grows by one small
ChunkIndex per chunk (a few hundred bytes per chunk, i.e. per ``chunk_size`` bytes of data) and is
otherwise bounded by ``chunk_size``. This module keeps per-topic counters only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import re
import shutil
import stat
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Iterator, Mapping, Sequence

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message, MessageIndex, Metadata,
                          MetadataIndex, Schema, Statistics)
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from iprompt_ros import __version__ as _package_version
from iprompt_ros.bounded_yaml import YamlLimitError, YamlLimits, load_yaml, load_yaml_file
from iprompt_ros.recording import definitions

try:
    from importlib.metadata import version as _dist_version
    _MCAP_VERSION = _dist_version('mcap')
except Exception:  # noqa: BLE001 - only for the library string
    _MCAP_VERSION = 'unknown'

PROFILE = 'ros2'
LIBRARY = f'iprompt_ros {_package_version} (rosbag2 jazzy layout); mcap-python {_MCAP_VERSION}'
METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
ROS_DISTRO = 'jazzy'
DEFAULT_CHUNK_SIZE = 768 * 1024          # libmcap's default, which rosbag2 keeps
INFINITE_NS = 2**63 - 1                  # RMW_DURATION_INFINITE
EMPTY_START_NS = 2**63 - 1               # rosbag2's starting_time of a bag without messages
MAGIC = b'\x89MCAP0\r\n'
SCHEMA_ENCODINGS = ('ros2msg', 'ros2idl')
#: Bounds on a metadata.yaml (rosbag2's of a thousand topics is about 1 MiB).
METADATA_LIMITS = YamlLimits(max_bytes=16 << 20, max_depth=32, max_aliases=1000, max_nodes=2_000_000)
QOS_LIMITS = YamlLimits(max_bytes=1 << 20, max_depth=16, max_aliases=100, max_nodes=100_000)
_TYPE_HASH = re.compile(r'^(RIHS01_[0-9a-f]{64})?$')
_COMPRESSION = {None: CompressionType.NONE, '': CompressionType.NONE, 'none': CompressionType.NONE,
                'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}

# rmw's enum values -> the names rosbag2 writes from metadata version 9 on.
QOS_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown', 4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown', 4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
                   4: 'unknown', 5: 'best_available'},
}
_QOS_TIMES = ('deadline', 'lifespan', 'liveliness_lease_duration')
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
            'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


class BagError(Exception):
    """A bag cannot be written, read or recovered; the message says which file and why, in one line."""


# --------------------------------------------------------------------------------------------- QoS

def qos_time(nanoseconds: int) -> dict[str, int]:
    """``{sec, nsec}`` of a duration in ns, the way rosbag2 writes rmw_time_t (infinite = 2**63 - 1 ns)."""
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_profile(history: str | int = 'unknown', depth: int = 0, reliability: str | int = 'reliable',
                durability: str | int = 'volatile', deadline_ns: int = INFINITE_NS,
                lifespan_ns: int = INFINITE_NS, liveliness: str | int = 'automatic',
                liveliness_lease_duration_ns: int = INFINITE_NS,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One entry of ``offered_qos_profiles`` (metadata version 9: policies by name, times as sec/nsec).

    Policies may be given as rmw enum values (ints) or names (``keep_last``, ``best_effort``, ...).
    """
    profile = {'history': history, 'depth': depth, 'reliability': reliability, 'durability': durability,
               'deadline': qos_time(deadline_ns), 'lifespan': qos_time(lifespan_ns), 'liveliness': liveliness,
               'liveliness_lease_duration': qos_time(liveliness_lease_duration_ns),
               'avoid_ros_namespace_conventions': avoid_ros_namespace_conventions}
    return normalize_qos_profiles([profile])[0]


def normalize_qos_profiles(profiles: str | Sequence[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    """A list of QoS dicts in rosbag2's version-9 form, from a YAML string (as stored in a channel's
    metadata or written by older rosbag2 with ints), a list of dicts, or None / ``''`` (no profiles)."""
    if profiles is None or (isinstance(profiles, str) and not profiles.strip()):
        return []
    if isinstance(profiles, (str, bytes)):
        try:     # from the bag's own channels: within bounds like any file's YAML
            text = profiles.decode('utf-8') if isinstance(profiles, bytes) else profiles
            profiles = load_yaml(text, QOS_LIMITS)
        except (YamlLimitError, UnicodeDecodeError) as exc:
            raise BagError(f'offered_qos_profiles is not YAML within bounds: {exc}') from None
        if profiles is None:
            return []
    if not isinstance(profiles, Sequence) or isinstance(profiles, (str, bytes)):
        raise BagError(f'offered_qos_profiles must be a list of QoS profiles, not {type(profiles).__name__}')
    result = []
    for index, profile in enumerate(profiles):
        if not isinstance(profile, Mapping):
            raise BagError(f'offered_qos_profiles[{index}] is not a mapping')
        missing = [key for key in QOS_KEYS if key not in profile]
        if missing:
            raise BagError(f'offered_qos_profiles[{index}] lacks {", ".join(missing)}')
        entry: dict[str, Any] = {}
        for key in QOS_KEYS:
            value = profile[key]
            if key in QOS_NAMES:
                if isinstance(value, bool) or not isinstance(value, (int, str)):
                    raise BagError(f'offered_qos_profiles[{index}].{key} must be a name or an rmw value')
                value = QOS_NAMES[key].get(value, 'unknown') if isinstance(value, int) else value.lower()
                if value not in QOS_NAMES[key].values():
                    raise BagError(f'offered_qos_profiles[{index}].{key}: unknown policy {value!r}')
            elif key in _QOS_TIMES:
                if not (isinstance(value, Mapping) and isinstance(value.get('sec'), int)
                        and isinstance(value.get('nsec'), int)):
                    raise BagError(f'offered_qos_profiles[{index}].{key} must be {{sec: int, nsec: int}}')
                value = {'sec': value['sec'], 'nsec': value['nsec']}
            elif key == 'depth':
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise BagError(f'offered_qos_profiles[{index}].depth must be an integer >= 0')
            else:
                value = bool(value)
            entry[key] = value
        result.append(entry)
    return result


# ------------------------------------------------------------------------------------- metadata YAML

class _Dumper(yaml.SafeDumper):
    """Block style with indented sequences and ``~`` for null, close to yaml-cpp's output."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:  # noqa: ARG002
        super().increase_indent(flow, False)


_Dumper.add_representer(type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True,
                     width=1_000_000)


@dataclass
class TopicInfo:
    """A topic of a bag, as metadata.yaml lists it."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0

    def to_metadata(self) -> dict[str, Any]:
        return {'topic_metadata': {'name': self.name, 'type': self.type,
                                   'serialization_format': SERIALIZATION_FORMAT,
                                   'offered_qos_profiles': self.offered_qos_profiles,
                                   'type_description_hash': self.type_description_hash},
                'message_count': self.message_count}


@dataclass
class _Span:
    """Count and log-time range of a set of messages."""

    count: int = 0
    start: int = EMPTY_START_NS
    end: int = 0

    def add(self, log_time: int) -> None:
        self.count += 1
        self.start = min(self.start, log_time)
        self.end = max(self.end, log_time)

    def merge(self, other: _Span) -> None:
        self.count += other.count
        self.start = min(self.start, other.start)
        self.end = max(self.end, other.end)

    @property
    def duration(self) -> int:
        return self.end - self.start if self.count else 0


def bag_metadata(file_name: str, topics: Sequence[TopicInfo], span: _Span,
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a one-file bag (metadata version 9)."""
    starting = {'nanoseconds_since_epoch': span.start if span.count else EMPTY_START_NS}
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': span.duration},
        'starting_time': dict(starting),
        'message_count': span.count,
        'topics_with_message_count': [topic.to_metadata() for topic in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': dict(starting),
                   'duration': {'nanoseconds': span.duration}, 'message_count': span.count}],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def write_metadata(directory: str | os.PathLike, information: Mapping[str, Any]) -> Path:
    """Write ``<directory>/metadata.yaml`` atomically (a reader never sees half a file)."""
    path = Path(directory) / METADATA_FILE
    temporary = path.with_name(f'.{METADATA_FILE}.tmp')
    temporary.write_text(dump_yaml({'rosbag2_bagfile_information': dict(information)}), encoding='utf-8')
    os.replace(temporary, path)
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag directory (or of a metadata.yaml path).

    The file is read within bounds (a regular file of at most 16 MiB, nesting, aliases): a damaged or
    hostile metadata.yaml is a BagError in one line, never a hang or a crash.
    """
    path = Path(path)
    if path.is_dir():
        path = path / METADATA_FILE
    try:
        data = load_yaml_file(path, METADATA_LIMITS)
    except YamlLimitError as exc:
        raise BagError(str(exc)) from None
    if not isinstance(data, dict) or not isinstance(data.get('rosbag2_bagfile_information'), dict):
        raise BagError(f'{path}: no rosbag2_bagfile_information mapping')
    return data['rosbag2_bagfile_information']


# ------------------------------------------------------------------------------------------- writer

class BagWriter:
    """Writes a rosbag2-Jazzy-compatible MCAP bag: ``<directory>/<name>_0.mcap`` and ``metadata.yaml``.

    Parameters
    ----------
    directory
        The bag directory; created, and must not exist or be empty.
    name
        Stem of the MCAP file (default: the directory's name, as rosbag2 does).
    chunk_size
        Uncompressed bytes after which a chunk is finished and written to the file.
    compression
        Chunk compression: None (rosbag2's default), ``'zstd'`` or ``'lz4'``.
    flush_period
        Longest time (s) a message stays in an unfinished chunk (0 or None: by size only). Checked on
        every :meth:`write` and :meth:`poll`.
    metadata_period
        How often (s) metadata.yaml is rewritten during recording (0 or None: only at open and close).
    custom_data
        metadata.yaml's ``custom_data`` (str -> str).
    file_name
        Full name of the MCAP file, overriding ``name`` (used by :func:`recover`).
    """

    def __init__(self, directory: str | os.PathLike, name: str | None = None, *,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str | None = None,
                 flush_period: float | None = 5.0, metadata_period: float | None = 5.0,
                 custom_data: Mapping[str, str] | None = None, file_name: str | None = None) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise BagError(f'chunk_size must be a positive integer, not {chunk_size!r}')
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in _COMPRESSION:
            raise BagError(f'compression must be none, zstd or lz4, not {compression!r}')
        for label, value in (('flush_period', flush_period), ('metadata_period', metadata_period)):
            if value is not None and not (isinstance(value, (int, float)) and value >= 0):
                raise BagError(f'{label} must be a number of seconds >= 0, not {value!r}')
        if custom_data is not None and not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in custom_data.items()):
            raise BagError('custom_data must map strings to strings')
        self.directory = Path(directory)
        if self.directory.exists() and (not self.directory.is_dir() or any(self.directory.iterdir())):
            raise BagError(f'{self.directory}: exists already (a bag is written into a new directory)')
        name = name or self.directory.resolve().name
        self.file_name = file_name or f'{name}_0.mcap'
        if '/' in self.file_name or self.file_name in ('', '.', '..'):
            raise BagError(f'bad bag file name {self.file_name!r}')
        self.path = self.directory / self.file_name
        self.chunk_size = chunk_size
        self.flush_period = flush_period or 0.0
        self.metadata_period = metadata_period or 0.0
        self.custom_data = dict(custom_data) if custom_data else None

        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._file: BinaryIO = open(self.path, 'xb')
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
        try:
            # chunk_size is ours to enforce: the mcap Writer must never finish a chunk on its own, or it
            # would sit in a buffer we do not know about. The data section's CRC covers what the chunks'
            # CRCs do not (message indexes, metadata, chunk headers): a flipped bit there is found too.
            self._writer = Writer(self._file, chunk_size=2**62, compression=_COMPRESSION[key],
                                  index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                                  use_chunking=True, use_statistics=True, use_summary_offsets=True,
                                  enable_crcs=True, enable_data_crcs=True)
        except McapError as exc:
            self._file.close()
            self.path.unlink(missing_ok=True)
            raise BagError(f'compression {compression!r} is not available: {exc}') from None
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._file.flush()

        self._schemas: dict[str, int] = {}             # type -> schema id
        self._channels: dict[str, int] = {}            # topic -> channel id
        self._topics: dict[str, TopicInfo] = {}        # counts of messages on disk
        self._pending: dict[str, int] = {}             # counts in the unfinished chunk
        self._pending_span = _Span()
        self._span = _Span()
        self._on_disk: set[str] = set()                # topics whose channel record is in the file
        self._chunk_bytes = 0
        self._chunk_started = 0.0
        self._metadata_written = time.monotonic()
        self._closed = False
        self._write_metadata()

    # -- public API -------------------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics added so far, with the counts of their messages already in the file."""
        return {name: dataclasses.replace(info) for name, info in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far (in the file or in the unfinished chunk)."""
        return self._span.count + self._pending_span.count

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(self, name: str, type: str, offered_qos_profiles: str | Sequence[Mapping[str, Any]] | None = (),
                  type_hash: str | None = None, definition: tuple[str, str] | None = None) -> None:
        """Register a topic (an MCAP channel, and its type's schema the first time the type is seen).

        Parameters
        ----------
        name
            Topic name, fully qualified (``/fruits/ripe``).
        type
            ``pkg/msg/Type``.
        offered_qos_profiles
            The publishers' QoS: a list of dicts (see :func:`qos_profile`) or the YAML of one.
        type_hash
            RIHS01 hash; None: from the installed type description (``''`` if there is none).
        definition
            ``(schema encoding, full text)``; None: looked up with :mod:`.definitions`.
        """
        self._check_open()
        if not isinstance(name, str) or not name:
            raise BagError(f'topic name must be a non-empty string, not {name!r}')
        if not isinstance(type, str) or not type:
            raise BagError(f'topic {name}: the type must be a non-empty string like pkg/msg/Type, not {type!r}')
        try:
            type = definitions.normalize_type_name(type)
        except definitions.DefinitionNotFoundError:
            pass                      # a recovered bag may name its types otherwise; keep them as they are
        if name in self._topics:
            if self._topics[name].type != type:
                raise BagError(f'topic {name} was added as {self._topics[name].type}, not {type}')
            return
        profiles = normalize_qos_profiles(offered_qos_profiles)
        if definition is None:
            try:
                found = definitions.message_definition(type)
            except definitions.DefinitionNotFoundError as exc:
                raise BagError(f'topic {name}: {exc}') from None
            type = found.type_name
            definition = (found.encoding, found.text)
            if type_hash is None:
                type_hash = found.type_hash
        elif type_hash is None:
            try:
                type_hash = definitions.type_hash(type)
            except definitions.DefinitionNotFoundError:
                type_hash = ''
        if not isinstance(type_hash, str) or not _TYPE_HASH.match(type_hash):
            raise BagError(f'topic {name}: type hash {type_hash!r} is not RIHS01_<64 hex digits>')
        encoding, text = definition
        if type not in self._schemas:
            data = text.encode('utf-8')
            self._schemas[type] = self._writer.register_schema(type, encoding, data)
            self._chunk_bytes += 9 + 2 + 12 + len(type) + len(encoding) + len(data)
        metadata = {'offered_qos_profiles': dump_yaml(profiles).strip(), 'topic_type_hash': type_hash}
        self._channels[name] = self._writer.register_channel(name, SERIALIZATION_FORMAT, self._schemas[type],
                                                             metadata)
        self._chunk_bytes += 9 + 2 + 2 + 12 + len(name) + len(SERIALIZATION_FORMAT) + sum(
            8 + len(k) + len(v) for k, v in metadata.items())
        self._topics[name] = TopicInfo(name, type, profiles, type_hash)
        self._pending[name] = 0

    def write(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Add one serialized message (the exact CDR bytes, encapsulation header included).

        ``log_time_ns`` is the receive time; ``publish_time_ns`` the send time (default: log time).
        """
        self._check_open()
        channel = self._channels.get(topic)
        if channel is None:
            raise BagError(f'topic {topic!r} has not been added to the bag')
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 4:
            raise BagError(f'topic {topic}: a message must be CDR bytes with a 4-byte header')
        for label, value in (('log_time_ns', log_time_ns), ('publish_time_ns', publish_time_ns)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or not 0 <= value < 2**64):
                raise BagError(f'topic {topic}: {label} must be an integer of ns in [0, 2**64)')
        if isinstance(sequence, bool) or not isinstance(sequence, int) or not 0 <= sequence < 2**32:
            raise BagError(f'topic {topic}: sequence must be an integer in [0, 2**32)')
        if not self._pending_span.count:
            self._chunk_started = time.monotonic()
        self._writer.add_message(channel, log_time_ns, bytes(data),
                                 log_time_ns if publish_time_ns is None else publish_time_ns, sequence)
        self._pending[topic] += 1
        self._pending_span.add(log_time_ns)
        self._chunk_bytes += 31 + len(data)
        if self._chunk_bytes >= self.chunk_size:
            self.flush()
        else:
            self.poll()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add an MCAP Metadata record (the ``rosbag2`` one is written by :meth:`close`)."""
        self._check_open()
        self.flush()
        with self._io('write'):
            self._writer.add_metadata(name, dict(data))
            self._file.flush()

    def flush(self) -> None:
        """Finish the chunk being filled and hand it, with its indexes, to the file."""
        self._check_open()
        with self._io('write'):
            self._writer.flush()       # finishes the chunk (if it holds a message) and flushes the stream
        if self._pending_span.count:
            self._on_disk.update(self._topics)
            for topic, count in self._pending.items():
                self._topics[topic].message_count += count
                self._pending[topic] = 0
            self._span.merge(self._pending_span)
            self._pending_span = _Span()
            self._chunk_bytes = 0

    def poll(self) -> None:
        """Finish a chunk older than ``flush_period``; rewrite metadata.yaml if ``metadata_period`` is up."""
        self._check_open()
        now = time.monotonic()
        if self.flush_period and self._pending_span.count and now - self._chunk_started >= self.flush_period:
            self.flush()
        if self.metadata_period and now - self._metadata_written >= self.metadata_period:
            self._write_metadata()

    def close(self) -> Path:
        """Finish the file (last chunk, ``rosbag2`` metadata record, summary, footer) and write
        metadata.yaml; returns the bag directory. Closing twice does nothing."""
        if self._closed:
            return self.directory
        try:
            self.flush()
            self._on_disk.update(self._topics)
            information = self._information()
            with self._io('finish'):
                self._writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(information)})
                self._writer.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
        finally:
            self._closed = True
            with contextlib.suppress(OSError):
                self._file.close()
        with self._io('write metadata.yaml of'):
            write_metadata(self.directory, information)
        return self.directory

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _io(self, action: str) -> Iterator[None]:
        """OSError (a full disk, a removed directory) as BagError naming the file."""
        try:
            yield
        except OSError as exc:
            raise BagError(f'{self.path}: cannot {action} the bag: {exc.strerror or exc}') from None

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: the bag is closed')

    def _information(self) -> dict[str, Any]:
        topics = [info for name, info in self._topics.items() if name in self._on_disk]
        return bag_metadata(self.file_name, topics, self._span, self.custom_data)

    def _write_metadata(self) -> None:
        with self._io('write metadata.yaml of'):
            write_metadata(self.directory, self._information())
        self._metadata_written = time.monotonic()


# ---------------------------------------------------------------------------------------- reading

#: Largest record read into memory (bytes): a damaged length beyond it breaks the framing instead of being
#: allocated. A chunk holds chunk_size bytes plus one message (camera images are a few MB).
MAX_RECORD_BYTES = 1 << 30
_FOOTER_RECORD = 1 + 8 + 20          # opcode, length, summary_start, summary_offset_start, summary_crc


def _listed_files(information: Mapping[str, Any]) -> list[str] | None:
    """metadata.yaml's relative_file_paths as names, None when it is not a list of strings."""
    listed = information.get('relative_file_paths')
    if not isinstance(listed, list) or not all(isinstance(p, str) and p for p in listed):
        return None
    return [Path(p).name for p in listed]


def resolve_bag(path: str | os.PathLike) -> tuple[Path, Path]:
    """(bag directory, MCAP file) of a bag directory or of an MCAP file; BagError if there is neither.

    A directory's file is the one its metadata.yaml lists; when metadata.yaml is unreadable or lists no
    file that is there, the directory's only ``.mcap`` (its damage is reported by :func:`bag_info`).
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_dir():
        files: list[Path] = []
        if (path / METADATA_FILE).exists():
            try:
                files = [path / name for name in _listed_files(read_metadata(path)) or []]
            except BagError:
                files = []
            files = [f for f in files if f.is_file()]
        if not files:
            files = sorted(p for p in path.glob('*.mcap') if p.is_file())
        if not files:
            raise BagError(f'{path}: no .mcap file in this directory')
        if len(files) > 1:
            raise BagError(f'{path}: a split bag of {len(files)} files; pass the .mcap file to work on')
        return path, files[0]
    return path.parent, path


@dataclass
class Damage:
    """A part of an MCAP file that cannot be read, and what it held as far as the file tells.

    Attributes
    ----------
    offset, length : int
        Where it lies (bytes from the file's start) and how long it is.
    what : str
        What is wrong with it.
    messages : int or None
        Messages it held (a chunk's message indexes, or the chunk indexes of the summary), None: unknown.
    topics : dict
        Of those, per topic (``#<channel id>`` for a channel the file no longer names).
    start_ns, end_ns : int or None
        Log-time range of its messages (a chunk's header), None: unknown.
    lost : bool
        Whether messages are lost with it (False: damage to indexes, which the messages do not need).
    """

    offset: int
    length: int
    what: str
    messages: int | None = None
    topics: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    lost: bool = True

    def count(self, topic: str, messages: int) -> None:
        self.messages = (self.messages or 0) + messages
        self.topics[topic] = self.topics.get(topic, 0) + messages

    def describe(self) -> str:
        held = ''
        if self.messages is not None:
            held = f'; held {self.messages} message(s)'
            if self.topics:
                held += ' (' + ', '.join(f'{topic} {n}' for topic, n in self.topics.items()) + ')'
        elif self.lost:
            held = '; what it held is unknown'
        when = ''
        if self.start_ns is not None and self.end_ns is not None and self.messages != 0:
            when = f', log times {self.start_ns} to {self.end_ns} ns'
        return f'{self.what} at byte {self.offset} ({self.length} bytes{held}{when})'


@dataclass
class _Scan:
    """What a sequential read of an MCAP file found (filled in while :func:`_records` runs)."""

    path: Path
    size: int = 0
    header: Header | None = None
    complete: bool = False           # ends with footer and magic: its writer finished it
    end: int = 0                     # bytes of records read in order (where a truncated file is cut)
    chunks: int = 0                  # chunks read intact
    orphans: int = 0                 # messages whose channel record is missing
    compression: str | None = None   # of the first chunk
    damage: list[Damage] = field(default_factory=list)
    counted: dict[int, int] = field(default_factory=dict)        # messages read, per channel id
    expected: dict[int, int] | None = None   # per channel id, from a summary that passed its CRC
    channel_topics: dict[int, str] = field(default_factory=dict)

    @property
    def bad_chunks(self) -> int:
        return sum(1 for d in self.damage if d.what.startswith('chunk'))

    def lost(self) -> dict[str, int] | None:
        """Messages per topic that the summary counts and the read did not find; None without a summary
        to tell (a truncated file, a damaged summary)."""
        if self.expected is None:
            return None
        lost: dict[str, int] = {}
        for channel, count in self.expected.items():
            missing = count - self.counted.get(channel, 0)
            if missing > 0:
                topic = self.channel_topics.get(channel, f'#{channel}')
                lost[topic] = lost.get(topic, 0) + missing
        return lost


def _open_scan(path: Path) -> tuple[BinaryIO, _Scan]:
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise BagError(f'{path}: not a regular file')
        size = path.stat().st_size
        file = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot read: {exc.strerror or exc}') from None
    scan = _Scan(path, size)
    if size == 0:
        file.close()
        raise BagError(f'{path}: empty file')
    if file.read(len(MAGIC)) != MAGIC:
        file.close()
        raise BagError(f'{path}: not an MCAP file (no MCAP magic at its start)')
    return file, scan


_READERS = {Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
            Opcode.CHUNK: Chunk.read, Opcode.MESSAGE_INDEX: MessageIndex.read, Opcode.METADATA: Metadata.read,
            Opcode.DATA_END: DataEnd.read, Opcode.STATISTICS: Statistics.read,
            Opcode.CHUNK_INDEX: ChunkIndex.read, Opcode.METADATA_INDEX: MetadataIndex.read,
            Opcode.FOOTER: Footer.read}


def _parse(opcode: int, body: bytes):
    """The record of ``opcode`` held in ``body``; None for a kind this module does not read. Raises on
    malformed bytes (whatever the mcap library raises)."""
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    reader = _READERS.get(opcode)
    return None if reader is None else reader(stream)


def _footer(file: BinaryIO, size: int) -> Footer | None:
    """The footer of a file its writer finished (footer record, then the closing magic), else None."""
    if size < 2 * len(MAGIC) + _FOOTER_RECORD:
        return None
    file.seek(size - len(MAGIC) - _FOOTER_RECORD)
    data = file.read(_FOOTER_RECORD + len(MAGIC))
    if data[-len(MAGIC):] != MAGIC:
        return None
    opcode, length = struct.unpack_from('<BQ', data)
    if opcode != Opcode.FOOTER or length != _FOOTER_RECORD - 9:
        return None
    start, offsets, crc = struct.unpack_from('<QQI', data, 9)
    return Footer(summary_start=start, summary_offset_start=offsets, summary_crc=crc)


@dataclass
class _Summary:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)    # where data-section records start (chunks, metadata)


def _summary(file: BinaryIO, size: int, footer: Footer) -> tuple[_Summary | None, Damage | None]:
    """The summary section a finished file's footer points to, checked against its CRC; (None, damage)
    when it fails, (None, None) when there is none."""
    footer_at = size - len(MAGIC) - _FOOTER_RECORD
    start = footer.summary_start
    if start == 0:
        return None, None
    if not len(MAGIC) < start <= footer_at:
        return None, Damage(footer_at, _FOOTER_RECORD, f'the footer points to a summary at byte {start}, '
                                                       'outside the file', lost=False)
    file.seek(start)
    data = file.read(footer_at - start)
    if footer.summary_crc:
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, _FOOTER_RECORD - 9, start,
                                     footer.summary_offset_start), zlib.crc32(data))
        if crc != footer.summary_crc:
            return None, Damage(start, len(data), 'the summary section fails its CRC (the counts are taken '
                                                  'from the records themselves)', lost=False)
    summary, offset = _Summary(), 0
    try:
        while offset < len(data):
            opcode, length = struct.unpack_from('<BQ', data, offset)
            record = _parse(opcode, data[offset + 9:offset + 9 + length])
            offset += 9 + length
            if isinstance(record, Schema):
                summary.schemas[record.id] = record
            elif isinstance(record, Channel):
                summary.channels[record.id] = record
            elif isinstance(record, Statistics):
                summary.statistics = record
            elif isinstance(record, ChunkIndex):
                summary.chunk_indexes.append(record)
                summary.offsets.append(record.chunk_start_offset)
            elif isinstance(record, MetadataIndex):
                summary.offsets.append(record.offset)
    except Exception:  # noqa: BLE001 - whatever the bytes make the parser raise: the summary is unusable
        return None, Damage(start, len(data), 'the summary section cannot be parsed', lost=False)
    summary.offsets.sort()
    return summary, None


def _indexed_counts(file: BinaryIO, index: ChunkIndex) -> dict[int, int] | None:
    """Messages per channel of a chunk, from its message index records (None if they cannot be read)."""
    counts = {}
    try:
        for channel, offset in index.message_index_offsets.items():
            file.seek(offset)
            opcode, length = struct.unpack('<BQ', file.read(9))
            if opcode != Opcode.MESSAGE_INDEX or length > MAX_RECORD_BYTES:
                return None
            counts[channel] = len(_parse(opcode, file.read(length)).records)
    except Exception:  # noqa: BLE001 - damaged indexes: the count is unknown
        return None
    return counts


def _records(path: Path, scan: _Scan) -> Iterator[Schema | Channel | Message | Metadata]:
    """Schemas, channels, messages and metadata of an MCAP file in file order, the records of chunks
    included, each read and checked on its own. ``scan`` comes from :func:`_open_scan` (which checked that
    the file is not empty and starts with the MCAP magic) and is filled in as the records are read.

    A file its writer did not finish (no footer) ends at its last complete record: a truncated tail. In a
    finished file everything that cannot be read is damage (``scan.damage``), reported with what it
    held: a chunk that fails its CRC or decompression (its messages counted from its message indexes), a
    record that cannot be parsed, a record header whose length cannot be right (reading resumes at the
    next chunk the summary indexes), a summary that fails its CRC, a data section whose CRC fails
    outside every chunk. With a summary that passes its CRC, the channels it lists are read first (so
    messages of a chunk whose channel record was lost still have their topic), and its statistics tell
    exactly how many messages of each topic are missing (:meth:`_Scan.lost`).
    """
    try:
        file = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot read: {exc.strerror or exc}') from None
    try:
        size = scan.size
        footer = _footer(file, size)
        scan.complete = footer is not None
        summary = None
        if footer is not None:
            summary, problem = _summary(file, size, footer)
            if problem is not None:
                scan.damage.append(problem)
        if summary is not None and summary.statistics is not None:
            scan.expected = dict(summary.statistics.channel_message_counts)
        data_end = footer.summary_start if footer is not None and footer.summary_start else size
        offset, first, framed = len(MAGIC), True, True
        data_crc = zlib.crc32(MAGIC)
        broken: Damage | None = None             # the last chunk that failed: its message indexes follow
        while offset + 9 <= size:
            file.seek(offset)
            head = file.read(9)
            opcode, length = struct.unpack('<BQ', head)
            end = offset + 9 + length
            if opcode == 0 or length > MAX_RECORD_BYTES or end > size:
                if first or not scan.complete:
                    break                        # torn or zeroed tail of an unfinished file
                resume = next((o for o in (summary.offsets if summary else []) if o > offset), data_end)
                damage = Damage(offset, max(resume - offset, 0), f'a record header (opcode {opcode}, length '
                                                                 f'{length}) that cannot be right')
                for index in (summary.chunk_indexes if summary else []):
                    if offset <= index.chunk_start_offset < resume:
                        counts = _indexed_counts(file, index)
                        damage.start_ns = index.message_start_time if damage.start_ns is None else damage.start_ns
                        damage.end_ns = index.message_end_time
                        for channel, count in (counts or {}).items():
                            damage.count(scan.channel_topics.get(channel, f'#{channel}'), count)
                scan.damage.append(damage)
                framed = False                   # the data section's CRC can no longer be checked
                if resume <= offset or resume >= data_end:
                    break
                offset = resume
                continue
            body = file.read(length)
            before, data_crc = data_crc, zlib.crc32(body, zlib.crc32(head, data_crc))
            try:
                record = _parse(opcode, body)
            except Exception:  # noqa: BLE001 - whatever malformed bytes make the parser raise
                if first:
                    raise BagError(f'{path}: not a readable MCAP file (its header record cannot be '
                                   'parsed)') from None
                kind = 'chunk' if opcode == Opcode.CHUNK else f'record (opcode {opcode})'
                damage = Damage(offset, 9 + length, f'{kind} that cannot be parsed',
                                lost=opcode in (Opcode.CHUNK, Opcode.MESSAGE, Opcode.CHANNEL, Opcode.SCHEMA))
                scan.damage.append(damage)
                broken = damage if opcode == Opcode.CHUNK else None
                offset = scan.end = end
                continue
            if first:
                if not isinstance(record, Header):
                    raise BagError(f'{path}: not a readable MCAP file (no header record)')
                scan.header = record
                if record.profile != PROFILE:
                    raise BagError(f'{path}: MCAP profile is {record.profile!r}, not {PROFILE!r}: '
                                   'not a ROS 2 bag')
                first = False
                if summary is not None:          # channels first: a chunk that held one may be lost
                    yield from summary.schemas.values()
                    for channel in summary.channels.values():
                        scan.channel_topics[channel.id] = channel.topic
                        yield channel
            elif isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:  # noqa: BLE001 - any damage in a chunk drops that chunk only
                    what = ('chunk that fails its CRC' if isinstance(exc, CRCValidationError)
                            else 'chunk that cannot be decompressed or parsed')
                    broken = Damage(offset, 9 + length, what, start_ns=record.message_start_time,
                                    end_ns=record.message_end_time)
                    scan.damage.append(broken)
                else:
                    broken = None
                    if not scan.chunks:
                        scan.compression = record.compression or None
                    scan.chunks += 1
                    for inner_record in inner:
                        if isinstance(inner_record, (Schema, Channel, Message)):
                            yield from _count(scan, inner_record)
            elif isinstance(record, MessageIndex):
                if broken is not None:
                    broken.count(scan.channel_topics.get(record.channel_id, f'#{record.channel_id}'),
                                 len(record.records))
            elif isinstance(record, DataEnd):
                if framed and record.data_section_crc and record.data_section_crc != before \
                        and not any(d.lost for d in scan.damage):
                    scan.damage.append(Damage(len(MAGIC), offset - len(MAGIC), 'the data section fails its '
                                              'CRC outside every chunk (message indexes or other records; '
                                              'every message passed its chunk CRC)', lost=False))
                scan.end = end
                break                            # the summary follows: read above, or damaged
            elif isinstance(record, Footer):
                scan.end = end
                break
            elif isinstance(record, (Schema, Channel, Message, Metadata)):
                yield from _count(scan, record)
            offset = scan.end = end
        if first:
            raise BagError(f'{path}: not a readable MCAP file (no header record)')
    finally:
        file.close()


def _count(scan: _Scan, record):
    """Yield ``record``, counting a message per channel and naming a channel's topic."""
    if isinstance(record, Message):
        scan.counted[record.channel_id] = scan.counted.get(record.channel_id, 0) + 1
    elif isinstance(record, Channel):
        scan.channel_topics.setdefault(record.id, record.topic)
    yield record


@dataclass
class _Topic:
    info: TopicInfo
    encoding: str
    text: str
    span: _Span = field(default_factory=_Span)


def _topic_from(channel: Channel, schemas: Mapping[int, Schema], path: Path,
                fallback: Mapping[str, Mapping[str, Any]]) -> _Topic:
    """A channel's topic, checked for what a ROS 2 bag needs: a ros2msg/ros2idl schema and cdr data.
    ``fallback``: metadata.yaml's topics (already checked by :func:`_metadata`), for what the channel lacks."""
    schema = schemas.get(channel.schema_id)
    if channel.message_encoding != SERIALIZATION_FORMAT:
        raise BagError(f'{path}: topic {channel.topic} has message encoding {channel.message_encoding!r}, '
                       f'not {SERIALIZATION_FORMAT!r}: not a ROS 2 bag')
    if schema is None:
        raise BagError(f'{path}: topic {channel.topic} has no schema (message type unknown)')
    if schema.encoding not in SCHEMA_ENCODINGS:
        raise BagError(f'{path}: topic {channel.topic} has a {schema.encoding!r} schema, not ros2msg')
    known = fallback.get(channel.topic, {})
    qos = channel.metadata.get('offered_qos_profiles')
    try:
        profiles = normalize_qos_profiles(qos if qos is not None else known.get('offered_qos_profiles'))
    except BagError as exc:
        raise BagError(f'{path}: topic {channel.topic}: {exc}') from None
    type_hash = channel.metadata.get('topic_type_hash', known.get('type_description_hash', '')) or ''
    if not _TYPE_HASH.match(type_hash):
        type_hash = ''
    try:
        text = schema.data.decode('utf-8')
    except UnicodeDecodeError:
        raise BagError(f'{path}: schema {schema.name} is not UTF-8 text') from None
    return _Topic(TopicInfo(channel.topic, schema.name, profiles, type_hash), schema.encoding, text)


class _Tally:
    """What records read in file order add up to: schemas, channels (as topics), per-topic and overall
    message counts and log-time spans; messages of an unknown channel are counted as ``scan.orphans``."""

    def __init__(self, file: Path, known: Mapping[str, Mapping[str, Any]], scan) -> None:
        self.file, self.known, self.scan = file, known, scan
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, _Topic] = {}
        self.span = _Span()

    def take(self, record) -> _Topic | None:
        """Count ``record``; the topic of a new channel or of a counted message, else None."""
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel) and record.id not in self.channels:
            topic = _topic_from(record, self.schemas, self.file, self.known)
            self.channels[record.id] = topic
            return topic
        elif isinstance(record, Message):
            topic = self.channels.get(record.channel_id)
            if topic is None:
                self.scan.orphans += 1
                return None
            topic.info.message_count += 1
            topic.span.add(record.log_time)
            self.span.add(record.log_time)
            return topic
        return None

    @property
    def topics(self) -> list[TopicInfo]:
        return [t.info for t in self.channels.values()]


@dataclass
class _Metadata:
    """What a bag's metadata.yaml says, as far as it can be trusted: its topics (only entries whose QoS and
    hash are well-formed), custom_data, stated message count and file names; ``problem`` says why (part
    of) it was not used."""

    present: bool = False
    information: dict[str, Any] | None = None
    topics: dict[str, dict[str, Any]] = field(default_factory=dict)
    custom_data: dict[str, str] | None = None
    message_count: int | None = None
    files: list[str] | None = None
    problem: str | None = None


def _metadata(directory: Path) -> _Metadata:
    """metadata.yaml of a bag directory, never raising: a damaged one must not stop the tools, which read
    the .mcap itself (:class:`BagInfo` carries the problem as a warning)."""
    path = directory / METADATA_FILE
    result = _Metadata(present=path.exists() or path.is_symlink())
    if not result.present:
        return result
    try:
        information = read_metadata(path)
    except BagError as exc:
        result.problem = str(exc)
        return result
    result.information = information
    problems = []
    entries = information.get('topics_with_message_count')
    for entry in entries if isinstance(entries, list) else []:
        topic = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if not isinstance(topic, dict) or not isinstance(topic.get('name'), str):
            continue
        kept: dict[str, Any] = {}
        try:
            kept['offered_qos_profiles'] = normalize_qos_profiles(topic.get('offered_qos_profiles'))
        except BagError as exc:
            problems.append(f'topic {topic["name"]}: {exc}')
        hash_ = topic.get('type_description_hash')
        if isinstance(hash_, str) and _TYPE_HASH.match(hash_):
            kept['type_description_hash'] = hash_
        result.topics[topic['name']] = kept
    if entries is not None and not isinstance(entries, list):
        problems.append('topics_with_message_count is not a list')
    custom = information.get('custom_data')
    if isinstance(custom, dict):
        result.custom_data = {str(k): str(v) for k, v in custom.items()}
    count = information.get('message_count')
    if isinstance(count, int) and not isinstance(count, bool) and count >= 0:
        result.message_count = count
    else:
        problems.append(f'message_count {count!r} is not a count')
    result.files = _listed_files(information)
    if result.files is None:
        problems.append('relative_file_paths is not a list of file names')
    if problems:
        result.problem = f'{path}: ' + '; '.join(problems)
    return result


@dataclass
class BagInfo:
    """What an MCAP file of a bag holds, read from the file itself and checked record by record (CRCs),
    not taken from metadata.yaml or the file's summary.

    ``damage`` lists what cannot be read; ``lost`` the messages per topic the file's summary counts and the
    read did not find (None when no intact summary tells: a truncated file, a damaged summary); ``warnings``
    what else a reader should know (a damaged metadata.yaml, which was not used).
    """

    directory: Path
    file: Path
    complete: bool
    size: int
    library: str
    topics: list[TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    chunks: int
    bad_chunks: int
    metadata_message_count: int | None      # what metadata.yaml says (None: no readable metadata.yaml)
    damage: list[Damage] = field(default_factory=list)
    lost: dict[str, int] | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    @property
    def damaged(self) -> bool:
        return bool(self.damage)

    def damage_summary(self) -> str:
        """One line: how many parts are damaged and what was lost with them ('' when nothing is)."""
        if not self.damage:
            return ''
        lost = self.lost
        if lost is None:
            counted = [d.messages for d in self.damage if d.lost]
            if any(m is None for m in counted):
                what = 'an unknown number of messages lost'
            else:
                topics: dict[str, int] = {}
                for d in self.damage:
                    for topic, n in d.topics.items():
                        topics[topic] = topics.get(topic, 0) + n
                lost = topics
                what = f'{sum(counted)} message(s) lost (from the message indexes)'
        else:
            what = f'{sum(lost.values())} message(s) lost'
        if lost:
            what += ': ' + ', '.join(f'{topic} {n}' for topic, n in lost.items())
        return f'{len(self.damage)} damaged part(s), {what}'


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Topics, types, counts and time range of a bag directory or MCAP file, and its damage, read from
    the file itself as :func:`recover` would."""
    directory, file = resolve_bag(path)
    handle, scan = _open_scan(file)
    handle.close()
    metadata = _metadata(directory)
    tally = _Tally(file, metadata.topics, scan)
    for record in _records(file, scan):
        tally.take(record)
    span = tally.span
    warnings = []
    if metadata.problem is not None:
        warnings.append(f'{metadata.problem}: not used, the .mcap is read alone')
    elif metadata.files is not None and file.name not in metadata.files:
        warnings.append(f'{directory / METADATA_FILE} lists {", ".join(metadata.files) or "no file"}, not '
                        f'{file.name}: not used, the .mcap is read alone')
    return BagInfo(directory, file, scan.complete, scan.size, scan.header.library if scan.header else '',
                   tally.topics, span.count, span.start if span.count else 0, span.end, scan.chunks,
                   scan.bad_chunks, metadata.message_count, list(scan.damage), scan.lost(), warnings)


@dataclass
class RawMessage:
    """One message of a bag, undecoded."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def iter_raw_messages(path: str | os.PathLike) -> Iterator[RawMessage]:
    """Every intact message of a bag directory or MCAP file in file order (a truncated tail and damaged
    chunks are skipped: :func:`bag_info` says what they held)."""
    directory, file = resolve_bag(path)
    handle, scan = _open_scan(file)
    handle.close()
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str]] = {}
    for record in _records(file, scan):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = schemas.get(record.schema_id)
            channels.setdefault(record.id, (record.topic, schema.name if schema else ''))
        elif isinstance(record, Message) and record.channel_id in channels:
            topic, type_name = channels[record.channel_id]
            yield RawMessage(topic, type_name, record.log_time, record.publish_time, record.data)


# --------------------------------------------------------------------------------------- recovery

@dataclass
class RecoveryReport:
    """What :func:`recover` did."""

    directory: Path
    file: Path
    backup: Path | None              # the original, kept when the file was rewritten
    was_complete: bool               # the file had its footer
    messages: int
    chunks: int
    bad_chunks: int
    orphans: int
    dropped_bytes: int               # bytes after the last complete record
    topics: dict[str, int]           # message count per topic
    damage: list[Damage] = field(default_factory=list)
    metadata_backup: Path | None = None   # the metadata.yaml replaced, when it said something else

    def summary(self) -> str:
        topics = ', '.join(f'{name} {count}' for name, count in self.topics.items()) or 'no topics'
        if self.backup is None:
            head = f'{self.file}: complete already; metadata.yaml rewritten'
        elif self.was_complete:
            head = (f'{self.file}: rewritten without its damage, {self.messages} message(s) from '
                    f'{self.chunks} intact chunk(s); original kept as {self.backup}')
        else:
            head = (f'{self.file}: recovered {self.messages} message(s) from {self.chunks} complete chunk(s); '
                    f'{self.dropped_bytes} byte(s) of truncated tail dropped; original kept as {self.backup}')
        extra = ''
        if self.damage:
            extra += f'; {len(self.damage)} damaged part(s) skipped'
        if self.orphans:
            extra += f'; {self.orphans} message(s) without channel skipped'
        if self.metadata_backup is not None:
            extra += f'; the metadata.yaml replaced is kept as {self.metadata_backup}'
        lines = [f'{head}{extra}', f'  {topics}'] + [f'  damaged: {d.describe()}' for d in self.damage]
        return '\n'.join(lines)


def _backup_name(file: Path, suffix: str) -> Path:
    candidate = file.with_name(f'{file.name}.{suffix}')
    number = 2
    while candidate.exists():
        candidate = file.with_name(f'{file.name}.{suffix}.{number}')
        number += 1
    return candidate


def _replace_metadata(directory: Path, new: Path | None, information: Mapping[str, Any] | None) -> Path | None:
    """Put a new metadata.yaml in place (the file ``new``, or written from ``information``), keeping the
    one it replaces as ``metadata.yaml.bak`` (numbered) unless it said the same; returns that backup."""
    path = directory / METADATA_FILE
    if new is None:
        new = directory / f'.{METADATA_FILE}.new'
        new.write_text(dump_yaml({'rosbag2_bagfile_information': dict(information)}), encoding='utf-8')
    backup = None
    if path.exists() or path.is_symlink():
        same = False
        with contextlib.suppress(OSError, BagError):
            same = path.is_file() and read_metadata(path) == read_metadata(new)
        if not same:
            backup = _backup_name(path, 'bak')
            os.replace(path, backup)
    os.replace(new, path)
    return backup


def recover(path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE) -> RecoveryReport:
    """Make a bag readable again after its recorder died (no footer or summary in the MCAP file) or its
    file was damaged (chunks failing their CRC, records that cannot be read).

    Reads the file's records in order, checking each; keeps every message of every intact chunk (and
    unchunked message records) and writes them, with the original schemas, channels and times, into a new
    file of the same name with summary and footer, checks that the new file holds every one of them, and
    only then replaces the original, kept as ``<file>.truncated`` (or ``.damaged``). metadata.yaml is
    rewritten to describe the result exactly; the one it replaces is kept as ``metadata.yaml.bak``. A
    complete intact file is left alone and only metadata.yaml is rewritten from it.

    Raises
    ------
    BagError
        Missing path, empty file, not an MCAP file, not a ROS 2 bag (profile, encodings, schemas); a file
        of which no message can be read while metadata.yaml states some (nothing is changed: writing the
        empty result would lose what metadata.yaml still tells).
    """
    directory, file = resolve_bag(path)
    handle, scan = _open_scan(file)
    handle.close()
    metadata = _metadata(directory)
    known, custom_data = metadata.topics, metadata.custom_data
    if metadata.files and file.name not in metadata.files:
        raise BagError(f'{directory / METADATA_FILE} describes {", ".join(metadata.files)}, not {file.name}; '
                       f'move {file.name} to a directory of its own first')

    # First pass: what the file holds, and whether it needs rewriting.
    tally = _Tally(file, known, scan)
    for record in _records(file, scan):
        tally.take(record)
    found = {t.name: t.message_count for t in tally.topics}
    rewrite = not scan.complete or bool(scan.damage)
    if tally.span.count == 0 and (metadata.message_count or 0) > 0:
        raise BagError(f'{file}: no message can be read ({len(scan.damage)} damaged part(s)), but '
                       f'{METADATA_FILE} states {metadata.message_count}: nothing was changed')

    metadata_backup = None
    backup = None
    if not rewrite:
        metadata_backup = _replace_metadata(directory, None, bag_metadata(file.name, tally.topics, tally.span,
                                                                            custom_data))
    else:
        workdir = directory / f'.recover-{os.getpid()}-{file.stem}'
        if workdir.exists():
            shutil.rmtree(workdir)
        try:
            _rewrite(file, workdir, known, custom_data, chunk_size, scan.compression)
            written = bag_info(workdir / file.name)
            held = {t.name: t.message_count for t in written.topics}
            if written.damaged or any(held.get(name, 0) < count for name, count in found.items()):
                raise BagError(f'{file}: the rewritten file holds {held}, not the {found} read: nothing was '
                               'replaced')
            backup = _backup_name(file, 'truncated' if not scan.complete else 'damaged')
            os.replace(file, backup)
            os.replace(workdir / file.name, file)
            metadata_backup = _replace_metadata(directory, workdir / METADATA_FILE, None)
        finally:
            shutil.rmtree(workdir, ignore_errors=True)
    return RecoveryReport(directory, file, backup, scan.complete, tally.span.count, scan.chunks, scan.bad_chunks,
                          scan.orphans, scan.size - scan.end if not scan.complete else 0, found,
                          list(scan.damage), metadata_backup)


def _rewrite(file: Path, workdir: Path, known: Mapping[str, Mapping[str, Any]],
             custom_data: Mapping[str, str] | None, chunk_size: int, compression: str | None) -> None:
    """Write every intact record of ``file`` into a new bag in ``workdir`` (same file name)."""
    handle, scan = _open_scan(file)
    handle.close()
    writer = BagWriter(workdir, file_name=file.name, chunk_size=chunk_size,
                       compression=compression if compression in _COMPRESSION else None,
                       flush_period=None, metadata_period=None, custom_data=custom_data)
    tally = _Tally(file, known, scan)
    try:
        for record in _records(file, scan):
            topic = tally.take(record)
            if topic is not None:
                if isinstance(record, Channel):
                    writer.add_topic(topic.info.name, topic.info.type, topic.info.offered_qos_profiles,
                                     topic.info.type_description_hash, (topic.encoding, topic.text))
                else:
                    writer.write(topic.info.name, record.data, record.log_time, record.publish_time,
                                 record.sequence)
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(record.name, record.metadata)
    finally:
        writer.close()
