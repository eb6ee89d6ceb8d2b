"""run_recorder_node on a disk that fills up (``python test/helpers/full_disk_recorder.py``).

The recorder's bag file is wrapped in :class:`helpers.full_disk.FullDisk`, as
test/test_recording.py wraps it (the writer's ``open``): it takes ``IPROMPT_DISK_ROOM`` bytes,
part of a write when only part fits, then refuses every write with ENOSPC, for good.
``IPROMPT_MAX_BACKLOG`` (bytes) lowers what the writer holds in memory for the file before it
refuses messages too, so that a fuzz case of seconds reaches that stage as well.
Everything else is the node as ``python -m iprompt_ros.nodes.run_recorder_node`` runs it.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # test/: its helpers package

from helpers.full_disk import FullDisk  # noqa: E402

from iprompt_ros.bag import BagWriter  # noqa: E402
from iprompt_ros.bag import writer as writer_module  # noqa: E402
from iprompt_ros.nodes import run_recorder_node  # noqa: E402


def opener(path, *args, **kwargs):
    file = open(path, *args, **kwargs)
    if not str(path).endswith('.mcap'):
        return file     # metadata.yaml and .reserve: the room left is the bag file's to fill
    return FullDisk(file, int(os.environ['IPROMPT_DISK_ROOM']))


if __name__ == '__main__':
    writer_module.open = opener
    if os.environ.get('IPROMPT_MAX_BACKLOG'):
        BagWriter.__init__.__kwdefaults__['max_backlog'] = int(os.environ['IPROMPT_MAX_BACKLOG'])
    sys.exit(run_recorder_node.main(sys.argv))
