"""The controller's interpolation (iprompt_ros.control.interpolation).

Its points, its shape, its exact extremes.
"""

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.control.interpolation import peak_speeds, position_extremes, reference_spline

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ARM = PlannerParams.default().arm
LOW, HIGH = np.asarray(ARM.position_min), np.asarray(ARM.position_max)
VMAX = np.asarray(ARM.velocity_max)

fractions = st.floats(0.0, 1.0, allow_nan=False)
rows_of_points = st.lists(st.tuples(fractions, fractions, fractions), min_size=2, max_size=6)
six_speeds = st.lists(st.tuples(fractions, fractions, fractions), min_size=6, max_size=6)


def trajectory(rows, speeds=None):
    positions = LOW + np.asarray(rows) * (HIGH - LOW)
    times = np.arange(len(rows), dtype=float) + 0.5
    velocities = None if speeds is None else (np.asarray(speeds[:len(rows)]) - 0.5) * VMAX
    return times, positions, velocities


def dense_times(times: np.ndarray) -> np.ndarray:
    return np.union1d(np.linspace(times[0], times[-1], 4001), times)   # the knots too


def test_single_point_has_no_spline():
    assert reference_spline([1.0], np.zeros((1, 3))) is None


@settings(max_examples=60, deadline=None)
@given(rows_of_points, st.one_of(st.none(), six_speeds))
def test_reference_passes_its_points(rows, speeds):
    times, positions, velocities = trajectory(rows, speeds)
    spline = reference_spline(times, positions, velocities)
    np.testing.assert_allclose(spline(times), positions, atol=1e-12)
    if velocities is not None:
        np.testing.assert_allclose(spline(times, 1), velocities, atol=1e-12)
    else:
        # at rest at both ends
        np.testing.assert_allclose(spline(times[[0, -1]], 1), 0.0, atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(rows_of_points)
def test_positions_only_never_overshoot_their_points(rows):
    times, positions, _ = trajectory(rows)
    spline = reference_spline(times, positions)
    for k in range(len(times) - 1):
        inside = spline(np.linspace(times[k], times[k + 1], 201))
        low = np.minimum(positions[k], positions[k + 1])
        high = np.maximum(positions[k], positions[k + 1])
        assert np.all(inside >= low - 1e-12) and np.all(inside <= high + 1e-12)


@settings(max_examples=60, deadline=None)
@given(rows_of_points, six_speeds, st.booleans())
def test_peak_speeds_bound_the_interpolation(rows, speeds, with_velocities):
    times, positions, velocities = trajectory(rows, speeds if with_velocities else None)
    spline = reference_spline(times, positions, velocities)
    peaks, where = peak_speeds(spline)
    dense = dense_times(times)
    sampled = np.abs(spline(dense, 1)).max(axis=0)
    assert np.all(peaks.max(axis=0) >= sampled - 1e-9)
    # Between samples a peak can only hide at a vertex of the quadratic velocity: by at most |a|
    # (dt / 2)^2.
    curvature = np.abs(spline.derivative().c[0]).max(axis=0)
    assert np.all(
        peaks.max(axis=0) - sampled <= curvature * (np.diff(dense).max() / 2) ** 2 + 1e-9
    )
    for j in range(3):
        k = int(np.argmax(peaks[:, j]))
        assert abs(spline(where[k, j], 1)[j]) == pytest.approx(peaks[k, j], rel=1e-9, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(rows_of_points, six_speeds)
def test_position_extremes_are_exact(rows, speeds):
    times, positions, velocities = trajectory(rows, speeds)
    spline = reference_spline(times, positions, velocities)
    lowest, highest, when_lowest, when_highest = position_extremes(spline)
    sampled = spline(dense_times(times))
    assert np.all(lowest.min(axis=0) <= sampled.min(axis=0) + 1e-12)
    assert np.all(highest.max(axis=0) >= sampled.max(axis=0) - 1e-12)
    # ... and attained where they are said to be, within their own segment
    np.testing.assert_allclose(
        np.diagonal(spline(when_lowest), axis1=1, axis2=2), lowest, atol=1e-9
    )
    np.testing.assert_allclose(
        np.diagonal(spline(when_highest), axis1=1, axis2=2), highest, atol=1e-9
    )
    assert np.all((when_lowest >= times[:-1, None]) & (when_lowest <= times[1:, None]))
