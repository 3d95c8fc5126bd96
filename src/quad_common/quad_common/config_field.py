"""The one config-field helper of the stack: declare a field once, check every value alike.

Every frozen config dataclass of the cores declares its fields with :func:`config_field` (the
default, its unit, its meaning, the values it takes) and calls :func:`validate` from
``__post_init__``; :func:`require` states a check that relates two fields. A bad value raises
:class:`ConfigError`, a ValueError whose ``key`` is the field's name and whose message names
the class and field, what the value must be (the bound with its unit) and the value given::

    VehicleParams.mass_kg must be a finite number > 0 [kg], got -0.5

The unit and the meaning are also what a ROS node shows for the field's parameter
(:func:`description`; ``quad_common.ros.params.declare_dataclass``). ROS-free.

Kinds of field, from the default unless said (:data:`KINDS`):

- ``number``: a real number (not a bool), finite unless ``finite=False`` (NaN never), stored
  as a float;
- ``integer`` (``integer=True``): a whole number (an int, or a float with a whole value),
  stored as an int;
- ``bool``: True or False;
- ``choice`` (``choices=...``): one of the values listed;
- ``vector`` (a tuple default): ``length`` numbers (None: one or more), each checked as a
  number (or an integer with ``integer=True``), stored as a tuple;
- ``config`` (``config=Class``): a nested config, an instance of that class.

Bounds (``ge``/``gt`` below, ``le``/``lt`` above) apply to a number, an integer and every
element of a vector; ``optional=True`` also takes None (no check).
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

#: The kinds of config field.
KINDS = ('number', 'integer', 'bool', 'choice', 'vector', 'config')
#: Kinds whose values have a unit (the others have none: ``unit`` is '').
UNIT_KINDS = ('number', 'integer', 'vector')
_INFER: Any = object()
_SHOWN_CHARS = 80  # how much of a bad value a message quotes


class ConfigError(ValueError):
    """A bad configuration value; ``key`` names the offending field (or parameter)."""

    def __init__(self, message: str, key: str = '') -> None:
        super().__init__(message)
        self.key = key


def config_field(default: Any = dataclasses.MISSING, unit: str = '', doc: str = '', *,
                 ge: float | None = None, gt: float | None = None,
                 le: float | None = None, lt: float | None = None, finite: bool = True,
                 integer: bool = False, choices: Sequence[Any] | None = None,
                 length: int | None = _INFER, optional: bool = False,
                 config: type | None = None,
                 default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its default, ``unit`` (e.g. 'm/s', '1' for a ratio; '' for a
    bool, a choice or a nested config) and ``doc`` (its meaning), and what values it takes
    (module docstring). ``length`` of a vector: inferred from the default's; None: any (>= 1).
    """
    if config is not None:
        kind = 'config'
    elif choices is not None:
        kind = 'choice'
    elif isinstance(default, bool):
        kind = 'bool'
    elif isinstance(default, tuple) or length is not _INFER:
        kind = 'vector'
    elif integer:
        kind = 'integer'
    else:
        kind = 'number'
    if kind == 'vector' and length is _INFER:
        length = len(default)
    if not doc:
        raise TypeError('config_field: every field needs a doc (its meaning)')
    if (kind in UNIT_KINDS) != bool(unit):
        raise TypeError(f'config_field: a {kind} field needs ' +
                        ('a unit (\'1\' if it has none)' if kind in UNIT_KINDS else 'no unit'))
    if ge is not None and gt is not None or le is not None and lt is not None:
        raise TypeError('config_field: give one lower bound (ge or gt) and one upper (le or lt)')
    metadata = {'kind': kind, 'unit': unit, 'doc': doc, 'ge': ge, 'gt': gt, 'le': le, 'lt': lt,
                'finite': finite, 'integer': integer,
                'choices': tuple(choices) if choices is not None else None,
                'length': length if kind == 'vector' else None, 'optional': optional,
                'config': config}
    return dataclasses.field(default=default, default_factory=default_factory,
                             metadata=metadata)


def is_config_field(spec: dataclasses.Field) -> bool:
    """Whether a dataclass field was declared with :func:`config_field`."""
    return spec.metadata.get('kind') in KINDS


def description(spec: dataclasses.Field) -> str:
    """A config field's meaning with its unit: ``'sample rate [Hz]'``."""
    meta = spec.metadata
    return f'{meta["doc"]} [{meta["unit"]}]' if meta['unit'] else meta['doc']


def validate(config: Any) -> None:
    """Check every field of the config dataclass ``config`` and store the normalized values
    (floats, ints, tuples) in place; :class:`ConfigError` for the first bad one. Every field
    must be a :func:`config_field` (TypeError otherwise: a programming error)."""
    owner = type(config).__name__
    for spec in dataclasses.fields(config):
        if not is_config_field(spec):
            raise TypeError(f'{owner}.{spec.name} is not declared with config_field')
        value = getattr(config, spec.name)
        meta = spec.metadata
        if value is None and meta['optional']:
            continue
        clean = _check(owner, spec.name, value, meta)
        if clean is not value:
            object.__setattr__(config, spec.name, clean)


def require(config: Any, name: str, ok: bool, requirement: str) -> None:
    """A check beyond one field's own (one field against another): unless ``ok``, raise
    :class:`ConfigError` ``'<Class>.<name> must be <requirement>, got <value>'``."""
    if not ok:
        raise ConfigError(f'{type(config).__name__}.{name} must be {requirement}, got '
                          f'{shown(getattr(config, name))}', name)


def shown(value: Any) -> str:
    """``repr(value)``, shortened (a value may be a 4000-digit integer or a long list)."""
    try:
        text = repr(value)
    except ValueError:  # an integer of more digits than Python prints
        text = f'<integer of about {value.bit_length() * 0.30103:.0f} digits>'
    return text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS] + '...'


def number_text(value: float) -> str:
    """A bound as short as it reads exactly: ``0.5``, ``1e-09``, ``3.141592653589793``."""
    short = f'{value:g}'
    return short if float(short) == value else repr(float(value))


def bounds_text(meta: Mapping[str, Any]) -> str:
    """What the bounds of a field say: ``'> 0'``, ``'in (0, 1]'``, '' for none."""
    lower = ('(', meta['gt']) if meta['gt'] is not None else \
        ('[', meta['ge']) if meta['ge'] is not None else None
    upper = (')', meta['lt']) if meta['lt'] is not None else \
        (']', meta['le']) if meta['le'] is not None else None
    if lower and upper:
        return (f'in {lower[0]}{number_text(lower[1])}, {number_text(upper[1])}{upper[0]}')
    if lower:
        return f'{">" if lower[0] == "(" else ">="} {number_text(lower[1])}'
    if upper:
        return f'{"<" if upper[0] == ")" else "<="} {number_text(upper[1])}'
    return ''


def _in_bounds(number: float, meta: Mapping[str, Any]) -> bool:
    ge, gt, le, lt = meta['ge'], meta['gt'], meta['le'], meta['lt']
    return not (ge is not None and not number >= ge or gt is not None and not number > gt
                or le is not None and not number <= le or lt is not None and not number < lt)


def _requirement(meta: Mapping[str, Any]) -> str:
    """What a value of the field must be, with the unit: ``'a finite number > 0 [Hz]'``."""
    kind = meta['kind']
    unit = f' [{meta["unit"]}]'
    bounds = bounds_text(meta)
    if kind == 'bool':
        return 'true or false'
    if kind == 'choice':
        return 'one of ' + ', '.join(shown(c) for c in meta['choices'])
    if kind == 'config':
        return f'an instance of {meta["config"].__name__}'
    item = ('a whole number' if meta['integer'] or kind == 'integer' else
            'a finite number' if meta['finite'] else 'a number (not NaN)')
    if kind == 'vector':
        count = meta['length']
        items = ('whole numbers' if meta['integer'] else
                 'finite numbers' if meta['finite'] else 'numbers (not NaN)')
        what = f'{count} {items}' if count is not None else f'one or more {items}'
        return f'{what}{", each " + bounds if bounds else ""}{unit}'
    return f'{item}{" " + bounds if bounds else ""}{unit}'


def _fail(owner: str, name: str, value: Any, meta: Mapping[str, Any]) -> ConfigError:
    return ConfigError(f'{owner}.{name} must be {_requirement(meta)}, got {shown(value)}', name)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _scalar(value: Any, meta: Mapping[str, Any], integer: bool) -> float | int | None:
    """The number ``value`` (a float, or an int when ``integer``), or None if it is not one
    the field takes (bounds included)."""
    if not _is_real(value):
        return None
    if integer:
        if isinstance(value, numbers.Integral):
            number: float | int = int(value)
        else:
            as_float = float(value)
            if not (math.isfinite(as_float) and as_float.is_integer()):
                return None
            number = int(as_float)
    else:
        number = float(value)
        if math.isnan(number) or meta['finite'] and math.isinf(number):
            return None
    return number if _in_bounds(number, meta) else None


def _check(owner: str, name: str, value: Any, meta: Mapping[str, Any]) -> Any:
    kind = meta['kind']
    if kind == 'bool':
        if isinstance(value, bool):
            return value
        if isinstance(value, np.bool_):
            return bool(value)
        raise _fail(owner, name, value, meta)
    if kind == 'choice':
        if (isinstance(value, str) or _is_real(value)) and value in meta['choices']:
            return value
        raise _fail(owner, name, value, meta)
    if kind == 'config':
        if isinstance(value, meta['config']):
            return value
        raise _fail(owner, name, value, meta)
    if kind == 'vector':
        if isinstance(value, str | bytes | Mapping) or not isinstance(value, Iterable):
            raise _fail(owner, name, value, meta)
        items = list(value)
        count = meta['length']
        if (len(items) != count) if count is not None else not items:
            raise _fail(owner, name, value, meta)
        out = []
        for item in items:
            number = _scalar(item, meta, meta['integer'])
            if number is None:
                raise _fail(owner, name, value, meta)
            out.append(number)
        clean = tuple(out)
        if type(value) is tuple and all(type(a) is type(b) and a == b
                                        for a, b in zip(clean, value, strict=True)):
            return value  # as given: no new object
        return clean
    number = _scalar(value, meta, kind == 'integer')
    if number is None:
        raise _fail(owner, name, value, meta)
    return value if type(value) is type(number) and number == value else number


__all__ = ['KINDS', 'UNIT_KINDS', 'ConfigError', 'bounds_text', 'config_field', 'description',
           'is_config_field', 'number_text', 'require', 'shown', 'validate']
