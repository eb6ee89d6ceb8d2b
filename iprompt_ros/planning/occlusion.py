"""Which fruits are in the way: the volume the funnel sweeps on its final approach, what enters it.

The paper decides occlusion from the cluster (fruits within ``sip.cluster_radius`` of the target),
the bottom subset S_d (below the target and |d . i| <= r_g_max) and one fruit per level
(SubsetOPT). On clusters it was not tuned on, those rules both miss fruits that the funnel swallows
(a fruit across the row, |d . j| small but |d . i| > r_g_max is never in S_d even when it hangs in
the funnel's column; a fruit 6 cm below the target lies outside the 5 cm cluster) and push fruits
that were never in the way.

Here the test is the geometry itself. On its final approach the funnel rises vertically from p_bs
(``promp.approach_offset`` under the target) to the target p_ts. Its opening, of radius r_g_max, is
its widest part, so it sweeps a vertical cylinder of radius r_g_max about the target's vertical. A
fruit is in the way when its centre lies in that cylinder, grown by a margin, anywhere from p_bs up
to the target's level (the rising opening swallows it; a fruit whose centre stays outside is only
nudged); a stem is in the way when its part between its fruit's altitude and the target's comes
within r_g_max of the target's vertical (the rim catches it and drags the fruit in). Fruits above
the target's level are not: the funnel stops at the target.

Arrays: points are (n, 3) in the arm base frame (i along the row, j across it, k up), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SweptVolume:
    """The vertical column of the funnel's final approach.

    Attributes
    ----------
    axis : array, shape (2,)
        x, y of the target's vertical (the funnel's axis).
    z_low, z_high : float
        Altitudes of p_bs and of the target p_ts (m).
    radius : float
        r_g_max, the opening's radius (m).
    """

    axis: np.ndarray
    z_low: float
    z_high: float
    radius: float

    @classmethod
    def of_target(cls, target: np.ndarray, approach_offset: float, opening_radius: float
                  ) -> 'SweptVolume':
        """Return the column under ``target (3,)``, from ``approach_offset`` below it up to it."""
        target = np.asarray(target, dtype=float)
        return cls(axis=target[:2].copy(), z_low=float(target[2] - approach_offset),
                   z_high=float(target[2]), radius=float(opening_radius))

    def horizontal_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point ``(..., 3)`` from the axis, shape ``(...)``."""
        offset = np.asarray(points, dtype=float)[..., :2] - self.axis
        return np.hypot(offset[..., 0], offset[..., 1])

    def fruit_intrudes(
        self, points: np.ndarray, margin: float | np.ndarray, level_tolerance: float = 0.0
    ) -> np.ndarray:
        """Whether fruit centres ``points (..., 3)`` lie in the column; shape ``(...)``.

        In the column: within its radius plus ``margin`` (one, or one per point, shape ``(...)``)
        of the axis, between p_bs and ``level_tolerance`` above the target's level.

        The centre is what counts: a fruit whose centre the rising rim passes outside the opening
        is nudged aside, not swallowed (measured on the tuning clusters without pushing: of fruits
        crossed 2.5-3 cm from the axis 34 % were swallowed, 3-3.5 cm 3 %, beyond 3.5 cm none).
        """
        points = np.asarray(points, dtype=float)
        z = points[..., 2]
        near = self.horizontal_distance(points) < self.radius + margin
        return near & (z > self.z_low) & (z <= self.z_high + level_tolerance)

    def stem_intrudes(self, fruits: np.ndarray, roots: np.ndarray, margin: float) -> np.ndarray:
        """Whether the stems from ``fruits (..., 3)`` to ``roots (..., 3)`` enter the column.

        They enter it when they come within the column's radius plus ``margin`` of the axis, along
        their part below the target; shape ``(...)``.

        Only a stem of a fruit below the target counts: above it, the funnel never rises. The
        horizontal distance along the segment is a quadratic in its parameter, minimised in closed
        form.
        """
        fruits, roots = np.asarray(fruits, dtype=float), np.asarray(roots, dtype=float)
        stem = roots - fruits
        rise = stem[..., 2]
        below = fruits[..., 2] < self.z_high
        climbing = rise > 0
        s_max = np.ones_like(rise)
        np.divide(self.z_high - fruits[..., 2], rise, out=s_max, where=climbing)
        s_max = np.clip(s_max, 0.0, 1.0)
        offset = fruits[..., :2] - self.axis
        horizontal = stem[..., :2]
        denom = (horizontal * horizontal).sum(axis=-1)
        s = np.zeros_like(denom)
        np.divide(-(offset * horizontal).sum(axis=-1), denom, out=s, where=denom > 0)
        s = np.minimum(np.maximum(s, 0.0), s_max)
        closest = offset + s[..., None] * horizontal
        return below & (np.hypot(closest[..., 0], closest[..., 1]) < self.radius + margin)


def rotate_about_roots(stems: np.ndarray, axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation of ``stems (k, 3)`` about ``axes (k, 3)`` by each of ``angles (m,)``.

    The axes are unit vectors.

    Returns shape (k, m, 3): stem k turned by angle m. A stem keeps its length: a fruit on it stays
    on the sphere about its root.
    """
    cos, sin = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    v, a = stems[:, None, :], axes[:, None, :]
    cross = np.cross(a, v)
    dot = (a * v).sum(axis=-1, keepdims=True)
    return v * cos + cross * sin + a * dot * (1.0 - cos)


def swallowed(path: np.ndarray, fruits: np.ndarray, radius: float) -> np.ndarray:
    """Whether the funnel's opening, moving along ``path (..., s, 3)``, rises past each fruit.

    It does when it rises past a fruit's centre within ``radius`` of it horizontally: the fruit
    then enters the funnel through its opening (or is caught by the rim), whatever pushes follow.
    Shape ``(..., m)`` for ``fruits (m, 3)``.

    The opening swallows from below: a fruit is at risk only where the opening's altitude goes from
    below the fruit's centre to at or above it. Between two samples the path is taken as straight.
    """
    path = np.asarray(path, dtype=float)
    fruits = np.asarray(fruits, dtype=float)
    if fruits.size == 0:
        return np.zeros(path.shape[:-2] + (0,), dtype=bool)
    a, b = path[..., :-1, None, :], path[..., 1:, None, :]          # (..., s - 1, 1, 3)
    za, zb, zf = a[..., 2], b[..., 2], fruits[:, 2]                 # (..., s - 1, 1) and (m,)
    rising = (za < zf) & (zb >= zf)                                 # (..., s - 1, m)
    with np.errstate(divide='ignore', invalid='ignore'):
        s = np.where(rising, (zf - za) / (zb - za), 0.0)
    crossing = a[..., :2] + s[..., None] * (b[..., :2] - a[..., :2])
    distance = np.linalg.norm(crossing - fruits[:, :2], axis=-1)
    return (rising & (distance < radius)).any(axis=-2)
