"""A crash-tolerant writer of rosbag2 (Jazzy) compatible MCAP bags (:mod:`.format`), without ROS.

Crash tolerance
---------------
:class:`BagWriter` decides the chunk boundaries itself (by uncompressed size, and by age with
``flush_period``) and hands each finished chunk, with its message indexes, to the file at once, so
a SIGKILL loses at most the chunk being filled. ``metadata.yaml`` is rewritten every
``metadata_period`` seconds describing exactly what has reached the file so far.
:func:`~.recovery.recover` turns a file without footer (killed recorder, full disk) into a complete
bag holding every message of every complete chunk.

A full disk
-----------
The mcap Writer writes into a :class:`_Backlog` in memory, never into the file: when the file
refuses bytes (ENOSPC, EIO) the Writer's own state (its chunk indexes, statistics, data CRC) would
otherwise describe bytes that never reached the file, and it has no way back. The backlog is
handed to the file in order and kept until the file has taken it, so the file is always a prefix
of a valid MCAP stream: whole once the disk has room again, and at worst (still full at close) a
file cut short like a killed recorder's, which :func:`~.recovery.recover` completes. A chunk's
messages count as written (``metadata.yaml``, :attr:`BagWriter.topics`) only once the file holds
the whole chunk. While the backlog holds more than ``max_backlog`` bytes, new messages are refused
(:class:`~.format.NotRecorded` in custom_data, with their count) rather than held without bound.

Memory
------
The ``mcap`` Writer keeps the message index of the current chunk only (one ``(log_time, offset)``
pair per message, cleared at each chunk), the schemas, the channels, per-channel message counts and
one ChunkIndex per chunk written (for the summary at the end). Memory therefore grows by one small
ChunkIndex per chunk (a few hundred bytes per chunk, i.e. per ``chunk_size`` bytes of data) and is
otherwise bounded by ``chunk_size``. This module keeps per-topic counters only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from pathlib import Path
from collections import deque
from typing import Any, BinaryIO, Iterator, Mapping, Sequence

from mcap.exceptions import McapError
from mcap.writer import IndexType, Writer

from iprompt_ros.bag import definitions
from iprompt_ros.bag.format import (COMPRESSION, DEFAULT_CHUNK_SIZE, LIBRARY, NOT_RECORDED_KEY,
                                    PROFILE, SERIALIZATION_FORMAT, TYPE_HASH, BagError,
                                    NotRecorded, Span, TopicInfo, bag_metadata, dump_yaml,
                                    encode_not_recorded, normalize_qos_profiles, write_metadata)


#: After a failed write, how long (s) the backlog waits before it is offered to the file again.
RETRY_PERIOD = 0.5
#: At close, how many times the file is offered what it refused (RETRY_PERIOD apart).
CLOSE_RETRIES = 3
#: Bytes held beside the bag (RESERVE_FILE) while it is written and given up at a close the disk
#: refuses: on a disk filled by the recording itself, the summary and the last metadata.yaml
#: (which otherwise kept stating what it said before the disk filled) still fit.
RESERVE = 1 << 20
RESERVE_FILE = '.reserve'
#: Bytes handed to the file in one write call.
WRITE_BLOCK = 1 << 20


class _Backlog:
    """The mcap Writer's output stream: bytes not yet in the file, and where they begin.

    ``offset`` is the stream position the Writer sees (the file's size once all is written);
    ``marks`` the stream position after each write, while :meth:`mark` is on.
    """

    def __init__(self) -> None:
        self.data = bytearray()
        self.offset = 0
        self.marks: list[int] | None = None

    def write(self, data: bytes | bytearray | memoryview) -> int:
        self.data += data
        self.offset += len(data)
        if self.marks is not None and len(data):
            self.marks.append(self.offset)
        return len(data)

    def tell(self) -> int:
        return self.offset

    def flush(self) -> None:
        """Nothing: :meth:`BagWriter._push` hands the bytes to the file."""


@dataclasses.dataclass
class _Chunk:
    """A finished chunk not yet wholly in the file: where it ends and what it holds."""

    end: int                           # stream offset just past the Chunk record
    counts: dict[str, int]
    span: Span
    topics: frozenset[str]             # topics whose Channel record is in the file with it


class BagWriter:
    """Writes a rosbag2-Jazzy-compatible MCAP bag.

    The bag is ``<directory>/<name>_0.mcap`` and ``metadata.yaml``.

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
        Longest time (s) a message stays in an unfinished chunk (0 or None: by size only). Checked
        on every :meth:`write` and :meth:`poll`.
    metadata_period
        How often (s) metadata.yaml is rewritten during recording (0 or None: only at open and
        close).
    custom_data
        metadata.yaml's ``custom_data`` (str -> str).
    file_name
        Full name of the MCAP file, overriding ``name`` (used by :func:`recover`).
    max_backlog
        Bytes the file may refuse (a full disk) before new messages are refused too (default:
        four chunks, at least 16 MiB).
    """

    def __init__(self, directory: str | os.PathLike, name: str | None = None, *,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str | None = None,
                 flush_period: float | None = 5.0, metadata_period: float | None = 5.0,
                 custom_data: Mapping[str, str] | None = None,
                 file_name: str | None = None, max_backlog: int | None = None) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise BagError(f'chunk_size must be a positive integer, not {chunk_size!r}')
        key = compression.lower() if isinstance(compression, str) else compression
        if key not in COMPRESSION:
            raise BagError(f'compression must be none, zstd or lz4, not {compression!r}')
        for label, value in (('flush_period', flush_period), ('metadata_period', metadata_period)):
            if value is not None and not (isinstance(value, (int, float)) and value >= 0):
                raise BagError(f'{label} must be a number of seconds >= 0, not {value!r}')
        if custom_data is not None and not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in custom_data.items()):
            raise BagError('custom_data must map strings to strings')
        self.directory = Path(directory)
        if self.directory.exists() and (not self.directory.is_dir()
                                        or any(self.directory.iterdir())):
            raise BagError(f'{self.directory}: exists already (a bag is written into a new '
                           f'directory)')
        name = name or self.directory.resolve().name
        self.file_name = file_name or f'{name}_0.mcap'
        if '/' in self.file_name or self.file_name in ('', '.', '..'):
            raise BagError(f'bad bag file name {self.file_name!r}')
        self.path = self.directory / self.file_name
        self.chunk_size = chunk_size
        self.flush_period = flush_period or 0.0
        self.metadata_period = metadata_period or 0.0
        self.custom_data = dict(custom_data) if custom_data else None
        self.max_backlog = max_backlog if max_backlog is not None else max(4 * chunk_size,
                                                                           16 << 20)

        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            # unbuffered: a write's count is what the file took, so the file stays a prefix
            self._file: BinaryIO = open(self.path, 'xb', buffering=0)
        except OSError as exc:
            raise BagError(f'{self.path}: cannot create: {exc.strerror or exc}') from None
        try:
            # chunk_size is ours to enforce: the mcap Writer must never finish a chunk on its own,
            # or it would sit in a buffer we do not know about. The data section's CRC covers what
            # the chunks' CRCs do not (message indexes, metadata, chunk headers): a flipped bit
            # there is found too.
            self._backlog = _Backlog()
            self._writer = Writer(self._backlog, chunk_size=2**62, compression=COMPRESSION[key],
                                  index_types=IndexType.ALL, repeat_channels=True,
                                  repeat_schemas=True,
                                  use_chunking=True, use_statistics=True, use_summary_offsets=True,
                                  enable_crcs=True, enable_data_crcs=True)
        except McapError as exc:
            self._file.close()
            self.path.unlink(missing_ok=True)
            raise BagError(f'compression {compression!r} is not available: {exc}') from None
        self._unwritten: deque[_Chunk] = deque()       # finished chunks not wholly in the file
        self._failure: str | None = None               # why the file last refused bytes
        self._metadata_failure: str | None = None
        self._retry_at = 0.0
        self.write_errors = 0

        self._schemas: dict[str, int] = {}             # type -> schema id
        self._channels: dict[str, int] = {}            # topic -> channel id
        self._topics: dict[str, TopicInfo] = {}        # counts of messages on disk
        self._pending: dict[str, int] = {}             # counts in the unfinished chunk
        self._pending_span = Span()
        self._span = Span()
        self._on_disk: set[str] = set()                # topics whose channel record is in the file
        self._not_recorded: dict[tuple[str, str], NotRecorded] = {}
        self._not_written: dict[str, NotRecorded] = {}  # topic -> messages the file refused
        self._lost: dict[str, NotRecorded] = {}         # topic -> lost before write()
        self._chunk_bytes = 0
        self._chunk_started = 0.0
        self._metadata_written = time.monotonic()
        self._closed = False
        self._reserve = self.directory / RESERVE_FILE
        try:
            with open(self._reserve, 'xb') as reserve:
                reserve.write(bytes(RESERVE))   # written, not sparse: the blocks are held
        except OSError:
            self._release_reserve()             # a disk without room for it: no reserve
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._write_metadata()
        if not self._push() or self._metadata_failure is not None:
            self._file.close()
            raise BagError(self._metadata_failure or self._failure_message())

    # -- public API -------------------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics added so far, with the counts of their messages already in the file."""
        return {name: dataclasses.replace(info) for name, info in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages in the file (what metadata.yaml states)."""
        return self._span.count

    @property
    def accepted_count(self) -> int:
        """Messages taken by :meth:`write`, wherever they are.

        That is in the file, in memory waiting for it, or in the unfinished chunk.
        """
        return (self._span.count + sum(c.span.count for c in self._unwritten)
                + self._pending_span.count)

    @property
    def failure(self) -> str | None:
        """Why the file refuses bytes, while it holds less than was written (else None)."""
        return self._failure if self._backlog.data else None

    @property
    def closed(self) -> bool:
        return self._closed

    def add_topic(self, name: str, type: str,
                  offered_qos_profiles: str | Sequence[Mapping[str, Any]] | None = (),
                  type_hash: str | None = None, definition: tuple[str, str] | None = None) -> None:
        """Register a topic (an MCAP channel; its type's schema the first time the type is seen).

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
            raise BagError(f'topic {name}: the type must be a non-empty string like pkg/msg/Type, '
                           f'not {type!r}')
        try:
            type = definitions.normalize_type_name(type)
        except definitions.DefinitionNotFoundError:
            # a recovered bag may name its types otherwise; keep them as they are
            pass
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
        if not isinstance(type_hash, str) or not TYPE_HASH.match(type_hash):
            raise BagError(f'topic {name}: type hash {type_hash!r} is not RIHS01_<64 hex digits>')
        encoding, text = definition
        if type not in self._schemas:
            data = text.encode('utf-8')
            self._schemas[type] = self._writer.register_schema(type, encoding, data)
            self._chunk_bytes += 9 + 2 + 12 + len(type) + len(encoding) + len(data)
        metadata = {'offered_qos_profiles': dump_yaml(profiles).strip(),
                    'topic_type_hash': type_hash}
        self._channels[name] = self._writer.register_channel(name, SERIALIZATION_FORMAT,
                                                             self._schemas[type],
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
        if isinstance(sequence, bool) or not isinstance(sequence,
                                                        int) or not 0 <= sequence < 2**32:
            raise BagError(f'topic {topic}: sequence must be an integer in [0, 2**32)')
        if len(self._backlog.data) >= self.max_backlog:
            # held without bound, a full disk would end in the recorder running out of memory
            self._count_not_written(topic, 1)
            raise BagError(f'{self.path}: message on {topic} not written: the file refuses '
                           f'bytes ({self._failure}) and {len(self._backlog.data)} bytes already '
                           f'wait for it')
        if not self._pending_span.count:
            self._chunk_started = time.monotonic()
        self._writer.add_message(channel, log_time_ns, bytes(data),
                                 log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence)
        self._pending[topic] += 1
        self._pending_span.add(log_time_ns)
        self._chunk_bytes += 31 + len(data)
        if self._chunk_bytes >= self.chunk_size:
            self._finish_chunk()
        # a refusing file is said by poll() and flush(): this message is taken all the same
        self._tick()

    def refuse(self, topic: str, type: str, reason: str, counted: bool = True) -> None:
        """Say in the bag that messages of ``type`` on ``topic`` are not recorded, and why.

        The bag lists it in custom_data (:data:`~.format.NOT_RECORDED_KEY`) from the next
        metadata.yaml on; :meth:`count_refused` counts the messages refused (``counted``: the
        caller will count them; else the count is unknown). Refusing again changes nothing, but
        that ``counted`` False makes the count unknown with the new reason (the caller could not
        count them after all).
        """
        self._check_open()
        entry = self._not_recorded.get((topic, type))
        if entry is None:
            self._not_recorded[(topic, type)] = NotRecorded(topic, type, reason,
                                                            0 if counted else None)
        elif not counted:
            entry.reason, entry.messages = reason, None

    def count_refused(self, topic: str, type: str, messages: int = 1) -> None:
        """Count ``messages`` more of a refused (topic, type) (:meth:`refuse` first)."""
        entry = self._not_recorded.get((topic, type))
        if entry is None:
            raise BagError(f'{topic} {type} has not been refused')
        entry.messages = (entry.messages or 0) + messages

    def count_lost(self, topic: str, messages: int, reason: str) -> None:
        """Count ``messages`` of a recorded topic lost before they reached :meth:`write`.

        They are listed in custom_data (:data:`~.format.NOT_RECORDED_KEY`) with the first
        ``reason`` given for the topic.
        """
        if topic not in self._topics:
            raise BagError(f'topic {topic!r} has not been added to the bag')
        entry = self._lost.get(topic)
        if entry is None:
            entry = self._lost[topic] = NotRecorded(topic, self._topics[topic].type, reason, 0)
        entry.messages = (entry.messages or 0) + messages

    @property
    def not_recorded(self) -> list[NotRecorded]:
        """All :meth:`refuse` listed, what was lost and what the file refused, with counts."""
        return [dataclasses.replace(entry) for entry in self._refusals()]

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add an MCAP Metadata record (the ``rosbag2`` one is written by :meth:`close`)."""
        self._check_open()
        self._finish_chunk()
        self._writer.add_metadata(name, dict(data))
        self._push_or_raise()

    def flush(self) -> None:
        """Finish the chunk being filled and hand it, with its indexes, to the file.

        Raises BagError if the file refuses part of it; what it refused waits in memory and is
        offered again by the next :meth:`write`, :meth:`poll` or :meth:`flush`.
        """
        self._check_open()
        self._finish_chunk()
        self._push_or_raise()

    def poll(self) -> None:
        """Finish a chunk older than ``flush_period``; rewrite metadata.yaml when it is due.

        It is due when ``metadata_period`` is up. Raises BagError while the file refuses bytes
        (they wait in memory and are offered again) or metadata.yaml cannot be written.
        """
        self._check_open()
        self._tick()
        if self.failure is not None:
            raise BagError(self._failure_message())
        if self._metadata_failure is not None:
            raise BagError(self._metadata_failure)

    def close(self) -> Path:
        """Finish the file and write metadata.yaml; returns the bag directory.

        Finishing writes the last chunk, the ``rosbag2`` metadata record, the summary and the
        footer. Closing twice does nothing. If the file still refuses bytes (after
        ``CLOSE_RETRIES`` tries), it is left cut short at the last byte it took, metadata.yaml
        states the messages of its whole chunks (what :func:`~.recovery.recover` keeps) and lists
        the rest as not written, and BagError says that the bag needs a recover.
        """
        if self._closed:
            return self.directory
        problem = unsynced = None
        try:
            self._finish_chunk()
            # the record describes the file as it is once whole; if it never is, recover rewrites
            self._writer.add_metadata('rosbag2',
                                      {'serialized_metadata': dump_yaml(self._information(True))})
            self._writer.finish()
            for attempt in range(CLOSE_RETRIES):
                if attempt:
                    self._release_reserve()
                    time.sleep(RETRY_PERIOD)
                if self._push():
                    break
            else:
                problem = self._failure
            if problem is None:
                self._on_disk.update(self._topics)     # the summary lists every channel
                try:
                    os.fsync(self._file.fileno())
                except OSError as exc:
                    unsynced = exc.strerror or str(exc)
        finally:
            self._closed = True
            with contextlib.suppress(OSError):
                self._file.close()
        if problem is not None:
            for chunk in self._unwritten:
                for topic, count in chunk.counts.items():
                    self._count_not_written(topic, count)
            self._unwritten.clear()
        try:
            write_metadata(self.directory, self._information())
        except OSError:
            self._release_reserve()
            with self._io('write metadata.yaml of'):
                write_metadata(self.directory, self._information())
        finally:
            self._release_reserve()
        if problem is not None:
            raise BagError(f'{self.path}: cannot finish the bag: {problem}; the file holds '
                           f'{self._span.count} message(s) in whole chunks (metadata.yaml states '
                           f'them) and lacks its summary: run iprompt-bag recover on it')
        if unsynced is not None:
            raise BagError(f'{self.path}: the bag is written but cannot be synced to the disk: '
                           f'{unsynced}')
        return self.directory

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _io(self, action: str) -> Iterator[None]:
        """Re-raise OSError (a full disk, a removed directory) as BagError naming the file."""
        try:
            yield
        except OSError as exc:
            raise BagError(f'{self.path}: cannot {action} the bag: '
                           f'{exc.strerror or exc}') from None

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f'{self.path}: the bag is closed')

    def _information(self, once_whole: bool = False) -> dict[str, Any]:
        """metadata.yaml: what the file holds; ``once_whole``: with what still waits for it."""
        topics = {name: dataclasses.replace(info) for name, info in self._topics.items()}
        span = dataclasses.replace(self._span)
        listed = set(self._on_disk)
        if once_whole:
            listed.update(self._topics)
            for chunk in self._unwritten:
                for topic, count in chunk.counts.items():
                    topics[topic].message_count += count
                span.merge(chunk.span)
        custom_data = self.custom_data
        refusals = self._refusals()
        if refusals:
            custom_data = {**(custom_data or {}), NOT_RECORDED_KEY: encode_not_recorded(refusals)}
        return bag_metadata(self.file_name, [info for name, info in topics.items()
                                             if name in listed], span, custom_data)

    def _release_reserve(self) -> None:
        with contextlib.suppress(OSError):
            self._reserve.unlink(missing_ok=True)

    def _refusals(self) -> list[NotRecorded]:
        return [*self._not_recorded.values(), *self._lost.values(), *self._not_written.values()]

    def _count_not_written(self, topic: str, count: int) -> None:
        entry = self._not_written.get(topic)
        if entry is None:
            entry = self._not_written[topic] = NotRecorded(
                topic, self._topics[topic].type,
                f'not written: the file refused bytes ({self._failure or "unknown error"})', 0)
        entry.messages = (entry.messages or 0) + count

    def _finish_chunk(self) -> None:
        """Finish the chunk being filled into the backlog (which cannot fail for want of disk)."""
        if not self._pending_span.count:
            return
        self._backlog.marks = []
        self._writer.flush()
        marks, self._backlog.marks = self._backlog.marks, None
        # the Chunk record is the first record the Writer writes for it (its message indexes
        # follow): recover keeps the messages of a whole Chunk record, so they are in the file then
        self._unwritten.append(_Chunk(marks[0] if marks else self._backlog.offset,
                                      {t: n for t, n in self._pending.items() if n},
                                      self._pending_span, frozenset(self._topics)))
        self._pending = dict.fromkeys(self._pending, 0)
        self._pending_span = Span()
        self._chunk_bytes = 0
        self._settle()

    def _push(self) -> bool:
        """Hand the backlog to the file; False if the file refused part of it (kept for later)."""
        data = self._backlog.data
        try:
            while data:
                taken = self._file.write(data[:WRITE_BLOCK])
                if not taken:
                    raise OSError('the file took no bytes')
                del data[:taken]
        except OSError as exc:
            self.write_errors += 1
            self._failure = exc.strerror or str(exc)
            self._retry_at = time.monotonic() + RETRY_PERIOD
            return False
        finally:
            self._settle()
        self._failure = None
        return True

    def _push_or_raise(self) -> None:
        if not self._push():
            raise BagError(self._failure_message())

    def _settle(self) -> None:
        """Count the chunks the file now holds whole as written."""
        in_file = self._backlog.offset - len(self._backlog.data)
        while self._unwritten and self._unwritten[0].end <= in_file:
            chunk = self._unwritten.popleft()
            for topic, count in chunk.counts.items():
                self._topics[topic].message_count += count
            self._span.merge(chunk.span)
            self._on_disk.update(chunk.topics)

    def _tick(self) -> None:
        """Finish an old chunk; offer the backlog again and rewrite metadata.yaml when due."""
        now = time.monotonic()
        if (self.flush_period and self._pending_span.count
                and now - self._chunk_started >= self.flush_period):
            self._finish_chunk()
        if self._backlog.data and (self._failure is None or now >= self._retry_at):
            self._push()
        if self.metadata_period and now - self._metadata_written >= self.metadata_period:
            self._write_metadata()

    def _failure_message(self) -> str:
        waiting = sum(c.span.count for c in self._unwritten)
        return (f'{self.path}: cannot write the bag: {self._failure}; '
                f'{len(self._backlog.data)} byte(s) ({waiting} message(s) of whole chunks) wait '
                f'in memory for the file, {self._span.count} message(s) are in it')

    def _write_metadata(self) -> None:
        # the time is taken first: a metadata.yaml the disk refuses is tried again a period later
        self._metadata_written = time.monotonic()
        try:
            write_metadata(self.directory, self._information())
        except OSError as exc:
            self._metadata_failure = (f'{self.directory}: cannot write metadata.yaml: '
                                      f'{exc.strerror or exc}')
        else:
            self._metadata_failure = None
