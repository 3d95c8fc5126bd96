"""FCND ``colliders.csv`` maps: read and write a :class:`~quad_common.world.World`, ROS-free.

The format of Udacity's FCND motion-planning map::

    lat0 37.792480, lon0 -122.397450
    posX,posY,posZ,halfSizeX,halfSizeY,halfSizeZ
    -310.2389,-439.2315,85.5,5,5,85.5
    ...

Line 1 is the geodetic map origin [deg]; then one box per line [m from the origin]: ``posX`` is
NORTH, ``posY`` EAST and ``posZ`` UP (the box centre's height above ground), the half sizes along
the same axes. The ``map`` frame is ENU, so the first two axes are swapped here, in exactly one
pair of functions (:func:`fcnd_to_enu`, :func:`enu_to_fcnd`) that loading and saving both use.
A building's id is its 0-based data row (the box on file line 3 has id 0).
"""
from __future__ import annotations

import math
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from quad_common.world import World

#: The column header of line 2, FCND's spelling.
HEADER = ('posX', 'posY', 'posZ', 'halfSizeX', 'halfSizeY', 'halfSizeZ')
_ORIGIN_LINE = re.compile(r'^\s*lat0\s+(?P<lat>\S+?)\s*,\s*lon0\s+(?P<lon>\S+?)\s*$')
_ORIGIN_HINT = '"lat0 <deg>, lon0 <deg>"'
_SHOWN_CHARS = 60  # how much of an offending line an error message quotes


class WorldFormatError(ValueError):
    """A map file that cannot be read; the message names the file, the line and the problem."""


class WorldFileNotFoundError(WorldFormatError, FileNotFoundError):
    """The map file does not exist (both a WorldFormatError and a FileNotFoundError)."""


def fcnd_to_enu(xyz_fcnd: np.ndarray) -> np.ndarray:
    """FCND colliders axes (north, east, up) -> ``map`` ENU (east, north, up) [m], shape (N, 3).

    Used for positions and half sizes alike. FCND's ``posZ`` is up, so this is not NED.
    """
    xyz_fcnd = np.asarray(xyz_fcnd, dtype=float).reshape(-1, 3)
    return xyz_fcnd[:, [1, 0, 2]]


def enu_to_fcnd(xyz_enu: np.ndarray) -> np.ndarray:
    """``map`` ENU (east, north, up) -> FCND colliders axes (north, east, up) [m], shape (N, 3).

    The inverse of :func:`fcnd_to_enu`.
    """
    xyz_enu = np.asarray(xyz_enu, dtype=float).reshape(-1, 3)
    return xyz_enu[:, [1, 0, 2]]


def _shown(line: str) -> str:
    text = line.strip()
    return repr(text if len(text) <= _SHOWN_CHARS else text[:_SHOWN_CHARS] + '...')


def _parse_origin(line: str, where: str) -> tuple[float, float]:
    match = _ORIGIN_LINE.match(line)
    if match is None:
        if [f.strip() for f in line.split(',')] == list(HEADER):
            raise WorldFormatError(f'{where}: missing the origin line {_ORIGIN_HINT} before the '
                                   'column header')
        raise WorldFormatError(f'{where}: expected the origin line {_ORIGIN_HINT}, got '
                               f'{_shown(line)}')
    values = []
    for name, limit in (('lat', 90.0), ('lon', 180.0)):
        text = match.group(name)
        try:
            value = float(text)
        except ValueError:
            raise WorldFormatError(f'{where}: {name}0 {text!r} is not a number') from None
        if not -limit <= value <= limit:  # also rejects NaN
            raise WorldFormatError(f'{where}: {name}0 {text} is not in [-{limit:g}, {limit:g}] '
                                   'degrees')
        values.append(value)
    return values[0], values[1]


def _check_header(line: str, where: str) -> None:
    if [f.strip() for f in line.split(',')] != list(HEADER):
        raise WorldFormatError(f'{where}: bad header {_shown(line)}; expected '
                               f'"{",".join(HEADER)}"')


def _parse_box(line: str, where: str) -> list[float]:
    if not line.strip():
        raise WorldFormatError(f'{where}: blank line between boxes (only trailing blank lines '
                               'are allowed)')
    fields = line.split(',')
    if len(fields) != len(HEADER):
        raise WorldFormatError(f'{where}: expected {len(HEADER)} comma-separated values, got '
                               f'{len(fields)} in {_shown(line)}')
    values = []
    for name, text in zip(HEADER, fields, strict=True):
        text = text.strip()
        if not text:
            raise WorldFormatError(f'{where}: {name} is empty')
        try:
            value = float(text)
        except ValueError:
            raise WorldFormatError(f'{where}: {name} {text!r} is not a number') from None
        if not math.isfinite(value):
            raise WorldFormatError(f'{where}: {name} is {text!r}; values must be finite')
        if name.startswith('halfSize') and value <= 0.0:
            raise WorldFormatError(f'{where}: {name} must be > 0, got {text}')
        values.append(value)
    for axis in range(3):  # 1e308 is finite, but a box 2e308 wide is not
        centre, half = values[axis], values[axis + 3]
        if not (math.isfinite(centre - half) and math.isfinite(centre + half)
                and math.isfinite(2.0 * half)):
            raise WorldFormatError(f'{where}: {HEADER[axis]} {centre!r} +- {HEADER[axis + 3]} '
                                   f'{half!r} overflows; the box must fit in finite numbers')
    return values


def parse_colliders(text: str, source: str = '<text>') -> World:
    """A World from the text of a ``colliders.csv`` file; ``source`` names it in errors.

    Accepts ``\\n``, ``\\r\\n`` or ``\\r`` line endings, a UTF-8 byte order mark, spaces around
    values and trailing blank lines. Raises WorldFormatError naming ``source``, the 1-based line
    and the problem; values must be finite, and so must each box's corners and size and the
    extent of all the boxes (a half size of 1e308 is a float, a box 2e308 wide is not).
    """
    text = text.removeprefix('\ufeff')
    lines = text.replace('\r\n', '\n').replace('\r', '\n').split('\n')
    last = len(lines)
    while last and not lines[last - 1].strip():
        last -= 1
    if last == 0:
        raise WorldFormatError(f'{source}: the file is empty; line 1 should be the origin line '
                               f'{_ORIGIN_HINT}')
    lat0_deg, lon0_deg = _parse_origin(lines[0], f'{source}: line 1')
    if last == 1:
        raise WorldFormatError(f'{source}: line 2: missing the header "{",".join(HEADER)}"')
    _check_header(lines[1], f'{source}: line 2')
    rows = np.array([_parse_box(lines[i], f'{source}: line {i + 1}') for i in range(2, last)],
                    dtype=float).reshape(-1, 6)
    if len(rows):  # each box fits (_parse_box); the extent of them all must too
        with np.errstate(over='ignore'):
            span = ((rows[:, :3] + rows[:, 3:]).max(axis=0)
                    - (rows[:, :3] - rows[:, 3:]).min(axis=0))
        if not np.isfinite(span).all():
            axes = [n for n, s in zip(HEADER[:3], span, strict=True) if not np.isfinite(s)]
            raise WorldFormatError(f'{source}: the boxes span more than the largest float '
                                   f'along {", ".join(axes)}')
    return World(centers=fcnd_to_enu(rows[:, :3]), half_sizes=fcnd_to_enu(rows[:, 3:]),
                 lat0_deg=lat0_deg, lon0_deg=lon0_deg)


def load_colliders(path: str | os.PathLike[str]) -> World:
    """Read a ``colliders.csv`` map into a World [m; map ENU]; ids are the 0-based data rows.

    Raises WorldFileNotFoundError if the file does not exist, WorldFormatError (a ValueError)
    naming the file, the 1-based line number and the problem if it cannot be read.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise WorldFileNotFoundError(f'{path}: no such map file') from None
    except IsADirectoryError:
        raise WorldFormatError(f'{path}: is a directory, not a colliders.csv file') from None
    except ValueError as exc:  # a NUL in the name: no file has it
        raise WorldFileNotFoundError(f'{path}: no such map file ({exc})') from None
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b'\n') + 1
        raise WorldFormatError(f'{path}: line {line}: not UTF-8 text (byte {exc.start}); is '
                               'this a colliders.csv file?') from None
    return parse_colliders(text, str(path))


#: The built-in city (config/worlds/default_city.csv).
DEFAULT_WORLD = 'default_city'


def world_path(name: str | os.PathLike[str] | None) -> Path:
    """A map given as a path or as a name in ``config/worlds/`` (default: the built-in city);
    a name that matches nothing comes back as given, for the loader to report."""
    from quad_common.paths import ConfigNotFoundError, resolve_config_file

    path = Path(name or DEFAULT_WORLD)
    try:
        exists = path.exists()
    except OSError:  # a name the file system refuses (too long): the loader reports it
        return path
    if not exists and path.parent == Path('.'):
        try:
            return resolve_config_file(path.name, 'worlds', suffix='.csv')
        except (ConfigNotFoundError, OSError):
            pass
    return path


def load_world(name: str | os.PathLike[str] | None) -> World:
    """:func:`load_colliders` of :func:`world_path`; WorldFormatError (a ValueError) naming
    the file for a missing or malformed one."""
    path = world_path(name)
    try:
        return load_colliders(path)
    except WorldFormatError:
        raise
    except OSError as exc:
        raise WorldFileNotFoundError(f'{path}: cannot read the map: {exc.strerror or exc}') \
            from None


def _number(value: float) -> str:
    """Shortest text that reads back as exactly ``value``; ``5`` rather than ``5.0``."""
    text = repr(float(value))
    return text[:-2] if text.endswith('.0') else text


def _degrees(value: float) -> str:
    """FCND's six decimals when they are exact, else the shortest exact text."""
    text = f'{value:.6f}'
    return text if float(text) == value else repr(float(value))


def format_colliders(world: World) -> str:
    """The ``colliders.csv`` text of a world, ``\\n`` line endings, one box per row in row order.

    Numbers are written so that :func:`parse_colliders` reads back exactly the same floats. The
    file carries no ids: read back, the boxes get ids 0..N-1 (their rows).
    """
    rows = np.hstack([enu_to_fcnd(world.centers), enu_to_fcnd(world.half_sizes)])
    lines = [f'lat0 {_degrees(world.lat0_deg)}, lon0 {_degrees(world.lon0_deg)}', ','.join(HEADER)]
    lines.extend(','.join(_number(v) for v in row) for row in rows.tolist())
    return '\n'.join(lines) + '\n'


def save_colliders(world: World, path: str | os.PathLike[str]) -> None:
    """Write a world as a ``colliders.csv`` map (replacing ``path`` atomically).

    The boxes are written in row order; loading the file gives back bit-identical centres, half
    sizes and origin, with ids 0..N-1. The folder of ``path`` must exist (else OSError).
    """
    path = Path(path)
    data = format_colliders(world).encode('utf-8')
    handle, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(handle, 'wb') as out:
            out.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
