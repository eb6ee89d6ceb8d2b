"""The rosbag2 (Jazzy) bag format: constants, the QoS profiles and ``metadata.yaml``; no ROS.

Layout (what ``ros2 bag record -s mcap`` writes in Jazzy)
---------------------------------------------------------
A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``
(``rosbag2_bagfile_information`` version 9). In the MCAP: profile ``ros2``; one schema per type,
named ``pkg/msg/Type``, encoding ``ros2msg``, data the full definition text (:mod:`.definitions`);
one channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (the YAML list
of the publishers' QoS) and ``topic_type_hash`` (RIHS01); a Message per sample with ``log_time`` =
receive time and ``publish_time`` = send time (ns); at close a Metadata record ``rosbag2`` whose
``serialized_metadata`` is the same YAML as ``metadata.yaml`` (without its top-level key).

One type per topic
------------------
rosbag2 records a topic with one type: its writer keys topics by name
(``rosbag2_cpp/writers/sequential_writer.cpp``, ``create_topic``: a second one of the same name
is ignored), its MCAP storage does too (``rosbag2_storage_mcap/src/mcap_storage.cpp``: "Topic
with name ... already exist!"), a bag message names its topic and not its type, and its recorder
does not subscribe to a topic the graph shows with several types
(``rosbag2_transport/src/rosbag2_transport/topic_filter.cpp``, ``has_single_type``). What a
recorder refuses for that reason (or any other) is listed in ``custom_data`` under
:data:`NOT_RECORDED_KEY` (:class:`NotRecorded`), so that the bag says so.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml
from mcap.writer import CompressionType

from iprompt_ros import __version__ as _package_version
from iprompt_ros.config.bounded_yaml import YamlLimitError, YamlLimits, load_yaml, load_yaml_file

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
METADATA_LIMITS = YamlLimits(max_bytes=16 << 20, max_depth=32, max_aliases=1000,
                             max_nodes=2_000_000)
QOS_LIMITS = YamlLimits(max_bytes=1 << 20, max_depth=16, max_aliases=100, max_nodes=100_000)
TYPE_HASH = re.compile(r'^(RIHS01_[0-9a-f]{64})?$')
COMPRESSION = {None: CompressionType.NONE, '': CompressionType.NONE, 'none': CompressionType.NONE,
               'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}

# rmw's enum values -> the names rosbag2 writes from metadata version 9 on.
QOS_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
                   4: 'unknown', 5: 'best_available'},
}
_QOS_TIMES = ('deadline', 'lifespan', 'liveliness_lease_duration')
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
            'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


class BagError(Exception):
    """A bag cannot be written, read or recovered.

    The message says which file and why, in one line.
    """


# --------------------------------------------------------------------------------------------- QoS

def qos_time(nanoseconds: int) -> dict[str, int]:
    """``{sec, nsec}`` of a duration in ns, the way rosbag2 writes rmw_time_t.

    Infinite is 2**63 - 1 ns.
    """
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_profile(history: str | int = 'unknown', depth: int = 0,
                reliability: str | int = 'reliable',
                durability: str | int = 'volatile', deadline_ns: int = INFINITE_NS,
                lifespan_ns: int = INFINITE_NS, liveliness: str | int = 'automatic',
                liveliness_lease_duration_ns: int = INFINITE_NS,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One entry of ``offered_qos_profiles``, in the form of metadata version 9.

    That form names the policies and gives times as sec/nsec. Policies may be given as rmw enum
    values (ints) or names (``keep_last``, ``best_effort``, ...).
    """
    profile = {'history': history, 'depth': depth, 'reliability': reliability,
               'durability': durability, 'deadline': qos_time(deadline_ns),
               'lifespan': qos_time(lifespan_ns), 'liveliness': liveliness,
               'liveliness_lease_duration': qos_time(liveliness_lease_duration_ns),
               'avoid_ros_namespace_conventions': avoid_ros_namespace_conventions}
    return normalize_qos_profiles([profile])[0]


def normalize_qos_profiles(
        profiles: str | Sequence[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    """Return a list of QoS dicts in rosbag2's version-9 form.

    The profiles are given as a YAML string (as stored in a channel's metadata or written by older
    rosbag2 with ints), a list of dicts, or None / ``''`` (no profiles).
    """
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
        raise BagError(f'offered_qos_profiles must be a list of QoS profiles, not '
                       f'{type(profiles).__name__}')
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
                    raise BagError(f'offered_qos_profiles[{index}].{key} must be a name or an rmw '
                                   f'value')
                value = (QOS_NAMES[key].get(value, 'unknown') if isinstance(value, int)
                         else value.lower())
                if value not in QOS_NAMES[key].values():
                    raise BagError(f'offered_qos_profiles[{index}].{key}: unknown policy '
                                   f'{value!r}')
            elif key in _QOS_TIMES:
                if not (isinstance(value, Mapping) and isinstance(value.get('sec'), int)
                        and isinstance(value.get('nsec'), int)):
                    raise BagError(f'offered_qos_profiles[{index}].{key} must be {{sec: int, '
                                   f'nsec: int}}')
                value = {'sec': value['sec'], 'nsec': value['nsec']}
            elif key == 'depth':
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise BagError(f'offered_qos_profiles[{index}].depth must be an integer >= 0')
            else:
                value = bool(value)
            entry[key] = value
        result.append(entry)
    return result


# --------------------------------------------------------------------------------- not recorded

#: custom_data's key for what the recorder refused (a JSON list of :class:`NotRecorded`).
NOT_RECORDED_KEY = 'not_recorded'


@dataclass
class NotRecorded:
    """Messages of one type on one topic that the recorder did not write, and why.

    ``messages`` counts those it received and refused; None: not counted (it never subscribed).
    """

    topic: str
    type: str
    reason: str
    messages: int | None = None

    def describe(self) -> str:
        count = 'not counted' if self.messages is None else f'{self.messages} message(s)'
        return f'{self.topic} {self.type or "(no type)"}: {count}, {self.reason}'


def encode_not_recorded(entries: Sequence[NotRecorded]) -> str:
    """Return the custom_data value listing ``entries`` (JSON: a string, as custom_data holds)."""
    return json.dumps([{'topic': e.topic, 'type': e.type, 'messages': e.messages,
                        'reason': e.reason} for e in entries], separators=(',', ':'))


def decode_not_recorded(text: str) -> list[NotRecorded]:
    """Return the entries of a custom_data value made by :func:`encode_not_recorded`.

    Raises
    ------
    BagError
        The value is not such a list (a damaged or foreign metadata.yaml).
    """
    try:
        data = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise BagError(f'custom_data {NOT_RECORDED_KEY} is not JSON: {exc}') from None
    if not isinstance(data, list):
        raise BagError(f'custom_data {NOT_RECORDED_KEY} is not a list')
    entries = []
    for index, item in enumerate(data):
        messages = item.get('messages') if isinstance(item, dict) else None
        counted = messages is None or (isinstance(messages, int)
                                       and not isinstance(messages, bool) and messages >= 0)
        if (not isinstance(item, dict) or not counted
                or not all(isinstance(item.get(k), str) for k in ('topic', 'type', 'reason'))):
            raise BagError(f'custom_data {NOT_RECORDED_KEY}[{index}] is not '
                           '{topic, type, reason, messages}')
        entries.append(NotRecorded(item['topic'], item['type'], item['reason'], messages))
    return entries


# ---------------------------------------------------------------------------------- metadata YAML

class _Dumper(yaml.SafeDumper):
    """Block style with indented sequences and ``~`` for null, close to yaml-cpp's output."""

    def increase_indent(self, flow: bool = False,
                        indentless: bool = False) -> None:  # noqa: ARG002
        super().increase_indent(flow, False)


_Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1_000_000)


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
class Span:
    """Count and log-time range of a set of messages."""

    count: int = 0
    start: int = EMPTY_START_NS
    end: int = 0

    def add(self, log_time: int) -> None:
        self.count += 1
        self.start = min(self.start, log_time)
        self.end = max(self.end, log_time)

    def merge(self, other: Span) -> None:
        self.count += other.count
        self.start = min(self.start, other.start)
        self.end = max(self.end, other.end)

    @property
    def duration(self) -> int:
        return self.end - self.start if self.count else 0


def bag_metadata(file_name: str, topics: Sequence[TopicInfo], span: Span,
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` of a one-file bag (metadata version 9)."""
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
    temporary.write_text(dump_yaml({'rosbag2_bagfile_information': dict(information)}),
                         encoding='utf-8')
    os.replace(temporary, path)
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag directory or metadata.yaml path.

    The file is read within bounds (a regular file of at most 16 MiB, nesting, aliases): a damaged
    or hostile metadata.yaml is a BagError in one line, never a hang or a crash.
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
