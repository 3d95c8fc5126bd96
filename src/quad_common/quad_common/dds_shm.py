"""Fast DDS shared-memory files that no process uses any more (ROS-free; Linux ``/proc``).

Fast DDS's shared-memory transport keeps its segments, ports and their semaphores as files in
``/dev/shm`` (``fastrtps_*``, ``sem.fastrtps_*``). A process that dies without cleaning up (a
SIGKILL, or the launcher's last resort) leaves them behind, and ``fastdds shm clean`` does not
remove every kind: ports without a lock file and the port semaphores stay. Enough of them
and a new participant fails to open its port ("open_and_lock_file failed") and falls back to
UDP: on the 2-core sandbox a round trip between two nodes then took 897 us instead of
343 us, without any error besides that log line.

``stale_files`` lists the files that belong to this user and that no process has open or
mapped (every process whose ``/proc/<pid>/maps`` and ``fd`` this user may read is checked; a
file in use by a process this user cannot inspect belongs to another user, and such files
are never listed). ``remove_stale`` deletes them; the launcher calls it before it starts a
graph.
"""
from __future__ import annotations

import os
from pathlib import Path

SHM_DIR = Path('/dev/shm')
PREFIXES = ('fastrtps_', 'sem.fastrtps_')


def _in_use(shm_dir: Path) -> set[str]:
    """Names of files in ``shm_dir`` that a readable process has open or mapped."""
    used: set[str] = set()  # the owners (``_owner``) of every file open or mapped
    prefix = str(shm_dir) + '/'
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            with open(f'/proc/{pid}/maps', encoding='utf-8', errors='replace') as maps:
                for line in maps:
                    at = line.find(prefix)
                    if at >= 0:
                        used.add(_owner(line[at + len(prefix):].split(' ')[0].rstrip('\n')))
            for fd in os.listdir(f'/proc/{pid}/fd'):
                target = os.readlink(f'/proc/{pid}/fd/{fd}')
                if target.startswith(prefix):
                    used.add(_owner(target[len(prefix):]))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return used


def stale_files(shm_dir: Path = SHM_DIR) -> list[Path]:
    """This user's Fast DDS files in ``shm_dir`` that no process uses (sorted)."""
    if not shm_dir.is_dir():
        return []
    uid = os.getuid()
    candidates = []
    for path in shm_dir.iterdir():
        if not path.name.startswith(PREFIXES):
            continue
        try:
            if path.stat().st_uid == uid:
                candidates.append(path)
        except OSError:
            continue
    if not candidates:
        return []
    used = _in_use(shm_dir)
    return sorted(p for p in candidates if _owner(p.name) not in used)


def _owner(name: str) -> str:
    """The segment or port file a file goes with: a lock file (``_el``) and a port's
    semaphore (``sem.<port>_mutex``, opened only while a message is written) are in use as
    long as it is."""
    if name.startswith('sem.') and name.endswith('_mutex'):
        return name[len('sem.'):-len('_mutex')]
    return name.removesuffix('_el')


def remove_stale(shm_dir: Path = SHM_DIR) -> int:
    """Delete ``stale_files``; returns how many were removed."""
    removed = 0
    for path in stale_files(shm_dir):
        try:
            path.unlink()
            removed += 1
        except OSError:
            continue
    return removed
