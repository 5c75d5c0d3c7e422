"""ROS-free rosbag2 (Jazzy, MCAP storage) bag I/O.

Writes and reads the bag directories ``ros2 bag record -s mcap`` produces
(``metadata.yaml`` version 9 + ``<name>_0.mcap`` with profile ``ros2``),
serializes messages to CDR without rclpy, and recovers bags whose recorder
was killed. Nothing here imports rclpy.
"""

from takegaki_control.bag.cdr import CdrSerializer
from takegaki_control.bag.message_definitions import canonical_type_name
from takegaki_control.bag.message_definitions import message_definition
from takegaki_control.bag.message_definitions import type_description_hash
from takegaki_control.bag.metadata import BagMetadata
from takegaki_control.bag.metadata import FileInformation
from takegaki_control.bag.metadata import TopicInformation
from takegaki_control.bag.qos import offered_qos_profiles_string
from takegaki_control.bag.qos import parse_offered_qos_profiles
from takegaki_control.bag.qos import QosProfile
from takegaki_control.bag.rosbag2_reader import bag_files
from takegaki_control.bag.rosbag2_reader import bag_info
from takegaki_control.bag.rosbag2_reader import read_bag
from takegaki_control.bag.rosbag2_reader import recover_bag
from takegaki_control.bag.rosbag2_writer import Rosbag2Writer

__all__ = [
    'BagMetadata',
    'bag_files',
    'bag_info',
    'canonical_type_name',
    'CdrSerializer',
    'FileInformation',
    'message_definition',
    'offered_qos_profiles_string',
    'parse_offered_qos_profiles',
    'QosProfile',
    'read_bag',
    'recover_bag',
    'Rosbag2Writer',
    'TopicInformation',
    'type_description_hash',
]
