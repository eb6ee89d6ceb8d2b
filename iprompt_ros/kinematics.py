"""SCARA PRR kinematics: forward, analytic inverse, Jacobian, joint limits and time scaling.

Joint vector ``q = (z, theta_1, theta_2)``: the prismatic z joint, then the shoulder and elbow
revolute
joints about k. With ``L2 = link2_length + gripper_length`` and ``b = base_offset``::

    x = b_x + l1 cos(theta_1) + L2 cos(theta_1 + theta_2)
    y = b_y + l1 sin(theta_1) + L2 sin(theta_1 + theta_2)
    z = b_z + z

Every function works on a batch of points, shape (n, 3), so a whole path converts in one call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from iprompt_ros.errors import ShapeError, WorkspaceError
from iprompt_ros.params import ArmParams


def _points(name: str, value: np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 3:
        raise ShapeError(f'{name} must have shape (n, 3) or (3,), got {np.shape(value)}')
    return array


class ScaraKinematics:
    """Kinematics of the SCARA PRR arm described by ``ArmParams``."""

    def __init__(self, arm: ArmParams) -> None:
        self.arm = arm
        self.l1 = arm.link1_length
        self.l2 = arm.link2_length + arm.gripper_length
        self.base = np.asarray(arm.base_offset)
        self.lower = np.asarray(arm.position_min)
        self.upper = np.asarray(arm.position_max)
        self.velocity_max = np.asarray(arm.velocity_max)
        self.acceleration_max = np.asarray(arm.acceleration_max)
        self._centre1 = 0.5 * (self.lower[1] + self.upper[1])

    # -- position ---------------------------------------------------------------------------------
    def forward(self, q: np.ndarray) -> np.ndarray:
        """Gripper-frame positions of joint vectors ``q (n, 3)`` (or ``(3,)``), shape (n, 3)."""
        q = _points('q', q)
        t1, t12 = q[:, 1], q[:, 1] + q[:, 2]
        return np.stack([self.base[0] + self.l1 * np.cos(t1) + self.l2 * np.cos(t12),
                         self.base[1] + self.l1 * np.sin(t1) + self.l2 * np.sin(t12),
                         self.base[2] + q[:, 0]], axis=1)

    def _cos_elbow(self, points: np.ndarray) -> np.ndarray:
        dx, dy = points[:, 0] - self.base[0], points[:, 1] - self.base[1]
        return (dx * dx + dy * dy - self.l1 ** 2 - self.l2 ** 2) / (2.0 * self.l1 * self.l2)

    def inverse(self, points: np.ndarray, elbow: int | None = None) -> np.ndarray:
        """Joint vectors reaching ``points (n, 3)`` on one elbow branch, shape (n, 3).

        The branch (``elbow`` = +1: theta_2 >= 0, -1: theta_2 <= 0; default ``arm.elbow``) is the
        same for every point, so a path never flips its elbow half-way. theta_1 is unwrapped along
        the batch and shifted into the 2 pi window centred on its joint range. Joint limits are not
        applied here.

        Raises
        ------
        WorkspaceError
            A point is out of the arm's planar reach (outside the annulus |l1 - L2| .. l1 + L2).
        """
        points = _points('points', points)
        elbow = self.arm.elbow if elbow is None else elbow
        dx, dy = points[:, 0] - self.base[0], points[:, 1] - self.base[1]
        cos2 = (dx * dx + dy * dy - self.l1 ** 2 - self.l2 ** 2) / (2.0 * self.l1 * self.l2)
        if not np.abs(cos2).max(initial=0.0) <= 1.0 + 1e-12:       # NaN fails too
            i = int(np.flatnonzero(~(np.abs(cos2) <= 1.0 + 1e-12))[0])
            raise WorkspaceError(f'point #{i} {points[i].tolist()} is out of the arm\'s reach '
                                 f'(radius {self.l1 + self.l2:.4f} m about the shoulder)')
        cos2 = np.clip(cos2, -1.0, 1.0)
        sin2 = elbow * np.sqrt(1.0 - cos2 * cos2)
        q = np.empty_like(points)
        q[:, 0] = points[:, 2] - self.base[2]
        q[:, 2] = np.arctan2(sin2, cos2)
        theta1 = np.arctan2(dy, dx) - np.arctan2(self.l2 * sin2, self.l1 + self.l2 * cos2)
        # Into the 2 pi window centred on the joint range: continuous along any path that stays
        # within the limits (the window's edges lie outside a range narrower than 2 pi).
        q[:, 1] = self._centre1 + (theta1 - self._centre1 + np.pi) % (2.0 * np.pi) - np.pi
        return q

    def within_limits(self, q: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
        """Whether each joint vector of ``q (n, 3)`` lies within the position limits, shape.

        (n,).
        """
        q = _points('q', q)
        return np.all((q >= self.lower - tolerance) & (q <= self.upper + tolerance), axis=1)

    def reachable(self, points: np.ndarray, elbow: int | None = None) -> np.ndarray:
        """Whether each point has an IK solution within the joint limits on the branch, shape.

        (n,).
        """
        points = _points('points', points)
        ok = np.abs(self._cos_elbow(points)) <= 1.0
        result = np.zeros(len(points), dtype=bool)
        result[ok] = self.within_limits(self.inverse(points[ok], elbow))
        return result

    def check_reachable(self, points: np.ndarray, names: Sequence[str], elbow: int | None = None
                        ) -> np.ndarray:
        """IK of points that must be reached exactly, shape (n, 3).

        WorkspaceError naming the first point out of reach or needing joints outside the limits.
        """
        points = _points('points', points)
        ok = np.abs(self._cos_elbow(points)) <= 1.0
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise WorkspaceError(
                f'{names[i]} {points[i].tolist()} is outside the arm\'s workspace '
                f'(reach {self.l1 + self.l2:.4f} m about the shoulder)'
            )
        q = self.inverse(points, elbow)
        inside = self.within_limits(q)
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            raise WorkspaceError(
                f'{names[i]} {points[i].tolist()} needs joints {np.round(q[i], 4).tolist()}, '
                f'outside the limits {self.lower.tolist()} .. {self.upper.tolist()}'
            )
        return q

    def clip(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clip ``q (n, 3)`` to the position limits.

        Returns the clipped copy and which rows changed.
        """
        q = _points('q', q)
        clipped = np.clip(q, self.lower, self.upper)
        return clipped, np.any(clipped != q, axis=1)

    # -- velocity ---------------------------------------------------------------------------------
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d(x, y, z)/d(z, theta_1, theta_2) at each ``q (n, 3)``, shape (n, 3, 3)."""
        q = _points('q', q)
        t1, t12 = q[:, 1], q[:, 1] + q[:, 2]
        s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12)
        jac = np.zeros((len(q), 3, 3))
        jac[:, 0, 1] = -self.l1 * s1 - self.l2 * s12
        jac[:, 0, 2] = -self.l2 * s12
        jac[:, 1, 1] = self.l1 * c1 + self.l2 * c12
        jac[:, 1, 2] = self.l2 * c12
        jac[:, 2, 0] = 1.0
        return jac

    def cartesian_speed(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """|J(q) qd|, shape (n,): the gripper's speed at joints ``q (n, 3)`` moving at ``qd``.

        The two links' velocities are l1 theta_1' and L2 (theta_1' + theta_2'), theta_2 apart, so
        no Jacobian is built: the timing evaluates this on every plan.
        """
        q, qd = _points('q', q), _points('qd', qd)
        w1, w12 = qd[:, 1], qd[:, 1] + qd[:, 2]
        planar = (
            (self.l1 * w1) ** 2
            + (self.l2 * w12) ** 2
            + 2.0 * self.l1 * self.l2 * w1 * w12 * np.cos(q[:, 2])
        )
        return np.sqrt(np.maximum(planar, 0.0) + qd[:, 0] ** 2)


@dataclass(frozen=True)
class TimedJointPath:
    """A joint path with its time-scaled timing.

    Attributes
    ----------
    times : array, shape (n,)
        Seconds from the start, after scaling.
    positions, velocities, accelerations : array, shape (n, 3)
        Joint positions and their derivatives on the scaled timing.
    scales : tuple of float
        Factor (>= 1) by which each segment's nominal timing was slowed so the limits hold.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    scales: tuple[float, ...]


class Differences:
    """Finite-difference operators of a sample grid cut into segments, built once per grid.

    ``velocity @ q`` and ``acceleration @ q`` give the first and second derivatives of ``q (n,
    3)``: central differences inside a segment, one-sided at its ends (the neighbouring value for
    the second derivative), and never across two segments: MP1 and MP2 meet at p_bs in position
    only. As matrices, a whole path is differentiated by two products, which the planner does on
    every plan.

    Parameters
    ----------
    times : array, shape (n,)
        Strictly increasing sample times.
    segments : list of slice
        Consecutive index ranges covering 0..n.
    """

    def __init__(self, times: np.ndarray, segments: list[slice] | None = None) -> None:
        times = np.asarray(times, dtype=float)
        n = len(times)
        if times.ndim != 1 or n < 1:
            raise ShapeError(f'times must have shape (n,), n >= 1, got {times.shape}')
        if n > 1 and not np.diff(times).min() > 0:
            raise ShapeError('times must be strictly increasing')
        bounds = [seg.indices(n)[:2] for seg in (segments or [slice(0, n)])]
        if (
            bounds[0][0] != 0
            or bounds[-1][1] != n
            or any(hi != lo for (_, hi), (lo, _) in zip(bounds, bounds[1:]))
            or any(lo >= hi for lo, hi in bounds)
        ):
            raise ShapeError(f'segments must cover 0..{n} one after another, got {segments}')
        self.times = times
        self.steps = np.diff(times)
        self.starts = np.array([lo for lo, _ in bounds])
        self.lengths = np.array([hi - lo for lo, hi in bounds])
        velocity = np.zeros((n, n))
        acceleration = np.zeros((n, n))
        for lo, hi in bounds:
            for i in range(lo, hi):
                if hi - lo < 2:
                    continue
                left, right = max(i - 1, lo), min(i + 1, hi - 1)
                velocity[i, right] += 1.0 / (times[right] - times[left])
                velocity[i, left] -= 1.0 / (times[right] - times[left])
                if hi - lo < 3:
                    continue
                # ends take their neighbour's second difference
                c = min(max(i, lo + 1), hi - 2)
                h0, h1 = times[c] - times[c - 1], times[c + 1] - times[c]
                acceleration[i, c - 1] += 2.0 / (h0 * (h0 + h1))
                acceleration[i, c] -= 2.0 / (h0 * h1)
                acceleration[i, c + 1] += 2.0 / (h1 * (h0 + h1))
        self.velocity, self.acceleration = velocity, acceleration


def time_scale(
    times: np.ndarray,
    q: np.ndarray,
    velocity_max: np.ndarray,
    acceleration_max: np.ndarray,
    segments: list[slice] | None = None,
    differences: Differences | None = None,
) -> TimedJointPath:
    """Stretch each segment of a joint path so that the velocity and acceleration limits hold.

    Temporal scaling of the phase (Sect. IV-B): with t' = s t, velocities scale by 1/s and
    accelerations by 1/s^2, so s = max(1, max|q'| / v_max, sqrt(max|q''| / a_max)). Each segment
    gets its own s (MP1's reach is long and gentle, MP2's push short and brisk), derivatives are
    taken within a segment (:class:`Differences`), and the interval from one segment to the next is
    stretched with the first one's factor.

    Parameters
    ----------
    times : array, shape (n,)
        Nominal, strictly increasing times.
    q : array, shape (n, 3)
        Joint positions.
    velocity_max, acceleration_max : array, shape (3,)
    segments : list of slice, optional
        Consecutive index ranges covering the path, each scaled on its own; default the whole path.
    differences : Differences, optional
        Operators already built for ``times`` and ``segments`` (a planner reuses them).
    """
    q = np.asarray(q, dtype=float)
    ops = differences if differences is not None else Differences(times, segments)
    if q.shape != (len(ops.times), 3):
        raise ShapeError(f'q must have shape ({len(ops.times)}, 3), got {q.shape}')
    velocities = ops.velocity @ q
    accelerations = ops.acceleration @ q
    # Per sample the factor its own derivatives need, then the largest of each segment.
    need = np.maximum((np.abs(velocities) / velocity_max).max(axis=1),
                      np.sqrt((np.abs(accelerations) / acceleration_max).max(axis=1)))
    scales = np.maximum(1.0, np.maximum.reduceat(need, ops.starts))
    per_sample = np.repeat(scales, ops.lengths)
    scaled = ops.times[0] + np.concatenate([[0.0], np.cumsum(ops.steps * per_sample[:-1])])
    return TimedJointPath(times=scaled, positions=q, velocities=velocities / per_sample[:, None],
                          accelerations=accelerations / (per_sample ** 2)[:, None],
                          scales=tuple(scales.tolist()))
