"""Write a rosbag2-compatible bag directory from serialized CDR messages (ROS-free).

Durability. ``BagWriter.flush`` closes the chunk in progress, writes it and fsyncs the file,
then rewrites metadata.yaml (atomically) for what is on disk; a chunk is also closed whenever it
exceeds ``chunk_size`` (1 MiB). So a writer killed at any instant leaves a file that the reader
(``quad_bag.reader``) reads up to its last closed chunk: what was written since the last
flush (or the last full chunk) is lost, nothing before it. The recorder node flushes every
``flush_period_s`` of wall time.

Appending. ``BagWriter(dir, append=True)`` on a directory that already holds a bag (a recorder
that died, complete or cut short) leaves its files as they are and writes the next split file,
``<bag>_<k>.mcap`` with ``k`` one more than the highest index there, as rosbag2 names split
files; metadata.yaml then lists every file in order, with their counts as read from the files.
"""
from __future__ import annotations

import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from quad_bag import metadata as md
from quad_bag.reader import BagError, FileInfo, file_infos, read_raw, split_index
from quad_bag.schema import message_definition, type_hash

#: MCAP profile of ROS 2 bags.
PROFILE = 'ros2'
LIBRARY = 'quad_bag writer'
COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
               'lz4': CompressionType.LZ4}


def check_new_bag_dir(bag_dir: str | os.PathLike[str]) -> Path:
    """The path of a bag about to be written; FileExistsError if something is already there
    (a file, or a folder that is not empty)."""
    path = Path(bag_dir)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(f'output bag {path} already exists and is not empty')
    return path


def existing_bag_files(bag_dir: Path) -> list[Path]:
    """The MCAP files of the bag already in ``bag_dir`` (in split order), [] when none."""
    from quad_bag.reader import bag_files

    if not bag_dir.is_dir() or not any(bag_dir.glob('*.mcap')):
        return []
    return bag_files(bag_dir)[1]


class RedeliveryFilter:
    """Recognizes the transient-local history a restarted recorder is sent again.

    A transient-local publisher sends a new subscriber its last ``depth`` messages, oldest
    first, then live ones; the recorder that died had written a prefix of what was published.
    So the history begins with a run of the messages at the end of the earlier files, in the
    same order, and what follows that run is new. Per topic, a message is a repeat while the
    messages received so far are, byte for byte, a contiguous run of the topic's last
    ``depth`` messages in the earlier files that has not yet reached their end; the first
    message that breaks every such run ends the filtering of that topic. (Exact for a topic
    with one publisher; with several, their histories interleave and a repeat of the second
    may be kept: the readers of such topics, ``/faults``, drop verbatim repeats.)
    """

    def __init__(self, history: dict[str, list[bytes]]) -> None:
        self._history = {topic: list(messages) for topic, messages in history.items()
                         if messages}
        #: Per topic still filtered: the positions in its history the next message must
        #: equal, one per run still matching (None before the first message).
        self._runs: dict[str, list[int] | None] = dict.fromkeys(self._history)

    def repeated(self, topic: str, data: bytes) -> bool:
        """Whether ``data`` on ``topic`` repeats what the earlier files hold (see the class)."""
        if topic not in self._runs:
            return False
        history, runs = self._history[topic], self._runs[topic]
        data = bytes(data)
        candidates = range(len(history)) if runs is None else runs
        runs = [j + 1 for j in candidates if j < len(history) and history[j] == data]
        if not runs:
            del self._runs[topic], self._history[topic]
            return False
        self._runs[topic] = runs
        return True


def _latched_depth(profiles: list[dict]) -> int | None:
    """History a transient-local publisher keeps for late joiners: 0 for none (volatile), None
    for all or unknown (discovery reports a remote publisher's depth as 0, its history as
    unknown)."""
    latched = [p for p in profiles if p.get('durability') == 'transient_local']
    if not latched:
        return 0
    if any(p.get('history') != 'keep_last' or int(p.get('depth', 0)) < 1 for p in latched):
        return None
    return max(int(p['depth']) for p in latched)


class BagWriter:
    """A bag being written: ``add_topic`` once per topic, ``write`` per message.

    ``flush`` closes the current chunk, writes it to disk (fsync) and rewrites metadata.yaml for
    what is on disk, so that after a crash everything up to the last flush stays readable.
    ``close`` writes the MCAP summary and the final metadata. With ``append`` an existing bag
    in ``bag_dir`` is continued in a new split file (module docstring); without, an existing
    non-empty ``bag_dir`` is a FileExistsError.
    """

    def __init__(self, bag_dir: str | os.PathLike[str], compression: str = 'none',
                 chunk_size: int = 1024 * 1024, append: bool = False) -> None:
        if compression not in COMPRESSION:
            raise ValueError(f'unknown compression {compression!r}; '
                             f'choose one of {", ".join(COMPRESSION)}')
        if append:
            self.bag_dir = Path(bag_dir)
            if self.bag_dir.exists() and not self.bag_dir.is_dir():
                raise FileExistsError(f'output bag {self.bag_dir} exists and is not a directory')
        else:
            self.bag_dir = check_new_bag_dir(bag_dir)
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        try:
            earlier = existing_bag_files(self.bag_dir)
            #: The files of the bag written before this writer's (append), as read.
            self.earlier: list[FileInfo] = file_infos(earlier)
        except BagError as exc:
            raise FileExistsError(f'cannot append to {self.bag_dir}: {exc}') from exc
        index = max([-1, *(k for k in map(split_index, earlier) if k is not None)]) + 1
        name = self.bag_dir.resolve().name
        while (self.bag_dir / f'{name}_{index}.mcap').exists():
            index += 1
        self.file_name = f'{name}_{index}.mcap'
        self._earlier_topics: dict[str, md.TopicRecord] = {}
        for info in self.earlier:
            for topic in info.topics:
                known = self._earlier_topics.setdefault(topic.name, md.TopicRecord(
                    topic.name, topic.type, list(topic.offered_qos_profiles),
                    topic.type_description_hash))
                known.message_count += topic.message_count
        self._file = open(self.bag_dir / self.file_name, 'xb')
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=COMPRESSION[compression])
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._file.flush()  # the magic and header on disk at once: a file cut here is MCAP
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, md.TopicRecord] = {}
        self._sequence: dict[str, int] = {}
        self._start_ns = 0
        self._end_ns = 0
        self._count = 0
        self._dirty = False
        self.closed = False
        self._write_metadata()

    @property
    def topics(self) -> dict[str, md.TopicRecord]:
        """Topics added so far, with their message counts."""
        return self._topics

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict]) -> None:
        """Register a topic (its schema once per type). Adding a known topic does nothing."""
        if name in self._channels:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._mcap.register_schema(
                name=type_name, encoding='ros2msg',
                data=message_definition(type_name).encode('utf-8'))
        digest = type_hash(type_name)
        self._channels[name] = self._mcap.register_channel(
            topic=name, message_encoding=md.SERIALIZATION_FORMAT,
            schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': md.dump_qos_profiles(offered_qos_profiles),
                      'topic_type_hash': digest})
        self._topics[name] = md.TopicRecord(name, type_name, list(offered_qos_profiles), digest)
        self._sequence[name] = 0
        self._dirty = True

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Append one serialized message; ``log_time`` is when it was received."""
        record = self._topics[topic]
        self._mcap.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                               data=data, publish_time=publish_time_ns,
                               sequence=self._sequence[topic])
        self._sequence[topic] += 1
        if not self._count:
            self._start_ns = self._end_ns = log_time_ns
        elif log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        elif log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        record.message_count += 1
        self._count += 1
        self._dirty = True

    @property
    def message_count(self) -> int:
        """Messages written so far (into this writer's file)."""
        return self._count

    @property
    def file_path(self) -> Path:
        """The MCAP file being written."""
        return self.bag_dir / self.file_name

    def redelivery_filter(self) -> RedeliveryFilter:
        """A RedeliveryFilter for the transient-local topics of the earlier files (empty when
        there are none)."""
        depths = {name: _latched_depth(t.offered_qos_profiles)
                  for name, t in self._earlier_topics.items()}
        depths = {name: depth for name, depth in depths.items() if depth != 0}
        history: dict[str, list[bytes]] = {name: [] for name in depths}
        for info in self.earlier if depths else []:
            try:
                for message in read_raw(info.path, list(depths)):
                    history[message.topic].append(message.data)
            except BagError:
                pass  # a file with nothing readable holds no history
        return RedeliveryFilter({name: messages[-depths[name]:] if depths[name] else messages
                                 for name, messages in history.items()})

    def _info(self) -> dict:
        files = [md.FileRecord(info.path.name, info.message_count, info.start_ns, info.end_ns)
                 for info in self.earlier]
        files.append(md.FileRecord(self.file_name, self.message_count, self._start_ns,
                                   self._end_ns))
        topics = {name: md.TopicRecord(t.name, t.type, t.offered_qos_profiles,
                                       t.type_description_hash, t.message_count)
                  for name, t in self._earlier_topics.items()}
        for name, t in self._topics.items():
            if name in topics:
                topics[name].message_count += t.message_count
            else:
                topics[name] = t
        return md.build_split_metadata(files, list(topics.values()))

    def _write_metadata(self) -> None:
        md.write_metadata_file(self.bag_dir, self._info())

    def flush(self) -> None:
        """Put everything written so far on disk and update metadata.yaml to match (nothing
        to do when nothing was written since the last flush)."""
        if self.closed or not self._dirty:
            return
        self._dirty = False
        self._mcap.flush()
        os.fsync(self._file.fileno())
        self._write_metadata()

    def close(self) -> None:
        """Finish the MCAP file (summary, rosbag2 metadata record) and write metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        info = self._info()
        self._mcap.add_metadata('rosbag2', {'serialized_metadata': md.dump_metadata(info)})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        md.write_metadata_file(self.bag_dir, info)
