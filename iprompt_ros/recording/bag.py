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
import os
import re
import shutil
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Iterator, Mapping, Sequence

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from iprompt_ros import __version__ as _package_version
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
        try:
            profiles = yaml.safe_load(profiles)
        except yaml.YAMLError as exc:
            raise BagError(f'offered_qos_profiles is not YAML: {str(exc).splitlines()[0]}') from None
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
    """The ``rosbag2_bagfile_information`` mapping of a bag directory (or of a metadata.yaml path)."""
    path = Path(path)
    if path.is_dir():
        path = path / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagError(f'{path}: cannot read: {exc.strerror or exc}') from None
    except yaml.YAMLError as exc:
        raise BagError(f'{path}: not YAML: {str(exc).splitlines()[0]}') from None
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
            # would sit in a buffer we do not know about.
            self._writer = Writer(self._file, chunk_size=2**62, compression=_COMPRESSION[key],
                                  index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                                  use_chunking=True, use_statistics=True, use_summary_offsets=True,
                                  enable_crcs=True)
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

def resolve_bag(path: str | os.PathLike) -> tuple[Path, Path]:
    """(bag directory, MCAP file) of a bag directory or of an MCAP file; BagError if there is neither."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or directory')
    if path.is_dir():
        files: list[Path] = []
        if (path / METADATA_FILE).is_file():
            try:
                files = [path / Path(p).name for p in read_metadata(path).get('relative_file_paths') or []]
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


class _Bounded:
    """A read-only view of the first ``limit`` bytes of a file."""

    def __init__(self, file: BinaryIO, limit: int) -> None:
        self._file = file
        self._left = limit - file.tell()

    def read(self, size: int = -1) -> bytes:
        if size < 0 or size > self._left:
            size = self._left
        data = self._file.read(size) if size > 0 else b''
        self._left -= len(data)
        return data


@dataclass
class _Scan:
    """What a sequential read of an MCAP file found (filled in while :func:`_records` runs)."""

    path: Path
    size: int = 0
    header: Header | None = None
    complete: bool = False           # ends with footer and magic
    end: int = 0                     # bytes of complete records read
    chunks: int = 0
    bad_chunks: int = 0
    orphans: int = 0                 # messages whose channel record is missing
    compression: str | None = None   # of the first chunk


def _frame_end(file: BinaryIO, size: int) -> tuple[int, bool]:
    """Offset after the last complete top-level record, and whether the file is complete (footer and
    closing magic). Reads only the 9-byte record headers."""
    offset = len(MAGIC)
    while offset + 9 <= size:
        file.seek(offset)
        opcode, length = struct.unpack('<BQ', file.read(9))
        if opcode == 0 or offset + 9 + length > size:
            break                    # zeroed or torn tail
        if opcode == Opcode.FOOTER:
            file.seek(offset + 9 + length)
            if file.read(len(MAGIC)) == MAGIC:
                return offset + 9 + length + len(MAGIC), True
            break
        offset += 9 + length
    return offset, False


def _open_scan(path: Path) -> tuple[BinaryIO, _Scan]:
    try:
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


def _records(path: Path, scan: _Scan) -> Iterator[Schema | Channel | Message | Metadata]:
    """Schemas, channels, messages and metadata of an MCAP file in file order, the records of chunks
    included; stops quietly at a truncated tail and skips chunks that fail their CRC or decompression.
    ``scan`` comes from :func:`_open_scan` (which checked that the file is not empty and starts with
    the MCAP magic) and is filled in as the records are read."""
    try:
        file = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'{path}: cannot read: {exc.strerror or exc}') from None
    try:
        limit, scan.complete = _frame_end(file, scan.size)
        scan.end = limit
        file.seek(len(MAGIC))
        reader = StreamReader(_Bounded(file, limit), skip_magic=True, emit_chunks=True)
        iterator = reader.records
        first = True
        while True:
            try:
                record = next(iterator)
            except StopIteration:
                break
            except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
                if first:
                    raise BagError(f'{path}: not a readable MCAP file ({exc})') from None
                break
            if first:
                if not isinstance(record, Header):
                    raise BagError(f'{path}: not a readable MCAP file (no header record)')
                scan.header = record
                if record.profile != PROFILE:
                    raise BagError(f'{path}: MCAP profile is {record.profile!r}, not {PROFILE!r}: '
                                   'not a ROS 2 bag')
                first = False
                continue
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # noqa: BLE001 - any damage in a chunk drops that chunk only
                    scan.bad_chunks += 1
                    continue
                if not scan.chunks:
                    scan.compression = record.compression or None
                scan.chunks += 1
                yield from (r for r in inner if isinstance(r, (Schema, Channel, Message)))
            elif isinstance(record, (Schema, Channel, Message, Metadata)):
                yield record
            elif isinstance(record, Footer):
                break
        if first:
            raise BagError(f'{path}: not a readable MCAP file (no header record)')
    finally:
        file.close()


@dataclass
class _Topic:
    info: TopicInfo
    encoding: str
    text: str
    span: _Span = field(default_factory=_Span)


def _topic_from(channel: Channel, schemas: Mapping[int, Schema], path: Path,
                fallback: Mapping[str, Mapping[str, Any]]) -> _Topic:
    """A channel's topic, checked for what a ROS 2 bag needs: a ros2msg/ros2idl schema and cdr data."""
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


def _known_topics(directory: Path) -> tuple[dict[str, dict[str, Any]], dict[str, str] | None]:
    """Topic metadata and custom_data of an existing metadata.yaml ({} and None if unreadable)."""
    try:
        information = read_metadata(directory)
    except BagError:
        return {}, None
    topics = {}
    for entry in information.get('topics_with_message_count') or []:
        if isinstance(entry, dict) and isinstance(entry.get('topic_metadata'), dict):
            topics[str(entry['topic_metadata'].get('name'))] = entry['topic_metadata']
    custom = information.get('custom_data')
    custom = {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else None
    return topics, custom


@dataclass
class BagInfo:
    """What an MCAP file of a bag holds (read from the file itself, not from metadata.yaml)."""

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

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0


def _stated_count(directory: Path) -> int | None:
    try:
        return int(read_metadata(directory)['message_count'])
    except (BagError, KeyError, TypeError, ValueError):
        return None


def _info_from_summary(directory: Path, file: Path, size: int,
                       known: Mapping[str, Mapping[str, Any]]) -> BagInfo | None:
    """BagInfo from a complete file's summary section (None if it has no usable summary)."""
    try:
        with open(file, 'rb') as stream:
            reader = make_reader(stream)
            header = reader.get_header()
            summary = reader.get_summary()
    except Exception:  # noqa: BLE001 - any problem: fall back to reading the file through
        return None
    if summary is None or summary.statistics is None:
        return None
    if header.profile != PROFILE:
        raise BagError(f'{file}: MCAP profile is {header.profile!r}, not {PROFILE!r}: not a ROS 2 bag')
    statistics = summary.statistics
    topics = []
    for channel in summary.channels.values():
        topic = _topic_from(channel, summary.schemas, file, known)
        topic.info.message_count = statistics.channel_message_counts.get(channel.id, 0)
        topics.append(topic.info)
    count = statistics.message_count
    return BagInfo(directory, file, True, size, header.library, topics, count,
                   statistics.message_start_time if count else 0, statistics.message_end_time if count else 0,
                   statistics.chunk_count, 0, _stated_count(directory))


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Topics, types, counts and time range of a bag directory or MCAP file: from the summary of a
    complete file, else by reading the file through (as :func:`recover` would)."""
    directory, file = resolve_bag(path)
    handle, scan = _open_scan(file)
    _, complete = _frame_end(handle, scan.size)
    handle.close()
    known, _ = _known_topics(directory)
    if complete:
        info = _info_from_summary(directory, file, scan.size, known)
        if info is not None:
            return info
    tally = _Tally(file, known, scan)
    for record in _records(file, scan):
        tally.take(record)
    span = tally.span
    return BagInfo(directory, file, scan.complete, scan.size, scan.header.library if scan.header else '',
                   tally.topics, span.count, span.start if span.count else 0,
                   span.end, scan.chunks, scan.bad_chunks, _stated_count(directory))


@dataclass
class RawMessage:
    """One message of a bag, undecoded."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def iter_raw_messages(path: str | os.PathLike) -> Iterator[RawMessage]:
    """Every message of a bag directory or MCAP file in file order (a truncated tail is ignored)."""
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
            channels[record.id] = (record.topic, schema.name if schema else '')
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
    was_complete: bool               # the file had its footer: only metadata.yaml was rewritten
    messages: int
    chunks: int
    bad_chunks: int
    orphans: int
    dropped_bytes: int               # bytes after the last complete record
    topics: dict[str, int]           # message count per topic

    def summary(self) -> str:
        topics = ', '.join(f'{name} {count}' for name, count in self.topics.items()) or 'no topics'
        if self.was_complete:
            head = f'{self.file}: complete already; metadata.yaml rewritten'
        else:
            head = (f'{self.file}: recovered {self.messages} message(s) from {self.chunks} complete chunk(s); '
                    f'{self.dropped_bytes} byte(s) of truncated tail dropped; original kept as {self.backup}')
        extra = ''
        if self.bad_chunks:
            extra += f'; {self.bad_chunks} damaged chunk(s) skipped'
        if self.orphans:
            extra += f'; {self.orphans} message(s) without channel skipped'
        return f'{head}{extra}\n  {topics}'


def _backup_name(file: Path) -> Path:
    candidate = file.with_name(file.name + '.truncated')
    number = 2
    while candidate.exists():
        candidate = file.with_name(f'{file.name}.truncated.{number}')
        number += 1
    return candidate


def recover(path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE) -> RecoveryReport:
    """Make a bag readable again after its recorder died (no footer or summary in the MCAP file).

    Reads the file's records in order, keeps every message of every complete chunk (and unchunked
    message records) and writes them, with the original schemas, channels and times, into a new file
    of the same name with summary and footer; the original is kept as ``<file>.truncated``.
    metadata.yaml is rewritten to describe the result exactly. A file that is complete already is left
    alone and only metadata.yaml is rewritten from it.

    Raises
    ------
    BagError
        Missing path, empty file, not an MCAP file, not a ROS 2 bag (profile, encodings, schemas).
    """
    directory, file = resolve_bag(path)
    handle, scan = _open_scan(file)
    handle.close()
    known, custom_data = _known_topics(directory)
    stray = directory / METADATA_FILE
    if stray.is_file():
        try:
            listed = [Path(p).name for p in read_metadata(directory).get('relative_file_paths') or []]
        except BagError:
            listed = []
        if listed and file.name not in listed:
            raise BagError(f'{stray} describes {", ".join(listed)}, not {file.name}; move {file.name} to a '
                           'directory of its own first')

    # First pass: is the file complete? If so only metadata.yaml needs writing.
    with open(file, 'rb') as probe:
        _, complete = _frame_end(probe, scan.size)
    workdir = directory / f'.recover-{os.getpid()}-{file.stem}'
    if workdir.exists():
        shutil.rmtree(workdir)
    writer: BagWriter | None = None

    def output() -> BagWriter | None:
        """The new file, opened at the first record (when the original's compression is known)."""
        nonlocal writer
        if writer is None and not complete:
            compression = scan.compression if scan.compression in _COMPRESSION else None
            writer = BagWriter(workdir, file_name=file.name, chunk_size=chunk_size, compression=compression,
                               flush_period=None, metadata_period=None, custom_data=custom_data)
        return writer

    tally = _Tally(file, known, scan)
    span = tally.span
    try:
        for record in _records(file, scan):
            topic = tally.take(record)
            if topic is not None and output() is not None:
                if isinstance(record, Channel):
                    writer.add_topic(topic.info.name, topic.info.type, topic.info.offered_qos_profiles,
                                     topic.info.type_description_hash, (topic.encoding, topic.text))
                else:
                    writer.write(topic.info.name, record.data, record.log_time, record.publish_time,
                                 record.sequence)
            elif isinstance(record, Metadata) and record.name != 'rosbag2' and output() is not None:
                writer.add_metadata(record.name, record.metadata)
        if output() is not None:
            writer.close()
    except BaseException:
        if writer is not None and not writer.closed:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - the original error matters
                pass
        shutil.rmtree(workdir, ignore_errors=True)
        raise

    backup = None
    if writer is None:
        write_metadata(directory, bag_metadata(file.name, tally.topics, span, custom_data))
    else:
        backup = _backup_name(file)
        os.replace(file, backup)
        os.replace(workdir / file.name, file)
        os.replace(workdir / METADATA_FILE, directory / METADATA_FILE)
        shutil.rmtree(workdir, ignore_errors=True)
    return RecoveryReport(directory, file, backup, complete, span.count, scan.chunks, scan.bad_chunks,
                          scan.orphans, scan.size - scan.end if not complete else 0,
                          {t.name: t.message_count for t in tally.topics})
