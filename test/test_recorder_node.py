"""run_recorder_node across processes over DDS.

What the test publishes (several types, one latched) comes back from the bag through mcap_ros2 and
rosbags with the publishers' QoS, full definitions and type hashes; SIGINT and SIGTERM finish the
bag; after SIGKILL ``iprompt-bag recover`` keeps every message of the complete chunks.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import yaml

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray  # noqa: E402
from helpers.bags import key  # noqa: E402
from iprompt_msgs.msg import Neighbour, PlanReport  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from iprompt_ros.bag import definitions, read_metadata  # noqa: E402
from iprompt_ros.graph import spin_for, spin_until  # noqa: E402

from helpers.optional import require  # noqa: E402

require('rosbags')
require('mcap_ros2')
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import Reader as Rosbag2Reader  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter('ignore', DeprecationWarning)     # mcap_ros2.reader warns about itself
    from mcap_ros2.reader import read_ros2_messages  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
TYPES = {'/fruits/ripe': PoseArray, '/planned_trajectory': JointTrajectory,
         '/planner_node/plan_report': PlanReport, '/clock': Clock}


def make(topic: str, i: int):
    if topic == '/fruits/ripe':
        m = PoseArray(poses=[Pose() for _ in range(5)])
        m.header.frame_id = f'ripe {i}'
        return m
    if topic == '/planned_trajectory':
        m = JointTrajectory(joint_names=['z', 'theta_1', 'theta_2'],
                            points=[JointTrajectoryPoint(positions=[0.1 * i, 0.0, 1.0])])
        m.header.frame_id = f'trajectory {i}'
        return m
    if topic == '/planner_node/plan_report':
        return PlanReport(
            target_id=f'report {i}', neighbours=[Neighbour(fruit_id=f'unripe_{i}', reason='clear')]
        )
    return Clock(clock=Time(sec=100 + i))


class Publisher:
    """The test's side of the graph: one publisher per type, the trajectory latched."""

    def __init__(self, context) -> None:
        self.node = rclpy.create_node('recorder_test_publisher', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.publishers = {
            topic: self.node.create_publisher(
                kind, topic, LATCHED if topic == '/planned_trajectory' else 10
            )
            for topic, kind in TYPES.items()
        }
        self.sent: list[tuple[str, object]] = []

    def publish(self, topic: str, i: int) -> None:
        message = make(topic, i)
        self.publishers[topic].publish(message)
        self.sent.append((topic, message))

    def matched(self, topic: str) -> bool:
        """Whether the recorder's reader matched this writer.

        The graph's subscriber count comes sooner, from discovery, and what is published between
        the two is lost to a volatile reader (CI lost 38 of 60 that way).
        """
        return self.publishers[topic].get_subscription_count() > 0

    def wait_matched(self, *topics: str, timeout: float = 30.0) -> bool:
        """Wait until the recorder's reader matched the writers of ``topics``, both ways.

        The writer sees the reader first; a message it sends before the reader has matched it
        back is lost to a volatile reader (a clean-clone run lost the first of 20). Half a second
        more is what matching the other way takes on one host.
        """
        if not self.wait(lambda: all(self.matched(t) for t in topics), timeout):
            return False
        self.spin(0.5)
        return True

    def spin(self, seconds: float) -> None:
        spin_for(self.executor, seconds)

    def wait(self, condition, timeout: float = 20.0) -> bool:
        return spin_until(self.executor, condition, timeout, period=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def recorder(spawn, output: Path, topics: list[str], **parameters) -> subprocess.Popen:
    argv = [
        sys.executable,
        '-m',
        'iprompt_ros.nodes.run_recorder_node',
        '--ros-args',
        '-p',
        f'output:={output}',
        '-p',
        'bag_name:=bag',
        '-p',
        f'topics:=[{", ".join(topics)}]',
        '-p',
        'discovery_period:=0.1',
    ]
    for name, value in parameters.items():
        argv += ['-p', f'{name}:={value}']
    return spawn(argv)


def stated_count(bag: Path) -> int:
    try:
        return int(read_metadata(bag)['message_count'])
    except Exception:  # noqa: BLE001 - metadata.yaml may be mid-replace or absent at the start
        return -1


def read_back(bag: Path) -> dict[str, list[tuple[str, str]]]:
    """(topic, key) in log-time order from each reader, and the log times from each."""
    mcap_file = bag / 'bag_0.mcap'
    result = {'mcap_ros2': [(m.channel.topic, key(m.channel.topic, m.ros_msg), m.log_time_ns)
                            for m in read_ros2_messages(str(mcap_file))]}
    with Rosbag2Reader(bag) as reader:
        result['rosbags'] = [(c.topic, key(c.topic, deserialize_message(raw, TYPES[c.topic])), t)
                             for c, t, raw in reader.messages()]
        result['counts'] = {c.topic: c.msgcount for c in reader.connections}
    with AnyReader([bag]) as reader:     # checks every type hash against the embedded definitions
        result['anyreader'] = [(c.topic, key(c.topic, reader.deserialize(raw, c.msgtype)), t)
                               for c, t, raw in reader.messages()]
    return result


def per_topic(items) -> dict[str, list[str]]:
    topics: dict[str, list[str]] = {}
    for topic, name, *_ in items:
        topics.setdefault(topic, []).append(name)
    return topics


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_recorded_bag_holds_what_was_published(spawn, ros_context, tmp_path, stop_signal):
    client = Publisher(ros_context)
    client.publish('/planned_trajectory', 0)          # latched before the recorder exists
    process = recorder(spawn, tmp_path, list(TYPES) + ['/not_published'], metadata_period=0.1,
                       flush_period=0.1)
    bag = tmp_path / 'bag'
    assert client.wait_matched(*TYPES), 'the recorder did not subscribe'
    for i in range(1, 16):
        for topic in TYPES:
            if topic != '/planned_trajectory' or i % 5 == 0:
                client.publish(topic, i)
        client.spin(0.01)
    assert client.wait(lambda: stated_count(bag) == len(client.sent), 20.0), \
        f'metadata.yaml states {stated_count(bag)} of {len(client.sent)} messages'
    process.send_signal(stop_signal)
    assert process.wait(timeout=20) == 0
    log = (tmp_path / 'process0.log').read_text()
    assert f'bag written: {bag.resolve()}' in log and 'Traceback' not in log

    expected = per_topic((topic, key(topic, m)) for topic, m in client.sent)
    assert expected['/planned_trajectory'][0] == 'trajectory 0'
    seen = read_back(bag)
    for reader in ('mcap_ros2', 'rosbags', 'anyreader'):
        assert per_topic(seen[reader]) == expected, reader
        times = [t for *_, t in seen[reader]]
        assert times == sorted(times), reader
    counts = {topic: len(names) for topic, names in expected.items()}
    info = read_metadata(bag)
    assert info['message_count'] == len(client.sent)
    assert (
        {
            t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']
        }
        == counts
        == seen['counts']
    )

    with open(bag / 'bag_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert 'MSG: geometry_msgs/Pose\n' in schemas['geometry_msgs/msg/PoseArray'].data.decode()
    assert (
        'MSG: trajectory_msgs/JointTrajectoryPoint\n'
        in schemas['trajectory_msgs/msg/JointTrajectory'].data.decode()
    )
    for schema in schemas.values():
        assert (
            schema.data.decode() == definitions.definition_text(schema.name)
            and schema.encoding == 'ros2msg'
        )
    entries = {
        t['topic_metadata']['name']: t['topic_metadata'] for t in info['topics_with_message_count']
    }
    for channel in summary.channels.values():
        # the hash the publisher announces over DDS = the .json one = what the bag states, twice
        (endpoint,) = client.node.get_publishers_info_by_topic(channel.topic)
        type_name = summary.schemas[channel.schema_id].name
        assert channel.metadata['topic_type_hash'] == str(endpoint.topic_type_hash) \
            == definitions.type_hash(type_name) == entries[channel.topic]['type_description_hash']
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert profiles == entries[channel.topic]['offered_qos_profiles'] and len(profiles) == 1
        assert profiles[0]['reliability'] == 'reliable'
        assert profiles[0]['durability'] == (
            'transient_local' if channel.topic == '/planned_trajectory' else 'volatile'
        )
    client.close()


def test_sigkill_then_recover_keeps_the_complete_chunks(spawn, ros_context, tmp_path):
    client = Publisher(ros_context)
    process = recorder(spawn, tmp_path, ['/fruits/ripe'], chunk_size=2048, flush_period=0.0,
                       metadata_period=0.05)
    bag = tmp_path / 'bag'
    assert client.wait_matched('/fruits/ripe')
    for i in range(60):
        client.publish('/fruits/ripe', i)
        client.spin(0.005)
    assert client.wait(lambda: stated_count(bag) >= 30, 20.0), 'no chunks were flushed'
    for i in range(60, 80):                   # more until some sit in the chunk being filled
        client.publish('/fruits/ripe', i)
        client.spin(0.3)
        if 0 <= stated_count(bag) < len(client.sent):
            break
    flushed = stated_count(bag)
    assert 30 <= flushed < len(client.sent)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    assert not (bag / 'bag_0.mcap.truncated').exists()

    run = subprocess.run(
        [sys.executable, '-m', 'iprompt_ros.cli.bag', 'recover', str(bag)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert 'recovered' in run.stdout and (bag / 'bag_0.mcap.truncated').is_file()
    published = [key(t, m) for t, m in client.sent]
    seen = read_back(bag)
    for reader in ('mcap_ros2', 'rosbags', 'anyreader'):
        names = [name for _, name, _ in seen[reader]]
        assert flushed <= len(names) < len(published), reader    # the unfinished chunk is lost
        assert names == published[:len(names)], reader  # in order, none lost, none twice
    assert (
        read_metadata(bag)['message_count']
        == len(seen['rosbags'])
        == seen['counts']['/fruits/ripe']
    )
    client.close()


def test_topics_appearing_later_and_action_topics(spawn, ros_context, tmp_path):
    action = pytest.importorskip('control_msgs.action')
    from action_msgs.msg import GoalStatus, GoalStatusArray
    feedback_type = action.FollowJointTrajectory.Impl.FeedbackMessage
    feedback_topic = '/scara_arm_controller/follow_joint_trajectory/_action/feedback'
    status_topic = '/scara_arm_controller/follow_joint_trajectory/_action/status'
    client = Publisher(ros_context)
    process = recorder(
        spawn,
        tmp_path,
        ['/clock', feedback_topic, status_topic],
        metadata_period=0.1,
        flush_period=0.1,
    )
    bag = tmp_path / 'bag'
    assert client.wait_matched('/clock')
    client.publish('/clock', 1)
    # the action server's topics appear only now; status is latched as rcl_action makes it
    feedback = client.node.create_publisher(feedback_type, feedback_topic, 10)
    status = client.node.create_publisher(GoalStatusArray, status_topic, LATCHED)
    status.publish(GoalStatusArray(status_list=[GoalStatus(status=GoalStatus.STATUS_EXECUTING)]))
    assert client.wait(
        lambda: feedback.get_subscription_count() > 0, 20.0
    ), 'late topic missed'
    client.spin(0.5)                                   # matched both ways (wait_matched)
    for i in range(3):
        message = feedback_type()
        message.feedback.joint_names = [f'joint {i}']
        feedback.publish(message)
        client.spin(0.01)
    assert client.wait(
        lambda: stated_count(bag) == 5, 20.0
    ), f'metadata.yaml states {stated_count(bag)} of 5'
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0
    with AnyReader([bag]) as reader:
        # rosbags checks the FeedbackMessage hash against its text
        seen = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    assert [m.feedback.joint_names[0] for t, m in seen if t == feedback_topic] == [
        'joint 0',
        'joint 1',
        'joint 2',
    ]
    assert [m.status_list[0].status for t, m in seen if t == status_topic] == [
        GoalStatus.STATUS_EXECUTING
    ]
    entries = {t['topic_metadata']['name']: t['topic_metadata']
               for t in read_metadata(bag)['topics_with_message_count']}
    assert (
        entries[feedback_topic]['type']
        == 'control_msgs/action/FollowJointTrajectory_FeedbackMessage'
    )
    assert entries[feedback_topic]['type_description_hash'] == str(
        client.node.get_publishers_info_by_topic(feedback_topic)[0].topic_type_hash)
    assert entries[status_topic]['offered_qos_profiles'][0]['durability'] == 'transient_local'
    client.close()


def test_bad_parameter_is_one_line_and_exit_2(spawn, tmp_path):
    process = recorder(spawn, tmp_path, ['/clock'], compression='bz2')
    assert process.wait(timeout=30) == 2
    log = (tmp_path / 'process0.log').read_text()
    assert 'compression' in log and 'bz2' in log and 'Traceback' not in log


def test_a_clean_stop_keeps_what_arrived_just_before_it(spawn, ros_context, tmp_path):
    """In about 1 of 12 demo runs the bag lacked the last pick's report.

    The recorder stopped spinning at the signal and dropped what its subscriptions still held. Now
    it drains them first.
    """
    client = Publisher(ros_context)
    process = recorder(spawn, tmp_path, ['/planner_node/plan_report'], queue_depth=10000)
    bag = tmp_path / 'bag'
    assert client.wait_matched('/planner_node/plan_report')
    sent = 6000                                        # faster than the recorder takes them
    publisher_qos = QoSProfile(depth=sent, reliability=ReliabilityPolicy.RELIABLE)
    burst = client.node.create_publisher(PlanReport, '/planner_node/plan_report', publisher_qos)
    assert client.wait(lambda: burst.get_subscription_count() > 0, 20.0)
    client.spin(0.5)
    for i in range(sent):
        burst.publish(make('/planner_node/plan_report', i))
    # Every message is in the recorder's reader queue (acknowledged), most not yet taken by its
    # executor.
    assert burst.wait_for_all_acked(Duration(seconds=60))
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=30) == 0
    recorded = [
        key('/planner_node/plan_report', m.ros_msg)
        for m in read_ros2_messages(str(bag / 'bag_0.mcap'))
    ]
    assert recorded == [f'report {i}' for i in range(sent)]
    client.close()


def test_a_topic_that_goes_on_publishing_does_not_hold_the_stop_up(spawn, ros_context, tmp_path):
    # The drain waits for the backlog (above: thousands, up to DRAIN_LIMIT = 60 s), not for the
    # messages that keep coming after the signal.
    client = Publisher(ros_context)
    process = recorder(spawn, tmp_path, ['/fruits/ripe'])
    assert client.wait_matched('/fruits/ripe')
    for i in range(20):
        client.publish('/fruits/ripe', i)
        client.spin(0.01)
    process.send_signal(signal.SIGINT)
    began = time.monotonic()
    i = 20
    while process.poll() is None and time.monotonic() - began < 30.0:
        client.publish('/fruits/ripe', i)               # 100 Hz on, through the stop
        client.spin(0.01)
        i += 1
    assert process.poll() == 0, 'the recorder was still draining after 30 s'
    assert time.monotonic() - began < 20.0
    recorded = [key('/fruits/ripe', m.ros_msg) for m in read_ros2_messages(
        str(tmp_path / 'bag' / 'bag_0.mcap'))]
    # every message sent before the signal is in the bag; only one sent while discovery still
    # ran may be missing, at the start, as no recorder can take it
    sent = [key(t, m) for t, m in client.sent]
    first = sent.index(recorded[0])
    assert first <= 1, (first, recorded[:3])
    assert recorded[:20 - first] == sent[first:20]
    client.close()


def test_a_type_change_is_refused_out_loud(spawn, ros_context, tmp_path):
    """5 std_msgs/String then 5 Int32 on /rt/x: the bag held 5, nothing said the rest was lost.

    rosbag2 records one type per topic (iprompt_ros/bag/format.py, "One type per topic"): the
    topic stays recorded as String, and the Int32 messages are refused with a warning, counted in
    the bag's custom_data and printed by ``iprompt-bag info``.
    """
    from std_msgs.msg import Int32, String

    from iprompt_ros.bag import bag_info
    from iprompt_ros.cli import bag as bag_tool
    from iprompt_ros.ros.decoding import damage_warnings, open_bag

    client = Publisher(ros_context)
    process = recorder(spawn, tmp_path, ['/rt/x'], metadata_period=0.1, flush_period=0.1)
    bag = tmp_path / 'bag'
    strings = client.node.create_publisher(String, '/rt/x', 10)
    assert client.wait(lambda: strings.get_subscription_count() > 0, 30.0)
    for i in range(5):
        strings.publish(String(data=f'string {i}'))
        client.spin(0.01)
    assert client.wait(lambda: stated_count(bag) == 5, 20.0)
    client.node.destroy_publisher(strings)
    integers = client.node.create_publisher(Int32, '/rt/x', 10)
    # Before, nothing on the recorder's side ever took an Int32: this waited in vain.
    matched = client.wait(lambda: integers.get_subscription_count() > 0, 20.0)
    for i in range(5):
        integers.publish(Int32(data=i))
        client.spin(0.01)
    client.spin(0.5)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0
    log = (tmp_path / 'process0.log').read_text()
    assert 'not recording std_msgs/msg/Int32 on /rt/x' in log, log
    assert '5 message(s) published were not recorded' in log, log
    assert matched, 'no subscription of the recorder took the Int32 messages'

    # the bag: /rt/x recorded as String, the Int32 ones counted in custom_data
    metadata = read_metadata(bag)
    assert [(t['topic_metadata']['name'], t['topic_metadata']['type'], t['message_count'])
            for t in metadata['topics_with_message_count']] == [('/rt/x', 'std_msgs/msg/String',
                                                                 5)]
    refused = json.loads(metadata['custom_data']['not_recorded'])
    assert [(e['topic'], e['type'], e['messages']) for e in refused] == [
        ('/rt/x', 'std_msgs/msg/Int32', 5)]
    info = bag_info(bag)
    assert info.complete and not info.damaged
    assert [(e.topic, e.type, e.messages) for e in info.not_recorded] == [
        ('/rt/x', 'std_msgs/msg/Int32', 5)]
    result = subprocess.run([sys.executable, '-m', 'iprompt_ros.cli.bag', 'info', str(bag)],
                            capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'Not recorded: 1' in result.stdout and '5 message(s) published were not recorded' \
        in result.stderr
    rows = [line.split()[:3] for line in bag_tool.describe(info).splitlines()]
    assert ['/rt/x', 'std_msgs/msg/String', '5'] in rows
    assert ['/rt/x', 'std_msgs/msg/Int32', '5'] in rows
    # iprompt-report and iprompt-replay open it and warn of it
    assert any('5 message(s) published were not recorded' in line
               for line in damage_warnings(open_bag(bag)))

    # every reader reads the bag: the String messages, on one channel of one schema
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert sorted(s.name for s in summary.schemas.values()) == ['std_msgs/msg/String']
    assert [c.topic for c in summary.channels.values()] == ['/rt/x']
    stored = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert stored['custom_data']['not_recorded'] == metadata['custom_data']['not_recorded']
    assert [m.ros_msg.data for m in read_ros2_messages(str(bag / 'bag_0.mcap'))] == [
        f'string {i}' for i in range(5)]
    with AnyReader([bag]) as any_reader:
        assert [any_reader.deserialize(raw, c.msgtype).data
                for c, _, raw in any_reader.messages()] == [f'string {i}' for i in range(5)]
    client.close()


@pytest.mark.parametrize('depth, sent', [(None, 6000), (10, 3000)])
def test_a_burst_beyond_the_queue_is_recorded_or_counted(spawn, ros_context, tmp_path, depth,
                                                         sent):
    """6,000 in one burst, default queue_depth 1000: 1,437-1,528 in the bag and not a word.

    The executor gave the recorder one message per turn, far slower than the burst came, and the
    full KEEP_LAST queue dropped its oldest silently (rmw_fastrtps raises no message_lost event
    for it). Now each callback takes what its queue holds, and a queue that drops all the same
    (a depth of 10) shows as gaps in the publisher's sequence numbers: logged, and counted in the
    bag's custom_data not_recorded, which ``iprompt-bag info`` prints.
    """
    from iprompt_ros.bag import bag_info

    client = Publisher(ros_context)
    topic = '/rt/burst'
    options = {} if depth is None else {'queue_depth': depth}
    process = recorder(spawn, tmp_path, [topic], **options)
    bag = tmp_path / 'bag'
    burst = client.node.create_publisher(
        PlanReport, topic, QoSProfile(depth=sent, reliability=ReliabilityPolicy.RELIABLE))
    assert client.wait(lambda: burst.get_subscription_count() > 0, 30.0)
    client.spin(0.5)                                   # matched both ways
    for i in range(sent):
        burst.publish(make('/planner_node/plan_report', i))
    assert burst.wait_for_all_acked(Duration(seconds=60))
    client.spin(1.0)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 0
    log = (tmp_path / 'process0.log').read_text()
    recorded = [m.ros_msg.target_id for m in read_ros2_messages(str(bag / 'bag_0.mcap'))]
    metadata = read_metadata(bag)
    lost = [e['messages'] for e in json.loads(
        (metadata['custom_data'] or {}).get('not_recorded', '[]')) if e['topic'] == topic]
    counted = sum(lost)
    print(f'queue_depth {depth or 1000}: {sent} sent, {len(recorded)} recorded, {counted} '
          'counted lost')
    # what is in the bag is in order, and with what was counted lost makes up the burst from the
    # first message taken on (what a queue drops before it is not seen: iprompt_ros/bag/sequences)
    numbers = [int(name.split()[1]) for name in recorded]
    assert numbers == sorted(set(numbers)) and len(numbers) == metadata['message_count']
    assert len(recorded) + counted == sent - numbers[0], log
    if depth is None:
        assert recorded == [f'report {i}' for i in range(sent)], log
    else:
        assert counted > 0, 'a depth of 10 kept up with a burst of 3,000?'
        assert 'message(s) lost before the recorder took them' in log, log
        info = bag_info(bag)
        assert [(e.topic, e.messages) for e in info.not_recorded] == [(topic, counted)]
        result = subprocess.run([sys.executable, '-m', 'iprompt_ros.cli.bag', 'info', str(bag)],
                                capture_output=True, text=True, cwd=ROOT, timeout=60)
        assert f'{counted} message(s) published were not recorded' in result.stderr
        assert 'lost before the recorder took them' in result.stdout
    client.close()


@pytest.mark.parametrize('depth, sent', [(None, 10000), (10, 3000)])
def test_a_burst_of_a_refused_type_is_counted_whole(spawn, ros_context, tmp_path, depth, sent):
    """10,000 Int32 after String on one topic, default queue_depth: 1,554 counted, and no word.

    Found by test/test_recorder_fuzz.py. The subscription counting the refused type took one
    message per executor turn and had no eye on sequence gaps, so its full KEEP_LAST queue
    dropped the rest unseen. Now it takes its queue in batches and counts the gaps as refused.
    """
    from std_msgs.msg import Int32, String

    client = Publisher(ros_context)
    options = {} if depth is None else {'queue_depth': depth}
    process = recorder(spawn, tmp_path, ['/rt/y'], metadata_period=0.1, flush_period=0.1,
                       **options)
    strings = client.node.create_publisher(String, '/rt/y', 10)
    assert client.wait(lambda: strings.get_subscription_count() > 0, 30.0)
    strings.publish(String(data='string 0'))
    assert client.wait(lambda: stated_count(tmp_path / 'bag') == 1, 20.0)
    client.node.destroy_publisher(strings)
    burst = client.node.create_publisher(
        Int32, '/rt/y', QoSProfile(depth=sent, reliability=ReliabilityPolicy.RELIABLE))
    assert client.wait(lambda: burst.get_subscription_count() > 0, 20.0)
    client.spin(0.5)                                   # matched both ways

    def counted() -> int:
        entries = (read_metadata(tmp_path / 'bag')['custom_data'] or {}).get('not_recorded')
        return json.loads(entries)[0]['messages'] if entries else 0

    # a few first: what a queue drops before the first message it gave is not seen
    # (iprompt_ros/bag/sequences.py)
    for i in range(5):
        burst.publish(Int32(data=i))
        client.spin(0.01)
    assert client.wait(lambda: counted() == 5, 20.0)
    for i in range(5, sent):
        burst.publish(Int32(data=i))
    assert burst.wait_for_all_acked(Duration(seconds=60))
    client.spin(1.0)
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 0
    refused = json.loads(read_metadata(tmp_path / 'bag')['custom_data']['not_recorded'])
    assert [(e['topic'], e['type'], e['messages']) for e in refused] == [
        ('/rt/y', 'std_msgs/msg/Int32', sent)]
    log = (tmp_path / 'process0.log').read_text()
    assert f'{sent} message(s) published were not recorded' in log, log
    client.close()


def test_losses_on_two_topics_are_each_logged_before_a_kill(spawn, ros_context, tmp_path):
    """Losses on two topics in one second, then SIGKILL: the log named the first one only.

    Found by test/test_recorder_fuzz.py. rclpy throttles a log call per call site, so the line on
    the first topic's losses held back every other topic's for 5 s, and a recorder killed then
    writes no summary. Now the lines are throttled per topic.
    """
    from std_msgs.msg import String

    client = Publisher(ros_context)
    topics = ['/rt/p', '/rt/q']
    process = recorder(spawn, tmp_path, topics, queue_depth=10)
    qos = QoSProfile(depth=3000, reliability=ReliabilityPolicy.RELIABLE)
    bursts = [client.node.create_publisher(String, topic, qos) for topic in topics]
    assert client.wait(lambda: all(b.get_subscription_count() > 0 for b in bursts), 30.0)
    client.spin(0.5)                                   # matched both ways
    for i in range(3000):
        for burst in bursts:
            burst.publish(String(data=str(i)))
        if i < 5:
            client.spin(0.05)   # the first ones taken: a gap is seen after them
    assert all(b.wait_for_all_acked(Duration(seconds=60)) for b in bursts)
    client.spin(1.0)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=10)
    log = (tmp_path / 'process0.log').read_text()
    for topic in topics:
        assert f'{topic}: ' in log and 'lost before the recorder took them' in log, log
    client.close()
