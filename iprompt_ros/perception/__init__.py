"""Perception: what a camera and a detector make of the world, and the fruits tracked over frames.

:mod:`~iprompt_ros.perception.camera`
    A pinhole RGB-D camera (:class:`Camera`): pose, intrinsics, pixels to points and back.
:mod:`~iprompt_ros.perception.detections`
    An :class:`Observation` (what the world shows a detector) and its :class:`Detections`.
:mod:`~iprompt_ros.perception.detector`
    The detector models ``truth``, ``noise`` and ``camera`` (:func:`detector_model`): any callable
    ``Observation -> Detections`` is one.
:mod:`~iprompt_ros.perception.pairing`
    :class:`FramePairer`: a frame's ripe and unripe arrays paired by stamp, whatever their order.
:mod:`~iprompt_ros.perception.tracker`
    :class:`FruitTracker`: detections fused over frames, one estimate and covariance per fruit.
:mod:`~iprompt_ros.perception.params`
    The camera's and the detector model's parameters (``config/harvester_sim.yaml``).

No ROS, no pybullet: the simulation renders the frames (:mod:`iprompt_ros.sim.camera`), the nodes
carry the detections (vision_msgs/Detection3DArray).
"""

from iprompt_ros.perception.camera import Camera
from iprompt_ros.perception.detections import Detections, Frame, Observation
from iprompt_ros.perception.detector import (CameraDetector, DetectorModel, NoiseDetector,
                                             TruthDetector, detector_model, fit_sphere)
from iprompt_ros.perception.pairing import FramePairer
from iprompt_ros.perception.params import CameraParams, DetectorParams
from iprompt_ros.perception.tracker import FruitTracker, Track

__all__ = ['Camera', 'CameraDetector', 'CameraParams', 'DetectorModel', 'DetectorParams',
           'Detections', 'Frame', 'FramePairer', 'FruitTracker', 'NoiseDetector', 'Observation',
           'Track', 'TruthDetector', 'detector_model', 'fit_sphere']
