"""Which detection is which fruit: detections matched to known fruits by position.

A detection array (geometry_msgs/PoseArray) names nothing: the k-th pose is the k-th fruit seen
in that frame, and a fruit that is cut, hidden by the funnel or newly seen renumbers the rest. The
allocator (:class:`iprompt_ros.behaviour.fruit_names.FruitNames`), the closed loop
(:func:`iprompt_ros.behaviour.closed_loop.tracked`) and the report's plots
(:func:`iprompt_ros.analysis.figures.fruit_tracks`) follow the fruits from one frame to the next
by where they are.

ROS-free. Positions are (n, 3) arrays in one frame, metres.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

#: The cost of a pair further apart than the gate: more than any number of pairs within it.
_BEYOND = 1e6


def match_by_position(known: np.ndarray, detected: np.ndarray, gate: float) -> np.ndarray:
    """Return, for each detection, the index of the known fruit it is, or -1 (a new fruit).

    As many pairs as possible are at most ``gate`` apart, and of those matchings the one whose
    pairs are the least distance apart in total (the assignment problem,
    ``scipy.optimize.linear_sum_assignment``); each known fruit is matched at most once.

    Parameters
    ----------
    known : array, shape (k, 3)
        Where the known fruits were.
    detected : array, shape (n, 3)
        This frame's detections.
    gate : float
        The farthest a fruit may have moved (m).

    Returns
    -------
    array of int, shape (n,)
    """
    known = np.asarray(known, dtype=float).reshape(-1, 3)
    detected = np.asarray(detected, dtype=float).reshape(-1, 3)
    found = np.full(len(detected), -1, dtype=int)
    if not len(known) or not len(detected):
        return found
    distance = cdist(detected, known)
    rows, columns = linear_sum_assignment(np.where(distance <= gate, distance, _BEYOND))
    within = distance[rows, columns] <= gate
    found[rows[within]] = columns[within]
    return found
