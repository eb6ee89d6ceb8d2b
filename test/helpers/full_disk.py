"""A bag file on a disk that fills up: no tmpfs of a chosen size can be mounted without root."""

from __future__ import annotations

import errno
import os


class FullDisk:
    """A file on a disk with ``room`` bytes left (None: plenty).

    As a full disk does, a write takes what fits, and once nothing fits it fails with ENOSPC, for
    good; ``refused`` counts the writes it failed.
    """

    def __init__(self, file, room: int | None = None) -> None:
        self.file, self.room, self.refused = file, room, 0

    def write(self, data) -> int:
        if self.room is not None:
            if self.room == 0:
                self.refused += 1
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            data = bytes(data[:self.room])
            self.room -= len(data)
        return self.file.write(data)

    def __getattr__(self, name: str):
        return getattr(self.file, name)
