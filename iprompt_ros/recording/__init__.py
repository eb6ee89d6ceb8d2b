"""Recording runs: rosbag2-compatible MCAP bags written without rosbag2.

(:mod:`.bag`, built of :mod:`.format`, :mod:`.writer`, :mod:`.scan`, :mod:`.reader` and
:mod:`.recovery`), the message definitions and type hashes they embed (:mod:`.definitions`).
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
