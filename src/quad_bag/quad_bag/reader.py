"""Read rosbag2 MCAP bags, complete, split, or cut short by a crash (ROS-free but for decoding).

A bag is a directory of one or more MCAP files (rosbag2's split naming ``<bag>_<k>.mcap``,
``k`` = 0, 1, ...) with a ``metadata.yaml``. The files are read in the order of their split
index: the ones ``metadata.yaml`` lists (``relative_file_paths``) and any other ``*.mcap`` in the
directory, since ``metadata.yaml`` may be stale or missing after a crash (it is rewritten at
every flush). Nothing is taken from ``metadata.yaml`` but the file names: counts, times and
topics come from the records actually read.

Every file is read record by record. A file whose writer was killed (no summary, no footer,
possibly cut inside a chunk or record) yields every message of its complete chunks and nothing
of the chunk it was cut in; its ``FileInfo.truncated`` and the bag's ``BagInfo.truncated`` then
say so, with the detail. A bag in which nothing at all can be read because its files were cut
before their first chunk raises :class:`BagError` naming the file.

``bag_info`` does not decode chunks it does not need: a chunk whose message index records are
complete and whose channels are known is counted from its index (about ten times faster than
parsing it); the rest are parsed, so the counts equal what ``read_raw`` yields.
"""
from __future__ import annotations

import os
import re
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, MessageIndex, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from quad_bag import metadata as md

MCAP_MAGIC = b'\x89MCAP0\r\n'
#: rosbag2's split file name: ``<bag>_<k>.mcap``.
_SPLIT_INDEX = re.compile(r'_(\d+)\.mcap$')
#: What a file cut short raises inside the mcap library's records.
_CUT_ERRORS = (McapError, struct.error, zlib.error, ValueError, EOFError)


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
class FileInfo:
    """One MCAP file of a bag, as read (times are log times [ns])."""

    path: Path
    message_count: int
    start_ns: int
    end_ns: int
    truncated: bool
    """The file ends before its footer (its writer did not finish it)."""
    detail: str
    """Where and how it ends when truncated; '' otherwise."""
    size_bytes: int
    chunks: int
    """Complete chunks read."""
    topics: list[TopicInfo]
    """Topics of the file's channels, with the file's message counts."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {'path': str(self.path), 'message_count': self.message_count,
                'start_ns': self.start_ns, 'end_ns': self.end_ns, 'truncated': self.truncated,
                'detail': self.detail, 'size_bytes': self.size_bytes, 'chunks': self.chunks}


@dataclass
class BagInfo:
    """What a bag holds; ``truncated`` when a file ends before its footer (or is missing)."""

    path: Path
    mcap_file: Path
    """The first file."""
    topics: list[TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    truncated: bool
    truncation_detail: str
    size_bytes: int
    """All files together [bytes]."""
    files: list[FileInfo] = field(default_factory=list)
    """Every file, in reading order."""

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
            'files': [f.to_dict() for f in self.files],
            'topics': [{'name': t.name, 'type': t.type, 'message_count': t.message_count,
                        'type_description_hash': t.type_description_hash,
                        'offered_qos_profiles': t.offered_qos_profiles} for t in self.topics],
        }


@dataclass
class ReadStatus:
    """Filled in while a bag is read (pass one to ``read_raw`` or ``read_messages``): the files
    read so far and what was wrong with them."""

    files: list[Path] = field(default_factory=list)
    truncated: bool = False
    notes: list[str] = field(default_factory=list)
    """One line per truncated or missing file."""

    @property
    def detail(self) -> str:
        """The notes as one line."""
        return '; '.join(self.notes)


def split_index(path: Path) -> int | None:
    """``k`` of a rosbag2 split file name ``<bag>_<k>.mcap``, None for another name."""
    match = _SPLIT_INDEX.search(path.name)
    return int(match.group(1)) if match else None


def _order(path: Path) -> tuple[int, int, str]:
    index = split_index(path)
    return (0, index, path.name) if index is not None else (1, 0, path.name)


def _locate(path: str | os.PathLike[str]) -> tuple[Path, list[Path], list[Path], list[str]]:
    """(bag directory, MCAP files in reading order, files metadata.yaml lists but which are
    missing, notes)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'bag not found: {path} does not exist')
    if path.is_file():
        return path.parent, [path], [], []
    notes = []
    try:
        meta = md.read_metadata_file(path) or {}
    except (ValueError, OSError) as exc:
        notes.append(f'unreadable {md.METADATA_FILE} ignored: {exc}')
        meta = {}
    listed = [path / str(f) for f in meta.get('relative_file_paths', None) or []]
    files = {f.name: f for f in listed if f.is_file()}
    files.update({f.name: f for f in path.glob('*.mcap') if f.is_file()})
    missing = [f for f in listed if not f.is_file()]
    notes += [f'{f.name} is listed in {md.METADATA_FILE} but missing' for f in missing]
    if not files:
        raise BagError(f'{path} is not a bag: it holds no .mcap file'
                       + ''.join(f'; {note}' for note in notes))
    return path, sorted(files.values(), key=_order), missing, notes


def bag_files(path: str | os.PathLike[str]) -> tuple[Path, list[Path], list[str]]:
    """(bag directory, its MCAP files in reading order, notes) for a bag directory or one
    ``.mcap`` file. The notes name files ``metadata.yaml`` lists that are missing, or say that
    ``metadata.yaml`` itself was unreadable (it is then ignored). BagError when the path does
    not exist or holds no MCAP file."""
    bag_dir, files, _, notes = _locate(path)
    return bag_dir, files, notes


def _check_magic(mcap_file: Path) -> None:
    with open(mcap_file, 'rb') as stream:
        magic = stream.read(len(MCAP_MAGIC))
    if not MCAP_MAGIC.startswith(magic):  # a shorter prefix is a file cut at its start
        raise BagError(f'{mcap_file} is not an MCAP file (it does not start with the MCAP magic)')


def find_mcap_file(path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Return (bag directory, first MCAP file) for a bag directory or an ``.mcap`` file path;
    BagError when there is none or it is not MCAP."""
    bag_dir, files, _ = bag_files(path)
    _check_magic(files[0])
    return bag_dir, files[0]


@dataclass
class RawMessage:
    """One message as stored: topic, type, CDR bytes and times [ns]."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int
    sequence: int


class _FileScan:
    """Walk one MCAP file, stopping cleanly where it is cut short; count every message."""

    def __init__(self, mcap_file: Path) -> None:
        self.mcap_file = mcap_file
        self.truncated = False
        self.footer = False
        self.detail = ''
        self.chunks = 0
        self._summary = False  # the file's summary named every schema and channel
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.start_ns = self.end_ns = 0
        self.total = 0

    def _time(self, start_ns: int, end_ns: int) -> None:
        self.start_ns = start_ns if self.total == 0 else min(self.start_ns, start_ns)
        self.end_ns = end_ns if self.total == 0 else max(self.end_ns, end_ns)

    def _message(self, record: Message, wanted: set[str] | None) -> RawMessage | None:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            return None  # a message before its channel: not valid MCAP, skipped
        self._time(record.log_time, record.log_time)
        self.total += 1
        self.counts[record.channel_id] = self.counts.get(record.channel_id, 0) + 1
        if wanted is not None and channel.topic not in wanted:
            return None
        schema = self.schemas.get(channel.schema_id)
        return RawMessage(channel.topic, schema.name if schema else '', record.data,
                          record.log_time, record.publish_time, record.sequence)

    def _records(self, records: Iterable[Any], wanted: set[str] | None) -> Iterator[RawMessage]:
        for record in records:
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Message):
                message = self._message(record, wanted)
                if message is not None:
                    yield message
            elif isinstance(record, Footer):
                self.footer = True

    def _chunk(self, chunk: Chunk, index: list[MessageIndex] | None,
               wanted: set[str] | None) -> Iterator[RawMessage]:
        """A complete chunk: counted from its message index when that is known complete
        (``index`` not None: the next record followed it) and not empty, names known channels
        only, and none of them is wanted; parsed otherwise."""
        self.chunks += 1
        # a chunk may also define schemas and channels (registered before their first
        # message): it is skipped only when the file's summary has named them all
        if self._summary and index and all(i.channel_id in self.channels for i in index) and (
                wanted is not None
                and not any(self.channels[i.channel_id].topic in wanted for i in index)):
            count = sum(len(i.records) for i in index)
            if count:
                self._time(chunk.message_start_time, chunk.message_end_time)
                self.total += count
            for i in index:
                self.counts[i.channel_id] = self.counts.get(i.channel_id, 0) + len(i.records)
            return
        yield from self._records(breakup_chunk(chunk), wanted)

    def _read_summary(self, stream: Any) -> None:
        """The schemas and channels of a finished file's summary (a cut file has none)."""
        self._summary = False
        try:
            summary = SeekingReader(stream, validate_crcs=False).get_summary()
        except (McapError, *_CUT_ERRORS, OSError, ValueError):
            summary = None
        finally:
            stream.seek(0)
        if summary is not None:
            self.schemas.update(summary.schemas)
            self.channels.update(summary.channels)
            self._summary = True

    def scan(self, wanted: set[str] | None = None) -> Iterator[RawMessage]:
        """Yield the messages of the wanted topics (None: all) in file order; afterwards the
        counts cover every message of the file that could be read."""
        size = self.mcap_file.stat().st_size
        with open(self.mcap_file, 'rb') as stream:
            self._read_summary(stream)
            records = StreamReader(stream, emit_chunks=True, validate_crcs=False).records
            pending: tuple[Chunk, list[MessageIndex]] | None = None
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except _CUT_ERRORS as exc:
                    if pending is not None:  # complete; its index may not be
                        yield from self._chunk(pending[0], None, wanted)
                        pending = None
                    if not self.footer:
                        self.truncated = True
                        self.detail = (
                            f'{self.mcap_file.name} ends after {size} bytes, before its summary '
                            f'and footer ({type(exc).__name__}: its writer did not finish it); '
                            f'messages up to its last complete chunk ({self.chunks} chunks) '
                            'were read')
                    break
                if isinstance(record, MessageIndex) and pending is not None:
                    pending[1].append(record)
                    continue
                if pending is not None:
                    yield from self._chunk(pending[0], pending[1], wanted)
                    pending = None
                if isinstance(record, Chunk):
                    pending = (record, [])
                else:
                    yield from self._records((record,), wanted)

    def info(self) -> FileInfo:
        """What the scan found (after ``scan`` ran through)."""
        topics = []
        for channel in sorted(self.channels.values(), key=lambda c: c.topic):
            schema = self.schemas.get(channel.schema_id)
            topics.append(TopicInfo(
                name=channel.topic, type=schema.name if schema else '',
                message_count=self.counts.get(channel.id, 0),
                offered_qos_profiles=md.load_qos_profiles(
                    channel.metadata.get('offered_qos_profiles', '')),
                type_description_hash=channel.metadata.get('topic_type_hash', '')))
        return FileInfo(path=self.mcap_file, message_count=self.total, start_ns=self.start_ns,
                        end_ns=self.end_ns, truncated=self.truncated, detail=self.detail,
                        size_bytes=self.mcap_file.stat().st_size, chunks=self.chunks,
                        topics=topics)


def _nothing_readable(scans: list[_FileScan]) -> BagError:
    cut = next(s for s in scans if s.truncated)
    return BagError(f'{cut.mcap_file} holds no complete chunk: it was cut after '
                    f'{cut.mcap_file.stat().st_size} bytes, before its first chunk (its writer '
                    'was killed before it first flushed); no message can be read')


def _scan_bag(path: str | os.PathLike[str], wanted: set[str] | None,
              status: ReadStatus | None, scans: list[_FileScan]) -> Iterator[RawMessage]:
    status = status if status is not None else ReadStatus()
    _, files, missing, notes = _locate(path)
    status.notes += notes
    status.truncated = status.truncated or bool(missing)
    for mcap_file in files:
        _check_magic(mcap_file)
    for mcap_file in files:
        scan = _FileScan(mcap_file)
        scans.append(scan)
        status.files.append(mcap_file)
        yield from scan.scan(wanted)
        if scan.truncated:
            status.truncated = True
            status.notes.append(scan.detail)
    if not any(s.chunks or s.total or s.footer for s in scans) and any(s.truncated
                                                                      for s in scans):
        raise _nothing_readable(scans)


def read_raw(path: str | os.PathLike[str], topics: Iterable[str] | None = None,
             status: ReadStatus | None = None) -> Iterator[RawMessage]:
    """Yield the stored messages of a bag in file order (its files in split order), optionally
    only some topics; ``status`` (if given) records truncated or missing files as they are
    met. BagError (see the module docstring) for a path that is not a readable bag."""
    wanted = set(topics) if topics is not None else None
    yield from _scan_bag(path, wanted, status, [])


def read_messages(path: str | os.PathLike[str], topics: Iterable[str] | None = None,
                  status: ReadStatus | None = None) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, log_time_ns, message)`` with messages decoded by rclpy (see
    ``read_raw``)."""
    from rclpy.serialization import deserialize_message

    from quad_common.ros.msg_types import get_message_class

    classes: dict[str, Any] = {}
    for raw in read_raw(path, topics, status):
        cls = classes.get(raw.type)
        if cls is None:
            cls = classes[raw.type] = get_message_class(raw.type)
        yield raw.topic, raw.log_time_ns, deserialize_message(raw.data, cls)


def file_infos(files: Iterable[Path]) -> list[FileInfo]:
    """FileInfo of each MCAP file (read through, chunks counted from their index)."""
    out = []
    for mcap_file in files:
        _check_magic(mcap_file)
        scan = _FileScan(mcap_file)
        for _ in scan.scan(set()):
            pass
        out.append(scan.info())
    return out


def merge_topics(files: Iterable[FileInfo]) -> list[TopicInfo]:
    """The topics of several files, counts summed, by name (the first file's type and QoS)."""
    merged: dict[str, TopicInfo] = {}
    for info in files:
        for topic in info.topics:
            known = merged.get(topic.name)
            if known is None:
                merged[topic.name] = TopicInfo(topic.name, topic.type, topic.message_count,
                                               list(topic.offered_qos_profiles),
                                               topic.type_description_hash)
            else:
                known.message_count += topic.message_count
    return sorted(merged.values(), key=lambda t: t.name)


def bag_info(path: str | os.PathLike[str]) -> BagInfo:
    """Summarize a bag by reading it through, so counts are true even for a truncated or split
    bag whose metadata.yaml is stale; BagError as ``read_raw``."""
    status = ReadStatus()
    scans: list[_FileScan] = []
    for _ in _scan_bag(path, set(), status, scans):
        pass
    bag_dir = Path(path) if Path(path).is_dir() else Path(path).parent
    files = [s.info() for s in scans]
    with_messages = [f for f in files if f.message_count]
    return BagInfo(
        path=bag_dir, mcap_file=files[0].path, topics=merge_topics(files),
        message_count=sum(f.message_count for f in files),
        start_ns=min((f.start_ns for f in with_messages), default=0),
        end_ns=max((f.end_ns for f in with_messages), default=0),
        truncated=status.truncated, truncation_detail=status.detail,
        size_bytes=sum(f.size_bytes for f in files), files=files)
