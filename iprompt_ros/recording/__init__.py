"""Recording runs: rosbag2-compatible MCAP bags written without rosbag2.

(:mod:`.bag`, built of :mod:`.format`, :mod:`.writer`, :mod:`.scan`, :mod:`.reader` and
:mod:`.recovery`), the message definitions and type hashes they embed (:mod:`.definitions`); and a
recorded run read back (no ROS graph): its messages decoded by role (:mod:`.decoding`), re-planned
as a regression test (:mod:`.regression`, ``iprompt-replay --replan``), its picks (:mod:`.picks`,
``iprompt-report``). Those three need rclpy's serialisation and are not imported here: :mod:`.bag`
imports no ROS.
"""

from iprompt_ros.recording.bag import (
    BagError,
    BagInfo,
    BagWriter,
    RecoveryReport,
    TopicInfo,
    bag_info,
    iter_raw_messages,
    qos_profile,
    read_metadata,
    recover,
)
from iprompt_ros.recording.definitions import (
    DefinitionNotFoundError,
    MessageDefinition,
    message_definition,
)

__all__ = [
    'BagError',
    'BagInfo',
    'BagWriter',
    'DefinitionNotFoundError',
    'MessageDefinition',
    'RecoveryReport',
    'TopicInfo',
    'bag_info',
    'iter_raw_messages',
    'message_definition',
    'qos_profile',
    'read_metadata',
    'recover',
]
