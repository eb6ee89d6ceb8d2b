"""The Stochastically-driven Interactive Planner, SIP (Algorithm 1).

Which neighbours to push, where, how far.

Steps, with the paper's symbols:

1. Cluster C_p: radius nearest neighbours (r = ``sip.cluster_radius``) of the target g_t among all
   fruits.
2. d = n - g for each neighbour n. Bottom subset S_d: below the target (d . k < -level tolerance)
   and in the gripper's column along the row (|d . i| <= r_g_max); plane subset S_p: at the
   target's level; top subset S_t: above. Only S_d is pushed (S_p and S_t are the paper's future
   work, reported here).
3. S_d ordered along k; SubsetOPT keeps one fruit of each group at quasi-equal level: the one with
   the smaller |d . i| when no stem of the group occludes the target, else the one whose stem is
   closer to gravity (smaller theta_0), which needs less effort to push. The kept fruits are S_d*.
4. For each n_d* in S_d*: root (where u_stem meets the table top), L_stem = |root - n|,
   theta_0 = arccos(u_stem . k), theta = arcsin(r_g_max / L_stem), d_theta = theta - theta_0. If
   d_theta <= 0 the stem is already inclined enough: no push. With ``sip.signed_inclination`` (the
   default; the paper's formula is unsigned) theta_0 counts negative when the stem leans towards
   the target, against u_p: the push must then swing it through the vertical and beyond. Else the
   displacement is the chord s = sqrt(2 L^2 (1 - cos d_theta)) and the pushed pose P* is the fruit
   rotated about its root by d_theta towards u_p (on the stem's arc).
5. u_p: v2 = +j (across the row, away from the robot) when another S_d fruit is at the same level
   as n_d* (the C_VI case), else v1 = +-i signed away from the target.
6. Via-points: the contact point P - (r_g_max + r_f_max) u_p at the neighbour's altitude, then the
   release point P* - (r_g_max + r_f_max - overlap) u_p, so the gripper rim meets the fruit and
   carries it along u_p. ``sip.push_overlap`` (0 in the paper) makes the rim press into the fruit
   on its way instead of grazing it; the contact point keeps the full clearance, so the rising
   funnel never catches the fruit from below.

This module holds SIP's results (:class:`Push`, :class:`Passage`, :class:`Decision`,
:class:`SIPResult`), :func:`plan_pushes` (the strategy ``sip.strategy`` names) and Algorithm 1
(``sip.strategy: paper``, :func:`paper_pushes`); the default strategy, from the funnel's swept
volume, is :mod:`iprompt_ros.sip_geometric`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from iprompt_ros.errors import TargetError
from iprompt_ros.params import GripperParams, SIPParams
from iprompt_ros.scene import Scene


@dataclass(frozen=True)
class Push:
    """One planned push of an unripe neighbour n_d*.

    Attributes
    ----------
    fruit_id : str
    position : array, shape (3,)
        P_p, the fruit centre now.
    root : array, shape (3,)
        Stem root on the table top.
    stem_length, theta_0, theta, d_theta : float
        L_stem (m) and the angles of Algorithm 1 (rad).
    lean : float
        theta_0 signed along u_p: negative when the stem leans towards the target (rad).
    displacement : float
        s, the chord the fruit travels (m).
    direction : array, shape (3,)
        u_p, unit pushing direction.
    direction_name : str
        ``'v1'`` (along the row) or ``'v2'`` (across it).
    pushed_position : array, shape (3,)
        P*, the fruit centre after the push, on the stem's arc.
    contact_point, release_point : array, shape (3,)
        The two via-points this push adds.
    """

    fruit_id: str
    position: np.ndarray
    root: np.ndarray
    stem_length: float
    theta_0: float
    lean: float
    theta: float
    d_theta: float
    displacement: float
    direction: np.ndarray
    direction_name: str
    pushed_position: np.ndarray
    contact_point: np.ndarray
    release_point: np.ndarray

    @property
    def via_points(self) -> np.ndarray:
        """Contact then release point, shape (2, 3)."""
        return np.stack([self.contact_point, self.release_point])


@dataclass(frozen=True)
class Passage:
    """A gap through a level of fruits in the funnel's way (``sip.strategy: geometric``).

    The opening rises through the level at ``low`` -> ``high`` (same x, y), where no fruit centre
    comes within r_g_max + ``sip.clearance_margin``; above the level the funnel moves on to the
    target's axis, its cone (narrower than the opening) shouldering the level's fruits aside
    instead of swallowing them.

    Attributes
    ----------
    fruit_ids : tuple of str
        The fruits of this level that were in the funnel's way.
    low, high : array, shape (3,)
        The two via-points it adds.
    """

    fruit_ids: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray

    @property
    def via_points(self) -> np.ndarray:
        return np.stack([self.low, self.high])


@dataclass(frozen=True)
class Decision:
    """What SIP decided about one bottom-subset fruit, and why."""

    fruit_id: str
    offset: np.ndarray          # d = n - g, shape (3,)
    theta_0: float
    stem_occludes: bool
    # 'push'; 'clear' (d_theta <= 0, or not in the funnel's way); 'dropped'
    # (SubsetOPT); 'off' (pushing off); 'blocked' (in the way, no push clears it)
    action: str
    reason: str


@dataclass(frozen=True)
class SIPResult:
    """Every decision SIP made for one target.

    Attributes
    ----------
    target_id : str
    target_position : array, shape (3,)
    cluster : tuple of str
        C_p, the neighbours within the cluster radius (target excluded), nearest first.
    bottom, plane, top : tuple of str
        S_d (ordered along k, lowest first), S_p, S_t.
    selected : tuple of str
        S_d*, the bottom fruits SubsetOPT kept.
    decisions : tuple of Decision
        One per S_d fruit.
    pushes : tuple of Push
        The pushes to perform, lowest first.
    strategy : str
        ``sip.strategy`` that decided: ``'paper'`` or ``'geometric'``.
    blocked : tuple of str
        Fruits in the funnel's way that no push clears (``geometric`` only): the target is not
        pickable cleanly.
    passages : tuple of Passage
        ``geometric``: levels of fruits the funnel rises through a gap of, instead of pushing them.
    """

    target_id: str
    target_position: np.ndarray
    cluster: tuple[str, ...]
    bottom: tuple[str, ...]
    plane: tuple[str, ...]
    top: tuple[str, ...]
    selected: tuple[str, ...]
    decisions: tuple[Decision, ...]
    pushes: tuple[Push, ...]
    strategy: str = 'paper'
    blocked: tuple[str, ...] = ()
    passages: tuple[Passage, ...] = ()

    @property
    def via_points(self) -> np.ndarray:
        """All pushing via-points, lowest first, shape (2 * n_pushes, 3)."""
        if not self.pushes:
            return np.zeros((0, 3))
        return np.concatenate([p.via_points for p in self.pushes])


Vector = tuple[float, float, float]


def _cross(a: Vector, b: Vector) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: Vector, b: Vector) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _rotate(vector: Vector, axis: Vector, angle: float) -> Vector:
    """Rodrigues' rotation of ``vector`` about the unit ``axis`` by ``angle`` (rad)."""
    cos, sin = math.cos(angle), math.sin(angle)
    c = _cross(axis, vector)
    k = _dot(axis, vector) * (1.0 - cos)
    return (vector[0] * cos + c[0] * sin + axis[0] * k, vector[1] * cos + c[1] * sin + axis[1] * k,
            vector[2] * cos + c[2] * sin + axis[2] * k)


def _pushed(position: Vector, root: Vector, direction: Vector, d_theta: float) -> Vector:
    stem = (position[0] - root[0], position[1] - root[1], position[2] - root[2])
    axis = _cross(stem, direction)
    norm = math.sqrt(_dot(axis, axis))
    turned = _rotate(stem, (axis[0] / norm, axis[1] / norm, axis[2] / norm), d_theta)
    return (root[0] + turned[0], root[1] + turned[1], root[2] + turned[2])


def pushed_pose(
    position: np.ndarray, root: np.ndarray, direction: np.ndarray, d_theta: float
) -> np.ndarray:
    """P*: ``position (3,)`` rotated about ``root (3,)`` by ``d_theta`` towards ``direction`` u_p.

    The stem swings in the plane it spans with u_p (rotation axis ``stem x u_p``): the fruit stays
    on the sphere of radius L_stem about its root, the stem turns by exactly d_theta, and the fruit
    moves by the chord s = sqrt(2 L^2 (1 - cos d_theta)) with a positive component along u_p.
    """
    as_tuple = lambda v: tuple(np.asarray(v, dtype=float).tolist())  # noqa: E731
    return np.array(_pushed(as_tuple(position), as_tuple(root), as_tuple(direction), d_theta))


def stem_occludes(target: np.ndarray, fruit: np.ndarray, root: np.ndarray, radius: float) -> bool:
    """Return whether the stem from ``fruit`` to ``root`` enters the column under ``target``.

    The column has ``radius``.

    Only the part of the stem between the fruit's altitude and the target's matters: that is where
    the gripper rises towards the target. The horizontal distance to the target's vertical axis
    along that part is a quadratic in the segment parameter, minimised in closed form.
    """
    sx, sy, rise = float(root[0] - fruit[0]), float(root[1] - fruit[1]), float(root[2] - fruit[2])
    s_max = 1.0 if rise <= 0 else min(1.0, max(0.0, float(target[2] - fruit[2]) / rise))
    ox, oy = float(fruit[0] - target[0]), float(fruit[1] - target[1])
    denom = sx * sx + sy * sy
    s = 0.0 if denom == 0.0 else min(s_max, max(0.0, -(ox * sx + oy * sy) / denom))
    return math.hypot(ox + s * sx, oy + s * sy) < radius


def _level_groups(heights: list[float], tolerance: float) -> list[list[int]]:
    """Split indices of ascending ``heights`` into groups at quasi-equal level.

    (within ``tolerance`` of the group's lowest member).
    """
    groups: list[list[int]] = []
    for i, height in enumerate(heights):
        if groups and height - heights[groups[-1][0]] <= tolerance:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def plan_pushes(
    scene: Scene,
    target_id: str,
    gripper: GripperParams,
    sip: SIPParams,
    approach_offset: float = 0.1,
    reachable: Callable[[np.ndarray], np.ndarray] | None = None,
) -> SIPResult:
    """Decide the pushes for ``target_id`` in ``scene``: which fruits, where, how far.

    ``sip.strategy`` ``'paper'`` runs Algorithm 1 as printed (S_d, SubsetOPT, d_theta);
    ``'geometric'`` pushes exactly the fruits that enter the funnel's final approach (see
    :func:`iprompt_ros.sip_geometric.geometric_pushes`), which needs ``approach_offset`` (p_bs
    under the target, m) and ``reachable``, a callable telling for points (n, 3) whether the arm
    reaches each (None: all are).

    Raises
    ------
    TargetError
        The target is not in the scene, or is not ripe.
    """
    if sip.strategy == 'geometric':
        # Here, not at the top: sip_geometric builds on this module's results and helpers.
        from iprompt_ros.sip_geometric import geometric_pushes

        return geometric_pushes(scene, target_id, gripper, sip, approach_offset, reachable)
    return paper_pushes(scene, target_id, gripper, sip)


def _target_index(scene: Scene, target_id: str) -> int:
    if target_id not in scene:
        raise TargetError(f'target {target_id!r} is not in the scene (fruits: '
                          f'{", ".join(scene.ids[:10])}{", ..." if len(scene) > 10 else ""})')
    g_index = scene.index(target_id)
    if not scene.ripe[g_index]:
        raise TargetError(f'target {target_id!r} is not ripe')
    return g_index


def _subsets(scene: Scene, g_index: int, sip: SIPParams, r_g: float
             ) -> tuple[list[tuple[int, list[float]]], list[int], list[int], list[int]]:
    """C_p (index and offset d, nearest first) and the subsets S_d (lowest first), S_p, S_t."""
    target = scene.positions[g_index]
    found = [i for i in scene.neighbours(target, sip.cluster_radius) if i != g_index]
    offsets = (scene.positions[found] - target).tolist()
    cluster = sorted(zip(found, offsets), key=lambda item: _dot(item[1], item[1]))
    bottom, plane, top = [], [], []
    for i, (dx, _, dz) in cluster:
        if abs(dx) > r_g:
            continue
        (
            bottom if dz < -sip.level_tolerance else top if dz > sip.level_tolerance else plane
        ).append(i)
    bottom.sort(key=lambda i: scene.positions[i, 2])
    return cluster, bottom, plane, top


def paper_pushes(
    scene: Scene, target_id: str, gripper: GripperParams, sip: SIPParams
) -> SIPResult:
    """Algorithm 1 as the paper prints it (``sip.strategy: paper``)."""
    g_index = _target_index(scene, target_id)
    target = scene.positions[g_index]
    r_g, r_f = gripper.opening_radius, gripper.fruit_radius_max
    ids = scene.ids
    # C_p: the cluster, nearest first. A cluster is a few fruits: from here on plain Python floats.
    cluster, bottom, plane, top = _subsets(scene, g_index, sip, r_g)

    positions = scene.positions[bottom].tolist()
    roots = scene.stem_roots[bottom].tolist()
    theta_0, occludes = [], []
    for position, root in zip(positions, roots):
        stem = (root[0] - position[0], root[1] - position[1], root[2] - position[2])
        theta_0.append(math.acos(max(-1.0, min(1.0, stem[2] / math.sqrt(_dot(stem, stem))))))
        occludes.append(stem_occludes(target, position, root, r_g))

    decisions: list[Decision] = []
    pushes: list[Push] = []
    selected: list[int] = []
    for group in _level_groups([p[2] for p in positions], sip.level_tolerance):
        if len(group) == 1:
            keep, why = group[0], 'alone at its level'
        elif any(occludes[j] for j in group):
            keep = min(group, key=lambda j: theta_0[j])
            why = 'a stem of its level occludes the target: kept the stem closest to gravity'
        else:
            keep = min(group, key=lambda j: abs(positions[j][0] - target[0]))
            why = 'no stem of its level occludes the target: kept the smallest |d . i|'
        selected.append(bottom[keep])
        for j in group:
            if j != keep:
                decisions.append(
                    Decision(
                        ids[bottom[j]],
                        np.array(positions[j]) - target,
                        theta_0[j],
                        occludes[j],
                        'dropped',
                        f'SubsetOPT kept {ids[bottom[keep]]} at this level ({why})',
                    )
                )
        decision, push = _push(
            ids[bottom[keep]],
            positions[keep],
            roots[keep],
            target,
            theta_0[keep],
            occludes[keep],
            len(group) > 1,
            r_g,
            r_g + r_f,
            sip.push_overlap,
            sip.pushing,
            sip.signed_inclination,
            why,
        )
        decisions.append(decision)
        if push is not None:
            pushes.append(push)

    return SIPResult(
        target_id=target_id,
        target_position=target.copy(),
        cluster=tuple(ids[i] for i, _ in cluster),
        bottom=tuple(ids[i] for i in bottom),
        plane=tuple(ids[i] for i in plane),
        top=tuple(ids[i] for i in top),
        selected=tuple(ids[i] for i in selected),
        decisions=tuple(decisions),
        pushes=tuple(pushes),
    )


def _push(
    fruit_id: str,
    position: Vector,
    root: Vector,
    target: np.ndarray,
    theta_0: float,
    occludes: bool,
    shares_level: bool,
    r_g: float,
    back: float,
    overlap: float,
    pushing: bool,
    signed: bool,
    why: str,
) -> tuple[Decision, Push | None]:
    """Return steps 9-16 of Algorithm 1 for one kept bottom fruit.

    (``position``, ``root`` as plain floats): the contact point ``back`` behind the fruit along
    u_p, the release point ``back - overlap`` behind its pushed pose.
    """
    offset = np.array(position) - target
    if not pushing:
        return Decision(
            fruit_id, offset, theta_0, occludes, 'off', 'pushing is switched off'
        ), None
    stem = (root[0] - position[0], root[1] - position[1], root[2] - position[2])
    length = math.sqrt(_dot(stem, stem))
    theta = math.asin(r_g / length) if length > r_g else math.pi / 2
    if shares_level:
        direction, name = (0.0, 1.0, 0.0), 'v2'
    else:
        direction, name = (1.0 if offset[0] >= 0 else -1.0, 0.0, 0.0), 'v1'
    # The stem's lean towards u_p: theta_0 when the fruit already hangs out along u_p from below
    # its root, -theta_0 when it leans the other way (towards the target), so the push swings it
    # through.
    lean = theta_0 if _dot(stem, direction) <= 0.0 else -theta_0
    d_theta = theta - (lean if signed else theta_0)
    if d_theta <= 0.0:
        return Decision(
            fruit_id,
            offset,
            theta_0,
            occludes,
            'clear',
            f'd_theta = {d_theta:.4f} rad <= 0: its stem already clears the gripper',
        ), None
    pushed = _pushed(position, root, direction, d_theta)
    rows = np.array([position, root, direction, pushed,
                     [position[i] - back * direction[i] for i in range(3)],
                     [pushed[i] - (back - overlap) * direction[i] for i in range(3)]])
    push = Push(fruit_id=fruit_id, position=rows[0], root=rows[1], stem_length=length,
                theta_0=theta_0, lean=lean, theta=theta, d_theta=d_theta,
                displacement=math.sqrt(2.0 * length ** 2 * (1.0 - math.cos(d_theta))),
                direction=rows[2], direction_name=name, pushed_position=rows[3],
                contact_point=rows[4], release_point=rows[5])
    return Decision(fruit_id, offset, theta_0, occludes, 'push',
                    f'pushed along {name} by {push.displacement * 100:.2f} cm ({why})'), push
