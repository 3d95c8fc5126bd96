"""quad launch: nodes in their own processes, prefixed output, clean stop, failures named."""
from __future__ import annotations

import re
import signal
import subprocess
import textwrap
import time

import pytest

from harness import PYTHON, process_alive, wait_until
from quad_bag import bag_info

GRAPH = """
nodes:
  - name: traffic
    package: quad_bringup
    module: traffic_node
    parameters: [{{rate_hz: 50.0}}]
    remappings: {{demo/imu: {marker}/imu}}
  - name: monitor
    package: quad_bringup
    module: monitor_node
    parameters: [{{report_period_s: 0.2, topics: ['{marker}/imu:sensor_msgs/msg/Imu']}}]
    required: false
"""


def _graph(tmp_path, marker: str = 'launch_test'):
    path = tmp_path / 'graph.yaml'
    path.write_text(textwrap.dedent(GRAPH.format(marker=marker)))
    return path


def _pids(launcher) -> dict[str, int]:
    return {m.group(1): int(m.group(2)) for m in
            re.finditer(r'\[launch\] started (\w+) \(pid (\d+)\)', launcher.output)}


def _monitor_counts(launcher) -> bool:
    # the monitor, remapped in the graph, sees the traffic node's messages
    return re.search(r'\[monitor\]: /launch_test/imu [1-9]\d* ', launcher.output) is not None


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_every_node_and_leaves_no_child(tmp_path, processes, sig):
    launcher = processes.quad('launch', str(_graph(tmp_path)))
    wait_until(lambda: _monitor_counts(launcher), 30.0, what='the monitor to count messages')
    pids = _pids(launcher)
    assert set(pids) == {'traffic', 'monitor'}
    assert all(process_alive(pid) for pid in pids.values())
    launcher.signal(sig)
    assert launcher.wait(30.0) == 0, launcher.output
    assert not [name for name, pid in pids.items() if process_alive(pid)]
    # every line a node printed carries its name
    node_lines = [line for line in launcher.lines if not line.startswith('[launch]')]
    assert node_lines and all(re.match(r'\[(traffic|monitor)\] ', line) for line in node_lines)


def test_a_dead_required_node_fails_the_launch_and_names_it(tmp_path, processes):
    launcher = processes.quad('launch', str(_graph(tmp_path)))
    wait_until(lambda: _monitor_counts(launcher), 30.0, what='the monitor to count messages')
    pids = _pids(launcher)
    import os
    os.kill(pids['traffic'], signal.SIGKILL)
    assert launcher.wait(30.0) == 1
    assert "required node 'traffic' exited with code -9" in launcher.output
    assert not process_alive(pids['monitor'])


@pytest.mark.slow
def test_an_optional_node_may_die(tmp_path, processes):
    launcher = processes.quad('launch', str(_graph(tmp_path)), '--duration', '6')
    wait_until(lambda: _monitor_counts(launcher), 30.0, what='the monitor to count messages')
    pids = _pids(launcher)
    import os
    os.kill(pids['monitor'], signal.SIGKILL)
    wait_until(lambda: 'node monitor exited with code -9' in launcher.output, 10.0,
               what='the launcher to notice')
    assert process_alive(pids['traffic'])
    assert launcher.wait(30.0) == 0, launcher.output


def test_children_die_with_a_killed_launcher(tmp_path, processes):
    launcher = processes.quad('launch', str(_graph(tmp_path)))
    wait_until(lambda: len(_pids(launcher)) == 2, 30.0, what='both nodes to start')
    pids = _pids(launcher)
    launcher.signal(signal.SIGKILL)
    launcher.wait(10.0)
    wait_until(lambda: not any(process_alive(p) for p in pids.values()), 15.0,
               what='the orphaned nodes to end')


@pytest.mark.slow
@pytest.mark.parametrize('composed', [False, True])
def test_recorded_launch_in_either_mode(tmp_path, processes, composed):
    # the traffic node waits for a subscriber on each topic, publishes 3 s at 50 Hz and
    # finishes, which (being required) ends the launch cleanly
    graph = tmp_path / 'graph.yaml'
    graph.write_text(_graph(tmp_path).read_text().replace(
        '{rate_hz: 50.0}', '{rate_hz: 50.0, duration_s: 3.0, min_subscribers: 1}'))
    bag = tmp_path / 'bag'
    args = ['launch', str(graph), '--record', str(bag)]
    launcher = processes.quad(*args, *(['--composed'] if composed else []))
    assert launcher.wait(60.0) == 0, launcher.output
    started = re.findall(r'\[launch\] started (\w+)', launcher.output)
    # composed: the recorder is a node of the composed process
    assert started == (['composed'] if composed else ['recorder', 'traffic', 'monitor'])
    info = bag_info(bag)
    assert not info.truncated
    counts = {t.name: t.message_count for t in info.topics}
    # only the recorder subscribes to these, so none was published before it listened
    for topic in ('/demo/odom', '/demo/path', '/demo/points'):
        assert counts[topic] == 150, topic
    # the monitor may have been the first subscriber of the remapped topic
    assert 0 < counts['/launch_test/imu'] <= 150


def test_a_process_that_cannot_stop_exits_at_its_deadline():
    # a node orphaned by a SIGKILLed launcher gets SIGTERM and nobody kills it if it hangs
    # in its shutdown: after STOP_DEADLINE_S it exits by itself, with EXIT_STUCK
    code = ('import threading, time\n'
            'import quad_common.ros.node_main as m\n'
            'm.STOP_DEADLINE_S = 0.3\n'
            'stop = threading.Event()\n'
            'm.stop_with_deadline(stop)\n'
            'm.stop_with_deadline(stop)  # a second signal: one deadline\n'
            'assert stop.is_set()\n'
            'time.sleep(30)  # a hung shutdown\n')
    start = time.monotonic()
    done = subprocess.run([PYTHON, '-c', code], capture_output=True, text=True, timeout=20)
    assert done.returncode == 124, done.stderr[-2000:]
    assert time.monotonic() - start < 10.0
