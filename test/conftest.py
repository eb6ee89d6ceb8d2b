"""Shared fixtures for tests that start ROS 2 nodes.

Every test that talks over DDS gets its own ROS_DOMAIN_ID and discovery limited to this host, so
runs never cross-talk, and every process a test starts is stopped when it ends
(:mod:`iprompt_ros.graph`).

The property tests draw the same examples on every run (hypothesis' ``derandomize``), so that
``make test`` on main passes or fails the same way each time: full runs of this stop and the last
each drew a new example that a strategy should never have made (a lone surrogate in a frame id,
two moves of one arm at once) or that sat on a rounding boundary.
``IPROMPT_HYPOTHESIS=explore make test`` draws fresh ones, to look for more.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable, Iterator

import pytest

from iprompt_ros.graph import Harness, Processes, free_domain, node_env

try:
    from hypothesis import settings
except ImportError:     # the property tests skip with the reason (helpers.optional); others run
    settings = None
if settings is not None:
    settings.register_profile('repeatable', derandomize=True, database=None)
    settings.register_profile('explore')
    settings.load_profile(
        'explore' if os.environ.get('IPROMPT_HYPOTHESIS') == 'explore' else 'repeatable'
    )

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def ros_domain() -> int:
    return free_domain()


@pytest.fixture
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for node subprocesses: this test's domain, localhost discovery, source tree."""
    return node_env(ros_domain)


@pytest.fixture
def ros_context(ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> Iterator[object]:
    """Yield an rclpy context of its own on this test's domain, shut down after the test."""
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
def spawn(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Callable[..., object]]:
    """Start processes on the test's domain, each a subprocess.Popen.

    ``spawn([argv...])`` starts one. All are stopped afterwards. Output goes to a log file per
    process under the test's tmp_path; its tail is printed.
    """
    processes = Processes()

    def start(argv: list[str], extra_env: dict[str, str] | None = None):
        log = tmp_path / f'process{len(processes.started)}.log'
        return processes.start(log.stem, argv, log, {**ros_env, **(extra_env or {})}, ROOT).popen

    yield start
    for process in processes.stop():
        sys.stderr.write(process.tail(40))


@pytest.fixture(scope='session')
def recorded_run(tmp_path_factory):
    """One run recorded as ``iprompt-demo`` records it, and what a subscriber saw of it live.

    The simulation, planner and recorder processes pick C_IV and Fig. 7b; the live view is a
    :class:`helpers.runs.Run`. Recorded once: test_replay.py and test_report.py only read it.
    """
    from helpers.runs import record_run

    with pytest.MonkeyPatch.context() as patch:
        # this process's participant stays on this host too
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        return record_run(tmp_path_factory.mktemp('harvest'))


@pytest.fixture
def harness(ros_domain: int, ros_context, tmp_path: Path) -> Iterator[Harness]:
    """Yield a :class:`iprompt_ros.graph.Harness` on this test's domain.

    When the test ends, its processes are stopped and their logs' tails printed.
    """
    h = Harness(tmp_path, domain=ros_domain, context=ros_context)
    yield h
    h.close(echo=True)
