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

"""Read rosbag2 MCAP bags written by :class:`~.writer.BagWriter` (or by rosbag2 itself)."""

from __future__ import annotations

import glob
import heapq
import os
from typing import Any, Iterable, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader

from .metadata import BagError, read_metadata
from .qos import parse_qos_yaml
from .scan import mcap_is_complete, McapScan


def _recover_hint(bag_dir: str) -> str:
    return f"run 'multiagent-ptc bag recover {bag_dir}'"


def bag_files(bag: str) -> tuple[str, list[str]]:
    """(bag directory, MCAP file paths) for a bag directory or a single ``.mcap`` file."""
    bag = os.fspath(bag)
    if os.path.isfile(bag):
        if not bag.endswith('.mcap'):
            raise BagError(f'{bag} is not an .mcap file or a bag directory')
        return os.path.dirname(bag) or '.', [bag]
    if not os.path.isdir(bag):
        raise BagError(f'no bag at {bag} (no such directory)')
    info = read_metadata(bag)
    if info is not None:
        storage = info.get('storage_identifier')
        if storage not in (None, 'mcap'):
            raise BagError(f'{bag} is a {storage} bag; only mcap storage is supported')
        files = [
            os.path.join(bag, os.path.basename(p)) for p in info.get('relative_file_paths') or []
        ]
        missing = [p for p in files if not os.path.isfile(p)]
        if missing:
            raise BagError(
                f'{bag}: metadata.yaml lists missing files: '
                f'{", ".join(map(os.path.basename, missing))}'
            )
        if files:
            return bag, files
    files = sorted(glob.glob(os.path.join(glob.escape(bag), '*.mcap')))
    if not files:
        raise BagError(f'{bag} holds no .mcap file')
    return bag, files


def _summary(path: str, bag_dir: str, stream):
    if not mcap_is_complete(path):
        raise BagError(
            f'{path} is incomplete (no summary: its writer did not close it); '
            f'{_recover_hint(bag_dir)}'
        )
    try:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    except (McapError, ValueError, OSError, EOFError) as exc:
        raise BagError(f'{path}: cannot read the MCAP summary ({exc})') from None
    if summary is None:
        raise BagError(f'{path} has no summary; {_recover_hint(bag_dir)}')
    return reader, header, summary


def _iter_file(
    path: str, bag_dir: str, topics: set[str] | None
) -> Iterator[tuple[int, str, str, bytes]]:
    with open(path, 'rb') as stream:
        reader, _header, summary = _summary(path, bag_dir, stream)
        try:
            for schema, channel, message in reader.iter_messages(
                topics=sorted(topics) if topics is not None else None, log_time_order=True
            ):
                yield message.log_time, channel.topic, schema.name if schema else '', message.data
        except (McapError, ValueError, EOFError) as exc:
            raise BagError(f'{path}: cannot read messages ({exc})') from None


def read_bag(
    bag_dir: str, topics: Iterable[str] | None = None
) -> Iterator[tuple[str, str, int, bytes]]:
    """
    Yield ``(topic, type_name, log_time_ns, data)`` for every message, in log-time order.

    ``bag_dir`` is a bag directory (or one ``.mcap`` file); ``topics`` restricts the topics.
    An MCAP left without a summary by a killed writer raises :class:`BagError` (recover it first).
    """
    directory, files = bag_files(bag_dir)
    wanted = set(topics) if topics is not None else None
    for path in files:  # check every file before yielding anything
        if not mcap_is_complete(path):
            raise BagError(
                f'{path} is incomplete (no summary: its writer did not close it); '
                f'{_recover_hint(directory)}'
            )
    sources = [_iter_file(p, directory, wanted) for p in files]
    stream = sources[0] if len(sources) == 1 else heapq.merge(*sources, key=lambda m: m[0])
    for log_time, topic, type_name, data in stream:
        yield topic, type_name, log_time, data


def _topics(channels, schemas, counts) -> list[dict]:
    """One :func:`_topic_entry` per channel, in channel id order, with its message count."""
    out = []
    for cid, ch in sorted(channels.items()):
        schema = schemas.get(ch.schema_id)
        out.append(
            _topic_entry(
                ch.topic,
                schema.name if schema else '',
                ch.message_encoding,
                dict(ch.metadata),
                counts.get(cid, 0),
            )
        )
    return out


def _topic_entry(
    name: str, type_name: str, encoding: str, metadata: dict[str, str], count: int
) -> dict[str, Any]:
    try:
        qos = parse_qos_yaml(metadata.get('offered_qos_profiles', ''))
    except Exception:  # info must not fail on a profile it cannot read
        qos = []
    return {
        'name': name,
        'type': type_name,
        'count': count,
        'serialization_format': encoding,
        'offered_qos_profiles': qos,
        'type_description_hash': metadata.get('topic_type_hash', ''),
    }


def _file_info(path: str, bag_dir: str) -> dict[str, Any]:
    """Topics and counts of one MCAP: from its summary, or by scanning an incomplete one."""
    if mcap_is_complete(path):
        with open(path, 'rb') as stream:
            _reader, header, summary = _summary(path, bag_dir, stream)
        stats = summary.statistics
        if stats is None:
            raise BagError(f'{path}: the summary has no statistics record')
        counts = dict(stats.channel_message_counts)
        topics = _topics(summary.channels, summary.schemas, counts)
        n = stats.message_count
        return {
            'complete': True,
            'profile': header.profile,
            'library': header.library,
            'topics': topics,
            'message_count': n,
            'start_ns': stats.message_start_time if n else None,
            'end_ns': stats.message_end_time if n else None,
            'chunks': stats.chunk_count,
            'stop_reason': None,
            'unreadable_bytes': 0,
        }
    from mcap.records import Message

    scan = McapScan(path)
    counts: dict[int, int] = {}
    start = end = None
    n = 0
    for rec in scan.records():
        if isinstance(rec, Message):
            n += 1
            counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            start = rec.log_time if start is None else min(start, rec.log_time)
            end = rec.log_time if end is None else max(end, rec.log_time)
    topics = _topics(scan.channels, scan.schemas, counts)
    header = scan.header
    return {
        'complete': scan.complete,
        'profile': header.profile if header else '',
        'library': header.library if header else '',
        'topics': topics,
        'message_count': n,
        'start_ns': start,
        'end_ns': end,
        'chunks': scan.chunks,
        'stop_reason': scan.stop_reason,
        'unreadable_bytes': scan.dropped_bytes,
    }


def bag_info(bag_dir: str) -> dict[str, Any]:
    """
    Return what a bag holds: topics (name, type, count, QoS), message count, start, end, duration.

    Counts come from the MCAP summary; for a file without one (writer killed) they come from
    the complete chunks, and ``complete`` is False. ``metadata`` tells whether metadata.yaml
    exists and ``warnings`` lists disagreements between it and the MCAP files.
    """
    directory, files = bag_files(bag_dir)
    meta = read_metadata(directory) if os.path.isdir(directory) else None
    per_file = [_file_info(p, directory) for p in files]
    topics: dict[str, dict[str, Any]] = {}
    for fi in per_file:
        for t in fi['topics']:
            if t['name'] in topics:
                topics[t['name']]['count'] += t['count']
            else:
                topics[t['name']] = dict(t)
    starts = [fi['start_ns'] for fi in per_file if fi['start_ns'] is not None]
    ends = [fi['end_ns'] for fi in per_file if fi['end_ns'] is not None]
    start, end = (min(starts), max(ends)) if starts else (None, None)
    count = sum(fi['message_count'] for fi in per_file)
    warnings = []
    if meta is not None:
        if meta.get('message_count') != count:
            warnings.append(
                f'metadata.yaml counts {meta.get("message_count")} messages, the MCAP files '
                f'{count}'
            )
        for entry in meta.get('topics_with_message_count') or []:
            tm = entry.get('topic_metadata') or {}
            name = tm.get('name')
            if name in topics and entry.get('message_count') != topics[name]['count']:
                warnings.append(
                    f'{name}: metadata.yaml counts {entry.get("message_count")}, '
                    f'the MCAP files {topics[name]["count"]}'
                )
    return {
        'path': directory,
        'files': [os.path.basename(p) for p in files],
        'size_bytes': sum(os.path.getsize(p) for p in files),
        'storage_identifier': 'mcap',
        'complete': all(fi['complete'] for fi in per_file),
        'metadata': meta is not None,
        'version': meta.get('version') if meta else None,
        'ros_distro': meta.get('ros_distro') if meta else None,
        'profile': per_file[0]['profile'],
        'library': per_file[0]['library'],
        'message_count': count,
        'start_ns': start,
        'end_ns': end,
        'duration_ns': (end - start) if start is not None else 0,
        'topics': sorted(topics.values(), key=lambda t: t['name']),
        'chunks': sum(fi['chunks'] for fi in per_file),
        'unreadable_bytes': sum(fi['unreadable_bytes'] for fi in per_file),
        'stop_reason': next((fi['stop_reason'] for fi in per_file if not fi['complete']), None),
        'warnings': warnings,
    }
