"""Fault injector node: kills a node of the launch at a simulated time (``node-crash:NAME@T``),
or overloads the machine for a while (``cpu-hog@T:D``).

It takes the ``faults`` of the flight (quad_sim.faults specs; ``node-crash`` and ``cpu-hog``
act here). A CPU hog starts ``HOGS_PER_CORE`` busy processes per core at nice ``HOG_NICE``
(above the graph's priority where the user may raise it, as root; else at the graph's) when
``/clock`` reaches its start, and stops them at its end (they also die with this node). A
crash: when ``/clock`` reaches its time, SIGKILL to the process of node NAME: a
process started by the same launcher (the same parent process) whose command line names it
(``__node:=NAME``; the recorder's too). The crash goes out on ``faults`` (level WARN, then OK
at the next clock: a crash is an instant). The launcher restarts nodes marked ``restart``.

Lockstep (``lockstep: true``): it reports on ``lockstep/fault_injector`` the instant before its
next crash, so the simulator stops exactly at the crash's time until the kill is done, and
every run kills at the same simulated time. After the last crash it reports the end of time.
A crash whose node is not found (already dead, a typo) is logged and reported all the same.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from quad_common.ros.cdr import clock_cdr, decode_stamp
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.qos import HISTORY_QOS, SENSOR_QOS
from quad_sim.conversions import fault_status_msgs
from quad_sim.faults import INJECTOR_KINDS, FaultSchedule, FaultSpecError, parse_faults

#: The lockstep report after the last crash: the largest time a Clock holds [ns].
END_OF_TIME_NS = (2 ** 31 - 1) * 1_000_000_000
#: Busy processes a CPU hog starts per core, and their niceness (negative: before the graph).
HOGS_PER_CORE = 2
HOG_NICE = -10
#: What each hog runs: a busy loop in a session of its own at HOG_NICE if it may (the
#: scheduler shares the CPU between sessions first when autogroups are on, as on most Linux
#: desktops and here: the session's autogroup gets the niceness too), ended by SIGKILL (or
#: its parent's death, PR_SET_PDEATHSIG).
HOG_CODE = f'''import ctypes, os, signal
ctypes.CDLL(None).prctl(1, signal.SIGKILL)
os.setsid()
for set_nice in (lambda: open('/proc/self/autogroup', 'w').write('{HOG_NICE}'),
                 lambda: os.nice({HOG_NICE})):
    try:
        set_nice()
    except OSError:
        pass
while True:
    pass
'''


def sibling_pids(name: str, parent: int | None = None) -> list[int]:
    """Processes whose parent is ``parent`` (default: this process's parent, the launcher)
    and whose command line carries ``__node:=name``."""
    parent = os.getppid() if parent is None else parent
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / 'stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            args = (entry / 'cmdline').read_bytes().split(b'\0')
        except (OSError, ValueError, IndexError):
            continue  # gone meanwhile, or not ours to read
        if ppid == parent and f'__node:={name}'.encode() in args:
            found.append(int(entry.name))
    return found


class FaultInjectorNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'fault_injector')
        super().__init__(**kwargs)
        specs = self.declare_parameter('faults', Parameter.Type.STRING_ARRAY,
                                       ParameterDescriptor(
            description='faults of the flight, KIND@T[:DURATION] each; node-crash:NAME@T acts '
                        'here')).value or []
        self.lockstep = self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='report on lockstep/fault_injector so the sim stops at each crash '
                        'time')).value
        try:
            self.schedule = FaultSchedule(parse_faults(specs), INJECTOR_KINDS)
        except FaultSpecError as exc:
            raise ValueError(f'fault_injector: {exc}') from exc
        self.pending = sorted(f.start_ns for f in self.schedule.faults)
        self.hogs: list[subprocess.Popen] = []
        self.pub_faults = self.create_publisher(DiagnosticArray, 'faults', HISTORY_QOS)
        self.pub_ack = StreamPublisher(self, Clock, 'lockstep/fault_injector', SENSOR_QOS)
        stream_subscription(self, Clock, '/clock', self._on_clock, SENSOR_QOS)
        self._report()  # lost if the sim is not matched yet: every clock repeats it

    def _report(self) -> None:
        """Lockstep: the instant before the next crash (or the end of time)."""
        if not self.lockstep:
            return
        done = self.pending[0] - 1 if self.pending else END_OF_TIME_NS
        self.pub_ack.publish(clock_cdr(max(done, 0)))

    def _on_clock(self, data: bytes) -> None:
        try:
            t_ns = decode_stamp(data)
        except ValueError as exc:
            self.get_logger().warn(f'/clock ignored: {exc}', throttle_duration_sec=1.0)
            return
        changes = self.schedule.step(t_ns)
        for change in changes:
            if change.fault.kind == 'cpu-hog':
                self._hog(change.active, t_ns)
            elif change.active:
                self._crash(change.fault.target, t_ns)
        for msg in fault_status_msgs(changes, self.get_name()):
            self.pub_faults.publish(msg)
        self.pending = [t for t in self.pending if t > t_ns]
        self._report()  # also answers the sim's repeated clock while it waits

    def _hog(self, start: bool, t_ns: int) -> None:
        """Start (``start``) or stop the CPU hog's busy processes."""
        if start and not self.hogs:
            count = HOGS_PER_CORE * (os.cpu_count() or 1)
            self.hogs = [subprocess.Popen([sys.executable, '-c', HOG_CODE],
                                          stdin=subprocess.DEVNULL) for _ in range(count)]
            self.get_logger().warn(f'cpu-hog at {t_ns / 1e9:.3f} s: {count} busy processes '
                                   f'at nice {HOG_NICE}')
        elif not start:
            self._stop_hogs()
            self.get_logger().warn(f'cpu-hog ended at {t_ns / 1e9:.3f} s')

    def _stop_hogs(self) -> None:
        for hog in self.hogs:
            hog.kill()
            hog.wait()
        self.hogs = []

    def destroy_node(self) -> None:
        """Stop any hog, then destroy the node."""
        self._stop_hogs()
        super().destroy_node()

    def _crash(self, name: str, t_ns: int) -> None:
        pids = sibling_pids(name)
        if not pids:
            self.get_logger().error(f'node-crash at {t_ns / 1e9:.3f} s: no process of node '
                                    f'{name!r} in this launch')
            return
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                continue
            self.get_logger().warn(f'node-crash at {t_ns / 1e9:.3f} s: SIGKILL to {name} '
                                   f'(pid {pid})')


NODE_CLASS = FaultInjectorNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_fault_injector``."""
    return run_node(FaultInjectorNode, __doc__.splitlines()[0], argv,
                    prog='quad_fault_injector')


if __name__ == '__main__':
    raise SystemExit(main())
