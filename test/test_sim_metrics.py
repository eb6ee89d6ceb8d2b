"""Table I metric (iprompt_ros.sim.metrics) on synthetic paths with known answers."""

import math

import numpy as np
import pytest

from iprompt_ros.config.params import PlannerParams
from iprompt_ros.errors import ShapeError
from iprompt_ros.sim.metrics import altitude_distances, altitude_metric, format_table, table_one

from helpers.optional import require

require('hypothesis')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

GRIPPER = PlannerParams.default().gripper
CONTACT = GRIPPER.opening_radius + GRIPPER.fruit_radius_max  # 4.5 cm
FRUIT = np.array([0.0, 0.3, 0.25])


def vertical_pass(offset_x: float, n: int = 201, z0: float = 0.15, z1: float = 0.35):
    """Gripper rising from z0 to z1 at constant x offset from a fruit at rest, a sample per mm."""
    times = np.linspace(0.0, 2.0, n)
    gripper = np.column_stack([np.full(n, FRUIT[0] + offset_x), np.full(n, FRUIT[1]),
                               np.linspace(z0, z1, n)])
    return times, gripper, np.tile(FRUIT, (n, 1))


def test_contact_radius_is_4_5_cm():
    assert CONTACT == pytest.approx(0.045)


def test_vertical_pass_at_constant_offset():
    times, gripper, fruit = vertical_pass(0.03)
    # 2.5 mm: the band's edges fall between samples, not on them (float rounding).
    row = altitude_metric('n1', times, gripper, fruit, tolerance=0.0025, contact_radius=CONTACT)
    assert row.reached
    assert row.d_min == pytest.approx(0.03) and row.d_max == pytest.approx(0.03)
    assert row.samples == 5  # z = 0.248 .. 0.252 in 1 mm steps
    assert row.first_time == pytest.approx(0.98)
    assert row.contact


def test_sweep_at_the_fruits_altitude_gives_min_and_max():
    # Horizontal sweep along i at the fruit's altitude, 2 cm in front of it along j.
    n = 201
    times = np.linspace(0.0, 1.0, n)
    x = np.linspace(-0.1, 0.1, n)
    gripper = np.column_stack([x, np.full(n, FRUIT[1] - 0.02), np.full(n, FRUIT[2])])
    row = altitude_metric('n1', times, gripper, np.tile(FRUIT, (n, 1)), 0.001, CONTACT)
    assert row.d_min == pytest.approx(0.02)
    assert row.d_max == pytest.approx(math.hypot(0.1, 0.02))
    assert row.samples == n and row.contact


def test_altitude_never_reached():
    times, gripper, fruit = vertical_pass(0.0, z0=0.0, z1=0.2)
    row = altitude_metric('t', times, gripper, fruit, 0.002, CONTACT)
    assert not row.reached and not row.contact
    assert math.isnan(row.d_min) and math.isnan(row.d_max) and math.isnan(row.first_time)
    assert row.samples == 0


def test_crossing_between_samples_is_interpolated():
    # Two samples straddle the fruit's altitude, none in the band: the gripper moves diagonally, so
    # the distance at the crossing is the interpolated one, not either sample's.
    times = np.array([0.0, 1.0])
    # crosses z = 0.25 half-way, at x = 0.02
    gripper = np.array([[0.00, 0.3, 0.20], [0.04, 0.3, 0.30]])
    fruit = np.tile(FRUIT, (2, 1))
    when, distances = altitude_distances(times, gripper, fruit, tolerance=0.001)
    assert when == pytest.approx([0.5]) and distances == pytest.approx([0.02])


def test_contact_rule_bounds():
    for offset, contact in ((0.0, False), (0.02, True), (0.045, True), (0.046, False)):
        times, gripper, fruit = vertical_pass(offset)
        row = altitude_metric('f', times, gripper, fruit, 0.002, CONTACT)
        assert row.contact == contact, offset
    # d_min = 0 exactly: the paper's rule says no contact (the frame went through the centre).
    assert altitude_metric('f', *vertical_pass(0.0), 0.002, CONTACT).d_min == 0.0


def test_moving_fruit_is_measured_at_the_same_instants():
    # The fruit is carried along i ahead of the gripper, 3 cm away, while the gripper rises through
    # it.
    times, gripper, fruit = vertical_pass(0.0)
    gripper = gripper.copy()
    gripper[:, 0] = np.linspace(-0.05, 0.05, len(times))
    fruit = fruit.copy()
    fruit[:, 0] = gripper[:, 0] + 0.03
    row = altitude_metric('n', times, gripper, fruit, 0.002, CONTACT)
    assert row.d_min == pytest.approx(0.03) and row.d_max == pytest.approx(0.03)


def test_nan_rows_are_ignored():
    times, gripper, fruit = vertical_pass(0.01)
    fruit = fruit.copy()
    fruit[100:] = np.nan  # cut at t = 1 s, the instant the gripper reaches z = 0.25
    row = altitude_metric('t', times, gripper, fruit, 0.0025, CONTACT)
    assert row.samples == 2 and row.d_min == pytest.approx(0.01)  # z = 0.248 and 0.249 only


def test_table_one_for_several_fruits_and_its_text():
    times, gripper, _ = vertical_pass(0.0)
    n = len(times)
    fruits = {'t1': np.tile(FRUIT + [0.01, 0.0, 0.0], (n, 1)),
              'u1': np.tile(FRUIT + [0.05, 0.0, -0.05], (n, 1)),
              'u2': np.tile(FRUIT + [0.0, 0.0, 0.2], (n, 1))}
    rows = table_one(times, gripper, fruits, 0.002, CONTACT)
    assert list(rows) == ['t1', 'u1', 'u2']
    assert rows['t1'].d_min == pytest.approx(0.01) and rows['t1'].contact
    assert rows['u1'].d_min == pytest.approx(0.05) and not rows['u1'].contact
    assert not rows['u2'].reached
    text = format_table(rows)
    assert '1.000' in text and '5.000' in text and 'not reached' in text
    assert rows['t1'].to_dict()['d_min'] == rows['t1'].d_min


def test_shapes_are_checked():
    times, gripper, fruit = vertical_pass(0.0)
    with pytest.raises(ShapeError):
        altitude_distances(times, gripper[:, :2], fruit, 0.002)
    with pytest.raises(ShapeError):
        altitude_distances(times[:-1], gripper, fruit, 0.002)
    with pytest.raises(ValueError):
        altitude_distances(times, gripper, fruit, -1.0)


@settings(max_examples=60, deadline=None)
@given(offset=st.floats(0.0, 0.1), angle=st.floats(0.0, 2 * math.pi), dz0=st.floats(-0.1, -0.005),
       dz1=st.floats(0.005, 0.1))
def test_straight_crossing_matches_the_analytic_distance(offset, angle, dz0, dz1):
    """A straight segment between two samples either side of the altitude.

    The metric's distance is where the line meets the fruit's altitude.
    """
    start = FRUIT + [offset * math.cos(angle), offset * math.sin(angle), dz0]
    drift = np.array([0.02, -0.01, dz1 - dz0])
    gripper = np.array([start, start + drift])
    s = -dz0 / (dz1 - dz0)
    expected = np.linalg.norm((start + s * drift - FRUIT)[:2])
    when, distances = altitude_distances(
        np.array([0.0, 1.0]), gripper, np.tile(FRUIT, (2, 1)), 0.001
    )
    assert when == pytest.approx([s]) and distances == pytest.approx([expected], abs=1e-12)


def test_cycle_time_and_picks_per_hour():
    from iprompt_ros.sim.metrics import cycle_time, picks_per_hour

    assert cycle_time(0.002, 1.9) == pytest.approx(1.902)
    assert cycle_time(float('nan'), 2.4) == 2.4             # the vertical approach plans nothing
    # Two picks cut their fruit in 2 s each, a third failed after 2.5 s: its time counts, its fruit
    # not.
    assert picks_per_hour([2.0, 2.0, 2.5], [True, True, False]) == pytest.approx(3600 * 2 / 6.5)
    assert math.isnan(picks_per_hour([], []))
    assert picks_per_hour([2.0, float('nan')], [True, True]) == pytest.approx(1800)
