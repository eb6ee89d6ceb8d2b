"""What the evaluation's planner is told: the world through a detector model and the tracker.

``--perception`` names it (:func:`perception_from_spec`): ``truth`` (the world's true centres, the
figures of docs/evaluation.md), ``camera`` (harvester_sim_node's camera and detector model of
``config/harvester_sim.yaml``) or ``noise:SIGMA[:PERSISTENT[:DROP]]`` (the truth with Gaussian
errors of SIGMA m per axis in every frame, PERSISTENT m per fruit, DROP the probability a fruit is
missing from a frame). The same detector model and tracker serve harvester_sim_node and
planner_node over ROS; here they run in process: ``frames`` frames at the detection rate before
the pick, fused by :class:`~iprompt_ros.perception.tracker.FruitTracker`, and the plan made on the
fused estimates; during a closed-loop pick each check's frame goes through the same tracker.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from iprompt_ros.config.params import TrackingParams
from iprompt_ros.errors import TargetError
from iprompt_ros.perception.camera import Camera
from iprompt_ros.perception.detections import Detections, largest_sigma
from iprompt_ros.perception.detector import DetectorModel, detector_model
from iprompt_ros.perception.params import DetectorParams
from iprompt_ros.perception.tracker import FruitTracker
from iprompt_ros.planning.scene import Scene
from iprompt_ros.sim.camera import observe
from iprompt_ros.sim.params import SimParams
from iprompt_ros.sim.world import World


class NotDetectedError(TargetError):
    """The target was not among what the planner was told (hidden, missed, or too unsure)."""


@dataclass
class Perception:
    """How the planner perceives a pick.

    Attributes
    ----------
    detector : DetectorParams
        The detector model's parameters (``source`` names the model).
    cameras : list of Camera
        The views the ``camera`` model renders (empty for the others).
    tracking : TrackingParams
    frames : int
        Frames fused before the pick is planned, at least.
    max_frames : int
        ... and while the target is less sure than ``tracking.max_target_sigma``, more frames, up
        to this many: the picker waits, as planner_node does (an unsure fruit is no target).
    period : float
        Seconds between two frames (the detection rate's).
    seed : int
        Added to the detector's seed per pick, so that picks differ and a pick repeats.
    label : str
        How the run names it (``--perception``'s spec).
    model_factory : callable, optional
        ``model_factory(seed)`` returns the detector model of a pick: one's own (any callable
        ``Observation -> Detections``; with ``needs_frame = True`` it is given the rendered
        frames). Default: :func:`~iprompt_ros.perception.detector.detector_model` of ``detector``.
    """

    detector: DetectorParams
    cameras: list[Camera]
    tracking: TrackingParams
    frames: int = 5
    period: float = 0.1
    max_frames: int = 30
    seed: int = 0
    label: str = 'truth'
    model_factory: Callable[[int], DetectorModel] | None = None
    #: frames looked at before the pick (``frames`` or more)
    looked: int = field(init=False, default=0)
    tracker: FruitTracker = field(init=False, default=None)  # type: ignore[assignment]
    model: DetectorModel = field(init=False, default=None)  # type: ignore[assignment]

    def start(self, seed: int) -> None:
        """Begin a pick: a new tracker, and the detector model seeded for it."""
        self.tracker = FruitTracker(self.tracking)
        seed = self.detector.seed + self.seed + seed
        self.model = (self.model_factory(seed) if self.model_factory is not None
                      else detector_model(self.detector, seed))

    def look(self, world: World, stamp: float, frame_id: str) -> Detections:
        """Detect one frame of ``world`` at ``stamp`` and fuse it; return the fused estimates."""
        cameras = self.cameras if getattr(self.model, 'needs_frame', False) else ()
        self.tracker.update(self.model(observe(world, stamp, frame_id, cameras)))
        return self.tracker.estimates()


def perception_from_spec(spec: str, sim: SimParams, tracking: TrackingParams,
                         frames: int = 5, period: float = 0.1) -> Perception | None:
    """Return the perception ``--perception`` names; None for ``truth`` (the scene itself).

    ValueError with the reason for a spec it cannot read.
    """
    name, _, rest = spec.partition(':')
    detector = sim.detector
    if name == 'truth' and not rest:
        return None
    if name == 'camera' and not rest:
        return Perception(dataclasses.replace(detector, source='camera'),
                          Camera.views(sim.camera), tracking, frames, period, label=spec)
    if name == 'noise':
        try:
            values = [float(v) for v in rest.split(':')] if rest else [detector.noise_sigma]
        except ValueError:
            values = []
        if not 1 <= len(values) <= 3 or not all(np.isfinite(values)) or min(values) < 0:
            raise ValueError(f'--perception {spec!r}: give noise:SIGMA[:PERSISTENT[:DROP]], '
                             'finite and >= 0')
        sigma, persistent, drop = (values + [0.0, 0.0])[:3]
        if drop >= 1.0:
            raise ValueError(f'--perception {spec!r}: DROP must be below 1')
        return Perception(dataclasses.replace(detector, source='noise', noise_sigma=sigma,
                                              noise_persistent=persistent, noise_drop=drop),
                          [], tracking, frames, period, label=spec)
    raise ValueError(f'--perception {spec!r}: one of truth, camera, noise:SIGMA[:PERSISTENT'
                     '[:DROP]]')


def ros_arguments(perception: Perception | None) -> dict[str, list[str]]:
    """Return the ROS arguments per node that make a graph perceive as ``perception`` does.

    harvester_sim_node detects with the same detector model (``detector.source`` and its noise
    figures), planner_node fuses its Detection3DArray with the same tracker
    (``detections_input: detection3d``). None (the truth): none.
    """
    if perception is None:
        return {}
    d = perception.detector
    sim = ['-p', f'detector.source:={d.source}']
    if d.source == 'noise':
        sim += ['-p', f'detector.noise_sigma:={d.noise_sigma!r}',
                '-p', f'detector.noise_persistent:={d.noise_persistent!r}',
                '-p', f'detector.noise_drop:={d.noise_drop!r}']
    return {'harvester_sim_node': sim, 'planner_node': ['-p', 'detections_input:=detection3d']}


def perceived_scene(perception: Perception, world: World, scene: Scene, target_id: str,
                    seed: int) -> tuple[Scene, str]:
    """Return the scene the planner is told before the pick, and the target's name in it.

    ``perception.frames`` frames of the world as it stands (the arm at its start), fused, and more
    while the target is unsure (up to ``max_frames``). The
    target is the fused estimate that came from the world's ``target_id`` (bookkeeping of the
    evaluation: which fruit the picker was sent for); NotDetectedError when there is none, or when
    its estimate is less sure than ``tracking.max_target_sigma``.
    """
    perception.start(seed)
    index, limit = scene.index(target_id), perception.tracking.max_target_sigma
    for k in range(max(perception.frames, perception.max_frames)):
        estimates = perception.look(world, k * perception.period, scene.frame_id)
        found = [i for i in range(len(estimates)) if estimates.truth[i] == index]
        sigma = float(largest_sigma(estimates.covariances[found[0]])) if found else math.inf
        if k + 1 >= perception.frames and sigma <= limit:
            break
    frames = perception.looked = k + 1
    if not found:
        raise NotDetectedError(f'target {target_id!r} not detected in {frames} frames')
    name = estimates.ids[found[0]]
    if not estimates.ripe[found[0]]:
        raise NotDetectedError(f'target {target_id!r} detected, but as unripe')
    if sigma > limit:
        raise NotDetectedError(f'target {target_id!r} too unsure to pick: sigma {sigma * 1e3:.1f} '
                               f'mm > tracking.max_target_sigma '
                               f'{perception.tracking.max_target_sigma * 1e3:.1f} mm')
    return estimates.to_scene(scene.table_top_z, scene.name), name
