"""Write a rosbag2-compatible bag directory from serialized CDR messages (ROS-free)."""
from __future__ import annotations

import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from quad_bringup.bag import metadata as md
from quad_bringup.bag.schema import message_definition, type_hash

#: MCAP profile of ROS 2 bags.
PROFILE = 'ros2'
LIBRARY = 'quad_bringup bag writer'
COMPRESSION = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD,
               'lz4': CompressionType.LZ4}


def check_new_bag_dir(bag_dir: str | os.PathLike[str]) -> Path:
    """The path of a bag about to be written; FileExistsError if something is already there
    (a file, or a folder that is not empty)."""
    path = Path(bag_dir)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(f'output bag {path} already exists and is not empty')
    return path


class BagWriter:
    """A bag being written: ``add_topic`` once per topic, ``write`` per message.

    ``flush`` closes the current chunk, writes it to disk (fsync) and rewrites metadata.yaml for
    what is on disk, so that after a crash everything up to the last flush stays readable.
    ``close`` writes the MCAP summary and the final metadata.
    """

    def __init__(self, bag_dir: str | os.PathLike[str], compression: str = 'none',
                 chunk_size: int = 1024 * 1024) -> None:
        if compression not in COMPRESSION:
            raise ValueError(f'unknown compression {compression!r}; '
                             f'choose one of {", ".join(COMPRESSION)}')
        self.bag_dir = check_new_bag_dir(bag_dir)
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.file_name = f'{self.bag_dir.resolve().name}_0.mcap'
        self._file = open(self.bag_dir / self.file_name, 'wb')
        self._mcap = Writer(self._file, chunk_size=chunk_size,
                            compression=COMPRESSION[compression])
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, md.TopicRecord] = {}
        self._sequence: dict[str, int] = {}
        self._start_ns = 0
        self._end_ns = 0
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

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        """Append one serialized message; ``log_time`` is when it was received."""
        record = self._topics[topic]
        self._mcap.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                               data=data, publish_time=publish_time_ns,
                               sequence=self._sequence[topic])
        self._sequence[topic] += 1
        if not any(t.message_count for t in self._topics.values()):
            self._start_ns = self._end_ns = log_time_ns
        self._start_ns = min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        record.message_count += 1

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.message_count for t in self._topics.values())

    def _info(self) -> dict:
        return md.build_metadata(self.file_name, list(self._topics.values()),
                                 self._start_ns, self._end_ns)

    def _write_metadata(self) -> None:
        md.write_metadata_file(self.bag_dir, self._info())

    def flush(self) -> None:
        """Put everything written so far on disk and update metadata.yaml to match."""
        if self.closed:
            return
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
