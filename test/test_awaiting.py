"""Waiting inside a coroutine callback: the node keeps serving, the wait ends on time."""

from __future__ import annotations

import time

import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from iprompt_ros.ros.awaiting import until  # noqa: E402


@pytest.fixture
def node(ros_context):
    node = rclpy.create_node('awaiting_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def run(executor, coroutine, timeout: float = 10.0):
    task = executor.create_task(coroutine)
    executor.spin_until_future_complete(task, timeout_sec=timeout)
    assert task.done()
    return task.result()


def test_a_condition_that_holds_is_answered_at_once_without_a_timer(node):
    node, executor = node
    timers = len(list(node.timers))
    assert run(executor, until(node, lambda: True, 0.0)) is True
    assert len(list(node.timers)) == timers


def test_the_node_serves_other_callbacks_while_a_callback_waits(node):
    node, executor = node
    ticks: list[float] = []
    node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
    wrapped: list[str] = []

    def wrap(callback):
        wrapped.append(callback.__name__)
        return callback
    timers = len(list(node.timers))
    began = time.monotonic()
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    # The condition holds once the other timer has ticked 5 times: only if the executor ran it.
    assert run(executor, until(node, lambda: len(ticks) >= 5, 5.0, wrap, steady)) is True
    assert time.monotonic() - began < 2.0 and wrapped == ['poll']
    assert len(list(node.timers)) == timers                 # the polling timer is gone


def test_a_wait_that_times_out_says_false_after_its_timeout(node):
    node, executor = node
    timers = len(list(node.timers))
    began = time.monotonic()
    assert run(executor, until(node, lambda: False, 0.3)) is False
    assert 0.3 <= time.monotonic() - began < 1.5
    assert len(list(node.timers)) == timers
