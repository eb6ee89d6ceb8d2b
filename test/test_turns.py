"""The synchronous clock over DDS: the simulation gives turns, nodes and a client take them.

The same picks give the same reports whatever the machine's load; a participant that hangs is left
out and the clock goes on; a client's own code holds the clock; in real time nothing waits.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

from iprompt_ros.graph import HarvesterClient, node_argv

SIM = 'iprompt_ros.nodes.harvester_sim_node'
PLANNER = 'iprompt_ros.nodes.planner_node'
SCENES = ('c_iv', 'c_iii', 'fig7b')


def _busy_loops(count: int) -> list[subprocess.Popen]:
    """``count`` processes spinning a core each, as a loaded machine."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(count)]


def _comparable(value):
    """Return ``value`` with every NaN as the string 'nan'.

    NaN != NaN, and a fruit the funnel never came near reports NaN distances: two equal runs
    compared unequal.
    """
    if isinstance(value, float) and math.isnan(value):
        return 'nan'
    if isinstance(value, (list, tuple)):
        return type(value)(_comparable(v) for v in value)
    return value


def _picks(harness, tmp_path, load: int) -> tuple[list, list]:
    """Pick SCENES with the simulation and the planner, this test a client; what was reported."""
    me = harness.node.get_fully_qualified_name()
    sim = harness.start('harvester_sim_node', node_argv(
        SIM, scene=SCENES[0], real_time_factor=0.0, sync__wait_for=f'/planner_node,{me}'))
    planner = harness.start('planner_node', node_argv(PLANNER, use_sim_time=True,
                                                      detections_reliability='reliable'))
    client = HarvesterClient(harness.node, harness.executor)
    hogs = _busy_loops(load)
    try:
        assert client.wait_participants(['/planner_node', me], 60.0), planner.tail(20)
        for scene in SCENES:
            assert client.load_scene(scene, plans=2), sim.tail(20)
            before = len(client.pick_reports)
            answer = client.pick_all()
            assert answer.success, answer.message
            ripe = 2 if scene == 'c_iii' else 1
            assert client.wait_for_picks(before + ripe, 60.0), planner.tail(20)
    finally:
        for hog in hogs:
            hog.kill()
        client.close()
        harness.close()
    picks = [(r.header.stamp.sec, r.header.stamp.nanosec, r.start_time.sec,
              r.start_time.nanosec, r.scene, r.target_id, r.outcome, r.execution_time,
              r.target_displacement, [(f.fruit_id, f.d_min, f.d_max, f.contact) for f in r.fruits])
             for r in client.pick_reports]
    plans = [(p.header.stamp.sec, p.header.stamp.nanosec, p.detections_stamp.sec,
              p.detections_stamp.nanosec, p.target_id, p.duration, p.answer_time,
              [(v.kind, v.fruit_id, v.position.x, v.position.y, v.position.z)
               for v in p.via_points], [(n.fruit_id, n.action, n.reason) for n in p.neighbours])
             for p in client.plan_reports]
    return _comparable(picks), _comparable(plans)


def test_the_same_picks_give_the_same_reports_however_busy_the_machine(tmp_path):
    from iprompt_ros.graph import Harness, free_domain

    runs = []
    for load in (0, 2):             # quiet, then a busy loop on each core
        domain = free_domain()
        harness = Harness(tmp_path / f'load{load}', domain=domain)
        runs.append(_picks(harness, tmp_path, load))
    (quiet_picks, quiet_plans), (busy_picks, busy_plans) = runs
    assert len(quiet_picks) == 4 and all(p[6] == 'cut' for p in quiet_picks), quiet_picks
    assert busy_picks == quiet_picks
    # plan time is wall time; everything else of every plan, its stamps included, is the same
    assert busy_plans == quiet_plans
    assert all(p[6] == 0.0 for p in quiet_plans)        # no answer time modelled


def test_a_participant_that_hangs_is_left_out_and_the_clock_goes_on(harness):
    me = harness.node.get_fully_qualified_name()
    sim = harness.start('harvester_sim_node', node_argv(
        SIM, scene='c_iv', real_time_factor=0.0, sync__timeout=1.0,
        sync__wait_for=f'/planner_node,{me}'))
    planner = harness.start('planner_node', node_argv(PLANNER, use_sim_time=True))
    client = HarvesterClient(harness.node, harness.executor)
    assert client.wait_participants(['/planner_node', me], 60.0)
    assert client.wait_frames(3, 20.0)
    os.kill(planner.pid, signal.SIGSTOP)
    try:
        began = time.monotonic()
        assert client.wait_frames(20, 30.0), sim.tail(20)
        assert time.monotonic() - began < 20.0
        assert client.wait_graph(lambda: 'did not answer its turn' in sim.text(), 5.0)
        assert 'planner_node' not in client.lockstep.clock.participants
        line = next(x for x in sim.text().splitlines() if 'did not answer its turn' in x)
        assert '/planner_node' in line and 'sync.timeout 1 s' in line and 'goes on' in line
    finally:
        os.kill(planner.pid, signal.SIGCONT)
    client.close()


def test_a_client_holds_the_clock_while_its_own_code_runs(harness):
    from rosgraph_msgs.msg import Clock

    me = harness.node.get_fully_qualified_name()
    sim = harness.start('harvester_sim_node', node_argv(
        SIM, scene='c_iv', real_time_factor=0.0, sync__timeout=0.5, sync__wait_for=me))
    client = HarvesterClient(harness.node, harness.executor)
    clock: list[float] = []
    harness.node.create_subscription(
        Clock, '/clock', lambda m: clock.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    assert client.wait_participants([me], 60.0)
    assert client.wait_frames(2, 20.0)
    # Its own code runs for 1.5 s (a graph wait keeps the clock standing), three times
    # sync.timeout: it says it lives, the clock stands and waits for it.
    client.wait_graph(lambda: False, 0.5)               # /clock up to where it stands
    stood = max(clock)
    assert client.wait_graph(lambda: False, 1.0) is False
    assert max(clock) == stood == client.frame_stamps[-1], (stood, clock[-5:])
    assert 'did not answer' not in sim.text()
    # what a lane's timed-out wait reports of where it stood
    assert client.lockstep.describe().startswith('synchronous: turn '), client.lockstep.describe()
    assert ' held; last turn' in client.lockstep.describe(), client.lockstep.describe()
    assert client.wait_frames(2, 20.0)                   # it waits on the simulation: it runs
    client.wait_graph(lambda: False, 0.2)
    assert max(clock) > stood
    client.close()


def test_in_real_time_nothing_waits_for_turns(harness):
    me = harness.node.get_fully_qualified_name()
    sim = harness.start('harvester_sim_node', node_argv(
        SIM, scene='c_iv', real_time_factor=1.0, sync__wait_for=me))
    client = HarvesterClient(harness.node, harness.executor)
    assert client.wait_graph(lambda: client.lockstep.clock is not None, 30.0), sim.tail(20)
    assert not client.lockstep.clock.synchronous
    assert client.wait_participants([me], 1.0)          # nothing to join: the clock runs free
    assert client.wait_frames(3, 20.0) and not client.lockstep.synchronous
    assert client.lockstep.describe() == 'the clock runs free for this node'
    client.close()
