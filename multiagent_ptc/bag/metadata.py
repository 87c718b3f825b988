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
rosbag2 ``metadata.yaml`` (Jazzy, version 9) for a bag of one MCAP file.

Field order and forms follow rosbag2_storage's ``yaml.hpp`` encoder for version 9:
``offered_qos_profiles`` of a topic is a YAML *sequence* of profiles there (only the MCAP
channel metadata keeps the profiles as a YAML string), ``type_description_hash`` is the
RIHS01 hash (or ""), ``compression_format``/``compression_mode`` describe rosbag2's own
file/message compression, which MCAP chunk compression is not (so both are "").
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import secrets
from typing import Any

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
ROSBAG2_RECORD = 'rosbag2'
"""The MCAP metadata record in which rosbag2's MCAP plugin keeps the bag metadata (at close)."""
CUSTOM_DATA_RECORD = 'rosbag2.custom_data'
"""
The MCAP metadata record holding the bag's ``custom_data``, written when the file is opened.

So a bag whose writer was killed before close still carries it (``bag recover`` restores it).
"""


class BagError(Exception):
    """A bag cannot be read, written or repaired; the message says why (one line)."""


@dataclass
class TopicRecord:
    name: str
    type: str  # noqa: A003 (rosbag2's metadata.yaml names the field so)
    serialization_format: str = 'cdr'
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0


def build_metadata(
    file_name: str,
    topics: list[TopicRecord],
    message_count: int,
    start_ns: int | None,
    end_ns: int | None,
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Return the mapping under ``rosbag2_bagfile_information``."""
    if message_count and start_ns is not None and end_ns is not None:
        start, duration = int(start_ns), int(end_ns) - int(start_ns)
    else:
        start, duration = 0, 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': int(message_count),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': [dict(p) for p in t.offered_qos_profiles],
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': int(t.message_count),
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [
            {
                'path': file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': int(message_count),
            }
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


class _Dumper(yaml.SafeDumper):
    """Indents sequences under their key, as yaml-cpp (rosbag2) does."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    return yaml.dump(
        data,
        Dumper=_Dumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=10_000,
    )


def metadata_yaml(info: dict[str, Any]) -> str:
    return dump_yaml({'rosbag2_bagfile_information': info})


def write_metadata(bag_dir: str, info: dict[str, Any], fsync: bool = True) -> str:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, fsync, rename)."""
    path = os.path.join(bag_dir, METADATA_FILE)
    tmp = os.path.join(bag_dir, f'.metadata.{os.getpid()}.{secrets.token_hex(4)}.yaml.tmp')
    fd = os.open(
        tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666
    )  # mode as umask allows, like open()
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(metadata_yaml(info))
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    if fsync:
        fsync_dir(bag_dir)
    return path


def fsync_dir(path: str) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_metadata(bag_dir: str) -> dict[str, Any] | None:
    """
    Return the ``rosbag2_bagfile_information`` mapping of ``bag_dir/metadata.yaml``.

    None if absent.
    """
    path = os.path.join(bag_dir, METADATA_FILE)
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as exc:
        raise BagError(f'{path}: cannot read: {str(exc).splitlines()[0]}') from None
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{path}: no rosbag2_bagfile_information mapping')
    return info
