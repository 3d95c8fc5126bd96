"""Graph files: parsing, validation messages, and the ROS arguments each node gets."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import yaml

from quad_bringup.commands.main import join_negative_values
from quad_bringup.graph import GraphError, load_graph, ros_arguments
from quad_common.paths import config_dir, resolve_config_file


def write(tmp_path: Path, text: str, name: str = 'graph.yaml') -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_demo_graph_is_installed_and_valid():
    graph = load_graph(resolve_config_file('demo', 'graphs'))
    assert [n.name for n in graph.nodes] == ['traffic', 'monitor']
    assert [n.required for n in graph.nodes] == [True, False]
    assert graph.nodes[0].param_files == ((config_dir() / 'demo.yaml').resolve(),)


def test_ros_arguments_carry_name_namespace_params_and_remaps(tmp_path):
    write(tmp_path, 'traffic: {ros__parameters: {rate_hz: 5.0}}\n', 'p.yaml')
    graph = load_graph(write(tmp_path, """
        nodes:
          - name: traffic
            package: quad_bringup
            module: traffic_node
            namespace: quad1
            parameters: [p.yaml, {rate_hz: 7.5, points: 3}]
            remappings: {demo/imu: imu/data}
            ros_args: [--log-level, debug]
        """))
    spec = graph.nodes[0]
    assert spec.fully_qualified_name == '/quad1/traffic'
    args = ros_arguments(spec, tmp_path / 'scratch')
    assert args[:5] == ['--ros-args', '-r', '__node:=traffic', '-r', '__ns:=/quad1']
    files = [args[i + 1] for i, a in enumerate(args) if a == '--params-file']
    assert files[0] == str(tmp_path / 'p.yaml')
    # inline parameters come last, keyed by the fully qualified name, so they win
    assert yaml.safe_load(Path(files[1]).read_text()) == {
        '/quad1/traffic': {'ros__parameters': {'rate_hz': 7.5, 'points': 3}}}
    assert args[-4:] == ['-r', 'demo/imu:=imu/data', '--log-level', 'debug']


@pytest.mark.parametrize('body, message', [
    ('nodes: []', "non-empty 'nodes' list"),
    ('nodes: [{name: a, package: quad_bringup}]', "'module' is required"),
    ('nodes: [{name: a, package: no_such_pkg, module: x}]',
     "package 'no_such_pkg' is not installed"),
    ('nodes: [{name: a, package: quad_bringup, module: nope}]', "has no module 'nope'"),
    ('nodes: [{name: a, package: quad_bringup, module: traffic_node, parameters: [gone.yaml]}]',
     'parameter file not found: gone.yaml'),
    ('nodes: [{name: a, package: quad_bringup, module: traffic_node, colour: red}]',
     'unknown key(s) colour'),
    ('nodes: [{name: 9a, package: quad_bringup, module: traffic_node}]', 'invalid node name'),
    ('nodes: [{name: a, package: quad_bringup, module: traffic_node, required: maybe}]',
     "'required' must be true or false"),
    ('nodes: [{name: a, package: quad_bringup, module: traffic_node},'
     ' {name: a, package: quad_bringup, module: monitor_node}]', 'duplicate node name(s) /a'),
    ('nodes: [{name: a', 'not valid YAML'),
])
def test_bad_graphs_are_rejected_with_the_reason(tmp_path, body, message):
    path = write(tmp_path, body)
    with pytest.raises(GraphError) as info:
        load_graph(path)
    assert message in str(info.value)
    assert str(path) in str(info.value)


def test_missing_graph_file(tmp_path):
    with pytest.raises(GraphError, match='graph file not found'):
        load_graph(tmp_path / 'none.yaml')


@pytest.mark.parametrize('argv, expected', [
    (['plan', '--start', '-420,590,5', '--goal', '10,-3,5'],
     ['plan', '--start=-420,590,5', '--goal', '10,-3,5']),
    (['x', '--rate', '-2.5'], ['x', '--rate=-2.5']),
    (['x', '-a', '-1'], ['x', '-a', '-1']),          # short options are left to argparse
    (['x', '--start=-1,2,3'], ['x', '--start=-1,2,3']),
    (['bag', 'record', '-o', 'out', '/topic'], ['bag', 'record', '-o', 'out', '/topic']),
])
def test_negative_coordinates_survive_argparse(argv, expected):
    assert join_negative_values(argv) == expected
