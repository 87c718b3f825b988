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
Message definition text for MCAP schemas, built the way rosbag2 builds it.

rosbag2 (``rosbag2_cpp::LocalMessageDefinitionSource::get_full_text``, used by the MCAP
storage plugin for the ``ros2msg`` schema encoding) stores, for a topic type:

* the text of the type's own ``.msg`` file, unchanged (comments, constants and all), then
* for every type it depends on, once per whole definition, depth first, the dependencies of
  one file in sorted order: a newline, a line of 80 ``=``, a line ``MSG: pkg/Type`` (the
  name as the ``.msg`` file spells it, without ``/msg/``), and that type's ``.msg`` text,
  itself followed by its own not-yet-seen dependencies.

A field type without a package (``Header``, ``KeyValue``) belongs to the package of the file
it appears in. This module needs no ROS installation beyond the ``share/<pkg>/msg/*.msg``
files (found under the prefixes of ``AMENT_PREFIX_PATH`` and ``sys.prefix``).
"""

from __future__ import annotations

import json
import os
import re
import sys

SEPARATOR = '=' * 80

#: Field types that are not messages (rosbag2's list, plus ``wstring``).
PRIMITIVE_TYPES = frozenset(
    {
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
        'wstring',
    }
)

_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_RE = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


def default_share_dirs() -> list[str]:
    """``<prefix>/share`` for each prefix of ``AMENT_PREFIX_PATH``, then ``sys.prefix``."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    out: list[str] = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if share not in out:
            out.append(share)
    return out


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``("pkg", "msg", "Type")`` for ``pkg/msg/Type`` or ``pkg/Type``; ValueError otherwise."""
    m = _TYPE_RE.match(type_name.strip()) if isinstance(type_name, str) else None
    if not m:
        raise ValueError(f'message type {type_name!r} is not of the form pkg/msg/Type')
    pkg, ns, name = m.group(1), m.group(2) or 'msg', m.group(3)
    return pkg, ns, name


def normalize_type_name(type_name: str) -> str:
    """``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    pkg, ns, name = split_type_name(type_name)
    return f'{pkg}/{ns}/{name}'


def _dirs(share_dirs: list[str] | None) -> tuple[str, ...]:
    return tuple(default_share_dirs() if share_dirs is None else share_dirs)


def find_interface_file(
    type_name: str, ext: str = '.msg', share_dirs: list[str] | None = None
) -> str | None:
    """Path of ``<share>/<pkg>/<ns>/<Type><ext>`` in the first share dir holding it, or None."""
    pkg, ns, name = split_type_name(type_name)
    for share in _dirs(share_dirs):
        path = os.path.join(share, pkg, ns, name + ext)
        if os.path.isfile(path):
            return path
    return None


def _read_msg(type_name: str, share_dirs: tuple[str, ...], root: str) -> str:
    path = find_interface_file(type_name, '.msg', list(share_dirs))
    if path is None:
        pkg, ns, name = split_type_name(type_name)
        where = ', '.join(share_dirs) or '(no share directories)'
        what = f'{type_name}' if type_name == root else f'{type_name} (needed by {root})'
        raise ValueError(
            f'no .msg definition for {what}: {pkg}/{ns}/{name}.msg not found under {where}'
        )
    # newline="" keeps the file's bytes as they are, as rosbag2's ifstream does
    with open(path, encoding='utf-8', newline='') as f:
        return f.read()


def field_base_type(type_token: str) -> str:
    """``float64[]`` -> ``float64``, ``string<=10`` -> ``string``, ``Foo[<=3]`` -> ``Foo``."""
    return re.split(r'[\[<]', type_token, maxsplit=1)[0]


def msg_dependencies(text: str, package: str) -> list[str]:
    """
    Sorted, unique ``pkg/Type`` names of the message types the fields of ``text`` use.

    Each non-comment line is ``TYPE NAME [DEFAULT]`` or ``TYPE NAME=VALUE``; only TYPE
    matters. A type without a package lives in ``package``.
    """
    deps: set[str] = set()
    for line in text.splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith('#'):
            continue
        base = field_base_type(stripped.split()[0])
        if not base or base in PRIMITIVE_TYPES:
            continue
        if '/' in base:
            pkg, _ns, name = split_type_name(base)
            deps.add(f'{pkg}/{name}')
        else:
            deps.add(f'{package}/{base}')
    return sorted(deps)


def _resolve_short(dep: str, share_dirs: tuple[str, ...]) -> str:
    """``pkg/Header`` that does not exist falls back to ``std_msgs/Header`` (ROS 1 habit)."""
    pkg, _ns, name = split_type_name(dep)
    if (
        name == 'Header'
        and pkg != 'std_msgs'
        and find_interface_file(dep, '.msg', list(share_dirs)) is None
    ):
        return 'std_msgs/Header'
    return dep


def message_definition(type_name: str, share_dirs: list[str] | None = None) -> str:
    """
    Return the ``ros2msg`` schema text rosbag2 stores for ``type_name``.

    E.g. for ``sensor_msgs/msg/JointState``.

    ``share_dirs`` are directories holding ``<pkg>/msg/<Type>.msg`` (default: ``<prefix>/share``
    for ``AMENT_PREFIX_PATH`` and ``sys.prefix``). Raises ValueError naming the type when a
    ``.msg`` file cannot be found.
    """
    dirs = _dirs(share_dirs)
    root = normalize_type_name(type_name)
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(
                f'message definition of {root} nests too deeply (a cycle through {name}?)'
            )
        text = _read_msg(name, dirs, root)
        pkg = split_type_name(name)[0]
        out = [text]
        for dep in msg_dependencies(text, pkg):
            dep = _resolve_short(dep, dirs)
            if dep in seen:
                continue
            seen.add(dep)
            out.append(f'\n{SEPARATOR}\nMSG: {dep}\n')
            out.append(append(dep, depth - 1))
        return ''.join(out)

    return append(root, 50)


def type_description_hash(type_name: str, share_dirs: list[str] | None = None) -> str:
    """
    Return the ``RIHS01_...`` type hash rosidl generated for ``type_name``, or "".

    From ``<Type>.json``.
    """
    try:
        path = find_interface_file(type_name, '.json', share_dirs)
        if path is None:
            return ''
        with open(path, encoding='utf-8') as f:
            data = json.load(f)
        full = normalize_type_name(type_name)
        for entry in data.get('type_hashes', []):
            if entry.get('type_name') == full:
                return str(entry.get('hash_string', ''))
    except (OSError, ValueError, AttributeError, TypeError):
        pass
    return ''
