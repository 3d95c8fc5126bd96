"""config/control.yaml: it is the cores' defaults, and bad files are refused naming the key."""
from __future__ import annotations

from pathlib import Path

import pytest

from quad_common.param_file import ParameterFileError, coerce_like, load_sections
from quad_control.cascade import CascadeConfig
from quad_control.config import ControlConfig, load_control_config
from quad_control.mission import MissionConfig

ROOT = Path(__file__).resolve().parents[2]
CONTROL = ROOT / 'config' / 'control.yaml'


def test_the_shipped_file_is_the_defaults_of_the_cores():
    # one place for every number: the dataclasses' defaults and the file agree
    assert load_control_config(CONTROL) == ControlConfig()
    assert load_control_config() == ControlConfig()  # the installed copy


def _write(tmp_path, text: str) -> Path:
    path = tmp_path / 'control.yaml'
    path.write_text(text)
    return path


@pytest.mark.parametrize('text, message', [
    ('/**:\n  ros__parameters:\n    cascade:\n      kp_bnak: 3.0\n', 'cascade.kp_bnak: unknown'),
    ('/**:\n  ros__parameters:\n    cascade:\n      kp_bank: fast\n', 'cascade.kp_bank'),
    ('/**:\n  ros__parameters:\n    cascade:\n      kp_pqr: 3.0\n', 'cascade.kp_pqr'),
    ('/**:\n  ros__parameters:\n    cascade:\n      max_tilt_rad: 2.0\n', 'max_tilt_rad'),
    ('/**:\n  ros__parameters:\n    mission:\n      plan_timeout_s: -1.0\n', 'plan_timeout_s'),
    ('/**:\n  ros__parameters:\n    cascdae: {}\n', 'cascdae: unknown section'),
    ('controller:\n  ros__parameters: {}\n', "controller: unknown key (expected only '/**')"),
    ('/**: 3\n', 'expected the key /**.ros__parameters'),
    ('/**:\n  params: {}\n', 'ros__parameters'),
    ('/**: [1, 2\n', 'not valid YAML'),
])
def test_a_bad_file_is_refused_naming_the_file_and_key(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ParameterFileError, match='control.yaml') as info:
        load_control_config(path)
    assert message in str(info.value)


def test_a_partial_file_keeps_the_other_defaults_and_converts_integers(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    cascade:\n      kp_bank: 12\n'
                            '      kp_pqr: [90, 90, 5]\n')
    config = load_control_config(path)
    assert config.cascade.kp_bank == 12.0 and isinstance(config.cascade.kp_bank, float)
    assert config.cascade.kp_pqr == (90.0, 90.0, 5.0)
    assert config.cascade.kp_pos_xy == CascadeConfig().kp_pos_xy
    assert config.mission == MissionConfig()


def test_a_missing_file_says_so(tmp_path):
    with pytest.raises(FileNotFoundError, match='nothere.yaml'):
        load_sections(tmp_path / 'nothere.yaml', '/**', {'cascade': CascadeConfig})


def test_values_are_coerced_like_their_defaults():
    assert coerce_like(1.0, 3, 'x') == 3.0
    assert coerce_like((1.0, 2.0), [3, 4], 'x') == (3.0, 4.0)
    assert coerce_like(3, 4.0, 'x') == 4
    for default, value in ((1.0, True), (3, 4.5), (True, 1), ((1.0,), 'ab'), ('a', 3)):
        with pytest.raises(ValueError, match='x'):
            coerce_like(default, value, 'x')
