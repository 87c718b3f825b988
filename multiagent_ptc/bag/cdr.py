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
Find where a CDR-serialized ROS 2 message really ends, from its ``ros2msg`` definition.

rclpy's ``serialize_message`` (rmw_fastrtps) sizes its buffer with Fast-CDR's size
estimate, which counts alignment for empty sequences of 8-byte types; the data then ends in
up to several uninitialised bytes after the last field. rosbags refuses such messages (it
allows at most 3 bytes of padding), rclpy and Fast-CDR do not need them. :class:`CdrTrimmer`
walks a message with the field layout of its definition and cuts those extra bytes,
keeping the data up to the next multiple of 4 (as a DDS payload would be). Values never
change; a message it cannot walk (wstring fields, unexpected layout) is left as it is.
"""

from __future__ import annotations

import re
import struct

from .definitions import normalize_type_name, SEPARATOR, split_type_name

_PRIM_SIZE = {
    'bool': 1,
    'byte': 1,
    'char': 1,
    'int8': 1,
    'uint8': 1,
    'int16': 2,
    'uint16': 2,
    'int32': 4,
    'uint32': 4,
    'float32': 4,
    'int64': 8,
    'uint64': 8,
    'float64': 8,
}
_FIELD_RE = re.compile(
    r'\s*([A-Za-z][A-Za-z0-9_/]*)(<=\d+)?(\[[^\]]*\])?\s+([A-Za-z][A-Za-z0-9_]*)\s*(=)?'
)
_U32 = {True: struct.Struct('<I').unpack_from, False: struct.Struct('>I').unpack_from}


class CdrLayoutError(ValueError):
    pass


def split_definition(text: str, root: str) -> dict[str, str]:
    """``{pkg/msg/Type: .msg text}`` for the sections of a concatenated ros2msg definition."""
    sections: dict[str, list[str]] = {normalize_type_name(root): []}
    current = sections[normalize_type_name(root)]
    lines = text.split('\n')
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.strip() == SEPARATOR and i + 1 < len(lines) and lines[i + 1].startswith('MSG: '):
            name = normalize_type_name(lines[i + 1][5:].strip())
            current = sections.setdefault(name, [])
            i += 2
            continue
        current.append(line)
        i += 1
    return {k: '\n'.join(v) for k, v in sections.items()}


def _fields(text: str, package: str, known: set[str]) -> list[tuple]:
    """(kind, base, count) per field: kind is prim/str/wstr/msg; count None, -1 (sequence) or n."""
    out = []
    for raw in text.split('\n'):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        m = _FIELD_RE.match(line)
        if not m:
            raise CdrLayoutError(f'cannot read field line {raw!r}')
        base, _bound, array, _name, const = m.groups()
        if const:  # a constant, not on the wire
            continue
        if array is None:
            count = None
        else:
            inner = array[1:-1].strip()
            count = -1 if inner == '' or inner.startswith('<=') else int(inner)
        if base in _PRIM_SIZE:
            out.append(('prim', _PRIM_SIZE[base], count))
        elif base == 'string':
            out.append(('str', 0, count))
        elif base == 'wstring':
            out.append(('wstr', 0, count))
        else:
            if '/' in base:
                name = normalize_type_name(base)
            else:
                name = f'{package}/msg/{base}'
                if name not in known and base == 'Header':
                    name = 'std_msgs/msg/Header'
            out.append(('msg', name, count))
    if not out:  # rosidl gives an empty message one uint8 member
        out.append(('prim', 1, None))
    return out


class CdrTrimmer:
    """``trim(data)`` cuts the bytes after the end of a CDR message of type ``root``."""

    def __init__(self, definition: str, root: str):
        sections = split_definition(definition, root)
        known = set(sections)
        self.root = normalize_type_name(root)
        self.layout = {
            name: _fields(text, split_type_name(name)[0], known) for name, text in sections.items()
        }
        self._check(self.root, set())

    def _check(self, name: str, stack: set[str]) -> None:
        if name not in self.layout:
            raise CdrLayoutError(f'definition has no section for {name}')
        if name in stack:
            raise CdrLayoutError(f'recursive type {name}')
        for kind, base, _count in self.layout[name]:
            if kind == 'wstr':
                raise CdrLayoutError('wstring fields are not supported')
            if kind == 'msg':
                self._check(base, stack | {name})

    def end(self, data: bytes) -> int:
        """Offset just after the last field (encapsulation header included)."""
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise CdrLayoutError('not plain CDR (encapsulation 0x0000 or 0x0001)')
        body = memoryview(data)[4:]
        pos = self._walk(body, 0, self.root, _U32[data[1] == 1], len(body))
        return 4 + pos

    def _walk(self, buf, pos: int, name: str, u32, size: int) -> int:
        for kind, base, count in self.layout[name]:
            if kind == 'prim':
                if count is None:
                    pos = ((pos + base - 1) & -base) + base
                else:
                    if count == -1:
                        count, pos = _sequence_length(buf, pos, u32, size)
                    if count:
                        pos = ((pos + base - 1) & -base) + base * count
            elif kind == 'str':
                n = 1 if count is None else count
                if count == -1:
                    n, pos = _sequence_length(buf, pos, u32, size)
                for _ in range(n):
                    pos = (pos + 3) & -4
                    if pos + 4 > size:
                        raise CdrLayoutError('data ends inside a string length')
                    (length,) = u32(buf, pos)
                    pos += 4 + length
                    if pos > size:
                        raise CdrLayoutError('data ends inside a string')
            else:  # msg
                n = 1 if count is None else count
                if count == -1:
                    n, pos = _sequence_length(buf, pos, u32, size)
                for _ in range(n):
                    pos = self._walk(buf, pos, base, u32, size)
            if pos > size:
                raise CdrLayoutError('data ends before the message does')
        return pos

    def trim(self, data: bytes) -> bytes:
        """
        Return ``data`` without the bytes past its end (rounded up to 4).

        Unchanged if it cannot be walked.
        """
        try:
            end = self.end(data)
        except (CdrLayoutError, struct.error, IndexError):
            return data
        keep = (end + 3) & -4
        return data[:keep] if keep < len(data) else data


def _sequence_length(buf, pos: int, u32, size: int) -> tuple[int, int]:
    """Return the uint32 length of a sequence at ``pos`` (4-aligned) and the offset after it."""
    pos = (pos + 3) & -4
    if pos + 4 > size:
        raise CdrLayoutError('data ends inside a sequence length')
    (n,) = u32(buf, pos)
    return n, pos + 4
