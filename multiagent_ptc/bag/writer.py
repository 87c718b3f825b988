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
Write rosbag2 (Jazzy) bags: ``bag_dir/metadata.yaml`` + ``bag_dir/<name>_0.mcap``.

The MCAP file follows rosbag2_storage_mcap: profile ``ros2``, one schema per message type
(encoding ``ros2msg``, data = :func:`~.definitions.message_definition`), one channel per
topic (message encoding ``cdr``, metadata ``offered_qos_profiles`` = YAML string of the
profiles, ``topic_type_hash`` = RIHS01 hash), messages in zstd-compressed chunks with
message indexes, and a summary (repeated schemas and channels, statistics, chunk indexes,
summary offsets). Because messages are chunked and indexed, log times may be slightly out
of order (several subscriptions) and readers still return them in log-time order.

:meth:`BagWriter.flush` closes the chunk in progress and pushes it to the disk, so a writer
killed afterwards leaves a file whose chunks up to that flush are complete;
:func:`~.recover.recover` turns such a file back into a complete bag.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import threading
from typing import Any

from mcap.writer import CompressionType, IndexType, Writer

from .cdr import CdrTrimmer
from .definitions import message_definition, normalize_type_name, type_description_hash
from .metadata import (
    BagError,
    build_metadata,
    CUSTOM_DATA_RECORD,
    dump_yaml,
    fsync_dir,
    METADATA_FILE,
    ROSBAG2_RECORD,
    TopicRecord,
    write_metadata,
)
from .qos import normalize_qos_list, parse_qos_yaml, qos_profile_yaml

try:
    from importlib.metadata import version as _dist_version

    _MCAP_VERSION = _dist_version('mcap')
except Exception:  # pragma: no cover - mcap installed without metadata
    _MCAP_VERSION = 'unknown'


def library_string() -> str:
    from .. import __version__

    return f'multiagent_ptc/{__version__} (mcap-python/{_MCAP_VERSION})'


_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
}


def mcap_file_name(bag_dir: str) -> str:
    """``<basename(bag_dir)>_0.mcap``, as rosbag2 names the first file of a bag."""
    base = os.path.basename(os.path.normpath(os.path.abspath(bag_dir)))
    return f'{base}_0.mcap'


@dataclass
class _Topic:
    channel_id: int
    record: TopicRecord
    trimmer: CdrTrimmer | None = None


class BagWriter:
    """
    A rosbag2 bag with one MCAP file, written message by message.

    ``chunk_size`` is the uncompressed size at which a chunk is closed; ``compression`` is
    ``"zstd"``, ``"lz4"`` or ``"none"``. ``file_name`` overrides the MCAP file name (default
    ``<basename(bag_dir)>_0.mcap``). ``fsync`` makes :meth:`flush` and :meth:`close` fsync.
    ``trim_cdr`` cuts the uninitialised bytes rclpy's ``serialize_message`` can leave after
    the last field of a CDR message (see :mod:`.cdr`; values are unchanged), so that strict
    readers such as rosbags accept every message. The directory may exist but must not hold
    a bag already. Thread-safe.
    """

    def __init__(
        self,
        bag_dir: str,
        chunk_size: int = 256 * 1024,
        compression: str = 'zstd',
        *,
        file_name: str | None = None,
        custom_data: dict[str, str] | None = None,
        share_dirs: list[str] | None = None,
        fsync: bool = True,
        trim_cdr: bool = True,
    ):
        key = 'none' if compression is None else str(compression).lower()
        if key not in _COMPRESSION:
            raise ValueError(f'compression {compression!r} is not one of zstd, lz4, none')
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ValueError(f'chunk_size {chunk_size!r} must be a positive integer')
        self.bag_dir = os.fspath(bag_dir)
        self.file_name = file_name or mcap_file_name(self.bag_dir)
        self.path = os.path.join(self.bag_dir, self.file_name)
        self.custom_data = dict(custom_data or {})
        self._share_dirs = share_dirs
        self._fsync = fsync
        self._trim_cdr = trim_cdr
        self._trimmers: dict[str, CdrTrimmer | None] = {}
        os.makedirs(self.bag_dir, exist_ok=True)
        if os.path.exists(os.path.join(self.bag_dir, METADATA_FILE)):
            raise BagError(f'{self.bag_dir} already holds a bag (metadata.yaml exists)')
        try:
            self._file = open(self.path, 'xb')
        except FileExistsError:
            raise BagError(f'{self.path} exists already; refusing to overwrite it') from None
        self._lock = threading.RLock()
        try:
            self._mcap = Writer(
                self._file,
                chunk_size=chunk_size,
                compression=_COMPRESSION[key],
                index_types=IndexType.ALL,
                repeat_channels=True,
                repeat_schemas=True,
                use_chunking=True,
                use_statistics=True,
                use_summary_offsets=True,
                enable_crcs=True,
            )
            self._mcap.start(profile='ros2', library=library_string())
            if self.custom_data:
                # at the start of the file too: a killed writer's bag keeps it for ``bag recover``
                self._mcap.add_metadata(
                    CUSTOM_DATA_RECORD, {str(k): str(v) for k, v in self.custom_data.items()}
                )
        except BaseException:
            self._file.close()
            os.unlink(self.path)
            raise
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False
        self._file.flush()

    # -- topics ---------------------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: list[dict] | str | None = None,
        *,
        definition: str | None = None,
        definition_encoding: str = 'ros2msg',
        type_hash: str | None = None,
        serialization_format: str = 'cdr',
    ) -> int:
        """
        Register ``name`` (type e.g. ``sensor_msgs/msg/JointState``); returns its channel id.

        ``qos_profiles`` is a list of profile dicts (missing keys default to reliable,
        keep_last 1000, volatile; see :data:`~.qos.DEFAULT_QOS`), an ``offered_qos_profiles``
        YAML string, or None for one default profile. The schema text is built from the
        installed ``.msg`` files unless ``definition`` is given. Adding the same topic again
        with the same type returns the same id.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f'topic name {name!r} must be a non-empty string')
        type_full = normalize_type_name(type_name)
        with self._lock:
            self._check_open()
            if name in self._topics:
                known = self._topics[name]
                if known.record.type != type_full:
                    raise ValueError(
                        f'topic {name} was added as {known.record.type}, not {type_full}'
                    )
                return known.channel_id
            if isinstance(qos_profiles, str):
                profiles = parse_qos_yaml(qos_profiles)
            else:
                profiles = normalize_qos_list(qos_profiles)
            if type_hash is None:
                type_hash = type_description_hash(type_full, self._share_dirs)
            schema_id = self._schemas.get(type_full)
            if schema_id is None:
                text = (
                    message_definition(type_full, self._share_dirs)
                    if definition is None
                    else definition
                )
                schema_id = self._mcap.register_schema(
                    name=type_full, encoding=definition_encoding, data=text.encode('utf-8')
                )
                self._schemas[type_full] = schema_id
                self._trimmers[type_full] = self._make_trimmer(
                    text, type_full, definition_encoding
                )
            trimmer = self._trimmers.get(type_full) if serialization_format == 'cdr' else None
            metadata = {
                'offered_qos_profiles': qos_profile_yaml(profiles),
                'topic_type_hash': type_hash,
            }
            channel_id = self._mcap.register_channel(
                topic=name,
                message_encoding=serialization_format,
                schema_id=schema_id,
                metadata=metadata,
            )
            self._topics[name] = _Topic(
                channel_id,
                TopicRecord(name, type_full, serialization_format, profiles, type_hash, 0),
                trimmer,
            )
            return channel_id

    def _make_trimmer(self, text: str, type_full: str, encoding: str) -> CdrTrimmer | None:
        if not self._trim_cdr or encoding != 'ros2msg':
            return None
        try:
            return CdrTrimmer(text, type_full)
        except ValueError:  # a layout it cannot walk: store messages as they come
            return None

    @property
    def topics(self) -> dict[str, str]:
        """Topic name -> type name."""
        return {n: t.record.type for n, t in self._topics.items()}

    def counts(self) -> dict[str, int]:
        """Topic name -> messages written so far."""
        return {n: t.record.message_count for n, t in self._topics.items()}

    # -- messages -------------------------------------------------------------------------
    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append one serialized (CDR) message; ``log_time_ns`` is the receive time."""
        with self._lock:
            self._check_open()
            entry = self._topics.get(topic)
            if entry is None:
                raise KeyError(f'topic {topic!r} was not added to the bag (add_topic first)')
            log_time = int(log_time_ns)
            if log_time < 0:
                raise ValueError(f'log time {log_time_ns} is negative')
            publish = log_time if publish_time_ns is None else int(publish_time_ns)
            if not isinstance(data, bytes):
                data = bytes(data)
            if entry.trimmer is not None:
                data = entry.trimmer.trim(data)
            self._mcap.add_message(
                channel_id=entry.channel_id,
                log_time=log_time,
                data=data,
                publish_time=publish,
                sequence=int(sequence) & 0xFFFFFFFF,
            )
            entry.record.message_count += 1
            self.message_count += 1
            self.start_ns = log_time if self.start_ns is None else min(self.start_ns, log_time)
            self.end_ns = log_time if self.end_ns is None else max(self.end_ns, log_time)

    def flush(self, fsync: bool | None = None) -> None:
        """
        Close the chunk in progress and push the file to the OS (and the disk, if ``fsync``).

        After it returns, every message written so far is in complete chunks on disk: a
        writer killed later loses only what it wrote after this call.
        """
        with self._lock:
            self._check_open()
            self._finish_chunk()
            self._file.flush()
            if self._fsync if fsync is None else fsync:
                os.fsync(self._file.fileno())

    def _finish_chunk(self) -> None:
        flush = getattr(self._mcap, 'flush', None)
        if flush is not None:  # mcap >= 1.2: closes the chunk in progress and flushes the stream
            flush()
            return
        finalize = getattr(
            self._mcap, '_Writer__finalize_chunk', None
        )  # older mcap: its private hook
        if finalize is None:
            raise BagError('this mcap version offers no way to close a chunk early')
        finalize()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """
        Store an MCAP metadata record (string key/values).

        The writer's own record names are reserved.
        """
        if name in (ROSBAG2_RECORD, CUSTOM_DATA_RECORD):
            raise ValueError(
                f'metadata name {name!r} is reserved for the bag metadata the writer stores'
            )
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def add_attachment(
        self,
        name: str,
        media_type: str,
        data: bytes,
        log_time_ns: int = 0,
        create_time_ns: int = 0,
    ) -> None:
        """Store a file (e.g. the scenario YAML) as an MCAP attachment."""
        with self._lock:
            self._check_open()
            self._mcap.add_attachment(
                create_time=int(create_time_ns),
                log_time=int(log_time_ns),
                name=name,
                media_type=media_type,
                data=bytes(data),
            )

    # -- closing --------------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        """Return the ``rosbag2_bagfile_information`` mapping for what has been written so far."""
        return build_metadata(
            self.file_name,
            [t.record for t in self._topics.values()],
            self.message_count,
            self.start_ns,
            self.end_ns,
            self.custom_data,
        )

    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write ``metadata.yaml`` atomically. Idempotent."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            info = self.metadata()
            try:
                self._finish_chunk()
                # rosbag2's MCAP plugin stores the bag metadata in the file as well
                self._mcap.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': dump_yaml(info)})
                self._mcap.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._file.close()
            write_metadata(self.bag_dir, info, fsync=self._fsync)
            if self._fsync:
                fsync_dir(self.bag_dir)

    def discard(self) -> None:
        """Stop without finishing: close and delete the MCAP file, write no metadata.yaml."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._file.close()
            try:
                os.unlink(self.path)
            except OSError:
                pass

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f'bag {self.bag_dir} is closed')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = 'closed' if self.closed else 'open'
        return (
            f'BagWriter({self.bag_dir!r}, {len(self._topics)} topics, {self.message_count} '
            f'messages, {state})'
        )
