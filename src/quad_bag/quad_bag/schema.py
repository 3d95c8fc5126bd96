"""Message definitions and type hashes exactly as rosbag2 embeds them (ROS-free).

rosbag2 (``rosbag2_cpp`` LocalMessageDefinitionSource) stores, per type, the ``.msg`` text of
the type, then for each dependency once (sorted per definition, depth first) a newline, a line of
80 ``=``, a line ``MSG: <name as written in the field>`` and that type's text. The ``.msg``
files come from ``<prefix>/share/<pkg>/msg/`` of the ament prefixes; the type hash
(``RIHS01_...``) from the ``.json`` beside them.
"""
from __future__ import annotations

import json
import os
import re
import sys
from functools import cache
from pathlib import Path

DELIMITER = '=' * 80 + '\n'
# rosbag2's MSG_FIELD_TYPE_REGEX: a field type at the start of a line, optional array suffix.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'})
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')
# rosbag2's ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH
_MAX_DEPTH = 50


class DefinitionNotFoundError(LookupError):
    """A message definition file could not be found in any ament prefix."""


def _prefixes() -> list[Path]:
    prefixes = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return prefixes


def _split(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise ValueError(f'invalid message type name: {type_name!r}')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


@cache
def _definition_file(type_name: str, suffix: str) -> Path:
    package, namespace, name = _split(type_name)
    for prefix in _prefixes():
        path = prefix / 'share' / package / namespace / (name + suffix)
        if path.is_file():
            return path
    raise DefinitionNotFoundError(
        f'no {suffix} file for {type_name} in share/{package}/{namespace} of '
        + ', '.join(str(p) for p in _prefixes()))


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@cache
def message_definition(type_name: str) -> str:
    """Return the complete ``ros2msg`` definition of ``type_name`` (``pkg/msg/Type``)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'definition of {type_name} nests too deeply')
        text = _definition_file(name, '.msg').read_text(encoding='utf-8')
        result = text
        for dep in _dependencies(text, _split(name)[0]):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + 'MSG: ' + dep + '\n' + append(dep, depth - 1)
        return result

    return append(type_name, _MAX_DEPTH)


@cache
def type_hash(type_name: str) -> str:
    """Return the ``RIHS01_...`` type description hash of ``type_name``, or '' if unknown."""
    try:
        path = _definition_file(type_name, '.json')
    except DefinitionNotFoundError:
        return ''
    data = json.loads(path.read_text(encoding='utf-8'))
    for entry in data.get('type_hashes', []):
        if entry.get('type_name') == type_name:
            return str(entry.get('hash_string', ''))
    return ''
