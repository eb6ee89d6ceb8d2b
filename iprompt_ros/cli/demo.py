"""``iprompt-demo``: the main job.

The simulated harvester picks every ripe fruit of the bundled scenes.

It starts ``harvester_sim_node`` (headless, as fast as possible on its synchronous clock),
``planner_node`` (on the simulation's clock) and ``run_recorder_node`` as separate processes, then
for each scene resets the simulation to it and asks the planner to pick every ripe fruit through
the FollowJointTrajectory action. The simulation's clock waits for the planner's and this
program's turns, so every figure on it is the same in every run, however busy the machine. Per
pick it prints: success, the neighbours pushed, Table I's distances and contact flags, plan time
and execution time. The run is recorded to ``runs/<timestamp>/`` (a rosbag2 bag), unless
``--no-record``.

ROS_DOMAIN_ID is taken from the environment (default 0); discovery stays on this host unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from iprompt_ros.bag import messages_recorded
from iprompt_ros.cli.arguments import MAX_WAIT_S, ArgumentParser, finite_float
from iprompt_ros.cli.demo_two_arms import CLIENT_NODE, ROW, two_arms_main
from iprompt_ros.config.resources import config_path, scene_paths
from iprompt_ros.graph import PICK_REPORT
from iprompt_ros.errors import SceneError
from iprompt_ros.planning.scene import Scene, load_scene

#: harvester_sim_node's declared range of real_time_factor is [0, 1000]: a larger one would be
#: refused by the node after it started, not here.
MAX_REAL_TIME_FACTOR = 1000.0


@dataclass
class PickRow:
    """One printed row: the pick report (iprompt_msgs/PickReport), the executed plan's figures."""

    report: Any
    pushed: list[str]
    plan_ms: float
    answer_s: float = math.nan          # how long the arm waited for the plan (sim clock)

    @property
    def scene(self) -> str:
        """Scene the simulation had loaded for the pick (the report says it)."""
        return self.report.scene

    @property
    def target(self) -> str:
        return self.report.target_id

    @property
    def success(self) -> bool:
        return bool(self.report.success)

    @property
    def cycle_s(self) -> float:
        """From the detections planned on to the cut, the arm ready (sim.metrics.cycle_time).

        On the simulation's clock: the time the arm waited for the plan (PlanReport.answer_time),
        then the execution.
        """
        from iprompt_ros.sim.metrics import cycle_time

        return cycle_time(self.answer_s, float(self.report.execution_time))


def _pushed(plan, pick) -> list[str]:
    """``n2 v1+`` per push of the executed plan, named by the simulation's fruit ids."""
    from iprompt_ros.ros.reports import detection_fruit_ids, pushed_fruits

    return [f'{fruit or detection} {direction}'
            for detection, fruit, direction in pushed_fruits(plan, detection_fruit_ids(pick))]


def run(scenes: Sequence[str], output: Path | None, rtf: float, timeout: float, pushing: bool,
        log_dir: Path, strategy: str | None = None, synchronous: bool = True) -> list[PickRow]:
    """Pick every ripe fruit of ``scenes``; a row per pick.

    ``synchronous``: with ``rtf`` 0 the simulation's clock waits for the planner's and this
    program's turns (sync.enabled), so that the rows are the same in every run.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from iprompt_ros.graph import GraphError, HarvesterClient, Processes, node_argv

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    processes = Processes()
    log_dir.mkdir(parents=True, exist_ok=True)
    nodes = {
        # the clock starts once the planner and this program take turns: every run alike
        'harvester_sim_node': dict(scene=scenes[0], real_time_factor=rtf,
                                   sync__enabled=synchronous,
                                   sync__wait_for=f'/planner_node,/{CLIENT_NODE}'),
        # the paper's method also times the path the paper's way: the optimal timing
        # cuts the corners of the pushes, and Table I misses the fruit's altitude
        'planner_node': dict(use_sim_time=True, detections_reliability='reliable',
                             sip__pushing=pushing, scene=scenes[0],
                             **({'sip__strategy': strategy} if strategy else {}),
                             **({'timing__mode': 'uniform'} if strategy == 'paper' else {})),
    }
    if output is not None:
        # Chunks on disk within 0.5 s, metadata.yaml (counts of what is on disk) every 0.2 s: the
        # demo reads there that every report it printed is in the bag before it stops the recorder.
        # Log times on the simulation's clock (rosbag2's --use-sim-time): the bag's timeline is
        # its headers', and iprompt-replay --clock plays that clock back.
        nodes['run_recorder_node'] = dict(use_sim_time=True, output=output, flush_period=0.5,
                                          metadata_period=0.2)
    for name, parameters in nodes.items():
        processes.start(
            name, node_argv(f'iprompt_ros.nodes.{name}', **parameters), log_dir / f'{name}.log'
        )
    rclpy.init()
    node = rclpy.create_node(CLIENT_NODE)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = HarvesterClient(node, executor, period=0.05, frames=False)
    picks, plans = client.pick_reports, client.plan_reports
    client.wait_participants(['/planner_node', f'/{CLIENT_NODE}'], 60.0)

    if output is not None:
        # Record from the first pick on: wait until the recorder listens to what the table is made
        # of. subscribers expected with the recorder: planner + recorder, recorder, this node +
        # recorder ...
        watched = {
            '/fruits/ripe': 2,
            '/planned_trajectory': 1,
            '/joint_states': 2,
            '/planner_node/plan_report': 2,
            '/harvester_sim_node/pick_report': 2,
            '/tf': 1,
            '/robot_description': 1,
        }
        if not client.wait_graph(
            lambda: all(node.count_subscribers(t) >= n for t, n in watched.items()), 30.0
        ):
            print('warning: the recorder did not subscribe to every topic in time', flush=True)

    rows: list[PickRow] = []
    try:
        for name in scenes:
            scene = Scene.from_yaml(config_path('scenes', f'{name}.yaml'))
            try:
                # the planner sees the new scene
                client.load_scene(name, plans=2, timeout=20.0)
                seen = len(picks)
                answer = client.pick_all()
            except GraphError as exc:
                raise RuntimeError(f'{exc} (see {log_dir})') from None
            if not answer.success:
                print(f'{name}: pick_all refused: {answer.message}')
                continue
            expected = len(scene.ripe_ids)
            for k in range(expected):
                if not client.wait_for_picks(seen + k + 1, timeout):
                    print(f'{name}: timed out waiting for pick {k + 1} of {expected}')
                    break
                report = picks[seen + k]
                plan = plans[-1] if plans else None
                rows.append(
                    PickRow(
                        report=report,
                        pushed=_pushed(plan, report) if plan is not None else [],
                        plan_ms=plan.plan_time * 1e3 if plan is not None else math.nan,
                        answer_s=plan.answer_time if plan is not None else math.nan,
                    )
                )
                print(format_row(rows[-1]), flush=True)
                if not report.success:
                    break
        if output is not None and not client.wait_graph(
            lambda: messages_recorded(output, PICK_REPORT) >= len(picks), 10.0
        ):
            print(
                'warning: after 10 s the bag holds '
                f'{messages_recorded(output, PICK_REPORT)} of the '
                f'{len(picks)} pick report(s) received',
                flush=True,
            )
    finally:
        client.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        # The recorder last: it drains its subscriptions when stopped (run_recorder_node.drain).
        processes.stop(['harvester_sim_node', 'planner_node'], grace=15.0)
        processes.stop(grace=15.0)
    if output is not None and messages_recorded(output, PICK_REPORT) < len(picks):
        raise RuntimeError(
            f'the bag in {output} holds {messages_recorded(output, PICK_REPORT)} of the '
            f'{len(picks)} pick '
            f'report(s) printed (see {log_dir / "run_recorder_node.log"})'
        )
    return rows


def _cm(value: float) -> str:
    return f'{value * 100:.2f}' if math.isfinite(value) else '-'


def format_row(row: PickRow) -> str:
    from iprompt_ros.ros.reports import FRUIT_ROLES

    report = row.report
    fruits = {f.fruit_id: f for f in report.fruits}
    target = fruits.get(report.target_id)
    neighbours = ', '.join(
        f'{f.fruit_id}: {_cm(f.d_min)}/{_cm(f.d_max)} cm{" contact" if f.contact else ""}'
        for f in report.fruits
        if FRUIT_ROLES[f.role] == 'neighbour' and f.reached
    )
    distances = f'{_cm(target.d_min)}/{_cm(target.d_max)}' if target is not None else '-'
    return (
        f'| {row.scene} | {row.target} | '
        f'{"yes" if row.success else "NO (" + report.outcome + ")"} | '
        f'{" ".join(row.pushed) or "-"} | {distances} | {neighbours or "-"} | {row.plan_ms:.2f} | '
        f'{report.execution_time:.2f} | {row.cycle_s:.2f} |'
    )


#: The bundled row the two-arm demo picks by default.

HEADER = (
    '| scene | target | picked | pushed (direction) | target d_min/d_max cm | neighbours at their '
    'altitude: d_min/d_max (Table I) | plan ms | execution s | cycle s |\n'
    '|---|---|---|---|---|---|---|---|---|'
)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog='iprompt-demo', description=__doc__.splitlines()[0])
    parser.add_argument('--scenes', default=None,
                        help='comma-separated bundled scene names (default: all; --arms 2: the '
                             'row)')
    parser.add_argument(
        '--real-time-factor', type=finite_float(0.0, MAX_REAL_TIME_FACTOR), default=0.0,
        help=f'0: as fast as possible (default); at most {MAX_REAL_TIME_FACTOR:g}'
    )
    parser.add_argument(
        '--timeout', type=finite_float(0.0, MAX_WAIT_S, low_open=True), default=60.0,
        help='wall seconds to wait for one pick (default 60)'
    )
    parser.add_argument('--no-push', action='store_true', help='switch SIP pushing off')
    parser.add_argument(
        '--strategy',
        choices=('geometric', 'paper'),
        help="SIP's strategy (default: config/planner.yaml's sip.strategy); paper: "
        "Algorithm 1's pushes and its uniform timing, where geometric passes most "
        'occluders',
    )
    parser.add_argument('--arms', type=int, choices=(1, 2), default=1,
                        help='2: the two-arm robot (config/arms.yaml) picks a row (--scenes, '
                             f'default {ROW}), first with one arm, then with both')
    parser.add_argument('--no-baseline', action='store_true',
                        help='--arms 2: skip the pass with one arm')
    parser.add_argument('--no-record', action='store_true', help='do not record the run')
    parser.add_argument('--free-clock', action='store_true',
                        help='with --real-time-factor 0, step as fast as possible without waiting '
                             'for the nodes\' turns (sync.enabled false): figures on the '
                             'simulation\'s clock then move with the machine\'s load')
    parser.add_argument(
        '--output', type=Path, help='bag directory (default runs/<timestamp>-<pid>)'
    )
    args = parser.parse_args(argv)
    scenes = [s for s in (args.scenes or ','.join(p.stem for p in scene_paths())).split(',') if s]
    try:            # bad input is refused before a node starts (exit 2, one line)
        for name in scenes or ([ROW] if args.arms == 2 else []):
            load_scene(name)
    except SceneError as exc:
        print(f'iprompt-demo: {exc}', file=sys.stderr)
        return 2
    # two demos started in one second differ
    stamp = f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    output = None if args.no_record else (args.output or Path('runs') / stamp).resolve()
    log_dir = (Path('log') / f'demo-{stamp}').resolve()
    if args.arms == 2:
        return two_arms_main(args, output, log_dir)
    print(
        f'harvesting {len(scenes)} scene(s); '
        f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}; node logs in {log_dir}'
        + (f'; recording to {output}' if output else '')
    )
    print(HEADER)
    try:
        rows = run(scenes, output, args.real_time_factor, args.timeout, not args.no_push, log_dir,
                   args.strategy, synchronous=not args.free_clock)
    except RuntimeError as exc:
        print(f'iprompt-demo: {exc}', file=sys.stderr)
        return 1
    picked = sum(r.success for r in rows)
    bags = sorted(output.glob('*/metadata.yaml')) if output is not None else []
    where = f'; the run is recorded in {bags[-1].parent}' if bags else ''
    from iprompt_ros.sim.metrics import picks_per_hour

    hourly = picks_per_hour([r.cycle_s for r in rows], [r.success for r in rows])
    print(
        f'\n{picked} of {len(rows)} picks succeeded, {hourly:.0f} picks per hour of cycle '
        f'time{where}'
    )
    return 0 if rows and picked == len(rows) else 1


if __name__ == '__main__':
    sys.exit(main())
