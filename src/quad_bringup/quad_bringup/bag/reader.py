"""Read rosbag2 MCAP bags, complete or cut short by a crash (ROS-free but for decoding).

``read_messages`` and ``bag_info`` read a bag directory (or one ``.mcap`` file) record by record,
so a bag whose recorder was killed still yields every message up to its last complete chunk;
``BagInfo.truncated`` then says so.
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader

from quad_bringup.bag import metadata as md

MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagError(Exception):
    """The path is not a readable bag; the message says why."""


@dataclass
class TopicInfo:
    """One topic of a bag."""

    name: str
    type: str
    message_count: int = 0
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class BagInfo:
    """What a bag holds; ``truncated`` when the MCAP file ends before its footer."""

    path: Path
    mcap_file: Path
    topics: list[TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    truncated: bool
    truncation_detail: str
    size_bytes: int

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message [s]."""
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            'path': str(self.path), 'file': str(self.mcap_file), 'size_bytes': self.size_bytes,
            'message_count': self.message_count, 'start_ns': self.start_ns,
            'end_ns': self.end_ns, 'duration_s': self.duration_s,
            'truncated': self.truncated, 'truncation_detail': self.truncation_detail,
            'topics': [{'name': t.name, 'type': t.type, 'message_count': t.message_count,
                        'type_description_hash': t.type_description_hash,
                        'offered_qos_profiles': t.offered_qos_profiles} for t in self.topics],
        }


def find_mcap_file(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Return (bag directory, MCAP file) for a bag directory or an ``.mcap`` file path."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'bag not found: {path} does not exist')
    if path.is_file():
        mcap_file, bag_dir = path, path.parent
    else:
        bag_dir = path
        try:
            meta = md.read_metadata_file(path)
        except (ValueError, OSError) as exc:
            raise BagError(f'{path} is not a bag: unreadable {md.METADATA_FILE}: {exc}') from exc
        files = [path / f for f in (meta or {}).get('relative_file_paths', [])]
        files = [f for f in files if f.is_file()] or sorted(path.glob('*.mcap'))
        if not files:
            raise BagError(f'{path} is not a bag: it holds no .mcap file')
        mcap_file = files[0]
    with open(mcap_file, 'rb') as stream:
        magic = stream.read(len(MCAP_MAGIC))
    if magic != MCAP_MAGIC:
        raise BagError(f'{mcap_file} is not an MCAP file (it does not start with the MCAP magic)')
    return bag_dir, mcap_file


@dataclass
class RawMessage:
    """One message as stored: topic, type, CDR bytes and times [ns]."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int


class _Scan:
    """Iterate the records of an MCAP file, stopping cleanly where it is cut short."""

    def __init__(self, mcap_file: Path) -> None:
        self.mcap_file = mcap_file
        self.truncated = False
        self.detail = ''
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def messages(self) -> Iterator[RawMessage]:
        with open(self.mcap_file, 'rb') as stream:
            records = StreamReader(stream, validate_crcs=False).records
            footer_seen = False
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except (EndOfFile, struct.error, zlib.error, McapError, ValueError) as exc:
                    if isinstance(exc, InvalidMagic) and footer_seen:
                        break
                    self.truncated = True
                    self.detail = (f'the file ends after {stream.tell()} bytes, before its '
                                   f'summary and footer ({type(exc).__name__}); '
                                   'messages up to the last complete chunk were read')
                    break
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Message):
                    channel = self.channels.get(record.channel_id)
                    if channel is None:
                        continue  # a message before its channel: not valid MCAP, skipped
                    schema = self.schemas.get(channel.schema_id)
                    yield RawMessage(channel.topic, schema.name if schema else '', record.data,
                                     record.log_time, record.publish_time, record.sequence)
                elif isinstance(record, Footer):
                    footer_seen = True


def read_raw(path: str | os.PathLike[str],
             topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
    """Yield the stored messages of a bag in file order, optionally only some topics."""
    _, mcap_file = find_mcap_file(path)
    wanted = set(topics) if topics is not None else None
    for message in _Scan(mcap_file).messages():
        if wanted is None or message.topic in wanted:
            yield message


def read_messages(path: str | os.PathLike[str], topics: Iterable[str] | None = None,
                  ) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, log_time_ns, message)`` with messages decoded by rclpy."""
    from rclpy.serialization import deserialize_message

    from quad_common.ros.msg_types import get_message_class

    classes: dict[str, Any] = {}
    for raw in read_raw(path, topics):
        cls = classes.get(raw.type)
        if cls is None:
            cls = classes[raw.type] = get_message_class(raw.type)
        yield raw.topic, raw.log_time_ns, deserialize_message(raw.data, cls)


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Summarize a bag by reading it through, so counts are true even for a truncated file."""
    bag_dir, mcap_file = find_mcap_file(path)
    scan = _Scan(mcap_file)
    counts: dict[str, int] = {}
    start = end = 0
    total = 0
    for message in scan.messages():
        counts[message.topic] = counts.get(message.topic, 0) + 1
        start = message.log_time_ns if total == 0 else min(start, message.log_time_ns)
        end = max(end, message.log_time_ns)
        total += 1
    topics = []
    for channel in sorted(scan.channels.values(), key=lambda c: c.topic):
        schema = scan.schemas.get(channel.schema_id)
        topics.append(TopicInfo(
            name=channel.topic, type=schema.name if schema else '',
            message_count=counts.get(channel.topic, 0),
            offered_qos_profiles=md.load_qos_profiles(
                channel.metadata.get('offered_qos_profiles', '')),
            type_description_hash=channel.metadata.get('topic_type_hash', '')))
    return BagInfo(path=bag_dir, mcap_file=mcap_file, topics=topics, message_count=total,
                   start_ns=start, end_ns=end, truncated=scan.truncated,
                   truncation_detail=scan.detail, size_bytes=mcap_file.stat().st_size)
