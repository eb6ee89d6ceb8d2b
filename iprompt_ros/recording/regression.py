"""Recorded runs read back without a ROS graph: decoded messages, offline re-planning, picks.

A run recorded by ``run_recorder_node`` (or ``ros2 bag record -s mcap``) holds what the planner saw and
did: the detections (``fruits/ripe``, ``fruits/unripe``), every plan (``planned_trajectory``,
``planned_path``, ``planner_node/plan_report``), the arm (``joint_states``, the FollowJointTrajectory
feedback) and the simulation's ``pick_report``. This module

* opens a bag and checks that it is one (:func:`open_bag`), finds its topics by role (:data:`ROLES`) and
  decodes their messages (:func:`load_recording`), skipping and counting the undecodable;
* plans every recorded plan again, from the scene the planner node would have built of the recorded
  detections, and compares the result with the recorded trajectory (:func:`replan`), so a bag of an
  earlier season is a regression test of the planner (``iprompt-replay --replan``);
* gathers per pick what ``iprompt-report`` prints and draws (:func:`picks`).

No node, no context: message classes come from the installed interface packages and decoding is
``rclpy.serialization.deserialize_message``, which needs neither.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import numpy as np
from rclpy.serialization import deserialize_message

from iprompt_ros.declarations import ROS_PARAMETERS
from iprompt_ros.errors import IPrompError
from iprompt_ros.frames import FrameTransform
from iprompt_ros.params import PlannerNodeParams, PlannerParams, load_parameter_file
from iprompt_ros.recording.bag import METADATA_FILE, BagError, BagInfo, bag_info, iter_raw_messages, \
    read_metadata
from iprompt_ros.recording.definitions import message_class
from iprompt_ros.ros import reports
from iprompt_ros.ros.reports import stamp_ns
from iprompt_ros.ros.stamps import total_nanoseconds

if TYPE_CHECKING:          # the planner (scipy) loads in about a second: only where plans are made
    from iprompt_ros.planner import IProMPPlanner, Plan


class ReplayError(Exception):
    """A bag cannot be used for what was asked; the message says which bag and why, in one line."""


# ------------------------------------------------------------------------------------------ topics

@dataclass(frozen=True)
class Role:
    """A topic of the run: its name relative to the namespace the nodes ran in, and its type."""

    name: str
    type: str


ROLES: dict[str, Role] = {
    'ripe': Role('fruits/ripe', 'geometry_msgs/msg/PoseArray'),
    'unripe': Role('fruits/unripe', 'geometry_msgs/msg/PoseArray'),
    'plan_report': Role('planner_node/plan_report', 'iprompt_msgs/msg/PlanReport'),
    'trajectory': Role('planned_trajectory', 'trajectory_msgs/msg/JointTrajectory'),
    'path': Role('planned_path', 'visualization_msgs/msg/MarkerArray'),
    'joint_states': Role('joint_states', 'sensor_msgs/msg/JointState'),
    'pick_report': Role('harvester_sim_node/pick_report', 'iprompt_msgs/msg/PickReport'),
    # Any FollowJointTrajectory action's feedback (the planner's action_name may differ).
    'feedback': Role('_action/feedback', 'control_msgs/action/FollowJointTrajectory_FeedbackMessage'),
}


def find_topic(info: BagInfo, role: str) -> str | None:
    """The bag's topic for ``role``: ``/<name>`` itself or, for nodes run in a namespace, the one topic
    ending in ``/<name>``; None if the bag has none. ReplayError if several match or the type differs."""
    wanted = ROLES[role]
    names = {t.name: t for t in info.topics}
    exact = '/' + wanted.name
    candidates = [exact] if exact in names else [n for n in names if n.endswith(exact)]
    if role == 'feedback':
        candidates = [n for n in candidates if names[n].type == wanted.type]
    if not candidates:
        return None
    if len(candidates) > 1:
        raise ReplayError(f'{info.directory}: several topics could be {wanted.name}: {", ".join(candidates)}')
    topic = names[candidates[0]]
    if topic.type != wanted.type:
        raise ReplayError(f'{info.directory}: topic {topic.name} is {topic.type}, not {wanted.type}')
    return topic.name


# ------------------------------------------------------------------------------------- opening bags

def open_bag(path: str | Path, allow_damaged: bool = False) -> BagInfo:
    """Topics and counts of a bag that can be read through; ReplayError or BagError (one line) if the
    path is missing, the file empty, truncated (no footer), not MCAP, not a ROS 2 bag or without messages,
    or damaged (:attr:`BagInfo.damage`: what is lost is said) unless ``allow_damaged``: then its intact
    messages are used, and the caller says what was not (:func:`damage_warnings`)."""
    path = Path(path)
    if path.is_dir() and not any(p.is_file() for p in path.glob('*.mcap')):
        storage = ''
        if (path / METADATA_FILE).is_file():
            try:
                storage = str(read_metadata(path).get('storage_identifier', ''))
            except BagError:
                storage = ''
        if storage == 'sqlite3' or any(path.glob('*.db3')):
            raise ReplayError(f'{path}: a sqlite3 bag; only MCAP bags are read '
                              '(ros2 bag convert, or record with -s mcap)')
    info = bag_info(path)
    if not info.complete:
        raise ReplayError(f'{info.file}: truncated (no MCAP footer; the recorder was stopped hard): '
                          f'run iprompt-bag recover {info.file} first')
    if info.damaged and not allow_damaged:
        raise ReplayError(f'{info.file}: damaged, {info.damage_summary()}; first {info.damage[0].describe()}: '
                          f'pass --allow-damaged to use what is intact, or run iprompt-bag recover on it')
    if info.message_count == 0:
        raise ReplayError(f'{info.file}: the bag holds no messages')
    return info


def damage_warnings(info: BagInfo) -> list[str]:
    """What a tool working on ``info``'s bag must say: its damage and what was lost, and metadata.yaml's
    problems (one line each)."""
    lines = list(info.warnings)
    if info.damaged:
        lines.append(f'{info.file}: damaged, {info.damage_summary()}: working on what is intact')
        lines += [f'  {part.describe()}' for part in info.damage[:10]]
    return lines


# ----------------------------------------------------------------------------------------- decoding

class DecodeError(ValueError):
    """A message's bytes are not the CDR of its recorded type."""


def decode(type_name: str, data: bytes, message_type: type | None = None) -> Any:
    """The message of recorded type ``type_name`` held in ``data`` (CDR with its encapsulation header).

    Raises
    ------
    DecodeError
        No Python class for the type, or the bytes do not deserialise as it.
    """
    if message_type is None:
        message_type = load_class(type_name)
    try:
        return deserialize_message(bytes(data), message_type)
    except Exception as exc:  # noqa: BLE001 - rmw raises RMWError, others for broken classes
        raise DecodeError(f'{len(data)} bytes do not decode as {type_name} '
                          f'({str(exc).split(",")[0].strip()})') from None


def load_class(type_name: str) -> type:
    """The generated Python class of a recorded type name; DecodeError if it is not installed."""
    try:
        return message_class(type_name)
    except (ImportError, AttributeError, LookupError, ValueError) as exc:
        raise DecodeError(f'no Python message class for {type_name} ({exc})') from None


def stamp_text(ns: int) -> str:
    """``sec.nanosec``: a stamp (ns) printed exactly."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f'{sec}.{nsec:09d}'


@dataclass
class Decoded:
    """One decoded message of a bag: its topic, position in the bag and log time (ns)."""

    topic: str
    index: int
    log_time_ns: int
    message: Any

    @property
    def stamp_ns(self) -> int:
        return stamp_ns(self.message.header.stamp)


@dataclass
class Recording:
    """The decoded messages of a bag, by role, in bag order."""

    info: BagInfo
    topics: dict[str, str]                                 # role -> topic name
    messages: dict[str, list[Decoded]]                     # role -> messages
    undecodable: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    _by_stamp: dict[str, dict[int, list[Decoded]]] = field(default_factory=dict, repr=False)

    def __getitem__(self, role: str) -> list[Decoded]:
        return self.messages.get(role, [])

    def by_stamp(self, role: str) -> dict[int, list[Decoded]]:
        """The messages of ``role`` by header stamp (ns), each list in bag order."""
        index = self._by_stamp.get(role)
        if index is None:
            index = self._by_stamp[role] = {}
            for message in self[role]:
                index.setdefault(message.stamp_ns, []).append(message)
        return index

    def require(self, *roles: str, purpose: str) -> None:
        """ReplayError naming the missing topics when a role has no topic or no message."""
        def why(role: str) -> str:
            if role not in self.topics:
                return f'/{ROLES[role].name}'
            topic = self.topics[role]
            return f'{topic} ({"none of its messages decodes" if self.undecodable.get(topic) else "no messages"})'

        missing = [why(r) for r in roles if not self[r]]
        if missing:
            raise ReplayError(f'{self.info.directory}: {purpose} needs {", ".join(missing)}, '
                              'which the bag does not hold')


#: How many undecodable messages per topic are named one by one before only counting.
WARNINGS_PER_TOPIC = 5


def load_recording(path: str | Path, roles: Iterable[str], info: BagInfo | None = None) -> Recording:
    """Decode the messages of the topics of ``roles`` (ROLES keys) from a bag; undecodable messages are
    skipped, counted and named in ``warnings`` (the first few of each topic)."""
    info = info or open_bag(path)
    topics = {}
    for role in roles:
        name = find_topic(info, role)
        if name is not None:
            topics[role] = name
    by_topic = {name: role for role, name in topics.items()}
    classes: dict[str, type | None] = {}
    recording = Recording(info, topics, {role: [] for role in topics})
    for index, raw in enumerate(iter_raw_messages(info.file)):
        role = by_topic.get(raw.topic)
        if role is None:
            continue
        if raw.type not in classes:
            try:
                classes[raw.type] = load_class(raw.type)
            except DecodeError as exc:
                classes[raw.type] = None
                recording.warnings.append(f'{raw.topic}: {exc}: its messages are skipped')
        message_type = classes[raw.type]
        try:
            if message_type is None:
                raise DecodeError('no class')
            message = decode(raw.type, raw.data, message_type)
        except DecodeError as exc:
            count = recording.undecodable.get(raw.topic, 0) + 1
            recording.undecodable[raw.topic] = count
            if message_type is not None and count <= WARNINGS_PER_TOPIC:
                recording.warnings.append(f'{raw.topic}: message {index} skipped: {exc}'
                                          + ('; further ones are only counted' if count == WARNINGS_PER_TOPIC
                                             else ''))
            continue
        recording.messages[role].append(Decoded(raw.topic, index, raw.log_time_ns, message))
    return recording


# ------------------------------------------------------------------------------------ plan reports

@dataclass
class PlanRecord:
    """One recorded ``plan_report`` (an iprompt_msgs/PlanReport, ``report``) and what replay reads of it.

    ``number`` counts the plan reports of the bag from 1; ``stamp_ns`` is the report's header stamp,
    which is also the stamp of the plan's ``planned_trajectory`` and ``planned_path``;
    ``detections_ns`` the stamp of the ripe detections it was planned on (None: the report does not say).
    """

    number: int
    record: Decoded
    report: Any
    stamp_ns: int
    target: str
    start: np.ndarray
    detections_ns: int | None
    plan_time_s: float


def plan_records(recording: Recording) -> list[PlanRecord]:
    """Every plan report of the recording, in bag order."""
    plans = []
    for number, record in enumerate(recording['plan_report'], 1):
        report = record.message
        detections = stamp_ns(report.detections_stamp)
        plans.append(PlanRecord(number=number, record=record, report=report, stamp_ns=record.stamp_ns,
                                target=report.target_id, start=reports.point(report.start),
                                detections_ns=detections or None, plan_time_s=float(report.plan_time)))
    return plans


def match_by_stamp(plans: Sequence[PlanRecord], messages: Sequence[Decoded]) -> dict[int, Decoded]:
    """The recorded message (trajectory or marker array) of each plan, by plan number.

    planner_node stamps a plan's ``planned_trajectory``, ``planned_path`` and ``plan_report`` with one
    clock reading, so a plan's message is the one with the report's header stamp. Two plans made at the
    same clock reading (a plan on detections, then the plan for execution, within one /clock tick) share
    a stamp; each topic keeps its publication order, so the k-th report of a stamp goes with the k-th
    message of that stamp, counted from the last: a transient-local topic (planned_trajectory) may have
    delivered one older message to a recorder that subscribed late, and that one comes first.
    """
    by_stamp: dict[int, list[Decoded]] = {}
    for message in messages:
        by_stamp.setdefault(message.stamp_ns, []).append(message)
    reports: dict[int, list[PlanRecord]] = {}
    for plan in plans:
        reports.setdefault(plan.stamp_ns, []).append(plan)
    matched = {}
    for stamp, group in reports.items():
        candidates = by_stamp.get(stamp, [])
        for k in range(1, min(len(group), len(candidates)) + 1):
            matched[group[-k].number] = candidates[-k]
    return matched


# ----------------------------------------------------------------------------------- re-planning

@dataclass(frozen=True)
class ReplanSettings:
    """What a re-plan needs beyond the detections: the planner's parameters and those of
    planner_node's own that shape the scene it plans on
    (:class:`~iprompt_ros.params.PlannerNodeParams`)."""

    params: PlannerParams
    table_top_z: float
    max_fruits: int
    sync_tolerance: float
    transform: FrameTransform | None = None     # detection_frame -> frame_id, as the node's parameters

    @classmethod
    def load(cls, params_file: str | Path | None = None,
             overrides: Mapping[str, Any] | None = None) -> ReplanSettings:
        """From a ROS 2 parameter file for planner_node (default: the bundled config/planner.yaml
        and config/planner_node.yaml), then ``overrides`` (dotted names, e.g. ``{'sip.pushing':
        False, 'table_top_z': 0.45}``). The node's other parameters change no plan: they are
        checked only.

        Raises
        ------
        ParameterError
            Unreadable file, unknown or invalid parameter.
        """
        flat: dict[str, Any] = {}
        if params_file is not None:
            flat.update(load_parameter_file(params_file, 'planner_node'))
        flat.update(overrides or {})
        for key in ROS_PARAMETERS:
            flat.pop(key, None)
        own = {spec.name for spec in PlannerNodeParams.specs()}
        node = PlannerNodeParams.from_flat({k: flat.pop(k) for k in list(flat) if k in own},
                                           base=PlannerNodeParams.default())
        params = PlannerParams.from_flat(flat, base=PlannerParams.default())
        transform = None
        if node.detection_frame:
            transform = FrameTransform.from_values(params.frame_id, node.detection_frame,
                                                   node.detection_translation,
                                                   node.detection_rotation)
        return cls(params, node.table_top_z, node.max_fruits, node.sync_tolerance, transform)


def detection_pair(recording: Recording, plan: PlanRecord) -> tuple[Decoded, Decoded] | None:
    """The ripe and unripe detections plan ``plan`` was made on, or None if they are not in the bag.

    planner_node reports the ripe array's stamp as ``detections_stamp``. The ripe array is the one of
    that stamp recorded last before the report (the simulation never repeats a stamp; a bag of several
    runs might); its unripe partner is the unripe array of the same stamp chosen the same way, else the
    nearest in stamp (the node pairs arrays up to ``sync_tolerance`` apart; the caller checks the gap).
    """
    if plan.detections_ns is None:
        return None

    def pick(candidates: list[Decoded]) -> Decoded | None:
        before = [c for c in candidates if c.index < plan.record.index]
        return before[-1] if before else (candidates[0] if candidates else None)

    ripe = pick(recording.by_stamp('ripe').get(plan.detections_ns, []))
    if ripe is None:
        return None
    unripe = pick(recording.by_stamp('unripe').get(plan.detections_ns, []))
    if unripe is None and recording['unripe']:
        unripe = min(recording['unripe'], key=lambda m: (abs(m.stamp_ns - plan.detections_ns),
                                                         m.index > plan.record.index))
    return None if unripe is None else (ripe, unripe)


def scene_of(ripe: Any, unripe: Any, settings: ReplanSettings) -> Any:
    """The scene planner_node builds of a detection pair (``scene_from_detections`` with the node's frame,
    static detection_frame transform, table top and fruit limit); IPrompError where the node would
    refuse the pair."""
    from iprompt_ros.ros.conversions import scene_from_detections

    return scene_from_detections(ripe, unripe, settings.params.frame_id, settings.table_top_z,
                                 settings.max_fruits, settings.transform)


def latest_pair_before(recording: Recording, index: int) -> tuple[Decoded, Decoded] | None:
    """The last ripe array recorded before bag position ``index`` with an unripe array of its stamp: what
    planner_node most likely planned on, for plan reports that do not name their detections (older bags)."""
    unripe = recording.by_stamp('unripe')
    for ripe in reversed(recording['ripe']):
        if ripe.index < index and ripe.stamp_ns in unripe:
            return ripe, unripe[ripe.stamp_ns][-1]
    return None


def plan_again(plan: PlanRecord, ripe: Any, unripe: Any, settings: ReplanSettings,
               planner: IProMPPlanner) -> Plan:
    """The plan planner_node makes of this detection pair from the recorded start to the recorded target.

    Raises
    ------
    IPrompError
        The detections are refused or no plan is found (what the node would log instead of planning).
    """
    return planner.plan(plan.start, plan.target, scene_of(ripe, unripe, settings))


@dataclass
class Comparison:
    """How a re-plan compares with the recorded plan. ``status``: ``ok``, ``differs`` (above the
    tolerance, or a different shape, joints or target), ``failed`` (no plan now), ``missing`` (the bag
    lost what the plan needs: its trajectory or detections were published while the topic was being
    recorded, and are not there) or ``skipped`` (the plan was made before the recording of what it needs
    began, or cannot be re-planned for another reason); ``reason`` says what."""

    plan: PlanRecord
    status: str
    joint_difference: float = math.nan            # largest |q_replanned - q_recorded| (rad or m)
    time_difference: float = math.nan             # largest |t_replanned - t_recorded| (s)
    reason: str = ''


def _trajectory_arrays(message: Any) -> tuple[list[str], np.ndarray, np.ndarray]:
    names = list(message.joint_names)
    points = list(message.points)
    times = np.array([stamp_ns(p.time_from_start) for p in points], dtype=np.int64)
    if any(len(p.positions) != len(names) for p in points):
        raise ValueError('a recorded point has not one position per joint')
    positions = np.array([list(p.positions) for p in points], dtype=float).reshape(len(points), len(names))
    return names, times, positions


def _times_ns(times: np.ndarray) -> np.ndarray:
    """time_from_start as planner_node writes it (iprompt_ros.ros.cdr), in ns."""
    return total_nanoseconds(times)


def compare(plan: PlanRecord, replanned: Plan, recorded: Any, tolerance: float,
            time_tolerance: float) -> Comparison:
    """Largest joint-position and time differences between a re-plan and the recorded trajectory."""
    try:
        names, times, positions = _trajectory_arrays(recorded)
    except ValueError as exc:
        return Comparison(plan, 'differs', math.inf, math.inf, f'recorded trajectory: {exc}')
    if sorted(names) != sorted(replanned.joint_names):
        return Comparison(plan, 'differs', math.inf, math.inf,
                          f'joints {names} recorded, {list(replanned.joint_names)} planned')
    if len(times) != len(replanned.times):
        return Comparison(plan, 'differs', math.inf, math.inf,
                          f'{len(times)} points recorded, {len(replanned.times)} planned')
    order = [list(replanned.joint_names).index(n) for n in names]
    joint = float(np.max(np.abs(replanned.joint_positions[:, order] - positions), initial=0.0))
    time = float(np.max(np.abs(_times_ns(replanned.times) - times), initial=0)) * 1e-9
    if not (math.isfinite(joint) and math.isfinite(time)):
        return Comparison(plan, 'differs', joint, time, 'non-finite values')
    ok = joint <= tolerance and time <= time_tolerance
    return Comparison(plan, 'ok' if ok else 'differs', joint, time,
                      '' if ok else f'above the tolerance ({tolerance:g} rad, {time_tolerance:g} s)')


def replan(recording: Recording, settings: ReplanSettings, tolerance: float = 1e-6,
           time_tolerance: float = 1e-6) -> list[Comparison]:
    """Plan every recorded plan again and compare it with the recorded trajectory.

    For each plan report: the detection pair it names (:func:`detection_pair`), the scene planner_node
    builds of it (same conversion, ``settings``), the plan from the recorded start to the recorded target,
    compared point by point with the report's ``planned_trajectory`` (:func:`match_by_stamp`). The node
    chooses the target itself (the ripe fruit nearest to the start); a re-plan whose scene makes it
    choose another one differs. Plans the bag cannot support are ``skipped``.
    """
    from iprompt_ros.planner import IProMPPlanner, next_target

    plans = plan_records(recording)
    if plans and all(p.detections_ns is None for p in plans):
        raise ReplayError(f'{recording.info.directory}: its plan reports do not say which detections they '
                          'were planned on (every detections_stamp is zero)')
    trajectories = match_by_stamp(plans, recording['trajectory'])
    # What a topic's recording covers: from its first recorded stamp on (a transient-local topic also
    # hands a late recorder older messages, so this is the oldest stamp, not the first in bag order).
    first_trajectory = min((m.stamp_ns for m in recording['trajectory']), default=None)
    first_ripe = min((m.stamp_ns for m in recording['ripe']), default=None)
    planner = IProMPPlanner(settings.params)
    results = []
    for plan in plans:
        recorded = trajectories.get(plan.number)
        pair = detection_pair(recording, plan)
        if not np.all(np.isfinite(plan.start)):
            results.append(Comparison(plan, 'skipped', reason='the report has no usable start'))
            continue
        if recorded is None:
            if first_trajectory is not None and plan.stamp_ns < first_trajectory:
                results.append(Comparison(plan, 'skipped', reason='planned before planned_trajectory was '
                                          'recorded'))
            else:
                results.append(Comparison(plan, 'missing', reason='its planned_trajectory is not in the bag '
                                          '(published while the topic was recorded: the recording lost it)'))
            continue
        if pair is None:
            if plan.detections_ns is None:
                results.append(Comparison(plan, 'skipped', reason='no detections stamp'))
            elif first_ripe is not None and plan.detections_ns < first_ripe:
                results.append(Comparison(plan, 'skipped', reason='planned on detections from before '
                                          'fruits/ripe was recorded'))
            else:
                results.append(Comparison(plan, 'missing', reason='the detections it was planned on are not '
                                          'in the bag (the recording lost them)'))
            continue
        ripe, unripe = pair
        gap = abs(ripe.stamp_ns - unripe.stamp_ns) * 1e-9
        if gap > settings.sync_tolerance:
            results.append(Comparison(plan, 'skipped', reason=f'no unripe detections within sync_tolerance '
                                      f'(nearest {gap:.3f} s away)'))
            continue
        try:
            scene = scene_of(ripe.message, unripe.message, settings)
            chosen = next_target(scene, plan.start) if scene.ripe_ids else ''
            replanned = planner.plan(plan.start, plan.target, scene)
        except IPrompError as exc:
            results.append(Comparison(plan, 'failed', math.inf, math.inf, f'no plan now: {exc}'))
            continue
        result = compare(plan, replanned, recorded.message, tolerance, time_tolerance)
        if chosen != plan.target:
            result.status = 'differs'
            result.reason = (result.reason + '; ' if result.reason else '') + \
                f'planner_node would now pick {chosen!r}, not {plan.target!r}'
        results.append(result)
    return results


# ------------------------------------------------------------------------------------------- picks

@dataclass
class Push:
    """A push of the executed plan: the planner's detection id, the simulation's fruit id (None when the
    bag does not tell which fruit that is) and the direction (``v1+``: along the row, towards +x)."""

    detection_id: str
    fruit_id: str | None
    direction: str


@dataclass
class Pick:
    """One recorded pick: the simulation's report (an iprompt_msgs/PickReport, ``report``) and the plan
    that was executed (None if not in the bag)."""

    number: int
    record: Decoded
    report: Any
    plan: PlanRecord | None = None
    pushes: list[Push] = field(default_factory=list)
    fruit_ids: dict[str, str] | None = None       # detection id -> fruit id, when known

    @property
    def target(self) -> str:
        return self.report.target_id

    @property
    def scene(self) -> str:
        """The scene the pick was made in (harvester_sim_node's ``scene``); '' in older bags."""
        return self.report.scene

    @property
    def success(self) -> bool:
        return bool(self.report.success)

    @property
    def outcome(self) -> str:
        return self.report.outcome

    @property
    def fruits(self) -> list[Any]:
        """Table I per fruit (iprompt_msgs/FruitDistances), in the scene's order."""
        return list(self.report.fruits)

    @property
    def start_ns(self) -> int:
        return stamp_ns(self.report.start_time)

    @property
    def start_time(self) -> float:
        return self.start_ns * 1e-9

    @property
    def duration_s(self) -> float:
        return float(self.report.execution_time)

    @property
    def end_ns(self) -> int:
        return self.record.stamp_ns


def picks(recording: Recording) -> list[Pick]:
    """Every recorded pick report with the plan that was executed for it.

    The executed plan of a pick is the last plan report stamped at or before the pick's start
    (``start_time``, simulation time, which the planner's stamps follow under ``use_sim_time``) and after
    the previous pick's start: planner_node plans nothing while a pick runs, and plans for execution just
    before it sends the goal. Its pushes are named by the simulation's fruit ids
    (:func:`iprompt_ros.ros.reports.detection_fruit_ids`, checked against the counts of the detection pair
    the plan names, else, for reports without a detections stamp, the last pair recorded before it).
    """
    plans = plan_records(recording)
    result: list[Pick] = []
    previous_start = -1
    for number, record in enumerate(recording['pick_report'], 1):
        pick = Pick(number, record, record.message)
        start = pick.start_ns
        executed = [p for p in plans if previous_start < p.stamp_ns <= start and p.record.index < record.index]
        pick.plan = executed[-1] if executed else None
        previous_start = start
        if pick.plan is not None:
            pair = detection_pair(recording, pick.plan) or latest_pair_before(recording, pick.plan.record.index)
            if pair is not None:
                pick.fruit_ids = reports.detection_fruit_ids(pick.report, len(pair[0].message.poses),
                                                             len(pair[1].message.poses))
            pick.pushes = [Push(*push) for push in reports.pushed_fruits(pick.plan.report, pick.fruit_ids)]
        result.append(pick)
    return result
