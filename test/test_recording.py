"""Bags without ROS publishers.

The tests cover the writer's files read back by mcap_ros2 and rosbags, rosbag2's definition texts
and hashes, metadata.yaml while and after writing, recovery of truncated files, and the
``iprompt-bag`` command line on good and bad input.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tracemalloc
import warnings
from pathlib import Path

import pytest
import yaml

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray, Vector3  # noqa: E402
from helpers.bags import chunk_indexes, flip_bit, foreign_mcap, key  # noqa: E402
from helpers.full_disk import FullDisk  # noqa: E402
from iprompt_msgs.msg import Neighbour, PlanReport, Push  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import Writer as McapWriter  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from iprompt_ros.bag import (MAGIC, BagError, BagWriter, bag_info, definitions,  # noqa: E402
                             iter_raw_messages, normalize_qos_profiles, qos_profile, read_metadata,
                             recover)
from iprompt_ros.bag import writer as writer_module  # noqa: E402
from iprompt_ros.cli import bag as bag_tool  # noqa: E402

from helpers.optional import require  # noqa: E402

require('rosbags')
require('mcap_ros2')
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import Reader as Rosbag2Reader  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter('ignore', DeprecationWarning)     # mcap_ros2.reader warns about itself
    from mcap_ros2.reader import read_ros2_messages  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TYPES = {'/fruits/ripe': ('geometry_msgs/msg/PoseArray', PoseArray),
         '/planned_trajectory': ('trajectory_msgs/msg/JointTrajectory', JointTrajectory),
         '/planner_node/plan_report': ('iprompt_msgs/msg/PlanReport', PlanReport),
         '/clock': ('rosgraph_msgs/msg/Clock', Clock)}
LATCHED = qos_profile(
    history='unknown', depth=0, reliability='reliable', durability='transient_local'
)
VOLATILE = qos_profile(
    history='unknown', depth=0, reliability='best_effort', durability='volatile'
)


def exact_cdr(message) -> bytes:
    """Serialise with rclpy and cut to the real CDR length.

    On rmw_fastrtps ``serialize_message`` returns a buffer of the estimated size with junk after
    the message; the real message ends where the shortest prefix still deserialises to the same
    message.
    """
    data = serialize_message(message)
    kind = type(message)

    def same(length: int) -> bool:
        try:
            return deserialize_message(data[:length], kind) == message
        except Exception:  # noqa: BLE001 - a too-short buffer fails inside Fast CDR
            return False

    length = len(data)
    while length > 4 and same(length - 1):
        length -= 1
    assert deserialize_message(data[:length], kind) == message
    return data[:length]


def sample(topic: str, i: int):
    """Return the i-th message of a topic, each one different."""
    if topic == '/fruits/ripe':
        m = PoseArray()
        m.header.frame_id = f'ripe {i}'
        m.header.stamp = Time(sec=i, nanosec=7)
        m.poses = [Pose() for _ in range(i % 4)]
        for k, pose in enumerate(m.poses):
            pose.position.x, pose.orientation.w = float(i + k), 1.0
        return m
    if topic == '/planned_trajectory':
        m = JointTrajectory(joint_names=['z', 'theta_1', 'theta_2'])
        m.header.frame_id = f'traj {i}'
        m.points = [JointTrajectoryPoint(positions=[0.1 * i, 0.2, 0.3]) for _ in range(i % 3 + 1)]
        return m
    if topic == '/planner_node/plan_report':
        return PlanReport(
            target_id=f'report {i}',
            plan_time=i * 1e-3,
            time_scales=[1.0, 1.0 + i],
            neighbours=[
                Neighbour(fruit_id='unripe_0', role=Neighbour.ROLE_BOTTOM, theta_0=0.1 * i)
            ],
            pushes=[Push(fruit_id='unripe_0', direction=Vector3(x=-1.0))] * (i % 2),
        )
    return Clock(clock=Time(sec=1000 + i, nanosec=i))


def write_sample_bag(
    directory: Path, count: int = 40, **options
) -> list[tuple[str, int, bytes, object]]:
    """Return a bag of ``count`` messages round-robin over TYPES.

    Returns (topic, log time, data, message).
    """
    written = []
    with BagWriter(directory, **options) as writer:
        for topic, (type_name, _) in TYPES.items():
            writer.add_topic(
                topic, type_name, [LATCHED if topic == '/planned_trajectory' else VOLATILE]
            )
        for i in range(count):
            topic = list(TYPES)[i % len(TYPES)]
            message = sample(topic, i)
            data = exact_cdr(message)
            log_time = 1_700_000_000_000_000_000 + i * 1_000_000
            writer.write(topic, data, log_time, log_time - 500)
            written.append((topic, log_time, data, message))
    return written


def read_everywhere(directory: Path) -> dict[str, list]:
    """Return the messages of a bag as each reader sees them.

    Each is (topic, log time, key), in the reader's order.
    """
    mcap_file = next(directory.glob('*.mcap'))
    result = {'mcap_ros2': [(m.channel.topic, m.log_time_ns, key(m.channel.topic, m.ros_msg))
                            for m in read_ros2_messages(str(mcap_file))]}
    with Rosbag2Reader(directory) as reader:
        result['rosbags'] = [
            (c.topic, t, key(c.topic, deserialize_message(raw, TYPES[c.topic][1])))
            for c, t, raw in reader.messages()
        ]
        result['rosbags_counts'] = {c.topic: c.msgcount for c in reader.connections}
    with AnyReader([directory]) as reader:
        result['anyreader'] = [(c.topic, t, key(c.topic, reader.deserialize(raw, c.msgtype)))
                               for c, t, raw in reader.messages()]
    return result


def metadata_counts(directory: Path) -> dict[str, int]:
    info = read_metadata(directory)
    return {
        t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']
    }


# ------------------------------------------------------------------------------------- definitions

def test_definition_text_is_rosbag2s_concatenation():
    text = definitions.definition_text('geometry_msgs/msg/PoseArray')
    own = (definitions.package_share('geometry_msgs') / 'msg' / 'PoseArray.msg').read_text()
    assert text.startswith(own)
    separator = '\n' + '=' * 80 + '\nMSG: '
    parts = text.split(separator)
    # depth first, each text's dependencies sorted, each type once
    assert [p.split('\n', 1)[0] for p in parts[1:]] == [
        'geometry_msgs/Pose',
        'geometry_msgs/Point',
        'geometry_msgs/Quaternion',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ]
    header = (definitions.package_share('std_msgs') / 'msg' / 'Header.msg').read_text()
    assert parts[4] == 'std_msgs/Header\n' + header


@pytest.mark.parametrize('type_name', [t for t, _ in TYPES.values()]
                         + ['sensor_msgs/msg/JointState', 'visualization_msgs/msg/MarkerArray',
                            'action_msgs/msg/GoalStatusArray'])
def test_type_hash_from_json_matches_the_text(type_name):
    found = definitions.message_definition(type_name)
    assert found.type_hash.startswith('RIHS01_') and len(found.type_hash) == 7 + 64
    store = get_typestore(Stores.EMPTY)           # an independent hash of the text we embed
    store.register(get_types_from_msg(found.text, type_name))
    assert store.hash_rihs01(type_name) == found.type_hash


def test_action_feedback_message_definition():
    try:
        found = definitions.message_definition(
            'control_msgs/action/FollowJointTrajectory_FeedbackMessage'
        )
    except definitions.DefinitionNotFoundError:
        pytest.skip('control_msgs is not installed')
    assert found.text.startswith(
        'unique_identifier_msgs/UUID goal_id\nFollowJointTrajectory_Feedback feedback\n'
    )
    assert 'MSG: control_msgs/action/FollowJointTrajectory_Feedback\n' in found.text
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(found.text, found.type_name))
    assert store.hash_rihs01(found.type_name) == found.type_hash


@pytest.mark.parametrize('type_name, message', [('no_such_pkg/msg/X', 'no_such_pkg'),
                                                ('geometry_msgs/msg/NoSuchType', 'NoSuchType.msg'),
                                                ('not a type', 'not a ROS 2 type name')])
def test_unknown_types_are_named_in_the_error(type_name, message):
    with pytest.raises(definitions.DefinitionNotFoundError, match=message):
        definitions.message_definition(type_name)


# ---------------------------------------------------------------------------------------- writer

@pytest.mark.parametrize('compression', [None, 'zstd', 'lz4'])
def test_round_trip_with_mcap_ros2_and_rosbags(tmp_path, compression):
    directory = tmp_path / 'run_bag'
    written = write_sample_bag(directory, count=60, chunk_size=600, compression=compression)
    expected = [(topic, t, key(topic, m)) for topic, t, _, m in written]
    seen = read_everywhere(directory)
    for reader in ('mcap_ros2', 'rosbags', 'anyreader'):
        assert seen[reader] == expected, reader
    # the stored bytes are exactly what was written
    assert [(m.topic, m.data) for m in iter_raw_messages(directory)] == [
        (t, d) for t, _, d, _ in written
    ]

    counts = {topic: sum(1 for w in written if w[0] == topic) for topic in TYPES}
    assert metadata_counts(directory) == counts == seen['rosbags_counts']
    info = read_metadata(directory)
    assert (
        info['version'] == 9
        and info['storage_identifier'] == 'mcap'
        and info['ros_distro'] == 'jazzy'
    )
    assert info['message_count'] == 60
    assert info['starting_time']['nanoseconds_since_epoch'] == written[0][1]
    assert info['duration']['nanoseconds'] == written[-1][1] - written[0][1]
    assert (
        info['relative_file_paths'] == ['run_bag_0.mcap']
        and info['files'][0]['message_count'] == 60
    )
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert meta['serialization_format'] == 'cdr'
        assert (
            isinstance(meta['offered_qos_profiles'], list)
            and len(meta['offered_qos_profiles']) == 1
        )
        assert meta['type_description_hash'] == definitions.type_hash(meta['type'])

    with open(directory / 'run_bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == 'ros2' and 'mcap-python' in header.library
    assert summary.statistics.message_count == 60 and summary.statistics.chunk_count > 5
    assert sorted(s.name for s in summary.schemas.values()) == sorted(t for t, _ in TYPES.values())
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    for channel in summary.channels.values():
        assert channel.message_encoding == 'cdr'
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        expected_durability = (
            'transient_local' if channel.topic == '/planned_trajectory' else 'volatile'
        )
        assert profiles[0]['durability'] == expected_durability
    assert yaml.safe_load(records['rosbag2']['serialized_metadata']) == info


def test_metadata_yaml_describes_what_reached_the_file(tmp_path):
    directory = tmp_path / 'bag'
    writer = BagWriter(directory, chunk_size=10_000, flush_period=None, metadata_period=1e-9)
    assert read_metadata(directory)['message_count'] == 0
    writer.add_topic('/fruits/ripe', 'geometry_msgs/msg/PoseArray', [VOLATILE])
    data = exact_cdr(sample('/fruits/ripe', 3))
    for i in range(5):
        writer.write('/fruits/ripe', data, 10 + i)
    # all still in the unfinished chunk
    assert read_metadata(directory)['message_count'] == 0
    assert read_metadata(directory)['topics_with_message_count'] == []
    writer.flush()
    writer.write('/fruits/ripe', data, 20)                          # rewrites metadata.yaml
    assert metadata_counts(directory) == {'/fruits/ripe': 5}
    writer.close()
    assert metadata_counts(directory) == {'/fruits/ripe': 6}


def test_flush_period_finishes_an_old_chunk(tmp_path):
    writer = BagWriter(
        tmp_path / 'bag', chunk_size=1 << 20, flush_period=1e-9, metadata_period=1e-9
    )
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [])
    writer.write('/clock', exact_cdr(sample('/clock', 1)), 5)
    writer.poll()
    assert metadata_counts(tmp_path / 'bag') == {'/clock': 1}
    writer.close()


def test_memory_stays_bounded_over_many_chunks(tmp_path):
    data = exact_cdr(Clock(clock=Time(sec=1)))
    # a Clock followed by bytes a reader ignores: 4 kB per message
    payload = data + bytes(4000)
    tracemalloc.start()
    try:
        writer = BagWriter(
            tmp_path / 'bag', chunk_size=64 * 1024, flush_period=None, metadata_period=None
        )
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [])
        base = tracemalloc.get_traced_memory()[0]
        for i in range(5000):              # 20 MB in about 300 chunks
            writer.write('/clock', payload, i)
        grown = tracemalloc.get_traced_memory()[0] - base
        writer.close()
    finally:
        tracemalloc.stop()
    assert (tmp_path / 'bag' / 'bag_0.mcap').stat().st_size > 20_000_000
    assert grown < 2_000_000, f'{grown} bytes kept for 20 MB written'


@pytest.mark.parametrize(
    'action, message',
    [
        (lambda w: w.write('/unknown', b'\x00\x01\x00\x00', 1), 'has not been added'),
        (lambda w: w.write('/clock', b'\x00', 1), '4-byte header'),
        (lambda w: w.write('/clock', b'\x00\x01\x00\x00' + bytes(8), -1), 'log_time_ns'),
        (lambda w: w.add_topic('/clock', 'std_msgs/msg/String', []), 'was added as'),
        (lambda w: w.add_topic('/x', 'no_pkg/msg/Nothing', []), 'no_pkg'),
        (
            lambda w: w.add_topic('/x', 'rosgraph_msgs/msg/Clock', [{'history': 'keep_last'}]),
            'lacks depth',
        ),
        (lambda w: w.add_topic('/x', 'rosgraph_msgs/msg/Clock', 'not: [valid'), 'not YAML'),
        (
            lambda w: w.add_topic('/x', 'rosgraph_msgs/msg/Clock', [], type_hash='md5:abc'),
            'RIHS01',
        ),
    ],
)
def test_writer_rejects_bad_input(tmp_path, action, message):
    with BagWriter(tmp_path / 'bag') as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [])
        with pytest.raises(BagError, match=message):
            action(writer)


def test_writer_refuses_an_existing_bag_and_bad_options(tmp_path):
    write_sample_bag(tmp_path / 'bag', count=4)
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'bag')
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'other', compression='bz2')
    with pytest.raises(BagError, match='chunk_size'):
        BagWriter(tmp_path / 'other', chunk_size=0)


def test_qos_profiles_accept_rosbag2_v8_integers_and_yaml():
    v8 = (
        '- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline: {sec: '
        '9223372036, nsec: 854775807}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n  '
        'liveliness_lease_duration: {sec: 1, nsec: 5}\n  avoid_ros_namespace_conventions: false\n'
    )
    (profile,) = normalize_qos_profiles(v8)
    assert profile['history'] == 'unknown' and profile['reliability'] == 'reliable'
    assert profile['durability'] == 'transient_local' and profile['liveliness'] == 'automatic'
    assert profile['liveliness_lease_duration'] == {'sec': 1, 'nsec': 5}
    assert normalize_qos_profiles('') == [] and normalize_qos_profiles(None) == []


# -------------------------------------------------------------------------------------- recovery

def write_with_known_chunks(directory: Path, per_chunk: int = 5, chunks: int = 6):
    """Return a bag whose chunks end at known messages: (written, file sizes after each chunk)."""
    writer = BagWriter(directory, chunk_size=1 << 30, flush_period=None, metadata_period=None)
    for topic, (type_name, _) in TYPES.items():
        writer.add_topic(topic, type_name, [VOLATILE])
    written, sizes = [], []
    for i in range(per_chunk * chunks):
        topic = list(TYPES)[i % len(TYPES)]
        message = sample(topic, i)
        writer.write(topic, exact_cdr(message), 1000 + i)
        written.append((topic, 1000 + i, key(topic, message)))
        if (i + 1) % per_chunk == 0:
            writer.flush()
            sizes.append(writer.path.stat().st_size)
    return writer, written, sizes


@pytest.mark.parametrize('cut', ['inside chunk 4', 'at end of chunk 4', 'inside the summary'])
def test_recover_keeps_every_complete_chunk(tmp_path, cut):
    source = tmp_path / 'source'
    writer, written, sizes = write_with_known_chunks(source)
    writer.close()
    data = (source / 'source_0.mcap').read_bytes()
    kept = {'inside chunk 4': 3, 'at end of chunk 4': 4, 'inside the summary': 6}[cut]
    length = {'inside chunk 4': (sizes[2] + sizes[3]) // 2, 'at end of chunk 4': sizes[3],
              'inside the summary': len(data) - 20}[cut]
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'source_0.mcap').write_bytes(data[:length])
    report = recover(bag)
    assert not report.was_complete and report.messages == 5 * kept
    assert (
        report.backup == bag / 'source_0.mcap.truncated'
        and report.backup.read_bytes() == data[:length]
    )
    seen = read_everywhere(bag)
    for reader in ('mcap_ros2', 'rosbags', 'anyreader'):
        assert seen[reader] == written[:5 * kept], reader
    counts = {topic: sum(1 for w in written[:5 * kept] if w[0] == topic) for topic in TYPES}
    counts = {t: c for t, c in counts.items() if c}
    assert metadata_counts(bag) == counts == seen['rosbags_counts'] == report.topics
    assert read_metadata(bag)['message_count'] == 5 * kept
    # the result is complete: only metadata.yaml is rewritten
    again = recover(bag)
    assert again.was_complete and again.messages == 5 * kept and again.backup is None


def test_recover_an_open_writers_file_after_a_simulated_kill(tmp_path):
    bag = tmp_path / 'bag'
    writer, written, _sizes = write_with_known_chunks(bag)
    # in the unfinished chunk: lost
    writer.write('/clock', exact_cdr(sample('/clock', 999)), 5000)
    copy = tmp_path / 'killed'
    # what a SIGKILL leaves: chunks and metadata.yaml so far
    shutil.copytree(bag, copy)
    writer.close()
    report = recover(copy)
    assert report.messages == len(written) and report.dropped_bytes == 0
    assert read_everywhere(copy)['rosbags'] == written


def test_recover_keeps_original_qos_hashes_and_compression(tmp_path):
    source = tmp_path / 'source'
    write_sample_bag(source, count=12, chunk_size=200, compression='zstd')
    data = (source / 'source_0.mcap').read_bytes()
    (source / 'source_0.mcap').write_bytes(data[:len(data) // 2])
    before = {t['topic_metadata']['name']: t['topic_metadata'] for t in
              read_metadata(source)['topics_with_message_count']}
    recover(source / 'source_0.mcap')
    after = {t['topic_metadata']['name']: t['topic_metadata'] for t in
             read_metadata(source)['topics_with_message_count']}
    assert after and all(after[name] == before[name] for name in after)
    with open(source / 'source_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {'zstd'}


# ------------------------------------------------------------------------------------- full disk

@pytest.fixture
def full_disk(monkeypatch) -> list[FullDisk]:
    """Every bag file the writer opens is on a FullDisk (the list holds them)."""
    disks: list[FullDisk] = []

    def opener(path, *args, **kwargs):
        file = open(path, *args, **kwargs)
        if not str(path).endswith('.mcap'):
            return file
        disks.append(FullDisk(file))
        return disks[-1]
    monkeypatch.setattr(writer_module, 'open', opener, raising=False)
    return disks


def read_counts(bag: Path) -> dict[str, int]:
    """How many messages each reader reads, and what metadata.yaml and the info command say."""
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        by_mcap = sum(1 for _ in make_reader(stream).iter_messages())
    info = bag_info(bag)
    return {'metadata.yaml': read_metadata(bag)['message_count'], 'mcap': by_mcap,
            'iprompt': sum(1 for _ in iter_raw_messages(bag)), 'info': info.message_count}


@pytest.mark.parametrize('disk', ['has room again', 'stays full'])
def test_a_failed_write_is_not_counted_as_written(tmp_path, full_disk, disk):
    """900 published, 5 write errors: metadata.yaml and the log said 900, the file held 562.

    The file refused chunks, the writer counted them all the same and wrote on after the bytes
    it lost, so the rest of the file was damaged (rosbags and mcap read 550). Now what the file
    refuses waits in memory until it takes it (a disk with room again) and only then counts; a
    disk still full at close leaves a file cut short that metadata.yaml describes and recover
    completes, and the messages it never took are listed as not written.
    """
    bag = tmp_path / 'bag'
    # a disk that stays full: the writer holds 8,000 bytes for it, then refuses messages too
    limit = {'max_backlog': 8000} if disk == 'stays full' else {}
    writer = BagWriter(bag, chunk_size=2000, flush_period=None, metadata_period=None, **limit)
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    file, = full_disk
    errors, published = 0, 900
    for i in range(published):
        if i == 300:
            file.room = 700                  # the disk fills in the middle of a chunk
        if i == 600 and disk == 'has room again':
            file.room = None                 # a log rotated away
        try:
            writer.write('/clock', exact_cdr(sample('/clock', i)), 1000 + i)
            writer.poll()
        except BagError as exc:
            errors += 1
            assert 'No space left on device' in str(exc)
    assert errors and file.refused
    if disk == 'has room again':
        writer.close()
        # everything is in the file, and the file is whole for every reader
        assert read_counts(bag) == dict.fromkeys(['metadata.yaml', 'mcap', 'iprompt', 'info'],
                                                 published)
        assert bag_info(bag).complete and not bag_info(bag).damaged
        assert 'not_recorded' not in (read_metadata(bag)['custom_data'] or {})
        assert [m.ros_msg.clock.sec for m in read_ros2_messages(str(bag / 'bag_0.mcap'))] == [
            1000 + i for i in range(published)]
        return
    with pytest.raises(BagError, match='No space left on device'):
        writer.close()
    metadata = read_metadata(bag)
    info = bag_info(bag)
    in_file = info.message_count
    assert not info.complete and 0 < in_file < published
    # metadata.yaml states what the file holds, the rest is listed as not written
    assert metadata['message_count'] == in_file == metadata_counts(bag)['/clock']
    assert writer.message_count == in_file
    refused = json.loads(metadata['custom_data']['not_recorded'])
    assert [(e['topic'], e['type']) for e in refused] == [('/clock', 'rosgraph_msgs/msg/Clock')]
    assert refused[0]['messages'] == published - in_file
    assert 'No space left on device' in refused[0]['reason']
    # the info command says it needs a recover, which keeps exactly what metadata.yaml stated
    assert bag_tool.main(['info', str(bag)]) == 1
    report = recover(bag)
    assert report.messages == in_file
    assert read_counts(bag) == dict.fromkeys(['metadata.yaml', 'mcap', 'iprompt', 'info'], in_file)


# ------------------------------------------------------------------------------------ command line

def test_info_prints_topics_types_counts_and_duration(tmp_path, capsys):
    write_sample_bag(tmp_path / 'bag', count=8)
    assert bag_tool.main(['info', str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    assert 'complete' in out and 'Messages:     8' in out and 'Duration:     0.007 s' in out
    rows = [line.split() for line in out.splitlines()]
    assert ['/fruits/ripe', 'geometry_msgs/msg/PoseArray', '2'] in rows
    assert ['/clock', 'rosgraph_msgs/msg/Clock', '2'] in rows


def test_info_flags_a_truncated_file(tmp_path, capsys):
    bag = tmp_path / 'bag'
    writer, _, _sizes = write_with_known_chunks(bag)
    assert bag_tool.main(['info', str(bag)]) == 1             # not whole: a script can tell
    out = capsys.readouterr().out
    assert 'TRUNCATED' in out and 'Messages:     30' in out
    assert bag_tool.main(['info', '--allow-damaged', str(bag)]) == 0
    writer.close()


def test_what_the_recorder_refused_is_in_the_bag_and_reported(tmp_path, capsys):
    # A recorder that refuses a topic's messages (rosbag2 records one type per topic) says so in
    # the bag: custom_data lists each (topic, type) with its count, info prints and warns of it,
    # and recover keeps it.
    bag = tmp_path / 'bag'
    with BagWriter(bag, flush_period=None, metadata_period=None,
                   custom_data={'recorder': 'test'}) as writer:
        writer.add_topic('/rt/x', 'std_msgs/msg/String', [VOLATILE])
        for i in range(5):
            writer.write('/rt/x', exact_cdr(String(data=f's{i}')), 1_000 + i)
        writer.refuse('/rt/x', 'std_msgs/msg/Int32', 'published as std_msgs/msg/Int32 after '
                      '/rt/x was recorded as std_msgs/msg/String')
        for _ in range(5):
            writer.count_refused('/rt/x', 'std_msgs/msg/Int32')
        writer.refuse('/other', 'a/msg/B | c/msg/D', 'published with several types',
                      counted=False)
        writer.refuse('/rt/x', 'std_msgs/msg/Int32', 'again')       # changes nothing
        writer.refuse('/late', 'e/msg/F', 'published as e/msg/F')
        writer.count_refused('/late', 'e/msg/F')
        writer.refuse('/late', 'e/msg/F', 'not counted after all', counted=False)
        with pytest.raises(BagError, match='has not been refused'):
            writer.count_refused('/rt/x', 'std_msgs/msg/Bool')
    custom = read_metadata(bag)['custom_data']
    assert custom['recorder'] == 'test'
    assert json.loads(custom['not_recorded']) == [
        {'topic': '/rt/x', 'type': 'std_msgs/msg/Int32', 'messages': 5,
         'reason': 'published as std_msgs/msg/Int32 after /rt/x was recorded as '
                   'std_msgs/msg/String'},
        {'topic': '/other', 'type': 'a/msg/B | c/msg/D', 'messages': None,
         'reason': 'published with several types'},
        {'topic': '/late', 'type': 'e/msg/F', 'messages': None,
         'reason': 'not counted after all'}]
    info = bag_info(bag)
    assert info.complete and not info.damaged and info.message_count == 5
    assert [(e.topic, e.type, e.messages) for e in info.not_recorded] == [
        ('/rt/x', 'std_msgs/msg/Int32', 5), ('/other', 'a/msg/B | c/msg/D', None),
        ('/late', 'e/msg/F', None)]
    assert bag_tool.main(['info', str(bag)]) == 0                # the file itself is whole
    captured = capsys.readouterr()
    assert 'at least 5 message(s) published were not recorded' in captured.err
    rows = [line.split() for line in captured.out.splitlines()]
    assert ['/rt/x', 'std_msgs/msg/String', '5'] in rows
    assert 'Not recorded: 3' in captured.out
    assert any(row[:3] == ['/rt/x', 'std_msgs/msg/Int32', '5'] for row in rows)
    assert any(row[:2] == ['/other', 'a/msg/B'] and '?' in row for row in rows)
    # the MCAP's own copy of the metadata (its rosbag2 record) says the same
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert yaml.safe_load(records['rosbag2']['serialized_metadata'])['custom_data'] == custom
    data = (bag / 'bag_0.mcap').read_bytes()
    (bag / 'bag_0.mcap').write_bytes(data[:len(data) - 100])      # killed: recover keeps the list
    recover(bag)
    assert read_metadata(bag)['custom_data'] == custom
    # a damaged list is a warning, never a failure
    metadata = (bag / 'metadata.yaml').read_text()
    (bag / 'metadata.yaml').write_text(metadata.replace(custom['not_recorded'], '[{topic'))
    assert bag_tool.main(['info', str(bag)]) == 0
    assert 'not_recorded is not JSON' in capsys.readouterr().err


def test_recover_command_reports_counts(tmp_path, capsys):
    source = tmp_path / 'bag'
    write_sample_bag(source, count=20, chunk_size=300)
    data = (source / 'bag_0.mcap').read_bytes()
    (source / 'bag_0.mcap').write_bytes(data[:len(data) * 2 // 3])
    assert bag_tool.main(['recover', str(source)]) == 0
    out = capsys.readouterr().out
    assert 'recovered' in out and 'complete chunk(s)' in out and '.truncated' in out
    assert bag_info(source).complete


def bad_inputs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Each bad input and a piece of the one line that must explain it."""
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    text = tmp_path / 'notes.mcap'
    text.write_text('this is not a bag\n')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(MAGIC + b'\x01\xff\xff')
    torn = tmp_path / 'torn.mcap'
    write_sample_bag(tmp_path / 'whole', count=4)
    torn.write_bytes((tmp_path / 'whole' / 'whole_0.mcap').read_bytes()[:12])
    (tmp_path / 'foreign').mkdir()
    foreign = foreign_mcap(tmp_path / 'foreign' / 'foreign.mcap')
    schemaless = tmp_path / 'schemaless' / 'schemaless.mcap'
    schemaless.parent.mkdir()
    with open(schemaless, 'wb') as stream:
        other = McapWriter(stream)
        other.start(profile='ros2', library='someone else')
        channel = other.register_channel('/points', 'cdr', 0)
        other.add_message(channel, 1, b'\x00\x01\x00\x00', 1)
        other.finish()
    (tmp_path / 'nothing').mkdir()
    return {'missing': (tmp_path / 'missing', 'no such file or directory'),
            'empty': (empty, 'empty file'),
            'text': (text, 'not an MCAP file'),
            'garbage': (garbage, 'not a readable MCAP file'),
            'torn': (torn, 'not a readable MCAP file'),
            'foreign': (foreign, "profile is ''"),
            'schemaless': (schemaless, 'has no schema'),
            'no mcap in directory': (tmp_path / 'nothing', 'no .mcap file')}


@pytest.mark.parametrize('command', ['info', 'recover'])
@pytest.mark.parametrize(
    'case',
    [
        'missing',
        'empty',
        'text',
        'garbage',
        'torn',
        'foreign',
        'schemaless',
        'no mcap in directory',
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, command, case):
    path, message = bad_inputs(tmp_path)[case]
    assert bag_tool.main([command, str(path)]) == 2
    err = capsys.readouterr().err
    assert (
        message in err
        and err.count('\n') == 1
        and err.startswith('iprompt-bag: ')
        and 'Traceback' not in err
    )


def test_bad_input_from_a_subprocess(tmp_path):
    path, message = bad_inputs(tmp_path)['garbage']
    run = subprocess.run(
        [sys.executable, '-m', 'iprompt_ros.cli.bag', 'recover', str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2 and run.stdout == ''
    assert message in run.stderr and run.stderr.count('\n') == 1 and 'Traceback' not in run.stderr


def test_bag_module_and_command_import_no_ros():
    code = ('import sys; import iprompt_ros.bag, iprompt_ros.cli.bag; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rosidl_runtime_py", "geometry_msgs", "trajectory_msgs", "rosbags")))')
    out = subprocess.run(
        [sys.executable, '-c', code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    ).stdout.strip()
    assert out == '[]'


# -------------------------------------------------------------------------------------------
# damage

def damaged_bag(tmp_path: Path, chunk: int = 1, count: int = 40):
    """Return a sample bag of small chunks with one bit flipped in the records of chunk ``chunk``.

    Returns the bag, the messages written and those of the damaged chunk (topic, log time, data).
    """
    bag = tmp_path / 'bag'
    written = write_sample_bag(bag, count=count, chunk_size=600)
    file = bag / 'bag_0.mcap'
    index = chunk_indexes(file)[chunk]
    times = (index.message_start_time, index.message_end_time)
    inside = [(t, lt, d) for t, lt, d, _ in written if times[0] <= lt <= times[1]]
    flip_bit(file, index.chunk_start_offset + index.chunk_length - 10)     # in the chunk's records
    return bag, [(t, lt, d) for t, lt, d, _ in written], inside


def test_a_flipped_bit_is_reported_with_what_was_lost(tmp_path, capsys):
    # Skipped silently, the chunk's messages were missing while info said "complete".
    bag, written, lost = damaged_bag(tmp_path)
    info = bag_info(bag)
    assert info.complete and info.damaged and info.bad_chunks == 1
    expected = {}
    for topic, _, _ in lost:
        expected[topic] = expected.get(topic, 0) + 1
    assert info.lost == expected and info.message_count == len(written) - len(lost)
    assert info.damage[0].messages == len(lost) and info.damage[0].topics == expected
    assert [(m.topic, m.log_time_ns, m.data) for m in iter_raw_messages(bag)] == [
        w for w in written if w not in lost
    ]
    assert bag_tool.main(['info', str(bag)]) == 1
    out = capsys.readouterr().out
    assert 'DAMAGED' in out and f'{len(lost)} message(s) lost' in out and 'fails its CRC' in out
    assert bag_tool.main(['info', '--allow-damaged', str(bag)]) == 0


@pytest.mark.parametrize(
    'where', ['chunk header', 'record length', 'message index', 'summary', 'metadata record']
)
def test_damage_anywhere_is_found(tmp_path, where):
    bag = tmp_path / 'bag'
    write_sample_bag(bag, count=40, chunk_size=600)
    file = bag / 'bag_0.mcap'
    indexes = chunk_indexes(file)
    with open(file, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    offset = {'chunk header': indexes[2].chunk_start_offset + 9 + 3,          # message_start_time
              # the chunk's length field
              'record length': indexes[2].chunk_start_offset + 5,
              'message index': next(iter(indexes[2].message_index_offsets.values())) + 12,
              'summary': summary.statistics and file.stat().st_size - 200,
              'metadata record': summary.metadata_indexes[0].offset + 20}[where]
    flip_bit(file, offset, 6)
    info = bag_info(file)
    assert info.damaged, where
    assert bag_tool.main(['info', str(bag)]) == 1


def test_recover_rewrites_a_damaged_file_and_keeps_what_it_replaces(tmp_path):
    bag, written, lost = damaged_bag(tmp_path)
    original = (bag / 'bag_0.mcap').read_bytes()
    stated = (bag / 'metadata.yaml').read_text()
    report = recover(bag)
    assert report.backup == bag / 'bag_0.mcap.damaged' and report.backup.read_bytes() == original
    assert (
        report.metadata_backup == bag / 'metadata.yaml.bak'
        and report.metadata_backup.read_text() == stated
    )
    assert report.damage and 'damaged part(s) skipped' in report.summary()
    kept = [w for w in written if w not in lost]
    assert [(m.topic, m.log_time_ns, m.data) for m in iter_raw_messages(bag)] == kept
    info = bag_info(bag)
    assert info.complete and not info.damaged and read_metadata(bag)['message_count'] == len(kept)


def test_recover_never_zeroes_a_metadata_yaml(tmp_path):
    # Damage that leaves no message readable made recover write a metadata.yaml of 0 messages over
    # the correct one, without a copy.
    bag = tmp_path / 'bag'
    write_sample_bag(bag, count=8)                       # one chunk
    file = bag / 'bag_0.mcap'
    flip_bit(file, chunk_indexes(file)[0].chunk_start_offset + 200)
    stated, before = (bag / 'metadata.yaml').read_text(), file.read_bytes()
    assert bag_info(bag).message_count == 0
    with pytest.raises(BagError, match='no message can be read.*states 8: nothing was changed'):
        recover(bag)
    assert (bag / 'metadata.yaml').read_text() == stated and file.read_bytes() == before
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']


HOSTILE_METADATA = {
    'garbage': 'rosbag2_bagfile_information: [unclosed\n',
    'not a mapping': '- 1\n- 2\n',
    'binary': b'\xff\xfe\x00\x01',
    'alias bomb': 'a: &a [x, x, x, x, x, x, x, x, x, x]\n'
    + ''.join(
        f'{c}: &{c} [' + ', '.join([f'*{p}'] * 10) + ']\n' for p, c in zip('abcdefgh', 'bcdefghi')
    )
    + 'rosbag2_bagfile_information: *i\n',
    'deep': 'rosbag2_bagfile_information: ' + '[' * 3000 + ']' * 3000 + '\n',
    'wrong types': 'rosbag2_bagfile_information:\n  message_count: -3\n  relative_file_paths: 5\n'
    '  topics_with_message_count:\n    - topic_metadata: {name: /clock, offered_qos_profiles: 7,'
    ' type_description_hash: [1]}\n  custom_data: {a: [1]}\n',
    'other file': 'rosbag2_bagfile_information:\n  message_count: 3\n  relative_file_paths: '
                  '[elsewhere.mcap]\n',
    'empty': '',
}


@pytest.mark.parametrize('case', [*HOSTILE_METADATA, 'directory', 'fifo'])
def test_a_damaged_metadata_yaml_beside_an_intact_mcap_does_not_stop_the_tools(
    tmp_path, capsys, case
):
    bag = tmp_path / 'bag'
    written = write_sample_bag(bag, count=12)
    metadata = bag / 'metadata.yaml'
    metadata.unlink()
    if case == 'directory':
        metadata.mkdir()
    elif case == 'fifo':
        os.mkfifo(metadata)                 # reading it would wait for a writer forever
    else:
        text = HOSTILE_METADATA[case]
        metadata.write_bytes(text if isinstance(text, bytes) else text.encode())
    assert bag_tool.main(['info', str(bag)]) == 0
    captured = capsys.readouterr()
    assert 'Messages:     12' in captured.out and 'Traceback' not in captured.err
    assert 'warning' in captured.err and 'the .mcap is read alone' in captured.err, captured.err
    assert len(list(iter_raw_messages(bag))) == len(written)
    if case in ('directory', 'other file'):
        # recover refuses to replace a directory / another bag's file
        return
    report = recover(bag)
    assert report.metadata_backup is not None and read_metadata(bag)['message_count'] == 12


def test_sequence_gaps_count_what_a_queue_dropped():
    from iprompt_ros.bag.sequences import SequenceWatch

    one = SequenceWatch()
    assert [one.take(s) for s in (5, 6, 9, 10, 1, 2)] == [0, 0, 2, 0, 0, 0]   # 1: started again
    assert one.lost == 2
    # two writers interleaved, told apart by continuity
    two = SequenceWatch()
    taken = [two.take(s, writers=2) for s in (100, 3, 101, 4, 104, 5, 105, 6)]
    assert taken == [0, 0, 0, 0, 2, 0, 0, 0] and two.lost == 2
    # a writer the graph shows and no message came from yet is new, not a gap
    assert [two.take(s, writers=3) for s in (40, 106, 41, 7)] == [0, 0, 0, 0]
    assert [SequenceWatch().take(s) for s in (None, 0, 2**64 - 1)] == [0, 0, 0]


def test_info_prints_a_topic_name_that_would_forge_a_line_escaped(tmp_path, capsys):
    """A bag is a file like any other: its topic names reach the terminal through printable()."""
    topic = '/chat\n[ERROR] fake \u202eline'
    with BagWriter(tmp_path / 'bag', flush_period=None, metadata_period=None) as writer:
        writer.add_topic(topic, 'std_msgs/msg/String')
        writer.write(topic, bytes(serialize_message(String(data='x'))), 1_000_000_000)
    assert bag_tool.main(['info', str(tmp_path / 'bag')]) == 0
    out = capsys.readouterr().out
    assert '  /chat\\n[ERROR] fake \\u202eline  std_msgs/msg/String  1' in out, out
    assert not any(line.startswith('[ERROR]') for line in out.splitlines()) and '\u202e' not in out
