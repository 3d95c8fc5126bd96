"""quad_common.dds_shm: the Fast DDS files a killed process left are found and removed, never
the files of a live participant."""
from __future__ import annotations

import mmap
import os
import subprocess
from pathlib import Path

from harness import PYTHON
from quad_common.dds_shm import SHM_DIR, remove_stale, stale_files


def test_files_nobody_uses_are_stale_and_removed_the_used_ones_kept(tmp_path):
    # tmp_path stands for /dev/shm: what counts is whether a process has the file open
    names = ('fastrtps_port41234', 'fastrtps_port41234_el', 'sem.fastrtps_port41234_mutex',
             'fastrtps_0123456789abcdef', 'fastrtps_0123456789abcdef_el', 'other_file')
    for name in names:
        (tmp_path / name).write_bytes(b'\0' * 4096)
    # a live "participant": its segment mapped, the lock file open
    with open(tmp_path / 'fastrtps_0123456789abcdef', 'r+b') as segment, \
            open(tmp_path / 'fastrtps_0123456789abcdef_el', 'rb'):
        mapped = mmap.mmap(segment.fileno(), 4096)
        try:
            stale = [p.name for p in stale_files(tmp_path)]
            # the port nobody has open goes, with its lock file and its semaphore
            assert stale == ['fastrtps_port41234', 'fastrtps_port41234_el',
                             'sem.fastrtps_port41234_mutex']
            assert remove_stale(tmp_path) == 3
        finally:
            mapped.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'fastrtps_0123456789abcdef', 'fastrtps_0123456789abcdef_el', 'other_file']
    assert stale_files(tmp_path / 'missing') == []


def test_a_live_node_s_files_are_never_stale_and_a_killed_one_s_are():
    code = ('import rclpy, time\n'
            'rclpy.init(); node = rclpy.create_node("shm_probe")\n'
            'print("up", flush=True); time.sleep(60)\n')
    proc = subprocess.Popen([PYTHON, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'up'
        # the files this participant has open or mapped (others' may come and go meanwhile)
        maps = Path(f'/proc/{proc.pid}/maps').read_text()
        links = [os.readlink(fd) for fd in Path(f'/proc/{proc.pid}/fd').iterdir()]
        own = {Path(entry.split(' ')[0]).name for entry in
               [line[line.find(f'{SHM_DIR}/'):] for line in maps.splitlines()] + links
               if entry.startswith(f'{SHM_DIR}/fastrtps_')}
        assert own, 'the participant has no shared-memory files'
        assert not own & {p.name for p in stale_files()}  # alive: all in use
    finally:
        proc.kill()  # SIGKILL: Fast DDS cannot clean up
        proc.wait(timeout=30)
    # its own segment (and any port no other participant holds) is left behind, now stale
    left = {p.name for p in SHM_DIR.iterdir()} & own
    dead = left & {p.name for p in stale_files()}
    assert any(not name.startswith('fastrtps_port') for name in dead), (left, dead)
    remove_stale()
    assert not {p.name for p in SHM_DIR.iterdir()} & dead
