"""Fig. 7 of a recorded pick, as the paper draws it (d-i).

It shows the planned I-ProMP (mean path, +-2 sigma tube, via-points, pushed poses and their stems)
with the fruits it was planned on, the executed gripper path and every fruit's track, and the joint
tracking error; :func:`plot_pick` writes one PNG (``iprompt-report --plots``). The plan comes from
the recorded ``planned_path`` markers, else it is planned again from the recorded detections
(:mod:`~iprompt_ros.analysis.regression`).
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from iprompt_ros.analysis.picks import Pick
from iprompt_ros.analysis.regression import ReplanSettings
from iprompt_ros.errors import IPrompError
from iprompt_ros.planning.frames import FrameTransform
from iprompt_ros.planning.tracking import match_by_position
from iprompt_ros.ros.decoding import Recording, detection_pair, match_by_stamp, plan_records
from iprompt_ros.ros.reports import detection_fruit_ids, stamp_ns


@dataclass
class PlannedPath:
    """What Fig. 7 d-f draws of a plan (arm base frame, m).

    It holds the mean path (n, 3), the tube ellipsoid centres (k, 3) and full extents (k, 3)
    (4 sigma: +-2 sigma), the via-points (m, 3), the pushed poses (p, 3), the stems (p, 2, 3)
    root -> pushed pose, and where it came from.
    """

    mean: np.ndarray
    tube_centres: np.ndarray
    tube_sizes: np.ndarray
    via_points: np.ndarray
    pushed: np.ndarray
    stems: np.ndarray
    source: str


def _points(marker: Any) -> np.ndarray:
    return np.array([[p.x, p.y, p.z] for p in marker.points], dtype=float).reshape(-1, 3)


def path_from_markers(markers: Any) -> PlannedPath:
    """Return the PlannedPath of a recorded ``planned_path`` MarkerArray.

    It reads back what iprompt_ros.ros.conversions.path_markers draws.
    """
    by_ns: dict[str, list[Any]] = {}
    for marker in markers.markers:
        by_ns.setdefault(marker.ns, []).append(marker)

    def first(ns: str) -> np.ndarray:
        return _points(by_ns[ns][0]) if ns in by_ns else np.zeros((0, 3))

    tube = by_ns.get('tube_2sigma', [])
    centres = np.array(
        [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in tube]
    ).reshape(-1, 3)
    sizes = np.array([[m.scale.x, m.scale.y, m.scale.z] for m in tube]).reshape(-1, 3)
    stems = first('pushed_stems')
    return PlannedPath(
        first('mean_path'),
        centres,
        sizes,
        first('via_points'),
        first('pushed_poses'),
        stems[: len(stems) // 2 * 2].reshape(-1, 2, 3),
        'recorded planned_path',
    )


def path_from_plan(plan: Any, tube_every: int = 4) -> PlannedPath:
    """Return the PlannedPath of a re-planned :class:`~iprompt_ros.planning.picking.Plan`.

    It is the path as path_markers draws it.
    """
    sigma = np.sqrt(np.maximum(np.einsum('nii->ni', plan.covariances), 0.0))
    index = np.arange(0, len(plan.positions), tube_every)
    pushed = np.array([p.pushed_position for p in plan.pushes]).reshape(-1, 3)
    stems = np.array([[p.root, p.pushed_position] for p in plan.pushes]).reshape(-1, 2, 3)
    return PlannedPath(plan.positions, plan.positions[index], np.maximum(4.0 * sigma[index], 1e-4),
                       plan.via_points, pushed, stems, 're-planned from the recorded detections')


@dataclass
class Track:
    """A fruit's recorded path: times (s, simulation) and centres (n, 3)."""

    fruit_id: str
    ripe: bool
    times: np.ndarray
    positions: np.ndarray


def _poses(message: Any, transform: FrameTransform | None = None) -> np.ndarray:
    """Return the centres (n, 3) of a PoseArray, taken into the plan's frame as planner_node does.

    That is :func:`iprompt_ros.ros.conversions.in_frame`'s way: an array in ``transform.child`` is
    taken through ``transform``.
    """
    from iprompt_ros.ros.conversions import in_frame  # message packages: only when drawing

    return in_frame(message, transform.parent if transform else '', transform)[1][:, :3]


def fruit_tracks(
    recording: Recording, pick: Pick, start_ns: int, end_ns: int, gate: float = 0.05,
    transform: FrameTransform | None = None,
) -> list[Track]:
    """Every detected fruit's path between ``start_ns`` and ``end_ns`` (detections' header stamps).

    The first detection pair in the window names its fruits as the pick report does (by the
    simulation's order, :func:`iprompt_ros.ros.reports.detection_fruit_ids`; detection ids when
    that fails); later pairs are matched to the last positions of the tracks of the same ripeness
    within ``gate`` m (:func:`iprompt_ros.planning.tracking.match_by_position`). ``transform``
    brings the detections into the plan's frame (a two-arm robot's arm: from the robot frame).
    """
    unripe = recording.by_stamp('unripe')
    pairs = [(m, unripe[m.stamp_ns][-1]) for m in recording['ripe']
             if start_ns <= m.stamp_ns <= end_ns and m.stamp_ns in unripe]
    if not pairs:
        return []
    first_ripe, first_unripe = pairs[0]
    names = (
        detection_fruit_ids(
            pick.report, len(first_ripe.message.poses), len(first_unripe.message.poses)
        )
        or {}
    )
    tracks: list[dict[str, Any]] = []
    for kind, message in (('ripe', first_ripe.message), ('unripe', first_unripe.message)):
        for i, position in enumerate(_poses(message, transform)):
            detection = f'{kind}_{i}'
            tracks.append({'id': names.get(detection, detection), 'ripe': kind == 'ripe',
                           'times': [], 'positions': [], 'last': position})
    for ripe, unripe_message in pairs:
        t = ripe.stamp_ns * 1e-9
        for is_ripe, message in ((True, ripe.message), (False, unripe_message.message)):
            candidates = [k for k, track in enumerate(tracks) if track['ripe'] == is_ripe]
            found = _poses(message, transform)
            if not candidates or not len(found):
                continue
            last = np.array([tracks[k]['last'] for k in candidates])
            for b, a in enumerate(match_by_position(last, found, gate).tolist()):
                if a >= 0:
                    track = tracks[candidates[a]]
                    track['times'].append(t)
                    track['positions'].append(found[b])
                    track['last'] = found[b]
    return [
        Track(
            tr['id'], tr['ripe'], np.array(tr['times']), np.array(tr['positions']).reshape(-1, 3)
        )
        for tr in tracks
        if tr['times']
    ]


def _joint_order(names: Sequence[str], wanted: Sequence[str]) -> list[int] | None:
    names = list(names)
    return [names.index(n) for n in wanted] if all(n in names for n in wanted) else None


def executed_path(recording: Recording, joint_names: Sequence[str], kinematics: Any, start_ns: int,
                  end_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return times (s), joint and gripper positions (n, 3) of the recorded joint_states."""
    times, joints = [], []
    for state in recording['joint_states']:
        if not start_ns <= state.stamp_ns <= end_ns:
            continue
        order = _joint_order(state.message.name, joint_names)
        if order is None or len(state.message.position) < len(state.message.name):
            continue
        times.append(state.stamp_ns * 1e-9)
        joints.append([state.message.position[i] for i in order])
    if not times:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    q = np.array(joints, dtype=float)
    return np.array(times), q, kinematics.forward(q)


def tracking_error(
    recording: Recording,
    pick: Pick,
    joint_names: Sequence[str],
    start_ns: int,
    end_ns: int,
    joints: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, str]:
    """Return times (s), error desired - actual (n, 3) and its source, over the pick."""
    times, errors = [], []
    for feedback in recording['feedback']:
        message = feedback.message.feedback
        t = stamp_ns(message.header.stamp)
        if not start_ns <= t <= end_ns:
            continue
        order = _joint_order(message.joint_names, joint_names)
        if order is None or len(message.error.positions) != len(message.joint_names):
            continue
        times.append(t * 1e-9)
        errors.append([message.error.positions[i] for i in order])
    if times:
        return (
            np.array(times),
            np.array(errors),
            'FollowJointTrajectory feedback (desired - actual)',
        )
    trajectory = None
    if pick.plan is not None:
        trajectory = match_by_stamp(plan_records(recording), recording['trajectory']).get(
            pick.plan.number
        )
    state_times, q = joints
    if trajectory is None or not len(state_times):
        return np.zeros(0), np.zeros((0, 3)), ''
    message = trajectory.message
    order = _joint_order(message.joint_names, joint_names)
    if order is None or not message.points:
        return np.zeros(0), np.zeros((0, 3)), ''
    t_plan = np.array([stamp_ns(p.time_from_start) * 1e-9 for p in message.points])
    q_plan = np.array([[p.positions[i] for i in order] for p in message.points])
    since = state_times - pick.start_time
    desired = np.stack(
        [np.interp(since, t_plan, q_plan[:, j]) for j in range(q_plan.shape[1])], axis=1
    )
    return state_times, desired - q, 'planned trajectory (linear between points) - joint_states'


def planned_path(recording: Recording, pick: Pick, settings: ReplanSettings) -> PlannedPath | None:
    """Return the executed plan's path, or None.

    The path is that of its recorded markers, else a re-plan of its detections.
    """
    if pick.plan is None:
        return None
    candidates = [m for m in recording['path'] if m.message.markers
                  and stamp_ns(m.message.markers[-1].header.stamp) == pick.plan.stamp_ns]
    if candidates:
        return path_from_markers(candidates[-1].message)
    pair = detection_pair(recording, pick.plan)
    if pair is None:
        return None
    from iprompt_ros.analysis.regression import plan_again
    from iprompt_ros.planning.planner import IProMPPlanner
    try:
        return path_from_plan(plan_again(pick.plan, pair[0].message, pair[1].message, settings,
                                         IProMPPlanner(settings.params)))
    except IPrompError:
        return None


VIEWS = (('x', 'z', 0, 2, 'side'), ('y', 'z', 1, 2, 'front'), ('x', 'y', 0, 1, 'top'))


#: The paper's two-column width (IEEE, inches): the figure is drawn at the size it is printed.
PAPER_WIDTH_IN = 7.16
#: Points of the figure's text at that size.
FONT_PT = 7.0
#: Around the cluster: a panel shows the fruits, and the via-points this near the target (m).
CLUSTER_VIEW_M = 0.06


def plot_pick(recording: Recording, pick: Pick, settings: ReplanSettings, path: Path) -> Path:
    """Write the Fig. 7-like figure of one pick at paper size; return its path.

    The format is ``path``'s suffix: ``.pdf`` or ``.svg`` (vector, for a paper), ``.png`` (300
    dpi). Rows: (a)-(c) the plan in three views, (d)-(f) what the arm and the fruits did in the
    same views and limits, (g)-(h) the joints' tracking error. A view is zoomed on the cluster;
    the +-2 sigma tube is drawn to scale (an ellipse of semi-axes 2 sigma per sample) where it
    passes the cluster: between home and the cluster, where nothing conditions the ProMPs, it is
    wider than the panel and would only hide the fruits.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Ellipse

    from iprompt_ros.planning.kinematics import ScaraKinematics

    params = settings.params
    joint_names = list(params.arm.joint_names)
    start_ns = pick.start_ns
    end_ns = pick.end_ns
    planned = planned_path(recording, pick, settings)
    detections = detection_pair(recording, pick.plan) if pick.plan is not None else None
    state_times, q, gripper = executed_path(
        recording, joint_names, ScaraKinematics(params.arm), start_ns, end_ns
    )
    transform = settings.transform              # the detections' frame -> the plan's
    tracks = fruit_tracks(recording, pick, start_ns, end_ns, transform=transform)
    error_times, errors, error_source = tracking_error(
        recording, pick, joint_names, start_ns, end_ns, (state_times, q)
    )
    radius = params.gripper.fruit_radius_max
    style = {'font.size': FONT_PT, 'axes.titlesize': FONT_PT + 0.5, 'axes.labelsize': FONT_PT,
             'xtick.labelsize': FONT_PT - 1, 'ytick.labelsize': FONT_PT - 1,
             'legend.fontsize': FONT_PT - 1.5, 'pdf.fonttype': 42, 'svg.fonttype': 'none'}
    with plt.rc_context(style):
        figure = plt.figure(figsize=(PAPER_WIDTH_IN, 0.98 * PAPER_WIDTH_IN))
        _draw_pick(figure, plt, Circle, Ellipse, pick, planned, detections, transform, tracks,
                   gripper, (error_times, errors, error_source), joint_names, radius)
        path.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(path, dpi=300)
        plt.close(figure)
    return path


def _draw_pick(figure, plt, Circle, Ellipse, pick, planned, detections, transform, tracks,
               gripper, tracking, joint_names, radius) -> None:
    error_times, errors, error_source = tracking
    grid = figure.add_gridspec(
        3, 3, left=0.07, right=0.99, bottom=0.06, top=0.92, wspace=0.32, hspace=0.42
    )
    picked = 'picked' if pick.success else f'not picked ({pick.outcome})'
    plan_ms = f'{pick.plan.plan_time_s * 1e3:.2f} ms' if pick.plan is not None else 'not recorded'
    figure.suptitle(f'Pick {pick.number}: {pick.target}, {picked}; plan {plan_ms}, execution '
                    f'{pick.duration_s:.2f} s', fontsize=FONT_PT + 2)
    names = pick.fruit_ids or {}
    label = {'fontsize': FONT_PT - 2, 'ha': 'center', 'va': 'center'}

    def fruits_at_plan(axis, a: int, b: int) -> None:
        if detections is None:
            return
        for kind, message in (('ripe', detections[0].message), ('unripe', detections[1].message)):
            for i, centre in enumerate(_poses(message, transform)):
                colour = 'tab:red' if kind == 'ripe' else 'tab:olive'
                axis.add_patch(
                    Circle((centre[a], centre[b]), radius, color=colour, alpha=0.35, lw=0)
                )
                axis.annotate(names.get(f'{kind}_{i}', f'{kind}_{i}'), (centre[a], centre[b]),
                              **label)

    at_plan = (
        []
        if detections is None
        else [_poses(detections[0].message, transform), _poses(detections[1].message, transform)]
    )
    # The cluster: the fruits at the plan (with their radius), and the via-points and pushed poses
    # near it. The path from home and its wide tube run off the panel, as in the paper's Fig. 7.
    fruits = np.concatenate([p.reshape(-1, 3) for p in at_plan] or [np.zeros((0, 3))])
    if not len(fruits):
        fruits = np.concatenate([t.positions[:1] for t in tracks] or [np.zeros((0, 3))])
    extent = [fruits + radius, fruits - radius]
    if planned is not None and len(fruits):
        centre = fruits.mean(axis=0)
        for points in (planned.via_points, planned.pushed, planned.stems.reshape(-1, 3)):
            points = np.asarray(points).reshape(-1, 3)
            near = np.linalg.norm(points - centre, axis=1) < CLUSTER_VIEW_M
            extent.append(points[near])
    if not len(fruits):
        extent = [gripper] + ([planned.mean] if planned is not None else [])
    tube = []               # the tube's samples at the cluster: further off, it is only a haze
    if planned is not None:
        near = (np.linalg.norm(planned.tube_centres - fruits.mean(axis=0), axis=1) < CLUSTER_VIEW_M
                if len(fruits) else np.ones(len(planned.tube_centres), dtype=bool))
        tube = list(zip(planned.tube_centres[near], planned.tube_sizes[near]))
    for column, (xa, ya, a, b, view) in enumerate(VIEWS):
        axis = figure.add_subplot(grid[0, column])
        axis.set_title(f'({"abc"[column]}) plan, {view} view ({xa}-{ya})')
        fruits_at_plan(axis, a, b)
        if planned is not None:
            for centre, size in tube:
                axis.add_patch(Ellipse((centre[a], centre[b]), size[a], size[b], fc='tab:blue',
                                       ec='tab:blue', lw=0.3, alpha=0.08))
            axis.plot(planned.mean[:, a], planned.mean[:, b], color='tab:blue', lw=1.2,
                      label='mean')
            widest = max((float(np.max(size)) / 2 for _, size in tube), default=math.nan)
            axis.fill([], [], fc='tab:blue', alpha=0.25,
                      label=f'±2σ (here ≤ {widest * 1e3:.1f} mm)' if tube else '±2σ')
            axis.plot(planned.via_points[:, a], planned.via_points[:, b], 'o', color='orange',
                      ms=3, label='via-points')
            for k, (root, pushed) in enumerate(planned.stems):
                axis.plot([root[a], pushed[a]], [root[b], pushed[b]], color='tab:green', lw=1.0,
                          label='pushed stem' if k == 0 else None)
            if len(planned.pushed):
                axis.plot(planned.pushed[:, a], planned.pushed[:, b], 'o', mfc='none',
                          mec='tab:green', ms=7, label='pushed pose')
        else:
            axis.text(
                0.5, 0.5, 'no planned path in the bag', transform=axis.transAxes, ha='center'
            )
        _finish_axis(axis, xa, ya, column == 0, extent, a, b, margin=0.01)
        limits = axis.get_xlim(), axis.get_ylim()

        axis = figure.add_subplot(grid[1, column])
        axis.set_title(f'({"def"[column]}) executed, {view} view ({xa}-{ya})')
        for track in tracks:
            colour = 'tab:red' if track.ripe else 'tab:olive'
            axis.plot(track.positions[:, a], track.positions[:, b], color=colour, lw=1.0)
            axis.add_patch(Circle((track.positions[0, a], track.positions[0, b]), radius,
                                  color=colour, alpha=0.25, lw=0))
            axis.annotate(track.fruit_id, (track.positions[0, a], track.positions[0, b]),
                          **label)
        if len(gripper):
            axis.plot(gripper[:, a], gripper[:, b], color='black', lw=1.0, label='gripper')
        if planned is not None:
            axis.plot(planned.mean[:, a], planned.mean[:, b], color='tab:blue', lw=0.8, ls='--',
                      label='planned mean')
        axis.plot([], [], color='tab:red', label='ripe fruit')
        axis.plot([], [], color='tab:olive', label='unripe fruit')
        if not len(gripper) and not tracks:
            axis.text(0.5, 0.5, 'no joint_states or detections in the bag',
                      transform=axis.transAxes, ha='center')
        _finish_axis(axis, xa, ya, column == 0, (), a, b)
        axis.set_xlim(*limits[0])
        axis.set_ylim(*limits[1])
    for column, (selected, unit, scale, what) in enumerate(
            (([1, 2], 'mrad', 1e3, 'revolute joints'), ([0], 'mm', 1e3, 'prismatic joint'))):
        axis = figure.add_subplot(grid[2, 0:2] if column == 0 else grid[2, 2])
        axis.set_title(f'({"gh"[column]}) tracking error, {what}')
        if len(error_times):
            since = error_times - pick.start_time
            for j in selected:
                axis.plot(since, errors[:, j] * scale, lw=1.0, label=joint_names[j])
            axis.legend(title=error_source, title_fontsize=FONT_PT - 2)
        else:
            axis.text(0.5, 0.5, 'no feedback or joint_states in the bag', transform=axis.transAxes,
                      ha='center')
        axis.axhline(0.0, color='grey', lw=0.5)
        axis.set_xlabel('time since the pick started (s)')
        axis.set_ylabel(f'desired - actual ({unit})')
        axis.grid(alpha=0.3)
    if planned is not None:
        figure.text(0.01, 0.005, f'(a)-(c) from the {planned.source}', fontsize=FONT_PT - 2)


def _finish_axis(axis: Any, xa: str, ya: str, legend: bool, points: Sequence[np.ndarray] = (),
                 a: int = 0, b: int = 2, margin: float = 0.03) -> None:
    """Labels, equal scales and limits around ``points``.

    The +-2 sigma tube may reach far beyond the cluster; it is clipped rather than let shrink the
    fruits to dots.
    """
    axis.set_xlabel(f'{xa} (m)')
    axis.set_ylabel(f'{ya} (m)')
    every = np.concatenate(
        [np.asarray(p, dtype=float).reshape(-1, 3) for p in points] or [np.zeros((0, 3))]
    )
    every = every[np.isfinite(every).all(axis=1)]
    if len(every):
        low, high = every.min(axis=0), every.max(axis=0)
        half = 0.5 * max(high[a] - low[a], high[b] - low[b]) + margin
        centre = 0.5 * (low + high)
        axis.set_xlim(centre[a] - half, centre[a] + half)
        axis.set_ylim(centre[b] - half, centre[b] + half)
    axis.set_aspect('equal', adjustable='box')
    axis.grid(alpha=0.3)
    if legend and axis.get_legend_handles_labels()[0]:
        axis.legend(loc='best')
