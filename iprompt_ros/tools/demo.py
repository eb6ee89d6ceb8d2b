"""``iprompt-demo``: the main job. The simulated harvester picks every ripe fruit of the bundled scenes.

It starts ``harvester_sim_node`` (headless, as fast as possible), ``planner_node`` (on the simulation's
clock) and ``run_recorder_node`` as separate processes, then for each scene resets the simulation to it and
asks the planner to pick every ripe fruit through the FollowJointTrajectory action. Per pick it prints:
success, the neighbours pushed, Table I's distances and contact flags, plan time and execution time.
The run is recorded to ``runs/<timestamp>/`` (a rosbag2 bag), unless ``--no-record``.

ROS_DOMAIN_ID is taken from the environment (default 0); discovery stays on this host unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.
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

from iprompt_ros.graph import PICK_REPORT
from iprompt_ros.resources import config_path, scene_paths
from iprompt_ros.scene import Scene


@dataclass
class PickRow:
    """One printed row: the pick report (iprompt_msgs/PickReport) and the executed plan's figures."""

    report: Any
    pushed: list[str]
    plan_ms: float

    @property
    def scene(self) -> str:
        """The scene the simulation had loaded for the pick (the report says it)."""
        return self.report.scene

    @property
    def target(self) -> str:
        return self.report.target_id

    @property
    def success(self) -> bool:
        return bool(self.report.success)

    @property
    def cycle_s(self) -> float:
        """From the detections planned on to the cut, the arm ready (sim.metrics.cycle_time)."""
        from iprompt_ros.sim.metrics import cycle_time

        return cycle_time(self.plan_ms * 1e-3, float(self.report.execution_time))


def _pushed(plan, pick) -> list[str]:
    """``n2 v1+`` per push of the executed plan, named by the simulation's fruit ids."""
    from iprompt_ros.ros.reports import detection_fruit_ids, pushed_fruits

    return [f'{fruit or detection} {direction}'
            for detection, fruit, direction in pushed_fruits(plan, detection_fruit_ids(pick))]


def run(scenes: Sequence[str], output: Path | None, rtf: float, timeout: float, pushing: bool,
        log_dir: Path, strategy: str | None = None) -> list[PickRow]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from iprompt_ros.graph import GraphError, HarvesterClient, Processes, node_argv

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    processes = Processes()
    log_dir.mkdir(parents=True, exist_ok=True)
    nodes = {
        'harvester_sim_node': dict(scene=scenes[0], real_time_factor=rtf),
        # the paper's method also times the path the paper's way: the optimal timing
        # cuts the corners of the pushes, and Table I misses the fruit's altitude
        'planner_node': dict(use_sim_time=True, sip__pushing=pushing, scene=scenes[0],
                             **({'sip__strategy': strategy} if strategy else {}),
                             **({'timing__mode': 'uniform'} if strategy == 'paper' else {})),
    }
    if output is not None:
        # Chunks on disk within 0.5 s, metadata.yaml (counts of what is on disk) every 0.2 s: the demo reads
        # there that every report it printed is in the bag before it stops the recorder.
        nodes['run_recorder_node'] = dict(output=output, flush_period=0.5, metadata_period=0.2)
    for name, parameters in nodes.items():
        processes.start(name, node_argv(f'iprompt_ros.nodes.{name}', **parameters), log_dir / f'{name}.log')
    rclpy.init()
    node = rclpy.create_node('harvester_demo')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = HarvesterClient(node, executor, period=0.05)
    picks, plans = client.pick_reports, client.plan_reports

    if output is not None:
        # Record from the first pick on: wait until the recorder listens to what the table is made of.
        # subscribers expected with the recorder: planner + recorder, recorder, this node + recorder ...
        watched = {'/fruits/ripe': 2, '/planned_trajectory': 1, '/joint_states': 2, '/planner_node/plan_report': 2,
                   '/harvester_sim_node/pick_report': 2, '/tf': 1, '/robot_description': 1}
        if not client.wait(lambda: all(node.count_subscribers(t) >= n for t, n in watched.items()), 30.0):
            print('warning: the recorder did not subscribe to every topic in time', flush=True)

    rows: list[PickRow] = []
    try:
        for name in scenes:
            scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
            try:
                client.load_scene(name, plans=2, timeout=20.0)        # the planner sees the new scene
                seen = len(picks)
                accepted, message = client.pick_all()
            except GraphError as exc:
                raise RuntimeError(f'{exc} (see {log_dir})') from None
            if not accepted:
                print(f'{name}: pick_all refused: {message}')
                continue
            expected = len(scene.ripe_ids)
            for k in range(expected):
                if not client.wait_for_picks(seen + k + 1, timeout):
                    print(f'{name}: timed out waiting for pick {k + 1} of {expected}')
                    break
                report = picks[seen + k]
                plan = plans[-1] if plans else None
                rows.append(PickRow(report=report, pushed=_pushed(plan, report) if plan is not None else [],
                                    plan_ms=plan.plan_time * 1e3 if plan is not None else math.nan))
                print(format_row(rows[-1]), flush=True)
                if not report.success:
                    break
        if output is not None and not client.wait(lambda: recorded(output, PICK_REPORT) >= len(picks), 10.0):
            print(f'warning: after 10 s the bag holds {recorded(output, PICK_REPORT)} of the {len(picks)} '
                  'pick report(s) received', flush=True)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        # The recorder last: it drains its subscriptions when stopped (run_recorder_node.drain).
        processes.stop(['harvester_sim_node', 'planner_node'], grace=15.0)
        processes.stop(grace=15.0)
    if output is not None and recorded(output, PICK_REPORT) < len(picks):
        raise RuntimeError(f'the bag in {output} holds {recorded(output, PICK_REPORT)} of the {len(picks)} pick '
                           f'report(s) printed (see {log_dir / "run_recorder_node.log"})')
    return rows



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

    @property
    def cycle_s(self) -> float:
        from iprompt_ros.sim.metrics import cycle_time

        return cycle_time(self.plan_s, float(self.report.execution_time))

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
        """The fruits (simulation ids) cut, by ``arm`` or by any."""
        return [p.report.target_id for p in self.picks
                if p.report.success and (arm is None or p.arm == arm)]

    def arm_picks_per_hour(self, arm: str) -> float:
        """sim.metrics.picks_per_hour of the arm's picks (cycle time: plan + execution)."""
        from iprompt_ros.sim.metrics import picks_per_hour

        mine = [p for p in self.picks if p.arm == arm]
        return picks_per_hour([p.cycle_s for p in mine], [bool(p.report.success) for p in mine])

    def sim_span(self) -> float:
        """Simulated seconds from the first pick's start to the last pick's end: the row's time
        on the simulation's clock, with the arms working in parallel."""
        if not self.picks:
            return math.nan
        return max(p.end for p in self.picks) - min(p.start for p in self.picks)

    def wall_span(self) -> float:
        """Wall seconds from the allocator's first decision to start a pick to the last pick
        report."""
        return max(p.received for p in self.picks) - self.began if self.picks else math.nan

    def robot_picks_per_hour(self, clock: str = 'sim') -> float:
        """Fruits cut per hour of the whole row on ``clock`` (sim or wall)."""
        span = self.sim_span() if clock == 'sim' else self.wall_span()
        return 3600.0 * len(self.cut()) / span if span > 0 else math.nan

    def assigned_twice(self) -> list[str]:
        """Fruits two arms worked on at once, or given again after they were cut."""
        found = set()
        for message in self.allocations:
            held = [a.fruit_id for a in message.arms if a.fruit_id]
            found.update(f for f in held if held.count(f) > 1)
            found.update(d.fruit_id for d in message.decisions
                         if d.started and d.fruit_id in message.picked)
        return sorted(found)

    def reassigned(self) -> int:
        """Starts of a fruit beyond its first (each after a failed pick)."""
        starts: dict[str, int] = {}
        for message in self.allocations:
            for d in message.decisions:
                if d.started:
                    starts[d.fruit_id] = starts.get(d.fruit_id, 0) + 1
        return sum(n - 1 for n in starts.values())


def planner_argv(arm: Any, robot_frame: str, row: str, folder: Path) -> list[str]:
    """planner_node in the arm's namespace, with its parameters in a generated file."""
    import yaml

    from iprompt_ros.arms import parameter_file
    from iprompt_ros.graph import node_argv
    from iprompt_ros.params import PlannerNodeParams

    overrides = arm.planner_overrides(robot_frame, PlannerNodeParams.default().action_name)
    # The allocator asks for each pick: no plan on every detection frame (two planners and
    # the simulation share the machine).
    overrides.update(plan_on_detections=False, scene=row)
    path = folder / f'planner_{arm.name}.yaml'
    path.write_text(yaml.safe_dump(parameter_file(overrides), sort_keys=False))
    return node_argv('iprompt_ros.nodes.planner_node', use_sim_time=True) + [
        '-r', f'__ns:=/{arm.name}', '--params-file', str(path)]


def run_two_arms(row: str, output: Path | None, rtf: float, timeout: float, log_dir: Path,
                 baseline: bool = True, kill_after: int | None = None) -> list[Phase]:
    """Pick the row ``row`` with the two-arm robot: first (``baseline``) with its first arm
    alone, the other standing at home without a planner; then, the simulation reset to the row,
    with both arms. Each pass ends when the allocator says it is finished. ``kill_after``: SIGKILL
    the first arm's planner once that many fruits are cut in the two-arm pass."""
    import dataclasses as dc

    import rclpy
    from iprompt_msgs.msg import Allocation, PickReport, PlanReport
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from iprompt_ros.arms import robot_arms, robot_topics
    from iprompt_ros.graph import HarvesterClient, Processes, node_argv
    from iprompt_ros.params import PlannerParams, RobotArmsParams
    from iprompt_ros.recording.params import RecorderParams

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    log_dir.mkdir(parents=True, exist_ok=True)
    config = RobotArmsParams.default()
    arms = robot_arms(dc.replace(config.arms, count=2), PlannerParams.default())
    names = [a.name for a in arms]
    processes = Processes()
    sim_log = log_dir / 'harvester_sim_node.log'
    processes.start('harvester_sim_node', node_argv(
        'iprompt_ros.nodes.harvester_sim_node', arms__count=2, scene=row,
        real_time_factor=rtf), sim_log)
    if output is not None:
        topics = robot_topics(arms, list(RecorderParams.default().topics))
        processes.start('run_recorder_node', node_argv(
            'iprompt_ros.nodes.run_recorder_node', output=output, flush_period=0.5,
            metadata_period=0.2, topics=topics), log_dir / 'run_recorder_node.log')
    rclpy.init()
    node = rclpy.create_node('harvester_demo')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = HarvesterClient(node, executor, period=0.05)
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
        picks.append(ArmPick(name, report, plans[name][-1].plan_time, time.monotonic()))
        print(format_arm_pick(picks[-1]), flush=True)

    def on_allocation(message) -> None:
        allocations.append(message)
        if first_start[0] is None and any(d.started for d in message.decisions):
            first_start[0] = time.monotonic()

    for arm in arms:
        node.create_subscription(PickReport, arm.topic('pick_report'),
                                 lambda m, n=arm.name: on_pick(n, m), latched)
        node.create_subscription(PlanReport, arm.topic('planner_node/plan_report'),
                                 plans[arm.name].append, deep)
    first_start: list[float | None] = [None]       # wall time the pass's first fruit was given
    node.create_subscription(Allocation, '/allocator_node/allocation', on_allocation, latched)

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
            if not client.wait(lambda: all(_has_service(node, s) for s in services), 60.0):
                raise RuntimeError(f'the planners did not come up (see {log_dir})')
            if k == 0 and output is not None:
                # Record from the first pick on: the recorder and this node listen to each arm's
                # pick reports.
                reports = [arm.topic('pick_report') for arm in arms]
                if not client.wait(lambda: all(node.count_subscribers(t) >= 2 for t in reports),
                                   30.0):
                    print('warning: the recorder did not subscribe in time', flush=True)
            if k > 0:
                if not (client.reset(30.0) or (False, ''))[0]:
                    raise RuntimeError(f'the simulation did not reset to {row} (see {sim_log})')
            name = 'one arm' if len(active) == 1 else 'two arms'
            print(f'\n{name}: {", ".join(active)} picking {row}', flush=True)
            del allocations[:]
            first_pick, at_start = len(picks), contacts()
            began[0], first_start[0] = time.monotonic(), None
            processes.start('allocator_node', node_argv(
                'iprompt_ros.nodes.allocator_node', use_sim_time=True, arms__count=2),
                log_dir / f'allocator_node-{k}.log')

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
            processes.stop(['allocator_node'], grace=10.0)
            phases.append(Phase(name, list(active), picks[first_pick:], list(allocations),
                                first_start[0] or began[0], contacts() - at_start))
        if output is not None and not client.wait(
                lambda: sum(recorded(output, a.topic('pick_report')) for a in arms) >= len(picks),
                10.0):
            print('warning: the bag does not hold every pick report after 10 s', flush=True)
    finally:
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
    from iprompt_ros.resources import load_scene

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
    """The figures of a two-arm run as printed lines, and whether the run met issue 13's bar:
    every ripe fruit the one arm cut cut by the two, no arm-arm contact, no fruit assigned twice,
    and (with a one-arm pass) the robot's picks per hour >= 1.8x the one arm's."""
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
        twice = phase.assigned_twice()
        lines.append(f'| {phase.name} | {len(phase.cut())} | {len(ripe)} | '
                     f'{phase.sim_span():.2f} | {phase.wall_span():.2f} | '
                     f'{phase.robot_picks_per_hour("sim"):.0f} | '
                     f'{phase.robot_picks_per_hour("wall"):.0f} | {phase.contacts} | '
                     f'{len(twice)} | {phase.reassigned()} |')
        ok &= phase.contacts == 0 and not twice and len(set(phase.cut())) == len(phase.cut())
    two = phases[-1]
    if len(phases) > 1:
        one = phases[0]
        missed = sorted(set(one.cut()) - set(two.cut()))
        ratio = two.robot_picks_per_hour('sim') / one.robot_picks_per_hour('sim')
        wall = two.robot_picks_per_hour('wall') / one.robot_picks_per_hour('wall')
        lines += ['', f'two arms / one arm, robot picks per hour: {ratio:.2f}x on the '
                      f'simulation\'s clock, {wall:.2f}x on the wall clock (target >= 1.8x on '
                      'the simulation\'s)',
                  f'fruits the one arm cut that the two did not: {", ".join(missed) or "none"}']
        ok &= not missed and ratio >= 1.8
    return lines, ok


def recorded(output: Path, topic: str) -> int:
    """Messages of ``topic`` in the bag under ``output``, as its metadata.yaml states (0 if none yet)."""
    from iprompt_ros.recording.bag import BagError, read_metadata

    total = 0
    for path in output.glob('*/metadata.yaml'):
        try:
            entries = read_metadata(path.parent).get('topics_with_message_count') or []
        except BagError:
            continue
        total += sum(int(e['message_count']) for e in entries if e['topic_metadata']['name'] == topic)
    return total


def _cm(value: float) -> str:
    return f'{value * 100:.2f}' if math.isfinite(value) else '-'


def format_row(row: PickRow) -> str:
    from iprompt_ros.ros.reports import FRUIT_ROLES

    report = row.report
    fruits = {f.fruit_id: f for f in report.fruits}
    target = fruits.get(report.target_id)
    neighbours = ', '.join(f'{f.fruit_id}: {_cm(f.d_min)}/{_cm(f.d_max)} cm{" contact" if f.contact else ""}'
                           for f in report.fruits if FRUIT_ROLES[f.role] == 'neighbour' and f.reached)
    distances = f'{_cm(target.d_min)}/{_cm(target.d_max)}' if target is not None else '-'
    return (f'| {row.scene} | {row.target} | {"yes" if row.success else "NO (" + report.outcome + ")"} | '
            f'{" ".join(row.pushed) or "-"} | {distances} | {neighbours or "-"} | {row.plan_ms:.2f} | '
            f'{report.execution_time:.2f} | {row.cycle_s:.2f} |')


#: The bundled row the two-arm demo picks by default.
ROW = 'rows/polytunnel_row'

HEADER = ('| scene | target | picked | pushed (direction) | target d_min/d_max cm | neighbours at their '
          'altitude: d_min/d_max (Table I) | plan ms | execution s | cycle s |\n'
          '|---|---|---|---|---|---|---|---|---|')


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='iprompt-demo', description=__doc__.splitlines()[0])
    parser.add_argument('--scenes', default=None,
                        help='comma-separated bundled scene names (default: all; --arms 2: the '
                             'row)')
    parser.add_argument('--real-time-factor', type=float, default=0.0, help='0: as fast as possible')
    parser.add_argument('--timeout', type=float, default=60.0, help='wall seconds to wait for one pick')
    parser.add_argument('--no-push', action='store_true', help='switch SIP pushing off')
    parser.add_argument('--strategy', choices=('geometric', 'paper'),
                        help="SIP's strategy (default: config/planner.yaml's sip.strategy); paper: "
                             "Algorithm 1's pushes and its uniform timing, where geometric passes most "
                             'occluders')
    parser.add_argument('--arms', type=int, choices=(1, 2), default=1,
                        help='2: the two-arm robot (config/arms.yaml) picks a row (--scenes, '
                             f'default {ROW}), first with one arm, then with both')
    parser.add_argument('--no-baseline', action='store_true',
                        help='--arms 2: skip the pass with one arm')
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    parser.add_argument('--output', type=Path, help='bag directory (default runs/<timestamp>-<pid>)')
    args = parser.parse_args(argv)
    scenes = [s for s in (args.scenes or ','.join(p.stem for p in scene_paths())).split(',') if s]
    stamp = f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"   # two demos started in one second differ
    output = None if args.no_record else (args.output or Path('runs') / stamp).resolve()
    log_dir = (Path('log') / f'demo-{stamp}').resolve()
    if args.arms == 2:
        return two_arms_main(args, output, log_dir)
    print(f'harvesting {len(scenes)} scene(s); ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}; '
          f'node logs in {log_dir}' + (f'; recording to {output}' if output else ''))
    print(HEADER)
    try:
        rows = run(scenes, output, args.real_time_factor, args.timeout, not args.no_push, log_dir,
                   args.strategy)
    except RuntimeError as exc:
        print(f'iprompt-demo: {exc}', file=sys.stderr)
        return 1
    picked = sum(r.success for r in rows)
    bags = sorted(output.glob('*/metadata.yaml')) if output is not None else []
    where = f'; the run is recorded in {bags[-1].parent}' if bags else ''
    from iprompt_ros.sim.metrics import picks_per_hour

    hourly = picks_per_hour([r.cycle_s for r in rows], [r.success for r in rows])
    print(f'\n{picked} of {len(rows)} picks succeeded, {hourly:.0f} picks per hour of cycle time{where}')
    return 0 if rows and picked == len(rows) else 1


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
                              baseline=not args.no_baseline)
    except RuntimeError as exc:
        print(f'iprompt-demo: {exc}', file=sys.stderr)
        return 1
    lines, ok = row_figures(phases, _ripe_ids(row))
    print('\n'.join(lines))
    bags = sorted(output.glob('*/metadata.yaml')) if output is not None else []
    if bags:
        print(f'the run is recorded in {bags[-1].parent}')
    return 0 if ok and len(phases[-1].cut()) == len(_ripe_ids(row)) else 1


if __name__ == '__main__':
    sys.exit(main())
