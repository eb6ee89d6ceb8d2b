"""Waiting inside a node's coroutine callback without blocking the node.

A service callback that must wait (for an action server, for fresh detections) awaits
:func:`until`: a timer of the node polls the condition, and the executor serves every other
callback meanwhile. A blocking wait (``wait_for_server``) would hold the executor's thread, and on
a single-threaded executor every other callback of the node with it.
"""

from __future__ import annotations

import time
from typing import Callable

from rclpy.clock import Clock
from rclpy.node import Node
from rclpy.task import Future

#: Seconds between two looks at the condition.
PERIOD = 0.02


async def until(node: Node, condition: Callable[[], bool], timeout: float,
                wrap: Callable[[Callable], Callable] | None = None, clock: Clock | None = None,
                period: float = PERIOD) -> bool:
    """Whether ``condition()`` holds within ``timeout`` wall seconds, polled by ``node``'s timer.

    ``wrap`` wraps the timer's callback (a :class:`~iprompt_ros.ros.callbacks.CallbackGuard`);
    ``clock`` is the timer's (a steady one keeps polling where /clock stops). The condition is
    looked at once more when the time is up; the timer is destroyed however the wait ends.
    """
    if condition():
        return True
    done, deadline = Future(), time.monotonic() + timeout

    def poll() -> None:
        if not done.done() and (condition() or time.monotonic() >= deadline):
            done.set_result(condition())
    timer = node.create_timer(period, wrap(poll) if wrap is not None else poll, clock=clock)
    try:
        return bool(await done)
    finally:
        node.destroy_timer(timer)
