"""
MCAP bags in the rosbag2 (Jazzy) layout, without rclpy.

* :class:`BagWriter` writes ``bag_dir/metadata.yaml`` (version 9) and ``bag_dir/<name>_0.mcap``.
* :func:`read_bag` yields ``(topic, type_name, log_time_ns, data)`` in log-time order;
  :func:`bag_info` summarizes a bag.
* :func:`recover` repairs a bag whose writer was killed.
* :func:`message_definition` builds the ``ros2msg`` schema text rosbag2 stores for a type;
  :func:`qos_profile_yaml` the ``offered_qos_profiles`` channel metadata string.
"""

from .definitions import message_definition, type_description_hash
from .metadata import BagError
from .qos import DEFAULT_QOS, qos_profile_yaml
from .reader import bag_info, read_bag
from .recover import recover
from .writer import BagWriter

__all__ = [
    'BagWriter',
    'BagError',
    'read_bag',
    'bag_info',
    'recover',
    'message_definition',
    'qos_profile_yaml',
    'type_description_hash',
    'DEFAULT_QOS',
]
