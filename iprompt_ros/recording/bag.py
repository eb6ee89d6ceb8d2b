"""rosbag2 (Jazzy) compatible MCAP bags without ROS.

The one import for writing, reading, recovering.

The parts: the format (:mod:`.format`: constants, QoS profiles, ``metadata.yaml``), the
crash-tolerant writer (:mod:`.writer`), the checked record-by-record read of an MCAP file
(:mod:`.scan`), the readers (:mod:`.reader`) and recovery (:mod:`.recovery`). Callers import the
names from here.
"""

from iprompt_ros.recording.format import (
    DEFAULT_CHUNK_SIZE, MAGIC, METADATA_FILE, BagError, TopicInfo, bag_metadata, dump_yaml,
    normalize_qos_profiles, qos_profile, qos_time, read_metadata, write_metadata)
from iprompt_ros.recording.reader import BagInfo, RawMessage, bag_info, iter_raw_messages
from iprompt_ros.recording.recovery import RecoveryReport, recover
from iprompt_ros.recording.scan import Damage, resolve_bag
from iprompt_ros.recording.writer import BagWriter

__all__ = ['DEFAULT_CHUNK_SIZE', 'MAGIC', 'METADATA_FILE', 'BagError', 'BagInfo', 'BagWriter',
           'Damage', 'RawMessage', 'RecoveryReport', 'TopicInfo', 'bag_info', 'bag_metadata',
           'dump_yaml', 'iter_raw_messages', 'normalize_qos_profiles', 'qos_profile', 'qos_time',
           'read_metadata', 'recover', 'resolve_bag', 'write_metadata']
