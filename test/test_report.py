"""iprompt-report: Table I of a recorded run equals what was published live.

The simulation's and the planner's reports; --plots writes readable PNGs (also from a bag without
markers or feedback); bad input is one line.
"""

from __future__ import annotations

import json
import math
import re

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('matplotlib')

import numpy as np  # noqa: E402
from helpers.bags import (bad_bags, chunk_indexes, copy_bag, flip_bit, one_line,  # noqa: E402
                          small_bag)
from helpers.runs import Run  # noqa: E402
from iprompt_msgs.msg import FruitDistances  # noqa: E402

from iprompt_ros.analysis import figures, picks, regression  # noqa: E402
from iprompt_ros.cli import report  # noqa: E402
from iprompt_ros.ros import decoding  # noqa: E402

PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def run(recorded_run) -> Run:
    """One recorded run, of C_IV and Fig. 7b, and its pick reports, plan reports and goal statuses.

    The reports and statuses are those seen live; test/conftest.py records the run once for this
    file and test_replay.py.
    """
    return recorded_run


def executed_plan_times(run: Run) -> list[float]:
    """plan_time of each executed plan as seen live."""
    return [plan.plan_time for plan in executed_plans(run)]


def executed_plans(run: Run) -> list:
    """Return the plan report of each executed plan as seen live.

    It is the last plan report received before a new goal appeared in the action's status
    (planner_node publishes the report, then sends the goal).
    """
    last_plan, seen, plans = None, set(), []
    for kind, message in run.events:
        if kind == 'plan':
            last_plan = message
        elif kind == 'status':
            for status in message.status_list:
                goal = bytes(status.goal_info.goal_id.uuid)
                if goal not in seen:
                    seen.add(goal)
                    plans.append(last_plan)
    return plans


def test_the_report_holds_the_numbers_published_live(run, capsys):
    assert report.main([str(run.bag), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    live = run.picks
    assert len(data) == len(live) == 2
    plans = executed_plans(run)
    assert len(plans) == 2
    for pick, message, plan in zip(data, live, plans):
        plan_time = plan.plan_time
        assert (pick['target'], pick['success'], pick['outcome']) == (
            message.target_id,
            True,
            message.outcome,
        )
        assert pick['scene'] == pick['plan']['scene'] == message.scene and pick['scene'] in (
            'c_iv',
            'fig7b',
        )
        assert pick['execution_s'] == message.execution_time
        assert (
            pick['start_time']
            == (message.start_time.sec * 1_000_000_000 + message.start_time.nanosec) * 1e-9
        )
        assert pick['plan']['plan_time_s'] == plan_time
        # every field, as sent
        assert pick['report']['fruits'][0]['fruit_id'] == message.fruits[0].fruit_id
        fruits = {f.fruit_id: f for f in message.fruits}
        rows = {row['fruit']: row for row in pick['fruits']}
        # The target and every neighbour reached are in the table, with the live values.
        assert set(rows) == {
            f for f, v in fruits.items() if v.role == FruitDistances.ROLE_TARGET or v.reached
        }
        for fruit, row in rows.items():
            live_row = fruits[fruit]
            assert row['role'] == (
                'target' if live_row.role == FruitDistances.ROLE_TARGET else 'neighbour'
            )
            assert row['d_min'] == live_row.d_min and row['d_max'] == live_row.d_max
            assert row['contact'] == live_row.contact and row['reached'] == live_row.reached
        # The executed plan's pushes, as published live (none on these scenes with the default
        # geometric strategy, which passes their occluders); each named by its fruit, and every
        # pushed neighbour was touched (Table I's contact).
        pushes = pick['plan']['pushes']
        assert [p['detection'] for p in pushes] == [p.fruit_id for p in plan.pushes]
        assert [p['direction'][:2] for p in pushes] == [p.direction_name for p in plan.pushes]
        assert all(p['fruit'] in rows for p in pushes)
        assert all(
            rows[p['fruit']]['contact'] and rows[p['fruit']]['pushed'] == p['direction']
            for p in pushes
        )
    # which scene each pick came from
    assert [pick['scene'] for pick in data] == ['c_iv', 'fig7b']


def test_the_markdown_table(run, capsys):
    assert report.main([str(run.bag)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert report.HEADER in lines and report.RULE in lines
    rows = [
        [c.strip() for c in line.split('|')[1:-1]]
        for line in lines
        if line.startswith('| ') and line != report.HEADER
    ]
    assert all(len(row) == 14 for row in rows)
    plan_times = executed_plan_times(run)
    for number, (message, plan_time) in enumerate(zip(run.picks, plan_times), 1):
        fruits = {f.fruit_id: f for f in message.fruits}
        # the scene column aside
        mine = [row[:1] + row[2:] for row in rows if row[0] == str(number)]
        first = mine[0]
        assert (
            rows[[r[0] for r in rows].index(str(number))][1]
            == message.scene
            == ('c_iv', 'fig7b')[number - 1]
        )
        assert first[1:5] == [message.target_id, 'yes', message.target_id, 'target']
        assert (
            first[10] == f'{plan_time * 1e3:.2f}' and first[11] == f'{message.execution_time:.2f}'
        )
        # cycle time, read back
        assert first[12] == f'{plan_time + message.execution_time:.2f}'
        for row in mine:
            live_row = fruits[row[3]]
            assert row[7] == f'{live_row.d_min * 100:.2f}'
            assert row[8] == f'{live_row.d_max * 100:.2f}'
            assert row[9] == ('yes' if live_row.contact else 'no')
        assert all(row[5] in ('v1+', 'v1-', 'v2+', 'v2-') for row in mine[1:] if row[5] != '-')
    assert lines[-1].startswith('2 of 2 pick(s) succeeded; plan time mean ')
    assert ' picks per hour' in lines[-1]


def test_plots_are_written_per_pick_as_vector_figures_at_paper_size(run, tmp_path, capsys):
    assert report.main([str(run.bag), '--plots', str(tmp_path / 'plots')]) == 0
    written = sorted((tmp_path / 'plots').glob('*'))
    assert [p.name for p in written] == ['pick_01_target.pdf', 'pick_02_target.pdf']
    assert capsys.readouterr().out.count('wrote ') == 2
    for path in written:
        data = path.read_bytes()
        assert data[:5] == b'%PDF-'
        # the page is the paper's two-column width: 7.16 in = 515.5 pt
        box = re.search(rb'/MediaBox \[ *0 0 ([\d.]+) ([\d.]+) *\]', data)
        assert box and abs(float(box[1]) - 7.16 * 72) < 1, box


def test_png_plots_have_a_panel_title_each_and_are_not_blank(run, tmp_path):
    import matplotlib.image

    assert report.main([str(run.bag), '--plots', str(tmp_path / 'png'), '--format', 'png']) == 0
    for path in sorted((tmp_path / 'png').glob('*.png')):
        assert path.read_bytes()[:8] == PNG
        image = matplotlib.image.imread(path)
        width = round(figures.PAPER_WIDTH_IN * 300)
        assert abs(image.shape[1] - width) <= 2 and image[..., :3].std() > 0.05
    assert report.main([str(run.bag), '--plots', str(tmp_path / 'svg'), '--format', 'svg']) == 0
    svg = (tmp_path / 'svg' / 'pick_02_target.svg').read_text()
    titles = re.findall(r'\(([a-h])\) (?:plan|executed|tracking error)', svg)
    assert sorted(titles) == list('abcdefgh'), titles


def test_plots_without_markers_or_feedback_fall_back(run, tmp_path):
    recording = decoding.load_recording(run.bag, report.PLOT_ROLES)
    settings = regression.ReplanSettings.load()
    pick = picks.picks(recording)[1]
    recorded = figures.planned_path(recording, pick, settings)
    plan = executed_plans(run)[1]
    assert recorded.source == 'recorded planned_path' and len(recorded.stems) == len(plan.pushes)
    assert len(recorded.via_points) == len(plan.via_points)

    stripped = copy_bag(
        run.bag,
        tmp_path / 'stripped',
        keep=lambda raw: raw.topic not in ('/planned_path', recording.topics['feedback']),
    )
    bare = decoding.load_recording(stripped, report.PLOT_ROLES)
    pick = picks.picks(bare)[1]
    again = figures.planned_path(bare, pick, settings)
    assert again.source.startswith('re-planned')
    # the markers hold the plan's mean exactly
    np.testing.assert_array_equal(again.mean, recorded.mean)
    np.testing.assert_allclose(again.tube_sizes, recorded.tube_sizes, rtol=1e-12)
    np.testing.assert_array_equal(again.via_points, recorded.via_points)
    np.testing.assert_allclose(again.stems, recorded.stems, atol=1e-12)
    start = pick.start_ns
    names = list(settings.params.arm.joint_names)
    from iprompt_ros.planning.kinematics import ScaraKinematics

    times, q, _gripper = figures.executed_path(
        bare, names, ScaraKinematics(settings.params.arm), start, pick.end_ns
    )
    assert len(times) > 20 and np.all(np.diff(times) > 0)
    error_times, errors, source = figures.tracking_error(
        bare, pick, names, start, pick.end_ns, (times, q)
    )
    assert source.startswith('planned trajectory') and len(error_times) == len(times)
    # the arm follows the plan until the pick
    assert np.nanmax(np.abs(errors[: len(errors) // 2])) < 0.05
    written = figures.plot_pick(bare, pick, settings, tmp_path / 'plots' / 'bare.png')
    assert written.read_bytes()[:8] == PNG and written.stat().st_size > 50_000


def test_fruit_tracks_follow_the_pushed_neighbours(run):
    recording = decoding.load_recording(run.bag, report.PLOT_ROLES)
    pick = picks.picks(recording)[1]  # Fig. 7b: n1 and n2 pushed aside
    tracks = {
        t.fruit_id: t for t in figures.fruit_tracks(recording, pick, pick.start_ns, pick.end_ns)
    }
    assert set(tracks) == {'target', 'n1', 'n2'}
    # the fruits at rest, planned on
    ripe, unripe = decoding.detection_pair(recording, pick.plan)
    rest = {
        pick.fruit_ids[f'{kind}_{i}']: position
        for kind, message in (('ripe', ripe), ('unripe', unripe))
        for i, position in enumerate(figures._poses(message.message))
    }
    np.testing.assert_allclose(tracks['target'].positions[0], rest['target'], atol=0.01)
    for fruit in pick.fruits:
        if fruit.role != FruitDistances.ROLE_NEIGHBOUR:
            continue
        moved = np.linalg.norm(tracks[fruit.fruit_id].positions - rest[fruit.fruit_id], axis=1)
        # Pushed aside visibly; sampled at 10 Hz, at most the largest displacement the simulation
        # measured.
        assert 0.01 < moved.max() <= fruit.max_displacement + 1e-6, fruit


# ------------------------------------------------------------------------------------------ bad
# input

def test_bad_bags_are_one_line_and_exit_2(run, tmp_path, capsys):
    for name, (path, message) in bad_bags(tmp_path, run.bag).items():
        assert report.main([str(path)]) == 2, name
        err = one_line(capsys)
        assert err.startswith('iprompt-report: ') and message in err, (name, err)


def test_bags_without_pick_reports(run, tmp_path, capsys):
    assert report.main([str(small_bag(tmp_path / 'chatter', ['x']))]) == 2
    assert (
        'the report needs /harvester_sim_node/pick_report, which the bag does not hold'
        in one_line(capsys)
    )
    no_picks = copy_bag(
        run.bag,
        tmp_path / 'no_picks',
        keep=lambda raw: raw.topic != '/harvester_sim_node/pick_report',
    )
    assert report.main([str(no_picks), '--plots', str(tmp_path / 'plots')]) == 2
    assert '/harvester_sim_node/pick_report (no messages)' in one_line(capsys)
    assert not (tmp_path / 'plots').exists()


def test_a_bag_without_plan_reports_still_reports(run, tmp_path, capsys):
    only_picks = copy_bag(run.bag, tmp_path / 'only_picks',
                          keep=lambda raw: raw.topic == '/harvester_sim_node/pick_report')
    assert report.main([str(only_picks), '--plots', str(tmp_path / 'plots')]) == 0
    out = capsys.readouterr().out
    assert '2 pick(s) without their plan report in the bag' in out
    first = [
        c.strip()
        for c in next(line for line in out.splitlines() if line.startswith('| 1 |')).split('|')
    ]
    # No plan time, so no cycle time; the execution time.
    assert first[-4] == '-' and math.isfinite(float(first[-3])) and first[-2] == '-'
    assert len(list((tmp_path / 'plots').glob('*.pdf'))) == 2        # panels say what is missing


def test_plots_into_a_file_is_one_line(run, tmp_path, capsys):
    (tmp_path / 'taken').write_text('')
    assert report.main([str(run.bag), '--plots', str(tmp_path / 'taken')]) == 2
    assert 'iprompt-report: ' in one_line(capsys)


def test_bad_parameter_file_is_one_line(run, tmp_path, capsys):
    (tmp_path / 'params.yaml').write_text(
        'planner_node:\n  ros__parameters:\n    arm:\n      link1_length: -1\n'
    )
    assert report.main([str(run.bag), '--params', str(tmp_path / 'params.yaml')]) == 2
    assert 'arm.link1_length' in one_line(capsys)


def test_a_damaged_bag_is_refused_unless_allowed_and_the_loss_is_said(run, tmp_path, capsys):
    # A chunk failing its CRC was skipped silently: exit 0 with one pick fewer.
    from iprompt_ros.bag import BagWriter, bag_info, iter_raw_messages
    from iprompt_ros.cli import replay as replay_tool

    source, bag = bag_info(run.bag), tmp_path / 'damaged'
    with BagWriter(bag, chunk_size=1, flush_period=None, metadata_period=None) as writer:
        # a chunk a message
        for topic in source.topics:
            writer.add_topic(
                topic.name, topic.type, topic.offered_qos_profiles, topic.type_description_hash
            )
        for raw in iter_raw_messages(run.bag):
            if raw.topic == '/harvester_sim_node/pick_report':
                writer.write(raw.topic, raw.data, raw.log_time_ns, raw.publish_time_ns)
    first = chunk_indexes(bag / 'damaged_0.mcap')[0]
    flip_bit(bag / 'damaged_0.mcap', first.chunk_start_offset + first.chunk_length - 20)
    assert report.main([str(bag)]) == 2
    err = one_line(capsys)
    assert 'damaged' in err and '1 message(s) lost: /harvester_sim_node/pick_report 1' in err, err
    assert '--allow-damaged' in err
    assert report.main([str(bag), '--allow-damaged', '--json']) == 0
    captured = capsys.readouterr()
    assert len(json.loads(captured.out)) == 1
    assert 'warning' in captured.err and '1 message(s) lost' in captured.err
    assert replay_tool.main(['--replan', str(bag)]) == 2
    assert 'damaged' in one_line(capsys)
