"""Detected poses from another frame (a camera's) into the arm base.

Positions become R p + t, and each pose's +z axis (a fruit's u_stem) is rotated with it; a
transform that is none is refused with the reason.
"""

import math

import numpy as np
import pytest

from iprompt_ros.errors import ParameterError
from iprompt_ros.planning.frames import FrameTransform, quaternion_multiply, rotation_matrix

from helpers.optional import require

require('hypothesis')
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(unit)
vectors = st.lists(st.floats(-2, 2), min_size=3, max_size=3).map(np.array)


def test_quarter_turn_about_z():
    quarter = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    transform = FrameTransform.from_values('base', 'camera', [1.0, 2.0, 3.0], quarter)
    # stem +z of a fruit flipped about x: -z
    poses = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    out = transform.apply(poses)
    np.testing.assert_allclose(out[0, :3], [1.0, 3.0, 3.0], atol=1e-12)       # x -> y, then + t
    np.testing.assert_allclose(rotation_matrix(out[0, 3:])[:, 2], [0.0, 0.0, -1.0], atol=1e-12)
    # the input is untouched
    assert poses[0, 0] == 1.0


@given(quaternions, vectors, vectors, quaternions)
def test_rigid_and_stem_axis_follows(q, t, p, pose_q):
    transform = FrameTransform.from_values('base', 'camera', t, q)
    out = transform.apply(np.concatenate([p, pose_q])[None, :])[0]
    rotation = rotation_matrix(transform.rotation)
    np.testing.assert_allclose(out[:3], rotation @ p + t, atol=1e-9)
    np.testing.assert_allclose(
        rotation_matrix(out[3:])[:, 2], rotation @ rotation_matrix(pose_q)[:, 2], atol=1e-9
    )
    assert abs(np.linalg.norm(out[3:]) - 1) < 1e-9


@given(quaternions, quaternions)
def test_product_is_composition(a, b):
    np.testing.assert_allclose(
        rotation_matrix(quaternion_multiply(a, b)),
        rotation_matrix(a) @ rotation_matrix(b),
        atol=1e-9,
    )


@pytest.mark.parametrize('child, translation, rotation, reason', [
    ('camera', [0, 0], [0, 0, 0, 1], '3 finite values'),
    ('camera', [0, 0, math.nan], [0, 0, 0, 1], '3 finite values'),
    ('camera', [0, 0, 0], [0, 0, 1], '4 finite values'),
    ('camera', [0, 0, 0], [0, 0, 0, 2], 'norm 2, not 1'),
    ('camera', [0, 0, 0], [0, 0, 0, 0], 'norm 0, not 1'),
    ('base', [0, 0, 0], [0, 0, 0, 1], 'two different frames'),
])
def test_bad_transforms_are_refused(child, translation, rotation, reason):
    with pytest.raises(ParameterError, match=reason):
        FrameTransform.from_values('base', child, translation, rotation)
