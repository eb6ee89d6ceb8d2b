"""Throttling of repeated log lines that counts what it holds back; no ROS.

rclpy's ``throttle_duration_sec`` drops lines without a trace. A storm of hostile inputs should
neither flood the log (each refusal is a formatted line, and a sender can make thousands a second)
nor vanish from it: :class:`Throttle` lets ``burst`` lines through per ``period`` and tells the
next line it admits how many it held back, so the log still adds up.
"""

from __future__ import annotations

import time
from typing import Callable


class Throttle:
    """At most ``burst`` lines per ``period`` seconds of ``clock``.

    Parameters
    ----------
    period : float
        Length of a window (s).
    burst : int
        Lines admitted per window.
    clock : callable, optional
        Seconds, monotonic (default :func:`time.monotonic`).
    """

    def __init__(self, period: float = 1.0, burst: int = 10,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not period > 0 or burst < 1:
            raise ValueError(f'period must be > 0 and burst >= 1, got {period} and {burst}')
        self.period, self.burst, self._clock = float(period), int(burst), clock
        self._window_start = -float('inf')
        self._admitted = 0
        self._held = 0
        self.total = 0          # every line offered, admitted or not
        self.held_total = 0     # every line held back

    def admit(self) -> int | None:
        """Offer a line: None if it is held back (counted), else how many were held before it."""
        self.total += 1
        now = self._clock()
        if now - self._window_start >= self.period:
            self._window_start, self._admitted = now, 0
        if self._admitted >= self.burst:
            self._held += 1
            self.held_total += 1
            return None
        self._admitted += 1
        held, self._held = self._held, 0
        return held

    def suffix(self, held: int) -> str:
        """Return what a line admitted after ``held`` held-back ones appends to say so.

        ('' for none).
        """
        return f' [{held} similar line(s) not logged before this one]' if held else ''
