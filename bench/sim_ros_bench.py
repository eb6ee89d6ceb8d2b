#!/usr/bin/env python3
"""How many times faster than real time one C_IV pick runs through the whole ROS system.

The simulation node runs in a subprocess with ``real_time_factor`` 0 (as fast as it can) on a ROS
domain of its own, localhost discovery; this process plans the pick with the I-ProMP planner
(config/scenes/c_iv.yaml, from the arm's home), sends it as a FollowJointTrajectory goal and waits
for the result. Simulated time is the pick's duration from ``~/pick_report`` (start of the pick to
the cut), wall time the goal's round trip (send to result). Before every repeat, ``~/reset`` puts
the scene and the arm back.

The node runs once per ``--sources`` entry (``detector.source``: ``truth`` publishes the true
centres; ``camera`` renders every view of config/harvester_sim.yaml's camera and runs the detector
model at ``detection_rate`` through the whole pick), so the camera's cost is measured beside the
truth's in the same run. For comparison, the same trajectory through the physics alone
(``Harvester.run_pick``, no ROS) in this process.

    python bench/sim_ros_bench.py [--repeats N] [--sources truth,camera]

Prints each pick, then per source the best and median ratios against the target (5x real time),
and the camera's median against the truth's.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from iprompt_ros import graph  # noqa: E402

TARGET_RATIO = 5.0


def physics_only(plan) -> tuple[float, float]:
    """Return the planned pick in the bare Harvester: simulated and wall seconds."""
    from iprompt_ros.config.resources import config_path
    from iprompt_ros.planning.scene import Scene
    from iprompt_ros.sim.controller import JointTrajectory
    from iprompt_ros.sim.harvester import Harvester

    with Harvester() as harvester:
        harvester.load_scene(Scene.from_yaml(config_path('scenes', 'c_iv.yaml')))
        harvester.reset()
        trajectory = JointTrajectory.from_path(plan)
        best = None
        for _ in range(3):
            harvester.reset()
            start = time.perf_counter()
            result = harvester.run_pick(trajectory)
            wall = time.perf_counter() - start
            if best is None or wall < best[1]:
                best = (result.duration, wall, result.outcome)
    return best


def run_source(source: str, repeats: int, plan) -> list[float]:
    """Return the real-time ratio of each of ``repeats`` picks, the node on ``source``."""
    domain = graph.free_domain()
    log = Path('/tmp') / f'sim_ros_bench_{os.getpid()}_{source}.log'
    process = graph.start(
        'harvester_sim_node',
        graph.node_argv('iprompt_ros.nodes.harvester_sim_node', scene='c_iv',
                        real_time_factor=0.0, detector__source=source),
        log,
        graph.node_env(domain),
        ROOT,
    )

    import rclpy
    from control_msgs.action import FollowJointTrajectory
    from iprompt_msgs.msg import PickReport
    from rclpy.action import ActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    from iprompt_ros.ros.conversions import joint_trajectory

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('sim_ros_bench', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    reports: list[PickReport] = []
    node.create_subscription(PickReport, '/harvester_sim_node/pick_report', reports.append,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    action = ActionClient(
        node, FollowJointTrajectory, '/scara_arm_controller/follow_joint_trajectory'
    )
    reset = node.create_client(Trigger, '/harvester_sim_node/reset')

    def wait(condition, timeout: float = 30.0) -> bool:
        return graph.spin_until(executor, condition, timeout)

    ratios: list[float] = []
    try:
        if not action.wait_for_server(timeout_sec=30.0) or not reset.wait_for_service(
            timeout_sec=30.0
        ):
            raise RuntimeError(f'the simulation node did not come up; its log: {log}')
        for k in range(repeats):
            future = reset.call_async(Trigger.Request())
            wait(future.done)
            count = len(reports)
            goal = FollowJointTrajectory.Goal(trajectory=joint_trajectory(plan, 'arm_base'))
            start = time.perf_counter()
            sent = action.send_goal_async(goal)
            wait(sent.done)
            result_future = sent.result().get_result_async()
            wait(result_future.done)
            wall = time.perf_counter() - start
            result = result_future.result().result
            wait(lambda: len(reports) > count, 5.0)
            report = reports[-1] if len(reports) > count else None
            simulated = report.execution_time if report is not None else float('nan')
            ratios.append(simulated / wall)
            print(
                f'{source} pick {k}: error_code {result.error_code} ({result.error_string}); '
                f'outcome {report.outcome if report else None}, simulated {simulated:.3f} s in '
                f'{wall * 1e3:.1f} ms wall: {ratios[-1]:.1f}x real time'
            )
    finally:
        action.destroy()
        executor.remove_node(node)
        node.destroy_node()
        context.try_shutdown()
        process.stop()
    return ratios


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--repeats', type=int, default=5)
    parser.add_argument('--sources', default='truth,camera',
                        help='detector.source values to run the node with, comma-separated')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    from iprompt_ros.config.resources import config_path
    from iprompt_ros.planning.planner import IProMPPlanner
    from iprompt_ros.planning.scene import Scene

    scene = Scene.from_yaml(config_path('scenes', 'c_iv.yaml'))
    planner = IProMPPlanner()
    plan = planner.plan(np.asarray(planner.params.arm.home_position), 'target', scene)
    print(f'C_IV pick: planned trajectory {plan.duration:.3f} s, {len(plan.times)} points')
    medians = {}
    for source in args.sources.split(','):
        try:
            ratios = run_source(source, args.repeats, plan)
        except RuntimeError as error:
            print(error)
            return 1
        best, medians[source] = max(ratios), statistics.median(ratios)
        print(
            f'{source}, through ROS: best {best:.1f}x, median {medians[source]:.1f}x real time; '
            f'target {TARGET_RATIO:.0f}x: '
            f'{"met" if medians[source] >= TARGET_RATIO else "NOT met"}'
        )
    if 'truth' in medians and 'camera' in medians:
        print(f'camera / truth (median ratios, the same run): '
              f'{medians["camera"] / medians["truth"]:.2f}')

    simulated, wall, outcome = physics_only(plan)
    print(
        f'physics only (Harvester.run_pick, no ROS, best of 3): {outcome}, simulated '
        f'{simulated:.3f} s in {wall * 1e3:.1f} ms: {simulated / wall:.1f}x real time'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
