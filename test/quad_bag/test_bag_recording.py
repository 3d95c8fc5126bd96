"""Recording live traffic from another process: lossless, decodable three ways, replayable;
and a recorder killed mid-recording leaves a readable prefix."""
from __future__ import annotations

import json
import signal

import pytest
import yaml

from harness import run_quad, wait_until
from quad_bag import bag_info, read_messages
from quad_bag.reader import read_raw

TOPICS = {
    '/demo/imu': 'sensor_msgs/msg/Imu',
    '/demo/odom': 'nav_msgs/msg/Odometry',
    '/demo/path': 'nav_msgs/msg/Path',
    '/demo/points': 'sensor_msgs/msg/PointCloud2',
}
RATE_HZ = 1000.0
DURATION_S = 5.0
COUNT = int(RATE_HZ * DURATION_S)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _traffic(processes, *extra: str):
    return processes.python(
        '-m', 'quad_bringup.traffic_node', '--ros-args', '-p', f'rate_hz:={RATE_HZ}',
        '-p', 'min_subscribers:=1', *extra)


def _metadata_count(bag) -> int:
    path = bag / 'metadata.yaml'
    if not path.exists():
        return 0
    return yaml.safe_load(path.read_text())['rosbag2_bagfile_information']['message_count']


@pytest.mark.slow
def test_lossless_recording_decodes_three_ways_and_plays_back(tmp_path, processes, ros):
    bag = tmp_path / 'bag'
    recorder = processes.quad('bag', 'record', '-o', str(bag), *TOPICS)
    wait_until(lambda: (bag / 'metadata.yaml').exists(), 20.0, what='the recorder to start')
    traffic = _traffic(processes, '-p', f'duration_s:={DURATION_S}')
    assert traffic.wait(60.0) == 0, traffic.output
    # everything sent has been received once the flushed metadata shows it all
    wait_until(lambda: _metadata_count(bag) >= 4 * COUNT, 10.0, what='the last messages')
    recorder.signal(signal.SIGINT)
    assert recorder.wait(20.0) == 0, recorder.output

    info = bag_info(bag)
    assert not info.truncated
    assert {t.name: (t.type, t.message_count) for t in info.topics if t.name in TOPICS} == {
        name: (type_name, COUNT) for name, type_name in TOPICS.items()}

    # zero loss, in order: the stamps of each topic are t0 + k ms for k = 0..COUNT-1
    decoded = {name: [] for name in TOPICS}
    for topic, _, msg in read_messages(bag, list(TOPICS)):
        decoded[topic].append(msg)
    t0 = _stamp_ns(decoded['/demo/imu'][0])
    expected = [t0 + round(k * 1e9 / RATE_HZ) for k in range(COUNT)]
    for topic, messages in decoded.items():
        assert [_stamp_ns(m) for m in messages] == expected, topic

    # mcap-ros2-support decodes from the embedded schemas alone
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    counts = dict.fromkeys(TOPICS, 0)
    with open(info.mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=list(TOPICS)):
            k = counts[channel.topic]
            if channel.topic == '/demo/imu':
                assert msg.linear_acceleration.x == decoded['/demo/imu'][k].linear_acceleration.x
            elif channel.topic == '/demo/points':
                assert bytes(msg.data) == bytes(decoded['/demo/points'][k].data)
            counts[channel.topic] += 1
    assert counts == dict.fromkeys(TOPICS, COUNT)

    # rosbags reads the directory through metadata.yaml, with its own type definitions
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in TOPICS]
        assert sum(c.msgcount for c in connections) == 4 * COUNT
        odom = [store.deserialize_cdr(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=connections)
                if c.topic == '/demo/odom']
    assert [m.pose.pose.position.x for m in odom] == \
        [m.pose.pose.position.x for m in decoded['/demo/odom']]

    # playback: same count and, per topic, the same order
    from quad_common.ros.msg_types import get_message_class
    node = ros.node('playback_listener')
    received = {name: [] for name in TOPICS}
    for name, type_name in TOPICS.items():
        node.create_subscription(get_message_class(type_name), name,
                                 lambda m, n=name: received[n].append(_stamp_ns(m)), 1000)
    player = processes.quad('bag', 'play', str(bag), '--wait-for-subscribers', '1')
    ros.spin_until(lambda: sum(map(len, received.values())) >= 4 * COUNT
                   or player.process.poll() not in (None, 0), 60.0, 'the played messages')
    assert player.wait(30.0) == 0, player.output
    ros.spin_until(lambda: True, 0.1)
    for topic in TOPICS:
        assert received[topic] == expected, topic


@pytest.mark.slow
def test_a_killed_recorder_leaves_a_readable_truncated_bag(tmp_path, processes):
    bag = tmp_path / 'bag'
    recorder = processes.quad('bag', 'record', '-o', str(bag), *TOPICS)
    wait_until(lambda: (bag / 'metadata.yaml').exists(), 20.0, what='the recorder to start')
    traffic = _traffic(processes)
    wait_until(lambda: _metadata_count(bag) >= 4000, 30.0, what='a few flushes')
    recorder.signal(signal.SIGKILL)
    assert recorder.wait(10.0) == -signal.SIGKILL
    traffic.stop()
    flushed = _metadata_count(bag)

    result = run_quad('bag', 'info', str(bag))
    assert result.returncode == 0, result.stderr
    assert 'TRUNCATED' in result.stdout
    assert 'truncated' in result.stderr
    report = json.loads(run_quad('bag', 'info', str(bag), '--json').stdout)
    assert report['truncated'] is True
    # everything flushed before the kill is there, as an unbroken prefix of each topic
    assert report['message_count'] >= flushed >= 4000
    stamps: dict[str, list[int]] = {}
    for message in read_raw(bag, list(TOPICS)):
        stamps.setdefault(message.topic, []).append(message.log_time_ns)
    assert sum(map(len, stamps.values())) == report['message_count']
    for topic in TOPICS:
        counts = {t['name']: t['message_count'] for t in report['topics']}
        assert counts[topic] == len(stamps[topic]) > 900
    t0 = None
    for _, _, msg in read_messages(bag, ['/demo/imu']):
        t0 = _stamp_ns(msg) if t0 is None else t0
    imu = [_stamp_ns(m) for _, _, m in read_messages(bag, ['/demo/imu'])]
    assert imu == [imu[0] + round(k * 1e9 / RATE_HZ) for k in range(len(imu))]
