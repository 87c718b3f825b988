"""Repair a bag whose writer was killed: no MCAP summary, a partial last chunk, no metadata.yaml.

:func:`recover` reads every complete record of the MCAP (chunks whose data decompresses and
passes its CRC, and the schemas, channels and messages in them), stops at the first broken
record, renames the original to ``<name>.mcap.orig``, writes a fresh complete MCAP under the
original name with the same schemas, channels and messages (in file order), and writes
metadata.yaml. Running it again after an interruption starts over from the ``.orig`` file.
"""

from __future__ import annotations

import glob
import os
from typing import Any

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from .metadata import BagError, METADATA_FILE, TopicRecord, build_metadata, read_metadata, write_metadata
from .qos import parse_qos_yaml
from .scan import MAGIC, McapScan, mcap_is_complete
from .writer import BagWriter

ORIG_SUFFIX = ".orig"


def _pick_file(bag_dir: str) -> str:
    """The bag's MCAP file name (the one ``<name>.mcap`` or ``<name>.mcap.orig``)."""
    names = {os.path.basename(p) for p in glob.glob(os.path.join(glob.escape(bag_dir), "*.mcap"))}
    names |= {os.path.basename(p)[: -len(ORIG_SUFFIX)]
              for p in glob.glob(os.path.join(glob.escape(bag_dir), "*.mcap" + ORIG_SUFFIX))}
    if not names:
        raise BagError(f"{bag_dir} holds no .mcap file")
    if len(names) > 1:
        raise BagError(f"{bag_dir} holds several MCAP files ({', '.join(sorted(names))}); recover expects one")
    return names.pop()


def _metadata_from_complete(bag_dir: str, name: str) -> dict[str, Any]:
    """metadata.yaml content for a complete MCAP (only metadata.yaml was missing)."""
    from .reader import _file_info

    fi = _file_info(os.path.join(bag_dir, name), bag_dir)
    topics = [TopicRecord(t["name"], t["type"], t["serialization_format"], t["offered_qos_profiles"],
                          t["type_description_hash"], t["count"]) for t in fi["topics"]]
    return build_metadata(name, topics, fi["message_count"], fi["start_ns"], fi["end_ns"])


def recover(bag_dir: str, chunk_size: int = 256 * 1024, compression: str = "zstd") -> dict[str, Any]:
    """Make the bag in ``bag_dir`` complete again; returns what was recovered and dropped.

    The result has ``action`` ("none": the bag was complete; "metadata": only metadata.yaml
    was written; "rewritten": the MCAP was rebuilt), ``file``, ``original`` (where the
    original MCAP was kept, or None), ``message_count``, ``topics`` ({name: {type, count}}),
    ``start_ns``, ``end_ns`` and ``dropped`` (``bytes`` of the original that could not be
    read, ``reason``, ``messages_without_channel``, ``channels_without_schema``).
    """
    bag_dir = os.fspath(bag_dir)
    if not os.path.isdir(bag_dir):
        raise BagError(f"no bag at {bag_dir} (no such directory)")
    name = _pick_file(bag_dir)
    path = os.path.join(bag_dir, name)
    orig = path + ORIG_SUFFIX
    meta_path = os.path.join(bag_dir, METADATA_FILE)
    result: dict[str, Any] = {"bag_dir": bag_dir, "file": name, "original": None, "action": "none",
                              "dropped": {"bytes": 0, "reason": None, "messages_without_channel": 0,
                                          "channels_without_schema": []}}

    if os.path.exists(orig) and mcap_is_complete(path) and os.path.exists(meta_path):
        result["original"] = os.path.basename(orig)  # recovered before: nothing left to do
        return _summarize(result, read_metadata(bag_dir))
    if not os.path.exists(orig) and mcap_is_complete(path):
        if os.path.exists(meta_path):
            info = read_metadata(bag_dir)
        else:
            info = _metadata_from_complete(bag_dir, name)
            write_metadata(bag_dir, info)
            result["action"] = "metadata"
        return _summarize(result, info)

    source = orig if os.path.exists(orig) else path
    with open(source, "rb") as f:
        head = f.read(8)
    if head != MAGIC:
        if MAGIC.startswith(head):
            raise BagError(f"{source} holds no complete MCAP record ({len(head)} bytes): nothing to recover")
        raise BagError(f"{source} is not an MCAP file (bad magic)")

    if not os.path.exists(orig):
        os.replace(path, orig)
    else:  # an earlier recovery was interrupted: its output is incomplete, the .orig is the source
        for stale in (path, meta_path):
            if os.path.exists(stale):
                os.unlink(stale)
    result["original"] = os.path.basename(orig)
    result["action"] = "rewritten"

    scan = McapScan(orig)
    dropped = result["dropped"]
    writer = BagWriter(bag_dir, chunk_size=chunk_size, compression=compression, file_name=name)
    try:
        _copy(scan, writer, dropped)
    except BaseException:
        writer.discard()  # no half-written bag that looks complete; the .orig stays for another try
        raise
    writer.close()
    dropped["bytes"] = scan.dropped_bytes
    dropped["reason"] = None if scan.complete else scan.stop_reason
    result["source_complete"] = scan.complete
    return _summarize(result, writer.metadata())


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
                    dropped["messages_without_channel"] += 1
                    continue
                topic_of[rec.channel_id] = topic
            writer.write(topic, rec.data, rec.log_time, rec.publish_time, rec.sequence)
        elif isinstance(rec, Metadata) and rec.name != "rosbag2":
            writer.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Attachment):
            writer.add_attachment(rec.name, rec.media_type, rec.data, rec.log_time, rec.create_time)
    # channels that never got a message still belong in the bag
    for cid, ch in sorted(channels.items()):
        if cid not in topic_of:
            topic = _add_channel(writer, ch, schemas, dropped)
            if topic is not None:
                topic_of[cid] = topic


def _add_channel(writer: BagWriter, ch: Channel | None, schemas: dict[int, Schema], dropped: dict) -> str | None:
    if ch is None:
        return None
    schema = schemas.get(ch.schema_id)
    if schema is None or not schema.name:
        if ch.topic not in dropped["channels_without_schema"]:
            dropped["channels_without_schema"].append(ch.topic)
        return None
    if ch.topic in writer.topics:
        return ch.topic
    qos = None  # no (readable) profiles: the writer's default
    if "offered_qos_profiles" in ch.metadata:
        try:
            qos = parse_qos_yaml(ch.metadata["offered_qos_profiles"])
        except Exception:
            qos = None
    writer.add_topic(ch.topic, schema.name, qos,
                     definition=schema.data.decode("utf-8", errors="replace"),
                     definition_encoding=schema.encoding, type_hash=ch.metadata.get("topic_type_hash", ""),
                     serialization_format=ch.message_encoding)
    return ch.topic


def _summarize(result: dict[str, Any], info: dict[str, Any] | None) -> dict[str, Any]:
    info = info or {}
    topics = {}
    for entry in info.get("topics_with_message_count") or []:
        tm = entry.get("topic_metadata") or {}
        topics[tm.get("name")] = {"type": tm.get("type"), "count": entry.get("message_count", 0)}
    n = info.get("message_count", 0)
    start = (info.get("starting_time") or {}).get("nanoseconds_since_epoch")
    duration = (info.get("duration") or {}).get("nanoseconds", 0)
    result.update({"message_count": n, "topics": topics, "start_ns": start if n else None,
                   "end_ns": (start + duration) if n and start is not None else None})
    return result
