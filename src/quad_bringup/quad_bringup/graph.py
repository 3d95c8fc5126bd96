"""Graph files: which nodes to start, with which parameters and remappings (ROS-free).

A graph file is YAML::

    description: what this graph is for
    nodes:
      - name: traffic               # node name, unique in the graph
        package: quad_bringup       # Python package of the node
        module: traffic_node        # module run as ``python -m package.module``
        namespace: /quad1           # optional
        parameters:                 # parameter files (relative to this graph file) or mappings
          - ../demo.yaml
          - {rate_hz: 200.0}
        remappings: {demo/imu: imu/data}   # optional, from: to
        required: true              # optional (default true): the launch fails if it exits
        restart: false              # optional (default false): restarted when it crashes
        priority: 0                 # optional (default 0): niceness of its process, -20..19
        ros_args: []                # optional extra ROS arguments

Every problem is reported as a GraphError naming the file, the node and the field.
"""
from __future__ import annotations

import importlib.util
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

_NODE_KEYS = {'name', 'package', 'module', 'namespace', 'parameters', 'remappings', 'required',
              'restart', 'ros_args', 'priority'}


#: A ROS node name or namespace token (rcl's rule: ASCII letters, digits and underscores, not
#: starting with a digit).
_ROS_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
#: A Python package or module: dotted identifiers.
_DOTTED = re.compile(r'[^\W\d]\w*(\.[^\W\d]\w*)*')


class GraphError(ValueError):
    """A graph file is missing, malformed, or names something that is not installed."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph."""

    name: str
    package: str
    module: str
    namespace: str = ''
    param_files: tuple[Path, ...] = ()
    inline_params: dict[str, Any] = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()
    required: bool = True
    ros_args: tuple[str, ...] = ()
    restart: bool = False
    """Restart the node when it dies (a crash: killed, or a non-zero exit code)."""
    priority: int = 0
    """Niceness of the node's process and of its session's scheduling group (-20..19, lower
    runs first; below 0 needs the right to raise priorities, else it stays 0)."""

    @property
    def module_path(self) -> str:
        """Dotted module name, e.g. ``quad_bringup.traffic_node``."""
        return f'{self.package}.{self.module}'

    @property
    def fully_qualified_name(self) -> str:
        """``/namespace/name`` as ROS resolves it."""
        ns = '/' + self.namespace.strip('/') if self.namespace.strip('/') else ''
        return f'{ns}/{self.name}'


@dataclass(frozen=True)
class Graph:
    """A parsed, validated graph file."""

    path: Path
    description: str
    nodes: tuple[NodeSpec, ...]


def _fail(path: Path, where: str, what: str) -> GraphError:
    return GraphError(f'graph {path}: {where}: {what}')


def _node(path: Path, index: int, raw: Any, check_installed: bool) -> NodeSpec:
    where = f'node #{index + 1}'
    if not isinstance(raw, dict):
        raise _fail(path, where, f'expected a mapping, got {type(raw).__name__}')
    if isinstance(raw.get('name'), str):
        where = f"node #{index + 1} '{raw['name']}'"
    unknown = set(raw) - _NODE_KEYS
    if unknown:
        raise _fail(path, where, f'unknown key(s) {", ".join(sorted(map(str, unknown)))}; '
                                 f'allowed: {", ".join(sorted(_NODE_KEYS))}')
    for key in ('name', 'package', 'module'):
        if not isinstance(raw.get(key), str) or not raw[key].strip():
            raise _fail(path, where, f"'{key}' is required and must be a non-empty string")
    name, package, module = raw['name'].strip(), raw['package'].strip(), raw['module'].strip()
    if not _ROS_NAME.fullmatch(name):
        raise _fail(path, where, f'invalid node name {name!r} (letters, digits, underscores)')
    for key, value in (('package', package), ('module', module)):
        if not _DOTTED.fullmatch(value):
            raise _fail(path, where, f'invalid {key} {value!r} (a Python name, dotted)')
    namespace = raw.get('namespace', '') or ''
    if not isinstance(namespace, str):
        raise _fail(path, where, "'namespace' must be a string")
    if namespace.strip('/') and not all(_ROS_NAME.fullmatch(token)
                                        for token in namespace.strip('/').split('/')):
        raise _fail(path, where, f'invalid namespace {namespace!r} (names of letters, digits '
                                 'and underscores between slashes)')
    files: list[Path] = []
    inline: dict[str, Any] = {}
    params = raw.get('parameters', []) or []
    if not isinstance(params, list):
        raise _fail(path, where, "'parameters' must be a list of files and mappings")
    for entry in params:
        if isinstance(entry, str):
            try:
                file = (path.parent / entry).resolve() if not os.path.isabs(entry) \
                    else Path(entry)
                found = file.is_file()
            except (OSError, ValueError) as exc:  # a name too long, a NUL in it
                raise _fail(path, where, f'parameter file {entry[:80]!r}: {exc}') from None
            if not found:
                raise _fail(path, where, f'parameter file not found: {entry} ({file})')
            files.append(file)
        elif isinstance(entry, dict):
            inline.update({str(k): v for k, v in entry.items()})
        else:
            raise _fail(path, where, f'parameters entry {entry!r} is neither a file nor a mapping')
    remaps = raw.get('remappings', {}) or {}
    if not isinstance(remaps, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in remaps.items()):
        raise _fail(path, where, "'remappings' must map topic names to topic names")
    required = raw.get('required', True)
    if not isinstance(required, bool):
        raise _fail(path, where, "'required' must be true or false")
    restart = raw.get('restart', False)
    if not isinstance(restart, bool):
        raise _fail(path, where, "'restart' must be true or false")
    ros_args = raw.get('ros_args', []) or []
    if not isinstance(ros_args, list) or not all(isinstance(a, str) for a in ros_args):
        raise _fail(path, where, "'ros_args' must be a list of strings")
    priority = raw.get('priority', 0)
    if isinstance(priority, bool) or not isinstance(priority, int) or not -20 <= priority <= 19:
        raise _fail(path, where, "'priority' must be a whole number from -20 to 19")
    spec = NodeSpec(name, package, module, namespace, tuple(files), inline,
                    tuple(remaps.items()), required, tuple(ros_args), restart, priority)
    if check_installed:
        if _find_module(package) is None:
            raise _fail(path, where, f"package '{package}' is not installed")
        if _find_module(spec.module_path) is None:
            raise _fail(path, where, f"package '{package}' has no module '{module}'")
    return spec


def _find_module(name: str) -> object:
    """importlib's spec of a module, or None when it or a parent package is missing (or a
    parent is a module, not a package)."""
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None


def load_graph(path: str | os.PathLike[str], check_installed: bool = True) -> Graph:
    """Read and validate a graph file; raise GraphError saying what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise GraphError(f'graph file not found: {path}')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise GraphError(f'graph {path}: not valid YAML: {exc}') from exc
    except (ValueError, RecursionError) as exc:  # a bad date or a 5000-digit integer; nesting
        # deeper than Python's stack
        raise GraphError(f'graph {path}: not a YAML document this reader takes: '
                         f'{type(exc).__name__}: {str(exc)[:200]}') from None
    if not isinstance(data, dict) or not isinstance(data.get('nodes'), list) or not data['nodes']:
        raise GraphError(f"graph {path}: expected a mapping with a non-empty 'nodes' list")
    nodes = tuple(_node(path, i, raw, check_installed) for i, raw in enumerate(data['nodes']))
    names = [n.fully_qualified_name for n in nodes]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise GraphError(f'graph {path}: duplicate node name(s) {", ".join(duplicates)}')
    return Graph(path, str(data.get('description', '')), nodes)


def ros_arguments(spec: NodeSpec, scratch_dir: Path) -> list[str]:
    """The ``--ros-args ...`` list that gives a node its name, namespace, parameters, remaps.

    Inline parameters are written to a parameter file in ``scratch_dir`` (YAML quoting is then
    exact, and as a later ``--params-file`` they override the files before them).
    """
    args = ['--ros-args', '-r', f'__node:={spec.name}']
    if spec.namespace.strip('/'):
        args += ['-r', f'__ns:=/{spec.namespace.strip("/")}']
    for file in spec.param_files:
        args += ['--params-file', str(file)]
    if spec.inline_params:
        scratch_dir.mkdir(parents=True, exist_ok=True)
        file = scratch_dir / (spec.fully_qualified_name.strip('/').replace('/', '__') + '.yaml')
        file.write_text(yaml.safe_dump(
            {spec.fully_qualified_name: {'ros__parameters': spec.inline_params}}),
            encoding='utf-8')
        args += ['--params-file', str(file)]
    for source, target in spec.remappings:
        args += ['-r', f'{source}:={target}']
    args += list(spec.ros_args)
    return args
