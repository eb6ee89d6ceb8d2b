"""Fruits followed over frames: per fruit one estimate, fused from its detections.

A detector's frame names nothing (its k-th detection is whatever it saw k-th), misses fruits, and
now and then calls an unripe fruit ripe. :class:`FruitTracker` keeps a track per fruit: a Kalman
filter of its centre under a random-walk model (a hanging fruit stays put but for a push, so its
covariance grows by ``process_noise^2`` per second between frames), the detections of a frame
assigned to the tracks by the least total Mahalanobis distance (``scipy.optimize.
linear_sum_assignment``; no pair beyond ``gate`` sigmas, or ``min_gate`` metres when the filter
is sure), and a vote on ripeness in log-odds. A track is reported once confirmed (``confirm``
detections), kept through ``forget_after`` seconds without one (a fruit the funnel hides keeps
its name), and never renamed: a frame without the target does not hand its name to another fruit.

Why a per-fruit Kalman filter and not a library tracker (filterpy, Stone Soup, norfair): the
fruits are few (tens), static but for pushes, and the detections carry their covariance; the
filter is twenty lines of numpy over scipy's assignment, with no dependency to install on a robot.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from iprompt_ros.config.params import TrackingParams
from iprompt_ros.perception.detections import Detections, largest_sigma

#: Cost of a pair beyond the gate: more than any number of pairs within it.
_BEYOND = 1e9

_EYE = np.eye(3)


@dataclass
class Track:
    """One fruit as the tracker knows it.

    Attributes
    ----------
    name : str
        Its name, kept for as long as the track lives.
    mean : array, shape (3,)
        Estimated centre (m).
    covariance : array, shape (3, 3)
        Its covariance (m^2).
    ripe_odds : float
        Log-odds that it is ripe, summed over its detections.
    root : array, shape (3,)
        Its stem's root, the mean of its detections'.
    hits : int
        Detections assigned to it.
    stamp : float
        When it was last detected.
    updated : float
        When its estimate was last brought forward in time.
    truth : int
        For evaluation only: the observed fruit of its last detection.
    """

    name: str
    mean: np.ndarray
    covariance: np.ndarray
    ripe_odds: float
    root: np.ndarray
    hits: int
    stamp: float
    updated: float
    truth: int = -1

    @property
    def ripe(self) -> bool:
        return self.ripe_odds > 0.0

    @property
    def sigma(self) -> float:
        """The largest standard deviation of the centre (m)."""
        return float(largest_sigma(self.covariance))


def distances(positions_a: np.ndarray, covariances_a: np.ndarray, positions_b: np.ndarray,
              covariances_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the Mahalanobis and Euclidean distances of every a to every b, each shape (n, k).

    Of ``positions_a (n, 3)`` with ``covariances_a (n, 3, 3)`` and ``positions_b (k, 3)`` with
    ``covariances_b (k, 3, 3)``: the offset measured against the sum of the two covariances.
    """
    offsets = positions_a[:, None, :] - positions_b[None, :, :]
    # a floor of 1e-12 m^2: two exact (zero) covariances would make the sum singular
    sums = covariances_a[:, None, :, :] + covariances_b[None, :, :, :] + np.eye(3) * 1e-12
    solved = np.linalg.solve(sums, offsets[..., None])[..., 0]
    mahalanobis = np.sqrt(np.maximum(np.einsum('ijk,ijk->ij', offsets, solved), 0.0))
    return mahalanobis, np.linalg.norm(offsets, axis=2)


def merged(detections: Detections, params: TrackingParams) -> Detections:
    """Return ``detections`` with those that are one fruit fused (information-weighted).

    Two detections are one fruit when they are within ``params.min_gate`` (m) and ``params.gate``
    sigmas of each other; groups are the connected ones. The fused one keeps the first's name,
    stem and class, the best score.
    """
    n = len(detections)
    if n < 2:
        return detections
    metres = np.linalg.norm(detections.positions[:, None] - detections.positions[None], axis=2)
    close = metres <= params.min_gate
    np.fill_diagonal(close, False)
    if not close.any():
        return detections
    mahalanobis, _ = distances(detections.positions, detections.covariances,
                               detections.positions, detections.covariances)
    close &= mahalanobis <= params.gate
    groups = connected_components(csr_matrix(close), directed=False)[1]
    keep, positions, covariances, scores = [], [], [], []
    for group in range(groups.max() + 1):
        rows = np.flatnonzero(groups == group)
        information = np.linalg.inv(detections.covariances[rows])
        covariance = np.linalg.inv(information.sum(axis=0))
        positions.append(covariance @ np.einsum('kij,kj->i', information,
                                                detections.positions[rows]))
        covariances.append(0.5 * (covariance + covariance.T))
        scores.append(detections.scores[rows].max())
        keep.append(rows[0])
    out = detections.take(np.array(keep))
    return dataclasses.replace(out, positions=np.array(positions),
                               covariances=np.array(covariances), scores=np.array(scores))


class FruitTracker:
    """Detections fused over frames into one estimate per fruit (:class:`Track`)."""

    def __init__(self, params: TrackingParams) -> None:
        self.params = params
        self.tracks: list[Track] = []
        self.frame_id = 'arm_base'
        self._named = 0
        #: per frame: detections assigned, new tracks, tracks forgotten
        self.last_update = (0, 0, 0)

    def _predict(self, stamp: float) -> None:
        q = self.params.process_noise ** 2
        for track in self.tracks:
            dt = max(stamp - track.updated, 0.0)
            if dt > 0.0:
                track.covariance = track.covariance + _EYE * (q * dt)
            track.updated = max(track.updated, stamp)

    def update(self, detections: Detections) -> None:
        """Fuse one frame's ``detections`` into the tracks, one camera view after the other.

        Detections of one view that are one fruit (within ``min_gate`` of each other, and within
        ``gate`` sigmas: two fruits' centres are two radii apart) are fused first: a detector
        that merges several cameras into one array reports a fruit once per camera.
        """
        views = np.unique(detections.views)
        if len(views) > 1:
            for view in views.tolist():
                self._update(merged(detections.take(np.flatnonzero(detections.views == view)),
                                    self.params))
            return
        self._update(merged(detections, self.params))

    def _update(self, detections: Detections) -> None:
        p = self.params
        stamp, self.frame_id = detections.stamp, detections.frame_id
        self._predict(stamp)
        n, k = len(detections), len(self.tracks)
        assigned = np.full(n, -1, dtype=int)
        if n and k:
            mahalanobis, metres = distances(
                detections.positions, detections.covariances,
                np.array([t.mean for t in self.tracks]),
                np.array([t.covariance for t in self.tracks]))
            within = (mahalanobis <= p.gate) | (metres <= p.min_gate)
            rows, columns = linear_sum_assignment(np.where(within, mahalanobis, _BEYOND))
            keep = within[rows, columns]
            assigned[rows[keep]] = columns[keep]
        vote = math.log((1.0 - p.ripeness_error) / p.ripeness_error)
        updated = np.flatnonzero(assigned >= 0)
        if len(updated):
            # the Kalman update of every assigned track at once: K = P (P + R)^-1
            tracks = [self.tracks[t] for t in assigned[updated].tolist()]
            prior = np.array([t.covariance for t in tracks])
            means = np.array([t.mean for t in tracks])
            gains = np.linalg.solve(prior + detections.covariances[updated], prior).swapaxes(1, 2)
            means = means + np.einsum('kij,kj->ki', gains, detections.positions[updated] - means)
            covariances = prior - gains @ prior
            covariances = 0.5 * (covariances + covariances.swapaxes(1, 2))
            for k, (d, track) in enumerate(zip(updated.tolist(), tracks)):
                track.mean, track.covariance = means[k], covariances[k]
                ripe = bool(detections.ripe[d])
                track.ripe_odds = min(max(track.ripe_odds + (vote if ripe else -vote),
                                          -p.ripeness_memory), p.ripeness_memory)
                track.root = track.root + (detections.stem_roots[d] - track.root) / (
                    track.hits + 1)
                track.hits += 1
                track.stamp = stamp
                track.truth = int(detections.truth[d])
        for d in np.flatnonzero(assigned < 0).tolist():
            ripe = bool(detections.ripe[d])
            self.tracks.append(Track(
                f'fruit_{self._named}', detections.positions[d].copy(),
                detections.covariances[d].copy(), vote if ripe else -vote,
                detections.stem_roots[d].copy(), 1, stamp, stamp, int(detections.truth[d])))
            self._named += 1
        before = len(self.tracks)
        self.tracks = [t for t in self.tracks if stamp - t.stamp <= p.forget_after]
        self.last_update = (int((assigned >= 0).sum()), int((assigned < 0).sum()),
                            before - len(self.tracks))

    def confirmed(self) -> list[Track]:
        """Return the tracks seen at least ``confirm`` times, in the order first seen."""
        return [t for t in self.tracks if t.hits >= self.params.confirm]

    def estimates(self) -> Detections:
        """Return the confirmed tracks as detections: fused centres, covariances, kept names."""
        tracks = self.confirmed()
        if not tracks:
            return Detections.empty(frame_id=self.frame_id)
        return Detections(
            ids=tuple(t.name for t in tracks),
            positions=np.array([t.mean for t in tracks]),
            covariances=np.array([t.covariance for t in tracks]),
            ripe=np.array([t.ripe for t in tracks], dtype=bool),
            scores=np.array([min(1.0, t.hits / (self.params.confirm + 1.0)) for t in tracks]),
            stem_roots=np.array([t.root for t in tracks]),
            stamp=max(t.stamp for t in tracks), frame_id=self.frame_id,
            truth=np.array([t.truth for t in tracks], dtype=int))

    def forget(self, name: str) -> None:
        """Drop the track ``name`` (its fruit was cut)."""
        self.tracks = [t for t in self.tracks if t.name != name]

    def reset(self) -> None:
        """Forget every track (a new scene)."""
        self.tracks = []
