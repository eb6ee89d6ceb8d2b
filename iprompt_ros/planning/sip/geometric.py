"""Pushes from the funnel's swept volume: SIP beyond the paper (``sip.strategy: geometric``).

It is the default strategy.

A fruit is in the way when it, or its stem, enters the column the funnel sweeps from p_bs up to the
target (:class:`~iprompt_ros.planning.occlusion.SweptVolume`); the funnel rises through a gap
beside those of a level where its opening fits (a passage: two via-points), else each is swung on
its stem's arc in the direction that clears it with the smallest swing; a fruit no push clears
blocks the pick (:func:`geometric_pushes`). The results are :mod:`iprompt_ros.planning.sip`'s
types, as Algorithm 1's are; docs/reading.md says why this is the default.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from iprompt_ros.config.params import GripperParams, SIPParams
from iprompt_ros.planning.occlusion import SweptVolume, rotate_about_roots, swallowed
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.sip.results import (Decision, Passage, Push, SIPResult, subsets,
                                              target_index)

# -- beyond the paper: pushes from the funnel's swept volume --------------------------------------
#: Candidate pushing directions (horizontal): the paper's v1 (+-i) and v2 (+j), towards the robot
#: (-j), the diagonals, and two that depend on the fruit: away from the funnel's axis ('radial')
#: and along the way its stem already leans ('lean'), which needs the smallest swing.
_COMPASS = (('v1', (1.0, 0.0)), ('v1', (-1.0, 0.0)), ('v2', (0.0, 1.0)), ('-v2', (0.0, -1.0)),
            ('diagonal', (0.7071067811865476, 0.7071067811865476)),
            ('diagonal', (-0.7071067811865476, 0.7071067811865476)),
            ('diagonal', (0.7071067811865476, -0.7071067811865476)),
            ('diagonal', (-0.7071067811865476, -0.7071067811865476)))
#: Swing angles tried per direction: every degree up to ``sip.max_swing``.
_SWING_STEP = math.radians(1.0)


def _candidates(
    position: np.ndarray, root: np.ndarray, axis: np.ndarray
) -> tuple[list[str], np.ndarray]:
    names, vectors = [name for name, _ in _COMPASS], [v for _, v in _COMPASS]
    for name, horizontal in (('radial', position[:2] - axis), ('lean', position[:2] - root[:2])):
        norm = math.hypot(horizontal[0], horizontal[1])
        if norm > 1e-3:
            names.append(name)
            vectors.append((horizontal[0] / norm, horizontal[1] / norm))
    planar = np.array(vectors)
    return names, np.column_stack([planar, np.zeros(len(planar))])


def _search_push(fruit_id: str, position: np.ndarray, root: np.ndarray, volume: SweptVolume,
                 others: np.ndarray, table_top_z: float, r_f: float, back: float, sip: SIPParams,
                 reachable: Callable[[np.ndarray], np.ndarray] | None, previous: np.ndarray,
                 obstacles: np.ndarray, then: np.ndarray | None = None) -> tuple[Push | None, str]:
    """Return the shortest push that swings ``position`` on its stem out of ``volume``.

    Every candidate direction u_p is tried with swings of 1 degree up to ``sip.max_swing``: the
    pushed fruit P* and its stem must clear the column by ``sip.clearance_margin``, stay ``r_f``
    under the table top and at least two fruit radii from every fruit of ``others (m, 3)``; the
    contact and release points must be reachable, and the funnel must get there without swallowing
    a fruit on the way: from ``previous (3,)`` to the contact point, and, for the last push, from
    its release through the points ``then (k, 3)``, its opening must not rise past any of
    ``obstacles (m, 3)`` (fruits at rest; this fruit included, which the contact point leaves
    beside the rim) within r_g_max. Of the directions that clear, the shortest arc wins.
    """
    stem = position - root
    length = float(np.linalg.norm(stem))
    names, directions = _candidates(position, root, volume.axis)
    axes = np.cross(stem, directions)
    norms = np.linalg.norm(axes, axis=1)
    keep = norms > 1e-9
    names = [n for n, k in zip(names, keep) if k]
    directions, axes = directions[keep], axes[keep] / norms[keep, None]
    angles = np.arange(1, int(sip.max_swing / _SWING_STEP) + 1) * _SWING_STEP
    # (k, m, 3)
    pushed = root + rotate_about_roots(np.repeat(stem[None], len(axes), axis=0), axes, angles)
    margin = sip.clearance_margin
    ok = ~volume.fruit_intrudes(pushed, margin, sip.level_tolerance)
    ok &= ~volume.stem_intrudes(pushed, np.broadcast_to(root, pushed.shape), margin)
    ok &= pushed[..., 2] < table_top_z - r_f
    if len(others):
        gaps = np.linalg.norm(pushed[:, :, None, :] - others[None, None], axis=-1).min(axis=-1)
        ok &= gaps >= 2.0 * r_f
    found = ok.any(axis=1)
    if not found.any():
        return None, (f'no push of up to {math.degrees(sip.max_swing):.0f} degrees in any of '
                      f'{len(names)} directions clears it')
    first = ok.argmax(axis=1)
    rows = np.flatnonzero(found)
    contact = position - back * directions[rows]
    release = pushed[rows, first[rows]] - (back - sip.push_overlap) * directions[rows]
    if reachable is not None:
        reach = np.asarray(reachable(np.concatenate([contact, release])), dtype=bool).reshape(
            2, -1
        )
        usable = reach.all(axis=0)
        if not usable.any():
            return None, 'every push that clears it needs a via-point out of the arm\'s reach'
        rows, contact, release = rows[usable], contact[usable], release[usable]
    # A fruit sits in the opening as soon as the opening rises past its lower half, not only its
    # centre.
    radius, obstacles = volume.radius, obstacles - np.array([0.0, 0.0, 0.5 * r_f])
    steps = np.linspace(0.0, 1.0, 12)[None, :, None]
    approach = previous + steps * (contact[:, None, :] - previous)                 # (k, 12, 3)
    usable = ~swallowed(approach, obstacles, radius).any(axis=-1)
    if then is not None and len(then):
        onward = np.concatenate(
            [release[:, None, :], np.broadcast_to(then, (len(release),) + then.shape)], axis=1
        )
        # this one is pushed aside
        mine = np.linalg.norm(obstacles[:, :2] - position[:2], axis=1) > 1e-9
        usable &= ~swallowed(onward, obstacles[mine], radius).any(axis=-1)
    if not usable.any():
        return None, 'every push that clears it makes the funnel swallow another fruit on its way'
    rows, contact, release = rows[usable], contact[usable], release[usable]
    best = int(np.argmin(angles[first[rows]]))
    k = int(rows[best])
    d_theta = float(angles[first[k]])
    direction = directions[k]
    theta_0 = math.acos(max(-1.0, min(1.0, -stem[2] / length)))
    lean = theta_0 if float(np.dot(-stem, direction)) <= 0.0 else -theta_0
    push = Push(
        fruit_id=fruit_id,
        position=position.copy(),
        root=root.copy(),
        stem_length=length,
        theta_0=theta_0,
        lean=lean,
        theta=lean + d_theta,
        d_theta=d_theta,
        displacement=math.sqrt(2.0 * length**2 * (1.0 - math.cos(d_theta))),
        direction=direction.copy(),
        direction_name=names[k],
        pushed_position=pushed[k, first[k]].copy(),
        contact_point=contact[best].copy(),
        release_point=release[best].copy(),
    )
    return push, (
        f'in the funnel\'s way: pushed along {names[k]} by {push.displacement * 100:.2f} cm '
        f'(swing {math.degrees(d_theta):.0f} degrees)'
    )


def geometric_pushes(scene: Scene, target_id: str, gripper: GripperParams, sip: SIPParams,
                     approach_offset: float = 0.1,
                     reachable: Callable[[np.ndarray], np.ndarray] | None = None) -> SIPResult:
    """Push exactly the fruits in the funnel's way (``sip.strategy: geometric``), each the least.

    A fruit is in the way when it, or its stem, enters the column the funnel sweeps from p_bs up to
    the target (:class:`~iprompt_ros.planning.occlusion.SweptVolume`, grown by
    ``sip.clearance_margin``), wherever it hangs: inside the cluster radius or not, one per level
    or several. Each is swung on its stem's arc in the direction that clears it with the smallest
    swing (:func:`_search_push`); a fruit no push clears is ``blocked``, and the result says so.
    The paper's subsets S_d, S_p, S_t are still reported.
    """
    g_index = target_index(scene, target_id)
    target = scene.positions[g_index]
    r_g, r_f = gripper.opening_radius, gripper.fruit_radius_max
    ids = scene.ids
    cluster, bottom, plane, top = subsets(scene, g_index, sip, r_g)
    volume = SweptVolume.of_target(target, approach_offset, r_g)
    positions, roots = scene.positions, scene.stem_roots
    if len(scene) <= 64:
        candidates = [i for i in range(len(scene)) if i != g_index]     # cheaper than two searches
    else:
        # Every fruit the column could meet lies within this sphere about the column's middle; a
        # stem that crosses it belongs to a fruit within a stem's length of the target.
        middle = target - np.array([0.0, 0.0, 0.5 * approach_offset])
        widest = max(sip.occlusion_margin, sip.low_occlusion_margin, 0.0)
        reach = math.hypot(0.5 * approach_offset + r_f, r_g + r_f + widest)
        near = set(scene.neighbours(middle, reach)) | set(
            scene.neighbours(target, sip.cluster_radius + 0.2)
        )
        candidates = sorted(near - {g_index})
    in_way = []
    if candidates:
        index = np.array(candidates)
        margins = occlusion_margins(positions[index], target, sip, r_f)
        fruit = volume.fruit_intrudes(positions[index], margins, sip.level_tolerance)
        stem = volume.stem_intrudes(positions[index], roots[index], sip.occlusion_margin)
        in_way = [int(i) for i in index[fruit | stem]]
    in_way.sort(key=lambda i: positions[i, 2])

    cluster_ids = tuple(ids[i] for i, _ in cluster)
    left_alone = [
        Decision(
            ids[i],
            positions[i] - target,
            0.0,
            False,
            'clear',
            'not in the funnel\'s way: left alone',
        )
        for i, _ in cluster
        if i not in in_way
    ]
    decisions: list[Decision] = []
    pushes: list[Push] = []
    passages: list[Passage] = []
    blocked: list[str] = []
    previous = target - np.array([0.0, 0.0, approach_offset])
    levels = _levels(positions, in_way, r_f)

    def not_pushed(i: int, action: str, reason: str) -> Decision:
        """Return the decision for fruit ``i``, in the way but left where it hangs."""
        return Decision(ids[i], positions[i] - target, _theta_0(positions[i], roots[i]), False,
                        action, reason)

    for number, level in enumerate(levels):
        if not sip.pushing:
            decisions += [not_pushed(i, 'off', 'pushing is switched off') for i in level]
            continue
        passage = _passage(scene, g_index, level, r_g, r_f, sip) if sip.passages else None
        if passage is not None:
            passages.append(passage)
            previous = passage.high
            dx, dy = (passage.low[:2] - target[:2]) * 100
            where = f'{dx:.1f}, {dy:.1f}'
            decisions += [
                not_pushed(i, 'passed', f'in the funnel\'s way: the opening rises through a gap '
                           f'beside it, at [{where}] cm from the axis')
                for i in level
            ]
            continue
        final = np.array([target - np.array([0.0, 0.0, r_f]), target])
        obstacles = positions[np.arange(len(scene)) != g_index]
        for order, i in enumerate(level):
            offset = positions[i] - target
            theta_0 = _theta_0(positions[i], roots[i])
            occludes = bool(volume.stem_intrudes(positions[i], roots[i], 0.0))
            # Fruits already planned to move are judged where they will be.
            moved = {p.fruit_id: p.pushed_position for p in pushes}
            others = np.array([moved.get(ids[j], positions[j]) for j in range(len(scene))
                               if j != i and j != g_index]).reshape(-1, 3)
            last = number == len(levels) - 1 and order == len(level) - 1
            push, why = _search_push(
                ids[i],
                positions[i],
                roots[i],
                volume,
                others,
                scene.table_top_z,
                r_f,
                r_g + r_f,
                sip,
                reachable,
                previous,
                obstacles,
                final if last else None,
            )
            if push is None:
                blocked.append(ids[i])
                decisions.append(Decision(ids[i], offset, theta_0, occludes, 'blocked',
                                          f'in the funnel\'s way: {why}'))
            else:
                pushes.append(push)
                previous = push.release_point
                decisions.append(Decision(ids[i], offset, theta_0, occludes, 'push', why))
    return SIPResult(
        target_id=target_id,
        target_position=target.copy(),
        cluster=cluster_ids + tuple(ids[i] for i in in_way if ids[i] not in cluster_ids),
        bottom=tuple(ids[i] for i in bottom),
        plane=tuple(ids[i] for i in plane),
        top=tuple(ids[i] for i in top),
        selected=tuple(ids[i] for i in in_way),
        decisions=tuple(decisions + left_alone),
        pushes=tuple(pushes),
        strategy='geometric',
        blocked=tuple(blocked),
        passages=tuple(passages),
    )


def occlusion_margins(positions: np.ndarray, target: np.ndarray, sip: SIPParams,
                      r_f: float) -> np.ndarray:
    """Margin (m) by which the column is widened for each fruit centre ``positions (n, 3)``.

    ``sip.low_occlusion_margin`` for a fruit wholly below the ``target (3,)``, its centre more than
    2 r_f under the target's, ``sip.occlusion_margin`` for the others; shape ``(n,)``. The rising
    rim meets a low fruit 30-35 mm off the axis long before the target: nudged, it swung back
    into the opening or rode up on the rim and kept the target out (tuning clusters, below kind).
    A fruit at the target's level so near the axis is better left to the rim: pushed, it knocked
    the target (front and side kinds).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    low = positions[:, 2] < target[2] - 2.0 * r_f
    return np.where(low, sip.low_occlusion_margin, sip.occlusion_margin)


def _theta_0(position: np.ndarray, root: np.ndarray) -> float:
    """theta_0 = arccos(u_stem . k) of a fruit at ``position (3,)`` on a stem to ``root (3,)``."""
    x, y, z = (root - position).tolist()
    return math.acos(max(-1.0, min(1.0, z / math.sqrt(x * x + y * y + z * z))))


def _levels(positions: np.ndarray, fruits: list[int], r_f: float) -> list[list[int]]:
    """``fruits`` (lowest first) in levels.

    A level holds the fruits within two fruit radii in altitude of its lowest.
    """
    levels: list[list[int]] = []
    for i in fruits:
        if levels and positions[i, 2] - positions[levels[-1][0], 2] <= 2.0 * r_f:
            levels[-1].append(i)
        else:
            levels.append([i])
    return levels


#: Where a passage may rise, about the target's axis: rings every 5 mm out to 6 cm, 24 bearings
#: each.
_RINGS = np.arange(0.0, 0.0601, 0.005)
_BEARINGS = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)
_PASS_GRID = np.concatenate([[[0.0, 0.0]], (_RINGS[1:, None, None] * np.stack(
    [np.cos(_BEARINGS), np.sin(_BEARINGS)], axis=-1)[None]).reshape(-1, 2)])


def _passage(scene: Scene, g_index: int, level: list[int], r_g: float, r_f: float, sip: SIPParams
             ) -> Passage | None:
    """Return a gap through the ``level`` of fruits in the way, or None if there is none.

    The opening may rise wherever every fruit of the level's altitude band (centres from r_f below
    its lowest to r_f above its highest, in the way or not) stays ``sip.passage_margin`` clear of
    the rim horizontally (its centre r_g_max + r_f_max + margin away: a fruit touching the rim
    rides up on it); of those places, the nearest to the target's axis. It rises from r_f below the
    band to r_f above it, but stays r_f + 3 mm under the target.
    """
    positions = scene.positions
    target = positions[g_index]
    low_z, high_z = positions[level, 2].min() - r_f, positions[level, 2].max() + r_f
    clear = r_g + r_f + sip.passage_margin
    # Only fruits within the grid's reach of the axis can block a place: the KD-tree's ball about
    # the band's middle holds that cylinder, so a row of 10,000 fruits costs what a cluster does.
    half = 0.5 * (high_z - low_z) + 1e-9
    reach = _RINGS[-1] + max(clear, 0.0)
    near = np.array(scene.neighbours(np.array([target[0], target[1], low_z + half]),
                                     math.hypot(reach, half)), dtype=int)
    near = near[near != g_index]
    heights = positions[near, 2]
    near = near[(heights >= low_z - 1e-9) & (heights <= high_z + 1e-9)]
    places = target[:2] + _PASS_GRID
    offsets = places[:, None, :] - positions[near][None, :, :2]
    squared = np.einsum('pmk,pmk->pm', offsets, offsets).min(axis=1, initial=np.inf)
    fit = np.flatnonzero(squared >= clear * abs(clear))
    if not len(fit):
        return None
    high_z = min(high_z, target[2] - r_f - 0.003)
    if high_z < low_z + r_f:
        # a level at the target's own: no room to rise through it under the target
        return None
    # _PASS_GRID runs outwards: the first place that fits is the nearest to the axis. Whether the
    # arm reaches it the planner checks with every other via-point, in its one inverse-kinematics
    # call, and pushes instead where it does not (IProMPPlanner.plan): asking here too would double
    # SIP's time.
    place = places[fit[0]]
    low, high = np.array([[place[0], place[1], low_z]]), np.array([[place[0], place[1], high_z]])
    return Passage(tuple(scene.ids[i] for i in level), low[0], high[0])
