"""The funnel's swept volume: the fruits and stems in its way, when the opening takes one in."""

import math

import numpy as np
import pytest

from iprompt_ros.planning.occlusion import SweptVolume, rotate_about_roots
from iprompt_ros.planning.sip import stem_occludes

from helpers.optional import require

require('hypothesis')
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

TARGET = np.array([0.05, 0.25, 0.30])
VOLUME = SweptVolume.of_target(TARGET, approach_offset=0.1, opening_radius=0.03)
coordinate = st.floats(-0.08, 0.08)


def test_the_column_runs_from_p_bs_to_the_target():
    assert VOLUME.z_low == pytest.approx(0.20) and VOLUME.z_high == pytest.approx(0.30)
    np.testing.assert_allclose(VOLUME.axis, TARGET[:2])
    below = TARGET - [0.0, 0.0, 0.05]
    assert VOLUME.fruit_intrudes(below, 0.0)
    # centre outside the opening
    assert not VOLUME.fruit_intrudes(below + [0.031, 0.0, 0.0], 0.0)
    # ... but inside a 2 mm margin
    assert VOLUME.fruit_intrudes(below + [0.031, 0.0, 0.0], 0.002)
    assert not VOLUME.fruit_intrudes(TARGET - [0.0, 0.0, 0.11], 0.0)    # under p_bs: never met
    # above
    assert not VOLUME.fruit_intrudes(TARGET + [0.0, 0.0, 0.02], 0.0, level_tolerance=0.015)


@settings(max_examples=200, deadline=None)
@given(x=coordinate, y=coordinate, z=st.floats(-0.12, 0.03), angle=st.floats(0.0, 2 * math.pi))
def test_intrusion_depends_only_on_distance_from_the_axis_and_altitude(x, y, z, angle):
    # Off the boundaries by more than rounding: a turned point on the rim may fall either side.
    assume(abs(math.hypot(x, y) - 0.03) > 1e-9 and abs(z - 0.015) > 1e-9 and abs(z + 0.1) > 1e-9)
    point = TARGET + [x, y, z]
    turned = TARGET + [
        x * math.cos(angle) - y * math.sin(angle),
        x * math.sin(angle) + y * math.cos(angle),
        z,
    ]
    assert VOLUME.fruit_intrudes(point, 0.0, 0.015) == VOLUME.fruit_intrudes(turned, 0.0, 0.015)
    expected = math.hypot(x, y) < 0.03 and -0.1 < z <= 0.015
    assert bool(VOLUME.fruit_intrudes(point, 0.0, 0.015)) == expected


@settings(max_examples=300, deadline=None)
@given(fx=coordinate, fy=coordinate, fz=st.floats(-0.09, -0.005), rx=coordinate, ry=coordinate)
def test_stem_intrusion_agrees_with_the_papers_stem_occlusion(fx, fy, fz, rx, ry):
    # The batched test of the column and SIP's stem_occludes are the same closed-form minimum.
    fruit, root = TARGET + [fx, fy, fz], np.array([TARGET[0] + rx, TARGET[1] + ry, 0.4])
    d = VOLUME.horizontal_distance(np.array([fruit, root]))
    if np.any(np.abs(d - 0.03) < 1e-9):
        return
    assert bool(VOLUME.stem_intrudes(fruit, root, 0.0)) == stem_occludes(TARGET, fruit, root, 0.03)


@given(st.floats(0.0, 1.5), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_rotation_about_the_root_keeps_the_stem_length(angle, ax, ay):
    stems = np.array([[0.01, -0.02, -0.15], [0.0, 0.0, -0.1]])
    axes = np.array([[ax, ay, 0.3], [1.0, 0.0, 0.0]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turned = rotate_about_roots(stems, axes, np.array([0.0, angle]))
    assert turned.shape == (2, 2, 3)
    np.testing.assert_allclose(
        np.linalg.norm(turned, axis=-1), np.linalg.norm(stems, axis=1)[:, None] * [1, 1]
    )
    np.testing.assert_allclose(turned[:, 0], stems)
    # the angle between the stem before and after is the angle turned (axes orthogonal to the stem)
    second = turned[1, 1]
    assert math.acos(np.clip(second @ stems[1] / 0.01, -1, 1)) == pytest.approx(angle, abs=1e-7)
