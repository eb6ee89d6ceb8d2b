"""What every command line's parser shares: bounded numbers and one-line refusals.

Every numeric option is read by :func:`finite_float` or :func:`bounded_int` (``type=``), so NaN,
infinity, a negative count or a wait beyond a day is refused by argparse, before any work starts,
in one line and with exit status 2, as every other bad input of these commands.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable, NoReturn

from iprompt_ros.errors import printable

#: Longest wall wait an option may ask for (s): a day. Longer is a typo, and threading's waits
#: overflow past ``threading.TIMEOUT_MAX`` (about 292 years) with an OverflowError.
MAX_WAIT_S = 86400.0


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser, refusing in one line: ``PROG: error: MESSAGE`` on stderr, exit 2.

    argparse prints its usage first, several lines that bury the reason; ``--help`` shows it.
    The message is made printable: it may quote an argument, and a scene id or a YAML error it
    quotes may hold newlines.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {printable(" ".join(message.split()))}\n')


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f'{value:g}'


def _range(low: float | None, high: float | None, low_open: bool) -> str:
    if low is None:
        return f'<= {_number(high)}' if high is not None else ''
    above = f'{">" if low_open else ">="} {_number(low)}'
    if high is None:
        return above
    return (f'{above} and <= {_number(high)}' if low_open
            else f'from {_number(low)} to {_number(high)}')


def _shown(text: str) -> str:
    # a 5000-digit argument is named, not copied
    return repr(text if len(text) <= 40 else f'{text[:40]}...')


def finite_float(low: float | None = None, high: float | None = None, *,
                 low_open: bool = False) -> Callable[[str], float]:
    """Return an argparse ``type=`` reading a finite number in [low, high].

    With ``low_open`` the range is (low, high]; None is no bound on that side.
    NaN and infinity are refused whatever the bounds: ``nan > 0`` is False but ``not nan <= 0`` is
    True, so a check by comparison alone lets one of them through.
    """
    wanted = f'a finite number {_range(low, high, low_open)}'.rstrip()

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{_shown(text)}: give {wanted}') from None
        if not (math.isfinite(value)
                and (low is None or (value > low if low_open else value >= low))
                and (high is None or value <= high)):
            raise argparse.ArgumentTypeError(f'{_shown(text)}: give {wanted}')
        return value

    parse.__name__ = 'finite_float'
    return parse


def bounded_int(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """Return an argparse ``type=`` reading an integer in [low, high]; None is no bound."""
    wanted = f'an integer {_range(low, high, False)}'.rstrip()

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:             # also past int()'s 4300 digits
            raise argparse.ArgumentTypeError(f'{_shown(text)}: give {wanted}') from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f'{_shown(text)}: give {wanted}')
        return value

    parse.__name__ = 'bounded_int'
    return parse
