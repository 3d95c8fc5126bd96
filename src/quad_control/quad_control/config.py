"""The control stack's configuration from ``config/control.yaml`` (ROS-free).

One file holds the cascade's gains and limits and the mission's dead-bands and timeouts, in
the ROS 2 parameter layout (``/**: ros__parameters: cascade: {...}, mission: {...}``), so the
nodes (through ``--params-file``) and the ROS-free users (the scenario runner, tests) read the
same numbers.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

from quad_common.param_file import load_sections
from quad_common.paths import resolve_config_file
from quad_control.cascade import CascadeConfig
from quad_control.mission import MissionConfig

#: The parameter file's name in config/.
CONTROL_FILE = 'control.yaml'


@dataclass(frozen=True)
class ControlConfig:
    """Every section of ``config/control.yaml``."""

    cascade: CascadeConfig = field(default_factory=CascadeConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)


def load_control_config(path: str | os.PathLike[str] | None = None) -> ControlConfig:
    """Read ``path`` (default: the installed ``config/control.yaml``); FileNotFoundError or
    ValueError naming the file and key."""
    where = path if path is not None else resolve_config_file(CONTROL_FILE)
    sections = load_sections(where, '/**', {'cascade': CascadeConfig, 'mission': MissionConfig})
    return ControlConfig(**sections)
