"""Every node's ``main()`` (:func:`iprompt_ros.ros.node_main.run_node`), as processes.

SIGINT and SIGTERM end each node with exit code 0; a node that cannot start says why in one line
and exits with its code (planner_node's own is tested in test_planner_node.py).
"""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from iprompt_ros.graph import spin_until  # noqa: E402

NODES = {
    'planner_node': [],
    'allocator_node': ['-p', 'arms.count:=2'],
    'harvester_sim_node': [],
}


def argv(name: str, parameters: list[str]) -> list[str]:
    return [sys.executable, '-m', f'iprompt_ros.nodes.{name}',
            *(['--ros-args', *parameters] if parameters else [])]


def test_sigint_and_sigterm_end_every_node_with_exit_code_0(spawn, ros_context):
    started = {(name, sig): spawn(argv(name, parameters))
               for name, parameters in NODES.items() for sig in (signal.SIGINT, signal.SIGTERM)}
    probe = rclpy.create_node('node_main_probe', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    try:
        def up() -> bool:
            # each node name twice: one process per signal
            names = [n for n, _ in probe.get_node_names_and_namespaces()]
            return all(names.count(name) == 2 for name in NODES)
        assert spin_until(executor, up, 60.0), probe.get_node_names_and_namespaces()
    finally:
        executor.shutdown()
        probe.destroy_node()
    for (name, sig), process in started.items():
        assert process.poll() is None, name
        process.send_signal(sig)
    for (name, sig), process in started.items():
        assert process.wait(timeout=20.0) == 0, (name, signal.Signals(sig).name)


@pytest.mark.parametrize('name, parameters, code, reason', [
    ('allocator_node', [], 2, 'arms.count must be 2, got 1'),
    ('harvester_sim_node', ['-p', 'physics.gravity:=abc'], 1, 'physics.gravity'),
])
def test_a_node_that_cannot_start_says_why_in_one_line(ros_env, name, parameters, code, reason):
    run = subprocess.run(argv(name, parameters), env=ros_env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == code, run.stderr
    # pybullet says its build time on import, before the node is made
    lines = [x for x in run.stderr.splitlines() if not x.startswith('pybullet build time:')]
    assert len(lines) == 1 and 'Traceback' not in run.stderr, run.stderr
    assert lines[0].startswith(f'{name}: cannot start: ') and reason in lines[0], run.stderr


SLOW_NODE = '''
import sys, time
import rclpy
from iprompt_ros.ros.node_main import run_node

from std_msgs.msg import String

def make():
    node = rclpy.create_node('slow_to_start')      # in the graph from here on
    for k in range(600):                            # then a minute of building, as a world loads,
        time.sleep(0.1)                             # between calls to rclpy
        node.create_publisher(String, f'topic_{k}', 1)
    return node

sys.exit(run_node('slow_to_start', make, ()))
'''


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_node_is_still_being_built_ends_it_with_0(spawn, ros_context, sig):
    # harvester_sim_node shows in the graph before its world is loaded: a signal then ended it
    # with a KeyboardInterrupt traceback and -2 (seen under load in a full run)
    process = spawn([sys.executable, '-c', SLOW_NODE])
    probe = rclpy.create_node('node_main_probe', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(probe)
    try:
        def up() -> bool:
            return 'slow_to_start' in [n for n, _ in probe.get_node_names_and_namespaces()]
        assert spin_until(executor, up, 60.0)
    finally:
        executor.shutdown()
        probe.destroy_node()
    process.send_signal(sig)
    assert process.wait(timeout=20.0) == 0, signal.Signals(sig).name


def test_a_shutdown_that_races_the_signal_handler_is_no_error(monkeypatch):
    """rclpy.try_shutdown checks, then shuts down: the signal handler can shut down in between.

    It then raised RCLError "rcl_shutdown already called" and the node exited 1 (a clean-clone
    run, SIGINT while the node was being built).
    """
    import rclpy

    from iprompt_ros.ros import node_main

    def raced() -> None:
        raise RuntimeError('failed to shutdown: rcl_shutdown already called on the given context')

    monkeypatch.setattr(rclpy, 'try_shutdown', raced)
    monkeypatch.setattr(rclpy, 'ok', lambda: False)
    node_main._shutdown()                               # shut down meanwhile: nothing to do
    monkeypatch.setattr(rclpy, 'ok', lambda: True)
    with pytest.raises(RuntimeError):                   # still up: a real failure
        node_main._shutdown()
