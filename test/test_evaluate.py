"""iprompt-evaluate: the three modes over ROS, its tables, and its behaviour on faults.

Each mode runs simulation, planner and recorder processes; the faults are a node that dies and a
set-up that is wrong.
"""

import csv
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from iprompt_ros import evaluation
from iprompt_ros.bag import bag_info
from iprompt_ros.cli import evaluate
from iprompt_ros.evaluation import picks
from iprompt_ros.evaluation.results import (HARNESS_FAILURES, OCCLUDED, WALL_CLOCK_FIELDS, PickRow,
                                            judge, row_from_reports, summary_table)
from iprompt_ros.graph import spin_until

ROOT = Path(__file__).resolve().parents[1]


def _evaluate(args, env, timeout):
    return subprocess.run(
        [sys.executable, '-m', 'iprompt_ros.cli.evaluate', '--no-progress', *args],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _rows(path):
    with path.open(newline='') as stream:
        return list(csv.DictReader(stream))


def test_quick_evaluation_pushing_beats_no_pushing(ros_env, tmp_path):
    output = tmp_path / 'tmp'
    # ~25 s on 2 cores
    run = _evaluate(['--quick', '--output', str(output)], ros_env, timeout=150)
    assert run.returncode == 0, run.stdout + run.stderr
    assert 'Traceback' not in run.stderr
    rows = _rows(output / 'results.csv')
    assert set(rows[0]) >= {
        'scene',
        'target',
        'mode',
        'success',
        'clean',
        'contact',
        'target_displacement_m',
        'plan_time_s',
        'execution_s',
        'others_inside',
    }
    scenes = {r['scene'] for r in rows}
    assert scenes == set(OCCLUDED) | {'random_0', 'random_1'}
    assert len(rows) == 7 * 3 and {r['mode'] for r in rows} == {'iprompt', 'no_push', 'vertical'}
    assert not [r for r in rows if r['outcome'] in HARNESS_FAILURES], rows

    occluded = [r for r in rows if r['scene'] in OCCLUDED]
    clean = {
        mode: sum(r['clean'] == 'true' for r in occluded if r['mode'] == mode)
        for mode in evaluation.MODES
    }
    assert clean['iprompt'] > clean['no_push'], clean
    assert clean['iprompt'] > clean['vertical'], clean
    for row in occluded:
        if row['mode'] == 'iprompt' and row['scene'] in OCCLUDED:
            assert row['clean'] == 'true', row             # the occluders are pushed or passed
        assert float(row['execution_s']) > 0.5, row
        assert (row['plan_time_s'] == '') == (row['mode'] == 'vertical'), row
        if row['clean'] == 'false':
            assert row['reason'], row                     # why not, in words

    table = (output / 'results.md').read_text()
    for mode in evaluation.MODES:
        assert f'| {mode} | 7 |' in run.stdout and f'| {mode} | 7 |' in table
    assert str(output / 'results.csv') in run.stdout
    for mode in evaluation.MODES:
        info = bag_info(output / 'bags' / mode)
        assert info.message_count > 0
        assert str(output / 'bags' / mode) in run.stdout
    assert sorted(p.name for p in (output / 'scenes').glob('*.yaml')) == [
        'random_0.yaml',
        'random_1.yaml',
    ]


def _children(domain, name):
    """List the PIDs of the node processes ``name`` on ROS domain ``domain`` (this test's own)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            command = (entry / 'cmdline').read_bytes().split(b'\0')
            environment = (entry / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        if (
            f'iprompt_ros.nodes.{name}'.encode() in command
            and f'ROS_DOMAIN_ID={domain}'.encode() in environment
        ):
            found.append(int(entry.name))
    return found


def test_a_node_that_dies_fails_one_pick_and_the_run_goes_on(ros_env, ros_domain, tmp_path):
    output = tmp_path / 'run'
    scenes = 'c_iv,c_vi,fig7a,fig7b,fig7c,c_i_below'
    process = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'iprompt_ros.cli.evaluate',
            '--no-progress',
            '--scenes',
            scenes,
            '--random',
            '0',
            '--modes',
            'vertical',
            '--output',
            str(output),
        ],
        env=ros_env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        log = output / 'logs' / 'vertical' / 'harvester_sim_node.log'
        spin_until(None, lambda: log.is_file() and 'succeeded' in log.read_text(), 60, period=0.05)
        pids = _children(ros_domain, 'harvester_sim_node')
        assert len(pids) == 1, pids
        os.kill(pids[0], signal.SIGKILL)
        out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 3, out + err            # some pick could not be run
    assert 'Traceback' not in err
    rows = _rows(output / 'results.csv')
    assert len(rows) == 6
    died = [r for r in rows if r['outcome'] == 'node_died']
    assert len(died) == 1 and 'harvester_sim_node exited with code -9' in died[0]['reason'], rows
    after = rows[rows.index(died[0]) + 1:]
    assert after and all(r['outcome'] in ('cut', 'not_detected', 'escaped') for r in after), [
        (r['scene'], r['outcome'], r['reason']) for r in rows]
    assert (output / 'logs' / 'vertical' / 'harvester_sim_node.2.log').is_file()  # restarted
    assert (
        _children(ros_domain, 'harvester_sim_node') == []
        and _children(ros_domain, 'run_recorder_node') == []
    )
    assert bag_info(output / 'bags' / 'vertical').message_count > 0


@pytest.mark.parametrize('args, message', [
    (['--scenes', 'no_such_scene'], "unknown scene 'no_such_scene'"),
    (['--modes', 'iprompt,sideways'], '--modes'),
    (['--scenes', '', '--random', '0'], 'nothing to evaluate'),
])
def test_setup_errors_are_one_line(ros_env, tmp_path, args, message):
    run = _evaluate([*args, '--output', str(tmp_path / 'out')], ros_env, timeout=60)
    assert run.returncode == 2
    assert run.stderr.startswith('iprompt-evaluate: ') and message in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert not (tmp_path / 'out').exists()


def test_an_existing_output_is_refused(tmp_path):
    (tmp_path / 'results.csv').write_text('')
    assert evaluate.main(['--quick', '--output', str(tmp_path), '--no-progress']) == 2


def test_clean_and_the_reason_when_not():
    tolerance = evaluation.KNOCK_TOLERANCE
    clean = judge(
        PickRow(
            's', 'target', 'iprompt', success=True, target_displacement_m=tolerance, outcome='cut'
        )
    )
    assert clean.clean and clean.reason == ''
    knocked = judge(
        PickRow(
            's',
            'target',
            'iprompt',
            success=True,
            target_displacement_m=tolerance + 1e-4,
            outcome='cut',
        )
    )
    assert not knocked.clean and 'knocked 5.1 mm' in knocked.reason
    inside = judge(
        PickRow(
            's',
            'target',
            'no_push',
            success=True,
            target_displacement_m=0.0,
            others_inside='n1',
            outcome='cut',
        )
    )
    assert not inside.clean and 'n1 in the funnel' in inside.reason
    missed = judge(PickRow('s', 'target', 'vertical', outcome='not_detected'))
    assert not missed.clean and 'not_detected' in missed.reason


def test_summary_table_rates_and_percentiles():
    rows = [
        PickRow(
            's',
            f't{k}',
            'iprompt',
            success=True,
            contact=k < 3,
            target_displacement_m=k * 1e-3,
            plan_time_s=(k + 1) * 1e-3,
            execution_s=2.0,
            outcome='cut',
        )
        for k in range(10)
    ]
    rows += [PickRow('s', 't0', 'vertical', outcome='not_detected', execution_s=1.0)]
    for row in rows:
        judge(row)
    lines = summary_table(rows, ['iprompt', 'vertical']).splitlines()
    cells = [c.strip() for c in lines[2].split('|')[1:-1]]
    assert cells[:5] == ['iprompt', '10', '100.0 % (10/10)', '60.0 % (6/10)', '30.0 % (3/10)']
    # mm, mm, ms, ms, s; the cycle: plan + execution (s), and 10 picks over their 20.055 s
    assert cells[5:] == ['4.5', '9.0', '5.50', '9.91', '2.00', '2.01', '1795']
    vertical = [c.strip() for c in lines[3].split('|')[1:-1]]
    assert vertical == [
        'vertical',
        '1',
        '0.0 % (0/1)',
        '0.0 % (0/1)',
        '0.0 % (0/1)',
        '-',
        '-',
        '-',
        '-',
        '1.00',
        '1.00',
        '0',
    ]
    assert all(math.isnan(r.plan_time_s) for r in rows if r.mode == 'vertical')


def test_picks_of_every_ripe_fruit_and_random_scene_files(tmp_path):
    specs = picks.pick_specs(picks.load_scenes(['c_iii', 'c_iv']), [7, 8], tmp_path)
    assert [(s.scene, s.target) for s in specs] == [
        ('c_iii', 'target'),
        ('c_iii', 'ripe2'),
        ('c_iv', 'target'),
        ('random_7', 'target'),
        ('random_8', 'target'),
    ]
    second = specs[1]
    assert (
        'target' not in second.layout
        and 'ripe2' in second.layout
        and Path(second.source).is_file()
    )
    assert specs[0].source == 'c_iii'                    # a bundled scene is loaded by name
    for spec in specs[3:]:
        assert Path(spec.source).parent == tmp_path and spec.layout.ripe_ids == ['target']


def test_a_row_from_typed_reports_names_pushes_by_scene_fruit():
    """The row names a push by the scene's fruit, though the planner names fruits by detection.

    The planner says unripe_1; the pick report lists the scene's fruits in the order the simulation
    detects them. The row names the push by the scene's fruit also where every stem shares one root
    (C_II), and takes the figures from the reports' fields.
    """
    from geometry_msgs.msg import Vector3
    from iprompt_msgs.msg import FruitDistances, PickReport, PlanReport, Push

    # target, n1, n2: three stems from one root
    scene = picks.load_scenes(['c_ii_above'])[0][2]
    spec = picks.PickSpec(scene='c_ii_above', source='c_ii_above', layout=scene, target='target')
    role = {True: FruitDistances.ROLE_TARGET, False: FruitDistances.ROLE_NEIGHBOUR}
    pick = PickReport(
        target_id='target',
        outcome='cut',
        success=True,
        target_displacement=0.001,
        target_max_displacement=0.002,
        execution_time=2.5,
        others_inside=['n1'],
        fruits=[
            FruitDistances(
                fruit_id=f,
                role=role[f == 'target'],
                ripe=bool(r),
                reached=True,
                d_min=0.03,
                d_max=0.05,
                contact=f == 'n2',
            )
            for f, r in zip(scene.ids, scene.ripe)
        ],
    )
    plan = PlanReport(target_id='ripe_0', plan_time=0.004, pushes=[
        Push(fruit_id='unripe_1', direction_name='v1', direction=Vector3(x=-1.0))])
    row = row_from_reports(spec, 'iprompt', pick, plan)
    assert row.pushes == 'n2:v1' and row.plan_time_s == 0.004 and row.execution_s == 2.5
    assert row.success and row.contact and row.others_inside == 'n1' and row.outcome == 'cut'
    # another fruit was swallowed
    assert not row.clean and 'n1 in the funnel too' in row.reason


# -- in process, on clusters nobody tuned for -----------------------------------------------------
def test_in_process_on_held_out_clusters_pushing_beats_not_pushing(tmp_path):
    # Held-out seeds (iprompt_ros.planning.clusters.SPLITS): the parameters were chosen on the
    # tuning split only. 24 clusters, four of each kind; the targets, with room for a small
    # sample.
    output = tmp_path / 'held_out'
    code = evaluate.main(
        [
            '--in-process',
            '--clusters',
            'held_out:24',
            '--scenes',
            '',
            '--jobs',
            '2',
            '--modes',
            'iprompt,no_push',
            '--output',
            str(output),
            '--no-progress',
        ]
    )
    assert code == 0
    rows = _rows(output / 'results.csv')
    assert len(rows) == 24 * 2 and {r['kind'] for r in rows} == {
        'below',
        'front',
        'side',
        'above',
        'mixed',
        'control',
    }
    by = {(r['scene'], r['mode']): r for r in rows}
    scenes = sorted({r['scene'] for r in rows})
    occluded = [s for s in scenes if not s.startswith('control')]
    clean = {
        m: [s for s in occluded if by[(s, m)]['clean'] == 'true'] for m in ('iprompt', 'no_push')
    }
    assert len(clean['iprompt']) >= 0.85 * len(occluded), clean
    assert all(by[(s, 'iprompt')]['clean'] == 'true' for s in scenes if s.startswith('control'))
    failing = [s for s in occluded if s not in clean['no_push']]
    assert failing and sum(s in clean['iprompt'] for s in failing) >= 0.75 * len(failing)
    spoiled = [s for s in clean['no_push'] if s not in clean['iprompt']]
    assert len(spoiled) <= 1, spoiled
    table = (output / 'results.md').read_text()
    assert '| all occluded | 20 |' in table and '| below | 4 |' in table


def test_scenes_folder_in_process(tmp_path):
    from iprompt_ros.planning.clusters import cluster_set

    folder = tmp_path / 'mine'
    folder.mkdir()
    for scene in cluster_set('held_out', 3, start=100):
        picks.write_scene(scene, folder / f'{scene.name}.yaml')
    output = tmp_path / 'out'
    assert (
        evaluate.main(
            [
                '--in-process',
                '--scenes',
                str(folder),
                '--modes',
                'iprompt',
                '--output',
                str(output),
                '--no-progress',
            ]
        )
        == 0
    )
    rows = _rows(output / 'results.csv')
    assert [r['scene'] for r in rows] == sorted(p.stem for p in folder.glob('*.yaml'))
    assert all(r['kind'] and r['plan_time_s'] for r in rows)
    assert evaluate.main(['--in-process', '--scenes', str(tmp_path / 'empty'), '--output',
                          str(tmp_path / 'o2')]) == 2


def test_truth_and_camera_in_one_run_side_by_side(tmp_path):
    """--perception truth,camera: every pick on each, their per-kind tables in one results.md."""
    output = tmp_path / 'both'
    code = evaluate.main(['--in-process', '--clusters', 'held_out:6', '--scenes', '', '--modes',
                          'iprompt,no_push', '--perception', 'truth,camera', '--jobs', '2',
                          '--output', str(output), '--no-progress'])
    assert code == 0
    rows = _rows(output / 'results.csv')
    assert len(rows) == 6 * 2 * 2
    picks = {(r['scene'], r['mode']) for r in rows}
    for perception in ('truth', 'camera'):
        mine = {(r['scene'], r['mode']) for r in rows if r['perception'] == perception}
        assert mine == picks
    assert all(r['clean'] == 'true' for r in rows
               if r['kind'] == 'control' and r['mode'] == 'iprompt')
    table = (output / 'results.md').read_text()
    truth, camera = (table.index('## Planned on truth'), table.index('## Planned on camera'))
    assert truth < camera
    assert table.count('### Per kind of generated cluster') == 2
    assert table[camera:].count('| all occluded | 5 |') == 1


def test_a_perception_given_twice_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main(['--in-process', '--perception', 'camera,camera', '--no-progress'])
    assert exit_info.value.code == 2
    assert 'at most once' in capsys.readouterr().err


def test_set_changes_a_planner_parameter_for_the_run(tmp_path):
    output = tmp_path / 'set'
    assert evaluate.main(['--in-process', '--scenes', 'c_iv', '--modes', 'iprompt', '--set',
                          'timing.push_speed_max=0.1', '--output', str(output),
                          '--no-progress']) == 0
    slow = float(_rows(output / 'results.csv')[0]['execution_s'])
    assert evaluate.main(['--in-process', '--scenes', 'c_iv', '--modes', 'iprompt', '--output',
                          str(tmp_path / 'default'), '--no-progress']) == 0
    assert slow > float(_rows(tmp_path / 'default' / 'results.csv')[0]['execution_s'])


@pytest.mark.parametrize('args, message', [
    (['--in-process', '--set', 'no_such.parameter=1'], 'no_such.parameter'),
    (['--in-process', '--set', 'timing.push_speed_max'], 'NAME=VALUE'),
    (['--in-process', '--set', 'timing.push_speed_max=-1'], 'push_speed_max'),
    (['--set', 'timing.push_speed_max=0.1'], 'needs --in-process'),
])
def test_a_bad_set_is_refused_in_one_line(capsys, args, message):
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([*args, '--no-progress'])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_over_ros_the_planner_is_told_what_the_camera_sees(ros_env, tmp_path):
    """--perception camera over ROS: the simulation's camera detector, planner_node's tracker.

    Run twice, the second time beside two busy loops: the same rows but for the wall-clock
    columns. The camera's noise is drawn frame by frame, so a clock that ran on while the recorder
    subscribed changed the picks (fig7b once ended not_detected).
    """
    output = tmp_path / 'camera'
    args = ['--scenes', 'c_iv,fig7b', '--random', '0', '--modes', 'iprompt',
            '--perception', 'camera']
    run = _evaluate([*args, '--output', str(output)], ros_env, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = _rows(output / 'results.csv')
    assert [(r['scene'], r['perception'], r['outcome']) for r in rows] == [
        ('c_iv', 'camera', 'cut'), ('fig7b', 'camera', 'cut')], rows
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    try:
        again = _evaluate([*args, '--output', str(tmp_path / 'again')], ros_env, timeout=400)
    finally:
        for process in busy:
            process.kill()
            process.wait()
    assert again.returncode == 0, again.stdout + again.stderr
    assert [{k: v for k, v in r.items() if k not in WALL_CLOCK_FIELDS}
            for r in _rows(tmp_path / 'again' / 'results.csv')] == [
        {k: v for k, v in r.items() if k not in WALL_CLOCK_FIELDS} for r in rows]
    planner_log = (output / 'logs' / 'iprompt' / 'planner_node.log').read_text()
    sim_log = (output / 'logs' / 'iprompt' / 'harvester_sim_node.log').read_text()
    # the graph ran as asked: the node's camera model, its Detection3DArray through the
    # planner's tracker, whose names (fruit_<k>) the picks carry (a PoseArray pair's: ripe_<k>)
    assert 'detections: camera (3 view(s))' in sim_log, sim_log[:2000]
    assert 'pick of fruit_' in planner_log and 'pick of ripe_' not in planner_log, planner_log


@pytest.mark.parametrize('args, message', [
    (['--timeout', 'nan'], "argument --timeout: 'nan': give a finite number > 0"),
    (['--timeout=-inf'], "argument --timeout: '-inf': give a finite number > 0"),
    (['--timeout', '1e300'], 'and <= 86400'),
    (['--seed', '-1'], "argument --seed: '-1': give an integer from 0"),
    (['--seed', '1.5'], "argument --seed: '1.5'"),
    (['--random', '-1'], "argument --random: '-1': give an integer from 0"),
    (['--jobs', '0'], "argument --jobs: '0': give an integer from 1 to 64"),
    (['--jobs', '9'], 'give an integer from 1 to 4 (without --in-process)'),
    (['--clusters', 'tuning:-1'], "argument --clusters: '-1': give an integer from 0"),
    (['--clusters', 'tuning:nan'], "argument --clusters: 'nan'"),
    (['--clusters', 'sideways:3'], 'SPLIT one of tuning, held_out'),
    (['--clusters', 'tuning:10:1199995'], 'START + N must be <= 1200000'),
])
def test_every_number_is_checked_in_one_line_before_anything_runs(capsys, args, message):
    """``--timeout nan`` was accepted (its waits never end), ``--seed -1`` gave a traceback."""
    with pytest.raises(SystemExit) as exit_info:
        evaluate.main([*args, '--no-progress'])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2
    assert err.startswith('iprompt-evaluate: error: ') and message in err, err
    assert err.count('\n') == 1, err


def test_a_held_out_cluster_range_has_no_end_and_a_tuning_one_reaches_its_end():
    args = evaluate.parse_arguments(['--clusters', 'tuning:5:1199995'])
    assert (args.cluster_split, args.cluster_count, args.cluster_start) == ('tuning', 5, 1199995)
    args = evaluate.parse_arguments(['--clusters', 'held_out:3:5000000'])
    assert (args.cluster_split, args.cluster_count, args.cluster_start) == ('held_out', 3, 5000000)
    assert evaluate.parse_arguments([]).cluster_split is None


def test_a_written_scene_keeps_a_description_with_a_newline_in_its_comment(tmp_path):
    """The description heads the file as a comment: raw, its newline would start YAML."""
    import dataclasses

    from iprompt_ros.planning.scene import Scene, load_scene

    scene = dataclasses.replace(load_scene('c_iv'), description='x\nfruits: []')
    picks.write_scene(scene, tmp_path / 'c_iv.yaml')
    text = (tmp_path / 'c_iv.yaml').read_text()
    assert text.startswith('# x\\nfruits: [], written by iprompt-evaluate\n'), text
    assert Scene.from_yaml(tmp_path / 'c_iv.yaml').ids == scene.ids


class _Dies:
    """A detector model whose worker process dies on its first frame."""

    needs_frame = False

    def __call__(self, observation):
        os._exit(3)


def _dying_model(seed):
    return _Dies()


def test_a_worker_that_dies_ends_the_run_with_the_reason_not_a_hang():
    """multiprocessing.Pool waited forever for the picks of a worker that died."""
    from iprompt_ros.config.params import PlannerParams
    from iprompt_ros.evaluation.perception import Perception
    from iprompt_ros.planning.scene import load_scene
    from iprompt_ros.sim.params import SimParams

    perception = Perception(SimParams.default().detector, [], PlannerParams.default().tracking,
                            model_factory=_dying_model)
    picks_ = [(load_scene('c_iv'), 'target')] * 4
    with pytest.raises(RuntimeError, match='an evaluation worker died'):
        evaluation.evaluate_in_process(picks_, ('iprompt',), jobs=2, perception=perception)
