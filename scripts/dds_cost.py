"""What one message costs between rclpy processes on this machine, the floor under the
multi-process lockstep graph. Prints one JSON document.

    .venv/bin/python scripts/dds_cost.py [--messages N] [--subscribers K]

Measured, with the stack's executor (rclpy's EventsExecutor) and its QoS (reliable, keep
last 100), the messages serialized Odometry taken raw as the graph's nodes take them:

- ``subscriber_cpu_us_per_message``: CPU time of each of K processes that take a 500 Hz
  stream and do nothing with it (the mission, planner and scan on ``/odom`` and ground
  truth);
- ``publisher_cpu_us_per_subscriber``: the publishing process's CPU per message and
  subscriber, its sleep's cost subtracted;
- ``round_trip_us``: a ping-pong between two processes (each answers the other's message at
  once), the wall time of one round trip: one lockstep hop each way.

Run it on an otherwise idle machine on a free ROS domain (it uses ``ROS_DOMAIN_ID``, default
the process's id modulo 100, plus one).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

PERIOD_S = 0.002  # the control period: a 500 Hz stream
WARMUP = 100


def _node(name: str):  # noqa: ANN202 - rclpy types stay inside the child processes
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node(name)
    executor = EventsExecutor()
    executor.add_node(node)
    return node, executor, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _odometry_bytes() -> bytes:
    from quad_common.ros.conversions import odometry_bytes

    return odometry_bytes(0, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0], [0.0] * 3, [0.0] * 3)


def child_subscriber() -> None:
    """Take ``odom`` raw until SIGINT; print the CPU per message after the warm-up."""
    from nav_msgs.msg import Odometry

    node, executor, qos = _node(f'cost_sub_{os.getpid()}')
    count = [0]
    start: list[float] = []

    def take(_data: bytes) -> None:
        count[0] += 1
        if count[0] == WARMUP:
            start.append(time.process_time())

    node.create_subscription(Odometry, 'odom', take, qos, raw=True)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    taken = count[0] - WARMUP
    cpu = (time.process_time() - start[0]) / taken * 1e6 if start and taken > 0 else -1.0
    print(json.dumps({'messages': count[0], 'cpu_us': cpu}), flush=True)


def child_publisher(subscribers: int, messages: int) -> None:
    """Publish ``messages`` at 500 Hz once ``subscribers`` listen; print the CPU per message."""
    from nav_msgs.msg import Odometry

    node, _, qos = _node('cost_pub')
    pub = node.create_publisher(Odometry, 'odom', qos)
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < subscribers and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # matched both ways
    data = _odometry_bytes()
    for _ in range(WARMUP):
        pub.publish(data)
        time.sleep(PERIOD_S)
    t0 = time.process_time()
    for _ in range(messages):
        time.sleep(PERIOD_S)
    sleep_cpu = (time.process_time() - t0) / messages
    t0 = time.process_time()
    for _ in range(messages):
        pub.publish(data)
        time.sleep(PERIOD_S)
    cpu = (time.process_time() - t0) / messages - sleep_cpu
    time.sleep(0.5)  # the last messages reach the subscribers
    print(json.dumps({'cpu_us': cpu * 1e6}), flush=True)


def child_ping(role: str, messages: int) -> None:
    """``pong`` answers every ``ping`` at once; ``ping`` times ``messages`` round trips."""
    from nav_msgs.msg import Odometry

    node, executor, qos = _node(f'cost_{role}')
    out, into = ('pong', 'ping') if role == 'pong' else ('ping', 'pong')
    pub = node.create_publisher(Odometry, out, qos)
    data = _odometry_bytes()
    state = {'n': 0, 't0': 0.0, 'done': False}

    def answer(received: bytes) -> None:
        if role == 'pong':
            pub.publish(received)
            return
        state['n'] += 1
        if state['n'] == WARMUP:
            state['t0'] = time.perf_counter()
        if state['n'] >= WARMUP + messages:
            state['done'] = True
            return
        pub.publish(data)

    node.create_subscription(Odometry, into, answer, qos, raw=True)
    stop: list[int] = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    if role == 'ping':
        deadline = time.monotonic() + 30.0
        while (pub.get_subscription_count() == 0 or node.count_publishers(into) == 0) and \
                time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        pub.publish(data)
    while not stop and not state['done']:
        executor.spin_once(timeout_sec=0.1)
    if role == 'ping':
        wall = (time.perf_counter() - state['t0']) / messages * 1e6
        print(json.dumps({'round_trip_us': wall}), flush=True)


def _spawn(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, __file__, '--child', *args],
                            stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen, timeout_s: float) -> dict:
    out, _ = proc.communicate(timeout=timeout_s)
    lines = [line for line in out.splitlines() if line.startswith('{')]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f'a measuring process failed (exit {proc.returncode}): {out[-500:]}')
    return json.loads(lines[-1])


def measure(messages: int, subscribers: int) -> dict:
    """Spawn the processes and collect their numbers."""
    timeout_s = 60.0 + messages * PERIOD_S * 4
    subs = [_spawn('sub') for _ in range(subscribers)]
    time.sleep(0.5)
    publisher = _spawn('pub', str(subscribers), str(messages))
    published = _result(publisher, timeout_s)
    for proc in subs:
        proc.send_signal(signal.SIGINT)
    taken = [_result(proc, 30.0) for proc in subs]
    pong = _spawn('pong', str(messages))
    ping = _spawn('ping', str(messages))
    trip = _result(ping, timeout_s)
    pong.send_signal(signal.SIGINT)
    pong.communicate(timeout=30.0)
    return {
        'benchmark': 'dds_cost', 'messages': messages, 'subscribers': subscribers,
        'python': platform.python_version(), 'machine': platform.machine(),
        'subscriber_cpu_us_per_message': [round(t['cpu_us'], 1) for t in taken],
        'subscriber_messages': [t['messages'] for t in taken],
        'publisher_cpu_us_per_message': round(published['cpu_us'], 1),
        'publisher_cpu_us_per_subscriber': round(published['cpu_us'] / subscribers, 1),
        'round_trip_us': round(trip['round_trip_us'], 1),
    }


def main() -> int:
    """Entry point: the JSON document on stdout."""
    if len(sys.argv) > 1 and sys.argv[1] == '--child':
        role, rest = sys.argv[2], sys.argv[3:]
        if role == 'sub':
            child_subscriber()
        elif role == 'pub':
            child_publisher(int(rest[0]), int(rest[1]))
        else:
            child_ping(role, int(rest[0]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=3000, help='messages timed (3000)')
    parser.add_argument('--subscribers', type=int, default=3, help='passive subscribers (3)')
    args = parser.parse_args()
    if args.messages < 100 or args.subscribers < 1:
        parser.error('--messages at least 100, --subscribers at least 1')
    os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_LOG_DIR', tempfile.mkdtemp(prefix='dds_cost_log_'))
    print(json.dumps(measure(args.messages, args.subscribers), indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
