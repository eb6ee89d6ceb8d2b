#!/usr/bin/env python3
"""Hostile input, round two, on the simulation's side: goals at and past the limits, hostile scene files,
damaged bags. ``bench/hardening.py --only hostile_sim`` runs these at full size and prints their
figures; ``test/test_hostile_sim.py`` runs them at CI size and asserts that they find nothing.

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
damaged_bags
    A recorded run of pick reports, joint states and detections, with bits flipped, bytes zeroed,
    tails cut or garbage appended, and its metadata.yaml damaged, through ``iprompt-bag info``,
    ``iprompt-report``, ``iprompt-replay`` and ``iprompt-bag recover``: no tool fails with a
    traceback; no damaged message passes as intact; no loss goes unsaid (info exits 1, report and
    replay refuse unless ``--allow-damaged``, and then say what was lost); recover keeps what it
    replaces, writes every message it read, or changes nothing.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hardening import (ACTION, SIM, Harness, arm_limits, deserialize, draining_subscription,  # noqa: E402
                       node_argv, to_seconds)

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
NODE_TOLERANCES = (([0.0] * 3, [0.0] * 3, 0.01), ([0.02] * 3, [0.01] * 3, 0.05), ([1e-6] * 3, [1e-6] * 3, 0.0))
START_TOLERANCES = (0.05, 0.5, 2.0, 10.0)
#: Kinds of goal and whether each must be refused (None: either answer is right).
KINDS = {'end_on_limit_moving': True, 'end_without_room': True, 'end_with_room': False, 'on_limit_at_rest': False,
         'past_limit_1e-6': True, 'past_limit_1e-3': True, 'through_limit': True, 'fast_to_limit': None,
         'far_first_point': None, 'anywhere_at_time_zero': False}


@dataclass
class LimitResult:
    goals: int = 0
    answered: int = 0
    results: dict[str, int] = field(default_factory=dict)
    joint_states: int = 0
    beyond: list[float] = field(default_factory=lambda: [0.0] * 3)     # worst metres / radians past a limit
    speed_ratio: list[float] = field(default_factory=lambda: [0.0] * 3)
    effort_ratio: list[float] = field(default_factory=lambda: [0.0] * 3)
    escapes: list[str] = field(default_factory=list)
    alive: bool = True
    wall_s: float = 0.0

    def summary(self) -> str:
        return (f'{self.goals} goals in {self.wall_s:.0f} s ({self.answered} answered): results '
                f'{dict(sorted(self.results.items()))}; {self.joint_states} joint states, worst past a position '
                f'limit {np.round(self.beyond, 7).tolist()} (m, rad, rad), peak speed '
                f'{np.round(self.speed_ratio, 4).tolist()} x velocity_max, peak effort '
                f'{np.round(self.effort_ratio, 4).tolist()} x effort_max; escapes {len(self.escapes)}'
                + (f' {self.escapes[:3]}' if self.escapes else '') + f'; node {"alive" if self.alive else "DIED"}')


def _tolerances(k: int):
    """The k-th combination of goal tolerances: every value on every joint and field in turn."""
    from builtin_interfaces.msg import Duration
    from control_msgs.msg import JointTolerance

    names = arm_limits()['names']
    values = TOLERANCE_VALUES
    path = [JointTolerance(name=n, position=values[(k + j) % len(values)],
                           velocity=values[(k + 2 * j + 1) % len(values)]) for j, n in enumerate(names)]
    goal = [JointTolerance(name=n, position=values[(k + j + 3) % len(values)],
                           velocity=values[(k + j + 4) % len(values)]) for j, n in enumerate(names)]
    goal_time = GOAL_TIMES[k % len(GOAL_TIMES)]
    whole = math.floor(goal_time)
    return path, goal, Duration(sec=int(whole), nanosec=int(round((goal_time - whole) * 1e9)))


def _point(positions, t: float, velocities=None):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    whole = math.floor(t)
    point = JointTrajectoryPoint(positions=[float(v) for v in positions],
                                 time_from_start=Duration(sec=int(whole), nanosec=int(round((t - whole) * 1e9))))
    if velocities is not None:
        point.velocities = [float(v) for v in velocities]
    return point


def limit_case(kind: str, joint: int, side: int, q: np.ndarray, fraction: float, start_tolerance: float,
               rng: random.Random | None = None):
    """The points of one goal of ``kind`` for ``joint`` towards its upper (``side`` +1) or lower (-1) limit,
    from the arm at ``q (3,)``; speeds at ``fraction`` of the speed limit; ``rng`` for the random kinds."""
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
        run = max(abs(end[joint] - start[joint]) / speed, 0.05) * 1.5      # the Hermite peaks at 1.5 x average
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
        velocity[joint] = side * speed                   # through the limit, outwards, then back inside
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
    """Every kind of :data:`KINDS` for every joint and side, ``rounds`` times (another speed fraction and
    tolerance combination each round), at a harvester_sim_node of its own on ``h``."""
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from iprompt_ros.ros.trajectory_goals import ERROR_NAMES

    began = time.monotonic()
    limits, result, rng = arm_limits(), LimitResult(), random.Random(seed)
    sim = h.start('harvester_sim_node', node_argv(SIM, scene='', real_time_factor=0.0, state_rate=1000.0))
    states: list[bytes] = []
    draining_subscription(h.node, JointState, '/joint_states', QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE),
                          lambda data, _: states.append(data))
    action = ActionClient(h.node, FollowJointTrajectory, ACTION)
    if not (action.wait_for_server(timeout_sec=30.0) and h.spin_until(lambda: states, 30.0)):
        raise RuntimeError(f'harvester_sim_node did not come up (see {sim.log})')
    last = [np.array(deserialize(states[-1], JointState).position)]
    context: list[str] = ['start']

    def check() -> None:
        rows = [deserialize(data, JointState) for data in states]
        states.clear()
        for message in rows:
            q, v, e = np.array(message.position), np.array(message.velocity), np.array(message.effort)
            result.joint_states += 1
            beyond = np.maximum(limits['position_min'] - q, q - limits['position_max'])
            speed, effort = np.abs(v) / limits['velocity_max'], np.abs(e) / limits['effort_max']
            result.beyond = np.maximum(result.beyond, beyond).tolist()
            result.speed_ratio = np.maximum(result.speed_ratio, speed).tolist()
            result.effort_ratio = np.maximum(result.effort_ratio, effort).tolist()
            if np.any(beyond > POSITION_SLACK) or np.any(speed > 1 + SPEED_SLACK) or np.any(effort > 1 + 1e-9):
                result.escapes.append(f'{context[0]}: q {np.round(q, 5).tolist()} v {np.round(v, 4).tolist()} at '
                                      f'{to_seconds(message.header.stamp):.3f} s')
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
                path_default, goal_default, stopped = NODE_TOLERANCES[(k // 12) % len(NODE_TOLERANCES)]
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
            goal = FollowJointTrajectory.Goal(trajectory=JointTrajectory(joint_names=list(limits['names']), points=points),
                                              path_tolerance=path, goal_tolerance=goal_tolerance,
                                              goal_time_tolerance=goal_time)
            context[0] = f'{kind} joint {joint} side {side:+d} at {fraction:g} x vmax (tolerances #{k})'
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
                result.escapes.append(f'{context[0]}: {name} ({answer.error_string[:80]}), must be refused')
            if must_refuse is False and name == 'INVALID_GOAL':
                result.escapes.append(f'{context[0]}: refused ({answer.error_string[:120]}), must be accepted')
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
    return ''.join(f'  - {{id: f{i}, ripe: {str(i % 2 == 0).lower()}, position: [{-1.0 + 0.002 * i:.4f}, 0.3, 0.3], '
                   f'stem_root: [{-1.0 + 0.002 * i:.4f}, 0.3, 0.4]{extra}}}\n' for i in range(count))


def hostile_scene_files(directory: Path, mutations: int = 0, seed: int = 0) -> dict[str, Path]:
    """Hostile scene files in ``directory`` by name (every one must be refused), and ``mutations`` random
    mutations of a good scene file (``mutated_<k>``, which may be valid)."""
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
        'short_stem': 'table_top_z: 0.4\nfruits:\n  - {id: s, ripe: true, position: [0.0, 0.3, 0.395], '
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
                data[at:at] = rng.choice([b'*', b'&a ', b'[', b'{', b'\t', b'.nan', b'1e999', b'\x00'])
        path = directory / f'mutated_{k}.yaml'
        path.write_bytes(bytes(data))
        paths[f'mutated_{k}'] = path
    return paths


def good_scene_text() -> str:
    return ('description: two fruits within reach\nframe_id: arm_base\ntable_top_z: 0.4\nfruits:\n'
            '  - {id: near, ripe: true, position: [0.0, 0.3, 0.3], stem_root: [0.0, 0.3, 0.4]}\n'
            '  - {id: other, ripe: false, position: [0.05, 0.3, 0.3], stem_root: [0.05, 0.3, 0.4]}\n')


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
        return (f'{self.files} scene files in {self.wall_s:.0f} s: {self.refused} refused with a reason, '
                f'{self.accepted} accepted and in effect; slowest answer {slowest:.2f} s (bound {ANSWER_WITHIN:g} '
                f's); escapes {len(self.escapes)}' + (f' {self.escapes[:3]}' if self.escapes else '')
                + f'; node {"alive" if self.alive else "DIED"}')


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
    """Each of :func:`hostile_scene_files` as the ``scene`` parameter of a running harvester_sim_node."""
    from geometry_msgs.msg import PoseArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger

    began = time.monotonic()
    result = SceneResult()
    sim = h.start('harvester_sim_node', node_argv(SIM, scene='c_iv', real_time_factor=1.0, detection_rate=20.0))
    seen = {'ripe': None, 'unripe': None}
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    for key in seen:
        h.node.create_subscription(PoseArray, f'/fruits/{key}', lambda m, key=key: seen.__setitem__(key, m), qos)

    def detected(timeout: float = 5.0) -> tuple[int, int] | None:
        seen['ripe'] = seen['unripe'] = None
        if not h.spin_until(lambda: seen['ripe'] is not None and seen['unripe'] is not None, timeout):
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
        result.escapes.append(f'a good scene after the hostile ones: {answer}, detections {detected()}')
    good.unlink()
    reset = h.call(Trigger, '/harvester_sim_node/reset', Trigger.Request())
    if reset is None or reset.success or 'kept' not in reset.message or detected() != (1, 1):
        result.escapes.append(f'~/reset with the scene file gone: {reset}, detections {detected()}')
    result.alive = sim.alive()
    text = sim.text()
    for line in text.splitlines():
        if 'Traceback' in line or 'callback failed' in line:
            result.escapes.append(f'node: {line.strip()[:160]}')
    result.wall_s = time.monotonic() - began
    return result


# == damaged bags
# ========================================================================================
def pick_report(number: int, start: float):
    """A pick report as harvester_sim_node publishes it: the outcome, then a fruit row."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def values(pairs):
        return [KeyValue(key=k, value=str(v)) for k, v in pairs]

    summary = DiagnosticStatus(level=DiagnosticStatus.OK, name='harvester_sim_node: pick', hardware_id=f'f{number}',
                               message=f'f{number} cut', values=values([
                                   ('target', f'f{number}'), ('success', True), ('outcome', 'cut'),
                                   ('start_time', f'{start:.6g}'), ('duration_s', '1.5'),
                                   ('target_displacement_m', '0.001')]))
    fruit = DiagnosticStatus(level=DiagnosticStatus.OK, name='harvester_sim_node: fruit', hardware_id=f'f{number}',
                             message='target', values=values([
                                 ('role', 'target'), ('ripe', True), ('reached', True), ('d_min', '0.001'),
                                 ('d_max', '0.002'), ('contact', False), ('samples', 10),
                                 ('max_displacement_m', '0.001')]))
    message = DiagnosticArray(status=[summary, fruit])
    message.header.stamp.sec = int(start + 2)
    return message


def synthetic_run(directory: Path, picks: int = 8, chunk_size: int = 1500) -> list[tuple[str, int, bytes]]:
    """A bag of a run: pick reports, joint states and detections in small chunks; (topic, log time, data)
    of every message written."""
    from geometry_msgs.msg import Pose, PoseArray
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from iprompt_ros.recording.bag import BagWriter, qos_profile

    topics = {'/harvester_sim_node/pick_report': 'diagnostic_msgs/msg/DiagnosticArray',
              '/joint_states': 'sensor_msgs/msg/JointState', '/fruits/ripe': 'geometry_msgs/msg/PoseArray'}
    written = []
    with BagWriter(directory, chunk_size=chunk_size, flush_period=None, metadata_period=None) as writer:
        for name, type_name in topics.items():
            writer.add_topic(name, type_name, [qos_profile(reliability='reliable', durability='volatile')])
        for k in range(picks * 20):
            t = 1_000_000_000 + k * 100_000_000
            joints = JointState(name=['z', 'a', 'b'], position=[0.1, 0.2 + 0.01 * k, 0.3], velocity=[0.0] * 3)
            messages = [('/joint_states', joints)]
            if k % 5 == 0:
                messages.append(('/fruits/ripe', PoseArray(poses=[Pose()] * (k % 3))))
            if k % 20 == 19:
                messages.append(('/harvester_sim_node/pick_report', pick_report(k // 20, t * 1e-9)))
            for topic, message in messages:
                data = bytes(serialize_message(message))
                writer.write(topic, data, t, t)
                written.append((topic, t, data))
    return written


METADATA_DAMAGE = {
    'garbage': b'rosbag2_bagfile_information: [unclosed\n',
    'binary': bytes(range(256)),
    'empty': b'',
    'not_a_mapping': b'- 1\n',
    'alias_bomb': ('a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n' + ''.join(
        f'a{k}: &a{k} [' + ', '.join([f'*a{k - 1}'] * 10) + ']\n' for k in range(1, 9))
        + 'rosbag2_bagfile_information: *a8\n').encode(),
    'deep': ('rosbag2_bagfile_information: ' + '[' * 5000 + ']' * 5000).encode(),
    'wrong_types': (b'rosbag2_bagfile_information:\n  message_count: -3\n  relative_file_paths: 5\n'
                    b'  topics_with_message_count: x\n'),
    'zero_messages': None,          # the real one, stating no messages
    'missing': None,
    'truncated': None,              # its first half
}


def _damage_metadata(bag: Path, how: str) -> None:
    path = bag / 'metadata.yaml'
    if how == 'missing':
        path.unlink()
    elif how == 'zero_messages':
        path.write_text(path.read_text().replace('message_count: ', 'message_count: 0 #', 1))
    elif how == 'truncated':
        text = path.read_bytes()
        path.write_bytes(text[:len(text) // 2])
    else:
        path.write_bytes(METADATA_DAMAGE[how])


def damage_file(data: bytes, how: str, rng: random.Random) -> bytes:
    """``data`` with damage of kind ``how``: flip (1 to 8 random bits), zero (a run of bytes), cut (the
    tail), append (garbage), or none."""
    data = bytearray(data)
    if how == 'flip':
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(8, len(data))] ^= 1 << rng.randrange(8)
    elif how == 'zero':
        at, count = rng.randrange(8, len(data)), rng.randint(1, 64)
        data[at:at + count] = bytes(len(data[at:at + count]))
    elif how == 'cut':
        del data[rng.randrange(9, len(data)):]
    elif how == 'append':
        data += bytes(rng.randrange(256) for _ in range(rng.randint(1, 100)))
    return bytes(data)


@dataclass
class BagResult:
    cases: int = 0
    damaged: int = 0                 # cases in which messages were lost
    lost_messages: int = 0
    exits: dict[str, dict[int, int]] = field(default_factory=dict)   # tool -> exit status -> count
    recovered: int = 0
    recover_refused: int = 0
    slowest_s: float = 0.0
    escapes: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def summary(self) -> str:
        exits = '; '.join(f'{tool} {dict(sorted(codes.items()))}' for tool, codes in self.exits.items())
        return (f'{self.cases} damaged bags in {self.wall_s:.0f} s ({self.damaged} losing {self.lost_messages} '
                f'messages): exit statuses {exits}; recover rewrote {self.recovered}, refused '
                f'{self.recover_refused}; slowest tool {self.slowest_s:.2f} s; escapes {len(self.escapes)}'
                + (f' {self.escapes[:3]}' if self.escapes else ''))


def _run_tool(main, argv: list[str]) -> tuple[int, str, str, float]:
    out, err = io.StringIO(), io.StringIO()
    started = time.monotonic()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:                # argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return code, out.getvalue(), err.getvalue(), time.monotonic() - started


def damaged_bags(workdir: Path, cases: int = 30, seed: int = 0) -> BagResult:
    """``cases`` damaged copies of :func:`synthetic_run` through the four tools (no ROS graph)."""
    from iprompt_ros.recording.bag import BagError, iter_raw_messages
    from iprompt_ros.tools import bag as bag_tool, replay as replay_tool, report as report_tool

    began = time.monotonic()
    result, rng = BagResult(), random.Random(seed)
    source = workdir / 'source'
    shutil.rmtree(source, ignore_errors=True)
    written = synthetic_run(source)
    original = set(written)
    picks_written = sum(1 for w in written if w[0].endswith('pick_report'))
    file_kinds = ('flip', 'flip', 'flip', 'zero', 'cut', 'append', 'none')
    metadata_kinds = [None] * 6 + list(METADATA_DAMAGE)

    def tool(name: str, main, argv: list[str]) -> tuple[int, str, str]:
        code, out, err, seconds = _run_tool(main, argv)
        result.slowest_s = max(result.slowest_s, seconds)
        result.exits.setdefault(name, {})
        result.exits[name][code] = result.exits[name].get(code, 0) + 1
        if code not in (0, 1, 2) or 'Traceback' in err or 'unexpected' in err:
            result.escapes.append(f'{label}: {name} exit {code}: {err.strip()[-200:]}')
        errors = [line for line in err.splitlines() if line and ': warning: ' not in line and
                  not line.startswith(' ')]      # warnings (a damaged metadata.yaml) may come first
        if code == 2 and len(errors) != 1:
            result.escapes.append(f'{label}: {name} error not one line: {err[:200]!r}')
        return code, out, err

    for k in range(cases):
        how = file_kinds[k % len(file_kinds)]
        meta = metadata_kinds[rng.randrange(len(metadata_kinds))]
        if how == 'none' and meta is None:
            meta = 'garbage'
        label = f'case {k} ({how}, metadata {meta or "intact"})'
        bag = workdir / f'bag{k}'
        shutil.rmtree(bag, ignore_errors=True)
        shutil.copytree(source, bag)
        file = bag / 'source_0.mcap'
        file.write_bytes(damage_file(file.read_bytes(), how, rng))
        if meta is not None:
            _damage_metadata(bag, meta)
        result.cases += 1
        try:
            got = {(m.topic, m.log_time_ns, m.data) for m in iter_raw_messages(bag)}
        except BagError:
            got = None                           # not readable at all: every tool must say so
        if got is not None and got - original:
            result.escapes.append(f'{label}: {len(got - original)} damaged message(s) passed as intact')
        lost = len(original) if got is None else len(original - got)
        if lost:
            result.damaged += 1
            result.lost_messages += lost
        code, out, err = tool('info', bag_tool.main, ['info', str(bag)])
        if lost and code == 0:
            result.escapes.append(f'{label}: info exit 0 with {lost} message(s) lost')
        if lost and code == 1 and 'DAMAGED' not in out and 'TRUNCATED' not in out:
            result.escapes.append(f'{label}: info does not say that {lost} message(s) are lost')
        tool('info --allow-damaged', bag_tool.main, ['info', '--allow-damaged', str(bag)])
        code, out, err = tool('report', report_tool.main, ['--json', str(bag)])
        if lost and code == 0:
            result.escapes.append(f'{label}: report exit 0 with {lost} message(s) lost')
        code, out, err = tool('report --allow-damaged', report_tool.main, ['--json', '--allow-damaged', str(bag)])
        if code == 0:
            picks_read = sum(1 for w in got or () if w[0].endswith('pick_report'))
            shown = len(json.loads(out))
            if shown != picks_read:
                result.escapes.append(f'{label}: report shows {shown} picks of {picks_read} readable')
            if picks_read < picks_written and 'lost' not in err:
                result.escapes.append(f'{label}: report of {picks_read} of {picks_written} picks does not say so')
        code, out, err = tool('replay', replay_tool.main, ['--replan', str(bag)])
        if lost and code == 0:
            result.escapes.append(f'{label}: replay exit 0 with {lost} message(s) lost')
        before = {p.name: p.read_bytes() for p in bag.iterdir() if p.is_file()}
        code, out, err = tool('recover', bag_tool.main, ['recover', str(bag)])
        after = {p.name: p.read_bytes() for p in bag.iterdir() if p.is_file()}
        if code != 0:
            result.recover_refused += 1
            if after != before:
                result.escapes.append(f'{label}: recover failed ({err.strip()[:100]}) and changed the bag')
            continue
        result.recovered += 1
        for name, data in before.items():     # everything replaced is kept under another name
            if after.get(name) != data and data not in set(after.values()):
                result.escapes.append(f'{label}: recover replaced {name} and kept no copy')
        try:
            now = {(m.topic, m.log_time_ns, m.data) for m in iter_raw_messages(bag)}
        except BagError as exc:
            result.escapes.append(f'{label}: unreadable after recover: {exc}')
            continue
        if got is not None and not got <= now:
            result.escapes.append(f'{label}: recover wrote {len(now)} messages of the {len(got)} it read')
        code, out, err = tool('info after recover', bag_tool.main, ['info', str(bag)])
        if code != 0 or 'metadata.yaml: states' in out:
            result.escapes.append(f'{label}: after recover, info exit {code}: {out[-160:]} {err[-160:]}')
        shutil.rmtree(bag, ignore_errors=True)
    result.wall_s = time.monotonic() - began
    return result


# == command line
# =========================================================================================
def run(quick: bool = True) -> int:
    """Every scenario, at CI size (``quick``) or full size; prints the figures. Returns the number of
    escapes."""
    import tempfile

    from hardening import harness

    escapes = 0
    print('== hostile input, round two: the simulation, bags and files ==', flush=True)
    with harness() as h:
        goals = limit_goals(h, rounds=1 if quick else 4, seed=1)
    print(f'goals at and past the limits: {goals.summary()}', flush=True)
    with harness() as h:
        scenes = hostile_scenes(h, mutations=4 if quick else 60, seed=1)
    print(f'hostile scene files: {scenes.summary()}', flush=True)
    with tempfile.TemporaryDirectory(prefix='hostile-bags-') as tmp:
        bags = damaged_bags(Path(tmp), cases=30 if quick else 300, seed=1)
    print(f'damaged bags and metadata: {bags.summary()}', flush=True)
    for found in (goals.escapes, scenes.escapes, bags.escapes):
        escapes += len(found)
        for line in found[:20]:
            print(f'  ESCAPE {line}')
    return escapes


if __name__ == '__main__':
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='CI sizes')
    sys.exit(1 if run(parser.parse_args().quick) else 0)
