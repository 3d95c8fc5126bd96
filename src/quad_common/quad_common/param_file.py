"""Frozen config dataclasses from a ROS 2 parameter file, without ROS (ROS-free).

The same YAML a node takes with ``--params-file`` (``node: ros__parameters: section: {...}``)
is read here for the cores, scenarios and tests, so a tuning number lives in one file. Every
key must be a field of its section's dataclass (a typo is an error, not a silently ignored
value), and values are converted to the type of the field's default (``500`` for a float is
``500.0``; lists become tuples).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quad_common.config_field import ConfigError


class ParameterFileError(ValueError):
    """A parameter file that cannot be read as asked; the message names the file and key."""


def coerce_like(default: Any, value: Any, name: str) -> Any:
    """``value`` in the type of ``default`` (bool, float, int, tuple of those, str); ValueError
    naming ``name`` and the kind expected for a value of the wrong kind."""
    kind = ('true or false' if isinstance(default, bool) else
            'a number' if isinstance(default, float) else
            'a whole number' if isinstance(default, int) else
            'a list' if isinstance(default, tuple) else 'a string')
    try:
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise TypeError
            return value
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        if isinstance(default, int):
            if isinstance(value, bool):
                raise TypeError
            if isinstance(value, int):
                return value
            if float(value) != int(value):
                raise TypeError
            return int(value)
        if isinstance(default, tuple):  # the elements like the default's first
            if isinstance(value, str | bytes | Mapping) or not hasattr(value, '__iter__'):
                raise TypeError
            items = tuple(value)
            return tuple(coerce_like(default[0], v, name) for v in items) if default else items
        if isinstance(default, str) and not isinstance(value, str):
            raise TypeError
    except OverflowError:  # 10**400 as a float, inf as an integer
        raise ValueError(f'{name}: {_shown(value)} is out of range for {kind} (default '
                         f'{default!r})') from None
    except (TypeError, ValueError):
        raise ValueError(f'{name}: {_shown(value)} is not {kind} (default {default!r})') \
            from None
    return value


_SHOWN_CHARS = 80  # how much of a bad value an error message quotes


def _shown(value: Any) -> str:
    """``repr(value)``, shortened (a value may be a 4000-digit integer or a long list)."""
    try:
        text = repr(value)
    except ValueError:  # an integer of more digits than Python prints
        text = f'<integer of about {value.bit_length() * 0.30103:.0f} digits>'
    return text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS] + '...'


def dataclass_from_mapping(cls: type, values: Mapping[str, Any], where: str) -> Any:
    """``cls(**values)`` with every value coerced like the field's default; ValueError naming
    ``where.key`` for an unknown key or a bad value (the dataclass's own check included)."""
    if not isinstance(values, Mapping):
        raise ValueError(f'{where}: expected a mapping of parameters, got {_shown(values)}')
    defaults = cls()
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in values.items():
        if key not in known:
            raise ValueError(f'{where}.{key}: unknown parameter (known: '
                             f'{", ".join(sorted(known))})')
        kwargs[key] = coerce_like(getattr(defaults, key), value, f'{where}.{key}')
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # names its field: where.field: Class.field must be ...
        where_key = f'{where}.{exc.key}' if exc.key in known else where
        raise ConfigError(f'{where_key}: {exc}', exc.key) from None
    except (TypeError, ValueError, ArithmeticError) as exc:  # a check's own arithmetic too
        # a message that starts with the field's name reads as where.field: ...
        text = str(exc)
        field = text.split(':', 1)[0]
        raise ValueError(f'{where}.{text}' if field in known else f'{where}: {text}') from None


def load_sections(path: str | os.PathLike[str], node: str,
                  sections: Mapping[str, type]) -> dict[str, Any]:
    """Read ``{node: {ros__parameters: {section: {...}}}}`` from ``path`` and build each
    section's dataclass (a missing section takes its defaults).

    Raises FileNotFoundError for a missing file and :class:`ParameterFileError` naming the
    file and the key for bad YAML, a wrong layout, unknown keys or bad values.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise FileNotFoundError(f'{path}: no such parameter file') from None
    except UnicodeDecodeError as exc:
        raise ParameterFileError(f'{path}: not UTF-8 text (byte {exc.start})') from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterFileError(f'{path}: not valid YAML: {exc}') from None
    except (ValueError, RecursionError) as exc:  # a bad date or a 5000-digit integer; nesting
        # deeper than Python's stack
        raise ParameterFileError(f'{path}: not a YAML document this reader takes: '
                                 f'{type(exc).__name__}: {str(exc)[:200]}') from None
    where = ''
    tree: Any = document
    for key in (node, 'ros__parameters'):
        others = [k for k in tree if k != key] if isinstance(tree, Mapping) else []
        if others:
            raise ParameterFileError(f'{path}: {where + "." if where else ""}{others[0]}: '
                                     f'unknown key (expected only {key!r})')
        if not isinstance(tree, Mapping) or key not in tree:
            raise ParameterFileError(f'{path}: expected the key {where + "." if where else ""}'
                                     f'{key} (layout {node}: ros__parameters: ...)')
        tree = tree[key]
        where = f'{where}.{key}' if where else key
    tree = tree or {}
    if not isinstance(tree, Mapping):
        raise ParameterFileError(f'{path}: {where} must be a mapping of sections')
    unknown = [k for k in tree if k not in sections]
    if unknown:
        raise ParameterFileError(f'{path}: {where}.{unknown[0]}: unknown section (known: '
                                 f'{", ".join(sorted(sections))})')
    try:
        return {name: dataclass_from_mapping(cls, tree.get(name) or {}, f'{path}: {name}')
                for name, cls in sections.items()}
    except ValueError as exc:
        raise ParameterFileError(str(exc)) from None
