"""Making a bag readable again after its recorder died or its file was damaged: :func:`recover`."""

from __future__ import annotations

import contextlib
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from mcap.records import Channel, Metadata

from iprompt_ros.bag.format import (COMPRESSION, DEFAULT_CHUNK_SIZE, METADATA_FILE, BagError,
                                    bag_metadata, dump_yaml, read_metadata)
from iprompt_ros.bag.reader import bag_info, read_metadata_file
from iprompt_ros.bag.scan import Damage, Tally, open_scan, read_records, resolve_bag
from iprompt_ros.bag.writer import BagWriter


@dataclass
class RecoveryReport:
    """What :func:`recover` did."""

    directory: Path
    file: Path
    backup: Path | None              # the original, kept when the file was rewritten
    was_complete: bool               # the file had its footer
    messages: int
    chunks: int
    bad_chunks: int
    orphans: int
    dropped_bytes: int               # bytes after the last complete record
    topics: dict[str, int]           # message count per topic
    damage: list[Damage] = field(default_factory=list)
    metadata_backup: Path | None = None   # the metadata.yaml replaced, when it said something else

    def summary(self) -> str:
        topics = ', '.join(f'{name} {count}' for name, count in self.topics.items()) or 'no topics'
        if self.backup is None:
            head = f'{self.file}: complete already; metadata.yaml rewritten'
        elif self.was_complete:
            head = (f'{self.file}: rewritten without its damage, {self.messages} message(s) from '
                    f'{self.chunks} intact chunk(s); original kept as {self.backup}')
        else:
            head = (f'{self.file}: recovered {self.messages} message(s) from {self.chunks} '
                    f'complete chunk(s); {self.dropped_bytes} byte(s) of truncated tail dropped; '
                    f'original kept as {self.backup}')
        extra = ''
        if self.damage:
            extra += f'; {len(self.damage)} damaged part(s) skipped'
        if self.orphans:
            extra += f'; {self.orphans} message(s) without channel skipped'
        if self.metadata_backup is not None:
            extra += f'; the metadata.yaml replaced is kept as {self.metadata_backup}'
        lines = [f'{head}{extra}', f'  {topics}'] + [f'  damaged: '
                                                     f'{d.describe()}' for d in self.damage]
        return '\n'.join(lines)


def _backup_name(file: Path, suffix: str) -> Path:
    candidate = file.with_name(f'{file.name}.{suffix}')
    number = 2
    while candidate.exists():
        candidate = file.with_name(f'{file.name}.{suffix}.{number}')
        number += 1
    return candidate


def _replace_metadata(directory: Path, new: Path | None,
                      information: Mapping[str, Any] | None) -> Path | None:
    """Put a new metadata.yaml in place; return the backup of the one it replaces.

    The new one is the file ``new``, or is written from ``information``. The one it replaces is
    kept as ``metadata.yaml.bak`` (numbered) unless it said the same.
    """
    path = directory / METADATA_FILE
    if new is None:
        new = directory / f'.{METADATA_FILE}.new'
        new.write_text(dump_yaml({'rosbag2_bagfile_information': dict(information)}),
                       encoding='utf-8')
    backup = None
    if path.exists() or path.is_symlink():
        same = False
        with contextlib.suppress(OSError, BagError):
            same = path.is_file() and read_metadata(path) == read_metadata(new)
        if not same:
            backup = _backup_name(path, 'bak')
            os.replace(path, backup)
    os.replace(new, path)
    return backup


def recover(path: str | os.PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE) -> RecoveryReport:
    """Make a bag readable again after its recorder died or its file was damaged.

    A recorder that died leaves no footer or summary in the MCAP file; a damaged file has chunks
    failing their CRC, or records that cannot be read.

    Reads the file's records in order, checking each; keeps every message of every intact chunk
    (and unchunked message records) and writes them, with the original schemas, channels and times,
    into a new file of the same name with summary and footer, checks that the new file holds every
    one of them, and only then replaces the original, kept as ``<file>.truncated`` (or
    ``.damaged``). metadata.yaml is rewritten to describe the result exactly; the one it replaces
    is kept as ``metadata.yaml.bak``. A complete intact file is left alone and only metadata.yaml
    is rewritten from it.

    Raises
    ------
    BagError
        Missing path, empty file, not an MCAP file, not a ROS 2 bag (profile, encodings, schemas);
        a file of which no message can be read while metadata.yaml states some (nothing is changed:
        writing the empty result would lose what metadata.yaml still tells).
    """
    directory, file = resolve_bag(path)
    handle, scan = open_scan(file)
    handle.close()
    metadata = read_metadata_file(directory)
    known, custom_data = metadata.topics, metadata.custom_data
    if metadata.files and file.name not in metadata.files:
        raise BagError(f'{directory / METADATA_FILE} describes {", ".join(metadata.files)}, not '
                       f'{file.name}; '
                       f'move {file.name} to a directory of its own first')

    # First pass: what the file holds, and whether it needs rewriting.
    tally = Tally(file, known, scan)
    for record in read_records(file, scan):
        tally.take(record)
    found = {t.name: t.message_count for t in tally.topics}
    rewrite = not scan.complete or bool(scan.damage)
    if tally.span.count == 0 and (metadata.message_count or 0) > 0:
        raise BagError(f'{file}: no message can be read ({len(scan.damage)} damaged part(s)), but '
                       f'{METADATA_FILE} states {metadata.message_count}: nothing was changed')

    metadata_backup = None
    backup = None
    if not rewrite:
        metadata_backup = _replace_metadata(directory, None,
                                            bag_metadata(file.name, tally.topics, tally.span,
                                                         custom_data))
    else:
        workdir = directory / f'.recover-{os.getpid()}-{file.stem}'
        if workdir.exists():
            shutil.rmtree(workdir)
        try:
            _rewrite(file, workdir, known, custom_data, chunk_size, scan.compression)
            written = bag_info(workdir / file.name)
            held = {t.name: t.message_count for t in written.topics}
            if written.damaged or any(held.get(name, 0) < count for name, count in found.items()):
                raise BagError(f'{file}: the rewritten file holds {held}, not the {found} read: '
                               'nothing was replaced')
            backup = _backup_name(file, 'truncated' if not scan.complete else 'damaged')
            os.replace(file, backup)
            os.replace(workdir / file.name, file)
            metadata_backup = _replace_metadata(directory, workdir / METADATA_FILE, None)
        finally:
            shutil.rmtree(workdir, ignore_errors=True)
    return RecoveryReport(directory, file, backup, scan.complete, tally.span.count, scan.chunks,
                          scan.bad_chunks,
                          scan.orphans, scan.size - scan.end if not scan.complete else 0, found,
                          list(scan.damage), metadata_backup)


def _rewrite(file: Path, workdir: Path, known: Mapping[str, Mapping[str, Any]],
             custom_data: Mapping[str, str] | None, chunk_size: int,
             compression: str | None) -> None:
    """Write every intact record of ``file`` into a new bag in ``workdir`` (same file name)."""
    handle, scan = open_scan(file)
    handle.close()
    writer = BagWriter(workdir, file_name=file.name, chunk_size=chunk_size,
                       compression=compression if compression in COMPRESSION else None,
                       flush_period=None, metadata_period=None, custom_data=custom_data)
    tally = Tally(file, known, scan)
    try:
        for record in read_records(file, scan):
            topic = tally.take(record)
            if topic is not None:
                if isinstance(record, Channel):
                    writer.add_topic(topic.info.name, topic.info.type,
                                     topic.info.offered_qos_profiles,
                                     topic.info.type_description_hash,
                                     (topic.encoding, topic.text))
                else:
                    writer.write(topic.info.name, record.data, record.log_time,
                                 record.publish_time,
                                 record.sequence)
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(record.name, record.metadata)
    finally:
        writer.close()
