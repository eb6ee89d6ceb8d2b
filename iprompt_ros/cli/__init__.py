"""The command-line tools (console scripts): plan, demo, bag, replay, report, evaluate."""

from __future__ import annotations

import sys
from typing import Callable

from iprompt_ros.errors import printable


def run_command(prog: str, subject: object, work: Callable[[], int | None],
                expected: tuple[type[BaseException], ...] = ()) -> int:
    """Run a command's ``work`` and turn its failures into one line on stderr, never a traceback.

    ``expected`` errors (bad input) and OSError exit 2, naming ``subject`` (the file the command
    was given) where the error does not name one; anything else exits 1; Ctrl-C exits 130. The line
    is made printable: an error may quote what a file holds (an id, a topic, a YAML snippet).
    """
    try:
        return work() or 0
    except expected as exc:
        print(printable(f'{prog}: {exc}'), file=sys.stderr)
        return 2
    except OSError as exc:
        where = getattr(exc, 'filename', None) or subject
        print(printable(f'{prog}: {where}: {exc.strerror or exc}'), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - a command line prints one line, never a traceback
        print(printable(f'{prog}: {subject}: unexpected {type(exc).__name__}: {exc}'),
              file=sys.stderr)
        return 1
