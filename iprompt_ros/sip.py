"""The Stochastically-driven Interactive Planner, SIP (Algorithm 1): which neighbours to push, where, how far.

Steps, with the paper's symbols:

1. Cluster C_p: radius nearest neighbours (r = ``sip.cluster_radius``) of the target g_t among all fruits.
2. d = n - g for each neighbour n. Bottom subset S_d: below the target (d . k < -level tolerance) and in
   the gripper's column along the row (|d . i| <= r_g_max); plane subset S_p: at the target's level; top
   subset S_t: above. Only S_d is pushed (S_p and S_t are the paper's future work, reported here).
3. S_d ordered along k; SubsetOPT keeps one fruit of each group at quasi-equal level: the one with the
   smaller |d . i| when no stem of the group occludes the target, else the one whose stem is closer to
   gravity (smaller theta_0), which needs less effort to push. The kept fruits are S_d*.
4. For each n_d* in S_d*: root (where u_stem meets the table top), L_stem = |root - n|,
   theta_0 = arccos(u_stem . k), theta = arcsin(r_g_max / L_stem), d_theta = theta - theta_0. If
   d_theta <= 0 the stem is already inclined enough: no push. Else the displacement is the chord
   s = sqrt(2 L^2 (1 - cos d_theta)) and the pushed pose P* is the fruit rotated about its root by
   d_theta towards u_p (on the stem's arc).
5. u_p: v2 = +j (across the row, away from the robot) when another S_d fruit is at the same level as
   n_d* (the C_VI case), else v1 = +-i signed away from the target.
6. Via-points: the contact point P - (r_g_max + r_f_max) u_p at the neighbour's altitude, then the release
   point P* - (r_g_max + r_f_max) u_p, so the gripper rim meets the fruit and carries it along u_p.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iprompt_ros.errors import TargetError
from iprompt_ros.params import GripperParams, SIPParams
from iprompt_ros.scene import Scene

K = np.array([0.0, 0.0, 1.0])
V2 = np.array([0.0, 1.0, 0.0])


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
class Decision:
    """What SIP decided about one bottom-subset fruit, and why."""

    fruit_id: str
    offset: np.ndarray          # d = n - g, shape (3,)
    theta_0: float
    stem_occludes: bool
    action: str                 # 'push', 'clear' (d_theta <= 0), 'dropped' (SubsetOPT), 'off' (pushing off)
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

    @property
    def via_points(self) -> np.ndarray:
        """All pushing via-points, lowest first, shape (2 * n_pushes, 3)."""
        if not self.pushes:
            return np.zeros((0, 3))
        return np.concatenate([p.via_points for p in self.pushes])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross costs ten times more on vectors this small)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def rotate_about_axis(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``vector (3,)`` about the unit ``axis (3,)`` by ``angle`` (rad)."""
    cos, sin = math.cos(angle), math.sin(angle)
    return vector * cos + _cross(axis, vector) * sin + axis * np.dot(axis, vector) * (1.0 - cos)


def pushed_pose(position: np.ndarray, root: np.ndarray, direction: np.ndarray, d_theta: float) -> np.ndarray:
    """P*: ``position (3,)`` rotated about ``root (3,)`` by ``d_theta`` so it moves along ``direction``.

    The rotation axis is the horizontal ``u_p x k``: the stem swings in the vertical plane holding u_p,
    so the fruit stays on the sphere of radius L_stem about its root.
    """
    axis = _cross(direction, K)
    axis = axis / np.linalg.norm(axis)
    return root + rotate_about_axis(position - root, axis, d_theta)


def stem_occludes(target: np.ndarray, fruit: np.ndarray, root: np.ndarray, radius: float) -> bool:
    """Whether the stem from ``fruit`` to ``root`` enters the column of ``radius`` under ``target``.

    Only the part of the stem between the fruit's altitude and the target's matters: that is where the
    gripper rises towards the target. The horizontal distance to the target's vertical axis along that
    part is a quadratic in the segment parameter, minimised in closed form.
    """
    stem = root - fruit
    rise = stem[2]
    s_max = 1.0 if rise <= 0 else min(1.0, max(0.0, (target[2] - fruit[2]) / rise))
    start = fruit[:2] - target[:2]
    step = stem[:2]
    denom = float(step @ step)
    s = 0.0 if denom == 0.0 else min(s_max, max(0.0, -float(start @ step) / denom))
    return bool(np.linalg.norm(start + s * step) < radius)


def _level_groups(order: np.ndarray, heights: np.ndarray, tolerance: float) -> list[list[int]]:
    """Split indices sorted by height into groups at quasi-equal level (within ``tolerance`` of the
    group's lowest member)."""
    groups: list[list[int]] = []
    for i in order:
        if groups and heights[i] - heights[groups[-1][0]] <= tolerance:
            groups[-1].append(int(i))
        else:
            groups.append([int(i)])
    return groups


def plan_pushes(scene: Scene, target_id: str, gripper: GripperParams, sip: SIPParams) -> SIPResult:
    """Run Algorithm 1 for ``target_id`` in ``scene``.

    Raises
    ------
    TargetError
        The target is not in the scene, or is not ripe.
    """
    if target_id not in scene:
        raise TargetError(f'target {target_id!r} is not in the scene (fruits: '
                          f'{", ".join(scene.ids[:10])}{", ..." if len(scene) > 10 else ""})')
    g_index = scene.index(target_id)
    if not scene.ripe[g_index]:
        raise TargetError(f'target {target_id!r} is not ripe')
    target = scene.positions[g_index]
    r_g, r_f = gripper.opening_radius, gripper.fruit_radius_max

    found = scene.kdtree.query_ball_point(target, sip.cluster_radius)
    members = np.array([i for i in found if i != g_index], dtype=int)
    if members.size:
        members = members[np.argsort(np.linalg.norm(scene.positions[members] - target, axis=1),
                                     kind='stable')]
    offsets = scene.positions[members] - target
    in_column = np.abs(offsets[:, 0]) <= r_g
    below = offsets[:, 2] < -sip.level_tolerance
    above = offsets[:, 2] > sip.level_tolerance
    bottom = members[in_column & below]
    plane = members[in_column & ~below & ~above]
    top = members[in_column & above]
    bottom = bottom[np.argsort(scene.positions[bottom, 2], kind='stable')]

    stems = scene.stem_roots[bottom] - scene.positions[bottom]
    cos_0 = stems[:, 2] / np.linalg.norm(stems, axis=1)
    theta_0 = {int(i): float(np.arccos(np.clip(c, -1.0, 1.0))) for i, c in zip(bottom, cos_0)}
    occludes = {int(i): stem_occludes(target, scene.positions[i], scene.stem_roots[i], r_g) for i in bottom}

    decisions: list[Decision] = []
    pushes: list[Push] = []
    selected: list[int] = []
    groups = _level_groups(np.arange(len(bottom)), scene.positions[bottom, 2], sip.level_tolerance)
    for group in groups:
        indices = [int(bottom[j]) for j in group]
        if len(indices) == 1:
            keep, why = indices[0], 'alone at its level'
        elif any(occludes[i] for i in indices):
            keep = min(indices, key=lambda i: theta_0[i])
            why = 'a stem of its level occludes the target: kept the stem closest to gravity'
        else:
            keep = min(indices, key=lambda i: abs(scene.positions[i, 0] - target[0]))
            why = 'no stem of its level occludes the target: kept the smallest |d . i|'
        selected.append(keep)
        for i in indices:
            if i != keep:
                decisions.append(Decision(scene.ids[i], scene.positions[i] - target, theta_0[i], occludes[i],
                                          'dropped', f'SubsetOPT kept {scene.ids[keep]} at this level ({why})'))
        decision, push = _push(scene, keep, target, theta_0[keep], occludes[keep], len(indices) > 1, r_g,
                               r_f, sip.pushing, why)
        decisions.append(decision)
        if push is not None:
            pushes.append(push)

    ids = scene.ids
    return SIPResult(target_id=target_id, target_position=target.copy(),
                     cluster=tuple(ids[i] for i in members), bottom=tuple(ids[i] for i in bottom),
                     plane=tuple(ids[i] for i in plane), top=tuple(ids[i] for i in top),
                     selected=tuple(ids[i] for i in selected), decisions=tuple(decisions),
                     pushes=tuple(pushes))


def _push(scene: Scene, i: int, target: np.ndarray, theta_0: float, occludes: bool, shares_level: bool,
          r_g: float, r_f: float, pushing: bool, why: str) -> tuple[Decision, Push | None]:
    """Steps 9-16 of Algorithm 1 for one kept bottom fruit."""
    position = scene.positions[i]
    root = scene.stem_roots[i]
    offset = position - target
    if not pushing:
        return Decision(scene.ids[i], offset, theta_0, occludes, 'off', 'pushing is switched off'), None
    length = float(np.linalg.norm(root - position))
    theta = math.asin(r_g / length) if length > r_g else math.pi / 2
    d_theta = theta - theta_0
    if d_theta <= 0.0:
        return Decision(scene.ids[i], offset, theta_0, occludes, 'clear',
                        f'd_theta = {d_theta:.4f} rad <= 0: its stem already clears the gripper'), None
    if shares_level:
        direction, name = V2.copy(), 'v2'
    else:
        direction, name = np.array([1.0 if offset[0] >= 0 else -1.0, 0.0, 0.0]), 'v1'
    pushed = pushed_pose(position, root, direction, d_theta)
    clearance = (r_g + r_f) * direction
    push = Push(fruit_id=scene.ids[i], position=position.copy(), root=root.copy(), stem_length=length,
                theta_0=theta_0, theta=theta, d_theta=d_theta,
                displacement=math.sqrt(2.0 * length ** 2 * (1.0 - math.cos(d_theta))),
                direction=direction, direction_name=name, pushed_position=pushed,
                contact_point=position - clearance, release_point=pushed - clearance)
    return Decision(scene.ids[i], offset, theta_0, occludes, 'push',
                    f'pushed along {name} by {push.displacement * 100:.2f} cm ({why})'), push
