"""Declare a core's frozen config dataclass as ROS parameters and build it from their values.

Every field with a default becomes a parameter ``<prefix>.<field>`` with that default (tuples
as arrays), so the dataclass stays the one place where defaults live, and its ``__post_init__``
validation makes a node fail at start-up on a bad value, naming the field. Every field is a
:func:`quad_common.config_field.config_field`, whose meaning and unit are the parameter's
description (``'sample rate [Hz]'``); a field declared otherwise is a TypeError.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor

from quad_common.config_field import description, is_config_field
from quad_common.param_file import coerce_like


def _ros_value(value: Any) -> Any:
    if isinstance(value, tuple | list):
        items = list(value)
        if items and all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
            return [float(v) for v in items] if any(isinstance(v, float) for v in items) \
                else [int(v) for v in items]
        return items
    return value


def declare_dataclass(node: Any, prefix: str, cls: type, **fixed: Any) -> Any:
    """Declare ``prefix.field`` for every field of ``cls`` (except those given in ``fixed``),
    read them, and return ``cls(**values, **fixed)``. Values are converted to the type of the
    field's default (an integer given for a float is fine)."""
    values: dict[str, Any] = {}
    defaults = cls()
    for field in dataclasses.fields(cls):
        if field.name in fixed or not field.init:
            continue
        default = getattr(defaults, field.name)
        if default is None or default == () or dataclasses.is_dataclass(default):
            continue  # optional, empty or nested: keep the dataclass default
        if not is_config_field(field):
            raise TypeError(f'{cls.__name__}.{field.name} is not declared with config_field: '
                            'its parameter would have no description')
        name = f'{prefix}.{field.name}' if prefix else field.name
        value = node.declare_parameter(name, _ros_value(default), ParameterDescriptor(
            description=description(field), dynamic_typing=True)).value
        values[field.name] = coerce_like(default, value, f'parameter {name}')
    return cls(**values, **fixed)
