"""Detections as vision_msgs/msg/Detection3DArray: the upstream Jazzy type, a lossless round trip.

On a real Jazzy install vision_msgs comes from apt; here it comes from interfaces/vision_msgs
built by scripts/build_interfaces.sh. Either way the fields and the RIHS01 type hashes must be
those of upstream Jazzy (vision_msgs 4.x), or detectors, RViz and Foxglove on a real machine will
not match our topics and bags. The hostile messages are refused with one line that says why.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from vision_msgs.msg import (BoundingBox3D, Detection3D, Detection3DArray,  # noqa: E402
                             ObjectHypothesis, ObjectHypothesisWithPose)

from iprompt_ros.bag import definitions  # noqa: E402
from iprompt_ros.errors import IPrompError, ParameterError, ShapeError  # noqa: E402
from iprompt_ros.ros.conversions import DetectionError  # noqa: E402
from iprompt_ros.ros.vision import (MAX_FRUITS, RIPE, UNRIPE, detection_array,  # noqa: E402
                                    from_detection_array)

from helpers.optional import require  # noqa: E402

require('hypothesis')
require('rosbags')
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

#: The RIHS01 hashes of the upstream Jazzy types (vision_msgs 4.1.1, branch ros2), as rosidl
#: generates them from the upstream sources (their ``*__description.c``).
UPSTREAM_HASHES = {
    'vision_msgs/msg/Detection3DArray':
        'RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018',
    'vision_msgs/msg/Detection3D':
        'RIHS01_ddd703be132ab0b69d33121f1bb034132bfbb3b0ac5f9fb1516005ba1c8a265b',
    'vision_msgs/msg/ObjectHypothesisWithPose':
        'RIHS01_41c12344c0396c48b81df12467c192d99b2a0eb1463c5c37194e4223251c80bc',
    'vision_msgs/msg/ObjectHypothesis':
        'RIHS01_51da43cec11c01957a64d1e05a24acd18aae7745ec30b74348ad5f6d634f7f90',
    'vision_msgs/msg/BoundingBox3D':
        'RIHS01_bbb73a65c163d7f9bb29009c7bde9f7faa576bd2d23299c4511d19230dab4698',
}


# -------------------------------------------------------------------------------- the message type

def test_fields_are_the_jazzy_ones():
    # 4.x: Detection3D has an id and no source_cloud, a hypothesis is class_id + score.
    assert list(Detection3DArray.get_fields_and_field_types().items()) == [
        ('header', 'std_msgs/Header'), ('detections', 'sequence<vision_msgs/Detection3D>')]
    assert list(Detection3D.get_fields_and_field_types().items()) == [
        ('header', 'std_msgs/Header'),
        ('results', 'sequence<vision_msgs/ObjectHypothesisWithPose>'),
        ('bbox', 'vision_msgs/BoundingBox3D'),
        ('id', 'string'),
    ]
    assert list(ObjectHypothesisWithPose.get_fields_and_field_types().items()) == [
        ('hypothesis', 'vision_msgs/ObjectHypothesis'),
        ('pose', 'geometry_msgs/PoseWithCovariance'),
    ]
    assert list(ObjectHypothesis.get_fields_and_field_types().items()) == [
        ('class_id', 'string'), ('score', 'double')]
    assert list(BoundingBox3D.get_fields_and_field_types().items()) == [
        ('center', 'geometry_msgs/Pose'), ('size', 'geometry_msgs/Vector3')]


@pytest.mark.parametrize('type_name', sorted(UPSTREAM_HASHES))
def test_type_hashes_are_upstream(type_name):
    assert definitions.type_hash(type_name) == UPSTREAM_HASHES[type_name]


def test_type_hash_in_c_type_support():
    class TypeHash(ctypes.Structure):
        # rosidl_runtime_c/type_hash.h: struct { uint8_t version; uint8_t value[32]; }
        _fields_ = [('version', ctypes.c_uint8), ('value', ctypes.c_uint8 * 32)]

    # Found through LD_LIBRARY_PATH: the venv's lib/ (the wheels' bootstrapper) or /opt/ros/jazzy.
    function = ctypes.CDLL('libvision_msgs__rosidl_generator_c.so').__getattr__(
        'vision_msgs__msg__Detection3DArray__get_type_hash')
    function.restype, function.argtypes = ctypes.POINTER(TypeHash), [ctypes.c_void_p]
    found = function(None).contents
    assert found.version == 1
    assert 'RIHS01_' + bytes(found.value).hex() == \
        UPSTREAM_HASHES['vision_msgs/msg/Detection3DArray']


def test_installed_definitions_are_this_repositorys_copy():
    # Where apt's vision_msgs is installed this checks the copy in interfaces/ is verbatim.
    share = definitions.package_share('vision_msgs') / 'msg'
    copies = sorted((ROOT / 'interfaces' / 'vision_msgs' / 'msg').glob('*.msg'))
    assert len(copies) == 5
    for copy in copies:
        assert (share / copy.name).read_text().rstrip('\n') == copy.read_text().rstrip('\n')


def test_a_bag_embeds_the_whole_definition():
    found = definitions.message_definition('vision_msgs/msg/Detection3DArray')
    written = [line[5:] for line in found.text.splitlines() if line.startswith('MSG: ')]
    assert sorted(written) == sorted([
        'std_msgs/Header', 'builtin_interfaces/Time', 'vision_msgs/Detection3D',
        'vision_msgs/BoundingBox3D', 'geometry_msgs/Pose', 'geometry_msgs/Point',
        'geometry_msgs/Quaternion', 'geometry_msgs/Vector3',
        'vision_msgs/ObjectHypothesisWithPose', 'geometry_msgs/PoseWithCovariance',
        'vision_msgs/ObjectHypothesis'])
    store = get_typestore(Stores.EMPTY)     # an independent hash of the text a bag embeds
    store.register(get_types_from_msg(found.text, found.type_name))
    assert store.hash_rihs01(found.type_name) == found.type_hash \
        == UPSTREAM_HASHES[found.type_name]


# ------------------------------------------------------------------------------------- round trip

# A string rclpy can encode: no NUL, no lone surrogate.
CHARACTERS = st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',))
COORDINATE = st.floats(-1e3, 1e3, allow_nan=False)


@st.composite
def detections(draw):
    n = draw(st.integers(0, 12))
    factors = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=9 * n, max_size=9 * n)))
    factors = factors.reshape(n, 3, 3) * draw(st.floats(1e-6, 1.0))
    return {
        'frame_id': draw(st.text(CHARACTERS, max_size=12)),
        'stamp': draw(st.floats(0.0, 1e6)),
        'positions': np.array(draw(st.lists(COORDINATE, min_size=3 * n, max_size=3 * n)),
                              dtype=float).reshape(n, 3),
        'covariances': factors @ factors.transpose(0, 2, 1),
        'ripe': np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool),
        'scores': np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)),
                           dtype=float),
        'ids': draw(st.lists(st.text(CHARACTERS, max_size=8), min_size=n, max_size=n,
                             unique=True)),
        'radius': draw(st.floats(1e-4, 0.1)),
    }


@settings(max_examples=80, deadline=None)
@given(detections())
def test_round_trip_over_the_wire(values):
    message = detection_array(**values)
    received = deserialize_message(serialize_message(message), Detection3DArray)
    found = from_detection_array(received)
    assert set(found) == {'positions', 'covariances', 'ripe', 'scores', 'ids', 'frame_id', 'stamp',
                          'stem_directions'}
    n = len(values['positions'])
    np.testing.assert_allclose(found['stem_directions'], np.tile([0.0, 0.0, 1.0], (n, 1)))
    assert found['positions'].shape == (n, 3) and found['covariances'].shape == (n, 3, 3)
    assert found['ripe'].dtype == bool
    for key in ('positions', 'covariances', 'ripe', 'scores'):
        np.testing.assert_array_equal(found[key], values[key])
    assert found['ids'] == values['ids']
    assert found['frame_id'] == values['frame_id']
    assert found['stamp'] == pytest.approx(values['stamp'], abs=1e-9)


def test_layout_of_one_detection():
    covariance = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.25], [0.5, 0.25, 2.0]]) * 1e-6
    message = detection_array('arm_base', Time(sec=12, nanosec=5), [[0.1, -0.2, 0.3]],
                              covariance[None], [False], [0.75], ['track-7'], 0.015)
    assert message.header.frame_id == 'arm_base'
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (12, 5)
    (detection,) = message.detections
    assert detection.id == 'track-7' and detection.header == message.header
    (result,) = detection.results
    assert (result.hypothesis.class_id, result.hypothesis.score) == (UNRIPE, 0.75)
    pose = result.pose.pose
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.1, -0.2, 0.3)
    assert (pose.orientation.x, pose.orientation.y, pose.orientation.z,
            pose.orientation.w) == (0.0, 0.0, 0.0, 1.0)
    full = np.asarray(result.pose.covariance).reshape(6, 6)     # row-major, x y z first
    np.testing.assert_array_equal(full[:3, :3], covariance)
    assert not full[3:].any() and not full[:, 3:].any()
    assert detection.bbox.center == pose
    assert (detection.bbox.size.x, detection.bbox.size.y, detection.bbox.size.z) == (0.03,) * 3


def test_the_best_scoring_hypothesis_is_taken():
    message = detection_array('base', 0.0, [[1.0, 2.0, 3.0]], np.eye(3)[None], [True], [0.25],
                              ['a'], 0.02)
    other = ObjectHypothesisWithPose(hypothesis=ObjectHypothesis(class_id=UNRIPE, score=0.5))
    other.pose.pose.position.x = 9.0
    message.detections[0].results.append(other)
    found = from_detection_array(message)
    assert found['ripe'].tolist() == [False] and found['scores'].tolist() == [0.5]
    assert found['positions'].tolist() == [[9.0, 0.0, 0.0]]
    np.testing.assert_array_equal(found['covariances'][0], np.zeros((3, 3)))


def test_empty_track_ids_and_detection_headers_are_accepted():
    message = detection_array('base', 1.5, np.zeros((2, 3)), np.zeros((2, 3, 3)), [True, False],
                              [1.0, 0.0], ['', ''], 0.02)
    for detection in message.detections:
        detection.header.frame_id = ''
    assert from_detection_array(message)['ids'] == ['', '']


# -------------------------------------------------------------------------------------- refusals

def good(n: int = 3) -> Detection3DArray:
    return detection_array('base', 7.25, np.arange(3.0 * n).reshape(n, 3),
                           np.repeat(np.eye(3)[None] * 1e-4, n, axis=0), np.arange(n) % 2 == 0,
                           np.full(n, 0.9), [f't{i}' for i in range(n)], 0.02)


def refused(message, match: str, **options) -> DetectionError:
    with pytest.raises(DetectionError, match=match) as caught:
        from_detection_array(message, **options)
    assert isinstance(caught.value, IPrompError)
    assert '\n' not in str(caught.value) and len(str(caught.value)) < 400
    return caught.value


def set_covariance(message, i: int, block: np.ndarray) -> None:
    full = np.zeros((6, 6))
    full[:3, :3] = block
    message.detections[i].results[0].pose.covariance = full.ravel()


def test_more_than_max_fruits():
    refused(good(3), '3 detections exceed max_fruits = 2', max_fruits=2)
    from_detection_array(good(3), max_fruits=3)
    message = Detection3DArray(detections=[Detection3D()] * (MAX_FRUITS + 1))
    refused(message, f'{MAX_FRUITS + 1} detections exceed max_fruits = {MAX_FRUITS}')


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('where', ['position', 'orientation', 'score', 'covariance', 'bbox'])
def test_non_finite_numbers(where, bad):
    message = good()
    result = message.detections[1].results[0]
    if where == 'position':
        result.pose.pose.position.y = bad
    elif where == 'orientation':
        result.pose.pose.orientation.w = bad
    elif where == 'score':
        result.hypothesis.score = bad
    elif where == 'covariance':
        values = np.array(result.pose.covariance)
        values[35] = bad    # outside the block read: still a malformed message
        result.pose.covariance = values
    else:
        message.detections[1].bbox.size.z = bad
    refused(message, '#1: .*NaN or infinite')


def test_covariance_not_symmetric():
    message = good()
    set_covariance(message, 2, np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    refused(message, '#2: the position covariance is not symmetric')


@pytest.mark.parametrize('block', [np.diag([1.0, 1.0, -1e-3]),
                                   np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
                                   -np.eye(3) * 1e300])
def test_covariance_not_positive_semi_definite(block):
    message = good()
    set_covariance(message, 0, block)
    refused(message, '#0: the position covariance is not positive semi-definite')


def test_tiny_rounding_in_a_covariance_is_accepted():
    message = good()
    block = np.eye(3) * 1e-4
    block[0, 1], block[1, 0] = 1e-5, 1e-5 * (1 + 1e-12)
    set_covariance(message, 0, block)
    from_detection_array(message)


@pytest.mark.parametrize('class_id', ['Ripe', 'rotten', '', 'x' * 10_000 + '\nforged log line'])
def test_unknown_class_id(class_id):
    message = good()
    message.detections[2].results[0].hypothesis.class_id = class_id
    error = refused(message, '#2: unknown class id')
    assert 'forged' not in str(error)


def test_unknown_class_id_in_a_second_hypothesis():
    message = good()
    message.detections[0].results.append(
        ObjectHypothesisWithPose(hypothesis=ObjectHypothesis(class_id='leaf', score=0.1)))
    refused(message, "#0: unknown class id 'leaf'")


def test_no_hypothesis():
    message = good()
    message.detections[1].results = []
    refused(message, '#1 has no hypothesis')


def test_a_detection_in_another_frame():
    message = good()
    message.detections[1].header.frame_id = 'camera'
    refused(message, "#1 is in frame 'camera', the array in 'base'")


def test_repeated_track_id():
    message = good()
    message.detections[2].id = 't0'
    refused(message, "#0 and #2 have the same track id 't0'")


def test_header_stamp_not_normalised():
    message = good()
    message.header.stamp.nanosec = 1_000_000_000
    refused(message, 'nanosec = 1000000000')


def covariance_values(factors: list[float]) -> np.ndarray:
    full = np.zeros((6, 6))
    block = np.reshape(factors, (3, 3))
    full[:3, :3] = block @ block.T
    return full.ravel()


# Mostly what a detector sends, now and then a value of any kind (NaN, 1e308, -0.0, a negative
# variance): enough messages are read, and the others fail at each check in turn rather than all
# at the first.
FINITE = st.floats(-10.0, 10.0)
NUMBER = st.one_of(FINITE, FINITE, FINITE, FINITE, FINITE, FINITE, st.floats())
COVARIANCE = st.one_of(
    *[st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9).map(covariance_values)] * 6,
    st.lists(NUMBER, min_size=36, max_size=36).map(np.array),
)


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_any_message_is_read_or_refused_with_a_reason(data):
    message = Detection3DArray()
    message.header.frame_id = 'base'
    for _ in range(data.draw(st.integers(0, 4))):
        detection = Detection3D(id=data.draw(st.sampled_from(['', 'a', 'b', 'c', 'd'])))
        detection.header.frame_id = data.draw(st.sampled_from(['', 'camera'] + ['base'] * 7))
        for _ in range(data.draw(st.sampled_from([1] * 6 + [2, 0]))):
            result = ObjectHypothesisWithPose(hypothesis=ObjectHypothesis(
                class_id=data.draw(st.sampled_from([RIPE, UNRIPE] * 4 + ['other'])),
                score=data.draw(NUMBER)))
            result.pose.pose.position.x = data.draw(NUMBER)
            result.pose.covariance = data.draw(COVARIANCE)
            detection.results.append(result)
        detection.bbox.size.x = data.draw(NUMBER)
        message.detections.append(detection)
    received = deserialize_message(serialize_message(message), Detection3DArray)
    try:
        found = from_detection_array(received)
    except DetectionError as exc:
        assert '\n' not in str(exc)
    else:
        assert np.isfinite(found['positions']).all() and np.isfinite(found['scores']).all()
        assert len(found['ids']) == len(message.detections)


# ----------------------------------------------------------------------------- what is not written

@pytest.mark.parametrize('change, error', [
    ({'positions': np.zeros((2, 2))}, ShapeError),
    ({'covariances': np.zeros((2, 3))}, ShapeError),
    ({'ripe': np.array([1, 0])}, ShapeError),
    ({'scores': np.zeros(3)}, ShapeError),
    ({'ids': ['a']}, ShapeError),
    ({'ids': ['a', 2]}, ParameterError),
    ({'radius': 0.0}, ParameterError),
    ({'radius': math.nan}, ParameterError),
    ({'stamp': math.inf}, ParameterError),
    ({'stamp': 2.0**40}, ParameterError),
    ({'positions': np.array([[0.0, math.nan, 0.0], [0.0, 0.0, 0.0]])}, DetectionError),
    ({'covariances': np.array([np.eye(3), -np.eye(3)])}, DetectionError),
])
def test_what_would_be_refused_is_not_written(change, error):
    values = {'frame_id': 'base', 'stamp': 1.0, 'positions': np.zeros((2, 3)),
              'covariances': np.zeros((2, 3, 3)), 'ripe': np.array([True, False]),
              'scores': np.ones(2), 'ids': ['a', 'b'], 'radius': 0.02}
    with pytest.raises(error):
        detection_array(**{**values, **change})


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.05, 1)), min_size=1,
                max_size=8))
def test_stem_directions_ride_on_the_pose_orientation(directions):
    """u_stem as a PoseArray detection carries it: +z of the pose's orientation."""
    u = np.array(directions, dtype=float)
    u /= np.linalg.norm(u, axis=1)[:, None]
    n = len(u)
    message = detection_array('arm_base', 1.0, np.zeros((n, 3)), np.zeros((n, 3, 3)),
                              np.ones(n, dtype=bool), np.ones(n), [''] * n, 0.015,
                              stem_directions=u)
    found = from_detection_array(deserialize_message(serialize_message(message),
                                                     Detection3DArray))
    np.testing.assert_allclose(found['stem_directions'], u, atol=1e-9)
