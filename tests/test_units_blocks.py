"""Unit checks of Python blocks (BlockBuilder) as of YAML equation blocks, and the cycles rule
(pint takes 1 Hz as 1 rad/s) in both, through the command line (``smcosim blocks --library``).

The expected values are hand computations: 1000 mm per m, f_n = sqrt(k/m)/(2 pi).
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

import models
from test_user_blocks import cli  # noqa: F401 - the in-process command line fixture

CART = '''
import casadi as ca
from models import BlockBuilder, register


@register("cart", "first")
def first():
    b = BlockBuilder("cart", "first", "a cart pushed by a force")
    m = b.parameter("m", "kg", 2.0, "mass")
    k = b.parameter("k", "N/m", 50.0, "spring")
    u = b.input("u", "N", 0.0, "force")
    x = b.state("x", "m", 0.0, "position")
    v = b.state("v", "m/s", 0.0, "speed")
    b.der(x, v)
    b.der(v, {der_v})
    b.derived("f_n", "Hz", {f_n}, "natural frequency")
    b.output("x_mm", "mm", {x_mm}, "position in mm")
    return b.build()
'''
RIGHT = {"der_v": "(u - k*x)/m", "f_n": "ca.sqrt(k/m)/(2*ca.pi)",
         "x_mm": 'b.constant("mm_per_m", "mm/m", 1000.0, "mm in a metre") * x'}


def cart(tmp_path: pathlib.Path, **wrong: str) -> pathlib.Path:
    path = tmp_path / "cart.py"
    path.write_text(CART.format(**(RIGHT | wrong)))
    return path


def test_a_right_python_block_builds_and_computes_in_its_units(tmp_path, cli):
    code, _, err = cli("blocks", "--library", str(cart(tmp_path)), "cart")
    assert code == 0, err
    blk = models.create("cart")
    assert blk.parameter_values()["f_n"] == pytest.approx(math.sqrt(50.0 / 2.0) / (2 * math.pi))
    y = blk.functions["output"](0, [0.25, 0.0], [], [0.0], blk.parameter_vector())
    assert float(y) == pytest.approx(250.0)  # 0.25 m = 250 mm


@pytest.mark.parametrize("wrong, named, why", [
    ({"x_mm": "x"}, "output 'x_mm'", "'x' is in m (a factor of 1000 apart"),
    ({"der_v": "u/m + x"}, "der(v)", "'(u/m)' is in N / kg but 'x' is in m"),
    ({"f_n": "ca.sqrt(k/m)"}, "derived parameter 'f_n' must be in Hz", "differ in cycles"),
    ({"der_v": "(u - k*x)/m * ca.sin(x/m)"}, "der(v)", "the argument of sin"),
])
def test_a_python_block_with_mixed_units_exits_2_naming_block_and_equation(
        tmp_path, cli, wrong, named, why):
    path = cart(tmp_path, **wrong)
    code, _, err = cli("blocks", "--library", str(path))
    assert code == 2, err
    assert str(path) in err and "cart/first" in err, err
    assert named in err and why in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


PLANT = '''
blocks:
  oscillator:
    parameters:
      m: {unit: kg, value: 1.0}
      k: {unit: N/m, value: 40.0}
      omega_n: {unit: rad/s, value: sqrt(k/m)}
      f_n: {unit: Hz, value: "FREQUENCY"}
    inputs:
      f: {unit: Hz, start: 2.0}
    states:
      x: {unit: m, start: 0.1}
    outputs:
      wave: {unit: "1"}
    equations:
      der(x): -omega_n*x
      wave: WAVE
'''


def oscillator(tmp_path: pathlib.Path, frequency: str, wave: str) -> pathlib.Path:
    path = tmp_path / "oscillator.yaml"
    path.write_text(PLANT.replace("FREQUENCY", frequency).replace("WAVE", wave))
    return path


@pytest.mark.parametrize("frequency, wave, line_text", [
    ("sqrt(k/m)", "sin(2*pi*f*time)", "f_n:"),    # an angular frequency declared in Hz
    ("omega_n/(2*pi)", "sin(f*time)", "wave: sin"),  # cycles into sin: 2 pi short
])
def test_yaml_hz_against_rad_s_is_a_unit_mismatch(tmp_path, cli, frequency, wave, line_text):
    path = oscillator(tmp_path, frequency, wave)
    code, _, err = cli("blocks", "--library", str(path))
    assert code == 2, err
    line = next(i for i, t in enumerate(path.read_text().splitlines(), 1) if line_text in t)
    assert f"{path}: line {line}:" in err and "differ in cycles" in err, err
    assert "2*pi*f" in err  # how to write it


def test_yaml_frequency_written_with_its_2_pi_builds_with_the_hand_value(tmp_path, cli):
    path = oscillator(tmp_path, "sqrt(k/m)/(2*pi)", "sin(2*pi*f*time)")
    code, _, err = cli("blocks", "--library", str(path), "oscillator")
    assert code == 0, err
    blk = models.create("oscillator")
    assert blk.parameter_values()["f_n"] == pytest.approx(math.sqrt(40.0) / (2 * math.pi))
    wave = blk.functions["output"](0.1, [0.1], [], [2.0], blk.parameter_vector())
    assert float(wave) == pytest.approx(np.sin(2 * np.pi * 2.0 * 0.1))


ROTOR = '''
blocks:
  rotor:
    inputs:
      w: {unit: rad/s}
    states:
      phi: {unit: rad, start: 0}
    outputs:
      angle: {unit: rad}
    equations:
      der(phi): w
      angle: phi
'''


def spun(tmp_path: pathlib.Path, cli, connection: dict) -> tuple[int, str]:
    """A rotor driven by a constant 1 Hz through ``connection``: (exit code, stderr)."""
    import yaml
    (tmp_path / "rotor.yaml").write_text(ROTOR)
    (tmp_path / "spin.yaml").write_text(yaml.safe_dump({
        "name": "spin", "libraries": ["rotor.yaml"],
        "components": {"rotor": {"block": "rotor"}},
        "stimuli": {"turns": {"type": "constant", "value": 1.0, "unit": "Hz"}},
        "connections": [{"from": "turns.y", "to": "rotor.w"} | connection],
        "experiment": {"stop": 1.0, "step": 0.01, "mode": "compiled"},
        "record": ["rotor.angle"]}))
    code, _, err = cli("run", "spin.yaml", "-o", "out", "--quiet", cwd=tmp_path)
    return code, err


def test_a_connection_from_hz_to_rad_s_needs_its_2_pi(tmp_path, cli):
    code, err = spun(tmp_path, cli, {})
    assert code == 2, err
    assert "turns.y -> rotor.w" in err and "differ in cycles" in err and "scale" in err, err
    code, err = spun(tmp_path, cli, {"scale": 2 * math.pi})
    assert code == 0, err
    table = np.loadtxt(tmp_path / "out" / "results" / "spin" / "results.csv", delimiter=",",
                       skiprows=1)
    assert table[-1, 0] == pytest.approx(1.0)
    assert table[-1, 1] == pytest.approx(2 * math.pi, rel=1e-9)  # one turn in 1 s


DIAL = '''
blocks:
  dial:
    inputs:
      theta: {unit: deg}
    outputs:
      reading: {unit: deg}
    equations:
      reading: theta
'''


@pytest.mark.parametrize("unit, expected", [("rad", None), ("1", "differ in angles")])
def test_a_number_into_an_angle_in_degrees_is_refused_an_angle_converts(
        tmp_path, cli, unit, expected):
    import yaml
    (tmp_path / "dial.yaml").write_text(DIAL)
    (tmp_path / "s.yaml").write_text(yaml.safe_dump({
        "name": "dial", "libraries": ["dial.yaml"],
        "components": {"dial": {"block": "dial"}},
        "stimuli": {"angle": {"type": "constant", "value": math.pi / 2, "unit": unit}},
        "connections": [{"from": "angle.y", "to": "dial.theta"}],
        "experiment": {"stop": 0.02, "step": 0.01}, "record": ["dial.reading"]}))
    code, _, err = cli("run", "s.yaml", "-o", "out", "--quiet", cwd=tmp_path)
    if expected is not None:  # pint would read pi/2 as radians: 90 "deg" from a number
        assert code == 2 and expected in err and "angle.y -> dial.theta" in err, err
        return
    assert code == 0, err
    table = np.loadtxt(tmp_path / "out" / "results" / "dial" / "results.csv", delimiter=",",
                       skiprows=1)
    np.testing.assert_allclose(table[:, 1], 90.0, rtol=1e-12)  # pi/2 rad = 90 deg
