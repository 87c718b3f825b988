# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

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
