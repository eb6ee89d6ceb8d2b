"""A node's ``main()``: start it, serve until shut down, exit with a code.

rclpy's default signal handlers stay: SIGINT and SIGTERM shut the context down, the spin ends
(KeyboardInterrupt or ExternalShutdownException) and ``main`` returns 0, as it does when the signal
comes while the node is still being built. A node that cannot start (a bad ``-p`` value or
parameters file, a configuration the library refuses) prints one line that names the reason, not
a traceback, and returns ``exit_code``.
"""

from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def _shutdown() -> None:
    """Shut rclpy down unless it is already; rclpy's signal handler may do it at the same time.

    ``rclpy.try_shutdown`` checks, then shuts down: a SIGINT between the two (its handler shuts the
    context down too) made it raise RCLError "rcl_shutdown already called", and the node exit 1
    instead of 0 (a clean-clone run, a signal while the node was being built).
    """
    try:
        rclpy.try_shutdown()
    except RuntimeError:        # RCLError: the context was shut down meanwhile
        if rclpy.ok():
            raise


def run_node(name: str, make: Callable[[], Node], refused: tuple[type[BaseException], ...],
             args: list[str] | None = None, exit_code: int = 2,
             spin: Callable[[Node], None] = rclpy.spin) -> int:
    """Build the node with ``make()`` and ``spin`` it; the process's exit code.

    ``refused`` are the errors of ``make`` that mean "cannot start" (``exit_code``); any other
    propagates. ``spin(node)`` serves until shutdown; the node is destroyed and rclpy shut down
    however it ends.
    """
    rclpy.init(args=args)
    try:
        try:
            node = make()
        except refused as exc:
            print(f'{name}: cannot start: {exc}', file=sys.stderr)
            _shutdown()
            return exit_code
        except Exception:
            # rclpy's signal handlers shut the context down under make(): whatever make() called
            # next failed for that reason alone.
            if rclpy.ok():
                raise
            return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        # A signal while the node is still being built (it shows in the graph from its first
        # line on; harvester_sim_node then loads its world): it ends as a running node ends. The
        # outer block also takes a KeyboardInterrupt that lands in the handler above.
        _shutdown()
        return 0
    try:
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy may fail to take a message while the context shuts down under it: only then ignore
        # it.
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        _shutdown()
    return 0
