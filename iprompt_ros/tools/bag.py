"""``iprompt-bag info BAG`` and ``iprompt-bag recover BAG_OR_FILE``: look into and repair recorded runs.

``info`` reads the MCAP file itself (a bag directory or the ``.mcap``) and prints its topics, types,
message counts and time range, and whether the file is complete. ``recover`` rewrites a file whose
recorder was killed (no footer) into a readable bag holding every message of its complete chunks, keeps
the original as ``<file>.truncated`` and rewrites metadata.yaml. Errors are one line on stderr and exit
status 2.
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from typing import Sequence

from iprompt_ros.recording.bag import BagError, BagInfo, bag_info, recover
from iprompt_ros.tools import run_command


def _stamp(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(timespec='milliseconds')


def describe(info: BagInfo) -> str:
    """Human-readable summary of a bag, one topic per line."""
    state = 'complete' if info.complete else 'TRUNCATED (no footer): run iprompt-bag recover on it'
    lines = [f'Bag:          {info.directory}',
             f'File:         {info.file.name} ({info.size} bytes, {state})',
             f'Written by:   {info.library}',
             f'Duration:     {info.duration_ns / 1e9:.3f} s',
             f'Start:        {_stamp(info.start_ns) if info.message_count else "-"}',
             f'End:          {_stamp(info.end_ns) if info.message_count else "-"}',
             f'Messages:     {info.message_count} in {info.chunks} chunk(s)'
             + (f', {info.bad_chunks} damaged chunk(s) skipped' if info.bad_chunks else '')]
    if info.metadata_message_count is None:
        lines.append('metadata.yaml: missing or unreadable')
    elif info.metadata_message_count != info.message_count:
        lines.append(f'metadata.yaml: states {info.metadata_message_count} message(s), the file holds '
                     f'{info.message_count}')
    lines.append(f'Topics:       {len(info.topics)}')
    width = max((len(t.name) for t in info.topics), default=0)
    for topic in info.topics:
        lines.append(f'  {topic.name:<{width}}  {topic.type}  {topic.message_count}')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='iprompt-bag', description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True)
    info = commands.add_parser('info', help='topics, types, counts and duration of a bag')
    info.add_argument('bag', help='bag directory or .mcap file')
    fix = commands.add_parser('recover', help='make a bag whose recorder was killed readable again')
    fix.add_argument('bag', help='bag directory or .mcap file')
    args = parser.parse_args(argv)

    def work() -> None:
        print(describe(bag_info(args.bag)) if args.command == 'info' else recover(args.bag).summary())
    return run_command('iprompt-bag', args.bag, work, (BagError,))


if __name__ == '__main__':
    sys.exit(main())
