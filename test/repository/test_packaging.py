"""The packages build with colcon as ordinary ament_python packages, and every node runs."""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from harness import PYTHON

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ['quad_common', 'quad_sim', 'quad_estimation', 'quad_control', 'quad_planning',
            'quad_bag', 'quad_evaluation', 'quad_bringup']
#: The executables that moved out of quad_bringup, with their new package (``ros2 run PKG EXE``).
MOVED = {('quad_bag', 'quad_recorder'), ('quad_bag', 'quad_player'),
         ('quad_sim', 'quad_fault_injector')}


def _console_scripts(package: str) -> list[str]:
    tree = ast.parse((ROOT / 'src' / package / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return [e.value.split('=')[0].strip() for e in value.elts]
    return []


def test_every_package_has_the_ament_python_layout():
    for package in PACKAGES:
        folder = ROOT / 'src' / package
        assert (folder / 'resource' / package).is_file(), package
        xml = (folder / 'package.xml').read_text()
        assert '<package format="3">' in xml and f'<name>{package}</name>' in xml
        assert '<build_type>ament_python</build_type>' in xml
        cfg = (folder / 'setup.cfg').read_text()
        assert f'script_dir=$base/lib/{package}' in cfg
        assert f'install_scripts=$base/lib/{package}' in cfg


def test_console_script_names_are_globally_unique():
    names = [n for p in PACKAGES for n in _console_scripts(p)]
    assert len(names) == len(set(names))
    assert {'quad', 'quad_recorder', 'quad_player', 'quad_traffic'} <= set(names)


def test_core_modules_do_not_import_ros():
    # ROS-free cores: only node modules, their message conversions (STYLE: one module per
    # package next to the node), ros_qos, quad_common.ros and the command that runs the bag
    # nodes (quad bag record|play) may import rclpy or *_msgs
    allowed = ('_node.py', 'conversions.py', 'ros_qos.py', 'composed.py', 'commands/bag.py')
    offenders = []
    for path in (ROOT / 'src').glob('*/*/**/*.py'):
        if path.as_posix().endswith(allowed) or 'quad_common/ros/' in path.as_posix():
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            if any(n.split('.')[0] == 'rclpy' or n.split('.')[0].endswith('_msgs') for n in names):
                offenders.append(f'{path.relative_to(ROOT)}: {names}')
    # the bag reader decodes with rclpy inside read_messages only (a lazy import)
    assert offenders == ['src/quad_bag/quad_bag/reader.py: '
                         "['rclpy.serialization']"]


def test_nodes_answer_help_without_starting_ros():
    for module in ('quad_bringup.traffic_node', 'quad_bag.recorder_node',
                   'quad_bag.player_node', 'quad_bringup.monitor_node',
                   'quad_sim.fault_injector_node'):
        result = subprocess.run([PYTHON, '-m', module, '--help'], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr
        assert 'usage:' in result.stdout and '--ros-args' in result.stdout


def test_a_bad_parameter_fails_at_start_up_with_its_name():
    result = subprocess.run(
        [PYTHON, '-m', 'quad_bringup.traffic_node', '--ros-args', '-p', 'radius_m:=-1.0'],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'radius_m must be > 0' in result.stderr


@pytest.mark.slow
def test_colcon_builds_every_package_and_each_executable_runs(tmp_path):
    # build from a copy, so colcon's egg-info never lands in the source tree
    shutil.copytree(ROOT / 'src', tmp_path / 'src', symlinks=True)
    shutil.copytree(ROOT / 'config', tmp_path / 'config')
    colcon = Path(PYTHON).parent / 'colcon'
    env = {**os.environ, 'COLCON_HOME': str(tmp_path / 'colcon_home')}
    build = subprocess.run(
        [str(colcon), '--log-base', 'log', 'build', '--base-paths', 'src',
         '--build-base', 'build', '--install-base', 'install', '--event-handlers',
         'console_direct-'], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    assert build.returncode == 0, build.stdout + build.stderr
    install = tmp_path / 'install'
    for package in PACKAGES:
        marker = install / package / 'share' / 'ament_index' / 'resource_index' / 'packages'
        assert (marker / package).is_file(), package
        assert (install / package / 'share' / package / 'package.xml').is_file()
    assert (install / 'quad_bringup' / 'share' / 'quad_bringup' / 'config' / 'graphs' /
            'demo.yaml').is_file()

    # what `source install/setup.bash` gives a shell: the packages' site-packages and prefixes
    site = sorted(str(p) for p in install.glob('*/lib/python3*/site-packages'))
    run_env = {**os.environ,
               'PYTHONPATH': os.pathsep.join(site),
               'AMENT_PREFIX_PATH': os.pathsep.join(
                   [str(install / p) for p in PACKAGES] + [sys.prefix])}
    executables = sorted(e for p in PACKAGES for e in (install / p / 'lib' / p).glob('*'))
    expected = {(p, s) for p in PACKAGES for s in _console_scripts(p)}
    assert {(e.parent.name, e.name) for e in executables} == expected
    assert MOVED <= expected  # `ros2 run quad_bag quad_recorder` etc. after the split
    for exe in executables:
        result = subprocess.run([str(exe), '--help'], capture_output=True, text=True,
                                timeout=60, env=run_env)
        assert result.returncode == 0, f'{exe}: {result.stderr}'
        assert 'usage:' in result.stdout, exe
        if exe.name != 'quad':
            continue
        # the installed quad launches the installed demo graph
        graph = subprocess.run([str(exe), 'launch', 'demo', '--duration', '1'],
                               capture_output=True, text=True, timeout=60, env=run_env)
        assert graph.returncode == 0, graph.stderr
    # a short real run of a node from the install tree: it ends by itself after 0.3 s
    traffic = install / 'quad_bringup' / 'lib' / 'quad_bringup' / 'quad_traffic'
    run = subprocess.run([str(traffic), '--ros-args', '-p', 'duration_s:=0.3', '-p',
                          'rate_hz:=100.0'], capture_output=True, text=True, timeout=60,
                         env=run_env)
    assert run.returncode == 0, run.stderr
    assert 'published 30 messages per topic' in run.stderr
    # and the code and config used were the installed ones
    probe = subprocess.run(
        [PYTHON, '-c', 'import quad_bringup; from quad_common.paths import config_dir; '
         'print(quad_bringup.__file__); print(config_dir())'],
        capture_output=True, text=True, env=run_env, timeout=60)
    python = f'python{sys.version_info[0]}.{sys.version_info[1]}'
    assert probe.stdout.splitlines() == [
        str(install / 'quad_bringup' / 'lib' / python / 'site-packages' / 'quad_bringup'
            / '__init__.py'),
        str(install / 'quad_bringup' / 'share' / 'quad_bringup' / 'config')]
