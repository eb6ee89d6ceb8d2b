"""What SIP decides, and the geometry its strategies share.

:class:`Push` (a neighbour moved along u_p by d_theta), :class:`Passage` (a gap the funnel rises
through), :class:`Decision` (why a neighbour is or is not pushed) and :class:`SIPResult`; the stem
arithmetic (:func:`pushed_pose`, :func:`stem_occludes`); the target's index and SIP's subsets C_p,
S_d, S_p and S_t (:func:`subsets`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iprompt_ros.config.params import SIPParams
from iprompt_ros.errors import TargetError
from iprompt_ros.planning.scene import Scene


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


def cross(a: Vector, b: Vector) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a: Vector, b: Vector) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def rotate(vector: Vector, axis: Vector, angle: float) -> Vector:
    """Rodrigues' rotation of ``vector`` about the unit ``axis`` by ``angle`` (rad)."""
    cos, sin = math.cos(angle), math.sin(angle)
    c = cross(axis, vector)
    k = dot(axis, vector) * (1.0 - cos)
    return (vector[0] * cos + c[0] * sin + axis[0] * k, vector[1] * cos + c[1] * sin + axis[1] * k,
            vector[2] * cos + c[2] * sin + axis[2] * k)


def swung(position: Vector, root: Vector, direction: Vector, d_theta: float) -> Vector:
    stem = (position[0] - root[0], position[1] - root[1], position[2] - root[2])
    axis = cross(stem, direction)
    norm = math.sqrt(dot(axis, axis))
    turned = rotate(stem, (axis[0] / norm, axis[1] / norm, axis[2] / norm), d_theta)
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
    return np.array(swung(as_tuple(position), as_tuple(root), as_tuple(direction), d_theta))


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


def level_groups(heights: list[float], tolerance: float) -> list[list[int]]:
    """Split indices of ascending ``heights`` into groups at quasi-equal level.

    A group holds the indices within ``tolerance`` of its lowest member.
    """
    groups: list[list[int]] = []
    for i, height in enumerate(heights):
        if groups and height - heights[groups[-1][0]] <= tolerance:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def target_index(scene: Scene, target_id: str) -> int:
    if target_id not in scene:
        raise TargetError(f'target {target_id!r} is not in the scene (fruits: '
                          f'{", ".join(scene.ids[:10])}{", ..." if len(scene) > 10 else ""})')
    g_index = scene.index(target_id)
    if not scene.ripe[g_index]:
        raise TargetError(f'target {target_id!r} is not ripe')
    return g_index


def subsets(scene: Scene, g_index: int, sip: SIPParams,
            r_g: float) -> tuple[list[tuple[int, list[float]]], list[int], list[int], list[int]]:
    """C_p (index and offset d, nearest first) and the subsets S_d (lowest first), S_p, S_t."""
    target = scene.positions[g_index]
    found = [i for i in scene.neighbours(target, sip.cluster_radius) if i != g_index]
    offsets = (scene.positions[found] - target).tolist()
    cluster = sorted(zip(found, offsets), key=lambda item: dot(item[1], item[1]))
    bottom, plane, top = [], [], []
    for i, (dx, _, dz) in cluster:
        if abs(dx) > r_g:
            continue
        (
            bottom if dz < -sip.level_tolerance else top if dz > sip.level_tolerance else plane
        ).append(i)
    bottom.sort(key=lambda i: scene.positions[i, 2])
    return cluster, bottom, plane, top
