"""Look message classes up by their ROS type name (``pkg/msg/Type``) with importlib."""
from __future__ import annotations

import importlib
from typing import Any


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``; raise ValueError otherwise."""
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'not a ROS message type name: {type_name!r} (expected pkg/msg/Type)')
    return '/'.join(parts)


def get_message_class(type_name: str) -> Any:
    """Import and return the Python class of a ROS message type such as ``sensor_msgs/msg/Imu``."""
    package, namespace, name = normalize_type_name(type_name).split('/')
    try:
        module = importlib.import_module(f'{package}.{namespace}')
    except ImportError as exc:
        raise ValueError(f'message package {package!r} of type {type_name!r} is not installed: '
                         f'{exc}') from exc
    try:
        return getattr(module, name)
    except AttributeError:
        raise ValueError(
            f'message type {type_name!r} not found in {package}.{namespace}') from None
