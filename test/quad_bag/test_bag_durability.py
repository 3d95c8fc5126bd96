"""Recording durability (issue 9, point 4): bags cut short by a SIGKILL, split bags, a recorder
restarted into the same bag, and a recorder that outlives the other nodes and its parent.

The file tests cut a bag written by the project's BagWriter at every chunk boundary and inside
every chunk, and check that exactly the messages of the complete chunks are read. The process
tests run the real recorder node (``python -m quad_bag.recorder_node``) against publishers
in this test process and in a child process, and kill them with SIGKILL.
"""
from __future__ import annotations

import io
import json
import os
import signal
import struct
import textwrap
import time

import pytest
import yaml
from rclpy.serialization import serialize_message

from bag_helpers import small_messages
from harness import process_alive, run_quad, wait_until
from quad_bag import BagError, bag_info, read_messages
from quad_bag.metadata import qos_profile_dict
from quad_bag.reader import MCAP_MAGIC, ReadStatus, bag_files, read_raw
from quad_bag.writer import BagWriter, RedeliveryFilter

LATCHED = qos_profile_dict(durability='transient_local', depth=10)


def _write(writer: BagWriter, messages, flush_every: int = 0) -> None:
    for k, (topic, type_name, msg, t) in enumerate(messages):
        writer.add_topic(topic, type_name, [LATCHED] if topic == '/path' else [])
        writer.write(topic, serialize_message(msg), t, t)
        if flush_every and (k + 1) % flush_every == 0:
            writer.flush()


def _written_bag(path, compression='none', count=120):
    """A closed bag of ``count`` x 3 messages in many small chunks (4 KiB), flushed every 25
    messages too (as the recorder does); returns it and its metadata.yaml as it stood after
    the first flush (what a crash would have left)."""
    writer = BagWriter(path, compression=compression, chunk_size=4096)
    messages = small_messages(count)
    _write(writer, messages[:25])
    writer.flush()
    stale = (path / 'metadata.yaml').read_text()
    _write(writer, messages[25:], flush_every=25)
    writer.close()
    return path, stale


def _records(mcap_file) -> list[tuple[int, int, int, int]]:
    """(start offset, end offset, opcode, messages inside) of every record of a complete MCAP
    file, walked by hand from the format (opcode u8, length u64, body), not by the reader."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    data = mcap_file.read_bytes()
    out, offset = [], len(MCAP_MAGIC)
    while offset < len(data) - len(MCAP_MAGIC):
        opcode, length = struct.unpack_from('<BQ', data, offset)
        end = offset + 9 + length
        messages = 0
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[offset + 9:end])))
            messages = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
        out.append((offset, end, opcode, messages))
        offset = end
    return out


def _cut(src, dst_dir, offset, metadata=None):
    """A bag directory holding the first ``offset`` bytes of ``src`` (and a metadata.yaml)."""
    dst_dir.mkdir()
    (dst_dir / src.name).write_bytes(src.read_bytes()[:offset])
    if metadata is not None:
        (dst_dir / 'metadata.yaml').write_text(metadata)
    return dst_dir


def _read(path):
    return [(m.topic, m.log_time_ns, m.data) for m in read_raw(path)]


# -- bags cut short -------------------------------------------------------------------------
@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_a_bag_cut_anywhere_reads_exactly_its_complete_chunks(tmp_path, compression):
    from mcap.opcode import Opcode

    bag, stale = _written_bag(tmp_path / 'bag', compression)
    mcap_file = bag / 'bag_0.mcap'
    size = mcap_file.stat().st_size
    full = _read(bag)
    assert len(full) == 360
    records = _records(mcap_file)
    chunks = [(end, n) for _, end, opcode, n in records if opcode == Opcode.CHUNK]
    assert len(chunks) >= 10 and sum(n for _, n in chunks) == len(full)
    footer_end = next(end for _, end, opcode, _ in records if opcode == Opcode.FOOTER)
    # every record boundary; in every chunk a byte in, inside its length field, in its middle,
    # a byte before its end; in every other record its middle; inside the magic at both ends
    offsets = {0, 3, len(MCAP_MAGIC), size - 3}
    for start, end, opcode, _ in records:
        offsets |= {start, (start + end) // 2, end}
        if opcode == Opcode.CHUNK:
            offsets |= {start + 1, start + 5, end - 1}
    metadata = [None, stale, 'rosbag2_bagfile_information: [unclosed']
    for k, offset in enumerate(sorted(o for o in offsets if 0 <= o < size)):
        cut = _cut(mcap_file, tmp_path / f'cut_{offset}', offset, metadata[k % 3])
        complete = sum(n for end, n in chunks if end <= offset)
        if offset < chunks[0][0]:  # before the end of the first chunk: nothing to read
            with pytest.raises(BagError, match=r'bag_0\.mcap holds no complete chunk'):
                bag_info(cut)
            with pytest.raises(BagError, match='before its first chunk'):
                list(read_raw(cut))
            continue
        assert _read(cut) == full[:complete], f'cut at {offset} of {size} bytes'
        info = bag_info(cut)
        assert info.message_count == complete, offset
        if offset >= footer_end:  # only the closing magic is missing: complete
            assert not info.truncated
            continue
        assert info.truncated, offset
        assert 'last complete chunk' in info.truncation_detail
        counts = {}
        for topic, _, _ in full[:complete]:
            counts[topic] = counts.get(topic, 0) + 1
        assert {t.name: t.message_count for t in info.topics if t.message_count} == counts
        times = [t for _, t, _ in full[:complete]]
        assert (info.start_ns, info.end_ns) == (min(times), max(times))
    complete_info = bag_info(bag)
    assert not complete_info.truncated and complete_info.message_count == len(full)


def test_every_flush_leaves_everything_written_readable(tmp_path):
    """What a SIGKILL leaves just before and just after a flush (the unfinished file as it is
    on disk): before, the chunk in progress is in memory only; after, it is all there."""
    writer = BagWriter(tmp_path / 'live', chunk_size=1 << 20)  # no chunk fills up by itself
    messages = small_messages(60)
    expected = [(t, ts, serialize_message(m)) for t, _, m, ts in messages]
    for k in range(30, len(messages) + 1, 30):
        _write(writer, messages[k - 30:k])
        if k > 30:
            before = _cut(writer.file_path, tmp_path / f'before_{k}',
                          writer.file_path.stat().st_size)
            assert _read(before) == expected[:k - 30]
        writer.flush()
        after = _cut(writer.file_path, tmp_path / f'after_{k}', writer.file_path.stat().st_size)
        assert _read(after) == expected[:k]
        meta = yaml.safe_load((tmp_path / 'live' / 'metadata.yaml').read_text())
        assert meta['rosbag2_bagfile_information']['message_count'] == k
    writer.close()


def test_a_file_cut_before_its_first_chunk_is_a_clear_error(tmp_path):
    writer = BagWriter(tmp_path / 'bag')
    _write(writer, small_messages(3))  # written, never flushed: the writer is killed
    killed = _cut(writer.file_path, tmp_path / 'killed', writer.file_path.stat().st_size)
    assert killed.joinpath('bag_0.mcap').read_bytes().startswith(MCAP_MAGIC)
    with pytest.raises(BagError, match=r'killed/bag_0\.mcap holds no complete chunk: it was cut '
                                       r'after \d+ bytes, before its first chunk'):
        bag_info(killed)
    empty = tmp_path / 'empty'
    empty.mkdir()
    (empty / 'empty_0.mcap').write_bytes(b'')  # created, then killed
    with pytest.raises(BagError, match='empty_0.mcap holds no complete chunk'):
        list(read_raw(empty))
    writer.close()


# -- split bags and appending ---------------------------------------------------------------
def test_appending_continues_a_bag_in_the_next_split_file(tmp_path):
    messages = small_messages(40)
    first = BagWriter(tmp_path / 'bag')
    _write(first, messages[:60])
    first.close()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'bag')
    second = BagWriter(tmp_path / 'bag', append=True)
    assert second.file_name == 'bag_1.mcap'
    assert [f.message_count for f in second.earlier] == [60]
    _write(second, messages[60:])
    second.close()

    expected = [(t, ts, serialize_message(m)) for t, _, m, ts in messages]
    assert _read(tmp_path / 'bag') == expected
    info = bag_info(tmp_path / 'bag')
    assert not info.truncated
    assert [f.path.name for f in info.files] == ['bag_0.mcap', 'bag_1.mcap']
    assert [f.message_count for f in info.files] == [60, 60]
    assert info.message_count == 120 and info.start_ns == messages[0][3]
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    meta = meta['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap']
    assert [f['message_count'] for f in meta['files']] == [60, 60]
    assert meta['message_count'] == 120
    assert {t['topic_metadata']['name']: t['message_count']
            for t in meta['topics_with_message_count']} == {'/imu': 40, '/path': 40,
                                                            '/points': 40}

    # rosbags reads the split bag through metadata.yaml, file after file
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'bag') as reader:
        assert reader.message_count == 120
        assert [t for _, t, _ in reader.messages()] == [ts for _, _, _, ts in messages]


def test_a_truncated_first_file_then_a_complete_second_read_in_order(tmp_path):
    messages = small_messages(40)
    live = BagWriter(tmp_path / 'live', chunk_size=2048)
    _write(live, messages[:60])
    live.flush()
    live.close()
    from mcap.opcode import Opcode
    start, end, _, _ = [r for r in _records(live.file_path) if r[2] == Opcode.CHUNK][-1]
    # the recorder is killed in the middle of its last chunk: metadata.yaml is stale, then
    # missing
    bag = _cut(live.file_path, tmp_path / 'bag', (start + end) // 2,
               (tmp_path / 'live' / 'metadata.yaml').read_text())
    (bag / 'live_0.mcap').rename(bag / 'bag_0.mcap')
    kept = len(_read(bag))
    assert 0 < kept < 60
    (bag / 'metadata.yaml').unlink()
    restarted = BagWriter(bag, append=True)
    assert restarted.file_name == 'bag_1.mcap'
    assert restarted.earlier[0].truncated and restarted.earlier[0].message_count == kept
    _write(restarted, messages[60:])
    restarted.close()

    expected = [(t, ts, serialize_message(m)) for t, _, m, ts in messages]
    assert _read(bag) == expected[:kept] + expected[60:]
    info = bag_info(bag)
    assert info.truncated and 'bag_0.mcap ends after' in info.truncation_detail
    assert [(f.truncated, f.message_count) for f in info.files] == [(True, kept), (False, 60)]
    assert info.message_count == kept + 60
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap']
    assert meta['message_count'] == kept + 60
    status = ReadStatus()
    assert [m.log_time_ns for m in read_raw(bag, ['/imu'], status)] == [
        ts for t, ts, _ in expected[:kept] + expected[60:] if t == '/imu']
    assert status.truncated and [p.name for p in status.files] == ['bag_0.mcap', 'bag_1.mcap']


def test_appending_after_a_file_cut_before_its_first_chunk(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(MCAP_MAGIC)  # the recorder died at once
    writer = BagWriter(bag, append=True)
    _write(writer, small_messages(5))
    writer.close()
    info = bag_info(bag)
    assert info.truncated and info.message_count == 15
    assert [f.path.name for f in info.files] == ['bag_0.mcap', 'bag_1.mcap']
    assert len(_read(bag)) == 15


def test_bag_info_lists_every_file_of_a_split_bag_and_names_the_one_cut_short(tmp_path):
    bag = tmp_path / 'bag'
    messages = small_messages(20)
    first = BagWriter(bag)
    _write(first, messages[:30])
    first.close()
    (bag / 'bag_1.mcap').write_bytes(MCAP_MAGIC)  # a restarted recorder killed at once
    second = BagWriter(bag, append=True)
    assert second.file_name == 'bag_2.mcap'
    _write(second, messages[30:])
    second.close()

    result = run_quad('bag', 'info', str(bag))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[:3] == ['Files:             bag_0.mcap',  # one per line, as ros2 bag info
                         '                   bag_1.mcap',
                         '                   bag_2.mcap']
    assert lines[3].startswith('Bag size:          ')
    assert 'Messages:          60' in lines and 'TRUNCATED' in result.stdout
    assert result.stderr == (f'quad bag info: warning: {bag / "bag_1.mcap"} is truncated (the '
                             'recorder did not finish it); the figures above cover what could '
                             'be read\n')  # the file cut short, not the first
    report = json.loads(run_quad('bag', 'info', str(bag), '--json').stdout)
    assert report['file'] == str(bag / 'bag_0.mcap')  # the first, as before
    assert [f['path'] for f in report['files']] == [str(bag / f'bag_{k}.mcap') for k in range(3)]
    assert [f['truncated'] for f in report['files']] == [False, True, False]

    single = run_quad('bag', 'info', str(bag / 'bag_2.mcap'))  # one file of it: that one
    assert single.returncode == 0, single.stderr
    lines = single.stdout.splitlines()
    assert lines[0] == 'Files:             bag_2.mcap' and lines[1].startswith('Bag size:')


def test_split_files_are_read_in_split_order_whatever_metadata_says(tmp_path):
    for name in ('b_10.mcap', 'b_2.mcap', 'b_0.mcap', 'extra.mcap'):
        (tmp_path / name).write_bytes(MCAP_MAGIC)
    (tmp_path / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'relative_file_paths': ['b_0.mcap', 'b_1.mcap']}}))
    bag_dir, files, notes = bag_files(tmp_path)
    assert [f.name for f in files] == ['b_0.mcap', 'b_2.mcap', 'b_10.mcap', 'extra.mcap']
    assert notes == ['b_1.mcap is listed in metadata.yaml but missing']


def test_a_restarted_recorder_drops_only_the_history_it_already_has():
    recorded = [b'plan 1', b'plan 2', b'plan 3']
    repeats = RedeliveryFilter({'/plan': recorded, '/events': [b'go', b'hold', b'go'],
                                '/state': [b'WAYPOINT']})
    # the publisher's history comes first, oldest first: the run that ends the earlier file
    # is dropped, what follows it is new, even when it equals an older message
    assert [repeats.repeated('/plan', m) for m in (b'plan 2', b'plan 3', b'plan 4', b'plan 2')] \
        == [True, True, False, False]
    assert [repeats.repeated('/events', m) for m in (b'hold', b'go', b'go', b'hold')] \
        == [True, True, False, False]  # the second 'go' is past the end of what was recorded
    assert not repeats.repeated('/state', b'LANDING')  # no history sent: live at once
    assert not repeats.repeated('/state', b'WAYPOINT')
    assert not repeats.repeated('/imu', b'plan 1')  # a topic without history


def test_the_writer_filters_the_last_depth_latched_messages_of_earlier_files(tmp_path):
    messages = small_messages(30)  # /path is offered transient local with depth 10
    first = BagWriter(tmp_path / 'bag')
    _write(first, messages)
    first.close()
    second = BagWriter(tmp_path / 'bag', append=True)
    repeats = second.redelivery_filter()
    paths = [serialize_message(m) for t, _, m, _ in messages if t == '/path']
    assert not repeats.repeated('/path', paths[19])  # older than the publisher's history
    repeats = second.redelivery_filter()
    assert all(repeats.repeated('/path', data) for data in paths[20:])
    imu = [serialize_message(m) for t, _, m, _ in messages if t == '/imu']
    assert not repeats.repeated('/imu', imu[-1])  # volatile topics are never filtered
    second.close()


# -- the recorder process -------------------------------------------------------------------
#: A publisher process: ``/<topic>`` std_msgs/String "<seq> <wall time ns>" every 10 ms.
BEAT_PUBLISHER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    rclpy.init()
    node = Node('beat_publisher')
    publisher = node.create_publisher(String, sys.argv[1], 100)
    sequence = [0]
    def beat():
        publisher.publish(String(data=f'{sequence[0]} {time.time_ns()}'))
        sequence[0] += 1
    node.create_timer(0.01, beat)
    rclpy.spin(node)
''')
#: The recorder's flush period [s] (its default, and the launcher's).
FLUSH_PERIOD_S = 0.5


def _recorder(processes, tmp_path, bag, topics, *, append=False, name='recorder'):
    """The recorder node as the launcher starts it (launcher.recorder_command), on ``topics``."""
    params = tmp_path / f'{name}.yaml'
    params.write_text(yaml.safe_dump({'/recorder': {'ros__parameters': {
        'output': str(bag), 'topics': list(topics), 'append': append}}}))
    return processes.python('-m', 'quad_bag.recorder_node', '--ros-args',
                            '-r', '__node:=recorder', '--params-file', str(params))


def _flushed(bag) -> dict[str, int]:
    """Messages per topic that metadata.yaml says are on disk (0 before the recorder starts)."""
    try:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    except (FileNotFoundError, yaml.YAMLError):
        return {}
    return {t['topic_metadata']['name']: t['message_count']
            for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}


class Beat:
    """A std_msgs/String publisher in the test process: "<seq> <wall time ns>" every 5 ms while
    the executor spins; ``sent`` holds (seq, time ns)."""

    def __init__(self, ros, topic: str) -> None:
        from std_msgs.msg import String

        self.node = ros.node(f'beat_{topic.strip("/")}')
        self.publisher = self.node.create_publisher(String, topic, 1000)
        self.sent: list[tuple[int, int]] = []
        self.running = True
        self._string = String
        self.node.create_timer(0.005, self._beat)

    def _beat(self) -> None:
        if self.running:
            now = time.time_ns()
            self.publisher.publish(self._string(data=f'{len(self.sent)} {now}'))
            self.sent.append((len(self.sent), now))


def _beats(bag, topic: str) -> list[tuple[int, int]]:
    """(seq, publish time ns) of each recorded beat on ``topic``, in bag order."""
    out = []
    for _, _, msg in read_messages(bag, [topic]):
        seq, sent = msg.data.split()
        out.append((int(seq), int(sent)))
    return out


def _unbroken(beats) -> bool:
    return [s for s, _ in beats] == list(range(beats[0][0], beats[0][0] + len(beats)))


def test_the_recorder_outlives_a_killed_publisher_and_a_sigkill_loses_at_most_a_flush(
        tmp_path, processes, ros):
    bag = tmp_path / 'bag'
    recorder = _recorder(processes, tmp_path, bag, ['/beat_a', '/beat_b'])
    beat_b = Beat(ros, '/beat_b')
    publisher = processes.python('-c', BEAT_PUBLISHER, '/beat_a')
    ros.spin_until(lambda: min(_flushed(bag).get(t, 0) for t in ('/beat_a', '/beat_b')) > 50,
                   30.0, 'both topics recorded')

    # a publisher process dies: the recorder keeps recording the other topic
    publisher.signal(signal.SIGKILL)
    assert publisher.wait(10.0) == -signal.SIGKILL
    killed_a_ns = time.time_ns()
    after = _flushed(bag)['/beat_b']
    ros.spin_until(lambda: _flushed(bag)['/beat_b'] > after + 200, 20.0,
                   '/beat_b recorded after the other publisher died')
    assert recorder.process.poll() is None, recorder.output

    # the recorder is killed: everything up to about its last flush is in the bag
    ros.spin_for(1.0)
    kill_ns = time.time_ns()
    recorder.signal(signal.SIGKILL)
    assert recorder.wait(10.0) == -signal.SIGKILL
    beat_b.running = False

    info = bag_info(bag)
    assert info.truncated and 'last complete chunk' in info.truncation_detail
    a, b = _beats(bag, '/beat_a'), _beats(bag, '/beat_b')
    assert _unbroken(a) and _unbroken(b)  # nothing lost but the tail
    assert a[-1][1] > killed_a_ns - 1_000_000_000  # /beat_a up to its publisher's death
    assert b[-1][1] > killed_a_ns  # /beat_b went on after it
    lost_s = (kill_ns - b[-1][1]) / 1e9
    print(f'SIGKILL lost the last {lost_s:.3f} s of /beat_b '
          f'({sum(1 for _, t in beat_b.sent if b[-1][1] < t <= kill_ns)} messages); '
          f'flush period {FLUSH_PERIOD_S} s')
    assert lost_s < FLUSH_PERIOD_S + 1.0  # a flush period, and slack for a loaded machine
    assert {t.name: t.message_count for t in info.topics} == {'/beat_a': len(a),
                                                              '/beat_b': len(b)}
    result = run_quad('bag', 'info', str(bag))
    assert result.returncode == 0 and 'TRUNCATED' in result.stdout, result.stderr


@pytest.mark.slow
def test_a_restarted_recorder_continues_the_bag_without_repeating_latched_history(
        tmp_path, processes, ros):
    from std_msgs.msg import String

    from quad_common.ros.qos import HISTORY_QOS

    bag = tmp_path / 'bag'
    events = ros.node('events').create_publisher(String, '/events', HISTORY_QOS)
    for k in range(5):
        events.publish(String(data=f'event {k}'))
    beat = Beat(ros, '/beat')
    first = _recorder(processes, tmp_path, bag, ['/beat', '/events'], name='first')
    ros.spin_until(lambda: _flushed(bag).get('/events', 0) == 5
                   and _flushed(bag).get('/beat', 0) > 50, 30.0, 'the first recording')
    events.publish(String(data='event 5'))
    ros.spin_until(lambda: _flushed(bag).get('/events', 0) == 6, 10.0, 'event 5 on disk')
    first.signal(signal.SIGKILL)
    assert first.wait(10.0) == -signal.SIGKILL
    events.publish(String(data='event 6'))  # while no recorder runs: in the history only

    second = _recorder(processes, tmp_path, bag, ['/beat', '/events'], append=True,
                       name='second')
    ros.spin_until(lambda: (bag / 'bag_1.mcap').exists() and _flushed(bag).get('/events') == 7,
                   30.0, 'the second recording')
    events.publish(String(data='event 7'))
    ros.spin_until(lambda: _flushed(bag).get('/events') == 8, 10.0, 'event 7 on disk')
    ros.spin_for(0.3)
    beat.running = False
    second.signal(signal.SIGINT)
    assert second.wait(20.0) == 0, second.output
    assert 'continuing a bag of 1 earlier file' in second.output

    info = bag_info(bag)
    assert [(f.path.name, f.truncated) for f in info.files] == [('bag_0.mcap', True),
                                                              ('bag_1.mcap', False)]
    assert [msg.data for _, _, msg in read_messages(bag, ['/events'])] == [
        f'event {k}' for k in range(8)]  # each once, the one sent while down too
    beats = _beats(bag, '/beat')
    seqs = [s for s, _ in beats]
    assert seqs == sorted(set(seqs))  # in order, none twice; a gap while no recorder ran
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap']
    assert meta['message_count'] == info.message_count


#: Starts the recorder as a child whose output it reads, prints the child's pid, relays.
RECORDER_PARENT = textwrap.dedent('''
    import subprocess, sys
    child = subprocess.Popen([sys.executable, '-m', 'quad_bag.recorder_node', '--ros-args',
                              '--params-file', sys.argv[1]],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    print(child.pid, flush=True)
    for line in child.stdout:
        sys.stdout.write(line.decode(errors='replace'))
''')


def test_the_recorder_outlives_its_killed_parent(tmp_path, processes, ros):
    """What a SIGKILL of ``quad fly`` does to its recorder: its output pipe loses its reader;
    it must go on recording (and logging) until it is stopped."""
    bag = tmp_path / 'bag'
    params = tmp_path / 'recorder.yaml'
    params.write_text(yaml.safe_dump({'/recorder': {'ros__parameters': {
        'output': str(bag), 'topics': ['/beat_b', '/beat_c']}}}))
    parent = processes.python('-c', RECORDER_PARENT, str(params))
    pid = int(wait_until(lambda: parent.lines and parent.lines[0], 20.0, what='the pid'))
    try:
        Beat(ros, '/beat_b')
        ros.spin_until(lambda: _flushed(bag).get('/beat_b', 0) > 50, 30.0, 'recording')
        parent.signal(signal.SIGKILL)
        assert parent.wait(10.0) == -signal.SIGKILL
        beat_c = Beat(ros, '/beat_c')  # a new topic: the recorder logs that it subscribes
        ros.spin_until(lambda: _flushed(bag).get('/beat_c', 0) > 100, 30.0,
                       'the new topic recorded after the parent died')
        assert process_alive(pid)
        beat_c.running = False
        os.kill(pid, signal.SIGINT)
        ros.spin_until(lambda: not process_alive(pid), 20.0, 'the recorder to finish')
    finally:
        if process_alive(pid):
            os.kill(pid, signal.SIGKILL)
    info = bag_info(bag)
    assert not info.truncated
    assert _unbroken(_beats(bag, '/beat_c'))
