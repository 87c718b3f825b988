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
Lenient, record-by-record reading of MCAP files, for files a killed writer left behind.

:class:`McapScan` walks the data section from the start and yields the schemas, channels,
messages (also those inside chunks), metadata and attachments of every *complete* record,
stopping at the first record that is cut short or does not parse (a chunk whose
decompression or CRC fails counts as broken). Afterwards it tells how far it got and why
it stopped.
"""

from __future__ import annotations

import io
import os
import struct
from typing import Iterator

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from .metadata import BagError

MAGIC = b'\x89MCAP0\r\n'
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc


def opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f'opcode 0x{opcode:02x}'


def mcap_is_complete(path: str) -> bool:
    """Return True if ``path`` starts with the MCAP magic and ends with a footer and the magic."""
    try:
        with open(path, 'rb') as f:
            if f.read(8) != MAGIC:
                return False
            size = os.fstat(f.fileno()).st_size
            if size < 8 + _FOOTER_LEN + 8:
                return False
            f.seek(size - _FOOTER_LEN - 8)
            tail = f.read(_FOOTER_LEN + 8)
    except OSError:
        return False
    opcode, length = struct.unpack_from('<BQ', tail, 0)
    return opcode == Opcode.FOOTER and length == 20 and tail[-8:] == MAGIC


class McapScan:
    """
    Iterate with :meth:`records`; then read ``good_bytes``, ``stop_reason``, ``complete``.

    ``schemas`` and ``channels`` (by id) hold every schema and channel seen so far: a message's
    channel is known by the time the message is yielded (MCAP writes a channel before its
    messages).
    """

    def __init__(self, path: str):
        self.path = path
        self.file_size = 0
        self.good_bytes = 0
        self.complete = False  # reached the footer
        self.stop_reason: str | None = None
        self.header: Header | None = None
        self.chunks = 0
        self.messages = 0
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    @property
    def dropped_bytes(self) -> int:
        return max(0, self.file_size - self.good_bytes)

    def records(self) -> Iterator[object]:
        try:
            f = open(self.path, 'rb')
        except OSError as exc:
            raise BagError(f'cannot open {self.path}: {exc.strerror}') from None
        with f:
            self.file_size = os.fstat(f.fileno()).st_size
            if f.read(8) != MAGIC:
                raise BagError(f'{self.path} is not an MCAP file (bad magic)')
            pos = 8
            self.good_bytes = pos
            while True:
                if pos >= self.file_size:
                    self.stop_reason = 'end of file before the summary and footer'
                    return
                if self.file_size - pos < 9:
                    self.stop_reason = f'record header cut short at offset {pos}'
                    return
                opcode, length = struct.unpack('<BQ', f.read(9))
                name = opcode_name(opcode)
                if opcode == 0 or pos + 9 + length > self.file_size:
                    if opcode == 0:
                        self.stop_reason = f'invalid record (opcode 0) at offset {pos}'
                    else:
                        self.stop_reason = (
                            f'{name} record at offset {pos} cut short '
                            f'({self.file_size - pos - 9} of {length} bytes)'
                        )
                    return
                body = f.read(length)
                try:
                    items = self._parse(opcode, body)
                except Exception as exc:  # anything that does not parse ends the scan
                    self.stop_reason = (
                        f'{name} record at offset {pos} is corrupt ({type(exc).__name__}: {exc})'
                    )
                    return
                for item in items:
                    if isinstance(item, Schema):
                        self.schemas[item.id] = item
                    elif isinstance(item, Channel):
                        self.channels[item.id] = item
                    yield item
                pos += 9 + length
                self.good_bytes = pos
                if opcode == Opcode.FOOTER:
                    self.complete = True
                    rest = f.read(8)
                    if rest == MAGIC:
                        self.good_bytes = pos + 8
                    return

    def _parse(self, opcode: int, body: bytes) -> list[object]:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.HEADER:
            self.header = Header.read(stream)
            return []
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        if opcode == Opcode.MESSAGE:
            self.messages += 1
            return [Message.read(stream, len(body))]
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            if len(chunk.data) != len(body) - (
                8 + 8 + 8 + 4 + 4 + len(chunk.compression.encode()) + 8
            ):
                raise ValueError('chunk data length does not match the record')
            out = [
                r
                for r in breakup_chunk(chunk, validate_crc=True)
                if isinstance(r, (Schema, Channel, Message))
            ]
            self.chunks += 1
            self.messages += sum(isinstance(r, Message) for r in out)
            return out
        if opcode == Opcode.METADATA:
            return [Metadata.read(stream)]
        if opcode == Opcode.ATTACHMENT:
            return [Attachment.read(stream)]
        if opcode == Opcode.FOOTER:
            return [Footer.read(stream)]
        return []  # indexes, statistics, data end, summary offsets: rebuilt by the writer
