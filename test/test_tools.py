"""The command lines: iprompt-plan (human and --json) and the demo's main job."""

import json
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from iprompt_ros.cli import plan
from iprompt_ros.config.resources import config_path

ROOT = Path(__file__).resolve().parent.parent


def paper_params(tmp_path):
    """config/planner.yaml with the paper's SIP rules (sip.strategy: paper)."""
    path = tmp_path / 'paper.yaml'
    path.write_text(
        config_path('planner.yaml').read_text().replace('strategy: geometric', 'strategy: paper')
    )
    return path


def test_json_output(capsys, tmp_path):
    assert plan.main([str(config_path('scenes', 'fig7b.yaml')), '--target', 'target', '--json',
                      '--params', str(paper_params(tmp_path))]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {'target', 'pushes', 'via_points', 'via_times', 'times', 'positions',
                         'joint_positions', 'plan_time_s'}
    assert data['target'] == 'target'
    assert [(p['fruit_id'], p['direction']) for p in data['pushes']] == [('n2', [1.0, 0.0, 0.0]),
                                                                         ('n1', [-1.0, 0.0, 0.0])]
    assert all(set(p) >= {'fruit_id', 'direction', 'displacement', 'pushed_position', 'd_theta'}
               for p in data['pushes'])
    assert len(data['times']) == len(data['positions']) == len(data['joint_positions'])
    assert len(data['via_points']) == len(data['via_times']) == 8
    assert 0 < data['plan_time_s'] < 1.0


def test_every_ripe_fruit_without_target(capsys, tmp_path):
    assert (
        plan.main(
            [str(config_path('scenes', 'c_iii.yaml')), '--params', str(paper_params(tmp_path))]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.startswith('target: 0 push(es)') and '\nripe2: 0 push(es)' in out


def test_human_output_names_pushes(capsys, tmp_path):
    assert (
        plan.main(
            [str(config_path('scenes', 'c_vi.yaml')), '--params', str(paper_params(tmp_path))]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert 'push n2 along v2 (+j)' in out and 'n1: dropped' in out


def test_human_output_names_passages(capsys):
    # The default geometric strategy: fig7b's two occluders hang at one level, with a gap beside
    # them.
    assert plan.main([str(config_path('scenes', 'fig7b.yaml')), '--target', 'target']) == 0
    out = capsys.readouterr().out
    assert out.startswith('target: 0 push(es)') and 'n1: passed' in out and 'n2: passed' in out


@pytest.mark.parametrize(
    'argv, message',
    [
        (['missing.yaml'], 'cannot read scene'),
        ([str(config_path('scenes', 'c_iv.yaml')), '--target', 'n1'], "target 'n1' is not ripe"),
        (
            [str(config_path('scenes', 'c_iv.yaml')), '--target', 'zz'],
            "target 'zz' is not in the scene",
        ),
    ],
)
def test_errors_are_one_line_and_exit_2(argv, message, capsys):
    assert plan.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count('\n') == 1 and 'Traceback' not in err


def test_bad_scene_file_from_a_subprocess(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('table_top_z: 0.4\nfruits:\n  - {id: a, ripe: true, position: [0, .nan, 0.3], '
                   'stem_root: [0, 0.25, 0.4]}\n')
    run = subprocess.run(
        [sys.executable, '-m', 'iprompt_ros.cli.plan', str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert (
        'fruit a: position' in run.stderr
        and 'not finite' in run.stderr
        and 'Traceback' not in run.stderr
    )


INSTALL = Path(__file__).resolve().parents[1] / 'install' / 'iprompt_ros'
README = Path(__file__).resolve().parents[1] / 'README.md'


def readme_install_commands() -> list[list[str]]:
    """Return the README's ``install/iprompt_ros/lib/iprompt_ros/<tool> ...`` lines.

    Their comments are cut.
    """
    commands = []
    for line in README.read_text().splitlines():
        if line.startswith('install/iprompt_ros/lib/iprompt_ros/'):
            commands.append(shlex.split(line.split('  #')[0]))
    return commands


@pytest.mark.skipif(not INSTALL.is_dir(), reason='no colcon install (run make setup)')
def test_readme_commands_work_without_sourcing(tmp_path):
    """The README's commands work as a newcomer types them after `make demo`.

    There is no `source install/setup.bash`, no PYTHONPATH, no venv on PATH (the executables died
    with PackageNotFoundError). A command that needs a recorded bag gets a bag written here for its
    ``runs/<timestamp>-<pid>/<bag>``; those needing a whole run answer --help.
    """
    from iprompt_ros.bag import BagWriter

    root = README.parent
    bag = tmp_path / 'bag'
    with BagWriter(bag, flush_period=None, metadata_period=None) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', [])
        writer.write('/chatter', b'\x00\x01\x00\x00\x06\x00\x00\x00hello\x00', 10, 10)
    clean = {'PATH': '/usr/bin:/bin', 'HOME': str(tmp_path), 'LANG': 'C.UTF-8'}
    commands = readme_install_commands()
    assert {Path(c[0]).name for c in commands} >= {'iprompt-plan', 'iprompt-bag', 'iprompt-report',
                                                   'iprompt-replay', 'iprompt-evaluate'}
    for argv in commands:
        tool = Path(argv[0]).name
        needs_run = any('<bag>' in a for a in argv) and argv[1:2] != ['info']
        if argv[1:2] == ['info']:
            argv = [a.replace('runs/<timestamp>-<pid>/<bag>', str(bag)) for a in argv]
        elif needs_run or tool == 'iprompt-evaluate':
            # a whole run, or minutes of evaluation
            argv = [argv[0], '--help']
        run = subprocess.run(
            argv, cwd=root, env=clean, capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 0, f'{" ".join(argv)}: {run.stderr[-2000:]}'
        assert 'Traceback' not in run.stderr and run.stdout, argv
        if tool == 'iprompt-plan':
            assert 'n2: passed' in run.stdout      # fig7b's occluders: a gap beside them
        if argv[1:2] == ['info']:
            assert '/chatter' in run.stdout


def test_hostile_files_are_one_line_and_exit_2(tmp_path, capsys):
    import os
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    deep = tmp_path / 'deep.yaml'
    # a RecursionError inside PyYAML's composer
    deep.write_text('x: ' + '[' * 500 + ']' * 500 + '\n')
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00 not text')
    scene = str(config_path('scenes', 'c_iv.yaml'))
    for argv, words in (
        ([str(fifo)], 'not a regular file'),
        ([str(deep)], 'nested more than'),
        ([str(binary)], 'not UTF-8'),
        ([scene, '--params', str(fifo)], 'not a regular file'),
        ([scene, '--params', str(deep)], 'nested more than'),
        ([scene, '--params', str(binary)], 'not UTF-8'),
    ):
        assert plan.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert words in err and err.count('\n') == 1 and 'Traceback' not in err, (argv, err)


@pytest.mark.parametrize('line, words', [
    ('      n_steps: 100  ', ('promp.n_steps = 100000', 'budget 256 MiB')),
    ('      switch_time: 0.85 ', ('make the planner fail', 'LinAlgError')),
])
def test_plan_refuses_the_parameter_sets_planner_node_refuses(capsys, tmp_path, line, words):
    """n_steps 100000 exited 1 with "unexpected MemoryError", switch_time 1e-300 with LinAlgError.

    iprompt-plan now runs planner_node's checks (behaviour.plan_checks.build_planner with the
    node's plan budget and reference scenes): exit 2 with the node's reason, in one line.
    """
    value = {'      n_steps: 100  ': '      n_steps: 100000  ',
             '      switch_time: 0.85 ': '      switch_time: 1.0e-300 '}[line]
    text = config_path('planner.yaml').read_text()
    assert line in text
    params = tmp_path / 'bad.yaml'
    params.write_text(text.replace(line, value))
    assert plan.main([str(config_path('scenes', 'c_iv.yaml')), '--params', str(params)]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words) and err.count('\n') == 1 and 'unexpected' not in err, err


def test_old_module_paths_still_run_and_warn():
    """``python -m iprompt_ros.tools.plan`` and ``import iprompt_ros.planner`` (before 0.1)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        import iprompt_ros.planner as old
        from iprompt_ros.planning import planner as new
    assert old is new
    assert any('iprompt_ros.planner moved to iprompt_ros.planning.planner' in str(w.message)
               for w in caught)
    run = subprocess.run([sys.executable, '-m', 'iprompt_ros.tools.plan', '--help'],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert run.returncode == 0 and run.stdout.startswith('usage: iprompt-plan'), run.stderr


def test_demo_refuses_a_scene_it_cannot_load_before_starting_a_node(tmp_path):
    import os

    run = subprocess.run([sys.executable, '-m', 'iprompt_ros.cli.demo', '--scenes',
                          'no_such_scene', '--no-record'], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path, env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert run.returncode == 2, run.stderr
    assert run.stderr.startswith("iprompt-demo: unknown scene 'no_such_scene'"), run.stderr
    assert run.stderr.count('\n') == 1 and not (tmp_path / 'log').exists()


def test_a_scene_id_that_would_forge_a_log_line_is_refused_in_one_escaped_line(tmp_path):
    """iprompt-plan exited 0 and printed a line beginning ``[ERROR] fake log line``."""
    forged = tmp_path / 'forged.yaml'
    forged.write_text('table_top_z: 0.4\nfruits:\n  - {id: "t\\n[ERROR] fake log line", '
                      'ripe: true, position: [0, 0.3, 0.3], stem_root: [0, 0.3, 0.4]}\n')
    run = subprocess.run([sys.executable, '-m', 'iprompt_ros.cli.plan', str(forged)],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert run.returncode == 2 and run.stdout == '', (run.stdout, run.stderr)
    assert run.stderr == ("iprompt-plan: scene forged: fruit id 't\\n[ERROR] fake log line' holds "
                          '\\n (U+000A): ids and names take no control or bidi character\n')


def test_a_command_prints_any_error_as_one_escaped_line(capsys):
    """run_command: a message quoting a file (a YAML snippet, a topic) stays one line."""
    from iprompt_ros.cli import run_command
    from iprompt_ros.errors import IPrompError

    def fail(exc):
        def work():
            raise exc
        return work

    for exc, status in ((IPrompError('bad\n[ERROR] fake \u202e'), 2),
                        (FileNotFoundError(2, 'gone', 'a\nb.yaml'), 2),
                        (RuntimeError('x\r\x1b[2Ky'), 1)):
        assert run_command('tool', 'the\nfile', fail(exc), (IPrompError,)) == status
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and '\u202e' not in err and '\x1b' not in err, err
        assert err.startswith('tool: '), err
