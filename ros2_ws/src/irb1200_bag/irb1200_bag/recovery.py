"""Recovering a bag cut short (recorder killed): metadata.yaml rebuilt from the .mcap files,
and a file without its summary rewritten, through its last whole chunk, as a finalized one.

rosbag2's `ros2 bag reindex` rebuilds the metadata; a hard kill also leaves the .mcap without
the summary every reader seeks, hence the salvage (`irb1200 bag recover`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from irb1200_bag import BagError
from irb1200_bag.metadata import BagInfo, FileInfo, TopicInfo, write_metadata
from irb1200_bag.qos import parse_qos
from irb1200_bag.reader import READ_ERRORS
from irb1200_bag.writer import CHUNK_PERIOD_S, CHUNK_SIZE, McapFile


def _topic_from_channel(channel: Channel, schema: Schema | None) -> TopicInfo:
    return TopicInfo(
        channel.topic,
        schema.name if schema else "",
        parse_qos(channel.metadata.get("offered_qos_profiles", "")),
        channel.metadata.get("topic_type_hash", ""),
    )


def _reindex(file: Path) -> tuple[FileInfo, list[TopicInfo]] | None:
    """The file's contents from its summary; None if it has no valid summary (not finalized)."""
    try:
        with open(file, "rb") as stream:
            summary = SeekingReader(stream, validate_crcs=True).get_summary()
    except READ_ERRORS:
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = []
    for channel_id, channel in summary.channels.items():
        topic = _topic_from_channel(channel, summary.schemas.get(channel.schema_id))
        topic.message_count = stats.channel_message_counts.get(channel_id, 0)
        topics.append(topic)
    return FileInfo(file.name, stats.message_start_time, stats.message_end_time, stats.message_count), topics


def _readable_records(file: Path) -> Iterator:
    """The file's records, through the last whole, CRC-valid chunk; damage ends the stream."""
    with open(file, "rb") as stream:
        records = StreamReader(stream, validate_crcs=True).records
        while True:
            try:
                yield next(records)
            except StopIteration:
                return
            except READ_ERRORS:  # truncated by a kill, or corrupt: the rest is unreadable
                return


def _salvage(file: Path) -> tuple[FileInfo, list[TopicInfo]]:
    """Rewrite the readable part of an unfinished file as a complete MCAP file with a summary."""
    records = _readable_records(file)
    header = next(records, None)
    if not isinstance(header, Header) or header.profile != "ros2":
        raise BagError(f"{file}: not a ros2-profile MCAP file")
    rewritten = file.with_suffix(".mcap.recovering")
    out = McapFile(rewritten, CompressionType.ZSTD, CHUNK_SIZE, CHUNK_PERIOD_S, time.monotonic)
    schemas: dict[int, Schema] = {}
    channels: dict[int, int] = {}  # channel id in the old file -> in the new one
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel) and record.id not in channels:
            schema = schemas.get(record.schema_id)
            topic = _topic_from_channel(record, schema)
            channels[record.id] = out.add_channel(topic, schema.encoding if schema else "",
                                                  schema.data if schema else b"", dict(record.metadata))
        elif isinstance(record, Message) and record.channel_id in channels:
            out.write(channels[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence)
    info, topics = replace(out.info(), path=file.name), list(out.topics.values())
    out.close(BagInfo(file.parent, [info], topics))
    os.replace(rewritten, file)
    return info, topics


def recover(path: str | os.PathLike) -> BagInfo:
    """Rebuild metadata.yaml (and, for an unfinished file, the MCAP summary) of a bag."""
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag directory")
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no .mcap file to recover")
    file_infos: list[FileInfo] = []
    topics: dict[str, TopicInfo] = {}
    for file in files:
        file_info, file_topics = _reindex(file) or _salvage(file)
        file_infos.append(file_info)
        for topic in file_topics:
            if topic.name in topics:
                topics[topic.name].message_count += topic.message_count
            else:
                topics[topic.name] = topic
    result = BagInfo(bag, file_infos, list(topics.values()))
    write_metadata(result)
    return result
