"""Shared fixtures for tests that start ROS 2 nodes.

Every test that talks over DDS gets its own ROS_DOMAIN_ID and discovery limited to this host, so runs never
cross-talk, and every process a test starts is stopped when it ends.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _free_domain() -> int:
    # Fast DDS uses UDP ports 7400 + 250 * domain: stay below 232 and pick at random so that two
    # test runs on one machine are unlikely to meet; LOCALHOST discovery keeps other hosts out anyway.
    return random.Random(os.getpid() * 7919 + time.monotonic_ns()).randint(1, 230)


@pytest.fixture
def ros_domain() -> int:
    return _free_domain()


@pytest.fixture
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for node subprocesses: this test's domain, localhost discovery, the source tree."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=os.pathsep.join([str(ROOT), env.get('PYTHONPATH', '')]).rstrip(os.pathsep),
               PYTHONUNBUFFERED='1')
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)   # let the venv python set up its libraries itself
    return env


@pytest.fixture
def ros_context(ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> Iterator[object]:
    """An rclpy context of its own on this test's domain, shut down after the test."""
    import rclpy
    from rclpy.context import Context

    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def spawn(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start processes (``spawn([argv...])``) on the test's domain; all are stopped afterwards.

    Output goes to a log file per process under the test's tmp_path; on failure its tail is printed.
    """
    processes: list[tuple[subprocess.Popen, Path]] = []

    def start(argv: list[str], extra_env: dict[str, str] | None = None) -> subprocess.Popen:
        log = tmp_path / f'process{len(processes)}.log'
        process = subprocess.Popen(argv, env={**ros_env, **(extra_env or {})}, cwd=ROOT,
                                   stdout=log.open('w'), stderr=subprocess.STDOUT, start_new_session=True)
        processes.append((process, log))
        return process

    yield start
    for process, log in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
    deadline = time.monotonic() + 10.0
    for process, log in processes:
        try:
            process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=5)
        sys.stderr.write(f'--- {log.name} ({" ".join(map(str, process.args))}):\n'
                         + ''.join(log.read_text().splitlines(keepends=True)[-40:]))


@pytest.fixture
def harness(ros_domain: int, ros_context, tmp_path: Path):
    """bench/hardening.py's Harness on this test's domain: its processes are stopped, their logs' tails
    printed, when the test ends."""
    sys.path.insert(0, str(ROOT / 'bench'))
    import hardening

    h = hardening.Harness(tmp_path, domain=ros_domain, context=ros_context)
    yield h
    h.close(echo=True)
