"""The two-arm robot end to end over DDS (issue 13).

The simulation with two arms, a planner_node per arm in its namespace, allocator_node and the
recorder pick a short row; a planner killed with SIGKILL leaves the other arm picking every fruit
it reaches.
"""

from __future__ import annotations

import dataclasses
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.optional import require

from iprompt_ros.bag import read_metadata
from iprompt_ros.behaviour.allocation import AllocationSettings, reachable
from iprompt_ros.config.arms import robot_arms
from iprompt_ros.config.params import PlannerParams, RobotArmsParams
from iprompt_ros.graph import node_argv
from iprompt_ros.planning.scene import load_scene

ROW = 'rows/short_row'
CONFIG = RobotArmsParams.default()
PLANNER = PlannerParams.default()
ARMS = robot_arms(dataclasses.replace(CONFIG.arms, count=2), PLANNER)
SETTINGS = AllocationSettings(CONFIG.allocation.separation, CONFIG.allocation.max_attempts,
                              PLANNER.promp.approach_offset, PLANNER.timing.push_speed_max,
                              CONFIG.allocation.pick_overhead)


def _reached_by(arm) -> set[str]:
    """Return the row's ripe fruits (simulation ids) ``arm`` reaches."""
    from iprompt_ros.behaviour.allocation import ArmModel
    from iprompt_ros.planning.kinematics import ScaraKinematics

    scene = load_scene(ROW)
    model = ArmModel(arm.name, arm.mount, ScaraKinematics(arm.arm))
    ok = reachable(model, scene.positions[scene.ripe], SETTINGS)
    return {f for f, r in zip(scene.ripe_ids, ok) if r}


def _held_twice(allocations) -> list[str]:
    found = []
    for message in allocations:
        held = [a.fruit_id for a in message.arms if a.fruit_id]
        found += [f for f in held if held.count(f) > 1]
    return found


def test_the_two_arm_demo_picks_every_ripe_fruit_of_a_row_and_records_both_arms(spawn, tmp_path,
                                                                                capsys):
    output = tmp_path / 'run'
    demo = spawn([sys.executable, '-m', 'iprompt_ros.cli.demo', '--arms', '2', '--scenes', ROW,
                  '--no-baseline', '--output', str(output), '--timeout', '40'])
    code = demo.wait(timeout=240)
    text = (tmp_path / 'process0.log').read_text()
    assert code == 0, text
    ripe = load_scene(ROW).ripe_ids
    cut = {line.split('|')[2].strip() for line in text.splitlines()
           if line.startswith(('| left_arm |', '| right_arm |')) and '| yes |' in line}
    assert cut == set(ripe), text
    arms = {line.split('|')[2].strip() for line in text.splitlines()
            if line.startswith('| two arms |') and len(line.split('|')) == 7}
    assert arms == {'left_arm', 'right_arm'}, text       # each arm picked
    robot, = [line for line in text.splitlines() if line.startswith('| two arms |')
              and len(line.split('|')) > 7]
    cells = [c.strip() for c in robot.split('|')[1:-1]]
    assert cells[1] == cells[2] == str(len(ripe))          # fruits cut, of ripe
    assert cells[7:10] == ['0', '0', '0'], robot           # no contact, no double assignment
    # the bag holds both arms' topics and the allocator's decisions
    bag = Path(text.split('recorded in ')[1].split()[0])
    counts = {e['topic_metadata']['name']: int(e['message_count'])
              for e in read_metadata(bag)['topics_with_message_count']}
    for arm in ARMS:
        for topic in ('pick_report', 'planner_node/plan_report', 'joint_states', 'fruits/ripe'):
            assert counts.get(arm.topic(topic), 0) > 0, (arm.topic(topic), counts)
    assert counts.get('/allocator_node/allocation', 0) > 0, counts
    require('mcap_ros2')
    from mcap_ros2.reader import read_ros2_messages

    allocations = [m.ros_msg for m in read_ros2_messages(
        str(next(bag.glob('*.mcap'))), topics=['/allocator_node/allocation'])]
    assert allocations and allocations[-1].finished
    assert sorted(allocations[-1].picked) == sorted(f'ripe_{k}' for k in range(len(ripe)))
    assert not _held_twice(allocations)
    # iprompt-report reads the bag per arm and gives the figures the demo printed live
    import json

    from iprompt_ros.cli import report

    capsys.readouterr()
    assert report.main([str(bag), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['arms'] == [arm.name for arm in ARMS]
    (run,) = data['passes']
    assert sorted(p['target'] for p in run['picks'] if p['success']) == sorted(ripe)
    assert {p['arm'] for p in run['picks']} == {'left_arm', 'right_arm'}
    printed = {line.split('|')[2].strip(): [c.strip() for c in line.split('|')[3:-1]]
               for line in text.splitlines()
               if line.startswith('| two arms |') and len(line.split('|')) == 7}
    for figures in run['arms']:
        assert printed[figures['arm']] == [str(figures['picks']), str(figures['cut']),
                                           f'{figures["picks_per_hour"]:.0f}'], (figures, printed)
    assert run['robot']['cut'] == len(ripe) and cells[5] == f'{run["robot"]["picks_per_hour"]:.0f}'
    assert run['allocation']['assigned_twice'] == [] and run['allocation']['finished']
    # --plots draws each arm's picks in its own base frame: its detections (robot frame) moved by
    # its mount put the target where its plan aimed
    plots = tmp_path / 'plots'
    capsys.readouterr()
    assert report.main([str(bag), '--plots', str(plots)]) == 0
    from iprompt_ros.analysis import arms as robot_bags
    from iprompt_ros.analysis import figures
    from iprompt_ros.analysis.picks import picks
    from iprompt_ros.ros.decoding import detection_pair, open_bag

    recorded = robot_bags.load_robot(bag, report.PLOT_ROLES, open_bag(bag))
    checked = 0
    for arm, settings in report.arm_settings_of(recorded.arms, None).items():
        made = picks(recorded.recordings[arm])
        assert len(list(plots.glob(f'{arm}_pick_*.pdf'))) == len(made) > 0, list(plots.iterdir())
        for pick in (p for p in made if p.plan is not None):        # not the moves home
            pair = detection_pair(recorded.recordings[arm], pick.plan)
            if pair is None:
                # the recorder takes up an arm's detections once the allocator first publishes
                # them: the pair of an arm's first pick can be missing
                continue
            aimed = pick.plan.report.target
            seen = figures._poses(pair[0].message, settings.transform)
            assert np.min(np.linalg.norm(seen - [aimed.x, aimed.y, aimed.z], axis=1)) < 1e-3
            checked += 1
    assert checked > 0


@pytest.mark.parametrize('sig', [signal.SIGKILL, signal.SIGSTOP], ids=['killed', 'stopped'])
def test_a_planner_killed_leaves_the_other_arm_picking(harness, tmp_path, sig):
    """R9: a planner SIGKILLed, or SIGSTOPped (its service stays in the graph) mid-pick."""
    from iprompt_msgs.msg import Allocation, PickReport
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from iprompt_ros.cli.demo_two_arms import planner_argv
    from iprompt_ros.graph import HarvesterClient

    # This test takes turns on the simulation's clock: the planner is killed at the same moment
    # of the simulation in every run, whatever the machine's load.
    client = HarvesterClient(harness.node, harness.executor)
    me = harness.node.get_fully_qualified_name()
    sim = harness.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', arms__count=2, scene=ROW, real_time_factor=0.0,
        sync__wait_for=me))
    planners = {arm.name: harness.start(f'planner_{arm.name}', planner_argv(
        arm, CONFIG.robot_frame, ROW, tmp_path)) for arm in ARMS}
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    allocations: list = []
    cut: dict[str, list[str]] = {arm.name: [] for arm in ARMS}
    # counted: each turn of this test holds every allocation and report sent before it
    client.lockstep.subscribe(Allocation, '/allocator_node/allocation', allocations.append,
                              latched, rank=1)
    for arm in ARMS:
        client.lockstep.subscribe(
            PickReport, arm.topic('pick_report'),
            lambda m, n=arm.name: cut[n].append(m.target_id) if m.success else None, latched,
            rank=0)
    assert client.wait_participants([me] + [arm.topic('planner_node') for arm in ARMS], 60.0), \
        'the planners did not come up'
    harness.start('allocator_node', node_argv(
        'iprompt_ros.nodes.allocator_node', use_sim_time=True, arms__count=2,
        allocation__pick_timeout=5.0))
    assert client.wait_participants(['/allocator_node'], 60.0)
    left, right = ARMS

    def left_picking() -> bool:
        return bool(allocations) and allocations[-1].arms[0].activity == 'picking'

    # killed while its pick is under way: the simulation ends that pick, the right arm goes on
    assert client.wait(left_picking, 90.0), 'the left arm never started a pick'
    planners[left.name].kill(sig)
    if sig == signal.SIGKILL:
        assert client.wait_graph(lambda: not planners[left.name].alive(), 5.0)
    right_before = len(cut[right.name])

    def finished() -> bool:
        if not allocations:
            return False
        last = allocations[-1]
        return last.finished and not last.arms[0].available

    assert client.wait(finished, 120.0), 'the row was not finished without the left arm'
    if sig == signal.SIGSTOP:       # stalled, not dead: it goes on (and stops cleanly at the end)
        planners[left.name].kill(signal.SIGCONT)
    assert len(cut[right.name]) > right_before, cut            # the right arm went on picking
    assert not set(cut[left.name]) & set(cut[right.name]) and not _held_twice(allocations)
    last = allocations[-1]
    assert [a.name for a in last.arms] == [left.name, right.name]
    assert [a.activity for a in last.arms] == ['idle', 'idle'] and last.arms[1].available
    # R9: the dead planner's silence is not charged to its arm, nor to the fruit it held
    assert last.arms[0].failed == 0 and all(d.failures == 0 for d in last.decisions), last
    from iprompt_msgs.msg import AllocationDecision as Decision

    left_over = {d.fruit_id: d for d in last.decisions}
    print(f'R9 {signal.Signals(sig).name} planner: finished {last.finished}, cut left '
          f'{sorted(cut[left.name])} right {sorted(cut[right.name])}, left over '
          f'{[(d.fruit_id, d.reason, d.arm) for d in left_over.values()]}, arms '
          f'{[(a.name, a.available, a.picked, a.failed) for a in last.arms]}')
    # Every fruit the right arm reaches is cut, the one between the arms too: the left arm,
    # standing at home without a planner, holds it back only by its links.
    assert _reached_by(right) <= set(cut[left.name]) | set(cut[right.name]), (cut, left_over)
    assert len(left_over) == len(load_scene(ROW).ripe_ids) - len(cut[left.name]) - len(
        cut[right.name])
    # ... and what is left waits for the left arm, which gave it up with its planner
    assert all((d.reason, d.arm) == (Decision.WAITING, left.name) for d in left_over.values())
    # 'finished' came only with nothing left that an arm could still take
    for message in allocations:
        if message.finished and not message.arms[0].available:
            assert all(d.reason in (Decision.OUT_OF_REACH, Decision.FAILED_TOO_OFTEN)
                       or (d.reason, d.arm) == (Decision.WAITING, left.name)
                       for d in message.decisions), message
    assert sim.alive() and 'arm-arm contact' not in sim.text()
    assert np.isfinite([a.position.x for a in last.arms]).all()


def test_two_detectors_that_disagree_by_6_cm_do_not_livelock_the_robot(harness, tmp_path):
    """R10: a second detector 6 cm off (beyond the 5 cm gate), its frames between the first's."""
    from iprompt_msgs.msg import Allocation, PickReport
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from iprompt_ros.cli.demo_two_arms import planner_argv
    from iprompt_ros.graph import HarvesterClient

    client = HarvesterClient(harness.node, harness.executor)
    harness.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', arms__count=2, scene=ROW))
    for arm in ARMS:
        harness.start(f'planner_{arm.name}', planner_argv(arm, CONFIG.robot_frame, ROW, tmp_path))
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    allocations: list = []
    reports: list = []
    harness.node.create_subscription(Allocation, '/allocator_node/allocation',
                                     allocations.append, latched)
    for arm in ARMS:
        harness.node.create_subscription(PickReport, arm.topic('pick_report'), reports.append,
                                         latched)
    harness.start('allocator_node', node_argv(
        'iprompt_ros.nodes.allocator_node', use_sim_time=True, arms__count=2))
    # The second detector joins once the allocator named the fruits by the first (the
    # simulation's, right): which of two detectors is right the allocator cannot tell, and it
    # passes the first one's frames on to the planners. Named means decisions: an allocation
    # comes before any frame too (the planners came up), and a second detector started then
    # named the fruits in a run (every pick then planned 6 cm off, 0 of 4 cut).
    assert client.wait(lambda: any(m.decisions for m in allocations), 30.0), \
        'the allocator never named a fruit'
    harness.start('second_detector', [sys.executable, '-m', 'iprompt_ros.testing.second_detector',
                                      '--offset', '0.06', '0', '0'])
    ripe = load_scene(ROW).ripe_ids

    def done() -> bool:
        return bool(allocations) and allocations[-1].finished and len(
            allocations[-1].picked) == len(ripe)

    finished = client.wait(done, 40.0)
    names = {d.fruit_id for m in allocations for d in m.decisions} | {
        f for m in allocations for f in m.picked}
    numbers = sorted(int(n.split('_')[1]) for n in names)
    cut = sorted({r.target_id for r in reports if r.success})
    print(f'R10 two detectors: finished {finished}, cut {len(cut)} of {len(ripe)}, '
          f'names {len(names)} (up to ripe_{numbers[-1] if numbers else -1}), '
          f'pick reports {len(reports)}, failed {sum(not r.success for r in reports)}')
    assert len(names) <= 2 * len(ripe), numbers      # names kept: no new ones at every frame
    assert finished and cut == sorted(ripe), (cut, allocations[-1] if allocations else None)
