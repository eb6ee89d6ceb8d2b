"""Hostile input, round two, on the simulation's side.

Goals at and past the limits, hostile scene files (damaged bags:
:mod:`iprompt_ros.hardening.damaged_bags`). ``bench/hardening.py --only hostile_sim`` runs these at
full size and prints their figures; ``test/test_hostile_sim.py`` runs them at CI size and asserts
that they find nothing.

limit_goals
    FollowJointTrajectory goals at a running harvester_sim_node (no scene, as fast as it runs),
    each joint and side: last points on a limit at speed and short of it with and without room to
    stop, at rest on a limit, past it by a hair and by more, through it with velocities, fast
    straight at it, and first points far from the arm at time 0 after in-range changes of
    ``start_tolerance``; every kind with a rotation of path, goal and goal-time tolerances
    (default, erased, tight, loose, infinite) and of the node's default tolerances. Every joint
    state is checked against ``arm.position_min/max`` (to pybullet's integration,
    ``POSITION_SLACK``), ``arm.velocity_max`` and ``controller.effort_max``, every goal must be
    answered, and what must be refused is.
hostile_scenes
    The simulation's ``scene`` parameter set to hostile files: an alias bomb, deep nesting, a
    recursive alias, thousands of fruits, an oversized file, binary, a FIFO, a device, a directory,
    stems that cannot be built, NaN, missing fields, and (full size) random mutations of a good
    file. Every request must be answered within ``ANSWER_WITHIN`` seconds, refused with a reason
    (the scene before still detected) or accepted and in effect (its fruits detected); a good scene
    after them takes effect, and ``~/reset`` with its file gone keeps it.
"""

from __future__ import annotations

import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iprompt_ros.graph import Harness, node_argv
from iprompt_ros.hardening.fuzz_cases import arm_limits
from iprompt_ros.hardening.messages import deserialize, draining_subscription, to_seconds
from iprompt_ros.hardening.system import ACTION, SIM

#: How far (m, rad) a joint may be seen past a position limit: pybullet's integration (1.8e-6
#: measured), not the controller (which brakes for the limits at arm.acceleration_max).
POSITION_SLACK = 1e-4
#: Relative slack on the speed limits (rounding of the velocity limiter's bound).
SPEED_SLACK = 1e-6
#: Seconds within which every SetParameters request must be answered.
ANSWER_WITHIN = 10.0


def _figures(values: dict[str, object]) -> str:
    return ', '.join(f'{k} {v}' for k, v in values.items())


# == goals at and past the limits
# ========================================================================
#: Tolerance values of control_msgs/JointTolerance: default, erased, tight, loose, infinite.
TOLERANCE_VALUES = (0.0, -1.0, 1e-6, 0.05, 1.0, math.inf)
GOAL_TIMES = (0.0, 0.05, 1.0, 10.0)
#: Node defaults (default_path_tolerance, default_goal_tolerance, stopped_velocity_tolerance) tried
#: in turn.
NODE_TOLERANCES = (
    ([0.0] * 3, [0.0] * 3, 0.01),
    ([0.02] * 3, [0.01] * 3, 0.05),
    ([1e-6] * 3, [1e-6] * 3, 0.0),
)
START_TOLERANCES = (0.05, 0.5, 2.0, 10.0)
#: Kinds of goal and whether each must be refused (None: either answer is right).
KINDS = {
    'end_on_limit_moving': True,
    'end_without_room': True,
    'end_with_room': False,
    'on_limit_at_rest': False,
    'past_limit_1e-6': True,
    'past_limit_1e-3': True,
    'through_limit': True,
    'fast_to_limit': None,
    'far_first_point': None,
    'anywhere_at_time_zero': False,
}


@dataclass
class LimitResult:
    goals: int = 0
    answered: int = 0
    results: dict[str, int] = field(default_factory=dict)
    joint_states: int = 0
    # worst metres / radians past a limit
    beyond: list[float] = field(default_factory=lambda: [0.0] * 3)
    speed_ratio: list[float] = field(default_factory=lambda: [0.0] * 3)
    effort_ratio: list[float] = field(default_factory=lambda: [0.0] * 3)
    escapes: list[str] = field(default_factory=list)
    alive: bool = True
    wall_s: float = 0.0

    def summary(self) -> str:
        return (
            f'{self.goals} goals in {self.wall_s:.0f} s ({self.answered} answered): results '
            f'{dict(sorted(self.results.items()))}; {self.joint_states} joint states, worst past '
            f'a position limit {np.round(self.beyond, 7).tolist()} (m, rad, rad), peak speed '
            f'{np.round(self.speed_ratio, 4).tolist()} x velocity_max, peak effort '
            f'{np.round(self.effort_ratio, 4).tolist()} x effort_max; escapes {len(self.escapes)}'
            + (f' {self.escapes[:3]}' if self.escapes else '')
            + f'; node {"alive" if self.alive else "DIED"}'
        )


def _tolerances(k: int):
    """Return the k-th combination of goal tolerances.

    Every value on every joint and field in turn.
    """
    from builtin_interfaces.msg import Duration
    from control_msgs.msg import JointTolerance

    names = arm_limits()['names']
    values = TOLERANCE_VALUES
    path = [
        JointTolerance(
            name=n,
            position=values[(k + j) % len(values)],
            velocity=values[(k + 2 * j + 1) % len(values)],
        )
        for j, n in enumerate(names)
    ]
    goal = [
        JointTolerance(
            name=n,
            position=values[(k + j + 3) % len(values)],
            velocity=values[(k + j + 4) % len(values)],
        )
        for j, n in enumerate(names)
    ]
    goal_time = GOAL_TIMES[k % len(GOAL_TIMES)]
    whole = math.floor(goal_time)
    return path, goal, Duration(sec=int(whole), nanosec=int(round((goal_time - whole) * 1e9)))


def _point(positions, t: float, velocities=None):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    whole = math.floor(t)
    point = JointTrajectoryPoint(
        positions=[float(v) for v in positions],
        time_from_start=Duration(sec=int(whole), nanosec=int(round((t - whole) * 1e9))),
    )
    if velocities is not None:
        point.velocities = [float(v) for v in velocities]
    return point


def limit_case(
    kind: str,
    joint: int,
    side: int,
    q: np.ndarray,
    fraction: float,
    start_tolerance: float,
    rng: random.Random | None = None,
):
    """Return the points of one goal of ``kind`` for ``joint`` towards its upper.

    (``side`` +1) or lower (-1) limit, from the arm at ``q (3,)``; speeds at ``fraction`` of the
    speed limit; ``rng`` for the random kinds.
    """
    limits = arm_limits()
    low, high, vmax = limits['position_min'], limits['position_max'], limits['velocity_max']
    from iprompt_ros.params import PlannerParams
    amax = np.asarray(PlannerParams.default().arm.acceleration_max)
    limit = high[joint] if side > 0 else low[joint]
    speed = fraction * vmax[joint]
    stop = speed ** 2 / (2 * amax[joint])
    rest = np.clip(q, low, high)

    def moving(end_at: float) -> list:
        # At rest at a start 0.3 speed-seconds before end_at, then along the joint at ``speed``.
        start, end = rest.copy(), rest.copy()
        end[joint] = end_at
        start[joint] = np.clip(end_at - side * 0.3 * speed, low[joint], high[joint])
        # the Hermite peaks at 1.5 x average
        run = max(abs(end[joint] - start[joint]) / speed, 0.05) * 1.5
        velocity = np.zeros(3)
        velocity[joint] = side * speed
        approach = 0.5 + float(np.max(np.abs(start - q) / vmax)) * 2.0
        return [_point(start, approach, np.zeros(3)), _point(end, approach + run, velocity)]

    if kind == 'end_on_limit_moving':
        return moving(limit)
    if kind == 'end_without_room':
        return moving(limit - side * 0.7 * stop)
    if kind == 'end_with_room':
        return moving(limit - side * (1.5 * stop + 1e-3))
    target = rest.copy()
    if kind == 'on_limit_at_rest' or kind == 'fast_to_limit':
        target[joint] = limit
        gap = abs(target[joint] - q[joint]) / vmax[joint]
        duration = max(gap / (fraction if kind == 'fast_to_limit' else 0.3), 0.05)
        return [_point(target, duration)]
    if kind.startswith('past_limit'):
        target[joint] = limit + side * float(kind.split('_')[-1])
        return [_point(target, 2.0 + abs(target[joint] - q[joint]) / vmax[joint] * 2)]
    if kind == 'through_limit':
        target[joint] = limit
        velocity = np.zeros(3)
        # through the limit, outwards, then back inside
        velocity[joint] = side * speed
        inside = rest.copy()
        inside[joint] = limit - side * 0.2
        duration = 1.0 + abs(limit - q[joint]) / vmax[joint] * 2
        return [_point(target, duration, velocity), _point(inside, duration + 1.0, np.zeros(3))]
    if kind == 'far_first_point':
        # Every joint jumps (shoulder and elbow opposite ways, z by its share of the speed limits),
        # then the reference heads back: with the efforts saturated, the coupling of the joints is
        # what overspeeds.
        direction = side * np.array([vmax[0] / vmax[1], 1.0, -1.0])
        direction[joint] *= 1.5
        first = np.clip(q + 0.9 * start_tolerance * direction, low, high)
        second = np.clip(first - 0.4 * direction, low, high)
        return [_point(first, 0.0), _point(second, 1.0)]
    if kind == 'anywhere_at_time_zero':
        # start_tolerance 10 lets a first point at time 0 lie anywhere: random points, the second
        # at up to the speed limit from the first (the Hermite peaks at 1.5 x the average speed).
        rng = rng or random.Random(0)
        first = np.array([rng.uniform(a, b) for a, b in zip(low, high)])
        second = np.array([rng.uniform(a, b) for a, b in zip(low, high)])
        duration = max(float(np.max(np.abs(second - first) / vmax)) * rng.uniform(1.55, 2.5), 0.05)
        return [_point(first, 0.0), _point(second, duration)]
    raise ValueError(kind)


def limit_goals(h: Harness, rounds: int = 1, seed: int = 0) -> LimitResult:
    """Every kind of :data:`KINDS` for every joint and side, ``rounds`` times.

    (another speed fraction and tolerance combination each round), at a harvester_sim_node of its
    own on ``h``.
    """
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

    began = time.monotonic()
    limits, result, rng = arm_limits(), LimitResult(), random.Random(seed)
    sim = h.start(
        'harvester_sim_node', node_argv(SIM, scene='', real_time_factor=0.0, state_rate=1000.0)
    )
    states: list[bytes] = []
    draining_subscription(
        h.node,
        JointState,
        '/joint_states',
        QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE),
        lambda data, _: states.append(data),
    )
    action = ActionClient(h.node, FollowJointTrajectory, ACTION)
    if not (action.wait_for_server(timeout_sec=30.0) and h.spin_until(lambda: states, 30.0)):
        raise RuntimeError(f'harvester_sim_node did not come up (see {sim.log})')
    last = [np.array(deserialize(states[-1], JointState).position)]
    context: list[str] = ['start']

    def check() -> None:
        rows = [deserialize(data, JointState) for data in states]
        states.clear()
        for message in rows:
            q, v, e = (
                np.array(message.position),
                np.array(message.velocity),
                np.array(message.effort),
            )
            result.joint_states += 1
            beyond = np.maximum(limits['position_min'] - q, q - limits['position_max'])
            speed, effort = np.abs(v) / limits['velocity_max'], np.abs(e) / limits['effort_max']
            result.beyond = np.maximum(result.beyond, beyond).tolist()
            result.speed_ratio = np.maximum(result.speed_ratio, speed).tolist()
            result.effort_ratio = np.maximum(result.effort_ratio, effort).tolist()
            if (
                np.any(beyond > POSITION_SLACK)
                or np.any(speed > 1 + SPEED_SLACK)
                or np.any(effort > 1 + 1e-9)
            ):
                result.escapes.append(
                    f'{context[0]}: q {np.round(q, 5).tolist()} v {np.round(v, 4).tolist()} at '
                    f'{to_seconds(message.header.stamp):.3f} s'
                )
        if rows:
            last[0] = np.array(rows[-1].position)

    def set_node(name: str, value) -> None:
        answer = h.set_parameter('harvester_sim_node', name, value)
        if answer is None or not answer.successful:
            result.escapes.append(f'{name} := {value!r} not accepted: {answer}')

    cases = [(kind, joint, side) for kind in KINDS for joint in range(3) for side in (1, -1)]
    for round_ in range(rounds):
        rng.shuffle(cases)
        for number, (kind, joint, side) in enumerate(cases):
            k = round_ * len(cases) + number
            fraction = (0.25, 0.5, 0.9, 1.0)[(k + round_) % 4]
            if k % 12 == 0:
                path_default, goal_default, stopped = NODE_TOLERANCES[
                    (k // 12) % len(NODE_TOLERANCES)
                ]
                set_node('default_path_tolerance', path_default)
                set_node('default_goal_tolerance', goal_default)
                set_node('stopped_velocity_tolerance', stopped)
            start_tolerance = START_TOLERANCES[k % len(START_TOLERANCES)]
            if kind == 'anywhere_at_time_zero':
                start_tolerance = START_TOLERANCES[-1]
            if kind in ('far_first_point', 'anywhere_at_time_zero'):
                set_node('start_tolerance', start_tolerance)
            h.spin_for(0.05)
            check()
            path, goal_tolerance, goal_time = _tolerances(k)
            points = limit_case(kind, joint, side, last[0], fraction, start_tolerance, rng)
            goal = FollowJointTrajectory.Goal(
                trajectory=JointTrajectory(joint_names=list(limits['names']), points=points),
                path_tolerance=path,
                goal_tolerance=goal_tolerance,
                goal_time_tolerance=goal_time,
            )
            context[0] = (
                f'{kind} joint {joint} side {side:+d} at {fraction:g} x vmax (tolerances #{k})'
            )
            result.goals += 1
            future = action.send_goal_async(goal)
            answer = None
            if h.spin_until(future.done, 10.0) and future.result().accepted:
                done = future.result().get_result_async()
                if h.spin_until(done.done, 60.0):
                    answer = done.result().result
            check()
            if answer is None:
                result.escapes.append(f'{context[0]}: no result')
                continue
            result.answered += 1
            name = ERROR_NAMES.get(answer.error_code, str(answer.error_code))
            result.results[name] = result.results.get(name, 0) + 1
            must_refuse = KINDS[kind]
            if must_refuse and name != 'INVALID_GOAL':
                result.escapes.append(
                    f'{context[0]}: {name} ({answer.error_string[:80]}), must be refused'
                )
            if must_refuse is False and name == 'INVALID_GOAL':
                result.escapes.append(
                    f'{context[0]}: refused ({answer.error_string[:120]}), must be accepted'
                )
            if not sim.alive():
                break
        set_node('start_tolerance', 0.05)
    h.spin_for(0.3)
    check()
    result.alive = sim.alive()
    action.destroy()
    result.wall_s = time.monotonic() - began
    return result


# == hostile scene files
# =================================================================================
def _fruit_lines(count: int, extra: str = '') -> str:
    return ''.join(
        f'  - {{id: f{i}, ripe: {str(i % 2 == 0).lower()}, position: [{-1.0 + 0.002 * i:.4f}, '
        f'0.3, 0.3], stem_root: [{-1.0 + 0.002 * i:.4f}, 0.3, 0.4]{extra}}}\n'
        for i in range(count)
    )


def hostile_scene_files(directory: Path, mutations: int = 0, seed: int = 0) -> dict[str, Path]:
    """Hostile scene files in ``directory`` by name.

    (every one must be refused), and ``mutations`` random mutations of a good scene file
    (``mutated_<k>``, which may be valid).
    """
    directory.mkdir(parents=True, exist_ok=True)
    bomb = 'a0: &a0 [x, x, x, x, x, x, x, x, x]\n' + ''.join(
        f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * 9) + ']\n' for k in range(1, 9))
    texts: dict[str, str | bytes] = {
        'alias_bomb': bomb + 'table_top_z: 0.4\nfruits: *a8\n',
        'deep_nesting': 'table_top_z: 0.4\nfruits: ' + '[' * 20000 + ']' * 20000 + '\n',
        'recursive_alias': 'table_top_z: 0.4\nfruits: &f [*f]\n',
        'thousands_of_fruits': 'table_top_z: 0.4\nfruits:\n' + _fruit_lines(5000),
        'just_too_many_fruits': 'table_top_z: 0.4\nfruits:\n' + _fruit_lines(201),
        'oversized': '# ' + 'x' * (3 << 19) + '\ntable_top_z: 0.4\nfruits: []\n',
        'binary': bytes(range(256)) * 4,
        'short_stem': 'table_top_z: 0.4\nfruits:\n  - {id: s, ripe: true, position: [0.0, 0.3, '
                      '0.395], '
        'stem_root: [0.0, 0.3, 0.4]}\n',
        'too_stiff': 'table_top_z: 0.4\nfruits:\n' + _fruit_lines(3, ', stiffness: 1.0e9'),
        'nan': 'table_top_z: 0.4\nfruits:\n  - {id: n, ripe: true, position: [.nan, 0.3, 0.3], '
        'stem_root: [0.0, 0.3, 0.4]}\n',
        'missing_fields': 'table_top_z: 0.4\nfruits:\n  - {id: m, ripe: true}\n',
        'wrong_types': 'table_top_z: [0.4]\nfruits: 7\n',
        'stiffness_text': 'table_top_z: 0.4\nfruits:\n' + _fruit_lines(1, ', stiffness: soft'),
        'empty': '',
        'not_yaml': 'table_top_z: 0.4\nfruits: [\n',
    }
    paths = {}
    for name, text in texts.items():
        path = directory / f'{name}.yaml'
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        paths[name] = path
    fifo = directory / 'fifo.yaml'
    if not fifo.exists():
        os.mkfifo(fifo)                 # opening it waits for a writer
    paths['fifo'] = fifo
    paths['device'] = Path('/dev/zero')
    paths['directory'] = directory
    good = good_scene_text()
    rng = random.Random(seed)
    for k in range(mutations):
        data = bytearray(good.encode())
        for _ in range(rng.randint(1, 4)):
            at = rng.randrange(len(data))
            choice = rng.random()
            if choice < 0.4:
                data[at] = rng.choice(b'[]{}&*:,-#!|>\'"\n 0123456789.e')
            elif choice < 0.7:
                del data[at:at + rng.randint(1, 8)]
            else:
                data[at:at] = rng.choice(
                    [b'*', b'&a ', b'[', b'{', b'\t', b'.nan', b'1e999', b'\x00']
                )
        path = directory / f'mutated_{k}.yaml'
        path.write_bytes(bytes(data))
        paths[f'mutated_{k}'] = path
    return paths


def good_scene_text() -> str:
    return (
        'description: two fruits within reach\nframe_id: arm_base\ntable_top_z: 0.4\nfruits:\n'
        '  - {id: near, ripe: true, position: [0.0, 0.3, 0.3], stem_root: [0.0, 0.3, 0.4]}\n'
        '  - {id: other, ripe: false, position: [0.05, 0.3, 0.3], stem_root: [0.05, 0.3, 0.4]}\n'
    )


@dataclass
class SceneResult:
    files: int = 0
    refused: int = 0
    accepted: int = 0
    answer_s: list[float] = field(default_factory=list)
    escapes: list[str] = field(default_factory=list)
    alive: bool = True
    wall_s: float = 0.0

    def summary(self) -> str:
        slowest = max(self.answer_s, default=math.nan)
        return (
            f'{self.files} scene files in {self.wall_s:.0f} s: {self.refused} refused with a '
            'reason, '
            f'{self.accepted} accepted and in effect; slowest answer {slowest:.2f} s (bound '
            f'{ANSWER_WITHIN:g} s); escapes {len(self.escapes)}'
            + (f' {self.escapes[:3]}' if self.escapes else '')
            + f'; node {"alive" if self.alive else "DIED"}'
        )


def _fruit_counts(path: Path) -> tuple[int, int] | None:
    """(ripe, unripe) of a scene file as the simulation would read it, None if it does not load."""
    from iprompt_ros.errors import IPrompError
    from iprompt_ros.scene import Scene

    try:
        scene = Scene.from_yaml(path, max_fruits=200)
    except IPrompError:
        return None
    return int(np.count_nonzero(scene.ripe)), int(np.count_nonzero(~scene.ripe))


def hostile_scenes(h: Harness, mutations: int = 0, seed: int = 0) -> SceneResult:
    """Each of :func:`hostile_scene_files` as ``scene`` of a running harvester_sim_node."""
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    began = time.monotonic()
    result = SceneResult()
    sim = h.start(
        'harvester_sim_node',
        node_argv(SIM, scene='c_iv', real_time_factor=1.0, detection_rate=20.0),
    )
    seen = {'ripe': None, 'unripe': None}
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    for key in seen:
        h.node.create_subscription(
            PoseArray, f'/fruits/{key}', lambda m, key=key: seen.__setitem__(key, m), qos
        )

    def detected(timeout: float = 5.0) -> tuple[int, int] | None:
        seen['ripe'] = seen['unripe'] = None
        if not h.spin_until(
            lambda: seen['ripe'] is not None and seen['unripe'] is not None, timeout
        ):
            return None
        return len(seen['ripe'].poses), len(seen['unripe'].poses)

    if detected(30.0) is None:
        raise RuntimeError(f'harvester_sim_node did not come up (see {sim.log})')
    c_iv = detected()
    files = hostile_scene_files(h.workdir / 'scenes', mutations, seed)
    expected = c_iv
    for name, path in files.items():
        if not sim.alive():
            break
        result.files += 1
        started = time.monotonic()
        answer = h.set_parameter('harvester_sim_node', 'scene', str(path))
        result.answer_s.append(time.monotonic() - started)
        if answer is None:
            result.escapes.append(f'{name}: no answer within {ANSWER_WITHIN:g} s')
            continue
        if result.answer_s[-1] > ANSWER_WITHIN:
            result.escapes.append(f'{name}: answered after {result.answer_s[-1]:.1f} s')
        loads = _fruit_counts(path) if name.startswith('mutated') else None
        if answer.successful:
            result.accepted += 1
            if loads is None:
                result.escapes.append(f'{name}: accepted')
                continue
            expected = loads
        else:
            result.refused += 1
            if not answer.reason:
                result.escapes.append(f'{name}: refused without a reason')
            if loads is not None and name.startswith('mutated'):
                result.escapes.append(f'{name}: refused ({answer.reason[:80]}) though it loads')
        now = detected()
        if now != expected:
            result.escapes.append(f'{name}: detections {now}, expected {expected} '
                                  f'({"accepted" if answer.successful else "refused"})')
    # A good scene takes effect; with its file gone, ~/reset keeps it.
    good = h.workdir / 'scenes' / 'good.yaml'
    good.write_text(good_scene_text())
    answer = h.set_parameter('harvester_sim_node', 'scene', str(good))
    if answer is None or not answer.successful or detected() != (1, 1):
        result.escapes.append(
            f'a good scene after the hostile ones: {answer}, detections {detected()}'
        )
    good.unlink()
    reset = h.call(Trigger, '/harvester_sim_node/reset', Trigger.Request())
    if reset is None or reset.success or 'kept' not in reset.message or detected() != (1, 1):
        result.escapes.append(
            f'~/reset with the scene file gone: {reset}, detections {detected()}'
        )
    result.alive = sim.alive()
    text = sim.text()
    for line in text.splitlines():
        if 'Traceback' in line or 'callback failed' in line:
            result.escapes.append(f'node: {line.strip()[:160]}')
    result.wall_s = time.monotonic() - began
    return result
