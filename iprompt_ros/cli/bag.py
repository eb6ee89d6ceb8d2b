"""``iprompt-bag info BAG`` and ``recover BAG_OR_FILE``: look into and repair recorded runs.

``info`` reads the MCAP file itself (a bag directory or the ``.mcap``), checking every chunk's CRC,
and prints its topics, types, message counts and time range, whether the file is complete, what is
damaged and what was lost with it, and what the recorder refused to write (metadata.yaml's
custom_data ``not_recorded``: a topic whose type changed, one it could not subscribe to; also a
warning on stderr). ``recover`` rewrites a file whose recorder was killed (no footer) or whose
chunks are damaged into a readable bag holding every intact message, keeps the original as
``<file>.truncated`` (``.damaged``) and rewrites metadata.yaml, keeping the one it replaces as
``metadata.yaml.bak``. A damaged metadata.yaml is named in a warning and the ``.mcap`` read alone.

Exit status: 0 done (a bag with messages not recorded too: its file is whole, and recover cannot
add them); 1 ``info`` of a damaged or truncated bag (0 with ``--allow-damaged``); 2 bad input (one
line on stderr).
"""

from __future__ import annotations

import sys
from datetime import datetime, timezone
from typing import Sequence

from iprompt_ros.bag import BagError, BagInfo, bag_info, recover
from iprompt_ros.cli import run_command
from iprompt_ros.cli.arguments import ArgumentParser
from iprompt_ros.errors import printable

#: Damaged parts listed one by one by ``info``.
MAX_LISTED = 20


def _stamp(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).isoformat(timespec='milliseconds')


def describe(info: BagInfo) -> str:
    """Human-readable summary of a bag, one topic per line, then each damaged part."""
    if not info.complete:
        state = 'TRUNCATED (no footer): run iprompt-bag recover on it'
    elif info.damaged:
        state = 'complete, DAMAGED: run iprompt-bag recover on it'
    else:
        state = 'complete'
    lines = [f'Bag:          {info.directory}',
             f'File:         {info.file.name} ({info.size} bytes, {state})',
             f'Written by:   {info.library}',
             f'Duration:     {info.duration_ns / 1e9:.3f} s',
             f'Start:        {_stamp(info.start_ns) if info.message_count else "-"}',
             f'End:          {_stamp(info.end_ns) if info.message_count else "-"}',
             f'Messages:     {info.message_count} in {info.chunks} chunk(s)'
             + (f', {info.bad_chunks} damaged chunk(s) skipped' if info.bad_chunks else '')]
    if info.damaged:
        lines.append(f'Damage:       {info.damage_summary()}')
        lines += [f'  {part.describe()}' for part in info.damage[:MAX_LISTED]]
        if len(info.damage) > MAX_LISTED:
            lines.append(f'  ... and {len(info.damage) - MAX_LISTED} more')
    if info.metadata_message_count is None:
        lines.append('metadata.yaml: missing or unreadable')
    elif info.metadata_message_count != info.message_count:
        lines.append(
            f'metadata.yaml: states {info.metadata_message_count} message(s), the file holds '
            f'{info.message_count}'
        )
    lines.append(f'Topics:       {len(info.topics)}')
    width = max((len(t.name) for t in info.topics), default=0)
    for topic in info.topics:
        lines.append(f'  {topic.name:<{width}}  {topic.type}  {topic.message_count}')
    if info.not_recorded:
        # published and refused by the recorder: absent from the file, so no damage, but the run
        # holds more than the bag
        lines.append(f'Not recorded: {len(info.not_recorded)} (topic, type)(s), refused by the '
                     'recorder')
        width = max(len(e.topic) for e in info.not_recorded)
        for entry in info.not_recorded:
            count = '?' if entry.messages is None else entry.messages
            lines.append(f'  {entry.topic:<{width}}  {entry.type or "-"}  {count}  '
                         f'({entry.reason})')
    # topics, types, the library and the reasons are what the file holds: a newline or a bidi
    # override in one would forge or reorder a line
    return '\n'.join(printable(line) for line in lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog='iprompt-bag', description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest='command', required=True)
    info = commands.add_parser('info', help='topics, types, counts, duration and damage of a bag')
    info.add_argument('bag', help='bag directory or .mcap file')
    info.add_argument(
        '--allow-damaged',
        action='store_true',
        help='exit 0 also for a damaged or truncated bag (the damage is printed all the same)',
    )
    fix = commands.add_parser(
        'recover',
        help='make a bag whose recorder was killed, or whose file is damaged, ' 'readable again',
    )
    fix.add_argument('bag', help='bag directory or .mcap file')
    args = parser.parse_args(argv)

    def work() -> int:
        if args.command == 'recover':
            print(recover(args.bag).summary())
            return 0
        found = bag_info(args.bag)
        for warning in found.warnings:
            print(printable(f'iprompt-bag: warning: {warning}'), file=sys.stderr)
        print(describe(found))
        whole = found.complete and not found.damaged
        return 0 if whole or args.allow_damaged else 1
    return run_command('iprompt-bag', args.bag, work, (BagError,))


if __name__ == '__main__':
    sys.exit(main())
