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
QoS profiles as rosbag2 (Jazzy, metadata version 9) writes them.

rosbag2_storage encodes each profile as a map with the policies as lower-case rmw names
(``rmw_qos_*_policy_to_str``: keep_last, reliable, transient_local, automatic, ...) and the
durations as ``{sec, nsec}``; a list of them is a YAML sequence in ``metadata.yaml`` and the
``YAML::Dump`` text of that sequence in the MCAP channel metadata ``offered_qos_profiles``.
"""

from __future__ import annotations

from typing import Any

import yaml

from ..core.stamps import NS_PER_S

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE: sec 9223372036, nsec 854775807

_POLICIES = {
    'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
    'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
    'durability': ['system_default', 'transient_local', 'volatile', 'unknown', 'best_available'],
    'liveliness': [
        'system_default',
        'automatic',
        'manual_by_node',
        'manual_by_topic',
        'unknown',
        'best_available',
    ],
}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
KEYS = (
    'history',
    'depth',
    'reliability',
    'durability',
    'deadline',
    'lifespan',
    'liveliness',
    'liveliness_lease_duration',
    'avoid_ros_namespace_conventions',
)

#: What this project's recorder offers when a topic gives none: reliable, keep_last 1000,
#: volatile, no deadline/lifespan/lease (infinite), automatic liveliness.
DEFAULT_QOS: dict[str, Any] = {
    'history': 'keep_last',
    'depth': 1000,
    'reliability': 'reliable',
    'durability': 'volatile',
    'deadline': INFINITE_NS,
    'lifespan': INFINITE_NS,
    'liveliness': 'automatic',
    'liveliness_lease_duration': INFINITE_NS,
    'avoid_ros_namespace_conventions': False,
}


def _policy(key: str, value: Any) -> str:
    names = _POLICIES[key]
    if hasattr(value, 'name') and not isinstance(value, str):  # an enum (rclpy, rosbags)
        value = value.name
    if isinstance(value, bool):
        raise ValueError(f'QoS {key}: {value!r} is not a policy')
    if isinstance(value, int):
        if 0 <= value < len(names):
            return names[value]
        raise ValueError(f'QoS {key}: {value} is not one of 0..{len(names) - 1}')
    if isinstance(value, str):
        v = value.strip().lower()
        for prefix in (f'rmw_qos_policy_{key}_', 'rmw_qos_policy_'):
            if v.startswith(prefix):
                v = v[len(prefix):]  # fmt: skip
        if v in names:
            return v
    raise ValueError(f'QoS {key}: {value!r} is not one of {", ".join(names)}')


def _duration(key: str, value: Any) -> dict[str, int]:
    if value is None:
        value = INFINITE_NS
    if hasattr(value, 'nanoseconds') and not isinstance(value, (int, dict)):  # rclpy Duration
        value = int(value.nanoseconds)
    if isinstance(value, dict):
        try:
            sec, nsec = int(value['sec']), int(value['nsec'])
        except (KeyError, TypeError, ValueError):
            raise ValueError(f'QoS {key}: {value!r} needs integer sec and nsec') from None
        if sec < 0 or nsec < 0:
            raise ValueError(f'QoS {key}: {value!r} is negative')
        return {'sec': sec, 'nsec': nsec}
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'QoS {key}: {value!r} must be {{sec, nsec}} or integer nanoseconds')
    if value < 0:
        raise ValueError(f'QoS {key}: {value} is negative')
    sec, nsec = divmod(value, NS_PER_S)
    return {'sec': sec, 'nsec': nsec}


def _as_mapping(profile: Any) -> dict[str, Any]:
    if isinstance(profile, dict):
        return profile
    out = {}  # an object with QoS attributes, e.g. rclpy.qos.QoSProfile
    for key in KEYS:
        if hasattr(profile, key):
            out[key] = getattr(profile, key)
    if not out:
        raise ValueError(f'QoS profile {profile!r} is neither a dict nor a QoS profile object')
    return out


def normalize_qos(profile: Any) -> dict[str, Any]:
    """
    Return a complete profile dict in rosbag2's v9 form.

    Missing keys come from :data:`DEFAULT_QOS`.
    """
    given = _as_mapping(profile)
    unknown = sorted(set(given) - set(KEYS))
    if unknown:
        raise ValueError(f'QoS profile has unknown keys: {", ".join(map(str, unknown))}')
    merged = {**DEFAULT_QOS, **given}
    out: dict[str, Any] = {}
    for key in KEYS:
        value = merged[key]
        if key in _POLICIES:
            out[key] = _policy(key, value)
        elif key in _DURATIONS:
            out[key] = _duration(key, value)
        elif key == 'depth':
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'QoS depth: {value!r} must be a non-negative integer')
            out[key] = value
        else:
            out[key] = bool(value)
    return out


def normalize_qos_list(profiles: Any) -> list[dict[str, Any]]:
    if profiles is None:
        return [normalize_qos({})]
    if isinstance(profiles, dict) or not isinstance(profiles, (list, tuple)):
        profiles = [profiles]
    return [normalize_qos(p) for p in profiles]


def qos_profile_yaml(profiles: list[dict]) -> str:
    """
    Return the ``offered_qos_profiles`` string rosbag2 puts in MCAP channel metadata.

    Block-style YAML as ``YAML::Dump`` writes it (two-space indents, no trailing newline)::

        - history: keep_last
          depth: 1000
          reliability: reliable
          ...
          deadline:
            sec: 9223372036
            nsec: 854775807
          ...
          avoid_ros_namespace_conventions: false

    An empty list gives ``[]``.
    """
    items = [normalize_qos(p) for p in profiles]
    if not items:
        return '[]'
    lines: list[str] = []
    for item in items:
        first = True
        for key in KEYS:
            lead = '- ' if first else '  '
            first = False
            value = item[key]
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def parse_qos_yaml(text: str | list | None) -> list[dict[str, Any]]:
    """Profiles from an ``offered_qos_profiles`` value (YAML string, v8 integers, or a list)."""
    if text is None or text == '':
        return []
    data = yaml.safe_load(text) if isinstance(text, str) else text
    if data is None:
        return []
    if not isinstance(data, list):
        raise ValueError('offered_qos_profiles is not a YAML list')
    return [normalize_qos(p) for p in data]
