"""Between ROS messages and the numeric core: detections in, trajectories, markers and reports out.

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
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from iprompt_ros.errors import IPrompError
from iprompt_ros.planner import Plan
from iprompt_ros.ros.stamps import sec_nanosec, split_seconds
from iprompt_ros.scene import Scene

#: A quaternion whose norm is further than this from 1 is refused rather than normalised.
QUATERNION_NORM_TOLERANCE = 1e-2


class DetectionError(IPrompError):
    """A detection message cannot be turned into a scene; the message says why."""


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
        raise DetectionError(f'{label} pose #{i} has a NaN or infinite value: {values[i].tolist()}')
    quaternions = values[:, 3:]
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise DetectionError(f'{label} pose #{i}: orientation quaternion has norm {norms[i]:.6g}, not 1 '
                             f'(its +z axis is the stem direction)')
    x, y, z, w = (quaternions / norms[:, None]).T
    # The third column of the rotation matrix: where the fruit's local +z axis (u_stem) points.
    directions = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return values[:, :3], directions


def scene_from_arrays(ripe_frame: str, ripe: np.ndarray, unripe_frame: str, unripe: np.ndarray, frame_id: str,
                      table_top_z: float, max_fruits: int) -> Scene:
    """A scene from ripe and unripe poses ``(n, 7)`` and their frames; ids ``ripe_<i>``, ``unripe_<i>``.

    Raises
    ------
    DetectionError, SceneError
        Wrong frame, too many or no poses, bad values, stems that never reach the table top.
    """
    for label, frame in (('ripe', ripe_frame), ('unripe', unripe_frame)):
        if frame != frame_id:
            raise DetectionError(f'{label} detections are in frame {frame!r}, expected {frame_id!r}')
    total = len(ripe) + len(unripe)
    if total > max_fruits:
        raise DetectionError(f'{total} detections exceed max_fruits = {max_fruits}')
    if total == 0:
        raise DetectionError('no detections: both pose arrays are empty')
    ripe_positions, ripe_directions = poses_to_arrays(ripe, 'ripe')
    unripe_positions, unripe_directions = poses_to_arrays(unripe, 'unripe')
    ids = [f'ripe_{i}' for i in range(len(ripe))] + [f'unripe_{i}' for i in range(len(unripe))]
    return Scene.from_detections(np.concatenate([ripe_positions, unripe_positions]),
                                 np.concatenate([ripe_directions, unripe_directions]),
                                 np.arange(total) < len(ripe), table_top_z, ids=ids, frame_id=frame_id)


def scene_from_detections(ripe: PoseArray, unripe: PoseArray, frame_id: str, table_top_z: float,
                          max_fruits: int) -> Scene:
    """:func:`scene_from_arrays` for PoseArray messages."""
    total = len(ripe.poses) + len(unripe.poses)
    if total > max_fruits:
        raise DetectionError(f'{total} detections exceed max_fruits = {max_fruits}')
    return scene_from_arrays(ripe.header.frame_id, pose_values(ripe.poses), unripe.header.frame_id,
                             pose_values(unripe.poses), frame_id, table_top_z, max_fruits)


def pose(position: Iterable[float], stem_direction: Iterable[float]) -> Pose:
    """A fruit pose: centre ``position``, orientation turning +z onto ``stem_direction`` (shortest arc)."""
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


def pose_arrays_from_scene(scene: Scene, stamp: Time | None = None, positions: np.ndarray | None = None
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
    """A builtin_interfaces Duration of float seconds, to the nearest nanosecond (:mod:`.stamps`)."""
    sec, nanosec = sec_nanosec(seconds)
    return Duration(sec=sec, nanosec=nanosec)


def time_stamp(seconds: float) -> Time:
    """A builtin_interfaces Time of float seconds, to the nearest nanosecond (:mod:`.stamps`)."""
    sec, nanosec = sec_nanosec(seconds)
    return Time(sec=sec, nanosec=nanosec)


def to_seconds(value: Duration | Time) -> float:
    return value.sec + value.nanosec * 1e-9


def _doubles(row: np.ndarray) -> array:
    values = array('d')
    values.frombytes(np.ascontiguousarray(row, dtype=float).tobytes())
    return values


def joint_trajectory(plan: Plan, frame_id: str, stamp: Time | None = None) -> JointTrajectory:
    """The plan's joint path as a JointTrajectory (positions, velocities, accelerations per point)."""
    message = JointTrajectory(header=Header(stamp=stamp or Time(), frame_id=frame_id),
                              joint_names=list(plan.joint_names))
    seconds, nanoseconds = split_seconds(plan.times)
    # array('d') fields skip the generated setters' per-element checks: ten times faster than lists.
    for q, v, a, sec, nsec in zip(plan.joint_positions, plan.joint_velocities, plan.joint_accelerations,
                                  seconds.tolist(), nanoseconds.tolist()):
        point = JointTrajectoryPoint(time_from_start=Duration(sec=sec, nanosec=nsec))
        point.positions, point.velocities, point.accelerations = _doubles(q), _doubles(v), _doubles(a)
        message.points.append(point)
    return message


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _points(array: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(array, dtype=float).tolist()]


def path_markers(plan: Plan, frame_id: str, stamp: Time | None = None, tube_every: int = 4) -> MarkerArray:
    """RViz / Foxglove markers of the I-ProMP: mean path, +-2 sigma tube, via-points, pushed poses and stems.

    The tube is drawn as ellipsoids every ``tube_every`` samples, each 4 sigma across along x, y, z.
    """
    header = Header(stamp=stamp or Time(), frame_id=frame_id)
    markers = [Marker(header=header, action=Marker.DELETEALL)]

    def marker(ns: str, kind: int, marker_id: int = 0, **fields) -> Marker:
        m = Marker(header=header, ns=ns, id=marker_id, type=kind, action=Marker.ADD, **fields)
        m.pose.orientation.w = 1.0
        return m

    mean = marker('mean_path', Marker.LINE_STRIP, color=_color(0.1, 0.3, 1.0), points=_points(plan.positions))
    mean.scale.x = 0.003
    markers.append(mean)
    sigma = np.sqrt(np.maximum(np.einsum('nii->ni', plan.covariances), 0.0))
    for k, i in enumerate(range(0, len(plan.positions), tube_every)):
        tube = marker('tube_2sigma', Marker.SPHERE, k, color=_color(0.1, 0.3, 1.0, 0.15))
        tube.pose.position = _points(plan.positions[i:i + 1])[0]
        tube.scale.x, tube.scale.y, tube.scale.z = (float(max(4.0 * s, 1e-4)) for s in sigma[i])
        markers.append(tube)
    via = marker('via_points', Marker.SPHERE_LIST, color=_color(1.0, 0.8, 0.0), points=_points(plan.via_points))
    via.scale.x = via.scale.y = via.scale.z = 0.008
    markers.append(via)
    if plan.pushes:
        pushed = marker('pushed_poses', Marker.SPHERE_LIST, color=_color(0.6, 1.0, 0.6, 0.8),
                        points=_points([p.pushed_position for p in plan.pushes]))
        pushed.scale.x = pushed.scale.y = pushed.scale.z = 0.03
        stems = marker('pushed_stems', Marker.LINE_LIST, color=_color(0.1, 0.6, 0.1),
                       points=_points([v for p in plan.pushes for v in (p.root, p.pushed_position)]))
        stems.scale.x = 0.003
        markers += [pushed, stems]
    return MarkerArray(markers=markers)


def _values(pairs: Iterable[tuple[str, object]]) -> list[KeyValue]:
    return [KeyValue(key=str(k), value=str(v)) for k, v in pairs]


def plan_report(plan: Plan, node_name: str, stamp: Time | None = None,
                detections_stamp: Time | None = None, scene: str = '') -> DiagnosticArray:
    """SIP's decisions and the plan's figures as a DiagnosticArray: one status for the plan, one per
    decision about a bottom-subset neighbour. ``start`` and ``detections_stamp`` are what the plan was
    made from, so a recorded run can be planned again (``iprompt-replay --replan``); ``scene`` names
    the scene being picked (planner_node's ``scene`` parameter), so a bag says where a plan belongs."""
    sip = plan.sip
    statuses = [DiagnosticStatus(
        level=DiagnosticStatus.WARN if plan.clipped else DiagnosticStatus.OK, name=f'{node_name}: plan',
        hardware_id=plan.target_id,
        message=f'{plan.target_id}: {len(plan.pushes)} push(es), {plan.duration:.2f} s, '
                f'planned in {plan.plan_time_s * 1e3:.2f} ms',
        values=_values([('target', plan.target_id), ('scene', scene),
                        ('plan_time_s', f'{plan.plan_time_s:.6f}'),
                        ('start', repr(plan.start.tolist())),
                        ('detections_stamp', '' if detections_stamp is None
                         else f'{detections_stamp.sec}.{detections_stamp.nanosec:09d}'),
                        ('duration_s', f'{plan.duration:.4f}'), ('time_scales', list(plan.time_scales)),
                        ('clipped_samples', plan.clipped_samples), ('cluster', ' '.join(sip.cluster)),
                        ('S_d', ' '.join(sip.bottom)), ('S_p', ' '.join(sip.plane)), ('S_t', ' '.join(sip.top)),
                        ('S_d_star', ' '.join(sip.selected)),
                        ('pushes', ' '.join(f'{p.fruit_id}:{p.direction_name}' for p in plan.pushes)),
                        ('via_kinds', ' '.join(plan.via_kinds)),
                        ('max_via_error_m', f'{plan.via_errors.max():.3g}')]))]
    pushes = {p.fruit_id: p for p in plan.pushes}
    for decision in sip.decisions:
        values = [('action', decision.action), ('reason', decision.reason), ('theta_0', f'{decision.theta_0:.4f}'),
                  ('stem_occludes', decision.stem_occludes)]
        push = pushes.get(decision.fruit_id)
        if push is not None:
            values += [('direction', push.direction_name), ('u_p', push.direction.tolist()),
                       ('displacement_m', f'{push.displacement:.4f}'), ('d_theta', f'{push.d_theta:.4f}'),
                       ('L_stem', f'{push.stem_length:.4f}'), ('root', push.root.round(4).tolist()),
                       ('pushed_position', push.pushed_position.round(4).tolist())]
        statuses.append(DiagnosticStatus(level=DiagnosticStatus.OK, name=f'{node_name}: neighbour',
                                         hardware_id=decision.fruit_id, message=decision.reason,
                                         values=_values(values)))
    return DiagnosticArray(header=Header(stamp=stamp or Time(), frame_id=''), status=statuses)
