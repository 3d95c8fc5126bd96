"""Test harness shared by every test of the stack.

Before anything imports rclpy, each test process (each xdist worker) gets its own ROS domain id
in 1-101, LOCALHOST discovery and a temporary ROS_LOG_DIR; subprocesses inherit them, so tests in
parallel workers never see each other's nodes.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest


def _domain_id() -> int:
    if os.environ.get('QUAD_TEST_DOMAIN_ID'):
        return int(os.environ['QUAD_TEST_DOMAIN_ID'])
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    index = int(worker[2:]) if worker.startswith('gw') and worker[2:].isdigit() else 0
    run = os.environ.get('PYTEST_XDIST_TESTRUNUID') or str(os.getpid())
    base = int(hashlib.sha256(run.encode()).hexdigest()[:8], 16)
    return 1 + (base + index) % 101  # 1-101: docs/references.md, "ROS 2"


os.environ['ROS_DOMAIN_ID'] = str(_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='quad_test_roslog_')
os.environ['RCUTILS_COLORIZED_OUTPUT'] = '0'

sys.path.insert(0, str(Path(__file__).parent))

from harness import ProcessGroup, RosHarness  # noqa: E402  (after the environment is set)


@pytest.fixture
def ros():
    """A fresh rclpy context with its executor; every node made through it dies at teardown."""
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def processes():
    """Start background processes; whatever still runs at teardown is stopped (SIGINT, SIGKILL)."""
    group = ProcessGroup()
    try:
        yield group
    finally:
        group.close()


@pytest.fixture(autouse=True)
def _machine_share(request, tmp_path_factory):
    """Tests marked ``exclusive`` (a CPU hog on both cores) run with nothing else: every test
    holds a shared lock on one file of the session (shared by the xdist workers), an exclusive
    one takes it alone. A turnstile lock in front keeps the exclusive one from waiting forever
    behind the shared ones that keep coming."""
    import fcntl

    root = tmp_path_factory.getbasetemp().parent  # the session's, above each worker's
    exclusive = request.node.get_closest_marker('exclusive') is not None
    with open(root / 'machine.lock', 'a') as lock, open(root / 'turnstile.lock', 'a') as turn:
        fcntl.flock(turn, fcntl.LOCK_EX)
        fcntl.flock(lock, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        if not exclusive:
            fcntl.flock(turn, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            fcntl.flock(turn, fcntl.LOCK_UN)


@pytest.fixture(scope='session', autouse=True)
def _clean_shared_memory():
    """A SIGKILLed node leaves Fast DDS files in /dev/shm (docs/references.md, "ROS 2")."""
    yield
    fastdds = Path(sys.executable).parent / 'fastdds'
    if fastdds.exists():
        subprocess.run([str(fastdds), 'shm', 'clean'], capture_output=True, timeout=60,
                       check=False)
    from quad_common.dds_shm import remove_stale

    remove_stale()  # what shm clean leaves: ports without a lock file, port semaphores
    shutil.rmtree(os.environ['ROS_LOG_DIR'], ignore_errors=True)
