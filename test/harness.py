"""Helpers for tests: rclpy contexts, background processes, waiting on conditions."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: The project's own interpreter (never another venv's: docs/references.md, "ROS 2").
PYTHON = sys.executable


def poll(predicate: Callable[[], Any], timeout_s: float, step: Callable[[], None],
         what: str) -> Any:
    """Call ``step`` until ``predicate`` returns something truthy; fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s:g} s waiting for {what}')
        step()


def wait_until(predicate: Callable[[], Any], timeout_s: float, interval_s: float = 0.02,
               what: str = 'condition') -> Any:
    """Poll ``predicate`` until it returns something truthy; fail the test after ``timeout_s``."""
    return poll(predicate, timeout_s, lambda: time.sleep(interval_s), what)


class RosHarness:
    """One rclpy context and executor; nodes created with ``node()`` are destroyed at close."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Any] = []

    def node(self, name: str, node_class: Any = None, **kwargs: Any) -> Any:
        """Create a node (an rclpy Node, or ``node_class``) in this context and executor."""
        from rclpy.node import Node

        node = (node_class or Node)(node_name=name, context=self.context, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], Any], timeout_s: float,
                   what: str = 'condition') -> Any:
        """Spin the executor until ``predicate`` holds; fail the test after ``timeout_s``."""
        return poll(predicate, timeout_s, lambda: self.executor.spin_once(timeout_sec=0.01), what)

    def spin_for(self, seconds: float) -> None:
        """Spin for a bounded time: to let messages in flight arrive, or to observe that
        nothing happens."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        """Destroy every node, then the executor and the context, in that order (a node left
        past its context's shutdown can hang the process)."""
        import rclpy

        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


class Proc:
    """A background process whose output (stdout and stderr merged) is collected."""

    def __init__(self, args: Sequence[str], cwd: str | os.PathLike[str] | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.args = list(args)
        self.process = subprocess.Popen(
            self.args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=cwd,
            env={**os.environ, 'PYTHONUNBUFFERED': '1', **(env or {})}, errors='replace')
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip('\n'))

    @property
    def pid(self) -> int:
        """Process id."""
        return self.process.pid

    @property
    def output(self) -> str:
        """Everything printed so far."""
        return '\n'.join(self.lines)

    def wait(self, timeout_s: float) -> int:
        """Wait for the process to end; fail the test (showing its output) after ``timeout_s``."""
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'{self.args} still running after {timeout_s:g} s; '
                                 f'output:\n{self.output}') from None
        self._reader.join(timeout=5)
        return code

    def signal(self, sig: int) -> None:
        """Send a signal if the process still runs."""
        if self.process.poll() is None:
            self.process.send_signal(sig)

    def stop(self) -> None:
        """SIGINT, then SIGKILL after 10 s."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(timeout=5)


class ProcessGroup:
    """Processes started by one test."""

    def __init__(self) -> None:
        self.procs: list[Proc] = []

    def start(self, args: Sequence[str], **kwargs: Any) -> Proc:
        """Start a process (see Proc)."""
        proc = Proc(args, **kwargs)
        self.procs.append(proc)
        return proc

    def python(self, *args: str, **kwargs: Any) -> Proc:
        """Start ``python ARGS...`` with the project's interpreter."""
        return self.start([PYTHON, *args], **kwargs)

    def quad(self, *args: str, **kwargs: Any) -> Proc:
        """Start the ``quad`` command."""
        return self.python('-m', 'quad_bringup', *args, **kwargs)

    def close(self) -> None:
        """Stop every process still running."""
        for proc in reversed(self.procs):
            proc.stop()


def run_quad(*args: str, timeout_s: float = 60.0, cwd: str | os.PathLike[str] | None = None,
             ) -> subprocess.CompletedProcess:
    """Run ``quad ARGS`` to completion and return its result (text stdout and stderr)."""
    return subprocess.run([PYTHON, '-m', 'quad_bringup', *args], capture_output=True,
                          text=True, timeout=timeout_s, cwd=cwd, stdin=subprocess.DEVNULL)


def process_alive(pid: int) -> bool:
    """True if ``pid`` is a live (not zombie) process."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
    return state != 'Z'


def replay_ekf_inputs(ros: RosHarness, ekf: Any, inputs: Sequence[tuple[str, Any]],
                      timeout_s: float = 30.0) -> dict[int, Any]:
    """Feed a bag's EKF inputs into an EKF node in ``ros`` and return its ``odom`` messages by
    stamp [ns].

    ``inputs`` are (bag topic, message) of ``/imu/data``, ``/gps/fix``, ``/gps/vel``,
    ``/magnetic_field`` and ``/air_pressure`` (``/clock`` entries are ignored: the node orders
    its inputs by the IMU
    samples). They go out in stamp order (IMU first within a stamp), and before each IMU
    sample that follows another sensor's message the test spins until the node has taken
    everything sent, as the simulator's lockstep guarantees in flight: so the node applies
    them in stamp order whatever the order of delivery between topics, and no keep-last queue
    overflows. It watches the node's ``received`` and ``published``
    (quad_estimation.ekf_node.EkfNode).
    """
    from geometry_msgs.msg import TwistWithCovarianceStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

    from quad_common.ros.conversions import time_ns
    from quad_common.ros.qos import SENSOR_QOS

    topics = {'/imu/data': ('imu/data', Imu), '/gps/fix': ('gps/fix', NavSatFix),
              '/gps/vel': ('gps/vel', TwistWithCovarianceStamped),
              '/magnetic_field': ('magnetic_field', MagneticField),
              '/air_pressure': ('air_pressure', FluidPressure)}
    probe = ros.node('ekf_replay_probe')
    estimates: dict[int, Any] = {}
    probe.create_subscription(
        Odometry, 'odom', lambda m: estimates.__setitem__(time_ns(m.header.stamp), m),
        SENSOR_QOS)
    publishers = {topic: probe.create_publisher(cls, name, SENSOR_QOS)
                  for topic, (name, cls) in topics.items()}
    ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers.values())
                   and probe.count_publishers('odom') > 0, 10.0, 'the ekf node')
    sensors, seen = [], set()
    for k, (topic, msg) in enumerate(inputs):
        key = (topic, time_ns(msg.header.stamp)) if topic in topics else None
        if key is not None and key not in seen:  # a repeat (the sim's heartbeat) once
            seen.add(key)
            sensors.append((key[1], topic != '/imu/data', k, topic, msg))
    sensors.sort(key=lambda item: item[:3])
    sent, other_pending, last_wait = ekf.received, False, ekf.received
    for stamp, _, _, topic, msg in sensors:
        if topic == '/imu/data' and other_pending or sent - last_wait >= 50:
            ros.spin_until(lambda n=sent: ekf.received >= n, timeout_s,
                           f'the ekf node to take the inputs up to {stamp / 1e9:.3f} s')
            other_pending, last_wait = False, sent
        publishers[topic].publish(msg)
        sent += 1
        other_pending = other_pending or topic != '/imu/data'
    ros.spin_until(lambda: ekf.received >= sent and len(estimates) >= ekf.published,
                   timeout_s, 'the last estimates')
    ros.executor.remove_node(probe)
    ros.nodes.remove(probe)
    probe.destroy_node()
    return estimates
