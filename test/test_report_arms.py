"""iprompt-report on a two-arm bag (issue 13): each pick's arm, figures per arm and for the robot.

The bags are real MCAP written with the package's BagWriter: real serialised PickReport,
PlanReport and Allocation messages on the topics a two-arm run records
(``/<arm>/pick_report``, ``/<arm>/planner_node/plan_report``, ``/allocator_node/allocation``),
built from a list of the arms' moves, whose figures the tests work out on their own.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import statistics
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import Point, Pose, PoseArray, Vector3  # noqa: E402
from helpers.bags import copy_bag, one_line  # noqa: E402
from iprompt_msgs.msg import (Allocation, AllocationDecision, ArmActivity,  # noqa: E402
                              FruitDistances, PickReport, PlanReport, Push)
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from iprompt_ros.analysis import arms as robot  # noqa: E402
from iprompt_ros.bag import BagWriter  # noqa: E402
from iprompt_ros.cli import report  # noqa: E402
from iprompt_ros.config.arms import ALLOCATION_TOPIC  # noqa: E402
from iprompt_ros.ros.decoding import ReplayError, open_bag  # noqa: E402

from helpers.optional import require  # noqa: E402

require('hypothesis')
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ARMS = ('left_arm', 'right_arm')
PLAN_REPORT = 'planner_node/plan_report'


@dataclass
class Move:
    """One move of an arm: a pick of ``fruit`` (the allocator's id), or a move home (no fruit)."""

    arm: str
    start: float                      # simulation time (s)
    execution: float
    fruit: str = ''
    target: str = ''                  # the simulation's fruit id the report names
    plan_time: float = 0.02
    success: bool = True
    clean: bool = True

    @property
    def home(self) -> bool:
        return not self.fruit

    @property
    def end(self) -> float:
        return self.start + self.execution

    @property
    def cycle(self) -> float:
        return self.plan_time + self.execution


def stamp(seconds: float) -> Time:
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


@dataclass
class Allocator:
    """What allocator_node publishes about a pass of ``moves``, as the moves happen."""

    moves: list[Move]
    too_close: set[str] = field(default_factory=set)
    activity: dict[str, str] = field(default_factory=lambda: dict.fromkeys(ARMS, 'idle'))
    holding: dict[str, str] = field(default_factory=lambda: dict.fromkeys(ARMS, ''))
    counts: dict[str, list[int]] = field(default_factory=lambda: {a: [0, 0] for a in ARMS})
    picked: list[str] = field(default_factory=list)
    started: set[str] = field(default_factory=set)

    def message(self, at: float, started: str = '', finished: bool = False) -> Allocation:
        decisions = [AllocationDecision(fruit_id='ripe_far', finish=math.nan,
                                        reason=AllocationDecision.OUT_OF_REACH)]
        fruits = dict.fromkeys(m.fruit for m in self.moves if not m.home)
        for fruit in fruits:
            if fruit in self.picked:
                continue
            holder = [a for a in ARMS if self.holding[a] == fruit]
            if holder:
                arm, reason = holder[0], AllocationDecision.ASSIGNED
            else:
                arm = next(m.arm for m in self.moves if m.fruit == fruit)
                reason = (AllocationDecision.TOO_CLOSE_TO_OTHER_ARM
                          if fruit in self.too_close and fruit not in self.started
                          else AllocationDecision.WAITING)
            decisions.append(AllocationDecision(fruit_id=fruit, reason=reason, arm=arm,
                                                finish=math.nan, started=fruit == started))
        return Allocation(
            header=Header(stamp=stamp(at), frame_id='robot_base'),
            arms=[ArmActivity(name=a, activity=self.activity[a], available=True,
                              fruit_id=self.holding[a], picked=self.counts[a][0],
                              failed=self.counts[a][1]) for a in ARMS],
            decisions=decisions, picked=list(self.picked), finished=finished)


def pick_report(move: Move) -> PickReport:
    fruits = [] if move.home else [FruitDistances(
        fruit_id=move.target, role=FruitDistances.ROLE_TARGET, ripe=True, reached=True,
        d_min=0.001, d_max=0.004, contact=True)]
    return PickReport(
        header=Header(stamp=stamp(move.end)), scene='rows/short_row', target_id=move.target,
        outcome='cut' if move.success else 'not_detected', success=move.success,
        clean=move.clean and move.success, start_time=stamp(move.start),
        execution_time=move.execution, cycle_time=math.nan, fruits=fruits)


def plan(move: Move) -> PlanReport:
    """Return the plan report of ``move``'s plan, made just before its pick started."""
    # a run in real time: the arm waited the plan's own time
    return PlanReport(header=Header(stamp=stamp(move.start - 0.01)), target_id='ripe_0',
                      plan_time=move.plan_time, answer_time=move.plan_time)


def pass_events(moves: list[Move], allocator: Allocator | None) -> list[tuple]:
    """(time, topic, message) of one pass, in the order they happen."""
    events: list[tuple] = []
    if allocator is not None:
        # A new allocator speaks before it heard the clock: stamped 0 (as recorded live).
        events.append((-math.inf, ALLOCATION_TOPIC, lambda: allocator.message(0.0)))
    for move in moves:
        arm = move.arm

        def start(move=move, arm=arm):
            allocator.activity[arm] = 'homing' if move.home else 'starting'
            allocator.holding[arm] = move.fruit
            allocator.started.add(move.fruit)
            return allocator.message(move.start - 0.02, started=move.fruit)

        def picking(move=move, arm=arm):
            allocator.activity[arm] = 'picking'
            return allocator.message(move.start)

        def done(move=move, arm=arm):
            allocator.activity[arm], allocator.holding[arm] = 'idle', ''
            if not move.home:
                allocator.counts[arm][0 if move.success else 1] += 1
                if move.success:
                    allocator.picked.append(move.fruit)
            return allocator.message(move.end + 0.001)

        if allocator is not None:
            events.append((move.start - 0.02, ALLOCATION_TOPIC, start))
        if not move.home:
            events.append((move.start - 0.01, f'/{arm}/{PLAN_REPORT}', lambda m=move: plan(m)))
            if allocator is not None:
                events.append((move.start, ALLOCATION_TOPIC, picking))
        events.append((move.end, f'/{arm}/pick_report', lambda move=move: pick_report(move)))
        if allocator is not None:
            events.append((move.end + 0.001, ALLOCATION_TOPIC, done))
    if allocator is not None:
        last = max(m.end for m in moves) + 0.01
        events.append((last, ALLOCATION_TOPIC, lambda: allocator.message(last, finished=True)))
    events.sort(key=lambda e: e[0])
    return events


def two_arm_bag(directory: Path, passes: list[list[Move]], too_close: set[str] = frozenset(),
                allocation: bool = True, late: bool = False) -> Path:
    """Write the bag a two-arm run of ``passes`` records (each pass an allocator run).

    ``late``: a new allocator's decisions up to the pass's first pick report are recorded just
    after it, as a recorder that subscribes to the new publisher late takes them.
    """
    with BagWriter(directory, flush_period=None, metadata_period=None) as writer:
        for arm in ARMS:
            writer.add_topic(f'/{arm}/pick_report', 'iprompt_msgs/msg/PickReport')
            writer.add_topic(f'/{arm}/{PLAN_REPORT}', 'iprompt_msgs/msg/PlanReport')
        if allocation:
            writer.add_topic(ALLOCATION_TOPIC, 'iprompt_msgs/msg/Allocation')
        log = 1_000_000_000
        for moves in passes:
            allocator = Allocator(moves, set(too_close)) if allocation else None
            events = pass_events(moves, allocator)
            if late and moves is not passes[0]:
                first = next(k for k, e in enumerate(events) if e[1].endswith('/pick_report'))
                held = [e for e in events[:first] if e[1] == ALLOCATION_TOPIC]
                events = ([e for e in events[:first] if e[1] != ALLOCATION_TOPIC]
                          + [events[first]] + held + events[first + 1:])
            for _at, topic, make in events:
                writer.write(topic, bytes(serialize_message(make())), log)
                log += 1_000_000
    return directory


def in_order(moves: list[Move]) -> list[Move]:
    """Return the picks of ``moves`` as the report numbers them: by start, then arm."""
    return sorted((m for m in moves if not m.home), key=lambda m: (m.start, ARMS.index(m.arm)))


def report_json(bag: Path) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert report.main([str(bag), '--json']) == 0
    return json.loads(out.getvalue())


def expected_arm(moves: list[Move], arm: str) -> dict:
    mine = [m for m in moves if m.arm == arm and not m.home]
    cycles = [m.cycle for m in mine]
    cut = sum(m.success for m in mine)
    return {'arm': arm, 'picks': len(mine), 'cut': cut,
            'clean': sum(m.success and m.clean for m in mine),
            'cycle_p50_s': statistics.median(cycles) if cycles else None,
            'picks_per_hour': 3600.0 * cut / sum(cycles) if cycles else None}


def expected_robot(moves: list[Move]) -> dict:
    picks = [m for m in moves if not m.home]
    span = max(m.end for m in picks) - min(m.start for m in picks)
    cut = sum(m.success for m in picks)
    return {'picks': len(picks), 'cut': cut, 'span_s': span, 'picks_per_hour': 3600 * cut / span}


def close(actual, wanted) -> bool:
    if wanted is None or actual is None or isinstance(wanted, str):
        return actual == wanted
    return math.isclose(actual, wanted, rel_tol=1e-9, abs_tol=1e-6)


# A row: the left arm picks three fruits (one failed, then cut by the right arm), the right arm
# three; each is sent home once. The arms work at once.
ROW = [
    Move('left_arm', 1.0, 2.0, 'ripe_0', 'c0_target', plan_time=0.015),
    Move('right_arm', 1.1, 1.8, 'ripe_5', 'c5_target', plan_time=0.030),
    Move('left_arm', 3.2, 2.2, 'ripe_1', '', plan_time=0.020, success=False),
    Move('right_arm', 3.1, 1.9, 'ripe_4', 'c4_target', plan_time=0.025, clean=False),
    Move('right_arm', 5.6, 2.1, 'ripe_1', 'c1_target', plan_time=0.010),
    Move('left_arm', 5.6, 2.0, 'ripe_2', 'c2_target', plan_time=0.040),
    Move('left_arm', 7.8, 1.5),                                      # home
    Move('right_arm', 7.8, 1.4),                                     # home
]


def test_each_pick_names_its_arm_and_the_figures_are_per_arm_and_for_the_robot(tmp_path):
    bag = two_arm_bag(tmp_path / 'row', [ROW], too_close={'ripe_4'})
    data = report_json(bag)
    assert data['arms'] == list(ARMS)
    (only,) = data['passes']
    assert [(p['pick'], p['arm'], p['target'], p['success']) for p in only['picks']] == [
        (k, m.arm, m.target, m.success) for k, m in enumerate(in_order(ROW), 1)]
    for pick, move in zip(only['picks'], in_order(ROW)):
        assert pick['plan']['plan_time_s'] == move.plan_time
        assert math.isclose(pick['cycle_s'], move.cycle)
    for figures, arm in zip(only['arms'], ARMS):
        wanted = expected_arm(ROW, arm)
        assert figures.keys() == wanted.keys()
        assert all(close(figures[k], v) for k, v in wanted.items()), (figures, wanted)
    left, right = only['arms']
    assert (left['picks'], left['cut'], right['clean']) == (3, 2, 2)
    wanted = expected_robot(ROW)
    assert all(close(only['robot'][k], v) for k, v in wanted.items()), only['robot']
    assert math.isclose(only['robot']['span_s'], 7.7 - 1.0)          # both arms at once
    assert only['home_moves'] == 2
    allocation = only['allocation']
    assert allocation['assignments'] == {'left_arm': 3, 'right_arm': 3}
    assert allocation['retries'] == 1                                 # ripe_1, after its failure
    assert allocation['held'] == {'out_of_reach': ['ripe_far'],
                                  'too_close_to_other_arm': ['ripe_4']}
    assert allocation['left'] == {'out_of_reach': ['ripe_far']}
    assert allocation['cut'] == ['ripe_5', 'ripe_0', 'ripe_4', 'ripe_2', 'ripe_1']   # as they end
    assert allocation['assigned_twice'] == [] and allocation['finished'] is True


def test_the_markdown_report_of_two_arms(tmp_path, capsys):
    bag = two_arm_bag(tmp_path / 'row', [ROW])
    assert report.main([str(bag)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert report.ARM_HEADER in lines and report.HEADER not in lines
    rows = [[c.strip() for c in line.split('|')[1:-1]] for line in lines
            if line.startswith('| ') and line[2].isdigit()]
    assert all(len(row) == 15 for row in rows)
    assert [(row[0], row[1], row[3]) for row in rows] == [
        (str(k), m.arm, m.target) for k, m in enumerate(in_order(ROW), 1)]
    figures = {line.split('|')[1].strip(): [c.strip() for c in line.split('|')[2:-1]]
               for line in lines
               if line.startswith(('| left_arm |', '| right_arm |', '| robot |'))}
    left = expected_arm(ROW, 'left_arm')
    assert figures['left_arm'] == ['3', '2', '2', f'{left["cycle_p50_s"]:.2f}',
                                   f'{left["picks_per_hour"]:.0f}']
    robot_line = next(line for line in lines if line.startswith('robot: '))
    assert f'{expected_robot(ROW)["picks_per_hour"]:.0f} picks per hour' in robot_line
    assert '2 move(s) home' in robot_line
    allocator = next(line for line in lines if line.startswith('allocator: '))
    assert 'assigned left_arm 3, right_arm 3; 1 retry(ies)' in allocator


def test_passes_are_split_by_the_allocators_runs(tmp_path):
    # The demo's one-arm pass, then both arms: the simulation's clock runs on across the reset.
    one = [Move('left_arm', 1.0 + 2.5 * k, 2.2, f'ripe_{k}', f'c{k}_target') for k in range(3)]
    two = [Move(ARMS[k % 2], 20.0 + 2.5 * (k // 2), 2.2, f'ripe_{k}', f'c{k}_target')
           for k in range(6)] + [Move('right_arm', 28.0, 1.0)]
    data = report_json(two_arm_bag(tmp_path / 'passes', [one, two]))
    first, second = data['passes']
    assert [p['arm'] for p in first['picks']] == ['left_arm'] * 3
    assert [f['picks'] for f in first['arms']] == [3, 0]
    assert first['arms'][1]['cycle_p50_s'] is None
    assert close(first['robot']['picks_per_hour'], expected_robot(one)['picks_per_hour'])
    assert [f['picks'] for f in second['arms']] == [3, 3] and second['home_moves'] == 1
    assert close(second['robot']['picks_per_hour'], expected_robot(two)['picks_per_hour'])
    assert [p['pick'] for p in first['picks'] + second['picks']] == list(range(1, 10))
    assert first['allocation']['cut'] == ['ripe_0', 'ripe_1', 'ripe_2']
    assert second['allocation']['assignments'] == {'left_arm': 3, 'right_arm': 3}


def test_a_pass_begins_at_its_allocators_first_decision_on_the_clock_not_in_bag_order(tmp_path):
    # A demo's second pass: the recorder took the new allocator's first decisions after the
    # pass's first pick report, which bag order put in the first pass (6 picks, then 4).
    one = [Move('left_arm', 1.0 + 2.5 * k, 2.2, f'ripe_{k}', f'c{k}_target') for k in range(3)]
    two = [Move(ARMS[k % 2], 20.0 + 2.5 * (k // 2), 2.2, f'ripe_{k}', f'c{k}_target')
           for k in range(4)]
    first, second = report_json(two_arm_bag(tmp_path / 'late', [one, two], late=True))['passes']
    assert [f['picks'] for f in first['arms']] == [3, 0]
    assert [f['picks'] for f in second['arms']] == [2, 2]
    assert close(second['robot']['picks_per_hour'], expected_robot(two)['picks_per_hour'])


def test_without_the_allocation_moves_home_are_the_reports_without_a_plan(tmp_path, capsys):
    bag = two_arm_bag(tmp_path / 'row', [ROW])
    bare = copy_bag(bag, tmp_path / 'bare', keep=lambda raw: raw.topic != ALLOCATION_TOPIC)
    assert report.main([str(bare), '--json']) == 0
    captured = capsys.readouterr()
    assert 'no allocator decisions' in captured.err and 'warning' in captured.err
    (only,) = json.loads(captured.out)['passes']
    assert only['allocation'] is None and only['home_moves'] == 2
    assert [f['picks'] for f in only['arms']] == [3, 3]
    assert close(only['robot']['picks_per_hour'], expected_robot(ROW)['picks_per_hour'])


def test_bad_two_arm_input_is_one_line(tmp_path, capsys):
    with pytest.raises(ReplayError, match='middle_arm.*no mount known'):
        report.arm_settings_of(['left_arm', 'middle_arm'], None)
    homes = two_arm_bag(tmp_path / 'homes', [[Move('left_arm', 1.0, 1.0),
                                              Move('right_arm', 1.0, 1.0)]])
    assert report.main([str(homes)]) == 2
    assert 'hold no pick' in one_line(capsys)
    # an allocation topic of another type
    with BagWriter(tmp_path / 'odd', flush_period=None, metadata_period=None) as writer:
        writer.add_topic('/left_arm/pick_report', 'iprompt_msgs/msg/PickReport')
        writer.add_topic(ALLOCATION_TOPIC, 'iprompt_msgs/msg/PickReport')
        writer.write('/left_arm/pick_report', bytes(serialize_message(pick_report(ROW[0]))), 1)
    assert report.main([str(tmp_path / 'odd')]) == 2
    assert f'{ALLOCATION_TOPIC} is iprompt_msgs/msg/PickReport' in one_line(capsys)


def test_the_arms_of_a_bag():
    from iprompt_ros.bag.format import TopicInfo

    def info(*names: str):
        topics = [TopicInfo(n, 'iprompt_msgs/msg/PickReport') for n in names]
        return type('Info', (), {'topics': topics})()

    assert robot.bag_arms(info('/harvester_sim_node/pick_report')) == []
    assert robot.bag_arms(info('/robot/harvester_sim_node/pick_report')) == []
    assert robot.bag_arms(info('/right_arm/pick_report', '/left_arm/pick_report')) == list(ARMS)


# ------------------------------------------------------------------------------------ property

@st.composite
def row_passes(draw) -> list[list[Move]]:
    """One or two passes; per arm, moves one after the other (a pick or a move home)."""
    passes, clock, fruit = [], 1.0, 0
    for _ in range(draw(st.integers(1, 2))):
        moves: list[Move] = []
        for arm in ARMS:
            at = clock + draw(st.floats(0.0, 3.0))
            for _ in range(draw(st.integers(0, 4))):
                execution = draw(st.floats(0.5, 3.0))
                if draw(st.booleans()) or draw(st.booleans()):
                    success = draw(st.booleans())
                    moves.append(Move(arm, at, execution, f'ripe_{fruit}',
                                      f'c{fruit}_target' if success else '',
                                      draw(st.floats(0.001, 0.2)), success, draw(st.booleans())))
                    fruit += 1
                else:
                    moves.append(Move(arm, at, execution))
                at += execution + draw(st.floats(0.05, 1.0))
        if not any(not m.home for m in moves):
            # after the left arm's moves home: an arm makes one move at a time (CI drew a pick
            # starting with a move home of the same arm, which no allocator sends)
            free = max((m.end + 0.1 for m in moves if m.arm == 'left_arm'), default=clock)
            moves.append(Move('left_arm', free, 1.0, f'ripe_{fruit}', f'c{fruit}_target'))
            fruit += 1
        passes.append(moves)
        clock = max(m.end for m in moves) + 1.0
    return passes


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(passes=row_passes())
def test_every_pick_is_reported_once_with_its_arm_and_the_robot_adds_its_arms(tmp_path, passes):
    data = report_json(two_arm_bag(Path(tempfile.mkdtemp(dir=tmp_path)) / 'bag', passes))
    assert len(data['passes']) == len(passes)
    number = 0
    for moves, reported in zip(passes, data['passes']):
        picks = in_order(moves)
        assert [(p['arm'], p['target'], p['success'], p['start_time']) for p in reported['picks']
                ] == [(m.arm, m.target, m.success, round(m.start * 1e9) * 1e-9) for m in picks]
        assert [p['pick'] for p in reported['picks']] == list(range(number + 1,
                                                                    number + len(picks) + 1))
        number += len(picks)
        assert reported['home_moves'] == sum(m.home for m in moves)
        for figures, arm in zip(reported['arms'], ARMS):
            wanted = expected_arm(moves, arm)
            assert all(close(figures[k], v) for k, v in wanted.items()), (figures, wanted)
        totals = reported['robot']
        for key in ('picks', 'cut', 'clean'):
            assert totals[key] == sum(f[key] for f in reported['arms'])
        wanted = expected_robot(moves)
        assert close(totals['span_s'], wanted['span_s'])
        assert close(totals['picks_per_hour'], wanted['picks_per_hour'])
        assert sum(reported['allocation']['assignments'].values()) == len(picks)


def test_a_recorded_two_arm_bag_reads_as_the_arms_wrote_it(tmp_path):
    """The library's view of the same bag: each arm's recording holds only its own topics."""
    bag = two_arm_bag(tmp_path / 'row', [ROW])
    recording = robot.load_robot(bag, report.TABLE_ROLES, open_bag(bag))
    for arm in ARMS:
        own = recording.recordings[arm]
        assert own.topics == {'pick_report': f'/{arm}/pick_report',
                              'plan_report': f'/{arm}/{PLAN_REPORT}'}
        assert len(own['pick_report']) == sum(m.arm == arm for m in ROW)
    assert len(recording.allocations) > len(ROW)


def poses(points) -> PoseArray:
    return PoseArray(header=Header(stamp=stamp(0.9), frame_id='robot_base'),
                     poses=[Pose(position=Point(x=x, y=y, z=z)) for x, y, z in points])


def test_pushes_are_named_by_the_fruit_at_the_same_position(tmp_path):
    # allocator_node re-splits the simulation's detections for each arm (only the arm's own fruit
    # ripe), so counting cannot name the arm's unripe_<j>: the pose of the simulation's detection
    # of the same stamp does. Scene order: c0_target and c1_target ripe, n0 and n1 unripe.
    fruits = {'c0_target': (0.1, 0.0, 0.5), 'n0': (0.11, 0.02, 0.45), 'c1_target': (0.6, 0.0, 0.5),
              'n1': (0.61, 0.02, 0.45)}
    sim_ripe, sim_unripe = ['c0_target', 'c1_target'], ['n0', 'n1']
    arm_ripe, arm_unripe = ['c0_target'], ['n0', 'n1', 'c1_target']      # the left arm's split
    move = Move('left_arm', 1.0, 2.0, 'ripe_0', 'c0_target')
    report_message = pick_report(move)
    report_message.fruits = [FruitDistances(
        fruit_id=f, role=FruitDistances.ROLE_TARGET if f == 'c0_target'
        else FruitDistances.ROLE_NEIGHBOUR, ripe=f in sim_ripe, reached=f == 'c0_target',
        d_min=0.01, d_max=0.04) for f in fruits]
    plan_message = plan(move)
    plan_message.detections_stamp = stamp(0.9)
    plan_message.pushes = [Push(fruit_id='unripe_2', direction_name='v1',
                                direction=Vector3(x=1.0))]      # the right arm's ripe fruit
    with BagWriter(tmp_path / 'pushes', flush_period=None, metadata_period=None) as writer:
        topics = {'/fruits/ripe': poses(fruits[f] for f in sim_ripe),
                  '/fruits/unripe': poses(fruits[f] for f in sim_unripe),
                  '/left_arm/fruits/ripe': poses(fruits[f] for f in arm_ripe),
                  '/left_arm/fruits/unripe': poses(fruits[f] for f in arm_unripe)}
        for name in topics:
            writer.add_topic(name, 'geometry_msgs/msg/PoseArray')
        writer.add_topic(f'/left_arm/{PLAN_REPORT}', 'iprompt_msgs/msg/PlanReport')
        writer.add_topic('/left_arm/pick_report', 'iprompt_msgs/msg/PickReport')
        log = 1_000_000_000
        for name, message in [*topics.items(), (f'/left_arm/{PLAN_REPORT}', plan_message),
                              ('/left_arm/pick_report', report_message)]:
            writer.write(name, bytes(serialize_message(message)), log)
            log += 1_000_000
    (only,) = report_json(tmp_path / 'pushes')['passes']
    (pick,) = only['picks']
    pushed = [row for row in pick['fruits'] if row['pushed']]
    assert [(row['fruit'], row['pushed']) for row in pushed] == [('c1_target', 'v1+')]
