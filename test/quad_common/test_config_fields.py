"""The one config-field helper (quad_common.config_field) and the configs declared with it."""
from __future__ import annotations

import dataclasses
import importlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

from quad_common.config_field import (
    ConfigError,
    config_field,
    description,
    is_config_field,
    require,
    validate,
)

ROOT = Path(__file__).resolve().parents[2]

#: Every config dataclass of the cores, by module (each validates with config_field).
CONFIGS = {
    'quad_common.vehicle': ['VehicleParams'],
    'quad_common.citygen': ['CityConfig'],
    'quad_sim.simulator': ['SimConfig'],
    'quad_sim.faults': ['FaultConfig'],
    'quad_sim.wind': ['WindConfig'],
    'quad_sim.sensors': ['ImuConfig', 'GpsConfig', 'MagnetometerConfig', 'BarometerConfig',
                         'SensorConfig'],
    'quad_sim.dynamics': ['QuadrotorConfig'],
    'quad_sim.lidar': ['LidarConfig'],
    'quad_planning.roadmap': ['PrmConfig', 'MedialConfig'],
    'quad_planning.grid': ['GridConfig'],
    'quad_planning.planner': ['PlannerConfig'],
    'quad_control.cascade': ['CascadeConfig'],
    'quad_control.pid': ['PidConfig'],
    'quad_control.mission': ['MissionConfig', 'Geofence'],
    'quad_estimation.config': ['EkfConfig'],
    'quad_evaluation.scenarios': ['NoiseConfig'],
}


def _config_classes() -> list[type]:
    return [getattr(importlib.import_module(module), name)
            for module, names in CONFIGS.items() for name in names]


def _declared_with_declare_dataclass() -> set[type]:
    """The classes every ``declare_dataclass(node, prefix, Class)`` call in src/ names."""
    found = set()
    call = re.compile(r'declare_dataclass\(\s*self,\s*\'[^\']*\',\s*(\w+)')
    for path in (ROOT / 'src').glob('*/*/*.py'):
        names = call.findall(path.read_text(encoding='utf-8'))
        if names:
            module = importlib.import_module(f'{path.parent.name}.{path.stem}')
            found.update(getattr(module, name) for name in names)
    return found


@pytest.mark.parametrize('cls', _config_classes(), ids=lambda cls: cls.__name__)
def test_every_field_of_every_config_has_a_doc_and_a_unit(cls):
    for spec in dataclasses.fields(cls):
        assert is_config_field(spec), f'{cls.__name__}.{spec.name}'
        meta = spec.metadata
        assert meta['doc'].strip(), f'{cls.__name__}.{spec.name}'
        if meta['kind'] in ('number', 'integer', 'vector'):
            assert meta['unit'].strip(), f'{cls.__name__}.{spec.name}'
            assert description(spec) == f'{meta["doc"]} [{meta["unit"]}]'
        else:
            assert meta['unit'] == '' and description(spec) == meta['doc']
    cls()  # the defaults are valid


def test_every_class_a_node_declares_as_parameters_is_a_documented_config():
    declared = _declared_with_declare_dataclass()
    assert len(declared) >= 12  # the ekf, sim, scan, controller and mission nodes' configs
    assert declared <= set(_config_classes())


class _Node:
    """Just enough of rclpy's Node for declare_dataclass: the declared descriptors."""

    def __init__(self) -> None:
        self.descriptors = {}

    def declare_parameter(self, name, value, descriptor):
        self.descriptors[name] = descriptor.description

        class _Parameter:
            pass

        parameter = _Parameter()
        parameter.value = value
        return parameter


def test_ros_parameters_are_described_by_the_field_and_never_by_a_placeholder():
    from quad_common.ros.params import declare_dataclass

    for cls in _declared_with_declare_dataclass():
        node = _Node()
        assert declare_dataclass(node, 'x', cls) == cls()
        assert node.descriptors
        for name, text in node.descriptors.items():
            spec = {f.name: f for f in dataclasses.fields(cls)}[name.removeprefix('x.')]
            assert text == description(spec)
            assert 'see the config file' not in text

    @dataclasses.dataclass(frozen=True)
    class Bare:
        gain: float = 1.0

    with pytest.raises(TypeError, match=r'Bare\.gain is not declared with config_field'):
        declare_dataclass(_Node(), 'x', Bare)


@dataclasses.dataclass(frozen=True)
class Example:
    """One field of every kind."""

    rate_hz: float = config_field(10.0, 'Hz', 'sample rate', gt=0.0)
    fraction: float = config_field(0.5, '1', 'a share', gt=0.0, le=1.0)
    limit: float = config_field(math.inf, 'N', 'largest force', ge=0.0, finite=False)
    count: int = config_field(3, '1', 'samples', integer=True, ge=1)
    sigma: tuple[float, float, float] = config_field((1.0, 1.0, 2.0), 'm', 'noise', ge=0.0)
    angles: tuple[float, ...] = config_field((0.0,), 'deg', 'rings', length=None, ge=-90.0,
                                             le=90.0)
    whole: tuple[int, int] = config_field((2, 4), 'm', 'widths', integer=True, gt=0)
    flag: bool = config_field(True, doc='on or off')
    mode: str = config_field('a', doc='the mode', choices=('a', 'b'))
    optional_m: float | None = config_field(None, 'm', 'optional length', gt=0.0,
                                            optional=True)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'count', self.count <= 10, '<= 10 (a cross-field check)')


@pytest.mark.parametrize('field, value, message', [
    ('rate_hz', 0.0, 'Example.rate_hz must be a finite number > 0 [Hz], got 0.0'),
    ('rate_hz', math.nan, 'Example.rate_hz must be a finite number > 0 [Hz], got nan'),
    ('rate_hz', math.inf, 'Example.rate_hz must be a finite number > 0 [Hz], got inf'),
    ('rate_hz', True, 'Example.rate_hz must be a finite number > 0 [Hz], got True'),
    ('rate_hz', '10', "Example.rate_hz must be a finite number > 0 [Hz], got '10'"),
    ('fraction', 1.5, 'Example.fraction must be a finite number in (0, 1] [1], got 1.5'),
    ('limit', -1.0, 'Example.limit must be a number (not NaN) >= 0 [N], got -1.0'),
    ('limit', math.nan, 'Example.limit must be a number (not NaN) >= 0 [N], got nan'),
    ('count', 2.5, 'Example.count must be a whole number >= 1 [1], got 2.5'),
    ('count', 0, 'Example.count must be a whole number >= 1 [1], got 0'),
    ('count', 11, 'Example.count must be <= 10 (a cross-field check), got 11'),
    ('sigma', (1.0, -1.0, 1.0),
     'Example.sigma must be 3 finite numbers, each >= 0 [m], got (1.0, -1.0, 1.0)'),
    ('sigma', (1.0, 1.0), 'Example.sigma must be 3 finite numbers, each >= 0 [m], got (1.0, 1.0)'),
    ('sigma', 'abc', "Example.sigma must be 3 finite numbers, each >= 0 [m], got 'abc'"),
    ('angles', (), 'Example.angles must be one or more finite numbers, each in [-90, 90] [deg], '
                   'got ()'),
    ('whole', (2.5, 4), 'Example.whole must be 2 whole numbers, each > 0 [m], got (2.5, 4)'),
    ('flag', 1, 'Example.flag must be true or false, got 1'),
    ('mode', 'c', "Example.mode must be one of 'a', 'b', got 'c'"),
    ('optional_m', 0.0, 'Example.optional_m must be a finite number > 0 [m], got 0.0'),
])
def test_every_bad_value_fails_alike_naming_class_field_bound_unit_and_value(field, value,
                                                                              message):
    with pytest.raises(ConfigError) as caught:
        Example(**{field: value})
    assert str(caught.value) == message
    assert caught.value.key == field
    assert isinstance(caught.value, ValueError)


def test_values_are_normalized_and_defaults_kept_as_they_are():
    config = Example(rate_hz=5, count=4.0, sigma=[1, 2, 3], angles=np.array([-15, 15]),
                     whole=(2.0, np.int64(6)), flag=np.bool_(False), optional_m=np.float64(2))
    assert type(config.rate_hz) is float and config.rate_hz == 5.0
    assert type(config.count) is int and config.count == 4
    assert config.sigma == (1.0, 2.0, 3.0) and all(type(v) is float for v in config.sigma)
    assert config.angles == (-15.0, 15.0)
    assert config.whole == (2, 6) and all(type(v) is int for v in config.whole)
    assert config.flag is False
    assert type(config.optional_m) is float
    assert Example().limit == math.inf and Example().optional_m is None
    default = Example()
    assert Example(sigma=default.sigma).sigma is default.sigma  # an exact tuple is kept


def test_sensor_config_error_is_the_common_error():
    from quad_sim.sensors import SensorConfigError, SensorConfigFileNotFoundError

    assert SensorConfigError is ConfigError
    assert issubclass(SensorConfigFileNotFoundError, ConfigError)
    assert issubclass(SensorConfigFileNotFoundError, FileNotFoundError)


def test_a_config_with_a_plain_field_is_a_programming_error():
    @dataclasses.dataclass(frozen=True)
    class Mixed:
        a: float = config_field(1.0, 'm', 'a length')
        b: float = 2.0

        def __post_init__(self) -> None:
            validate(self)

    with pytest.raises(TypeError, match=r'Mixed\.b is not declared with config_field'):
        Mixed()


def test_a_field_needs_a_doc_and_a_unit_where_it_has_one():
    with pytest.raises(TypeError, match='doc'):
        config_field(1.0, 'm', '')
    with pytest.raises(TypeError, match='unit'):
        config_field(1.0, '', 'a length')
    with pytest.raises(TypeError, match='no unit'):
        config_field(True, 'm', 'a flag')
    with pytest.raises(TypeError, match='one lower bound'):
        config_field(1.0, 'm', 'a length', ge=0.0, gt=0.0)
