"""What a detector gives for one frame, and what the simulation shows it.

:class:`Observation` is the world at one instant as a detector model sees it: the fruits' true
centres, and the rendered frame where there is a camera. :class:`Detections` is the detector's
output, what vision_msgs/Detection3DArray carries: per detection a centre with its covariance,
ripe or unripe, a score, and the name the detector gave it. A detector's names say nothing about
which fruit is which from one frame to the next (:mod:`iprompt_ros.perception.tracker` follows
them).

A detector model is any callable ``Observation -> Detections``
(:mod:`iprompt_ros.perception.detector` has the package's three); harvester_sim_node and the
in-process evaluation call the same one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iprompt_ros.errors import ShapeError
from iprompt_ros.perception.camera import Camera
from iprompt_ros.planning.scene import Scene


def largest_sigma(covariances: np.ndarray) -> np.ndarray:
    """Return the largest standard deviation (m) of each covariance ``(..., 3, 3)``: ``(...)``."""
    return np.sqrt(np.maximum(np.linalg.eigvalsh(covariances)[..., -1], 0.0))


@dataclass(frozen=True)
class Frame:
    """One rendered camera frame.

    Attributes
    ----------
    camera : Camera
    depth : array, shape (height, width)
        Each pixel's z in the optical frame (m), NaN where nothing was within ``camera.far``.
    labels : array of int, shape (height, width)
        The index (in the observation's order) of the fruit each pixel shows, -1 for anything
        else (stems, the arm, the table).
    rgb : array of uint8, shape (height, width, 3), optional
        The colour image, when it was asked for.
    """

    camera: Camera
    depth: np.ndarray
    labels: np.ndarray
    rgb: np.ndarray | None = None


@dataclass(frozen=True)
class Observation:
    """The world at ``stamp`` as a detector model is shown it.

    Attributes
    ----------
    ids : tuple of str, length n
        The fruits' names in the scene (the detector does not report them: for bookkeeping).
    positions : array, shape (n, 3)
        True centres in ``frame_id`` (m); a NaN row is a fruit that was cut.
    stem_roots : array, shape (n, 3)
        Where each stem meets the table top (m).
    ripe : array of bool, shape (n,)
    radius : float
        The fruits' radius (m).
    stamp : float
        Seconds on the simulation's clock.
    frame_id : str
    frames : tuple of Frame
        The rendered frames, one per camera view, for detectors that look at them (empty: none
        rendered).
    """

    ids: tuple[str, ...]
    positions: np.ndarray
    stem_roots: np.ndarray
    ripe: np.ndarray
    radius: float
    stamp: float = 0.0
    frame_id: str = 'arm_base'
    frames: tuple[Frame, ...] = ()


@dataclass(frozen=True)
class Detections:
    """A detector's output for one frame.

    Attributes
    ----------
    ids : tuple of str, length n
        The detector's name of each detection (a track id where the detector tracks, else only
        an index in this frame).
    positions : array, shape (n, 3)
        Estimated centres (m).
    covariances : array, shape (n, 3, 3)
        Covariance of each centre (m^2), as the detector states it.
    ripe : array of bool, shape (n,)
    scores : array, shape (n,)
        Confidence in [0, 1].
    stem_roots : array, shape (n, 3)
        Where each detection's stem meets the table top (m).
    stamp : float
    frame_id : str
    truth : array of int, shape (n,)
        For evaluation only: the observed fruit each detection came from (-1: none). Nothing that
        plans may read it.
    views : array of int, shape (n,)
        The camera view each detection came from (0 with one view): a fruit is detected at most
        once per view, and may be once in each.
    """

    ids: tuple[str, ...]
    positions: np.ndarray
    covariances: np.ndarray
    ripe: np.ndarray
    scores: np.ndarray
    stem_roots: np.ndarray
    stamp: float = 0.0
    frame_id: str = 'arm_base'
    truth: np.ndarray = field(default=None)  # type: ignore[assignment]
    views: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.ids)
        shapes = {'positions': (n, 3), 'covariances': (n, 3, 3), 'ripe': (n,), 'scores': (n,),
                  'stem_roots': (n, 3)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ShapeError(f'detections: {name} must have shape {shape}, got '
                                 f'{np.shape(getattr(self, name))}')
        if self.truth is None:
            object.__setattr__(self, 'truth', np.full(n, -1, dtype=int))
        if self.views is None:
            object.__setattr__(self, 'views', np.zeros(n, dtype=int))

    def __len__(self) -> int:
        return len(self.ids)

    def take(self, rows: np.ndarray) -> 'Detections':
        """Return the detections ``rows`` (indices), in that order."""
        rows = np.asarray(rows, dtype=int)
        return Detections(tuple(self.ids[i] for i in rows), self.positions[rows],
                          self.covariances[rows], self.ripe[rows], self.scores[rows],
                          self.stem_roots[rows], self.stamp, self.frame_id, self.truth[rows],
                          self.views[rows])

    @classmethod
    def join(cls, parts: list['Detections'], stamp: float, frame_id: str) -> 'Detections':
        """Return the detections of several views as one, named ``view<k>_<id>``."""
        if not parts:
            return cls.empty(stamp, frame_id)
        return cls(tuple(f'view{k}_{i}' for k, p in enumerate(parts) for i in p.ids),
                   np.concatenate([p.positions for p in parts]).reshape(-1, 3),
                   np.concatenate([p.covariances for p in parts]).reshape(-1, 3, 3),
                   np.concatenate([p.ripe for p in parts]).astype(bool),
                   np.concatenate([p.scores for p in parts]),
                   np.concatenate([p.stem_roots for p in parts]).reshape(-1, 3), stamp, frame_id,
                   np.concatenate([p.truth for p in parts]).astype(int),
                   np.concatenate([np.full(len(p), k, dtype=int) for k, p in enumerate(parts)]))

    def to_scene(self, table_top_z: float, name: str = '') -> Scene:
        """Return the detections as a scene to plan on: its fruits named as detected.

        Stems from each detection's root; a centre pressed up against the table top (by a push)
        is taken just below it. SceneError when there is none.
        """
        positions = np.array(self.positions, dtype=float)
        positions[:, 2] = np.minimum(positions[:, 2], table_top_z - 1e-4)
        roots = np.array(self.stem_roots, dtype=float)
        roots[:, 2] = table_top_z
        return Scene(ids=tuple(self.ids), ripe=np.asarray(self.ripe, dtype=bool),
                     positions=positions, stem_roots=roots, table_top_z=table_top_z,
                     frame_id=self.frame_id, name=name,
                     sigmas=largest_sigma(self.covariances) if len(self) else None)

    @classmethod
    def empty(cls, stamp: float = 0.0, frame_id: str = 'arm_base') -> 'Detections':
        return cls((), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, dtype=bool),
                   np.zeros(0), np.zeros((0, 3)), stamp, frame_id)
