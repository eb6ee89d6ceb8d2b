"""Where in-process picks run: the local pool and Ray give the same results, and lose no pick.

The Ray runs are real: a local Ray of two CPUs started by ``iprompt-evaluate --engine ray`` in a
process of its own, its workers killed with SIGKILL as a machine or the kernel's OOM killer would.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers.optional import require

from iprompt_ros.cli import evaluate
from iprompt_ros.evaluation.journal import JOURNAL, read_journal
from iprompt_ros.evaluation.results import WALL_CLOCK_FIELDS, read_csv

require('ray')

ROOT = Path(__file__).resolve().parents[1]
#: 6 held-out clusters, one per kind, in two modes: 12 picks.
SAMPLE = ['--in-process', '--clusters', 'held_out:6', '--scenes', '', '--modes', 'iprompt,no_push',
          '--no-progress']
RAY_TASK = b'ray::evaluate_pick_task'


def _comparable(path: Path) -> list[tuple]:
    rows = read_csv(path)
    assert rows
    return [tuple((k, v) for k, v in vars(r).items() if k not in WALL_CLOCK_FIELDS) for r in rows]


def _start(args, env=None, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'iprompt_ros.cli.evaluate', *args], cwd=ROOT,
                            env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kwargs)


def _finish(process: subprocess.Popen, timeout: float = 240) -> tuple[str, str]:
    try:
        out, err = process.communicate(timeout=timeout)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    return out, err


@pytest.fixture(scope='module')
def local_run(tmp_path_factory) -> Path:
    """Return the sample run on the local pool of two workers: the reference."""
    output = tmp_path_factory.mktemp('local') / 'run'
    assert evaluate.main([*SAMPLE, '--jobs', '2', '--output', str(output)]) == 0
    return output


def _ray_task_pids() -> list[int]:
    pids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                if (entry / 'cmdline').read_bytes().startswith(RAY_TASK):
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def test_ray_gives_the_local_pools_results(local_run, tmp_path):
    process = _start([*SAMPLE, '--engine', 'ray', '--jobs', '2', '--output', str(tmp_path)])
    out, err = _finish(process)
    assert process.returncode == 0, out + err
    assert _comparable(tmp_path / 'results.csv') == _comparable(local_run / 'results.csv')
    assert 'ray: 12 pick(s) run now; 0 of 12 refused or not run; 0 retried' in out, out


def test_a_worker_killed_mid_run_is_retried_and_every_pick_counted_once(local_run, tmp_path):
    process = _start([*SAMPLE, '--engine', 'ray', '--jobs', '2', '--output', str(tmp_path)])
    killed = None
    try:
        deadline = time.monotonic() + 180
        # a worker killed while it runs a pick: after the first results, so that it has one built
        while killed is None and process.poll() is None and time.monotonic() < deadline:
            journal = tmp_path / JOURNAL
            if journal.exists() and journal.read_bytes().count(b'\n') >= 2:
                for pid in _ray_task_pids():
                    os.kill(pid, signal.SIGKILL)
                    killed = pid
                    break
            time.sleep(0.02)
    finally:
        out, err = _finish(process)
    assert killed is not None, f'no Ray worker running a pick was seen: {out}{err}'
    assert process.returncode == 0, out + err
    rows = read_csv(tmp_path / 'results.csv')
    picks = [(r.scene, r.target, r.mode) for r in rows]
    assert len(picks) == len(set(picks)) == 12
    assert len(read_journal(tmp_path)) == 12
    assert (tmp_path / JOURNAL).read_bytes().count(b'\n') == 12        # none written twice
    retried = int(out.split(' retried after a worker was lost')[0].rsplit(' ', 1)[1])
    assert retried >= 1, out
    assert ', 0 lost for good' in out, out
    assert _comparable(tmp_path / 'results.csv') == _comparable(local_run / 'results.csv')


def test_an_interrupted_run_resumed_gives_the_same_table(local_run, tmp_path):
    process = _start([*SAMPLE, '--jobs', '1', '--output', str(tmp_path)])
    journal = tmp_path / JOURNAL
    try:
        deadline = time.monotonic() + 120
        while process.poll() is None and time.monotonic() < deadline:
            if journal.exists() and journal.read_bytes().count(b'\n') >= 4:
                process.send_signal(signal.SIGTERM)
                break
            time.sleep(0.02)
    finally:
        out, err = _finish(process)
    assert process.returncode == 130, out + err
    done = journal.read_bytes().count(b'\n')
    assert 4 <= done < 12, done
    # a kill while a line was being written leaves half a line: it is dropped, the pick run again
    with journal.open('ab') as stream:
        stream.write(b'{"key": "[\\"truth\\", [], \\"below_1200')
    code = evaluate.main(['--resume', str(tmp_path), '--jobs', '2', '--no-progress'])
    assert code == 0
    assert _comparable(tmp_path / 'results.csv') == _comparable(local_run / 'results.csv')
    assert journal.read_bytes().count(b'\n') == 12
    assert len(read_journal(tmp_path)) == 12
    # a finished run resumed runs nothing and writes the same table again
    assert evaluate.main(['--resume', str(tmp_path), '--no-progress']) == 0
    assert journal.read_bytes().count(b'\n') == 12
    assert _comparable(tmp_path / 'results.csv') == _comparable(local_run / 'results.csv')


@pytest.mark.parametrize('args, message', [
    (['--resume', 'DIR', '--modes', 'iprompt'], 'give only --jobs'),
    (['--resume', 'NOWHERE'], 'run.json does not exist'),
    (['--engine', 'ray'], '--engine ray needs --in-process'),
    (['--in-process', '--address', 'auto'], '--address needs --engine ray'),
])
def test_engine_and_resume_options_are_checked(args, message, tmp_path, capsys):
    args = [str(tmp_path) if a == 'DIR' else str(tmp_path / 'x') if a == 'NOWHERE' else a
            for a in args]
    (tmp_path / 'run.json').write_text('{"argv": ["--in-process"]}')
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(args)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_a_run_joins_a_cluster_started_as_docs_evaluation_md_says(local_run, tmp_path):
    """``ray start --head`` with the settings the docs give, and a run that names its address."""
    import secrets
    import socket

    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    ray = str(Path(sys.executable).with_name('ray'))
    env = {**os.environ, 'RAY_AUTH_MODE': 'token', 'RAY_AUTH_TOKEN': secrets.token_hex(32),
           'RAY_worker_niceness': '0', 'PYTHONPATH': str(ROOT)}
    head = subprocess.run([ray, 'start', '--head', '--node-ip-address=127.0.0.1', f'--port={port}',
                           '--num-cpus=2', '--include-dashboard=false', '--disable-usage-stats'],
                          env=env, capture_output=True, text=True, timeout=120)
    try:
        assert head.returncode == 0, head.stdout + head.stderr
        process = _start([*SAMPLE, '--engine', 'ray', '--address', f'127.0.0.1:{port}',
                          '--output', str(tmp_path)], env=env)
        out, err = _finish(process)
        assert process.returncode == 0, out + err
        assert 'ray: 12 pick(s) run now' in out, out
        assert _comparable(tmp_path / 'results.csv') == _comparable(local_run / 'results.csv')
    finally:
        subprocess.run([ray, 'stop', '--force'], env=env, capture_output=True, timeout=120)


class _DiesOnce:
    """A detector model (the truth's) whose worker dies on the first frame of one pick, once."""

    needs_frame = False

    def __init__(self, marker: str) -> None:
        from iprompt_ros.perception.detector import TruthDetector

        self.marker, self.truth = Path(marker), TruthDetector()

    def __call__(self, observation):
        if not self.marker.exists():
            self.marker.write_text('died')
            os._exit(3)
        return self.truth(observation)


class _DyingOnceFactory:
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __call__(self, seed: int) -> _DiesOnce:
        return _DiesOnce(self.marker)


def test_the_local_pool_sends_a_dead_workers_picks_to_a_new_pool(tmp_path):
    from iprompt_ros.config.params import PlannerParams
    from iprompt_ros.evaluation.engines import PickJob, Setting, run_local
    from iprompt_ros.evaluation.perception import Perception
    from iprompt_ros.planning.scene import load_scene
    from iprompt_ros.sim.params import SimParams

    params = PlannerParams.default()
    perception = Perception(SimParams.default().detector, [], params.tracking,
                            model_factory=_DyingOnceFactory(tmp_path / 'died'))
    jobs = [PickJob(k, 0, load_scene(name), 'target', 'iprompt', 1)
            for k, name in enumerate(['c_iv', 'fig7a', 'fig7b', 'fig7c', 'c_vi', 'c_iv'])]
    results = {}
    stats = run_local(jobs, [Setting(params, perception)], 2,
                      lambda job, result: results.setdefault(job.index, []).append(result))
    assert (tmp_path / 'died').exists()
    assert sorted(results) == list(range(6)) and all(len(r) == 1 for r in results.values())
    assert all(r[0].ran for r in results.values()), results
    assert stats.retries >= 1 and stats.notes and 'a worker died' in stats.notes[0]
