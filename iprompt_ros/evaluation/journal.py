"""An evaluation's picks on disk as they finish, so that an interrupted run resumes.

``picks.jsonl`` holds one JSON line per finished pick: its key (what was picked, how, planned on
what) and its :class:`~iprompt_ros.evaluation.results.PickRow`. A line is written and flushed when
the pick's result comes back, so a run killed at any moment loses at most the picks still running.
``run.json`` holds the run's command line, which ``iprompt-evaluate --resume DIR`` takes again.

Resuming reads the journal, drops a last line cut short by the kill, and runs only the picks
whose keys it does not hold: a pick is never counted twice. The final tables are made from the
journal's rows in the run's order, so a resumed run writes the same results.csv as one that was
never interrupted.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, fields
from pathlib import Path
from typing import Sequence

from iprompt_ros.evaluation.results import PickRow

JOURNAL = 'picks.jsonl'
RUN_FILE = 'run.json'
#: Seconds between two fsyncs of the journal (every line is flushed at once).
SYNC_PERIOD_S = 1.0


class JournalError(Exception):
    """The journal or run.json of a directory cannot be resumed (missing, or another run's)."""


def pick_key(perception: str, swept: Sequence[tuple[str, object]], scene: str, target: str,
             mode: str) -> str:
    """Return the key of one pick in the journal: the same pick of a run has the same key."""
    return json.dumps([perception, [[name, value] for name, value in swept], scene, target, mode])


def read_journal(directory: Path) -> dict[str, PickRow]:
    """Return the picks already in ``directory``'s journal, by key (empty when there is none).

    A last line without its newline (the run was killed while writing it) is dropped and cut from
    the file, so that the picks appended next start on a line of their own.
    """
    path = Path(directory) / JOURNAL
    if not path.exists():
        return {}
    data = path.read_bytes()
    good = data.rfind(b'\n') + 1
    if good < len(data):
        with path.open('r+b') as stream:
            stream.truncate(good)
    names = {f.name for f in fields(PickRow)}
    rows: dict[str, PickRow] = {}
    for number, line in enumerate(data[:good].splitlines(), 1):
        try:
            record = json.loads(line)
            row = PickRow(**{k: v for k, v in record['row'].items() if k in names})
            key = record['key']
        except (ValueError, KeyError, TypeError) as exc:
            raise JournalError(f'{path}:{number}: not a pick of this tool ({exc})') from None
        rows.setdefault(key, row)
    return rows


class Journal:
    """Appends finished picks to ``directory``'s journal (a context manager)."""

    def __init__(self, directory: Path) -> None:
        self.path = Path(directory) / JOURNAL
        self._stream = self.path.open('a', encoding='utf-8')
        self._synced = time.monotonic()

    def write(self, key: str, row: PickRow) -> None:
        self._stream.write(json.dumps({'key': key, 'row': asdict(row)}) + '\n')
        self._stream.flush()
        if time.monotonic() - self._synced > SYNC_PERIOD_S:
            os.fsync(self._stream.fileno())
            self._synced = time.monotonic()

    def close(self) -> None:
        if not self._stream.closed:
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()

    def __enter__(self) -> 'Journal':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_run_file(directory: Path, argv: Sequence[str]) -> None:
    """Keep the command line of a new run beside its journal, for ``--resume``."""
    (Path(directory) / RUN_FILE).write_text(json.dumps({'argv': list(argv)}, indent=1) + '\n')


def read_run_file(directory: Path) -> list[str]:
    """Return the command line (options) of the run in ``directory``."""
    path = Path(directory) / RUN_FILE
    try:
        argv = json.loads(path.read_text())['argv']
    except FileNotFoundError:
        raise JournalError(f'{path} does not exist: --resume takes the output directory of an '
                           '--in-process run') from None
    except (ValueError, KeyError, TypeError) as exc:
        raise JournalError(f'{path}: not a run file of this tool ({exc})') from None
    if not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
        raise JournalError(f'{path}: "argv" is not a list of strings')
    return argv
