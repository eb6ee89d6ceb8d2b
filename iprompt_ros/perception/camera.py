"""A pinhole RGB-D camera: where it is, what a pixel sees, and a depth image back to points.

The optical frame is REP 103's camera optical frame: x right, y down, z forward along the optical
axis. Pixel ``(u, v)`` is column ``u``, row ``v``; its centre is at ``u + 0.5``. A depth image
holds each pixel's z in the optical frame (m), NaN where nothing was within ``far``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iprompt_ros.errors import ShapeError
from iprompt_ros.perception.params import CameraParams


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with square pixels.

    Attributes
    ----------
    position : array, shape (3,)
        Optical centre in the world (robot) frame (m).
    rotation : array, shape (3, 3)
        World-from-optical rotation: its columns are the optical x (right), y (down) and z
        (forward) axes in the world frame.
    width, height : int
        Image size (px).
    focal : float
        Focal length (px), the same for both axes.
    near, far : float
        The depths rendered (m).
    principal : tuple of float, optional
        The principal point ``(cx, cy)`` (px); default the image's centre.
    """

    position: np.ndarray
    rotation: np.ndarray
    width: int
    height: int
    focal: float
    near: float
    far: float
    principal: tuple[float, float] | None = None

    @classmethod
    def views(cls, params: CameraParams) -> list['Camera']:
        """Return the views ``params`` mount: each at its position, looking at its point."""
        positions = np.asarray(params.positions, dtype=float).reshape(-1, 3)
        targets = np.asarray(params.look_at, dtype=float).reshape(-1, 3)
        return [cls.looking(p, t, params) for p, t in zip(positions, targets)]

    @classmethod
    def looking(cls, position: np.ndarray, look_at: np.ndarray, params: CameraParams) -> 'Camera':
        """Return a camera of ``params``' image at ``position (3,)``, looking at ``look_at (3,)``.

        Its image's x axis is level (the world's +z is up in the image).
        """
        position = np.asarray(position, dtype=float)
        forward = np.asarray(look_at, dtype=float) - position
        if not np.linalg.norm(forward) > 1e-6:
            raise ShapeError('camera.look_at must differ from camera.position')
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        if not np.linalg.norm(right) > 1e-6:
            raise ShapeError('the camera may not look straight up or down (its image x axis is '
                             'taken level)')
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        focal = 0.5 * params.width / math.tan(math.radians(params.horizontal_fov) / 2.0)
        return cls(position, np.column_stack([right, down, forward]), params.width,
                   params.height, focal, params.near, params.far)

    def window(self, left: int, top: int, width: int, height: int) -> 'Camera':
        """Return the camera of this one's image window from column ``left``, row ``top``.

        The same optics: pixel ``(u, v)`` of the window is pixel ``(left + u, top + v)`` here.
        """
        cx, cy = self.centre
        return Camera(self.position, self.rotation, int(width), int(height), self.focal,
                      self.near, self.far, (cx - left, cy - top))

    def bounds(self, points: np.ndarray, radius: float, margin: float = 0.0) -> np.ndarray:
        """Return the pixel boxes of spheres of ``radius`` at ``points (n, 3)``, shape (n, 4).

        Each row is ``(u_min, v_min, u_max, v_max)`` (px, not clipped to the image): a box
        holding the sphere's image, grown by ``margin`` px; a NaN row for a sphere not wholly
        in front of the camera.
        """
        projected = self.project(points)
        z = projected[:, 2]
        with np.errstate(invalid='ignore'):
            ahead = z - radius > self.near
            # the image of a sphere at depth z spans at most f r / sqrt(z^2 - r^2) px about its
            # centre's; the disc f r / z would clip a sphere off the image's axis
            half = self.focal * radius / np.sqrt(np.where(ahead, z * z - radius * radius, 1.0))
        half = half * (1.0 + np.abs(projected[:, :2] - self.centre).max(axis=1) / self.focal)
        boxes = np.column_stack([projected[:, 0] - half, projected[:, 1] - half,
                                 projected[:, 0] + half, projected[:, 1] + half])
        boxes += np.array([-margin, -margin, margin, margin])
        boxes[~ahead] = np.nan
        return boxes

    @property
    def vertical_fov(self) -> float:
        """Vertical field of view (degrees)."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.focal))

    @property
    def centre(self) -> tuple[float, float]:
        """Principal point (px): ``principal``, or the image's centre."""
        return self.principal or (0.5 * self.width, 0.5 * self.height)

    def to_optical(self, points: np.ndarray) -> np.ndarray:
        """Return world ``points (n, 3)`` in the optical frame, shape (n, 3)."""
        return (np.asarray(points, dtype=float).reshape(-1, 3) - self.position) @ self.rotation

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Return optical-frame ``points (n, 3)`` in the world frame, shape (n, 3)."""
        return np.asarray(points, dtype=float).reshape(-1, 3) @ self.rotation.T + self.position

    def project(self, points: np.ndarray) -> np.ndarray:
        """Return the pixel ``(u, v)`` and depth z of world ``points (n, 3)``, shape (n, 3)."""
        optical = self.to_optical(points)
        cx, cy = self.centre
        z = optical[:, 2]
        with np.errstate(divide='ignore', invalid='ignore'):
            return np.column_stack([cx + self.focal * optical[:, 0] / z,
                                    cy + self.focal * optical[:, 1] / z, z])

    def back_project(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Return the world points of pixel centres ``(u, v)`` at depths ``depth``, shape (n, 3).

        ``u``, ``v`` are integer column and row indices (n,); ``depth`` their z (m).
        """
        cx, cy = self.centre
        z = np.asarray(depth, dtype=float)
        optical = np.column_stack([(np.asarray(u) + 0.5 - cx) * z / self.focal,
                                   (np.asarray(v) + 0.5 - cy) * z / self.focal, z])
        return self.to_world(optical)
