"""The registry and `smcosim blocks`: every level of a block shares one port interface."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from models import registry
from orchestrator.cli import main


def test_levels_of_one_block_share_their_ports():
    assert registry.check_interfaces() == []


def test_every_registered_block_builds_and_names_units():
    """The built-in ones (user blocks that other tests of this process loaded may leave a
    description out)."""
    for block, level in registry.catalogue(registry.BUILT_IN):
        blk = registry.create(block, level)
        assert blk.name == block and blk.level == level
        for group in (blk.inputs, blk.outputs, blk.parameters, blk.states):
            for v in group:
                assert v.unit, f"{block}/{level}: {v.name} has no unit"
                assert v.description, f"{block}/{level}: {v.name} has no description"


def test_blocks_json_lists_every_level_with_ports(capsys):
    assert main(["blocks", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    assert {(e["block"], e["level"]) for e in entries} == set(registry.catalogue())
    for e in entries:
        assert set(e) >= {"block", "level", "inputs", "outputs", "parameters"}
        for port in e["inputs"] + e["outputs"] + e["parameters"]:
            assert set(port) >= {"name", "unit"}


def test_blocks_text_output(capsys):
    assert main(["blocks", "dc_motor"]) == 0
    out = capsys.readouterr().out
    assert "dc_motor / first_order" in out and "pin.v [V]" in out


def test_unknown_block_is_an_input_error(capsys):
    assert main(["blocks", "no_such_block"]) == 2
    assert "unknown block 'no_such_block'" in capsys.readouterr().err


def test_unknown_level_names_the_known_levels():
    with pytest.raises(registry.UnknownBlockError, match="first_order"):
        registry.create("dc_motor", "quantum")


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "orchestrator.cli", "blocks", "--json"],
                         capture_output=True, text=True, check=True).stdout
    assert json.loads(out)
