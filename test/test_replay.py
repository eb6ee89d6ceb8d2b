"""iprompt-replay: a recorded run re-planned offline reproduces its trajectories.

A tampered one does not. Played into the live graph, every message arrives in order with /clock;
bad input is one line.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from helpers.bags import bad_bags, copy_bag, one_line, small_bag  # noqa: E402
from helpers.optional import require  # noqa: E402
from helpers.planner import CAMERA, fig7b_detections, in_camera  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from iprompt_ros.analysis import regression  # noqa: E402
from iprompt_ros.bag import BagWriter, bag_info, iter_raw_messages  # noqa: E402
from iprompt_ros.bag.cdr import encode_joint_trajectory  # noqa: E402
from iprompt_ros.cli import replay as tool  # noqa: E402
from iprompt_ros.errors import IPrompError  # noqa: E402
from iprompt_ros.graph import spin_until  # noqa: E402
from iprompt_ros.ros import decoding  # noqa: E402
from iprompt_ros.ros.lockstep import raw_stamp  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def bag(recorded_run) -> Path:
    """Return the bag of the run test/conftest.py records once for this file and test_report.py."""
    return recorded_run.bag


# ------------------------------------------------------------------------------------------ replan

def test_replan_reproduces_every_recorded_trajectory(bag, capsys):
    assert tool.main(['--replan', str(bag)]) == 0
    out = capsys.readouterr().out
    last = out.splitlines()[-1]
    assert last.endswith(': PASS'), out
    compared = int(last.split(' re-planned')[0])
    assert compared >= 1
    assert 'largest |dq| 0 ' in last and 'largest |dt| 0 s' in last     # bit for bit, same machine
    assert out.count('  ok') == compared


def test_replan_from_the_command_line(bag):
    run = subprocess.run(
        [sys.executable, '-m', 'iprompt_ros.cli.replay', '--replan', str(bag), '-q'],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.splitlines()[-1].endswith('PASS') and '  ok' not in run.stdout


def test_a_tampered_trajectory_fails_the_regression(bag, tmp_path, capsys):
    recording = decoding.load_recording(bag, tool.REPLAN_ROLES)
    results = regression.replan(recording, regression.ReplanSettings.load())
    checked = next(r for r in results if r.status == 'ok')
    stamp = checked.plan.stamp_ns

    def change(raw):
        if raw.topic != '/planned_trajectory':
            return raw.data
        message = deserialize_message(raw.data, JointTrajectory)
        if decoding.stamp_ns(message.header.stamp) != stamp:
            return raw.data
        positions = [list(p.positions) for p in message.points]
        # one joint of one point, by 2 microradians
        positions[len(positions) // 2][1] += 2e-6
        return encode_joint_trajectory(
            message.header.stamp.sec,
            message.header.stamp.nanosec,
            message.header.frame_id,
            list(message.joint_names),
            [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in message.points],
            positions,
            [list(p.velocities) for p in message.points],
            [list(p.accelerations) for p in message.points],
        )

    tampered = copy_bag(bag, tmp_path / 'tampered', change=change)
    assert tool.main(['--replan', str(tampered), '-q']) == 1
    out = capsys.readouterr().out
    differing = [
        line for line in out.splitlines() if line.startswith('plan ') and 'skipped' not in line
    ]
    # Only the plan(s) of the changed trajectory (two plans made within one /clock tick share a
    # stamp).
    assert differing and all(
        f'stamp {decoding.stamp_text(stamp)}' in line
        and '|dq| 2e-06 rad' in line
        and '|dt| 0 s  differs: above the tolerance' in line
        for line in differing
    ), out
    assert out.splitlines()[-1].endswith(f'FAIL ({len(differing)} plan(s) differ)')
    # within a looser one
    assert tool.main(['--replan', str(tampered), '-q', '--tolerance', '1e-5']) == 0
    capsys.readouterr()


def test_a_plan_the_bag_lost_fails_the_regression(bag, tmp_path, capsys):
    """iprompt-replay --replan printed "4 skipped ... PASS" when the recorder lost trajectories."""
    recording = decoding.load_recording(bag, tool.REPLAN_ROLES)
    # Stamps of recorded plans (the recorder may also hold older latched trajectories without a
    # report).
    stamps = sorted({p.stamp_ns for p in decoding.plan_records(recording)})
    assert len(stamps) >= 3
    lost = stamps[len(stamps) // 2]                       # one in the middle of the recording

    def keep(raw):
        return raw.topic != '/planned_trajectory' or \
            decoding.stamp_ns(deserialize_message(raw.data, JointTrajectory).header.stamp) != lost

    holed = copy_bag(bag, tmp_path / 'holed', keep=keep)
    assert tool.main(['--replan', str(holed), '-q']) == 1
    out = capsys.readouterr().out
    assert (
        f'stamp {decoding.stamp_text(lost)}' in out
        and 'missing: its planned_trajectory is not in the bag' in out
    )
    assert (
        'not checkable: the bag lost their data)' in out.splitlines()[-1]
        and 'FAIL' in out.splitlines()[-1]
    )
    # Plans made before the recording of planned_trajectory began are no loss: skipped, and it
    # passes.
    late = copy_bag(
        bag,
        tmp_path / 'late',
        keep=lambda raw: raw.topic != '/planned_trajectory'
        or decoding.stamp_ns(deserialize_message(raw.data, JointTrajectory).header.stamp)
        >= stamps[1],
    )
    assert tool.main(['--replan', str(late), '-q']) == 0
    out = capsys.readouterr().out
    assert 'skipped: planned before planned_trajectory was recorded' in out and out.splitlines()[
        -1
    ].endswith('PASS')


def test_other_parameters_make_other_plans(bag, capsys):
    assert tool.main(['--replan', str(bag), '-q', '--set', 'sip.pushing=false']) == 1
    assert 'FAIL' in capsys.readouterr().out.splitlines()[-1]


# ------------------------------------------------------------------------------------------ play

class Listener:
    """Raw subscriptions to a bag's topics (and /clock) spun in a thread of the test process."""

    def __init__(self, context, topics: dict[str, str], clock: bool) -> None:
        self.node = rclpy.create_node('replay_listener', context=context)
        self.received: dict[str, list[bytes]] = {name: [] for name in topics}
        self.clock: list[int] = []
        qos = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
        for name, type_name in topics.items():
            self.node.create_subscription(
                decoding.load_class(type_name),
                name,
                lambda data, name=name: self.received[name].append(data),
                qos,
                raw=True,
            )
        if clock:
            self.node.create_subscription(
                Clock,
                '/clock',
                lambda m: self.clock.append(decoding.stamp_ns(m.clock)),
                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
            )
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        time.sleep(0.3)
        self._stop = True
        self._thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()


def test_play_publishes_every_message_in_order_with_clock(bag, ros_env, ros_context):
    info = bag_info(bag)
    topics = {t.name: t.type for t in info.topics if t.name != '/clock'}
    listener = Listener(ros_context, topics, clock=True)
    try:
        run = subprocess.run(
            [
                sys.executable,
                '-m',
                'iprompt_ros.cli.replay',
                str(bag),
                '--rate',
                '4',
                '--clock',
                '100',
                '--wait-for-subscribers',
                '20',
                '--topics',
                *topics,
            ],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        listener.close()
    assert run.returncode == 0, run.stdout + run.stderr
    expected: dict[str, list[bytes]] = {name: [] for name in topics}
    for raw in iter_raw_messages(bag):
        if raw.topic in expected:
            expected[raw.topic].append(bytes(raw.data))
    assert {n: len(v) for n, v in listener.received.items()} == {
        n: len(v) for n, v in expected.items()
    }
    # the same bytes, in order
    assert listener.received == expected
    assert f'published {sum(map(len, expected.values()))} message(s)' in run.stdout
    # /clock: the recorded log times (simulated ns), rising, 100 per second over the duration
    # / 4.
    clock = listener.clock
    assert len(clock) >= 0.5 * 100 * info.duration_ns / 1e9 / 4
    assert (
        clock == sorted(clock)
        and info.start_ns <= clock[0]
        and clock[-1] <= info.end_ns + 100_000_000
    )
    # /clock was not selected
    assert '--clock: the recorded /clock is not played' not in run.stderr
    # ... and the clock played is the one the headers are stamped on (the simulation's, from 0),
    # not the wall's 1.8e9 s: a subscriber with use_sim_time sees the headers' times
    stamps = [raw_stamp(bytes(m.data)) for m in iter_raw_messages(bag)
              if m.topic == '/joint_states']
    assert clock[-1] / 1e9 < 1e6 and clock[0] / 1e9 <= max(stamps), (clock[:3], stamps[:3])
    assert min(stamps) <= clock[-1] / 1e9 + 0.2, (clock[-3:], stamps[-3:])


def test_the_bag_is_on_the_clock_its_headers_are_stamped_on(bag):
    """The demo's recorder runs with use_sim_time: log times are simulated time, as the headers.

    rosbag2's ``--use-sim-time``. With wall-clock log times a viewer that plots by log time and
    one that plots by header stamp were 57 years apart.
    """
    info = bag_info(bag)
    assert 0 <= info.start_ns and info.end_ns / 1e9 < 1e6, (info.start_ns, info.end_ns)
    gaps = []
    for message in iter_raw_messages(bag):
        if message.topic in ('/joint_states', '/detections', '/fruits/ripe'):
            gaps.append(abs(message.log_time_ns / 1e9 - raw_stamp(bytes(message.data))))
    assert len(gaps) > 100, len(gaps)
    # each is received about when it was stamped, on the same clock: the recorder reads it from
    # /clock, which can lag the messages of a batch of steps behind
    gaps.sort()
    assert gaps[len(gaps) // 2] < 0.1 and gaps[-1] < 5.0, (gaps[len(gaps) // 2], gaps[-1])


def test_undecodable_messages_are_skipped_and_counted(tmp_path, ros_env, ros_context):
    source = small_bag(
        tmp_path / 'small', ['one', b'\x00\x01\x00\x00\xff\xff\xff\x7f', 'three'], extra_type=True
    )
    listener = Listener(ros_context, {'/chatter': 'std_msgs/msg/String'}, clock=False)
    try:
        run = subprocess.run(
            [
                sys.executable,
                '-m',
                'iprompt_ros.cli.replay',
                str(source),
                '--wait-for-subscribers',
                '20',
            ],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        listener.close()
    assert run.returncode == 1, run.stdout + run.stderr
    assert [deserialize_message(d, String).data for d in listener.received['/chatter']] == [
        'one',
        'three',
    ]
    warnings = [line for line in run.stderr.splitlines() if 'warning' in line]
    # no class for /elsewhere; one undecodable message
    assert len(warnings) == 2, run.stderr
    assert any(
        '/chatter: message 1 skipped' in w and 'do not decode as std_msgs/msg/String' in w
        for w in warnings
    )
    assert any('/elsewhere' in w and 'nowhere_msgs/msg/Thing' in w for w in warnings)
    assert (
        'published 2 message(s)' in run.stdout
        and '/chatter 1' in run.stdout
        and '/elsewhere 1' in run.stdout
    )
    assert 'Traceback' not in run.stderr


def test_start_paused_waits_for_resume_and_loops(tmp_path, ros_env, ros_context):
    source = small_bag(tmp_path / 'small', ['a', 'b'])
    listener = Listener(ros_context, {'/chatter': 'std_msgs/msg/String'}, clock=False)
    client = listener.node.create_client(Trigger, '/iprompt_replay/resume')
    process = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'iprompt_ros.cli.replay',
            str(source),
            '--start-paused',
            '--loop',
        ],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert client.wait_for_service(timeout_sec=20)
        time.sleep(1.0)
        assert listener.received['/chatter'] == []                 # paused: nothing yet
        future = client.call_async(Trigger.Request())
        assert (
            spin_until(None, future.done, 10, period=0.02) and future.result().message == 'playing'
        )
        spin_until(None, lambda: len(listener.received['/chatter']) >= 6, 10, period=0.02)
        texts = [deserialize_message(d, String).data for d in listener.received['/chatter']]
        assert texts[:6] == ['a', 'b'] * 3                        # looping
    finally:
        process.send_signal(2)
        out, err = process.communicate(timeout=20)
        listener.close()
    assert 'interrupted: published' in out and 'Traceback' not in err


# ------------------------------------------------------------------------------------------ bad
# input

@pytest.mark.parametrize('mode', [[], ['--replan']])
def test_bad_bags_are_one_line_and_exit_2(mode, bag, tmp_path, capsys):
    for name, (path, message) in bad_bags(tmp_path, bag).items():
        assert tool.main([*mode, str(path)]) == 2, name
        err = one_line(capsys)
        assert err.startswith('iprompt-replay: ') and message in err, (name, err)


def test_bags_without_what_replan_needs(bag, tmp_path, capsys):
    chatter = small_bag(tmp_path / 'chatter', ['x'])
    assert tool.main(['--replan', str(chatter)]) == 2
    err = one_line(capsys)
    assert (
        're-planning needs /fruits/ripe, /fruits/unripe, /planner_node/plan_report, '
        '/planned_trajectory'
        in err
    )

    no_trajectories = copy_bag(
        bag, tmp_path / 'no_trajectories', keep=lambda raw: raw.topic != '/planned_trajectory'
    )
    assert tool.main(['--replan', str(no_trajectories)]) == 2
    assert 'needs /planned_trajectory' in one_line(capsys)

    def unstamped(raw):
        # plan reports that do not name their detections
        if raw.topic != '/planner_node/plan_report':
            return raw.data
        from builtin_interfaces.msg import Time
        from iprompt_msgs.msg import PlanReport
        message = deserialize_message(raw.data, PlanReport)
        message.detections_stamp = Time()
        return bytes(serialize_message(message))

    old = copy_bag(bag, tmp_path / 'old', change=unstamped)
    assert tool.main(['--replan', str(old)]) == 2
    assert 'do not say which detections they were planned on' in one_line(capsys)

    require('diagnostic_msgs')
    from diagnostic_msgs.msg import DiagnosticArray
    # a bag of the untyped reports
    diagnostics = tmp_path / 'diagnostics'
    with BagWriter(diagnostics, flush_period=None, metadata_period=None) as writer:
        writer.add_topic('/planner_node/plan_report', 'diagnostic_msgs/msg/DiagnosticArray')
        writer.write(
            '/planner_node/plan_report', bytes(serialize_message(DiagnosticArray())), 1_000_000_000
        )
    assert tool.main(['--replan', str(diagnostics)]) == 2
    assert ('/planner_node/plan_report is diagnostic_msgs/msg/DiagnosticArray, not '
            'iprompt_msgs/msg/PlanReport') in one_line(capsys)

    no_detections = copy_bag(
        bag, tmp_path / 'no_detections', keep=lambda raw: raw.topic != '/fruits/ripe'
    )
    assert tool.main(['--replan', str(no_detections)]) == 2
    assert 're-planning needs /fruits/ripe (no messages), which the bag does not hold' in one_line(
        capsys
    )


def test_play_of_topics_not_in_the_bag(bag, capsys):
    assert tool.main([str(bag), '--topics', '/not_there', 'neither']) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[-1] == (
        f'iprompt-replay: {bag}: none of the topics /neither, /not_there is in the bag'
    )
    assert 'Traceback' not in err


@pytest.mark.parametrize(
    'argv',
    [
        ['--rate', '0'],
        ['--rate', 'fast'],
        ['--clock', '-1'],
        ['--tolerance', '-1'],
        ['--replan', '--set', 'novalue'],
    ],
)
def test_bad_options_exit_2(argv, bag, capsys):
    with pytest.raises(SystemExit) as exit_info:
        tool.main([str(bag), *argv])
    assert exit_info.value.code == 2
    assert 'Traceback' not in capsys.readouterr().err


def test_bad_parameters_are_one_line(bag, tmp_path, capsys):
    assert tool.main(['--replan', str(bag), '--set', 'sip.cluster_radius=-1']) == 2
    assert 'sip.cluster_radius' in one_line(capsys)
    assert tool.main(['--replan', str(bag), '--params', str(tmp_path / 'none.yaml')]) == 2
    assert 'cannot read parameter file' in one_line(capsys)


def test_replan_settings_take_the_nodes_own_parameters_and_its_detection_frame(tmp_path):
    """A parameter file of planner_node names its scene label and detection frame.

    The file is what ``ros2 param dump`` writes. The label changes no plan; the frame's static
    transform makes the scene the node planned on.
    """
    params = tmp_path / 'planner.yaml'
    params.write_text(
        'planner_node:\n  ros__parameters:\n    scene: fig7b\n    detection_frame: camera\n'
        f'    detection_translation: {CAMERA.translation.tolist()}\n'
        f'    detection_rotation: {CAMERA.rotation.tolist()}\n'
    )
    settings = regression.ReplanSettings.load(params)
    assert settings.transform is not None and settings.transform.child == 'camera'
    ripe, unripe, _scene = fig7b_detections()
    seen = regression.scene_of(in_camera(ripe), in_camera(unripe), settings)
    np.testing.assert_allclose(
        seen.positions, regression.scene_of(ripe, unripe, settings).positions, atol=1e-12
    )
    # without the transform, camera-frame detections are refused as the node refuses them
    with pytest.raises(IPrompError, match="frame 'camera'"):
        regression.scene_of(in_camera(ripe), in_camera(unripe), regression.ReplanSettings.load())


def test_the_replay_libraries_import_no_node_and_no_tool():
    # A library reaches no further up than the core: the nodes and the command lines build on it.
    code = ('import sys; import iprompt_ros.analysis.regression, iprompt_ros.analysis.picks; '
            'print(sorted(m for m in sys.modules if m.startswith(("iprompt_ros.nodes", '
            '"iprompt_ros.cli"))))')
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=60).stdout.strip()
    assert out == '[]'
