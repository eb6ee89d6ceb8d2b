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
        """Largest standard deviation of the centre (m)."""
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
        counts = np.zeros(2, dtype=int)
        if len(views) > 1:
            for view in views.tolist():
                counts += self._update(merged(
                    detections.take(np.flatnonzero(detections.views == view)), self.params))
        else:
            counts += self._update(merged(detections, self.params))
        # once a frame, after every view: what was not seen for long, and tracks now one fruit
        before = len(self.tracks)
        self.tracks = [t for t in self.tracks
                       if detections.stamp - t.stamp <= self.params.forget_after]
        forgotten = before - len(self.tracks)
        self._merge_converged()
        self.last_update = (int(counts[0]), int(counts[1]), forgotten)

    def _update(self, detections: Detections) -> tuple[int, int]:
        """Fuse one view's detections; return how many went to tracks, and how many are new."""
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
            jumped = self._jumps(metres, assigned, stamp)
        else:
            jumped = {}
        vote = math.log((1.0 - p.ripeness_error) / p.ripeness_error)
        for d, t in jumped.items():
            # the fruit was pushed: its old estimate says nothing of where it is now
            track = self.tracks[t]
            track.mean = detections.positions[d].copy()
            track.covariance = detections.covariances[d].copy()
            track.hits += 1
            track.stamp = track.updated = stamp
            track.truth = int(detections.truth[d])
            ripe = bool(detections.ripe[d])
            track.ripe_odds = min(max(track.ripe_odds + (vote if ripe else -vote),
                                      -p.ripeness_memory), p.ripeness_memory)
            assigned[d] = -2                       # neither updated below nor a new track
        updated = np.flatnonzero(assigned >= 0)
        jumps = len(jumped)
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
        for d in np.flatnonzero(assigned == -1).tolist():
            ripe = bool(detections.ripe[d])
            self.tracks.append(Track(
                f'fruit_{self._named}', detections.positions[d].copy(),
                detections.covariances[d].copy(), vote if ripe else -vote,
                detections.stem_roots[d].copy(), 1, stamp, stamp, int(detections.truth[d])))
            self._named += 1
        return int((assigned >= 0).sum()) + jumps, int((assigned == -1).sum())

    def _jumps(self, metres: np.ndarray, assigned: np.ndarray, stamp: float) -> dict[int, int]:
        """Return the detections (index: track) of fruits that moved beyond their gates.

        A pushed fruit moves centimetres in a tenth of a second, far beyond what the random walk
        expects of a hanging one: its detection fell outside its track's gate, started a track
        of its own, and the old one lived on where the fruit had been. Two estimates 9-15 mm
        apart made planner_node refuse the scene as implausible, frame after frame, during the
        picks over ROS. Detections left over are matched, nearest first, to tracks not detected
        in this frame (by another view either) within ``jump_gate`` metres: closer than two
        fruits' centres can be.
        """
        p = self.params
        if p.jump_gate <= 0.0:
            return {}
        free = np.flatnonzero(assigned < 0)
        taken = set(assigned[assigned >= 0].tolist())
        missed = np.array([t for t, track in enumerate(self.tracks)
                           if t not in taken and track.stamp < stamp], dtype=int)
        if not len(free) or not len(missed):
            return {}
        cost = metres[np.ix_(free, missed)]
        rows, columns = linear_sum_assignment(np.where(cost <= p.jump_gate, cost, _BEYOND))
        keep = cost[rows, columns] <= p.jump_gate
        return {int(free[r]): int(missed[c]) for r, c in zip(rows[keep], columns[keep])}

    def _merge_converged(self) -> None:
        """Fuse tracks that have become one fruit: within ``min_gate`` and ``gate`` sigmas.

        A detection beyond every track's gate starts a track; when it was a fruit already tracked
        (another view's biased sight of it), the two tracks converge and both live on, fed by a
        view each. Planned on, they were two fruits 2 mm apart: planner_node refused the scene as
        implausible in frame after frame, and in process the duplicate stood in the funnel's
        way. Two fruits' centres are at least ``2 r_f`` (some 3 cm) apart, far beyond
        ``min_gate``. The older track (fewer in its name) keeps its name, the fused estimate and
        the hits of both.
        """
        p = self.params
        if len(self.tracks) < 2:
            return
        means = np.array([t.mean for t in self.tracks])
        metres = np.linalg.norm(means[:, None] - means[None], axis=2)
        close = np.triu(metres <= p.min_gate, 1)
        if not close.any():
            return
        covariances = np.array([t.covariance for t in self.tracks])
        mahalanobis, _ = distances(means, covariances, means, covariances)
        gone: set[int] = set()
        for i, j in zip(*np.nonzero(close & (mahalanobis <= p.gate))):
            if i in gone or j in gone:
                continue
            keep, other = self.tracks[i], self.tracks[j]
            information = np.linalg.inv(keep.covariance) + np.linalg.inv(other.covariance)
            covariance = np.linalg.inv(information)
            keep.mean = covariance @ (np.linalg.solve(keep.covariance, keep.mean)
                                      + np.linalg.solve(other.covariance, other.mean))
            keep.covariance = 0.5 * (covariance + covariance.T)
            keep.ripe_odds = min(max(keep.ripe_odds + other.ripe_odds, -p.ripeness_memory),
                                 p.ripeness_memory)
            keep.hits += other.hits
            keep.stamp, keep.updated = max(keep.stamp, other.stamp), max(keep.updated,
                                                                         other.updated)
            gone.add(int(j))
        self.tracks = [t for k, t in enumerate(self.tracks) if k not in gone]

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
