"""``iprompt-demo --arms 2``: the two-arm robot picks a polytunnel row (issue 13).

First its first arm alone (the other standing at home without a planner), then, the simulation
reset to the row, both arms with the allocator; per arm and for the robot: picks, cycle times,
picks per hour, arm-arm contacts and fruits assigned twice.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

#: The bundled row the two-arm demo picks by default.
ROW = 'rows/polytunnel_row'
#: This program's node: a client of the simulation that takes turns on its clock.
CLIENT_NODE = 'harvester_demo'

# -- two arms (issue 13) --------------------------------------------------------------------------
#: The arm-arm contacts harvester_sim_node logs (each aborts the goal of an arm touching).
CONTACT = 'arm-arm contact'


@dataclass
class ArmPick:
    """One pick of one arm in a two-arm run: the arm, its pick report and its plan's time."""

    arm: str
    report: Any
    plan_s: float
    received: float                     # wall time the report arrived (monotonic s)
    answer_s: float = math.nan          # how long the arm waited for the plan (sim clock)

    @property
    def cycle_s(self) -> float:
        """Time the arm waited for its plan, then the execution (the simulation's clock)."""
        from iprompt_ros.sim.metrics import cycle_time

        return cycle_time(self.answer_s, float(self.report.execution_time))

    @property
    def start(self) -> float:
        from iprompt_ros.ros.reports import seconds

        return seconds(self.report.start_time)

    @property
    def end(self) -> float:
        return self.start + float(self.report.execution_time)


@dataclass
class Phase:
    """One pass of the row: the arms that picked, their picks, what the allocator decided."""

    name: str
    arms: list[str]
    picks: list[ArmPick]
    allocations: list[Any]
    began: float                        # wall time the first fruit was given (monotonic s)
    contacts: int                       # arm-arm contacts logged by the simulation meanwhile

    def cut(self, arm: str | None = None) -> list[str]:
        """Return the fruits (simulation ids) cut, by ``arm`` or by any."""
        return [p.report.target_id for p in self.picks
                if p.report.success and (arm is None or p.arm == arm)]

    def arm_picks_per_hour(self, arm: str) -> float:
        """sim.metrics.picks_per_hour of the arm's picks (cycle time: plan + execution)."""
        from iprompt_ros.sim.metrics import picks_per_hour

        mine = [p for p in self.picks if p.arm == arm]
        return picks_per_hour([p.cycle_s for p in mine], [bool(p.report.success) for p in mine])

    def sim_span(self) -> float:
        """Return simulated seconds from the first pick's start to the last pick's end.

        That is the row's time on the simulation's clock, with the arms working in parallel.
        """
        if not self.picks:
            return math.nan
        return max(p.end for p in self.picks) - min(p.start for p in self.picks)

    def wall_span(self) -> float:
        """Return wall seconds from the allocator's first pick decision to the last pick report."""
        return max(p.received for p in self.picks) - self.began if self.picks else math.nan

    def robot_picks_per_hour(self, clock: str = 'sim') -> float:
        """Fruits cut per hour of the whole row on ``clock`` (sim or wall)."""
        span = self.sim_span() if clock == 'sim' else self.wall_span()
        return 3600.0 * len(self.cut()) / span if span > 0 else math.nan

    def allocation(self) -> Any:
        """Return the allocator's decisions, counted as `iprompt-report` counts them in a bag."""
        from iprompt_ros.analysis.arms import AllocationFigures

        return AllocationFigures.of(self.arms, self.allocations)


def planner_argv(arm: Any, robot_frame: str, row: str, folder: Path) -> list[str]:
    """planner_node in the arm's namespace, with its parameters in a generated file."""
    import yaml

    from iprompt_ros.config.arms import parameter_file
    from iprompt_ros.config.params import PlannerNodeParams
    from iprompt_ros.graph import node_argv

    overrides = arm.planner_overrides(robot_frame, PlannerNodeParams.default().action_name)
    # The allocator asks for each pick: no plan on every detection frame (two planners and
    # the simulation share the machine).
    # The allocator's frames, reliable: the synchronous clock waits for every one.
    overrides.update(plan_on_detections=False, scene=row, detections_reliability='reliable')
    path = folder / f'planner_{arm.name}.yaml'
    path.write_text(yaml.safe_dump(parameter_file(overrides), sort_keys=False))
    return node_argv('iprompt_ros.nodes.planner_node', use_sim_time=True) + [
        '-r', f'__ns:=/{arm.name}', '--params-file', str(path)]


def run_two_arms(row: str, output: Path | None, rtf: float, timeout: float, log_dir: Path,
                 baseline: bool = True, kill_after: int | None = None,
                 synchronous: bool = True) -> list[Phase]:
    """Pick the row ``row`` with the two-arm robot, first with one arm, then with both.

    The first pass (``baseline``) runs its first arm alone, the other standing at home without a
    planner; then, the simulation reset to the row, both arms pick. Each pass ends when the
    allocator says it is finished. ``kill_after``: SIGKILL the first arm's planner once that many
    fruits are cut in the two-arm pass. ``synchronous``: with ``rtf`` 0 the simulation's clock
    waits for the nodes' turns and this program's (sync.enabled).
    """
    import dataclasses as dc

    import rclpy
    from iprompt_msgs.msg import Allocation, PickReport, PlanReport
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from iprompt_ros.bag import messages_recorded
    from iprompt_ros.bag.params import RecorderParams
    from iprompt_ros.config.arms import robot_arms, robot_topics
    from iprompt_ros.config.params import PlannerParams, RobotArmsParams
    from iprompt_ros.graph import HarvesterClient, Processes, node_argv

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    log_dir.mkdir(parents=True, exist_ok=True)
    config = RobotArmsParams.default()
    arms = robot_arms(dc.replace(config.arms, count=2), PlannerParams.default())
    names = [a.name for a in arms]
    processes = Processes()
    sim_log = log_dir / 'harvester_sim_node.log'
    # The clock starts once this program takes turns; the planners and the allocator join while it
    # stands (wait_participants): every run alike.
    processes.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', arms__count=2, scene=row,
        real_time_factor=rtf, sync__enabled=synchronous, sync__wait_for=f'/{CLIENT_NODE}'),
        sim_log)
    if output is not None:
        topics = robot_topics(arms, list(RecorderParams.default().topics))
        processes.start('run_recorder_node', node_argv(
            'iprompt_ros.nodes.run_recorder_node', use_sim_time=True, output=output,
            flush_period=0.5, metadata_period=0.2, topics=topics),
            log_dir / 'run_recorder_node.log')
    rclpy.init()
    node = rclpy.create_node(CLIENT_NODE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = HarvesterClient(node, executor, period=0.05, frames=False)
    picks: list[ArmPick] = []
    plans: dict[str, list] = {name: [] for name in names}
    allocations: list = []
    latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    began = [time.monotonic()]

    used = {name: 0 for name in names}      # plan reports of each arm matched to a pick

    def on_pick(name: str, report) -> None:
        # A move without a plan of its planner is the allocator sending the arm home, no pick.
        if time.monotonic() < began[0] or len(plans[name]) <= used[name]:
            return
        used[name] = len(plans[name])
        plan = plans[name][-1]
        picks.append(ArmPick(name, report, plan.plan_time, time.monotonic(), plan.answer_time))
        print(format_arm_pick(picks[-1]), flush=True)

    allocation_total = [0]                      # over every pass, as the bag counts them

    def on_allocation(message) -> None:
        allocations.append(message)
        allocation_total[0] += 1
        if first_start[0] is None and any(d.started for d in message.decisions):
            first_start[0] = time.monotonic()

    # Counted (client.lockstep): each of this program's turns holds every report and decision
    # sent before it, and a new one gives it a turn.
    subscribe = client.lockstep.subscribe
    for arm in arms:
        subscribe(PlanReport, arm.topic('planner_node/plan_report'), plans[arm.name].append, deep,
                  rank=0)
        subscribe(PickReport, arm.topic('pick_report'), lambda m, n=arm.name: on_pick(n, m),
                  latched, rank=1)
    first_start: list[float | None] = [None]       # wall time the pass's first fruit was given
    subscribe(Allocation, '/allocator_node/allocation', on_allocation, latched, rank=2)

    def contacts() -> int:
        return sim_log.read_text(errors='replace').count(CONTACT) if sim_log.exists() else 0

    def check_alive() -> None:
        for process in processes.started:
            if not process.alive() and process.name != killed[0]:
                raise RuntimeError(f'{process.name} exited (see {process.log})')

    killed = ['']
    phases: list[Phase] = []
    passes = ([names[:1]] if baseline else []) + [names]
    try:
        for k, active in enumerate(passes):
            for arm in arms:
                if arm.name in active and not processes.running([f'planner_{arm.name}']):
                    argv = planner_argv(arm, config.robot_frame, row, log_dir)
                    processes.start(f'planner_{arm.name}', argv,
                                    log_dir / f'planner_{arm.name}.log')
            services = [f'{arm.topic("planner_node/pick_next")}' for arm in arms
                        if arm.name in active]
            if not (client.wait_graph(lambda: all(_has_service(node, s) for s in services), 60.0)
                    and client.wait_participants([f'/{CLIENT_NODE}'] + [
                        arm.topic('planner_node') for arm in arms if arm.name in active], 60.0)):
                raise RuntimeError(f'the planners did not come up (see {log_dir})')
            if k == 0 and output is not None:
                # Record from the first pick on: the recorder and this node listen to each arm's
                # pick reports.
                reports = [arm.topic('pick_report') for arm in arms]
                if not client.wait_graph(
                        lambda: all(node.count_subscribers(t) >= 2 for t in reports), 30.0):
                    print('warning: the recorder did not subscribe in time', flush=True)
            if k > 0:
                if not client.reset(30.0).success:
                    raise RuntimeError(f'the simulation did not reset to {row} (see {sim_log})')
            name = 'one arm' if len(active) == 1 else 'two arms'
            print(f'\n{name}: {", ".join(active)} picking {row}', flush=True)
            del allocations[:]
            first_pick, at_start = len(picks), contacts()
            began[0], first_start[0] = time.monotonic(), None
            processes.start('allocator_node', node_argv(
                'iprompt_ros.nodes.allocator_node', use_sim_time=True, arms__count=2),
                log_dir / f'allocator_node-{k}.log')
            if not client.wait_participants(['/allocator_node'], 60.0):
                raise RuntimeError(f'the allocator did not come up (see {log_dir})')

            def finished() -> bool:
                check_alive()
                if (kill_after is not None and len(active) > 1 and not killed[0]
                        and sum(p.report.success for p in picks[first_pick:]) >= kill_after):
                    killed[0] = f'planner_{names[0]}'
                    processes.running([killed[0]])[0].kill()
                    print(f'killed {killed[0]} (SIGKILL)', flush=True)
                return bool(allocations) and allocations[-1].finished and any(
                    d.started for m in allocations for d in m.decisions)

            limit = timeout * max(1, len(_ripe_ids(row)))
            if not client.wait(finished, limit):
                raise RuntimeError(f'the row was not finished within {limit:.0f} s '
                                   f'(see {log_dir})')
            # Its last decision (finished) is in the bag before the allocator goes: a reliable
            # sample its writer takes away before the recorder acknowledged it is lost (seen once
            # in the tests).
            if output is not None and not client.wait_graph(
                    lambda: (messages_recorded(output, '/allocator_node/allocation')
                             >= allocation_total[0]),
                    10.0):
                print('warning: the bag does not hold every allocation after 10 s', flush=True)
            processes.stop(['allocator_node'], grace=10.0)
            phases.append(Phase(name, list(active), picks[first_pick:], list(allocations),
                                first_start[0] or began[0], contacts() - at_start))
        if output is not None and not client.wait_graph(
                lambda: sum(messages_recorded(output, a.topic('pick_report')) for a in arms)
                >= len(picks),
                10.0):
            print('warning: the bag does not hold every pick report after 10 s', flush=True)
    finally:
        client.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        processes.stop([p.name for p in processes.started if p.name != 'run_recorder_node'],
                       grace=15.0)
        processes.stop(grace=15.0)
    return phases


def _has_service(node: Any, name: str) -> bool:
    return any(service == name for service, _ in node.get_service_names_and_types())


def _ripe_ids(row: str) -> list[str]:
    from iprompt_ros.planning.scene import load_scene

    scene = load_scene(row)
    return list(scene.ripe_ids) if scene is not None else []


def format_arm_pick(pick: ArmPick) -> str:
    report = pick.report
    return (f'| {pick.arm} | {report.target_id or "-"} | '
            f'{"yes" if report.success else "NO (" + report.outcome + ")"} | '
            f'{pick.plan_s * 1e3:.2f} | {report.execution_time:.2f} | {pick.cycle_s:.2f} |')


ARM_HEADER = ('| arm | target | picked | plan ms | execution s | cycle s |\n'
              '|---|---|---|---|---|---|')


def row_figures(phases: Sequence[Phase], ripe: Sequence[str]) -> tuple[list[str], bool]:
    """Return the figures of a two-arm run as printed lines.

    And whether every pick ran as it should: every ripe fruit the one arm cut cut by the two, no
    arm-arm contact, no fruit assigned twice. How much faster two arms pick is a figure, not a
    verdict (a benchmark's business).
    """
    lines = ['', '| pass | arm | picks | cut | picks per hour (cycle time) |',
             '|---|---|---|---|---|']
    for phase in phases:
        for arm in phase.arms:
            mine = [p for p in phase.picks if p.arm == arm]
            lines.append(f'| {phase.name} | {arm} | {len(mine)} | {len(phase.cut(arm))} | '
                         f'{phase.arm_picks_per_hour(arm):.0f} |')
    lines += ['', '| pass | fruits cut | of ripe | row time sim s | wall s | robot picks per hour '
              '(sim clock) | (wall clock) | arm-arm contacts | assigned twice | re-assigned |',
              '|---|---|---|---|---|---|---|---|---|---|']
    ok = True
    for phase in phases:
        counted = phase.allocation()
        twice = counted.assigned_twice
        lines.append(f'| {phase.name} | {len(phase.cut())} | {len(ripe)} | '
                     f'{phase.sim_span():.2f} | {phase.wall_span():.2f} | '
                     f'{phase.robot_picks_per_hour("sim"):.0f} | '
                     f'{phase.robot_picks_per_hour("wall"):.0f} | {phase.contacts} | '
                     f'{len(twice)} | {counted.retries} |')
        ok &= phase.contacts == 0 and not twice and len(set(phase.cut())) == len(phase.cut())
    two = phases[-1]
    if len(phases) > 1:
        one = phases[0]
        missed = sorted(set(one.cut()) - set(two.cut()))
        ratio = two.robot_picks_per_hour('sim') / one.robot_picks_per_hour('sim')
        wall = two.robot_picks_per_hour('wall') / one.robot_picks_per_hour('wall')
        lines += ['', f'two arms / one arm, robot picks per hour: {ratio:.2f}x on the '
                      f'simulation\'s clock, {wall:.2f}x on the wall clock',
                  f'fruits the one arm cut that the two did not: {", ".join(missed) or "none"}']
        ok &= not missed
    return lines, ok


def two_arms_main(args: argparse.Namespace, output: Path | None, log_dir: Path) -> int:
    rows = [s for s in args.scenes.split(',') if s] if args.scenes else [ROW]
    if len(rows) != 1:
        print('iprompt-demo: --arms 2 picks one row at a time', file=sys.stderr)
        return 2
    row = rows[0]
    print(f'two-arm robot, row {row}; ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}; '
          f'node logs in {log_dir}' + (f'; recording to {output}' if output else ''))
    print(ARM_HEADER)
    try:
        phases = run_two_arms(row, output, args.real_time_factor, args.timeout, log_dir,
                              baseline=not args.no_baseline, synchronous=not args.free_clock)
    except RuntimeError as exc:
        print(f'iprompt-demo: {exc}', file=sys.stderr)
        return 1
    lines, ok = row_figures(phases, _ripe_ids(row))
    print('\n'.join(lines))
    bags = sorted(output.glob('*/metadata.yaml')) if output is not None else []
    if bags:
        print(f'the run is recorded in {bags[-1].parent}')
    return 0 if ok and len(phases[-1].cut()) == len(_ripe_ids(row)) else 1
