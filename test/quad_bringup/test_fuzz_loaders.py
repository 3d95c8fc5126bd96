"""Input fuzzing of the loaders (issue 9, point 3): the FCND map loader, graph files,
parameter files and mission files, fed random and hostile text and bytes and valid files
with one field mutated (so the deep checks are reached, not only the first line's).

Every loader either gives a valid result or raises its own error type whose message names
the file and what was wrong (the line, the node, the key); no other exception escapes.
Budget and seed: ``fuzzing.FUZZ``.
"""
from __future__ import annotations

import dataclasses
import math
import string
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import event, given
from hypothesis import strategies as st

from fuzzing import FUZZ, HOSTILE_FLOATS, HOSTILE_NUMBERS, TEXT, YAML_VALUES, names_what
from quad_bringup.arguments import UsageError
from quad_bringup.graph import GraphError, load_graph
from quad_common.param_file import (
    ParameterFileError,
    coerce_like,
    dataclass_from_mapping,
    load_sections,
)
from quad_common.vehicle import VehicleParams
from quad_common.world import World
from quad_common.world_io import (
    HEADER,
    WorldFormatError,
    format_colliders,
    load_colliders,
    load_world,
    parse_colliders,
)
from quad_control.cascade import CascadeConfig
from quad_control.mission import MissionConfig
from quad_estimation.config import EkfConfig


@pytest.fixture(scope='module')
def scratch(tmp_path_factory) -> Path:
    """One folder for the files the properties write (a function-scoped tmp_path would be
    shared by every example of a property anyway)."""
    return tmp_path_factory.mktemp('fuzz')


def write_file(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    if isinstance(content, str):
        path.write_bytes(content.encode('utf-8'))
    else:
        path.write_bytes(content)
    return path


# -- the FCND colliders map -----------------------------------------------------------------
ORIGIN = 'lat0 37.792480, lon0 -122.397450'
HEADER_LINE = ','.join(HEADER)
#: Boxes of a plausible city [m]: FCND north, east, up; half sizes > 0.
ROWS = st.lists(st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3), st.floats(0.0, 300.0),
                          st.floats(0.01, 500.0), st.floats(0.01, 500.0),
                          st.floats(0.01, 300.0)), min_size=1, max_size=5)
#: What one field of a row may be mutated to: numbers in every spelling, hostile values,
#: junk (no comma or line break: they change the structure, tested separately).
FIELD_TOKENS = st.one_of(
    st.sampled_from(['nan', 'NaN', '-nan', 'inf', '-inf', 'Infinity', '1e308', '-1e308',
                     '1e309', '-1e309', '1.7976931348623157e308', '5e-324', '1e-320', '0',
                     '-0', '0.0', '-1', '', ' ', 'abc', '0x10', '1_0', '\uff11', '\u0663',
                     '1e', '--1', '+5', ' 7 ', '\t3', 'None', 'null', '1 2', '\x00',
                     '\u00a0', '1' * 400, '9' * 400 + '.5']),
    HOSTILE_FLOATS.map(repr), st.integers().map(str),
    st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters=',\n\r'),
            max_size=10))


def colliders_text(rows: list[list[str]], origin: str = ORIGIN, newline: str = '\n') -> str:
    lines = [origin, HEADER_LINE, *(','.join(row) for row in rows)]
    return newline.join(lines) + newline


def row_texts(rows) -> list[list[str]]:
    return [[repr(float(v)) for v in row] for row in rows]


def expected_field(token: str, column: int, row: tuple[float, ...]) -> float | None:
    """What a colliders field of this text must read as, or None if it must be refused: a
    finite number, > 0 for a half size, whose box's corners and size are finite too."""
    text = token.strip()
    try:
        value = float(text)
    except ValueError:
        return None
    if not text or not math.isfinite(value) or (column >= 3 and value <= 0.0):
        return None
    values = list(row)
    values[column] = value
    for centre, half in zip(values[:3], values[3:], strict=True):
        if not (math.isfinite(centre - half) and math.isfinite(centre + half)
                and math.isfinite(2 * half)):
            return None
    return value


def check_world(world: World) -> None:
    """What a loaded map promises its users."""
    event('a world')
    assert isinstance(world, World)
    for array in (world.centers, world.half_sizes, world.lower, world.upper):
        assert array.shape == (len(world), 3) and np.isfinite(array).all()
    assert (world.half_sizes > 0).all()
    assert np.isfinite(world.upper - world.lower).all()
    np.testing.assert_array_equal(world.ids, np.arange(len(world)))
    assert -90 <= world.lat0_deg <= 90 and -180 <= world.lon0_deg <= 180


def check_format_error(exc: WorldFormatError, source: str) -> None:
    message = str(exc)
    event(f'refused: {message[len(source) + 2:][:7]}')
    assert message.startswith(f'{source}: '), message
    assert 'line ' in message or 'empty' in message or 'span' in message, message


@FUZZ
@given(ROWS, st.data())
def test_one_bad_field_is_refused_naming_its_line_and_column_or_read_exactly(rows, data):
    i = data.draw(st.integers(0, len(rows) - 1), label='row')
    j = data.draw(st.integers(0, 5), label='column')
    token = data.draw(FIELD_TOKENS, label='token')
    texts = row_texts(rows)
    texts[i][j] = token
    expected = expected_field(token, j, rows[i])
    try:
        world = parse_colliders(colliders_text(texts), 'fuzz.csv')
    except WorldFormatError as exc:
        event('refused')
        assert expected is None, f'{token!r} refused: {exc}'
        assert names_what(str(exc), f'fuzz.csv: line {i + 3}', HEADER[j]), str(exc)
        return
    event('read')
    assert expected is not None, f'{token!r} accepted in {HEADER[j]}'
    check_world(world)
    assert len(world) == len(rows)
    fcnd = list(rows[i])
    fcnd[j] = expected
    np.testing.assert_array_equal(world.centers[i], [fcnd[1], fcnd[0], fcnd[2]])
    np.testing.assert_array_equal(world.half_sizes[i], [fcnd[4], fcnd[3], fcnd[5]])


#: Whole-line mutations of a valid file: what a hand edit, a truncated copy or a wrong file
#: does to it.
LINE_MUTATIONS = ('drop_field', 'extra_field', 'blank_line', 'drop_line', 'duplicate_line',
                  'swap_lines', 'truncate', 'insert_char', 'delete_char', 'header',
                  'origin', 'bom', 'line_endings', 'whitespace')
ORIGIN_TOKENS = st.one_of(
    st.sampled_from(['lat0 nan, lon0 0', 'lat0 91, lon0 0', 'lat0 0, lon0 -180.0001',
                     'lat0 1e309, lon0 1', 'lat0 -90, lon0 180', 'lat0 , lon0 1', 'lat0 1',
                     'lon0 1, lat0 2', 'LAT0 1, LON0 2', 'lat0 1,lon0 2', '  lat0 1 , lon0 2 ',
                     'lat0 inf, lon0 -inf', HEADER_LINE, '']),
    st.builds('lat0 {}, lon0 {}'.format, HOSTILE_FLOATS, HOSTILE_FLOATS))


@st.composite
def mutated_colliders(draw) -> str:
    """A valid colliders.csv with one structural mutation."""
    lines = [ORIGIN, HEADER_LINE, *(','.join(r) for r in row_texts(draw(ROWS)))]
    kind = draw(st.sampled_from(LINE_MUTATIONS))
    k = draw(st.integers(0, len(lines) - 1))
    if kind == 'drop_field':
        fields = lines[k].split(',')
        del fields[draw(st.integers(0, len(fields) - 1))]
        lines[k] = ','.join(fields)
    elif kind == 'extra_field':
        lines[k] += ',' + draw(FIELD_TOKENS)
    elif kind == 'blank_line':
        lines.insert(k, draw(st.sampled_from(['', ' ', '\t', '\x0c'])))
    elif kind == 'drop_line':
        del lines[k]
    elif kind == 'duplicate_line':
        lines.insert(k, lines[k])
    elif kind == 'swap_lines':
        m = draw(st.integers(0, len(lines) - 1))
        lines[k], lines[m] = lines[m], lines[k]
    elif kind == 'header':
        lines[1] = draw(st.sampled_from([HEADER_LINE.lower(), HEADER_LINE.replace(',', ';'),
                                         'posY,posX,posZ,halfSizeX,halfSizeY,halfSizeZ',
                                         HEADER_LINE + ',', ' , '.join(HEADER), '']))
    elif kind == 'origin':
        lines[0] = draw(ORIGIN_TOKENS)
    text = '\n'.join(lines) + '\n'
    if kind == 'truncate':
        text = text[:draw(st.integers(0, len(text)))]
    elif kind in ('insert_char', 'delete_char'):
        at = draw(st.integers(0, len(text)))
        text = (text[:at] + draw(st.characters(blacklist_categories=('Cs',))) + text[at:]
                if kind == 'insert_char' else text[:at] + text[at + 1:])
    elif kind == 'bom':
        text = '\ufeff' + text
    elif kind == 'line_endings':
        text = text.replace('\n', draw(st.sampled_from(['\r\n', '\r', '\n\r', '\x85'])))
    elif kind == 'whitespace':
        text = text.replace(',', draw(st.sampled_from([' ,', ', ', '\t,', ',,'])))
    return text


@FUZZ
@given(st.one_of(mutated_colliders(), TEXT, st.text(string.printable, max_size=200)))
def test_any_colliders_text_is_a_world_or_a_format_error_naming_the_line(text):
    try:
        world = parse_colliders(text, 'fuzz.csv')
    except WorldFormatError as exc:
        check_format_error(exc, 'fuzz.csv')
        return
    check_world(world)


@FUZZ
@given(st.one_of(st.binary(max_size=300), mutated_colliders().map(str.encode),
                 mutated_colliders().map(lambda t: t.encode('utf-16')),
                 mutated_colliders().map(lambda t: t.encode('latin-1', 'replace'))))
def test_any_map_file_is_a_world_or_a_format_error_naming_the_file(scratch, data):
    path = write_file(scratch, 'colliders.csv', data)
    try:
        world = load_colliders(path)
    except WorldFormatError as exc:
        check_format_error(exc, str(path))
        return
    check_world(world)


@FUZZ
@given(st.one_of(TEXT, st.sampled_from(['', '.', '/', '..', 'default_city', 'a' * 5000,
                                        'x\x00y', '\x00', 'no_such_city', '/dev/null',
                                        'config', ' default_city'])))
def test_any_map_name_is_a_world_or_a_format_error(name):
    try:
        world = load_world(name)
    except WorldFormatError as exc:
        assert str(exc), 'an empty message'
        return
    check_world(world)


@FUZZ
@given(st.lists(st.tuples(*[st.floats(-1e300, 1e300)] * 3, *[st.floats(5e-324, 1e300)] * 3),
                max_size=4),
       st.floats(-90, 90), st.floats(-180, 180))
def test_a_valid_world_reads_back_bit_identical(rows, lat0, lon0):
    fcnd = np.array(rows, dtype=float).reshape(-1, 6)
    world = World(fcnd[:, [1, 0, 2]], fcnd[:, [4, 3, 5]], lat0, lon0)
    text = format_colliders(world)
    try:
        back = parse_colliders(text)
    except WorldFormatError as exc:  # only a box too big for a float is refused
        assert 'overflows' in str(exc), str(exc)
        assert not np.isfinite(np.hstack([world.lower, world.upper,
                                          2 * world.half_sizes])).all()
        return
    assert back.centers.tobytes() == world.centers.tobytes()
    assert back.half_sizes.tobytes() == world.half_sizes.tobytes()
    assert (back.lat0_deg, back.lon0_deg) == (world.lat0_deg, world.lon0_deg)


# -- graph files ----------------------------------------------------------------------------
def valid_graph() -> dict:
    return {'description': 'fuzz', 'nodes': [
        {'name': 'traffic', 'package': 'quad_bringup', 'module': 'traffic_node',
         'namespace': 'quad1', 'parameters': [{'rate_hz': 5.0}],
         'remappings': {'demo/imu': 'imu/data'}, 'required': True,
         'ros_args': ['--log-level', 'debug']},
        {'name': 'monitor', 'package': 'quad_bringup', 'module': 'monitor_node',
         'required': False}]}


NODE_KEYS = ('name', 'package', 'module', 'namespace', 'parameters', 'remappings',
             'required', 'ros_args', 'colour', 7, None)
#: Package and module names, real, missing and malformed (only these are looked up: a
#: lookup imports the parent packages of a dotted name).
MODULE_NAMES = st.sampled_from(['quad_bringup', 'quad_common', 'traffic_node', 'graph',
                                'no_such_pkg', 'no_such_pkg.sub', 'quad_bringup.', '.quad',
                                'a..b', 'os.path', 'path.x', 'json', '', ' ', '1pkg',
                                'quad bringup', 'quad_bringup.graph', 'x\x00y', '\u00e9t\u00e9',
                                'quad-bringup', 'bag.writer', '__main__'])
#: Parameter entries: files that exist or not, with hostile names, and mappings.
PARAM_ENTRIES = st.one_of(
    st.sampled_from(['', '.', '..', '/', 'p.yaml', 'missing.yaml', 'a' * 5000, 'x\x00y',
                     '/dev/null', '\x00', 'p.yaml/x']),
    TEXT, YAML_VALUES)


@st.composite
def mutated_graph(draw) -> tuple[object, bool]:
    """(a graph document with one hostile value, whether to check the packages)."""
    graph = valid_graph()
    node = graph['nodes'][draw(st.integers(0, 1))]
    kind = draw(st.sampled_from(['value', 'delete', 'names', 'params', 'top', 'nodes',
                                 'duplicate']))
    check = False
    if kind == 'value':
        node[draw(st.sampled_from(NODE_KEYS))] = draw(YAML_VALUES)
    elif kind == 'delete':
        node.pop(draw(st.sampled_from(NODE_KEYS)), None)
    elif kind == 'names':
        node[draw(st.sampled_from(['package', 'module']))] = draw(MODULE_NAMES)
        check = True
    elif kind == 'params':
        node['parameters'] = draw(st.lists(PARAM_ENTRIES, max_size=3))
    elif kind == 'top':
        graph[draw(st.sampled_from(['description', 'nodes', 'extra']))] = draw(YAML_VALUES)
    elif kind == 'nodes':
        graph['nodes'].append(draw(YAML_VALUES))
    else:
        graph['nodes'][1]['name'] = graph['nodes'][0]['name']
        graph['nodes'][1]['namespace'] = draw(st.sampled_from(['quad1', '/quad1/', '', None]))
    return (graph if kind != 'top' or draw(st.booleans()) else draw(YAML_VALUES)), check


def check_graph_error(exc: GraphError, path: Path) -> None:
    message = str(exc)
    event('refused: ' + message.split(': ', 2)[-1][:20])
    assert message.startswith(f'graph {path}: ') or message == f'graph file not found: {path}'
    assert len(message) > len(f'graph {path}: '), message


@FUZZ
@given(mutated_graph())
def test_a_mutated_graph_is_a_graph_or_a_graph_error_naming_the_node(scratch, case):
    document, check = case
    write_file(scratch, 'p.yaml', 'traffic: {ros__parameters: {rate_hz: 5.0}}\n')
    path = write_file(scratch, 'graph.yaml', yaml.safe_dump(document, allow_unicode=True))
    try:
        graph = load_graph(path, check_installed=check)
    except GraphError as exc:
        check_graph_error(exc, path)
        return
    event('a graph')
    assert graph.nodes and all(isinstance(n.name, str) and n.name for n in graph.nodes)
    for spec in graph.nodes:
        assert isinstance(spec.required, bool)
        assert all(isinstance(a, str) for a in spec.ros_args)
        assert all(isinstance(s, str) and isinstance(t, str) for s, t in spec.remappings)
        assert all(Path(f).is_file() for f in spec.param_files)


@FUZZ
@given(st.one_of(TEXT, st.binary(max_size=200).map(lambda b: b.decode('latin-1')),
                 st.sampled_from(['[' * 5000, '{a: ' * 3000, '&a [*a]',
                                  '!!python/object:os.system x', 'nodes: !!binary AAAA',
                                  '- ' * 2000, '\t', 'nodes:\n\t- x',
                                  'nodes: ' + '9' * 5000, 'nodes: 2020-99-99',
                                  'nodes: !!float abc', 'nodes: [{name: a, package: b, '
                                  'module: c, parameters: [' + '9' * 5000 + ']}]'])))
def test_any_graph_text_is_a_graph_or_a_graph_error(scratch, text):
    path = write_file(scratch, 'graph.yaml', text)
    try:
        load_graph(path, check_installed=False)
    except GraphError as exc:
        check_graph_error(exc, path)


@FUZZ
@given(st.binary(max_size=200))
def test_any_graph_bytes_are_a_graph_or_a_graph_error(scratch, data):
    path = write_file(scratch, 'graph.yaml', data)
    try:
        load_graph(path, check_installed=False)
    except GraphError as exc:
        check_graph_error(exc, path)


# -- parameter files ------------------------------------------------------------------------
#: The parameter files of the stack: (node key, sections).
PARAMETER_FILES = {
    'control': ('/**', {'cascade': CascadeConfig, 'mission': MissionConfig}),
    'ekf': ('/**', {'ekf': EkfConfig}),
    'vehicle': ('/**', {'vehicle': VehicleParams}),
}


def defaults_document(node: str, sections: dict[str, type]) -> dict:
    return {node: {'ros__parameters': {
        name: {f.name: (list(v) if isinstance(v := getattr(cls(), f.name), tuple) else v)
               for f in dataclasses.fields(cls) if f.init}
        for name, cls in sections.items()}}}


#: A near-valid value for a key: the default's kind with a hostile number, a list of the
#: right or a wrong length, or anything.
def near_values(default) -> st.SearchStrategy:
    if isinstance(default, list | tuple):
        n = len(default)
        return st.one_of(st.lists(HOSTILE_NUMBERS, min_size=n, max_size=n),
                         st.lists(HOSTILE_NUMBERS, max_size=n + 2), YAML_VALUES)
    return st.one_of(HOSTILE_NUMBERS, YAML_VALUES)


@st.composite
def mutated_parameters(draw) -> tuple[str, object, str | None, str | None]:
    """(which file, a document with one hostile value, the section and key mutated)."""
    which = draw(st.sampled_from(sorted(PARAMETER_FILES)))
    node, sections = PARAMETER_FILES[which]
    document = defaults_document(node, sections)
    params = document[node]['ros__parameters']
    kind = draw(st.sampled_from(['value', 'value', 'value', 'unknown', 'section', 'layout']))
    section = draw(st.sampled_from(sorted(sections)))
    key = None
    if kind == 'value':
        key = draw(st.sampled_from(sorted(params[section])))
        params[section][key] = draw(near_values(params[section][key]))
    elif kind == 'unknown':
        key = draw(st.one_of(TEXT, st.integers(), st.none()))
        params[section][key] = draw(YAML_VALUES)
    elif kind == 'section':
        params[section] = draw(YAML_VALUES)
    else:
        where = draw(st.sampled_from(['top', 'node', 'params']))
        value = draw(YAML_VALUES)
        if where == 'top':
            document = value
        elif where == 'node':
            document[node] = value
        else:
            document[node]['ros__parameters'] = value
        section = None
    return which, document, section, key


def check_config_value(config) -> None:
    """A config built from a file holds finite numbers of its fields' kinds."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        for item in value if isinstance(value, tuple) else (value,):
            assert isinstance(item, bool | int | float | str), (f.name, value)
            if isinstance(item, float):
                assert math.isfinite(item), f'{type(config).__name__}.{f.name} = {value!r}'


@FUZZ
@given(mutated_parameters())
def test_a_mutated_parameter_file_is_configs_or_an_error_naming_file_and_key(scratch, case):
    which, document, section, key = case
    node, sections = PARAMETER_FILES[which]
    path = write_file(scratch, f'{which}.yaml', yaml.safe_dump(document, allow_unicode=True))
    try:
        configs = load_sections(path, node, sections)
    except ParameterFileError as exc:
        message = str(exc)
        event('refused')
        assert message.startswith(f'{path}: '), message
        if section is not None:
            assert section in message or 'ros__parameters' in message, message
        return
    event('configs')
    assert set(configs) == set(sections)
    for name, config in configs.items():
        assert isinstance(config, sections[name])
        check_config_value(config)


@FUZZ
@given(st.one_of(st.binary(max_size=200), TEXT.map(str.encode),
                 st.sampled_from([b'[' * 5000, b'\xff\xfe/\x00*\x00', b'{a: 1, a: 2}',
                                  b'/**: {ros__parameters: {vehicle: {mass_kg: .nan}}}',
                                  b'/**: {ros__parameters: {vehicle: {mass_kg: 1e999}}}',
                                  b'/**: {ros__parameters: {vehicle: {mass_kg: 0x10}}}',
                                  b'/**: {ros__parameters: {vehicle: {mass_kg: ' + b'9' * 5000
                                  + b'}}}', b'/**: {ros__parameters: {vehicle: 2020-99-99}}',
                                  b'/**: !!float abc', b'{' * 3000])))
def test_any_parameter_file_bytes_are_configs_or_a_parameter_file_error(scratch, data):
    path = write_file(scratch, 'vehicle.yaml', data)
    try:
        configs = load_sections(path, '/**', {'vehicle': VehicleParams})
    except ParameterFileError as exc:
        assert str(exc).startswith(f'{path}: '), str(exc)
        return
    check_config_value(configs['vehicle'])


DEFAULTS = (True, 1.5, 3, (1.0, 2.0), (1, 2), (), 'text')


@FUZZ
@given(st.sampled_from(DEFAULTS), YAML_VALUES)
def test_coerce_like_gives_the_default_kind_or_a_value_error_naming_the_key(default, value):
    try:
        result = coerce_like(default, value, 'section.key')
    except ValueError as exc:
        assert str(exc).startswith('section.key: '), str(exc)
        return
    assert type(result) is type(default)
    if isinstance(default, tuple) and default:
        assert all(type(v) is type(default[0]) for v in result)


@FUZZ
@given(st.sampled_from([CascadeConfig, MissionConfig, EkfConfig, VehicleParams]),
       st.dictionaries(st.one_of(st.sampled_from(['kp_pos_xy', 'mass_kg', 'cruise_speed_mps',
                                                  'gravity_mps2', 'inertia_kgm2',
                                                  'accel_noise_density', 'max_tilt_rad']),
                                 TEXT), YAML_VALUES, max_size=3))
def test_dataclass_from_mapping_gives_a_config_or_a_value_error_naming_where(cls, values):
    try:
        config = dataclass_from_mapping(cls, values, 'fuzz.yaml: section')
    except ValueError as exc:
        assert str(exc).startswith('fuzz.yaml: section'), str(exc)
        return
    check_config_value(config)


# -- mission files ------------------------------------------------------------------------------
def default_mission() -> dict:
    from quad_common.paths import resolve_config_file

    return yaml.safe_load(resolve_config_file('default', 'missions').read_text())


MISSION_KEYS = ('world', 'start', 'goal', 'hidden_ids', 'planner', 'mode', 'resolution_m',
                'resolution_3d_m', 'seed', 'composed', 'realtime', 'timeout_s', 'speed')


@st.composite
def mutated_mission(draw) -> object:
    """The default mission with one hostile value (a point of hostile numbers, a list of
    the right length or not, anything), a key removed, or not a mapping at all."""
    mission = default_mission()
    key = draw(st.sampled_from(MISSION_KEYS))
    kind = draw(st.sampled_from(['value', 'point', 'delete', 'document']))
    if kind == 'value':
        mission[key] = draw(st.one_of(HOSTILE_NUMBERS, YAML_VALUES))
    elif kind == 'point':
        mission[key] = draw(st.lists(HOSTILE_NUMBERS, min_size=2, max_size=4))
    elif kind == 'delete':
        mission.pop(key, None)
    else:
        return draw(YAML_VALUES)
    return mission


FUZZ_FIND = FUZZ


@FUZZ_FIND
@given(mutated_mission())
def test_a_mutated_mission_file_is_settings_or_a_usage_error(scratch, document):
    from quad_bringup.flight import FlyConfig, load_mission

    path = write_file(scratch, 'mission.yaml', yaml.safe_dump(document, allow_unicode=True))
    try:
        settings = load_mission(str(path))
    except UsageError as exc:
        assert f'mission file {path}' in str(exc) or repr(str(path)) in str(exc), str(exc)
        return
    assert isinstance(settings, dict)
    assert set(settings) <= set(FlyConfig.__dataclass_fields__)


@FUZZ_FIND
@given(st.binary(max_size=100).map(lambda b: b'\xff' + b))  # never UTF-8
def test_mission_bytes_that_are_not_text_are_a_usage_error(scratch, data):
    from quad_bringup.flight import load_mission

    path = write_file(scratch, 'mission.yaml', data)
    with pytest.raises(UsageError):
        load_mission(str(path))


@FUZZ_FIND
@given(mutated_mission())
def test_a_mutated_mission_checks_into_a_config_or_a_usage_error(scratch, document):
    from quad_bringup.flight import FlyConfig, check_config, load_mission

    path = write_file(scratch, 'mission.yaml', yaml.safe_dump(document, allow_unicode=True))
    try:
        config = FlyConfig(**load_mission(str(path)))
        check_config(config)
    except UsageError:
        return
    for name, kind in (('world', str), ('planner', str), ('mode', str), ('seed', int),
                       ('composed', bool), ('realtime', bool)):
        assert isinstance(getattr(config, name), kind), name
    for name in ('resolution_m', 'resolution_3d_m', 'timeout_s'):
        value = getattr(config, name)
        assert isinstance(value, float) and math.isfinite(value) and value > 0, name
    assert all(isinstance(i, int) and not isinstance(i, bool) for i in config.hidden_ids)
