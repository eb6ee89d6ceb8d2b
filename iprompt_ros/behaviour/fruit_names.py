"""The allocator's names of the ripe fruits, kept across frames of detectors that disagree (R10).

A detection frame (geometry_msgs/PoseArray) names nothing, and the allocator's ``fruits/ripe``
may carry the frames of more than one detector, interleaved: two cameras whose calibrations
disagree by a few centimetres see every fruit at two places. Matching each frame to the one before
it within a gate (``sip.cluster_radius``) renamed every fruit at every frame once the disagreement
passed the gate; a fruit given to an arm lost its name at the next frame and dropped out of that
arm's planner's ripe detections (0 of 4 fruits cut in 60 s, 182 names handed out).

:class:`FruitNames` keeps the names instead:

* a name lives on through frames that do not show its fruit (``forget_after`` frames), so a
  frame that matches nothing renames nothing;
* each source's systematic disagreement is learned as an *offset* (per-source association without
  knowing the sources: a PoseArray does not say who sent it): a frame whose detections fit the
  names better once shifted by a common offset, by the consensus of at least two of them, is taken
  through it. The offsets learned are tried on every later frame, so a frame with a single fruit
  left (no consensus possible) is still named through its source's offset;
* a detection that matches no name, as it is nor through any offset, is a new fruit, and the
  :class:`Naming` says so (the node logs it, throttled): the names known are kept;
* only the frames of the detector the names were made by go on to the planners
  (:attr:`Naming.reference`).

Why not :class:`iprompt_ros.perception.tracker.FruitTracker`: its gate is in sigmas of the
detections' covariances, which a PoseArray does not carry, and it fuses the frames into
estimates, while the allocator passes each frame on as it came with each arm's fruit marked ripe:
it needs which detection of *this* frame is which name, which the tracker does not say. The
assignment is the same (the least total distance, ``scipy.optimize.linear_sum_assignment``, via
:func:`iprompt_ros.planning.tracking.match_by_position`), and so is the rule that a name is never
given to another fruit.

ROS-free; positions are (n, 3) arrays in the robot frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from iprompt_ros.behaviour.allocation import rows
from iprompt_ros.planning.tracking import match_by_position

#: Most candidate offsets tried on one frame (pairs of a detection and a named fruit): the
#: consensus needs few, and a row of a hundred fruits would otherwise cost 10^4 per frame.
MAX_CANDIDATES = 2000
#: Most offsets (sources) remembered; the one used least recently is dropped first.
MAX_SOURCES = 4


@dataclass(frozen=True)
class Naming:
    """How one frame's detections were named.

    Attributes
    ----------
    names : list of str
        The name of each detection, in the frame's order.
    matched : int
        Detections given a name known before.
    new : list of str
        Names given for the first time in this frame.
    offset : array, shape (3,)
        What was taken out of the frame's positions before matching (m): zero for the frame
        the names were made by, a source's disagreement with it otherwise.
    learned : bool
        The offset was found on this frame (a new source, or one that moved).
    known : int
        Names alive before this frame.
    """

    names: list[str]
    matched: int
    new: list[str]
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    learned: bool = False
    known: int = 0

    @property
    def reference(self) -> bool:
        """Whether the frame came from the detector the names were made by (no offset).

        Only its frames go on to the planners: a planner sent frames that show one fruit at two
        places in turn plans on either, and the one off misses (every pick of R10's scenario
        ended ``not_detected``). Which detector is right nobody here knows; one of them is
        consistent, and a wrong one's misses count as failures and end, where two alternating
        never cut a fruit.
        """
        return not np.any(self.offset)

    def warning(self, gate: float) -> str:
        """Return what to log about this frame, or '' when it agreed with the names."""
        if self.learned:
            return (f'ripe detections disagree with the fruits named so far by '
                    f'{100 * float(np.linalg.norm(self.offset)):.1f} cm ({_vector(self.offset)}):'
                    f' another detector, named through that offset; its frames are not passed on'
                    f' to the planners')
        if self.new and self.known:
            return (f'{len(self.new)} ripe detection(s) matched none of the {self.known} fruits '
                    f'named, within {100 * gate:.1f} cm nor through a detector offset: named as '
                    f'new fruits, the names known kept')
        return ''


class FruitNames:
    """Names ``<prefix><k>`` for the fruits of detection frames; no name is given twice.

    Parameters
    ----------
    gate : float
        Farthest a fruit moves between two frames of one source (m): ``sip.cluster_radius``.
    max_disagreement : float, optional
        Largest offset between two detectors taken for a disagreement (m); default 3 ``gate``.
        Beyond it the frames are of different fruits.
    forget_after : int
        Frames a name lives on without its fruit detected.
    prefix : str
    """

    def __init__(self, gate: float, max_disagreement: float | None = None,
                 forget_after: int = 30, prefix: str = 'ripe_') -> None:
        self.gate = float(gate)
        self.max_disagreement = 3.0 * self.gate if max_disagreement is None else float(
            max_disagreement)
        # a detection through the right offset is within noise of its fruit; half the gate keeps
        # a neighbour (two fruits' centres are some 3 cm apart) from voting for a shift onto it
        self.inlier = 0.5 * self.gate
        self.forget_after, self.prefix = int(forget_after), prefix
        self.positions: dict[str, np.ndarray] = {}     # each name's last position, source-free
        self.unseen: dict[str, int] = {}               # frames since its fruit was detected
        self.offsets: list[np.ndarray] = [np.zeros(3)]  # the reference source first, never moved
        self._next = 0

    def forget(self, name: str) -> None:
        """Drop ``name``: its fruit is gone (cut), and a fruit where it hung is another one."""
        self.positions.pop(name, None)
        self.unseen.pop(name, None)

    def name(self, detected: np.ndarray) -> Naming:
        """Name the detections ``(n, 3)`` of one frame."""
        detected = rows('detected', detected)
        names = list(self.positions)
        known = np.array([self.positions[f] for f in names], dtype=float).reshape(-1, 3)
        offset, learned = self._offset(known, detected)
        shifted = detected - offset
        found = match_by_position(known, shifted, self.gate).tolist()
        result, new = [], []
        for j, k in enumerate(found):
            if k < 0:
                new.append(f'{self.prefix}{self._next}')
                self._next += 1
                result.append(new[-1])
            else:
                result.append(names[k])
        for f in names:
            self.unseen[f] += 1
        for f, position in zip(result, shifted):
            self.positions[f], self.unseen[f] = position.copy(), 0
        for f in [f for f, count in self.unseen.items() if count > self.forget_after]:
            self.forget(f)
        return Naming(result, len(detected) - len(new), new, offset, learned, len(names))

    def _offset(self, known: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray, bool]:
        """Return the offset to take out of ``detected``, and whether it was found on them."""
        if not len(known) or not len(detected):
            return self.offsets[0], False
        tree = cKDTree(known)
        scores = [self._score(tree, detected - o) for o in self.offsets]
        best = max(range(len(scores)), key=lambda i: (scores[i][0], -scores[i][1], -i))
        count = scores[best][0]
        if count < len(detected) and len(detected) >= 2 and len(known) >= 2:
            found = self._register(tree, known, detected, count)
            if found is not None:
                return self._learn(found), True
        chosen = self.offsets[best]
        if best:        # the most recently used source is the last one dropped
            self.offsets.append(self.offsets.pop(best))
        return chosen, False

    def _score(self, tree: cKDTree, shifted: np.ndarray) -> tuple[int, float]:
        """Return how many of ``shifted`` are within ``inlier`` of a name, and their distances."""
        distance, _ = tree.query(shifted, distance_upper_bound=self.inlier)
        within = np.isfinite(distance)
        return int(within.sum()), float(distance[within].sum())

    def _register(self, tree: cKDTree, known: np.ndarray, detected: np.ndarray,
                  beat: int) -> np.ndarray | None:
        """Return a common offset that fits more than ``beat`` detections, two and half at least.

        The candidates are the offsets of a detection from a named fruit up to
        ``max_disagreement``; each is scored by how many detections it brings within ``inlier``
        of a name (the distances break ties), and the winner is refined to the mean offset of
        those it fits. None when no candidate is better than the offsets known.
        """
        pairs = (detected[:, None, :] - known[None, :, :]).reshape(-1, 3)
        lengths = np.linalg.norm(pairs, axis=1)
        candidates = pairs[(lengths <= self.max_disagreement) & (lengths > self.inlier)]
        if not len(candidates):
            return None
        candidates = candidates[:MAX_CANDIDATES]
        shifted = detected[None, :, :] - candidates[:, None, :]
        distance, nearest = tree.query(shifted.reshape(-1, 3), distance_upper_bound=self.inlier)
        distance = distance.reshape(len(candidates), len(detected))
        within = np.isfinite(distance)
        counts = within.sum(axis=1)
        spread = np.where(within, distance, 0.0).sum(axis=1)
        best = int(np.lexsort((spread, -counts))[0])
        # two at least, and half of those that could: a coincidence of a few fruits (another
        # scene, a row's regular spacing) is no disagreement of detectors
        if counts[best] <= max(beat, 1) or 2 * counts[best] < min(len(detected), len(known)):
            return None
        fits = within[best]
        matched = known[nearest.reshape(len(candidates), len(detected))[best][fits]]
        return (detected[fits] - matched).mean(axis=0)

    def _learn(self, offset: np.ndarray) -> np.ndarray:
        """Remember ``offset`` as a source's (replacing one it is near: that source moved)."""
        near = [i for i, o in enumerate(self.offsets[1:], 1)
                if np.linalg.norm(o - offset) <= self.inlier]
        for i in reversed(near):
            del self.offsets[i]
        self.offsets.append(np.asarray(offset, dtype=float).copy())
        if len(self.offsets) > MAX_SOURCES:
            del self.offsets[1]
        return self.offsets[-1]


def _vector(value: np.ndarray) -> str:
    return ', '.join(f'{100 * float(v):+.1f}' for v in value) + ' cm'
