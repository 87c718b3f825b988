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
Repair a bag whose writer was killed: no MCAP summary, a partial last chunk, no metadata.yaml.

:func:`recover` reads every complete record of the MCAP (chunks whose data decompresses and
passes its CRC, and the schemas, channels and messages in them) and stops at the first broken
record. It writes a fresh complete MCAP with the same schemas, channels, messages (in file order),
metadata records, attachments and ``custom_data`` into a temporary folder beside the bag, keeps the
original files in a sibling folder ``<bag>.orig`` (the MCAP hard-linked, so no copy of its bytes),
and only then moves the new MCAP and its metadata.yaml into the bag, each with one rename. So the
bag folder holds the original or the repaired bag at every moment, never less, and after a
recovery it holds exactly the bag: rosbag2 counts every file in the folder as part of the bag.

A bag whose MCAP is complete but whose metadata.yaml is missing, or does not match the MCAP (an
interruption between the two renames), only gets a new metadata.yaml.
"""

from __future__ import annotations

import glob
import os
import shutil
import tempfile
from typing import Any

from mcap.records import Attachment, Channel, Message, Metadata, Schema
import yaml

from .metadata import (
    BagError,
    build_metadata,
    CUSTOM_DATA_RECORD,
    fsync_dir,
    METADATA_FILE,
    read_metadata,
    ROSBAG2_RECORD,
    TopicRecord,
    write_metadata,
)
from .qos import parse_qos_yaml
from .scan import MAGIC, mcap_is_complete, McapScan
from .writer import BagWriter

ORIG_SUFFIX = '.orig'
"""
The suffix of the sibling folder that keeps the original files of a recovered bag.

Earlier versions of :func:`recover` kept ``<name>.mcap.orig`` inside the bag, which a recovery
moves out.
"""


def _pick_file(bag_dir: str) -> str:
    """
    Return the bag's MCAP file name.

    The one ``<name>.mcap``, or ``<name>.mcap.orig`` left inside by an earlier version of
    :func:`recover`.
    """
    names = {os.path.basename(p) for p in glob.glob(os.path.join(glob.escape(bag_dir), '*.mcap'))}
    names |= {
        os.path.basename(p)[: -len(ORIG_SUFFIX)]
        for p in glob.glob(os.path.join(glob.escape(bag_dir), '*.mcap' + ORIG_SUFFIX))
    }
    if not names:
        raise BagError(f'{bag_dir} holds no .mcap file')
    if len(names) > 1:
        raise BagError(
            f'{bag_dir} holds several MCAP files ({", ".join(sorted(names))}); recover expects one'
        )
    return names.pop()


def _check_magic(source: str) -> None:
    with open(source, 'rb') as f:
        head = f.read(8)
    if head != MAGIC:
        if MAGIC.startswith(head):
            raise BagError(
                f'{source} holds no complete MCAP record ({len(head)} bytes): nothing to recover'
            )
        raise BagError(f'{source} is not an MCAP file (bad magic)')


def _old_custom_data(bag_dir: str) -> dict[str, str] | None:
    """``custom_data`` of the bag's metadata.yaml, if it has a readable one."""
    try:
        info = read_metadata(bag_dir)
    except BagError:
        return None
    custom = (info or {}).get('custom_data')
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else None


def _custom_data(records, fallback: dict[str, str] | None) -> dict[str, str] | None:
    """
    Return the bag's ``custom_data`` from its MCAP metadata records.

    The bag metadata rosbag2 stores at close, else the record the writer stores at open; else
    ``fallback`` (the old metadata.yaml's).
    """
    found = fallback
    for rec in records:
        if rec.name == CUSTOM_DATA_RECORD:
            found = dict(rec.metadata)
        elif rec.name == ROSBAG2_RECORD:
            try:
                info = yaml.safe_load(rec.metadata.get('serialized_metadata', '')) or {}
            except yaml.YAMLError:
                continue
            custom = info.get('custom_data') if isinstance(info, dict) else None
            if isinstance(custom, dict):
                return {str(k): str(v) for k, v in custom.items()}
    return found


def _metadata_from_complete(bag_dir: str, name: str) -> dict[str, Any]:
    """metadata.yaml content for a complete MCAP (only metadata.yaml was missing or stale)."""
    from mcap.reader import make_reader

    from .reader import _file_info

    path = os.path.join(bag_dir, name)
    fi = _file_info(path, bag_dir)
    topics = [
        TopicRecord(
            t['name'],
            t['type'],
            t['serialization_format'],
            t['offered_qos_profiles'],
            t['type_description_hash'],
            t['count'],
        )
        for t in fi['topics']
    ]
    with open(path, 'rb') as f:
        custom = _custom_data(make_reader(f).iter_metadata(), _old_custom_data(bag_dir))
    return build_metadata(name, topics, fi['message_count'], fi['start_ns'], fi['end_ns'], custom)


def _matches(info: dict[str, Any] | None, name: str, message_count: int) -> bool:
    return (
        bool(info)
        and info.get('message_count') == message_count
        and info.get('relative_file_paths') == [name]
    )


def _backup_dir(bag_dir: str) -> str:
    """
    Return a new sibling folder for the original files: ``<bag>.orig``, or ``<bag>.orig-2``, ...

    if taken.
    """
    base = os.path.normpath(bag_dir) + ORIG_SUFFIX
    path, n = base, 1
    while True:
        try:
            os.mkdir(path)
            return path
        except FileExistsError:
            n += 1
            path = f'{base}-{n}'


def _keep(src: str, dst: str) -> None:
    """
    Put ``src`` at ``dst`` without touching ``src``.

    A hard link on the same file system, else a copy.
    """
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def recover(
    bag_dir: str, chunk_size: int = 256 * 1024, compression: str = 'zstd'
) -> dict[str, Any]:
    """
    Make the bag in ``bag_dir`` complete again; returns what was recovered and dropped.

    The result has ``action`` ("none": the bag was complete; "metadata": only metadata.yaml
    was written; "rewritten": the MCAP was rebuilt), ``file``, ``original`` (the folder that keeps
    the original files, or None), ``message_count``, ``topics`` ({name: {type, count}}),
    ``start_ns``, ``end_ns`` and ``dropped`` (``bytes`` of the original that could not be
    read, ``reason``, ``messages_without_channel``, ``channels_without_schema``).
    """
    bag_dir = os.fspath(bag_dir)
    if not os.path.isdir(bag_dir):
        raise BagError(f'no bag at {bag_dir} (no such directory)')
    name = _pick_file(bag_dir)
    path = os.path.join(bag_dir, name)
    legacy = path + ORIG_SUFFIX  # an earlier version's copy of the original, inside the bag
    meta_path = os.path.join(bag_dir, METADATA_FILE)
    result: dict[str, Any] = {
        'bag_dir': bag_dir,
        'file': name,
        'original': None,
        'action': 'none',
        'dropped': {
            'bytes': 0,
            'reason': None,
            'messages_without_channel': 0,
            'channels_without_schema': [],
        },
    }
    source = path if os.path.exists(path) else legacy
    _check_magic(source)  # before anything is written or moved

    if source == path and mcap_is_complete(path):
        if os.path.exists(legacy):  # the bag folder holds exactly the bag
            backup = _backup_dir(bag_dir)
            os.replace(legacy, os.path.join(backup, name))
            result['original'] = backup
        info = _metadata_from_complete(bag_dir, name)
        if _matches(
            read_metadata(bag_dir) if os.path.exists(meta_path) else None,
            name,
            info['message_count'],
        ):
            return _summarize(result, read_metadata(bag_dir))
        write_metadata(bag_dir, info)
        result['action'] = 'metadata'
        return _summarize(result, info)

    custom = _custom_data(_leading_metadata(source), _old_custom_data(bag_dir))
    scan = McapScan(source)
    dropped = result['dropped']
    parent = os.path.dirname(os.path.abspath(bag_dir))
    work = tempfile.mkdtemp(
        prefix=f'.{os.path.basename(os.path.normpath(bag_dir))}.recover-', dir=parent
    )
    try:
        writer = BagWriter(
            work,
            chunk_size=chunk_size,
            compression=compression,
            file_name=name,
            custom_data=custom,
        )
        try:
            _copy(scan, writer, dropped)
        except BaseException:
            writer.discard()
            raise
        writer.close()
        info = writer.metadata()
        dropped['bytes'] = scan.dropped_bytes
        dropped['reason'] = None if scan.complete else scan.stop_reason
        result['source_complete'] = scan.complete
        # keep the originals, then swap each file in with one rename: the folder is never less than
        # a bag
        backup = _backup_dir(bag_dir)
        _keep(source, os.path.join(backup, name))
        if os.path.exists(meta_path):
            shutil.copy2(meta_path, os.path.join(backup, METADATA_FILE))
        fsync_dir(backup)
        os.replace(os.path.join(work, name), path)
        os.replace(os.path.join(work, METADATA_FILE), meta_path)
        if os.path.exists(legacy):
            os.unlink(legacy)
        fsync_dir(bag_dir)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result['original'] = backup
    result['action'] = 'rewritten'
    return _summarize(result, info)


def _leading_metadata(source: str):
    """
    Return the metadata records before the first schema, channel or message.

    Where the writer stores the bag's ``custom_data`` when it opens the file.
    """
    for rec in McapScan(source).records():
        if isinstance(rec, (Schema, Channel, Message)):
            return
        if isinstance(rec, Metadata):
            yield rec


def _copy(scan: McapScan, writer: BagWriter, dropped: dict) -> None:
    """Every readable record of ``scan`` into ``writer``, channels registered on first use."""
    schemas, channels = scan.schemas, scan.channels  # filled as the scan goes
    topic_of: dict[int, str] = {}
    for rec in scan.records():
        if isinstance(rec, Message):
            topic = topic_of.get(rec.channel_id)
            if topic is None:
                topic = _add_channel(writer, channels.get(rec.channel_id), schemas, dropped)
                if topic is None:
                    dropped['messages_without_channel'] += 1
                    continue
                topic_of[rec.channel_id] = topic
            writer.write(topic, rec.data, rec.log_time, rec.publish_time, rec.sequence)
        elif isinstance(rec, Metadata) and rec.name not in (ROSBAG2_RECORD, CUSTOM_DATA_RECORD):
            writer.add_metadata(
                rec.name, dict(rec.metadata)
            )  # the writer stores its own two again
        elif isinstance(rec, Attachment):
            writer.add_attachment(
                rec.name, rec.media_type, rec.data, rec.log_time, rec.create_time
            )
    # channels that never got a message still belong in the bag
    for cid, ch in sorted(channels.items()):
        if cid not in topic_of:
            topic = _add_channel(writer, ch, schemas, dropped)
            if topic is not None:
                topic_of[cid] = topic


def _add_channel(
    writer: BagWriter, ch: Channel | None, schemas: dict[int, Schema], dropped: dict
) -> str | None:
    if ch is None:
        return None
    schema = schemas.get(ch.schema_id)
    if schema is None or not schema.name:
        if ch.topic not in dropped['channels_without_schema']:
            dropped['channels_without_schema'].append(ch.topic)
        return None
    if ch.topic in writer.topics:
        return ch.topic
    qos = None  # no (readable) profiles: the writer's default
    if 'offered_qos_profiles' in ch.metadata:
        try:
            qos = parse_qos_yaml(ch.metadata['offered_qos_profiles'])
        except Exception:
            qos = None
    writer.add_topic(
        ch.topic,
        schema.name,
        qos,
        definition=schema.data.decode('utf-8', errors='replace'),
        definition_encoding=schema.encoding,
        type_hash=ch.metadata.get('topic_type_hash', ''),
        serialization_format=ch.message_encoding,
    )
    return ch.topic


def _summarize(result: dict[str, Any], info: dict[str, Any] | None) -> dict[str, Any]:
    info = info or {}
    topics = {}
    for entry in info.get('topics_with_message_count') or []:
        tm = entry.get('topic_metadata') or {}
        topics[tm.get('name')] = {'type': tm.get('type'), 'count': entry.get('message_count', 0)}
    n = info.get('message_count', 0)
    start = (info.get('starting_time') or {}).get('nanoseconds_since_epoch')
    duration = (info.get('duration') or {}).get('nanoseconds', 0)
    result.update(
        {
            'message_count': n,
            'topics': topics,
            'start_ns': start if n else None,
            'end_ns': (start + duration) if n and start is not None else None,
        }
    )
    return result
