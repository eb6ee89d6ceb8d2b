"""Recorded runs read back without a ROS graph.

That is a bag's topics by role, their messages decoded, the plan reports and what each was planned
on.

A run recorded by ``run_recorder_node`` (or ``ros2 bag record -s mcap``) holds what the planner saw
and did: the detections (``fruits/ripe``, ``fruits/unripe``), every plan (``planned_trajectory``,
``planned_path``, ``planner_node/plan_report``), the arm (``joint_states``, the
FollowJointTrajectory feedback) and the simulation's ``pick_report``. This module opens a bag and
checks that it is one (:func:`open_bag`), finds its topics by role (:data:`ROLES`), decodes their
messages (:func:`load_recording`), skipping and counting the undecodable, and pairs each plan
report with the detections and the messages of its plan (:func:`plan_records`,
:func:`match_by_stamp`, :func:`detection_pair`). :mod:`~iprompt_ros.analysis.regression` re-plans
what it reads (``iprompt-replay --replan``), :mod:`~iprompt_ros.analysis.picks` gathers the picks
(``iprompt-report``).

No node, no context: message classes come from the installed interface packages and decoding is
``rclpy.serialization.deserialize_message``, which needs neither.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from rclpy.serialization import deserialize_message

from iprompt_ros.bag import (METADATA_FILE, BagError, BagInfo, bag_info, iter_raw_messages,
                             read_metadata)
from iprompt_ros.bag.definitions import message_class
from iprompt_ros.ros import reports
from iprompt_ros.ros.reports import stamp_ns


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
    'feedback': Role(
        '_action/feedback', 'control_msgs/action/FollowJointTrajectory_FeedbackMessage'
    ),
}


def find_topic(info: BagInfo, role: str) -> str | None:
    """Return the bag's topic for ``role``.

    It is ``/<name>`` itself or, for nodes run in a namespace, the one topic ending in ``/<name>``;
    None if the bag has none. Raises ReplayError if several match or the type differs.
    """
    wanted = ROLES[role]
    names = {t.name: t for t in info.topics}
    exact = '/' + wanted.name
    candidates = [exact] if exact in names else [n for n in names if n.endswith(exact)]
    if role == 'feedback':
        candidates = [n for n in candidates if names[n].type == wanted.type]
    if not candidates:
        return None
    if len(candidates) > 1:
        raise ReplayError(
            f'{info.directory}: several topics could be {wanted.name}: {", ".join(candidates)}'
        )
    topic = names[candidates[0]]
    if topic.type != wanted.type:
        raise ReplayError(
            f'{info.directory}: topic {topic.name} is {topic.type}, not {wanted.type}'
        )
    return topic.name


# ------------------------------------------------------------------------------------- opening
# bags

def open_bag(path: str | Path, allow_damaged: bool = False) -> BagInfo:
    """Topics and counts of a bag that can be read through.

    Raises ReplayError or BagError (one line) if the path is missing, the file empty, truncated (no
    footer), not MCAP, not a ROS 2 bag or without messages, or damaged (:attr:`BagInfo.damage`:
    what is lost is said) unless ``allow_damaged``: then its intact messages are used, and the
    caller says what was not (:func:`damage_warnings`).
    """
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
        raise ReplayError(
            f'{info.file}: truncated (no MCAP footer; the recorder was stopped hard): '
            f'run iprompt-bag recover {info.file} first'
        )
    if info.damaged and not allow_damaged:
        raise ReplayError(
            f'{info.file}: damaged, {info.damage_summary()}; first {info.damage[0].describe()}: '
            f'pass --allow-damaged to use what is intact, or run iprompt-bag recover on it'
        )
    if info.message_count == 0:
        raise ReplayError(f'{info.file}: the bag holds no messages')
    return info


def damage_warnings(info: BagInfo) -> list[str]:
    """Return what a tool working on ``info``'s bag must say.

    That is its damage and what was lost, and metadata.yaml's problems (one line each).
    """
    lines = list(info.warnings)
    if info.damaged:
        lines.append(f'{info.file}: damaged, {info.damage_summary()}: working on what is intact')
        lines += [f'  {part.describe()}' for part in info.damage[:10]]
    return lines


# -----------------------------------------------------------------------------------------
# decoding

class DecodeError(ValueError):
    """A message's bytes are not the CDR of its recorded type."""


def decode(type_name: str, data: bytes, message_type: type | None = None) -> Any:
    """Return the message of recorded type ``type_name`` held in ``data``.

    ``data`` is CDR with its encapsulation header.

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
    """Return the generated Python class of a recorded type name; DecodeError if not installed."""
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
        """Return the messages of ``role`` by header stamp (ns), each list in bag order."""
        index = self._by_stamp.get(role)
        if index is None:
            index = self._by_stamp[role] = {}
            for message in self[role]:
                index.setdefault(message.stamp_ns, []).append(message)
        return index

    def require(self, *roles: str, purpose: str) -> None:
        """Raise ReplayError naming the missing topics when a role has no topic or no message."""
        def why(role: str) -> str:
            if role not in self.topics:
                return f'/{ROLES[role].name}'
            topic = self.topics[role]
            what = 'none of its messages decodes' if self.undecodable.get(topic) else 'no messages'
            return f'{topic} ({what})'

        missing = [why(r) for r in roles if not self[r]]
        if missing:
            raise ReplayError(f'{self.info.directory}: {purpose} needs {", ".join(missing)}, '
                              'which the bag does not hold')


#: How many undecodable messages per topic are named one by one before only counting.
WARNINGS_PER_TOPIC = 5


def load_recording(
    path: str | Path, roles: Iterable[str], info: BagInfo | None = None,
    topics: dict[str, str] | None = None,
) -> Recording:
    """Decode the messages of the topics of ``roles`` (ROLES keys) from a bag.

    ``topics`` (role -> topic name) adds roles whose topics the caller found itself, as given
    (each arm's of a two-arm robot, :mod:`~iprompt_ros.analysis.arms`). Undecodable messages are
    skipped, counted and named in ``warnings`` (the first few of each topic).
    """
    info = info or open_bag(path)
    topics = dict(topics or {})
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
                recording.warnings.append(
                    f'{raw.topic}: message {index} skipped: {exc}'
                    + ('; further ones are only counted' if count == WARNINGS_PER_TOPIC else '')
                )
            continue
        recording.messages[role].append(Decoded(raw.topic, index, raw.log_time_ns, message))
    return recording


# ------------------------------------------------------------------------------------ plan reports

@dataclass
class PlanRecord:
    """One recorded ``plan_report`` and what replay reads of it.

    ``report`` is the iprompt_msgs/PlanReport. ``number`` counts the plan reports of the bag from
    1; ``stamp_ns`` is the report's header stamp, which is also the stamp of the plan's
    ``planned_trajectory`` and ``planned_path``; ``detections_ns`` the stamp of the ripe detections
    it was planned on (None: the report does not say).
    """

    number: int
    record: Decoded
    report: Any
    stamp_ns: int
    target: str
    start: np.ndarray
    detections_ns: int | None
    plan_time_s: float
    answer_time_s: float = math.nan


def plan_records(recording: Recording) -> list[PlanRecord]:
    """Every plan report of the recording, in bag order."""
    plans = []
    for number, record in enumerate(recording['plan_report'], 1):
        report = record.message
        detections = stamp_ns(report.detections_stamp)
        plans.append(
            PlanRecord(
                number=number,
                record=record,
                report=report,
                stamp_ns=record.stamp_ns,
                target=report.target_id,
                start=reports.point(report.start),
                detections_ns=detections or None,
                plan_time_s=float(report.plan_time),
                # bags of before the field: the arm waited the plan's own time
                answer_time_s=float(getattr(report, 'answer_time', report.plan_time)),
            )
        )
    return plans


def match_by_stamp(plans: Sequence[PlanRecord], messages: Sequence[Decoded]) -> dict[int, Decoded]:
    """Return the recorded message (trajectory or marker array) of each plan, by plan number.

    planner_node stamps a plan's ``planned_trajectory``, ``planned_path`` and ``plan_report`` with
    one clock reading, so a plan's message is the one with the report's header stamp. Two plans
    made at the same clock reading (a plan on detections, then the plan for execution, within one
    /clock tick) share a stamp; each topic keeps its publication order, so the k-th report of a
    stamp goes with the k-th message of that stamp, counted from the last: a transient-local topic
    (planned_trajectory) may have delivered one older message to a recorder that subscribed late,
    and that one comes first.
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


def detection_pair(recording: Recording, plan: PlanRecord) -> tuple[Decoded, Decoded] | None:
    """Return the ripe and unripe detections plan ``plan`` was made on, or None if not in the bag.

    planner_node reports the ripe array's stamp as ``detections_stamp``. The ripe array is the one
    of that stamp recorded last before the report (the simulation never repeats a stamp; a bag of
    several runs might); its unripe partner is the unripe array of the same stamp chosen the same
    way, else the nearest in stamp (the node pairs arrays up to ``sync_tolerance`` apart; the
    caller checks the gap).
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


def latest_pair_before(recording: Recording, index: int) -> tuple[Decoded, Decoded] | None:
    """Return the last ripe array before bag position ``index`` with an unripe array of its stamp.

    That is what planner_node most likely planned on, for plan reports that do not name their
    detections (older bags).
    """
    unripe = recording.by_stamp('unripe')
    for ripe in reversed(recording['ripe']):
        if ripe.index < index and ripe.stamp_ns in unripe:
            return ripe, unripe[ripe.stamp_ns][-1]
    return None
