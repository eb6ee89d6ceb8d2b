"""The simulated RGB-D camera: frames rendered by pybullet, headless, shown to a detector.

pybullet's TinyRenderer (``ER_TINY_RENDERER``, CPU, no display) renders colour, the depth buffer
and a segmentation mask of (body, link) per pixel. The depth buffer is OpenGL's non-linear one:
``z = far near / (far - (far - near) d)`` turns it into the optical-frame depth. A pixel belongs to
a fruit when its segmentation names the fruit's body and its fruit link (not its stem); the arm,
the stems and the table hide what is behind them as they would from a real camera.

Rendering costs (this project's 2-core machine, a dozen fruits and a table: 3.4 ms at 160x120,
11 ms at 320x240, 61 ms at 640x480), so a frame is rendered only when a detection needs one, and
for the detector only the window its fruits can show in.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
import pybullet as p

from iprompt_ros.perception.camera import Camera
from iprompt_ros.perception.detections import Frame, Observation
from iprompt_ros.sim.fruits import FRUIT_LINK
from iprompt_ros.sim.world import World

#: The segmentation value's link part starts at this bit (pybullet: uid + ((link + 1) << 24)).
_LINK_SHIFT = 24


#: Pixels kept around a fruit's image box when only the fruits' window is rendered.
WINDOW_MARGIN = 2.0


def _matrices(camera: Camera, window: tuple[int, int, int, int] | None = None
              ) -> tuple[list[float], list[float]]:
    """Return pybullet's view and projection matrices (OpenGL, column-major) of ``camera``.

    ``window`` ``(left, top, width, height)`` (px) narrows the frustum to that part of the image
    (an off-axis projection): the same rays, fewer pixels.
    """
    forward, down = camera.rotation[:, 2], camera.rotation[:, 1]
    view = p.computeViewMatrix(camera.position.tolist(), (camera.position + forward).tolist(),
                               (-down).tolist())
    left, top, width, height = window or (0, 0, camera.width, camera.height)
    scale = camera.near / camera.focal
    projection = p.computeProjectionMatrix(
        (left - 0.5 * camera.width) * scale, (left + width - 0.5 * camera.width) * scale,
        (0.5 * camera.height - top - height) * scale, (0.5 * camera.height - top) * scale,
        camera.near, camera.far)
    return view, projection


def rendered(camera: Camera) -> Camera:
    """Return ``camera`` with the principal point of TinyRenderer's images.

    Measured, with noiseless depth: the rasterizer's image centre lies half a pixel right of and
    half a pixel above the geometric one; back-projected with the geometric centre, fruits came
    out 0.8 mm off across the ray, with it 0.06 mm.
    """
    return dataclasses.replace(camera, principal=(0.5 * camera.width + 0.5,
                                                  0.5 * camera.height - 0.5))


def fruit_window(world: World, camera: Camera) -> tuple[int, int, int, int]:
    """Return the part of ``camera``'s image the hanging fruits can show in, ``(l, t, w, h)``.

    The union of their spheres' image boxes, clipped to the image; ``w`` or ``h`` is 0 when no
    fruit is in view.
    """
    fruits = world.fruits
    positions = fruits.positions() if fruits is not None else np.zeros((0, 3))
    positions = positions[np.isfinite(positions).all(axis=1)]
    boxes = camera.bounds(positions, world.sim.fruit.radius, WINDOW_MARGIN)
    boxes = boxes[np.isfinite(boxes).all(axis=1)]
    if not len(boxes):
        return 0, 0, 0, 0
    left = int(np.clip(math.floor(boxes[:, 0].min()), 0, camera.width))
    top = int(np.clip(math.floor(boxes[:, 1].min()), 0, camera.height))
    right = int(np.clip(math.ceil(boxes[:, 2].max()), 0, camera.width))
    bottom = int(np.clip(math.ceil(boxes[:, 3].max()), 0, camera.height))
    return left, top, max(right - left, 0), max(bottom - top, 0)


def render(world: World, camera: Camera, rgb: bool = False, whole: bool = False) -> Frame:
    """Render ``camera``'s frame of ``world``: depth (m, NaN beyond ``far``) and fruit labels.

    ``labels`` holds each pixel's fruit index in ``world.fruits`` (-1: not a fruit); ``rgb`` keeps
    the colour image too. Without ``rgb`` or ``whole``, only the window the fruits can show in is
    rendered (:func:`fruit_window`), and the frame's camera is that window's: a detector sees the
    same fruit pixels, and TinyRenderer, whose cost grows with the pixels it fills (a table top
    across the view took 18 of 30 ms at 320x240), fills a fraction of them.
    """
    full = rendered(camera)
    window = None if rgb or whole else fruit_window(world, camera)
    if window is not None and (window[2] == 0 or window[3] == 0):
        return Frame(full.window(0, 0, 0, 0), np.zeros((0, 0)), np.zeros((0, 0), dtype=int))
    left, top, width, height = window or (0, 0, camera.width, camera.height)
    view, projection = _matrices(camera, window)
    flags = p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
    _, _, colour, buffer, segmentation = p.getCameraImage(
        width, height, view, projection, renderer=p.ER_TINY_RENDERER, flags=flags,
        physicsClientId=world.client)
    buffer = np.asarray(buffer, dtype=float).reshape(height, width)
    near, far = camera.near, camera.far
    depth = far * near / (far - (far - near) * buffer)
    depth[buffer >= 1.0 - 1e-7] = math.nan
    segmentation = np.asarray(segmentation, dtype=np.int64).reshape(height, width)
    labels = np.full(segmentation.shape, -1, dtype=int)
    fruits = world.fruits
    if fruits is not None:
        valid = segmentation >= 0
        bodies = segmentation & ((1 << _LINK_SHIFT) - 1)
        links = (segmentation >> _LINK_SHIFT) - 1
        on_fruit = valid & (links == FRUIT_LINK)
        for body in np.unique(bodies[on_fruit]).tolist():
            index = fruits.fruit_index(int(body))
            if index is not None:
                labels[on_fruit & (bodies == body)] = index
    image = None
    if rgb:
        image = np.asarray(colour, dtype=np.uint8).reshape(height, width, 4)[..., :3]
    return Frame(full.window(left, top, width, height), depth, labels, image)


def observe(world: World, stamp: float, frame_id: str, cameras: Sequence[Camera] = (),
            rgb: bool = False) -> Observation:
    """Return what the world shows a detector at ``stamp``: the fruits, and a frame per camera.

    No fruits loaded: an empty observation.
    """
    fruits = world.fruits
    if fruits is None:
        return Observation((), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool),
                           world.sim.fruit.radius, stamp, frame_id)
    frames = tuple(render(world, camera, rgb) for camera in cameras)
    return Observation(tuple(fruits.scene.ids), fruits.positions(), fruits.scene.stem_roots,
                       np.asarray(fruits.scene.ripe, dtype=bool), world.sim.fruit.radius, stamp,
                       frame_id, frames)
