"""What the fuzz tests (``test_fuzz_*.py``) share: one budget and seed, and hostile values.

``FUZZ`` is the settings of every property: a fixed number of examples and a derandomized
run (the examples are a function of the test's source alone, no example database), so CI
runs the same inputs every time in bounded time; ``NODE_FUZZ`` is the smaller budget of the
properties that drive a real node (each example sends several messages through rclpy).
"""
from __future__ import annotations

import functools
import importlib
import math
import re
import struct
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: Examples per property of a loader or a conversion.
MAX_EXAMPLES = 150
FUZZ = settings(max_examples=MAX_EXAMPLES, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                print_blob=False)
#: Examples per property of a node: the node is built once per test (a function-scoped
#: fixture shared by the examples, on purpose) and driven per example.
NODE_FUZZ = settings(FUZZ, max_examples=40, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])

#: Doubles that break arithmetic: NaN, the infinities, the largest, the smallest, signed zero.
NASTY_FLOATS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308,
                5e-324, -5e-324, 0.0, -0.0, 1e-300, 1e154, -1e154)
#: Any double, weighted towards the nasty ones.
HOSTILE_FLOATS = st.one_of(st.sampled_from(NASTY_FLOATS),
                           st.floats(allow_nan=True, allow_infinity=True, width=64))
#: Numbers as YAML or a user may write them, of every Python kind a loader may meet.
HOSTILE_NUMBERS = st.one_of(HOSTILE_FLOATS, st.integers(), st.sampled_from(
    [0, -1, 2**31, 2**63, -(2**63) - 1, 10**400, -(10**400), True, False]))
#: Text without surrogates (they cannot be encoded as UTF-8, so no file or message holds
#: them).
TEXT = st.text(st.characters(blacklist_categories=('Cs',)), max_size=40)
#: Frame ids a message may carry: the right ones, near misses and junk.
FRAMES = st.one_of(st.sampled_from(['map', 'base_link', '', 'Map', ' map', 'map ', '/map',
                                    'odom', 'world', 'ned', 'map\x00', '\u00e9t\u00e9']),
                   st.text(st.characters(blacklist_categories=('Cs',),
                                         blacklist_characters='\x00'), max_size=12))
#: Any value a YAML document can hold, nested.
YAML_SCALARS = st.one_of(st.none(), st.booleans(), HOSTILE_NUMBERS, TEXT,
                         st.sampled_from(['', '.nan', 'inf', '1e309', '0x1F', 'null', '~',
                                          '\x00', 'a' * 300]))
YAML_VALUES = st.recursive(
    YAML_SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.one_of(TEXT, st.integers()), inner,
                                            max_size=4)),
    max_leaves=12)


def names_what(message: str, *fragments: str) -> bool:
    """Whether an error message mentions every fragment (a file, a line, a key)."""
    return all(str(f) in message for f in fragments)


# -- hostile ROS messages ---------------------------------------------------------------------
#: Ranges of rosidl's integer types (a message holds only these: the wire has no other).
_INT_RANGES = {'octet': (0, 255), 'byte': (0, 255), 'char': (0, 255), 'uint8': (0, 255),
               'int8': (-(2**7), 2**7 - 1), 'uint16': (0, 2**16 - 1),
               'int16': (-(2**15), 2**15 - 1), 'uint32': (0, 2**32 - 1),
               'int32': (-(2**31), 2**31 - 1), 'uint64': (0, 2**64 - 1),
               'int64': (-(2**63), 2**63 - 1)}
_SEQUENCE = re.compile(r'sequence<(?P<inner>.+?)(?:, (?P<bound>\d+))?>')
_ARRAY = re.compile(r'(?P<inner>.+)\[(?P<size>\d+)\]')
#: Longest sequence a hostile message holds (enough for empty, one, several).
_MAX_SEQUENCE = 4


def message_class(type_name: str) -> type:
    """The class of ``pkg/Type`` (rosidl's spelling in get_fields_and_field_types)."""
    package, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


@functools.cache
def field_values(type_name: str) -> st.SearchStrategy:
    """Any value a field of this rosidl type can carry on the wire: hostile doubles, integers
    at the ends of their range, frame-like strings, sequences of any length up to a few."""
    sequence = _SEQUENCE.fullmatch(type_name)
    if sequence:
        bound = int(sequence['bound']) if sequence['bound'] else _MAX_SEQUENCE
        return st.lists(field_values(sequence['inner']), max_size=min(bound, _MAX_SEQUENCE))
    array = _ARRAY.fullmatch(type_name)
    if array:
        size = int(array['size'])
        return st.lists(field_values(array['inner']), min_size=size, max_size=size)
    if type_name in ('double', 'float'):
        return HOSTILE_FLOATS
    if type_name == 'boolean':
        return st.booleans()
    if type_name in _INT_RANGES:
        low, high = _INT_RANGES[type_name]
        return st.one_of(st.sampled_from(sorted({low, high, 0, 1, -1 if low < 0 else 2})),
                         st.integers(low, high))
    if type_name.startswith(('string', 'wstring')):
        return FRAMES
    return hostile_message(message_class(type_name))


@functools.cache
def hostile_message(cls: type) -> st.SearchStrategy:
    """Messages of ``cls`` with every field hostile (see ``field_values``)."""
    return st.builds(cls, **{name: field_values(kind) for name, kind in
                             cls.get_fields_and_field_types().items()})


def _leaves(msg: Any, path: tuple = ()) -> list[tuple[tuple, str]]:
    """(path, rosidl type) of every field of a message, nested messages and the messages in
    sequences included; a path is field names and sequence indices."""
    out = []
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        out.append(((*path, name), kind))
        inner = _SEQUENCE.fullmatch(kind) or _ARRAY.fullmatch(kind)
        if inner and '/' in inner['inner']:
            for i, element in enumerate(value):
                out.extend(_leaves(element, (*path, name, i)))
        elif '/' in kind:
            out.extend(_leaves(value, (*path, name)))
    return out


def _set(msg: Any, path: tuple, value: Any) -> None:
    target = msg
    for step in path[:-1]:
        target = target[step] if isinstance(step, int) else getattr(target, step)
    setattr(target, path[-1], value)


@st.composite
def mutated_message(draw: Any, valid: Any) -> Any:
    """A copy of the valid message ``valid`` with one field (a number, a string, a nested
    message, a whole sequence) given a hostile value of its type."""
    from rclpy.serialization import deserialize_message, serialize_message

    msg = deserialize_message(serialize_message(valid), type(valid))  # a deep copy
    path, kind = draw(st.sampled_from(_leaves(msg)), label='field')
    _set(msg, path, draw(field_values(kind), label='.'.join(map(str, path))))
    return msg


def wire(msg: Any) -> Any:
    """The message as a subscription gets it: serialized and read back (the wire holds only
    well-typed values of the right sizes)."""
    from rclpy.serialization import deserialize_message, serialize_message

    return deserialize_message(serialize_message(msg), type(msg))


@st.composite
def mutated_bytes(draw: Any, data: bytes) -> bytes:
    """Valid CDR bytes with one mutation: a byte changed, the end cut, bytes appended, a
    4-byte length or count rewritten, the encapsulation flipped to big endian, a double
    overwritten with a hostile one."""
    data = bytearray(data)
    kind = draw(st.sampled_from(['byte', 'cut', 'append', 'uint32', 'endian', 'double']))
    if kind == 'byte':
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    elif kind == 'cut':
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif kind == 'append':
        data += draw(st.binary(min_size=1, max_size=16))
    elif kind == 'uint32':
        at = 4 * draw(st.integers(1, len(data) // 4 - 1))
        value = draw(st.one_of(st.sampled_from([0, 1, 2**31, 2**32 - 1, len(data)]),
                               st.integers(0, 2**32 - 1)))
        struct.pack_into('<I', data, at, value)
    elif kind == 'endian':
        data[1] = 0
    else:
        at = draw(st.integers(4, max(4, len(data) - 8)))
        struct.pack_into('<d', data, at, draw(HOSTILE_FLOATS))
    return bytes(data)


#: Stamps at the ends of builtin_interfaces/Time: (sec, nanosec), nanosec not normalized too.
EDGE_STAMPS = st.tuples(st.sampled_from([-(2**31), -1, 0, 2**31 - 2, 2**31 - 1]),
                        st.sampled_from([0, 999_999_999, 1_000_000_000, 2**32 - 1]))


@st.composite
def restamped(draw: Any, valid: Any) -> Any:
    """A copy of ``valid`` (a message with a header) stamped at an end of time."""
    from rclpy.serialization import deserialize_message, serialize_message

    msg = deserialize_message(serialize_message(valid), type(valid))
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(EDGE_STAMPS)
    return msg


def hostile_messages(valid: Any) -> st.SearchStrategy:
    """Messages of ``type(valid)``: the valid one with one hostile field or stamped at an end
    of time, and ones with every field hostile."""
    edges = [restamped(valid)] if 'header' in valid.get_fields_and_field_types() else []
    return st.one_of(mutated_message(valid), hostile_message(type(valid)), *edges)


def hostile_bytes(valid: Any) -> st.SearchStrategy:
    """Serialized messages of ``type(valid)`` a raw subscription may get: random bytes, the
    valid message's bytes mutated, and the serialized ``hostile_messages``."""
    from rclpy.serialization import serialize_message

    return st.one_of(st.binary(max_size=200), mutated_bytes(serialize_message(valid)),
                     hostile_messages(valid).map(serialize_message))
