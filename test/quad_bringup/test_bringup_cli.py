"""The quad command: help, and bad input answered with a clear message and exit code 2."""
from __future__ import annotations

import pytest

from harness import run_quad
from quad_bringup.arguments import EXIT_BAD_INPUT
from quad_bringup.commands.main import main


def test_help_lists_the_subcommands():
    result = run_quad('--help')
    assert result.returncode == 0
    for command in ('launch', 'bag'):
        assert command in result.stdout
    bag = run_quad('bag', '--help')
    assert bag.returncode == 0
    for verb in ('record', 'info', 'play'):
        assert verb in bag.stdout


@pytest.mark.parametrize('argv, message', [
    (['launch', 'no/such/graph.yaml'], 'file not found: no/such/graph.yaml'),
    (['launch', 'no_such_graph'], 'file not found: no_such_graph'),
    (['bag', 'info', '{tmp}/missing'], 'does not exist'),
    (['bag', 'play', '{tmp}/missing'], 'does not exist'),
    (['bag', 'info', '{tmp}/empty'], 'holds no .mcap file'),
    (['bag', 'info', '{tmp}/notabag.mcap'], 'is not an MCAP file'),
    (['bag', 'info', '{tmp}/badmeta'], 'unreadable metadata.yaml'),
    (['bag', 'record', '-o', '{tmp}/x'], 'give topics to record, or -a'),
    (['bag', 'record', '-a', '-o', '{tmp}/full'], 'already exists and is not empty'),
    (['bag', 'play', '{tmp}/notabag.mcap', '--rate', '-1'], 'is not an MCAP file'),
    (['launch', '{tmp}/unknown_pkg.yaml'], "package 'nope' is not installed"),
])
def test_bad_input_exits_2_naming_the_problem(tmp_path, capsys, argv, message):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'f').write_text('x')
    (tmp_path / 'notabag.mcap').write_text('hello, not a bag')
    (tmp_path / 'badmeta').mkdir()
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text('{not: [yaml')
    (tmp_path / 'unknown_pkg.yaml').write_text('nodes: [{name: a, package: nope, module: m}]')
    code = main([a.replace('{tmp}', str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert err.startswith('quad: error: ')
    assert message in err


def test_play_rejects_a_bad_rate(tmp_path, capsys):
    from bag_helpers import write_small_bag
    bag = write_small_bag(tmp_path / 'bag', count=3)
    assert main(['bag', 'play', str(bag), '--rate', '-1']) == EXIT_BAD_INPUT
    assert '--rate must be > 0' in capsys.readouterr().err


def test_the_console_script_reports_bad_input_too(tmp_path):
    result = run_quad('bag', 'info', str(tmp_path / 'nothing'))
    assert result.returncode == 2
    assert 'does not exist' in result.stderr
