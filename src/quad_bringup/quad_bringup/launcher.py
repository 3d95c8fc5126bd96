"""Start the nodes of a graph, each in its own process, and stop them all cleanly (ROS-free).

- The recorder (when asked) starts first, and the others only once it has created its bag;
  with ``composed`` it is a node of the composed process instead (``quad_bringup.composed
  --record``), recording the control loop's streams from the process's bus.
- Each line a node prints is echoed as ``[name] line``.
- On SIGINT or SIGTERM (or when ``duration_s`` has passed) every node gets SIGINT, then SIGTERM
  after ``stop_timeout_s``, then SIGKILL; the recorder is stopped last so it records everything.
- Children are in their own session (a terminal's Ctrl-C reaches the launcher only, which stops
  them in order) and get SIGTERM from the kernel if the launcher itself dies (PR_SET_PDEATHSIG),
  so no child outlives it.
- A node marked ``restart`` in the graph that crashes (killed by a signal, or a non-zero exit
  code) is started again with the same command, up to ``MAX_RESTARTS`` times; so is the recorder,
  which then appends the next split file to its bag (``append``). Otherwise a required node that
  exits ends the launch: the others are stopped and the result names it (exit code 1, or 0 if
  that node finished cleanly with code 0).
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TextIO

import yaml

from quad_bag.metadata import METADATA_FILE
from quad_bringup.graph import Graph, NodeSpec, ros_arguments
from quad_common.dds_shm import remove_stale

_PR_SET_PDEATHSIG = 1  # from <sys/prctl.h>
POLL_PERIOD_S = 0.05
RECORDER_READY_TIMEOUT_S = 20.0
KILL_WAIT_S = 3.0
#: Restarts of one node before its crash ends the launch (PX4's and systemd's restart limits
#: serve the same purpose: a node that cannot stay up is a failure, not a flicker).
MAX_RESTARTS = 3


def _die_with_parent() -> None:
    """preexec_fn: SIGTERM this child when the launcher's thread that forked it dies."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def _prioritize(pid: int, priority: int) -> str:
    """Give process ``pid`` (a session leader: it has a scheduling group of its own when the
    kernel groups by session, as here) the niceness ``priority``; returns a note for the log.
    Below 0 needs the right to raise priorities (root, CAP_SYS_NICE): without it, a note."""
    if priority == 0:
        return ''
    try:
        os.setpriority(os.PRIO_PROCESS, pid, priority)
        autogroup = Path(f'/proc/{pid}/autogroup')
        if autogroup.exists():
            autogroup.write_text(str(priority))
    except OSError as exc:
        return f', priority {priority} not set: {exc.strerror}'
    return f', priority {priority}'


@dataclass
class Child:
    """A running node process."""

    name: str
    command: list[str]
    required: bool
    process: subprocess.Popen
    reader: threading.Thread
    restart: bool = False
    priority: int = 0
    restarts: int = 0

    @property
    def pid(self) -> int:
        """Process id."""
        return self.process.pid


@dataclass
class LaunchResult:
    """How a launch ended: ``failed_node`` names the required node that exited, if any."""

    exit_code: int
    failed_node: str = ''
    failed_returncode: int | None = None
    reason: str = ''


def child_environment() -> dict[str, str]:
    """Environment for node processes: unbuffered output, LOCALHOST discovery by default."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
    if not sys.stdout.isatty():
        env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    return env


class Launcher:
    """Runs a graph; see the module docstring. ``run()`` blocks until the launch ends."""

    def __init__(self, graph: Graph, record_dir: str | None = None, composed: bool = False,
                 duration_s: float | None = None, stop_timeout_s: float = 10.0,
                 out: TextIO | None = None, log: Callable[[str], None] | None = None) -> None:
        self.graph = graph
        self.record_dir = record_dir
        self.composed = composed
        self.duration_s = duration_s
        self.stop_timeout_s = stop_timeout_s
        self.out = out or sys.stdout
        self._log = log or (lambda text: print(f'[launch] {text}', file=sys.stderr, flush=True))
        self.children: list[Child] = []
        self._recorder: Child | None = None
        self._stop_requested = threading.Event()
        self._out_lock = threading.Lock()
        self._scratch = Path(tempfile.mkdtemp(prefix='quad_launch_'))

    # -- signals ------------------------------------------------------------------------------
    def request_stop(self, *_: object) -> None:
        """Ask the launch to stop (signal handler, or from another thread)."""
        self._stop_requested.set()

    def _install_signal_handlers(self) -> dict[int, object]:
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, self.request_stop)
        return previous

    # -- processes ----------------------------------------------------------------------------
    def _pump(self, name: str, stream: IO[str]) -> None:
        # keep draining even when our own output is gone (a closed pipe), or the child blocks
        for line in stream:
            with self._out_lock:
                try:
                    self.out.write(f'[{name}] {line.rstrip()}\n')
                    self.out.flush()
                except (BrokenPipeError, ValueError, OSError):
                    pass
        stream.close()

    def _spawn(self, name: str, command: list[str], required: bool,
               restart: bool = False, priority: int = 0) -> Child:
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, env=child_environment(), start_new_session=True,
            preexec_fn=_die_with_parent, errors='replace')
        reader = threading.Thread(target=self._pump, args=(name, process.stdout), daemon=True)
        reader.start()
        child = Child(name, command, required, process, reader, restart, priority)
        self._log(f'started {name} (pid {process.pid})' + _prioritize(process.pid, priority))
        return child

    def node_command(self, spec: NodeSpec) -> list[str]:
        """``python -m package.module --ros-args ...`` for one node."""
        return [sys.executable, '-m', spec.module_path, *ros_arguments(spec, self._scratch)]

    def recorder_command(self, append: bool = False) -> list[str]:
        """The recorder, recording every topic into ``record_dir`` (``append``: into the next
        split file of the bag a dead recorder left there)."""
        params = self._scratch / ('recorder_append.yaml' if append else 'recorder.yaml')
        params.write_text(yaml.safe_dump({'/recorder': {'ros__parameters': {
            'output': str(self.record_dir), 'all_topics': True, 'append': append}}}),
            encoding='utf-8')
        return [sys.executable, '-m', 'quad_bag.recorder_node', '--ros-args',
                '-r', '__node:=recorder', '--params-file', str(params)]

    def composed_command(self) -> list[str]:
        """One process running every node of the graph with one executor (and the recorder,
        recording into ``record_dir`` from the process's bus)."""
        record = ['--record', str(self.record_dir)] if self.record_dir is not None else []
        return [sys.executable, '-m', 'quad_bringup.composed', str(self.graph.path), *record]

    def _wait_for_recorder(self) -> LaunchResult | None:
        assert self._recorder is not None and self.record_dir is not None
        ready = Path(self.record_dir) / METADATA_FILE
        deadline = time.monotonic() + RECORDER_READY_TIMEOUT_S
        while not ready.exists():
            code = self._recorder.process.poll()
            if code is not None:
                return LaunchResult(1, 'recorder', code,
                                    f'the recorder exited with code {code} before recording')
            if self._stop_requested.is_set():
                return LaunchResult(0, reason='stopped before the graph started')
            if time.monotonic() > deadline:
                return LaunchResult(1, 'recorder', None,
                                    f'the recorder did not create {ready} within '
                                    f'{RECORDER_READY_TIMEOUT_S:.0f} s')
            time.sleep(POLL_PERIOD_S)
        return None

    def _start(self) -> LaunchResult | None:
        if self.record_dir is not None and not self.composed:
            self._recorder = self._spawn('recorder', self.recorder_command(), required=True,
                                         restart=True)
            failure = self._wait_for_recorder()
            if failure is not None:
                return failure
        if self.composed:
            self.children.append(self._spawn('composed', self.composed_command(), True))
        else:
            for spec in self.graph.nodes:
                self.children.append(self._spawn(spec.name, self.node_command(spec),
                                                 spec.required, spec.restart, spec.priority))
        return None

    def _restarted(self, child: Child, code: int) -> bool:
        """Start a crashed restartable node again (True), unless it has used its restarts."""
        if not child.restart or code == 0 or child.restarts >= MAX_RESTARTS \
                or self._stop_requested.is_set():
            return False
        how = f'killed by signal {-code}' if code < 0 else f'exited with code {code}'
        self._log(f'{child.name} {how}: restarting it ({child.restarts + 1} of {MAX_RESTARTS})')
        child.reader.join(timeout=2.0)
        command = self.recorder_command(append=True) if child is self._recorder \
            else child.command
        new = self._spawn(child.name, command, child.required, restart=True,
                          priority=child.priority)
        new.restarts = child.restarts + 1
        if child is self._recorder:
            self._recorder = new
        else:
            self.children[self.children.index(child)] = new
        return True

    def _supervise(self) -> LaunchResult:
        deadline = None if self.duration_s is None else time.monotonic() + self.duration_s
        exited: set[str] = set()
        while not self._stop_requested.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                self._log(f'duration of {self.duration_s:g} s reached')
                return LaunchResult(0, reason='duration reached')
            for child in self.children + ([self._recorder] if self._recorder else []):
                code = child.process.poll()
                if code is None or child.name in exited:
                    continue
                if self._restarted(child, code):
                    continue
                exited.add(child.name)
                if child.required and code == 0:
                    self._log(f'required node {child.name} finished')
                    return LaunchResult(0, reason=f"required node '{child.name}' finished")
                if child.required:
                    self._log(f'required node {child.name} exited with code {code}')
                    return LaunchResult(1, child.name, code,
                                        f"required node '{child.name}' exited with code {code}")
                self._log(f'node {child.name} exited with code {code}')
            if all(c.process.poll() is not None for c in self.children):
                return LaunchResult(0, reason='every node exited')
            time.sleep(POLL_PERIOD_S)
        return LaunchResult(0, reason='stop requested')

    def _stop_group(self, children: list[Child]) -> None:
        running = [c for c in children if c.process.poll() is None]
        for sig, wait_s in ((signal.SIGINT, self.stop_timeout_s),
                            (signal.SIGTERM, self.stop_timeout_s), (signal.SIGKILL, KILL_WAIT_S)):
            if not running:
                break
            for child in running:
                if sig != signal.SIGINT:
                    self._log(f'{child.name} still running: sending {sig.name}')
                try:
                    child.process.send_signal(sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait_s
            while running and time.monotonic() < deadline:
                running = [c for c in running if c.process.poll() is None]
                time.sleep(POLL_PERIOD_S)
        for child in children:
            child.process.wait()
            child.reader.join(timeout=2.0)

    def stop(self) -> None:
        """Stop every node (in reverse start order), then the recorder."""
        self._stop_group(list(reversed(self.children)))
        if self._recorder is not None:
            self._stop_group([self._recorder])

    def run(self) -> LaunchResult:
        """Start the graph, supervise it until it ends, stop everything, return the result."""
        removed = remove_stale()  # left by killed processes: they push Fast DDS onto UDP
        if removed:
            self._log(f'removed {removed} stale Fast DDS shared-memory files from /dev/shm')
        previous = self._install_signal_handlers()
        try:
            result = self._start() or self._supervise()
        finally:
            self.stop()
            for sig, handler in previous.items():
                signal.signal(sig, handler)  # type: ignore[arg-type]
            for file in self._scratch.glob('*'):
                file.unlink()
            self._scratch.rmdir()
        for child in self.children + ([self._recorder] if self._recorder else []):
            if child.process.returncode not in (0, None) and child.name != result.failed_node:
                self._log(f'{child.name} ended with code {child.process.returncode}')
        return result
