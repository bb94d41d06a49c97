"""Reading a finalized bag: its messages in log-time order, merged (`Bag.messages`) or a topic
at a time (`Bag.topic_messages`, the report's bulk read: chunks split by channel in place).

A bag is checked when opened (every file listed, each with its MCAP summary), so a bag cut
short is named as such, with the way to recover it, before any message is read.
"""

from __future__ import annotations

import heapq
import operator
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream
from mcap.summary import Summary

from irb1200_bag import BagError
from irb1200_bag.metadata import METADATA_FILE, read_metadata
from irb1200_bag.writer import MESSAGE_RECORD_OVERHEAD

# What damage in an MCAP file surfaces as, from the mcap package's readers
READ_ERRORS = (McapError, OSError, ValueError, KeyError, IndexError, struct.error, zstandard.ZstdError)


@dataclass
class TopicMessages:
    """One topic's messages in log-time order: their log times (ns) and serialized (CDR) bytes."""

    log_times: list[int]
    data: list[bytes]


_RECORD = struct.Struct("<BQ")  # a record's opcode and length
_MESSAGE = struct.Struct("<HIQ")  # a message record's channel, sequence and log time


class Bag:
    """An existing, finalized bag: its metadata and its messages in log-time order."""

    def __init__(self, path: str | os.PathLike):
        self.info = read_metadata(path)
        self.path = self.info.path
        self._files = [self.path / Path(f.path).name for f in self.info.files]
        self._summaries = [self._check(file) for file in self._files]

    def _check(self, file: Path) -> Summary:
        if not file.is_file():
            raise BagError(f"{file}: missing (listed in {self.path / METADATA_FILE})")
        try:
            with open(file, "rb") as stream:
                summary = SeekingReader(stream).get_summary()
        except READ_ERRORS as err:
            raise BagError(f"{file}: not a finalized MCAP file ({_reason(err)}); "
                           f"try `irb1200 bag recover {self.path}`") from None
        if summary is None or summary.statistics is None:
            raise BagError(f"{file}: MCAP file has no summary; try `irb1200 bag recover {self.path}`")
        return summary

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None
                 ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time, CDR bytes) in log-time order, from start_ns on."""
        topics = None if topics is None else list(topics)
        yield from heapq.merge(*(self._file_messages(f, topics, start_ns) for f in self._files),
                               key=lambda m: m[1])

    def _file_messages(self, file: Path, topics, start_ns) -> Iterator[tuple[str, int, bytes]]:
        try:
            with open(file, "rb") as stream:
                reader = SeekingReader(stream, validate_crcs=True)
                for _, channel, message in reader.iter_messages(topics=topics, starting_at=start_ns):
                    yield channel.topic, message.log_time, message.data
        except READ_ERRORS as err:
            raise BagError(f"{file}: unreadable ({_reason(err)})") from None

    def topic_messages(self, topics: Iterable[str]) -> dict[str, TopicMessages]:
        """Each topic's messages, in the order `messages` yields them, for a reader that takes
        a topic at a time: every chunk read once, its records split by channel, no merge of the
        topics into one stream (which costs more than reading the chunks)."""
        out = {topic: TopicMessages([], []) for topic in topics}
        for file, summary in zip(self._files, self._summaries, strict=True):
            if summary.chunk_indexes:
                self._chunk_messages(file, summary, out)
            else:  # messages outside chunks: in the data section, as they come
                for topic, log_time, data in self._file_messages(file, list(out), None):
                    out[topic].log_times.append(log_time)
                    out[topic].data.append(data)
        for messages in out.values():
            # log-time order, ties in file order: a topic's log times never go back (LogClock) but
            # files, or channels of one topic, may interleave
            times = messages.log_times
            if any(map(operator.gt, times, times[1:])):
                order = sorted(range(len(times)), key=times.__getitem__)  # a stable sort
                messages.log_times = [times[i] for i in order]
                messages.data = [messages.data[i] for i in order]
        return out

    def _chunk_messages(self, file: Path, summary: Summary, out: dict[str, TopicMessages]) -> None:
        wanted = {channel_id: out[c.topic] for channel_id, c in summary.channels.items() if c.topic in out}
        if not wanted:
            return
        try:
            with open(file, "rb") as stream:
                for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                    if index.message_index_offsets and wanted.keys().isdisjoint(index.message_index_offsets):
                        continue  # its message indexes name none of the channels
                    stream.seek(index.chunk_start_offset + _RECORD.size)
                    records, size = get_chunk_data_stream(Chunk.read(ReadDataStream(stream)), validate_crc=True)
                    _split_chunk(records.read(size), wanted)
        except READ_ERRORS as err:
            raise BagError(f"{file}: unreadable ({_reason(err)})") from None


def _split_chunk(data: bytes, wanted: dict[int, TopicMessages]) -> None:
    """Append each message of a chunk's records to its channel's TopicMessages, if wanted."""
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD.unpack_from(data, pos)
        stop = pos + _RECORD.size + length
        if stop > end:
            raise McapError(f"a record of {length} bytes runs past its chunk")
        if opcode == Opcode.MESSAGE:
            if stop < pos + MESSAGE_RECORD_OVERHEAD:
                raise McapError(f"a message record of {length} bytes")
            channel, _, log_time = _MESSAGE.unpack_from(data, pos + _RECORD.size)
            messages = wanted.get(channel)
            if messages is not None:
                messages.log_times.append(log_time)
                messages.data.append(data[pos + MESSAGE_RECORD_OVERHEAD:stop])
        pos = stop


def _reason(err: Exception) -> str:
    return str(err).splitlines()[0] if str(err) else type(err).__name__
