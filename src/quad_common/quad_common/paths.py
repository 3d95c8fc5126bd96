"""Where the project's configuration lives (YAML parameters, worlds, graphs).

The top-level ``config/`` folder of the source tree is installed by ``quad_bringup`` into
``share/quad_bringup/config`` of its prefix: ``<venv>/share/...`` for a pip install, or
``install/quad_bringup/share/...`` for a colcon workspace. This module finds it without rclpy.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

#: Environment variable that overrides every other lookup.
CONFIG_ENV = 'QUAD_CONFIG_DIR'
#: The package whose share folder carries ``config/``.
CONFIG_PACKAGE = 'quad_bringup'


class ConfigNotFoundError(FileNotFoundError):
    """No configuration folder or file could be found."""


def _candidates() -> list[Path]:
    found: list[Path] = []
    env = os.environ.get(CONFIG_ENV)
    if env:
        found.append(Path(env))
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            found.append(Path(prefix) / 'share' / CONFIG_PACKAGE / 'config')
    found.append(Path(sys.prefix) / 'share' / CONFIG_PACKAGE / 'config')
    return found


def config_dir() -> Path:
    """Return the configuration folder, or raise ConfigNotFoundError naming what was tried."""
    tried = _candidates()
    for path in tried:
        if path.is_dir():
            return path
    raise ConfigNotFoundError(
        'no configuration folder found; tried ' + ', '.join(str(p) for p in tried)
        + f' (set {CONFIG_ENV} to the project\'s config/ folder)')


def resolve_config_file(name: str | os.PathLike[str], subdir: str = '',
                        suffix: str = '.yaml') -> Path:
    """Resolve a file given as a path, or as a bare name inside ``config/<subdir>/``.

    ``resolve_config_file('demo', 'graphs')`` finds ``config/graphs/demo.yaml``. A name that
    exists as given (absolute or relative to the working directory) wins.
    """
    path = Path(name)
    if path.exists():
        return path
    if path.parent == Path('.'):
        base = config_dir() / subdir if subdir else config_dir()
        for candidate in (base / path.name, base / (path.name + suffix)):
            if candidate.is_file():
                return candidate
    raise ConfigNotFoundError(f'file not found: {name}')
