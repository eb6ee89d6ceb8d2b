"""The main job end to end over DDS.

Simulation, planner and recorder processes pick C_IV and Fig. 7b through the FollowJointTrajectory
action; every pushed neighbour is touched by Table I's criterion. The run's bag holds the robot
model (/robot_description, /tf, /tf_static) and the typed reports, and every message in it decodes
with independent readers: mcap_ros2, rosbags and Foxglove's own (@foxglove/rosmsg2-serialization
through node, when scripts/install_js_readers.sh has installed it).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from helpers.optional import require

from iprompt_ros.bag import bag_info, iter_raw_messages, read_metadata
from iprompt_ros.graph import free_domain, node_env

ROOT = Path(__file__).resolve().parents[1]
JS = ROOT / 'test' / 'js'
ROBOT_MODEL = ('/robot_description', '/tf', '/tf_static')
REPORTS = {
    '/planner_node/plan_report': 'iprompt_msgs/msg/PlanReport',
    '/harvester_sim_node/pick_report': 'iprompt_msgs/msg/PickReport',
}


@dataclass
class Demo:
    run: subprocess.CompletedProcess
    bag: Path


@pytest.fixture(scope='module')
def demo(tmp_path_factory) -> Demo:
    output = tmp_path_factory.mktemp('demo') / 'run'
    run = subprocess.run(
        [
            sys.executable,
            '-m',
            'iprompt_ros.cli.demo',
            '--scenes',
            'c_iv,fig7b',
            # the paper's pushes: this run checks every pushed neighbour is touched
            '--strategy',
            'paper',
            '--output',
            str(output),
        ],
        env=node_env(free_domain()),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    bag = Path(run.stdout.split('recorded in ')[1].strip())
    assert str(bag).startswith(str(output))
    return Demo(run, bag)


def test_demo_picks_c_iv_and_fig7b_and_records(demo):
    rows = {
        line.split('|')[1].strip(): line
        for line in demo.run.stdout.splitlines()
        if line.startswith('| c_iv') or line.startswith('| fig7b')
    }
    assert set(rows) == {'c_iv', 'fig7b'}
    for name, line in rows.items():
        cells = [c.strip() for c in line.split('|')[1:-1]]
        _, _, picked, pushed, _, neighbours, plan_ms, execution, cycle = cells
        assert picked == 'yes', line
        assert pushed != '-', line
        for fruit in [word for word in pushed.split() if not word.startswith('v')]:
            assert (
                f'{fruit}:' in neighbours
                and 'contact' in neighbours.split(f'{fruit}:')[1].split(',')[0]
            ), line
        assert 0 < float(plan_ms) < 50 and float(execution) > 0.5
        # Cycle time: from the detections planned on to the cut (plan time + execution).
        assert abs(float(cycle) - float(plan_ms) / 1e3 - float(execution)) <= 0.01, line
    assert ' picks per hour of cycle time' in demo.run.stdout
    assert rows['fig7b'].count(' v1') == 2  # one occluder each side, pushed along the row
    assert bag_info(demo.bag).message_count > 0


def _rclpy_messages(bag: Path, topic: str) -> list:
    from rclpy.serialization import deserialize_message

    from iprompt_ros.nodes.run_recorder_node import message_class

    return [
        deserialize_message(bytes(raw.data), message_class(raw.type))
        for raw in iter_raw_messages(bag)
        if raw.topic == topic
    ]


def test_the_bag_holds_the_robot_model_and_typed_reports(demo):
    from iprompt_ros.sim.urdf import default_urdf

    info = bag_info(demo.bag)
    types = {t.name: t.type for t in info.topics}
    counts = {t.name: t.message_count for t in info.topics}
    assert types['/robot_description'] == 'std_msgs/msg/String'
    assert types['/tf'] == types['/tf_static'] == 'tf2_msgs/msg/TFMessage'
    assert {topic: types[topic] for topic in REPORTS} == REPORTS
    assert counts['/robot_description'] == counts['/tf_static'] == 1  # latched, caught once
    # A /tf with every joint state: the arm moves in the viewer as in the simulation.
    tf = {
        (m.transforms[0].header.stamp.sec, m.transforms[0].header.stamp.nanosec)
        for m in _rclpy_messages(demo.bag, '/tf')
    }
    states = [
        (m.header.stamp.sec, m.header.stamp.nanosec)
        for m in _rclpy_messages(demo.bag, '/joint_states')
    ]
    # The recorder may discover /tf a moment later than /joint_states, and the run may stop between
    # a joint state and its /tf: compare over the time both were recorded.
    # A clean-clone CI run, on a loaded machine, lost 2 of 553 /tf in a 0.1 s stall of the
    # simulation at a scene change (its /clock skipped there too); joint_states kept theirs.
    after = [s for s in states if min(tf) <= s <= max(tf)]
    missing = set(after) - tf
    assert len(after) > 100 and len(missing) <= max(2, len(after) // 100), sorted(missing)
    assert [m.data for m in _rclpy_messages(demo.bag, '/robot_description')] == [default_urdf()]
    offered = {t.name: t.offered_qos_profiles[0]['durability'] for t in info.topics}
    assert offered['/robot_description'] == offered['/tf_static'] == 'transient_local'
    picks = _rclpy_messages(demo.bag, '/harvester_sim_node/pick_report')
    assert [p.scene for p in picks] == ['c_iv', 'fig7b'] and all(p.success for p in picks)
    # rosbag2's schemas: the .msg text with its dependencies, the RIHS01 hash of the built
    # packages.
    from mcap.reader import make_reader

    from iprompt_ros.bag import definitions

    with open(next(demo.bag.glob('*.mcap')), 'rb') as stream:
        summary = make_reader(stream).get_summary()
    for channel in summary.channels.values():
        if channel.topic in (*ROBOT_MODEL, *REPORTS):
            schema = summary.schemas[channel.schema_id]
            assert (
                schema.encoding == 'ros2msg'
                and schema.data.decode() == definitions.definition_text(schema.name)
            )
            assert channel.metadata['topic_type_hash'] == definitions.type_hash(schema.name)
    plan_schema = next(
        s for s in summary.schemas.values() if s.name == 'iprompt_msgs/msg/PlanReport'
    )
    assert 'MSG: iprompt_msgs/Push\n' in plan_schema.data.decode()
    assert 'MSG: geometry_msgs/Pose\n' in plan_schema.data.decode()


def test_every_message_decodes_with_mcap_ros2_and_rosbags(demo):
    require('rosbags')
    require('mcap_ros2')
    from rosbags.highlevel import AnyReader

    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)  # mcap_ros2.reader warns about itself
        from mcap_ros2.reader import read_ros2_messages

    metadata = {
        t['topic_metadata']['name']: t['message_count']
        for t in read_metadata(demo.bag)['topics_with_message_count']
    }
    mcap_file = next(demo.bag.glob('*.mcap'))
    # mcap_ros2 refuses the action feedback's type name (FollowJointTrajectory_FeedbackMessage, as
    # rosbag2 writes it) by ROS 1 naming rules: it reads every other topic; rosbags reads them all.
    feedback = '/scara_arm_controller/follow_joint_trajectory/_action/feedback'
    by_mcap_ros2: dict[str, list] = {}
    for message in read_ros2_messages(
        str(mcap_file), topics=[t for t in metadata if t != feedback]
    ):
        by_mcap_ros2.setdefault(message.channel.topic, []).append(
            message.ros_msg
        )  # from the stored schemas
    by_rosbags: dict[str, list] = {}
    with AnyReader([demo.bag]) as reader:  # checks every type hash against the stored definitions
        for connection, _, raw in reader.messages():
            by_rosbags.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype)
            )
    assert {t: len(m) for t, m in by_rosbags.items()} == metadata and metadata[feedback] > 0
    assert {t: len(m) for t, m in by_mcap_ros2.items()} == {
        t: n for t, n in metadata.items() if t != feedback
    }
    for topic in REPORTS:  # the report fields, as rclpy reads them
        for mine, theirs, ours in zip(
            by_mcap_ros2[topic], by_rosbags[topic], _rclpy_messages(demo.bag, topic)
        ):
            assert mine.target_id == theirs.target_id == ours.target_id
            if topic.endswith('pick_report'):
                # NaN: a fruit never at its altitude; the readers must agree on it too
                d_min = [f.d_min for f in mine.fruits]
                assert len(d_min) == len(theirs.fruits) == len(ours.fruits)
                np.testing.assert_array_equal(d_min, [f.d_min for f in theirs.fruits])
                np.testing.assert_array_equal(d_min, [f.d_min for f in ours.fruits])
            else:
                assert (
                    [p.displacement for p in mine.pushes]
                    == [p.displacement for p in theirs.pushes]
                    == [p.displacement for p in ours.pushes]
                )
    frames = {t.child_frame_id for m in by_rosbags['/tf'] for t in m.transforms}
    assert frames == {'scara_carriage', 'scara_link1', 'scara_link2'}
    assert by_mcap_ros2['/robot_description'][0].data.startswith('<?xml')


def test_every_message_decodes_with_foxgloves_reader(demo):
    node = shutil.which('node')
    if node is None:
        pytest.skip('node is not installed: the Foxglove reader (npm) cannot run')
    if not (JS / 'node_modules' / '@foxglove' / 'rosmsg2-serialization').is_dir():
        pytest.skip(
            'Foxglove readers not installed: run scripts/install_js_readers.sh (needs npm)'
        )
    mcap_file = next(demo.bag.glob('*.mcap'))
    run = subprocess.run(
        [node, str(JS / 'decode_bag.mjs'), str(mcap_file)],
        cwd=JS,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    topics = json.loads(run.stdout)['topics']
    info = bag_info(demo.bag)
    assert {name: entry['count'] for name, entry in topics.items()} == {
        t.name: t.message_count for t in info.topics
    }
    assert {name: entry['schema'] for name, entry in topics.items()} == {
        t.name: t.type for t in info.topics
    }
    assert {name: entry['errors'] for name, entry in topics.items() if entry['errors']} == {}
    plan = _rclpy_messages(demo.bag, '/planner_node/plan_report')[0]
    first = topics['/planner_node/plan_report']['first']
    assert first['target_id'] == plan.target_id and first['plan_time'] == plan.plan_time
    assert [p['fruit_id'] for p in first['pushes']] == [p.fruit_id for p in plan.pushes]
    assert [n['role'] for n in first['neighbours']] == [n.role for n in plan.neighbours]
    pick = _rclpy_messages(demo.bag, '/harvester_sim_node/pick_report')[0]
    first = topics['/harvester_sim_node/pick_report']['first']
    assert (first['scene'], first['outcome'], first['start_time']) == (
        pick.scene,
        pick.outcome,
        {'sec': pick.start_time.sec, 'nanosec': pick.start_time.nanosec},
    )
    assert [f['fruit_id'] for f in first['fruits']] == [f.fruit_id for f in pick.fruits]
    assert {t['child_frame_id'] for t in topics['/tf']['first']['transforms']} == {
        'scara_carriage',
        'scara_link1',
        'scara_link2',
    }
    assert topics['/robot_description']['first']['data'].startswith('<?xml')
