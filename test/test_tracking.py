"""Detections matched to known fruits by position: the order of a detection array names nothing."""

import itertools

import numpy as np

from iprompt_ros.planning.tracking import match_by_position

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

points = st.lists(st.tuples(*[st.floats(-0.1, 0.1)] * 3), min_size=0, max_size=4).map(
    lambda p: np.array(p, dtype=float).reshape(-1, 3))


@settings(max_examples=60, deadline=None)
@given(data=st.data(), count=st.integers(1, 12))
def test_a_shuffled_noisy_frame_is_matched_back(data, count):
    # fruits on a 3 cm lattice (no two closer), detected in any order, each within 9 mm
    cells = data.draw(st.lists(st.tuples(*[st.integers(0, 5)] * 3), min_size=count,
                               max_size=count, unique=True))
    known = 0.03 * np.array(cells, dtype=float)
    order = data.draw(st.permutations(range(count)))
    noise = np.array(data.draw(st.lists(st.tuples(*[st.floats(-0.005, 0.005)] * 3),
                                        min_size=count, max_size=count)))
    found = match_by_position(known, known[list(order)] + noise, gate=0.012)
    assert found.tolist() == list(order)


def test_beyond_the_gate_is_a_new_fruit_and_each_known_fruit_is_matched_once():
    known = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    detected = np.array([[0.001, 0.0, 0.0], [0.002, 0.0, 0.0], [0.5, 0.0, 0.0]])
    assert match_by_position(known, detected, 0.02).tolist() in ([0, -1, -1], [-1, 0, -1])
    assert match_by_position(known, np.zeros((0, 3)), 0.02).tolist() == []
    assert match_by_position(np.zeros((0, 3)), detected, 0.02).tolist() == [-1, -1, -1]


@settings(max_examples=200, deadline=None)
@given(known=points, detected=points, gate=st.floats(0.01, 0.2))
def test_the_most_pairs_within_the_gate_then_the_least_distance(known, detected, gate):
    found = match_by_position(known, detected, gate)
    pairs = [(j, k) for j, k in enumerate(found.tolist()) if k >= 0]
    assert len({k for _, k in pairs}) == len(pairs)
    distance = np.linalg.norm(detected[:, None] - known[None], axis=2)
    assert all(distance[j, k] <= gate for j, k in pairs)
    # every matching by brute force: none has more pairs, none as many with less distance
    best = (0, 0.0)
    for size in range(1, min(len(known), len(detected)) + 1):
        for rows in itertools.combinations(range(len(detected)), size):
            for columns in itertools.permutations(range(len(known)), size):
                if all(distance[j, k] <= gate for j, k in zip(rows, columns)):
                    total = sum(distance[j, k] for j, k in zip(rows, columns))
                    best = max(best, (size, -total))
    assert len(pairs) == best[0]
    assert sum(distance[j, k] for j, k in pairs) <= -best[1] + 1e-9
