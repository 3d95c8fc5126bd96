"""rosbag2 ``metadata.yaml`` (version 9) and QoS profile YAML, ROS-free."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
ROS_DISTRO = 'jazzy'

#: rclpy's "infinite" duration as rosbag2 writes it for unset deadline/lifespan/lease.
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}


def qos_profile_dict(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
                     durability: str = 'volatile', liveliness: str = 'automatic',
                     deadline: dict | None = None, lifespan: dict | None = None,
                     liveliness_lease_duration: dict | None = None,
                     avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's v9 form (policy names as lower-case strings)."""
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': dict(deadline or INFINITE_DURATION),
        'lifespan': dict(lifespan or INFINITE_DURATION),
        'liveliness': liveliness,
        'liveliness_lease_duration': dict(liveliness_lease_duration or INFINITE_DURATION),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def dump_qos_profiles(profiles: list[dict[str, Any]]) -> str:
    """The YAML text stored in an MCAP channel's ``offered_qos_profiles`` metadata."""
    if not profiles:
        return ''
    return _yaml(profiles).rstrip('\n')


def load_qos_profiles(value: str | list | None) -> list[dict[str, Any]]:
    """Parse offered QoS profiles from a channel's YAML string or a metadata.yaml list."""
    if value is None or value == '':
        return []
    data = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(data, list):
        raise ValueError(f'offered_qos_profiles is not a list: {value!r}')
    return [dict(p) for p in data]


@dataclass
class TopicRecord:
    """What metadata.yaml says of one topic."""

    name: str
    type: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0


@dataclass
class FileRecord:
    """What metadata.yaml says of one file of the bag (times are log times [ns])."""

    path: str
    """Relative to the bag directory."""
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0


def build_metadata(file_name: str, topics: list[TopicRecord], start_ns: int,
                   end_ns: int) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a single-file bag."""
    count = sum(t.message_count for t in topics)
    return build_split_metadata([FileRecord(file_name, count, start_ns, end_ns)], topics)


def build_split_metadata(files: list[FileRecord], topics: list[TopicRecord]) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag of one or more files, in order
    (rosbag2's split bags: ``relative_file_paths`` and ``files`` list each); ``topics`` carry
    the counts over all files."""
    count = sum(t.message_count for t in topics)
    with_messages = [f for f in files if f.message_count]
    start = min((f.start_ns for f in with_messages), default=0)
    end = max((f.end_ns for f in with_messages), default=0)
    duration = max(0, end - start) if count else 0
    start = start if count else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': SERIALIZATION_FORMAT,
                    'offered_qos_profiles': t.offered_qos_profiles,
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.start_ns if f.message_count else 0},
            'duration': {'nanoseconds': max(0, f.end_ns - f.start_ns) if f.message_count else 0},
            'message_count': f.message_count,
        } for f in files],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


#: libyaml's emitter when PyYAML has it: the recorder rewrites metadata.yaml at every flush,
#: and the pure-Python emitter took a third of its time (about 50 ms a file).
_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_DUMPER, default_flow_style=False, sort_keys=False)


def dump_metadata(info: dict[str, Any]) -> str:
    """The YAML body of ``rosbag2_bagfile_information`` (as embedded in the MCAP too)."""
    return _yaml(info)


def write_metadata_file(bag_dir: Path, info: dict[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically, so a crash never leaves half a file."""
    path = bag_dir / METADATA_FILE
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(_yaml({'rosbag2_bagfile_information': info}), encoding='utf-8')
    os.replace(tmp, path)


def read_metadata_file(bag_dir: Path) -> dict[str, Any] | None:
    """Return the ``rosbag2_bagfile_information`` mapping, or None if there is no file."""
    path = bag_dir / METADATA_FILE
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise ValueError(f'{path} is not valid YAML: {exc}') from exc
    if not isinstance(data, dict) or 'rosbag2_bagfile_information' not in data:
        raise ValueError(f'{path} is not a rosbag2 metadata file')
    return data['rosbag2_bagfile_information']
