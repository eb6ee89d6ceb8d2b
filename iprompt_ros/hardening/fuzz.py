"""Fuzz: Hypothesis-generated goals and joint_trajectory messages at a running simulation.

FollowJointTrajectory goals and joint_trajectory messages, while joint_states (positions,
velocities, efforts) are checked against the limits of config/planner.yaml and
config/harvester_sim.yaml (:func:`arm_limits` derives the tracking overshoot allowed).

Hypothesis is a test dependency: it is imported only where the strategy is built.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import numpy as np

from iprompt_ros.graph import Harness, node_argv
from iprompt_ros.hardening.messages import deserialize, draining_subscription, to_seconds
from iprompt_ros.hardening.system import ACTION, SIM, TOPIC


def arm_limits() -> dict[str, np.ndarray]:
    """Return the limits the fuzz checks joint_states against.

    From config/planner.yaml and config/harvester_sim.yaml.

    ``position_slack`` (m, rad, rad) is the overshoot allowed beyond the position limits: the
    controller clips its reference to the limits, and the arm tracks it through computed torque
    whose error obeys e'' + kd e' + kp e = 0 (critically damped, omega = sqrt(kp) = 30 rad/s). A
    reference that stops dead (a hold, a preemption, the clip at a limit) while the arm moves at v
    leaves e(t) = v t exp(-omega t), whose peak is v / (e omega): at the speed limit 6.1 mm for z
    and 24.5 mrad for the revolute joints. With the efforts saturated the arm brakes later (23.4
    mrad measured at a limit), so the slack is that of the simulation's hard stops, twice this
    (iprompt_ros.sim.world): the arm never reaches them. ``velocity_factor`` is the speed allowed
    above ``arm.velocity_max``: the same error makes the joint velocity swing back by v exp(-2)
    (13.5 %) at t = 2 / omega, which adds to a reference that has reversed to full speed by then; 1
    + exp(-2). Efforts are clipped by the controller: no slack.
    """
    from iprompt_ros.params import PlannerParams
    from iprompt_ros.sim.params import SimParams

    arm, controller = PlannerParams.default().arm, SimParams.default().controller
    velocity_max = np.array(arm.velocity_max)
    return {
        'names': tuple(arm.joint_names),
        'position_min': np.array(arm.position_min),
        'position_max': np.array(arm.position_max),
        'velocity_max': velocity_max,
        'effort_max': np.array(controller.effort_max),
        'position_slack': 2.0 * controller.tracking_overshoot(velocity_max),
        'velocity_factor': np.full(3, 1.0 + math.exp(-2.0)),
    }


@dataclass
class FuzzCase:
    """One hostile input, as a recipe.

    :meth:`build` turns it into a message against the arm's state then.

    Positions are drawn in the arm's joint order, absolute or (``relative``) as offsets from where
    the arm is when the input is sent, so that a good share of the valid trajectories start near
    the arm and move it fast; ``corrupt`` then breaks one thing in the message.
    """

    via: str                          # 'action' or 'topic'
    names: list[str]                  # joint_names as sent
    rows: np.ndarray                  # (n, 3) positions or offsets, arm order
    relative: bool
    # times from the distances at this fraction of the speed limits
    speed: float
    first_time: float                 # time_from_start of the first point when not relative
    corrupt: str
    corrupt_at: int
    corrupt_value: float
    velocities: str
    accelerations: str
    stamp_offset: float | None        # header stamp = sim time + this (None: stamp 0)
    path_tolerance: list = field(default_factory=list)
    goal_tolerance: list = field(default_factory=list)
    goal_time: float = 0.0
    extra: str = ''
    wait: float = 0.1                 # wall seconds to watch before the next input
    cancel: bool = False              # cancel this goal half-way through ``wait``
    reset: bool = False               # ~/reset after it (puts the fruits back)

    def build(self, q_now: np.ndarray, t_now: float):
        """Return the FollowJointTrajectory goal or JointTrajectory message of this case."""
        from builtin_interfaces.msg import Duration, Time
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import JointComponentTolerance
        from trajectory_msgs.msg import (
            JointTrajectory,
            JointTrajectoryPoint,
            MultiDOFJointTrajectory,
        )

        from iprompt_ros.ros.stamps import sec_nanosec

        def int32(sec: int) -> int:            # a far-off time still fits the message's int32
            return max(min(sec, 2 ** 31 - 1), -2 ** 31)

        limits = arm_limits()
        low, high, vmax = limits['position_min'], limits['position_max'], limits['velocity_max']
        arm_names = list(limits['names'])
        rows = np.array(self.rows, dtype=float).reshape(-1, 3)
        if self.relative:
            rows = np.clip(q_now + rows, low, high)
        if self.corrupt == 'value' and len(rows):
            rows[self.corrupt_at % len(rows), self.corrupt_at % 3] = self.corrupt_value
        if self.corrupt == 'outside' and len(rows):
            k = self.corrupt_at % len(rows)
            rows[k, self.corrupt_at % 3] = (high if self.corrupt_value > 0 else low)[
                self.corrupt_at % 3
            ] + self.corrupt_value
        times, previous = [], q_now if self.relative else None
        t = 0.0 if self.relative else self.first_time
        for row in rows:
            if previous is not None:
                with np.errstate(all='ignore'):
                    # hostile values: the time of that point is then 1 s
                    gap = np.nan_to_num(
                        np.abs(row - previous) / vmax, nan=1.0, posinf=1.0, neginf=1.0
                    ).max()
                t += max(float(gap) / self.speed, MIN_SEGMENT)
            times.append(t)
            previous = row
        if self.corrupt == 'times' and len(times) > 1:
            k = 1 + self.corrupt_at % (len(times) - 1)
            if self.corrupt_value > 0.5:
                times[k - 1], times[k] = times[k], times[k - 1]
            elif self.corrupt_value > 0:
                times[k] = times[k - 1]
            elif self.corrupt_value > -0.5:
                times[0] = -1.0
            else:
                times[-1] = 1e6
        message = JointTrajectory(joint_names=list(self.names))
        order = [arm_names.index(n) if n in arm_names else k % 3 for k, n in enumerate(self.names)]
        for i, (row, t) in enumerate(zip(rows, times)):
            values = [float(row[j]) for j in order]
            if self.corrupt == 'length' and i == self.corrupt_at % len(rows):
                values = values[:self.corrupt_at % 3] if self.corrupt_value < 0 else values + [0.0]
            width = len(values)
            # a far-off point: its time is still an int32
            t = min(t, 2e9) if math.isfinite(t) else 2e9
            sec, nanosec = sec_nanosec(t)
            point = JointTrajectoryPoint(
                positions=values, time_from_start=Duration(sec=int32(sec), nanosec=nanosec)
            )
            mode = self.velocities
            if mode == 'zero' or (mode == 'some' and i % 2 == 0):
                point.velocities = [0.0] * width
            elif mode == 'finite':
                point.velocities = [
                    float(self.speed * vmax[j] * math.sin(7.0 * i + j)) for j in order
                ][:width]
            elif mode == 'huge':
                point.velocities = [self.corrupt_value * 1e3 or 1e308] * width
            elif mode == 'nan':
                point.velocities = [math.nan] * width
            elif mode == 'short':
                point.velocities = [0.0]
            elif mode == 'fast_end' and i == len(rows) - 1:
                point.velocities = [float(2.5 * vmax[j]) for j in order][:width]
            if self.accelerations == 'huge':
                point.accelerations = [1e9] * width
            elif self.accelerations == 'nan':
                point.accelerations = [math.nan] * width
            elif self.accelerations == 'some' and i == 0:
                point.accelerations = [0.0] * width
            elif self.accelerations == 'effort':
                point.effort = [1e6] * width
            message.points.append(point)
        if self.stamp_offset is not None:
            sec, nanosec = sec_nanosec(min(max(t_now + self.stamp_offset, 1e-9), 2 ** 31 - 1))
            message.header.stamp = Time(sec=sec, nanosec=nanosec)
        if self.via == 'topic':
            return message
        goal = FollowJointTrajectory.Goal(
            trajectory=message,
            path_tolerance=list(self.path_tolerance),
            goal_tolerance=list(self.goal_tolerance),
        )
        sec, nanosec = sec_nanosec(self.goal_time)
        goal.goal_time_tolerance = Duration(sec=int32(sec), nanosec=nanosec)
        if self.extra == 'multi_dof':
            goal.multi_dof_trajectory = MultiDOFJointTrajectory(joint_names=['virtual_joint'])
        elif self.extra == 'component':
            goal.component_path_tolerance = [
                JointComponentTolerance(joint_name=arm_names[0], component=1, position=0.1)
            ]
        return goal


#: Shortest time between generated points (s).
MIN_SEGMENT = 1e-3


class ArmUnderTest:
    """A harvester_sim_node of its own on ``h``, publishing joint_states after every physics step.

    (their ``rows``), and a FollowJointTrajectory client to send it goals one at a time.
    """

    def __init__(self, h: Harness, **sim_parameters) -> None:
        from control_msgs.action import FollowJointTrajectory
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.h, self.limits = h, arm_limits()
        h.start(
            'harvester_sim_node',
            node_argv(SIM, state_rate=1000.0, clock_period=0.004, **sim_parameters),
        )
        self.rows: list = []
        h.node.create_subscription(JointState, '/joint_states', self.rows.append,
                                   QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
        self.action = ActionClient(h.node, FollowJointTrajectory, ACTION)
        if not (
            self.action.wait_for_server(timeout_sec=30.0)
            and h.spin_until(lambda: len(self.rows) > 10, 30.0)
        ):
            raise RuntimeError('harvester_sim_node did not come up')

    def run(self, points, timeout: float = 30.0) -> tuple[str | None, str]:
        """Send a goal of ``points``.

        (trajectory_msgs/JointTrajectoryPoint, arm order) and wait for its result: (error code
        name, error_string); (None, 'no result') if none comes.
        """
        from control_msgs.action import FollowJointTrajectory
        from trajectory_msgs.msg import JointTrajectory

        from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

        goal = FollowJointTrajectory.Goal(
            trajectory=JointTrajectory(joint_names=list(self.limits['names']), points=points)
        )
        future = self.action.send_goal_async(goal)
        if self.h.spin_until(future.done, 10.0) and future.result().accepted:
            result = future.result().get_result_async()
            if self.h.spin_until(result.done, timeout):
                answer = result.result().result
                return ERROR_NAMES.get(answer.error_code), answer.error_string
        return None, 'no result'

    def peaks_since(self, before: int) -> tuple[list, np.ndarray, np.ndarray]:
        """Return the joint states after the first ``before``.

        And their peak |velocity| and |effort| (3,) each.
        """
        taken = self.rows[before:]
        if not taken:
            return taken, np.full(3, np.nan), np.full(3, np.nan)
        return (taken, np.max(np.abs([r.velocity for r in taken]), axis=0),
                np.max(np.abs([r.effort for r in taken]), axis=0))

    def close(self) -> None:
        self.action.destroy()


def sub_step_kick(h: Harness) -> dict[str, object]:
    """Return a valid goal shorter than one physics step (1 mrad of shoulder in 2 ms, twice).

    The peak joint speeds it causes, against ``arm.velocity_max``.
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    # In real time: as fast as it can run, the simulation would publish joint_states faster than
    # this process reads them, and the last one read would not be where the arm is.
    arm = ArmUnderTest(h, scene='', real_time_factor=1.0)
    rows, limits = arm.rows, arm.limits
    # Where the fuzz met it: elbow folded (less inertia about the shoulder), reached slowly, then
    # at rest.
    approach = arm.run(
        [
            JointTrajectoryPoint(
                positions=[0.2057, 1.3793, 2.5861], time_from_start=Duration(sec=4)
            )
        ],
        timeout=20.0,
    )
    if approach[0] != 'SUCCESSFUL' or not h.spin_until(
            lambda: np.max(np.abs(rows[-1].velocity)) < 1e-3, 5.0):
        raise RuntimeError(f'the arm did not come to rest at the start: {approach}')
    q = np.array(rows[-1].position)
    target = np.clip(
        q + [0.0, -1e-3, -4e-4], limits['position_min'], limits['position_max']
    ).tolist()
    before = len(rows)
    outcome, text = arm.run(
        [
            JointTrajectoryPoint(positions=target, time_from_start=Duration(nanosec=2_000_000)),
            JointTrajectoryPoint(positions=target, time_from_start=Duration(nanosec=4_000_000)),
        ],
        timeout=20.0,
    )
    h.spin_for(0.5)
    arm.close()
    _, speeds, _ = arm.peaks_since(before)
    return {'result': outcome, 'error_string': text, 'peak_speed': speeds.tolist(),
            'ratio': (speeds / limits['velocity_max']).round(3).tolist()}


def table_slam(h: Harness) -> dict[str, object]:
    """Return a goal within the joint and speed limits that lifts the funnel into a table top.

    It would lift the funnel into the underside of a table top (z 0.51, the table at 0.40) and
    sweep it along and off the edge (the fuzz's find: joints at several times their speed limits).
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    scene = h.workdir / 'far_fruit.yaml'
    scene.write_text(
        'description: the tables, and one fruit out of the arm\'s reach\nframe_id: arm_base\n'
        'table_top_z: 0.4\nfruits:\n- {id: far, ripe: true, position: [1.5, 0.3, 0.3], '
        'stem_root: [1.5, 0.3, 0.4]}\n'
    )
    arm = ArmUnderTest(h, scene=str(scene), real_time_factor=0.0)
    before = len(arm.rows)
    outcome, text = arm.run(
        [
            JointTrajectoryPoint(
                positions=[0.51, 2.529, 3.027],
                time_from_start=Duration(sec=2, nanosec=500_000_000),
            ),
            JointTrajectoryPoint(
                positions=[0.51, 0.473, 1.515],
                time_from_start=Duration(sec=4, nanosec=145_000_000),
            ),
        ]
    )
    h.spin_for(0.3)
    arm.close()
    taken, speeds, efforts = arm.peaks_since(before)
    limits = arm.limits
    return {'result': outcome, 'error_string': text, 'peak_speed': speeds.tolist(),
            'ratio': (speeds / limits['velocity_max']).round(3).tolist(),
            'effort_ratio': (efforts / limits['effort_max']).round(3).tolist(),
            'highest_z': float(max(r.position[0] for r in taken)) if taken else math.nan}


def fuzz_strategy():
    """Hypothesis strategy of :class:`FuzzCase`.

    Plausible trajectories (a good share valid, near the speed and position limits) mixed with
    wrong, missing and duplicated joints, NaN / inf / huge values, empty and oversized point lists,
    decreasing times, huge velocities and accelerations, bad tolerances and stamps in the past and
    future.
    """
    from control_msgs.msg import JointTolerance
    from hypothesis import strategies as st

    limits = arm_limits()
    names = list(limits['names'])
    low, high = limits['position_min'], limits['position_max']
    span = high - low
    hostile = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e6, -1e6, 5e-324])
    joint_names = st.sampled_from(
        ['good'] * 12 + ['missing', 'twice', 'unknown', 'empty', 'extra', 'blank']
    ).flatmap(
        lambda how: st.permutations(names).map(
            lambda n: {
                'good': n,
                'missing': n[:2],
                'twice': n + [n[0]],
                'unknown': [n[0], n[1], 'wrist'],
                'empty': [],
                'extra': n + ['scara_extra_joint'],
                'blank': ['', '', ''],
            }[how]
        )
    )
    tolerance_value = st.sampled_from(
        [0.0, 0.0, -1.0, 1e-6, 0.01, 0.1, 1.0, math.inf, -math.inf, math.nan]
    )
    tolerance = st.builds(
        JointTolerance,
        name=st.sampled_from(names * 3 + ['wrist', '']),
        position=tolerance_value,
        velocity=tolerance_value,
        acceleration=tolerance_value,
    )
    tolerances = st.one_of(st.just([]), st.just([]), st.just([]), st.lists(tolerance, max_size=4))

    @st.composite
    def case(draw) -> FuzzCase:
        n = draw(st.sampled_from([1, 1, 2, 2, 3, 3, 4, 5, 6, 8, 0, 60, 300, 2500]))
        relative = draw(st.sampled_from([True, True, True, False]))
        scale = draw(st.sampled_from([0.02, 0.1, 0.3, 1.0]))
        head = min(n, 4)
        if relative:
            rows = [
                np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 3))) * span * scale
                for _ in range(head)
            ]
        else:
            rows = [
                np.array(
                    draw(
                        st.tuples(
                            *[
                                st.one_of(
                                    st.floats(float(a), float(b)),
                                    st.sampled_from([float(a), float(b)]),
                                )
                                for a, b in zip(low, high)
                            ]
                        )
                    )
                )
                for _ in range(head)
            ]
        rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
        while len(rows) < n:                       # the rest of a long trajectory: a random walk
            step = rng.uniform(-0.01, 0.01, 3) * span
            rows.append(rows[-1] + step if relative else np.clip(rows[-1] + step, low, high))
        via = draw(st.sampled_from(['action', 'action', 'topic']))
        return FuzzCase(
            via=via,
            names=draw(joint_names),
            rows=np.array(rows).reshape(-1, 3),
            relative=relative,
            speed=draw(st.sampled_from([0.1, 0.3, 0.5, 0.6, 0.66, 0.7, 0.9, 1.0, 1.3])),
            first_time=draw(st.sampled_from([0.0, 0.5, 1.0, 2.0, 3.0])),
            corrupt=draw(st.sampled_from(['none'] * 8 + ['value', 'outside', 'times', 'length'])),
            corrupt_at=draw(st.integers(0, 2**16)),
            corrupt_value=draw(
                st.one_of(
                    hostile, st.sampled_from([1e-3, -1e-3, 0.5, -0.5, 1e-12]), st.floats(-1.0, 1.0)
                )
            ),
            velocities=draw(
                st.sampled_from(
                    ['none'] * 6
                    + ['zero', 'finite', 'finite', 'huge', 'nan', 'some', 'short', 'fast_end']
                )
            ),
            accelerations=draw(st.sampled_from(['none'] * 6 + ['huge', 'nan', 'some', 'effort'])),
            stamp_offset=draw(
                st.sampled_from([None] * 6 + [-3.0, -0.5, -0.01, 0.2, 1.0, 3.0, -1e6, 100.0, 1e9])
            ),
            path_tolerance=draw(tolerances),
            goal_tolerance=draw(tolerances),
            goal_time=draw(st.sampled_from([0.0, 0.0, 0.5, 5.0, -1.0, 1e6])),
            extra=draw(st.sampled_from([''] * 20 + ['multi_dof', 'component'])),
            wait=draw(st.sampled_from([0.0, 0.02, 0.05, 0.1, 0.1, 0.2, 0.3])),
            cancel=draw(st.sampled_from([False] * 9 + [True])),
            reset=draw(st.sampled_from([False] * 40 + [True])),
        )

    return case()


def describe(message) -> str:
    trajectory = getattr(message, 'trajectory', message)
    points = trajectory.points
    with np.errstate(all='ignore'):
        head = [np.round(list(pt.positions), 4).tolist() for pt in points[:2]]
    times = [
        round(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9, 4) for pt in points[:3]
    ]
    return (
        f'{type(message).__name__}: joints {list(trajectory.joint_names)}, {len(points)} points '
        f'{head}... at {times}..., stamp {to_seconds(trajectory.header.stamp):.3f}'
    )


@dataclass
class FuzzResult:
    goals: int = 0
    topic_messages: int = 0
    cancels: int = 0
    resets: int = 0
    # refusals logged by the node (goal ... refused / message refused)
    refused: int = 0
    executed: int = 0                         # trajectories the node started
    results: dict[str, int] = field(default_factory=dict)   # results received, by error code name
    joint_states: int = 0
    # per check: worst value per joint
    worst: dict[str, list[float]] = field(default_factory=dict)
    # joint states beyond the bounds; node errors
    escapes: list[str] = field(default_factory=list)
    alive: bool = True
    final_goal: str = ''
    wall_s: float = 0.0

    @property
    def inputs(self) -> int:
        return self.goals + self.topic_messages

    def summary(self) -> str:
        worst = '; '.join(f'{k} {np.round(v, 4).tolist()}' for k, v in self.worst.items())
        return (
            f'{self.inputs} inputs in {self.wall_s:.0f} s ({self.goals} goals, '
            f'{self.topic_messages} topic '
            f'messages, {self.cancels} cancels, {self.resets} resets): {self.refused} refused '
            'with a reason, '
            f'{self.executed} executed; results {dict(sorted(self.results.items()))}; '
            f'{self.joint_states} '
            f'joint states checked, worst: {worst}; escapes {len(self.escapes)}'
            + (f' {self.escapes[:3]}' if self.escapes else '')
            + f'; node {"alive" if self.alive else "DIED"}; final goal {self.final_goal}'
        )


def action_fuzz(
    h: Harness, examples: int = 300, seconds: float = 60.0, seed: int | None = None
) -> FuzzResult:
    """Hypothesis-generated inputs at a running harvester_sim_node.

    (scene c_iv, as fast as it can run) while every joint state is checked against
    :func:`arm_limits`.
    """
    from builtin_interfaces.msg import Duration
    from control_msgs.action import FollowJointTrajectory
    from hypothesis import HealthCheck, Phase, given, seed as hypothesis_seed, settings
    from rclpy.action import ActionClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from iprompt_ros.params import PlannerParams
    from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

    began = time.monotonic()
    limits = arm_limits()
    result = FuzzResult(
        worst={
            'position below min': [0.0] * 3,
            'position above max': [0.0] * 3,
            '|velocity| / velocity_max': [0.0] * 3,
            '|effort| / effort_max': [0.0] * 3,
        }
    )
    # (worst values start at 0: a position inside its limits counts as 0 beyond them)
    sim = h.start(
        'harvester_sim_node', node_argv(SIM, scene='c_iv', real_time_factor=0.0, state_rate=1000.0)
    )
    states: list[bytes] = []
    clock = [0.0]
    deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
    draining_subscription(
        h.node, JointState, '/joint_states', deep, lambda data, _: states.append(data)
    )
    h.node.create_subscription(
        Clock,
        '/clock',
        lambda m: clock.__setitem__(0, to_seconds(m.clock)),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    action = ActionClient(h.node, FollowJointTrajectory, ACTION)
    topic = h.node.create_publisher(JointTrajectory, TOPIC, 10)
    reset = h.node.create_client(Trigger, '/harvester_sim_node/reset')
    if not (
        action.wait_for_server(timeout_sec=30.0)
        and h.spin_until(lambda: states and clock[0] > 0, 30.0)
    ):
        raise RuntimeError(f'harvester_sim_node did not come up (see {sim.log})')
    recent: list[str] = []
    handles: list = []
    last_q = [np.zeros(3)]

    def on_result(future) -> None:
        code = future.result().result.error_code
        name = ERROR_NAMES.get(code, str(code))
        result.results[name] = result.results.get(name, 0) + 1

    def on_response(future) -> None:
        handle = future.result()
        if handle is not None and handle.accepted:
            handles.append(handle)
            handle.get_result_async().add_done_callback(on_result)

    keys = tuple(result.worst)

    def check_states() -> None:
        rows = [deserialize(data, JointState) for data in states]
        states.clear()
        if rows:
            last_q[0] = np.array(rows[-1].position)
        for message in rows:
            q, v, e = (
                np.array(message.position),
                np.array(message.velocity),
                np.array(message.effort),
            )
            result.joint_states += 1
            values = dict(
                zip(
                    keys,
                    (
                        limits['position_min'] - q,
                        q - limits['position_max'],
                        np.abs(v) / limits['velocity_max'],
                        np.abs(e) / limits['effort_max'],
                    ),
                )
            )
            for key in keys:
                result.worst[key] = np.maximum(result.worst[key], values[key]).tolist()
            now = to_seconds(message.header.stamp)
            problems = []
            if np.any(values[keys[0]] > limits['position_slack']) or np.any(
                values[keys[1]] > limits['position_slack']
            ):
                problems.append(f'position {q.tolist()} outside the limits')
            if np.any(values[keys[2]] > limits['velocity_factor']):
                problems.append(f'velocity {v.tolist()} above the limits')
            if np.any(values[keys[3]] > 1.0 + 1e-9) or not np.all(np.isfinite(e)):
                problems.append(f'effort {e.tolist()} above the limits')
            if problems:
                result.escapes.append(f'{"; ".join(problems)} at {now:.3f} s after {recent[-2:]}')

    deadline = began + seconds

    @settings(max_examples=examples, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(case=fuzz_strategy())
    def one(case: FuzzCase) -> None:
        if time.monotonic() > deadline or not sim.alive():
            return
        message = case.build(
            np.array(deserialize(states[-1], JointState).position) if states else last_q[0],
            clock[0],
        )
        recent.append(describe(message))
        del recent[:-5]
        if case.via == 'action':
            result.goals += 1
            action.send_goal_async(message).add_done_callback(on_response)
        else:
            result.topic_messages += 1
            topic.publish(message)
        h.spin_for(case.wait / 2 if case.cancel else case.wait)
        if case.cancel and handles:
            result.cancels += 1
            handles[-1].cancel_goal_async()
            h.spin_for(case.wait / 2)
        if case.reset:
            result.resets += 1
            reset.call_async(Trigger.Request())
        check_states()
        if not sim.alive():
            result.escapes.append(f'harvester_sim_node died after {recent[-2:]}')
            raise AssertionError(result.escapes[-1])

    if seed is not None:
        one = hypothesis_seed(seed)(one)
    one()
    # Still serving: a plain valid goal from where the arm is, after a reset, succeeds.
    h.spin_for(0.5)
    check_states()
    result.alive = sim.alive()
    if result.alive:
        answer = h.call(Trigger, '/harvester_sim_node/reset', Trigger.Request())
        h.spin_for(0.3)
        check_states()
        q = last_q[0]
        if answer is not None:
            target = np.clip(
                np.array(q) + [0.02, 0.05, -0.05], limits['position_min'], limits['position_max']
            )
            goal = FollowJointTrajectory.Goal(
                trajectory=JointTrajectory(
                    joint_names=list(PlannerParams.default().arm.joint_names),
                    points=[
                        JointTrajectoryPoint(
                            positions=target.tolist(), time_from_start=Duration(sec=2)
                        )
                    ],
                )
            )
            future = action.send_goal_async(goal)
            if h.spin_until(future.done, 10.0) and future.result().accepted:
                outcome = future.result().get_result_async()
                if h.spin_until(outcome.done, 30.0):
                    r = outcome.result().result
                    result.final_goal = (
                        f'{ERROR_NAMES.get(r.error_code, r.error_code)} ({r.error_string[:60]})'
                    )
        check_states()
    text = sim.text()
    # Refusals are logged at most 10 a second; a line logged after some were not says how many.
    result.refused = len(re.findall(r'(?:goal \w+|joint_trajectory message) refused', text)) + sum(
        int(n)
        for n in re.findall(
            r'refused .*\[(\d+) similar line\(s\) not logged before this one\]', text
        )
    )
    result.executed = len(re.findall(r'(?:goal \w+|topic trajectory): \d+ points over', text))
    for line in re.findall(r'.*(?:callback failed|Traceback|internal error).*', text):
        result.escapes.append(f'node: {line.strip()[:200]}')
    result.alive = sim.alive()
    action.destroy()
    result.wall_s = time.monotonic() - began
    return result
