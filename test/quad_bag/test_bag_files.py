"""Bag files: rosbag2 schemas, metadata.yaml v9, independent readers, truncation."""
from __future__ import annotations

import pytest
import yaml

from bag_helpers import T0_NS, small_messages, write_small_bag
from quad_bag import BagError, bag_info, read_messages
from quad_bag.reader import read_raw
from quad_bag.schema import DELIMITER, message_definition, type_hash
from quad_bag.writer import BagWriter
from quad_common.ros.msg_types import get_message_class


def _dependency_order(definition: str) -> list[str]:
    return [line[5:] for line in definition.splitlines() if line.startswith('MSG: ')]


@pytest.mark.parametrize('type_name, expected', [
    # Imu's fields sorted, then Header's own dependency: depth first, each type once
    ('sensor_msgs/msg/Imu', ['geometry_msgs/Quaternion', 'geometry_msgs/Vector3',
                             'std_msgs/Header', 'builtin_interfaces/Time']),
    # Header is reached first through PoseStamped, so it is not repeated after Path's own list
    ('nav_msgs/msg/Path', ['geometry_msgs/PoseStamped', 'geometry_msgs/Pose',
                           'geometry_msgs/Point', 'geometry_msgs/Quaternion', 'std_msgs/Header',
                           'builtin_interfaces/Time']),
    ('std_msgs/msg/String', []),
])
def test_definitions_follow_rosbag2s_layout(type_name, expected):
    definition = message_definition(type_name)
    assert _dependency_order(definition) == expected
    assert definition.count(DELIMITER) == len(expected)
    # the root text comes first, verbatim from the installed .msg file
    package, _, name = type_name.split('/')
    import sys
    from pathlib import Path
    root = (Path(sys.prefix) / 'share' / package / 'msg' / f'{name}.msg').read_text()
    assert definition.startswith(root)
    # each dependency block is "\n" + 80 '=' + "MSG: name" + that file's text
    for dep in expected:
        dep_package, dep_name = dep.split('/')
        text = (Path(sys.prefix) / 'share' / dep_package / 'msg' / f'{dep_name}.msg').read_text()
        assert f'\n{DELIMITER}MSG: {dep}\n{text}' in definition


def test_type_hash_matches_what_the_middleware_reports(ros):
    from sensor_msgs.msg import Imu
    node = ros.node('hash_probe')
    node.create_publisher(Imu, 'hash_probe/imu', 1)
    info = ros.spin_until(lambda: node.get_publishers_info_by_topic('/hash_probe/imu'), 5.0,
                          'the publisher in the graph')
    digest = type_hash('sensor_msgs/msg/Imu')
    assert digest.startswith('RIHS01_') and len(digest) == 7 + 64
    assert str(info[0].topic_type_hash) == digest
    assert type_hash('no_pkg/msg/Nothing') == ''


def test_metadata_yaml_is_rosbag2_version_9(tmp_path):
    bag = write_small_bag(tmp_path / 'bag', count=5)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['relative_file_paths'] == ['bag_0.mcap']
    assert meta['message_count'] == 15
    assert meta['starting_time']['nanoseconds_since_epoch'] == T0_NS
    assert meta['duration']['nanoseconds'] == 4_000_000
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == {'/imu', '/path', '/points'}
    imu = topics['/imu']
    assert imu['message_count'] == 5
    assert imu['topic_metadata']['type'] == 'sensor_msgs/msg/Imu'
    assert imu['topic_metadata']['serialization_format'] == 'cdr'
    assert imu['topic_metadata']['type_description_hash'] == type_hash('sensor_msgs/msg/Imu')
    assert topics['/path']['topic_metadata']['offered_qos_profiles'][0]['durability'] == \
        'transient_local'


def test_three_independent_readers_agree(tmp_path):
    bag = write_small_bag(tmp_path / 'bag', count=20)
    expected = small_messages(20)

    # 1. rclpy's deserializer through the project's API
    ours = list(read_messages(bag))
    assert [(t, ns) for t, ns, _ in ours] == [(t, ns) for t, _, _, ns in expected]
    assert [m for _, _, m in ours] == [m for _, _, m, _ in expected]

    # 2. mcap-ros2-support, from the schema embedded in the file alone
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        decoded = list(make_reader(stream, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert len(decoded) == len(expected)
    for (schema, _, record, msg), (_, type_name, original, t) in zip(decoded, expected,
                                                                  strict=True):
        assert record.log_time == t
        assert schema.name == type_name
        if type_name == 'sensor_msgs/msg/Imu':
            assert msg.linear_acceleration.x == original.linear_acceleration.x
            assert msg.orientation.z == original.orientation.z
        elif type_name == 'nav_msgs/msg/Path':
            assert [p.pose.position.x for p in msg.poses] == \
                [p.pose.position.x for p in original.poses]
        else:
            assert bytes(msg.data) == bytes(original.data)
        assert msg.header.stamp.nanosec == original.header.stamp.nanosec

    # 3. rosbags, through metadata.yaml and its own Jazzy type store
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        assert reader.message_count == len(expected)
        assert {c.topic: c.msgtype for c in reader.connections} == {
            '/imu': 'sensor_msgs/msg/Imu', '/path': 'nav_msgs/msg/Path',
            '/points': 'sensor_msgs/msg/PointCloud2'}
        theirs = [(c.topic, t, store.deserialize_cdr(raw, c.msgtype))
                  for c, t, raw in reader.messages()]
    assert [(t, ns) for t, ns, _ in theirs] == [(t, ns) for t, _, _, ns in expected]
    imu_ours = [m for t, _, m in ours if t == '/imu']
    imu_theirs = [m for t, _, m in theirs if t == '/imu']
    assert [m.linear_acceleration.y for m in imu_theirs] == \
        [m.linear_acceleration.y for m in imu_ours]


def test_a_bag_cut_short_is_read_up_to_its_last_flushed_chunk(tmp_path):
    from rclpy.serialization import serialize_message
    writer = BagWriter(tmp_path / 'live')
    mcap_file = tmp_path / 'live' / 'live_0.mcap'
    sizes = []
    for batch in (small_messages(30), small_messages(30)):
        for topic, type_name, msg, t in batch:
            writer.add_topic(topic, type_name, [])
            writer.write(topic, serialize_message(msg), t, t)
        writer.flush()
        sizes.append(mcap_file.stat().st_size)
        if len(sizes) == 1:
            metadata_after_first_flush = (tmp_path / 'live' / 'metadata.yaml').read_text()
    # a crash while the second chunk was being written: half of it reached the disk
    crashed = tmp_path / 'crashed'
    crashed.mkdir()
    (crashed / 'metadata.yaml').write_text(metadata_after_first_flush)
    (crashed / 'live_0.mcap').write_bytes(mcap_file.read_bytes()[:(sizes[0] + sizes[1]) // 2])
    meta = yaml.safe_load(metadata_after_first_flush)['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['live_0.mcap'] and meta['message_count'] == 90

    info = bag_info(crashed)
    assert info.truncated
    assert 'last complete chunk' in info.truncation_detail
    assert info.message_count == 90
    assert {t.name: t.message_count for t in info.topics} == {'/imu': 30, '/path': 30,
                                                              '/points': 30}
    assert len(list(read_raw(crashed))) == 90
    writer.close()
    complete = bag_info(tmp_path / 'live')
    assert not complete.truncated and complete.message_count == 180


def test_the_writer_refuses_to_overwrite(tmp_path):
    write_small_bag(tmp_path / 'bag', count=1)
    with pytest.raises(FileExistsError, match='already exists'):
        BagWriter(tmp_path / 'bag')


def test_reader_errors_name_the_problem(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        bag_info(tmp_path / 'nothing')
    (tmp_path / 'file.mcap').write_bytes(b'\x89MCAP0\r\n')  # magic, then nothing
    with pytest.raises(BagError, match=r'file\.mcap holds no complete chunk.*before its first'):
        bag_info(tmp_path / 'file.mcap')
    (tmp_path / 'text.mcap').write_bytes(b'not an mcap file')
    with pytest.raises(BagError, match=r'text\.mcap is not an MCAP file'):
        bag_info(tmp_path / 'text.mcap')


def test_message_classes_are_found_by_name():
    from nav_msgs.msg import Path
    assert get_message_class('nav_msgs/msg/Path') is Path
    assert get_message_class('nav_msgs/Path') is Path
    with pytest.raises(ValueError, match='not installed'):
        get_message_class('no_such_msgs/msg/X')
    with pytest.raises(ValueError, match='not found'):
        get_message_class('nav_msgs/msg/NoSuchType')
    with pytest.raises(ValueError, match='not a ROS message type name'):
        get_message_class('Path')
