"""What users give the ``quad`` command and the flight runner, checked (ROS-free).

The exit codes of every ``quad`` subcommand, and :class:`UsageError`: bad input, found before
anything runs. Every function here raises it with a message that names the option and what was
wrong.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quad_common.world import hide_buildings
from quad_common.world_io import WorldFormatError, load_colliders, world_path

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_FAILED = 3


class UsageError(Exception):
    """Bad input from the user: printed as ``quad: error: ...`` with exit code 2."""


def usage_error(message: str) -> Exception:
    """A UsageError (exit code 2) with this message."""
    return UsageError(message)


def parse_numbers(option: str, text: str | None, count: int,
                  names: str = '') -> tuple[float, ...] | None:
    """``"a,b,..."`` -> ``count`` finite floats; None when the option was not given."""
    if text is None:
        return None
    parts = text.split(',')
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count or not all(np.isfinite(values)):
        shape = f' "{names}"' if names else ''
        raise usage_error(f'{option} must be {count} numbers{shape}, got {text!r}')
    return values


def parse_point(option: str, text: str) -> np.ndarray:
    """``"E,N,U"`` [m; map ENU] -> array of 3 floats."""
    return np.array(parse_numbers(option, text, 3, 'E,N,U'))


def parse_ids(option: str, text: str | None) -> list[int]:
    """``"1,2,3"`` -> building ids (empty when not given)."""
    if not text:
        return []
    try:
        ids = [int(p) for p in text.split(',') if p.strip()]
    except ValueError:
        raise usage_error(f'{option} must be building ids like 1,2,3, got {text!r}') from None
    if any(i < 0 for i in ids):
        raise usage_error(f'{option}: building ids are >= 0, got {text!r}')
    return ids


def load_map(name: str | None) -> tuple[Path, Any]:
    """(path, World) of a map given as a path or a name in ``config/worlds/``."""
    path = world_path(name)
    try:
        return path, load_colliders(path)
    except (WorldFormatError, OSError) as exc:
        raise usage_error(str(exc)) from exc


def split_world(world: Any, hide_ids: list[int], hide_fraction: float | None,
                seed: int) -> tuple[Any, np.ndarray]:
    """(planner's map, hidden ids) for ``--hide-ids`` or ``--hide-fraction``."""
    if hide_ids and hide_fraction is not None:
        raise usage_error('give --hide-ids or --hide-fraction, not both')
    try:
        if hide_fraction is not None:
            return hide_buildings(world, fraction=hide_fraction, seed=seed)
        if hide_ids:
            return hide_buildings(world, ids=hide_ids)
    except ValueError as exc:
        raise usage_error(str(exc)) from exc
    return world, np.zeros(0, dtype=np.int64)
