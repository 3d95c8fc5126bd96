"""The module graph of src/: no import cycle between modules, and packages use only the packages
below them (sim, estimation, control, planning and bag use common; evaluation uses those;
bringup may use any; nothing uses bringup)."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CORES = {'quad_sim', 'quad_estimation', 'quad_control', 'quad_planning', 'quad_bag'}
#: package -> the packages its modules may import (besides its own)
ALLOWED = {
    'quad_common': set(),
    **{core: {'quad_common'} for core in CORES},
    'quad_evaluation': {'quad_common', *CORES},
    'quad_bringup': {'quad_common', *CORES, 'quad_evaluation'},
}


def module_files(src: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every package folder src/<pkg>/<pkg>/."""
    modules = {}
    for init in sorted(src.glob('*/*/__init__.py')):
        top = init.parent
        for path in sorted(top.rglob('*.py')):
            parts = path.relative_to(top.parent).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            modules[name] = path
    return modules


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ''
    base = module.split('.') if is_package else module.split('.')[:-1]
    base = base[:len(base) - node.level + 1]
    return '.'.join(base + ([node.module] if node.module else []))


def import_graph(src: Path) -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in it, functions included)."""
    modules = module_files(src)
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(node, name, path.name == '__init__.py')
                for alias in node.names:  # `from pkg import module` imports that module
                    sub = f'{base}.{alias.name}'
                    targets.add(sub if sub in modules else base)
        graph[name] = {t for t in targets if t in modules and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def forbidden_edges(graph: dict[str, set[str]]) -> list[str]:
    """``a -> b`` for every import from a package to one it may not use."""
    bad = []
    for module, targets in sorted(graph.items()):
        package = module.split('.')[0]
        for target in sorted(targets):
            other = target.split('.')[0]
            if other != package and other not in ALLOWED.get(package, set()):
                bad.append(f'{module} -> {target}')
    return bad


def test_src_has_no_import_cycle():
    assert cycles(import_graph(ROOT / 'src')) == []


def test_packages_use_only_the_packages_below_them():
    graph = import_graph(ROOT / 'src')
    assert {m.split('.')[0] for m in graph} == set(ALLOWED)
    assert forbidden_edges(graph) == []


def test_only_the_entry_point_imports_the_command_line():
    graph = import_graph(ROOT / 'src')
    users = sorted(m for m, targets in graph.items() if 'quad_bringup.commands.main' in targets)
    assert users == ['quad_bringup.__main__']


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / 'src' / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path / 'src'


def test_a_cycle_added_back_is_found(tmp_path):
    # the cycle issue 18 removed: cli -> fly_command -> cli (in a function, hidden at import)
    src = _tree(tmp_path, {
        'quad_bringup/quad_bringup/__init__.py': '',
        'quad_bringup/quad_bringup/cli.py': 'from quad_bringup import fly_command\n',
        'quad_bringup/quad_bringup/fly_command.py':
            'def main():\n    from quad_bringup.cli import main\n',
        'quad_bringup/quad_bringup/graph.py': 'from . import launcher\n',
        'quad_bringup/quad_bringup/launcher.py': 'import quad_bringup.graph\n',
    })
    assert cycles(import_graph(src)) == [
        ['quad_bringup.cli', 'quad_bringup.fly_command'],
        ['quad_bringup.graph', 'quad_bringup.launcher']]


def test_an_edge_up_the_layers_is_found(tmp_path):
    src = _tree(tmp_path, {
        'quad_common/quad_common/__init__.py': '',
        'quad_common/quad_common/world.py': 'from quad_sim.lidar import scan\n',
        'quad_sim/quad_sim/__init__.py': '',
        'quad_sim/quad_sim/lidar.py': 'from quad_common.world import World\n',
        'quad_evaluation/quad_evaluation/__init__.py': '',
        'quad_evaluation/quad_evaluation/report.py': 'from quad_bringup.arguments import x\n',
        'quad_bringup/quad_bringup/__init__.py': '',
        'quad_bringup/quad_bringup/arguments.py': 'from quad_evaluation import report\n',
    })
    assert forbidden_edges(import_graph(src)) == [
        'quad_common.world -> quad_sim.lidar',
        'quad_evaluation.report -> quad_bringup.arguments']
