"""Between ROS messages and the numeric core: detections in, trajectories and markers out.

The reports are in :mod:`iprompt_ros.ros.reports`.

Pose convention (docs/paper-reading.md): a detected fruit's position is its centre and its
orientation a quaternion whose local +z axis is u_stem, the unit vector from the fruit towards its
stem's root.
"""

from __future__ import annotations

import math
from array import array
from typing import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, PoseArray
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from iprompt_ros.control.stamps import sec_nanosec, split_seconds
from iprompt_ros.errors import IPrompError
from iprompt_ros.planning.frames import FrameTransform
from iprompt_ros.planning.picking import Plan
from iprompt_ros.planning.scene import Scene

#: A quaternion whose norm is further than this from 1 is refused rather than normalised.
QUATERNION_NORM_TOLERANCE = 1e-2


class DetectionError(IPrompError):
    """A detection message cannot be turned into a scene; the message says why."""


class JointStateError(IPrompError):
    """A JointState message cannot tell where the arm is; the message says why."""


def arm_joint_positions(names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
                        effort: Sequence[float], joint_names: Sequence[str]) -> np.ndarray:
    """Return the positions of ``joint_names`` (3,) from a JointState's fields, checked as a whole.

    A JointState may legally leave ``position`` empty (a velocity-only driver) or carry joints of
    other devices; it tells where the arm is only if every array matches ``name`` in length
    (velocity and effort may be empty), the names are distinct, the arm's joints are among them and
    every position is finite.

    Raises
    ------
    JointStateError
    """
    names = list(names)
    n = len(names)
    if len(position) != n:
        raise JointStateError(f'{n} joint name(s) but {len(position)} position(s)'
                              + (' (a velocity-only driver?)' if not len(position) else ''))
    for field, values in (('velocity', velocity), ('effort', effort)):
        if len(values) not in (0, n):
            raise JointStateError(f'{n} joint name(s) but {len(values)} {field} value(s)')
    if len(set(names)) != n:
        raise JointStateError(
            f'joint names repeat: {sorted({x for x in names if names.count(x) > 1})}'
        )
    missing = [j for j in joint_names if j not in names]
    if missing:
        raise JointStateError(f'the arm\'s joint(s) {missing} are missing (got {names[:10]})')
    values = np.asarray(position, dtype=float)
    if not np.all(np.isfinite(values)):
        raise JointStateError(f'positions hold NaN or infinite values: {values[:10].tolist()}')
    return values[[names.index(j) for j in joint_names]]


def arm_joint_velocities(names: Sequence[str], velocity: Sequence[float],
                         joint_names: Sequence[str]) -> np.ndarray | None:
    """Return the velocities of ``joint_names`` (3,) from a JointState the arm's position came in.

    None when the state leaves ``velocity`` empty (legal) or holds a non-finite one: a re-plan then
    starts at rest. Call after :func:`arm_joint_positions` accepted the state.
    """
    names = list(names)
    if len(velocity) != len(names):
        return None
    values = np.asarray(velocity, dtype=float)[[names.index(j) for j in joint_names]]
    return values if np.all(np.isfinite(values)) else None


def pose_values(poses: Sequence[Pose]) -> np.ndarray:
    """[x, y, z, qx, qy, qz, qw] of each pose, shape (n, 7)."""
    values = np.empty((len(poses), 7))
    for i, pose in enumerate(poses):
        p, q = pose.position, pose.orientation
        values[i] = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    return values


def poses_to_arrays(values: np.ndarray, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 3) and stem directions u_stem (n, 3) of poses given as ``values (n, 7)``.

    Raises
    ------
    DetectionError
        A coordinate is NaN or infinite, or a quaternion is zero or far from unit length.
    """
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise DetectionError(
            f'{label} pose #{i} has a NaN or infinite value: {values[i].tolist()}'
        )
    quaternions = values[:, 3:]
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise DetectionError(
            f'{label} pose #{i}: orientation quaternion has norm {norms[i]:.6g}, not 1 '
            f'(its +z axis is the stem direction)'
        )
    x, y, z, w = (quaternions / norms[:, None]).T
    # The third column of the rotation matrix: where the fruit's local +z axis (u_stem) points.
    directions = np.stack(
        [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1
    )
    return values[:, :3], directions


def scene_from_arrays(
    ripe_frame: str,
    ripe: np.ndarray,
    unripe_frame: str,
    unripe: np.ndarray,
    frame_id: str,
    table_top_z: float,
    max_fruits: int,
) -> Scene:
    """Return a scene from ripe and unripe poses ``(n, 7)`` and their frames.

    The fruits' ids are ``ripe_<i>`` and ``unripe_<i>``.

    Raises
    ------
    DetectionError, SceneError
        Wrong frame, too many or no poses, bad values, stems that never reach the table top.
    """
    for label, frame in (('ripe', ripe_frame), ('unripe', unripe_frame)):
        if frame != frame_id:
            raise DetectionError(
                f'{label} detections are in frame {frame!r}, expected {frame_id!r}'
            )
    total = len(ripe) + len(unripe)
    if total > max_fruits:
        raise DetectionError(f'{total} detections exceed max_fruits = {max_fruits}')
    if total == 0:
        raise DetectionError('no detections: both pose arrays are empty')
    ripe_positions, ripe_directions = poses_to_arrays(ripe, 'ripe')
    unripe_positions, unripe_directions = poses_to_arrays(unripe, 'unripe')
    ids = [f'ripe_{i}' for i in range(len(ripe))] + [f'unripe_{i}' for i in range(len(unripe))]
    return Scene.from_detections(
        np.concatenate([ripe_positions, unripe_positions]),
        np.concatenate([ripe_directions, unripe_directions]),
        np.arange(total) < len(ripe),
        table_top_z,
        ids=ids,
        frame_id=frame_id,
    )


def scene_from_detections(ripe: PoseArray, unripe: PoseArray, frame_id: str, table_top_z: float,
                          max_fruits: int, transform: FrameTransform | None = None) -> Scene:
    """:func:`scene_from_arrays` for PoseArray messages.

    An array in ``transform.child`` (planner_node's ``detection_frame``) is taken into ``frame_id``
    through ``transform`` first.
    """
    total = len(ripe.poses) + len(unripe.poses)
    if total > max_fruits:
        raise DetectionError(f'{total} detections exceed max_fruits = {max_fruits}')
    return scene_from_arrays(*in_frame(ripe, frame_id, transform),
                             *in_frame(unripe, frame_id, transform), frame_id, table_top_z,
                             max_fruits)


def in_frame(message: PoseArray, frame_id: str, transform: FrameTransform | None
             ) -> tuple[str, np.ndarray]:
    """Return the frame and the poses (n, 7) of ``message``, in ``frame_id`` where it can.

    An array in ``transform.child`` (planner_node's ``detection_frame``) is taken into
    ``frame_id`` through ``transform``; any other keeps its own frame.
    """
    values = pose_values(message.poses)
    if transform is not None and message.header.frame_id == transform.child:
        return frame_id, transform.apply(values)
    return message.header.frame_id, values


def pose(position: Iterable[float], stem_direction: Iterable[float]) -> Pose:
    """Return a fruit pose: centre ``position``, orientation turning +z onto ``stem_direction``.

    The turn is the shortest arc.
    """
    p = Pose()
    p.position.x, p.position.y, p.position.z = (float(v) for v in position)
    u = np.asarray(stem_direction, dtype=float)
    u = u / np.linalg.norm(u)
    axis = np.cross([0.0, 0.0, 1.0], u)
    s, c = np.linalg.norm(axis), float(u[2])
    if s < 1e-12:
        q = (0.0, 0.0, 0.0, 1.0) if c > 0 else (1.0, 0.0, 0.0, 0.0)
    else:
        half = math.atan2(s, c) / 2.0
        ax = axis / s * math.sin(half)
        q = (float(ax[0]), float(ax[1]), float(ax[2]), math.cos(half))
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    return p


def pose_arrays_from_scene(
    scene: Scene, stamp: Time | None = None, positions: np.ndarray | None = None
) -> tuple[PoseArray, PoseArray]:
    """Ripe and unripe PoseArrays of ``scene`` (or of the same fruits at ``positions (n, 3)``)."""
    positions = scene.positions if positions is None else positions
    arrays = []
    for ripe in (True, False):
        message = PoseArray(header=Header(stamp=stamp or Time(), frame_id=scene.frame_id))
        for i in np.flatnonzero(scene.ripe == ripe):
            message.poses.append(pose(positions[i], scene.stem_roots[i] - positions[i]))
        arrays.append(message)
    return arrays[0], arrays[1]


def duration(seconds: float) -> Duration:
    """Return a builtin_interfaces Duration of float seconds, to the nearest nanosecond.

    The rounding is :mod:`.stamps`'s.
    """
    sec, nanosec = sec_nanosec(seconds)
    return Duration(sec=sec, nanosec=nanosec)


def time_stamp(seconds: float) -> Time:
    """Return a builtin_interfaces Time of float seconds, to the nearest nanosecond.

    The rounding is :mod:`.stamps`'s.
    """
    sec, nanosec = sec_nanosec(seconds)
    return Time(sec=sec, nanosec=nanosec)


def to_seconds(value: Duration | Time) -> float:
    return value.sec + value.nanosec * 1e-9


def _doubles(row: np.ndarray) -> array:
    values = array('d')
    values.frombytes(np.ascontiguousarray(row, dtype=float).tobytes())
    return values


def joint_trajectory(plan: Plan, frame_id: str, stamp: Time | None = None,
                     first: int = 0) -> JointTrajectory:
    """Return the plan's joint path as a JointTrajectory, from sample ``first`` on.

    Positions, velocities and accelerations per point. A re-plan that preempts a running goal
    leaves out its first sample (the arm's position when it was planned,
    :func:`iprompt_ros.behaviour.closed_loop.preempting_samples`): the controller starts from the
    arm's state.
    """
    message = JointTrajectory(header=Header(stamp=stamp or Time(), frame_id=frame_id),
                              joint_names=list(plan.joint_names))
    seconds, nanoseconds = split_seconds(plan.times[first:])
    # array('d') fields skip the generated setters' per-element checks: ten times faster than
    # lists.
    for q, v, a, sec, nsec in zip(
        plan.joint_positions[first:],
        plan.joint_velocities[first:],
        plan.joint_accelerations[first:],
        seconds.tolist(),
        nanoseconds.tolist(),
    ):
        point = JointTrajectoryPoint(time_from_start=Duration(sec=sec, nanosec=nsec))
        point.positions, point.velocities, point.accelerations = (
            _doubles(q),
            _doubles(v),
            _doubles(a),
        )
        message.points.append(point)
    return message


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _points(array: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(array, dtype=float).tolist()]


def path_markers(
    plan: Plan, frame_id: str, stamp: Time | None = None, tube_every: int = 4
) -> MarkerArray:
    """Return the RViz / Foxglove markers of the I-ProMP.

    They show the mean path, the +-2 sigma tube, the via-points, the pushed poses and the stems.
    The tube is drawn as ellipsoids every ``tube_every`` samples, each 4 sigma across along x, y,
    z.
    """
    header = Header(stamp=stamp or Time(), frame_id=frame_id)
    markers = [Marker(header=header, action=Marker.DELETEALL)]

    def marker(ns: str, kind: int, marker_id: int = 0, **fields) -> Marker:
        m = Marker(header=header, ns=ns, id=marker_id, type=kind, action=Marker.ADD, **fields)
        m.pose.orientation.w = 1.0
        return m

    mean = marker(
        'mean_path', Marker.LINE_STRIP, color=_color(0.1, 0.3, 1.0), points=_points(plan.positions)
    )
    mean.scale.x = 0.003
    markers.append(mean)
    sigma = np.sqrt(np.maximum(np.einsum('nii->ni', plan.covariances), 0.0))
    for k, i in enumerate(range(0, len(plan.positions), tube_every)):
        tube = marker('tube_2sigma', Marker.SPHERE, k, color=_color(0.1, 0.3, 1.0, 0.15))
        tube.pose.position = _points(plan.positions[i:i + 1])[0]
        tube.scale.x, tube.scale.y, tube.scale.z = (float(max(4.0 * s, 1e-4)) for s in sigma[i])
        markers.append(tube)
    via = marker(
        'via_points',
        Marker.SPHERE_LIST,
        color=_color(1.0, 0.8, 0.0),
        points=_points(plan.via_points),
    )
    via.scale.x = via.scale.y = via.scale.z = 0.008
    markers.append(via)
    if plan.pushes:
        pushed = marker('pushed_poses', Marker.SPHERE_LIST, color=_color(0.6, 1.0, 0.6, 0.8),
                        points=_points([p.pushed_position for p in plan.pushes]))
        pushed.scale.x = pushed.scale.y = pushed.scale.z = 0.03
        stems = marker(
            'pushed_stems',
            Marker.LINE_LIST,
            color=_color(0.1, 0.6, 0.1),
            points=_points([v for p in plan.pushes for v in (p.root, p.pushed_position)]),
        )
        stems.scale.x = 0.003
        markers += [pushed, stems]
    return MarkerArray(markers=markers)
