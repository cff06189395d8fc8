"""FMU ports of every type in the native C loop (orchestrator/stepping/fastloop.py, its typed
access groups) against the Python reference master (``fast=False``) and the FMI rule of
fmus/fmu_instance.py: into an integer or enumeration input a value is rounded half away from
zero and range-checked, into a Boolean ``value != 0``; FMI 3.0 arrays are set and read whole.

The FMUs are the hand-written C test FMUs of tests/data/fmi_models/ (not our exporter):

* the feedthrough of every type (FMI 1.0/2.0: Real, Integer, Boolean, Enumeration; FMI 3.0:
  Float64 ... UInt64, Boolean, Enumeration) driven by a symbolic ramp through scaled connections:
  native, no fallback, bit for bit the reference, Jacobi and Gauss-Seidel; 2.5 -> 3, -2.5 -> -3,
  -0.5 -> -1, Booleans -0.3 and 0.075 -> true, 0 -> false (the rounding table written out),
  each input recorded as the FMU received it (Float32 as the nearest float);
* a value out of a type's range (or not finite) fails both paths at the same instant with the
  same message and rows;
* the bouncing ball's Int32 ``bounces`` into a symbolic block, as FMI 1.0, 2.0 and 3.0: bit
  for bit the reference, the height as the ideal ball's, the bounce count as its bounce times
  say; an algebraic loop through Integer and Real ports (rounding inside the iteration);
* FMI 1.0 Co-Simulation FMUs are native too (``fmiDoStep`` with newStep, no FMU state): the
  feedthrough, the ball, the stair whose failing step stops both paths at the same instant;
* the FMI 3.0 array model with one element of a parameter array driven (the other elements keep
  the values set before the run and their start values), through ``smcosim run``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import yaml

import fmi_test_models as T
from models.block import Block, BlockBuilder
from models.errors import SimulationFailure
from native_paths import (assert_equal_by_solver, assert_identical, gain_block,
                          native_and_reference, run_natively_as_reference)
from orchestrator.system import System

#: the ramp's communication step (s): a binary fraction, so the ramp's values are exact
STEP = 0.25


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(model name, FMI version) -> the hand-written C test FMU."""
    return T.builder(tmp_path_factory.mktemp("fmi_models"))


def clock_block() -> Block:
    """y = t (s)."""
    b = BlockBuilder("clock", "time", "y = t")
    b.output("y", "1", b.t / b.constant("second", "s", 1.0, "the unit of time"), "time in s")
    return b.build()


def step_block(height: float) -> Block:
    """y = 0 before 0.75 s, ``height`` from then on."""
    b = BlockBuilder("step", "at_0_75", "a step at 0.75 s")
    b.output("y", "1", ca.if_else(b.t >= 0.75, height, 0.0), "step")
    return b.build()


def sum_block() -> Block:
    """y = a + b (no state): a symbolic reader of FMU outputs (a count and a height)."""
    b = BlockBuilder("sum", "static", "y = a + b")
    a, c = b.input("a", "1", 0.0, "a count"), b.input("b", "m", 0.0, "a height")
    metre = b.constant("metre", "m", 1.0, "a count as a height")
    b.output("y", "m", a * metre + c, "their sum (a test signal)")
    return b.build()


#: input -> (scale, offset) of the ramp into it: each type sees halves, negatives where it
#: has them and values near the top of its range
DRIVE = {"Float64_in": (1.1, -0.3), "Float32_in": (0.1, 0.0), "Int8_in": (1.0, -1.5),
         "UInt8_in": (100.0, 50.0), "Int16_in": (-1.0, 0.5), "UInt16_in": (1.0, 0.5),
         "Int32_in": (-1.0, -0.25), "UInt32_in": (1e9, 2.25e9),
         "Int64_in": (2.0 ** 61, -0.5), "UInt64_in": (2.0 ** 62, 0.0),
         "Boolean_in": (0.3, -0.3), "Enumeration_in": (2.0, -2.5), "discrete_in": (1.0, 0.125)}


def feedthrough_system(fmus, version: int) -> tuple[System, list[str]]:
    """The ramp into every numeric input of the feedthrough FMU (by :data:`DRIVE`); the
    recorded signals (inputs and outputs)."""
    s = System(f"ft{version}")
    s.add_block("clock", clock_block(), step=STEP)
    spec = s.add_fmu("f", str(fmus("feedthrough", version, "cs")), interface="cs", step=STEP)
    names = [p.name for p in spec.inputs]
    for name in names:
        scale, offset = DRIVE[name]
        s.connect("clock.y", f"f.{name}", scale=scale, offset=offset)
    record = [f"f.{n}" for n in names] + [f"f.{n.replace('_in', '_out')}" for n in names]
    return s, record


def rounded(v: np.ndarray) -> np.ndarray:
    """Round half away from zero (the FMI rule of fmus/fmu_instance.py), from Python's exact
    decimal rounding rather than the floor formula the C loop and Element.convert use."""
    from decimal import ROUND_HALF_UP, Decimal
    return np.array([float(Decimal(x).quantize(Decimal(1), ROUND_HALF_UP)) for x in v])


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_every_port_type_is_native_and_equals_the_reference(fmus, version, algorithm):
    system, record = feedthrough_system(fmus, version)
    assert len(record) == (26 if version == 3 else 10)  # every type but String
    native, reference = native_and_reference(system, 2.0, record=record, algorithm=algorithm)
    assert_identical(native, reference)
    t = native.time
    assert np.array_equal(t, np.arange(9) * STEP)
    for name in record[:len(record) // 2]:
        recorded, out = native[name], native[name.replace("_in", "_out")]
        scale, offset = DRIVE[name.split(".")[1]]
        given = scale * t + offset
        kind = name.split(".")[1].split("_")[0]
        if kind in ("Float64", "discrete"):
            expected = given
        elif kind == "Float32":
            expected = given.astype(np.float32).astype(float)
        elif kind == "Boolean":
            expected = (given != 0).astype(float)
        else:
            expected = rounded(given)
        assert np.array_equal(out, expected), name
        assert np.array_equal(recorded, expected), name  # recorded as the FMU received it
    # the rule written out: halves away from zero, Booleans true for any non-zero value
    written = {"Int8": [-2, -1, -1, -1, -1, 0, 0, 0, 1],  # -1.5 -1.25 ... 0.5
               "Int16": [1, 0, 0, 0, -1, -1, -1, -1, -2],  # 0.5 0.25 ... -1.5
               "UInt16": [1, 1, 1, 1, 2, 2, 2, 2, 3],  # 0.5 0.75 ... 2.5
               "Enumeration": [-3, -2, -2, -1, -1, 0, 1, 1, 2],  # -2.5 -2 -1.5 ... 1.5
               "Int32": [0, -1, -1, -1, -1, -2, -2, -2, -2],  # -0.25 -0.5 ... -2.25
               "Boolean": [1, 1, 1, 1, 0, 1, 1, 1, 1]}  # -0.3 -0.225 ... 0 0.075 ...
    for kind, values in written.items():
        if f"f.{kind}_out" in native.names:
            assert list(native[f"f.{kind}_out"]) == values, kind
    if version == 3:  # 64-bit values beyond 2^53 pass exactly (binary fractions)
        assert native["f.UInt64_out"][-1] == 2.0 ** 63 and native["f.Int64_out"][-1] == 2.0 ** 62
        assert native["f.Float32_out"][1] == float(np.float32(0.025)) != 0.025


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the reference's
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])  # connection: 2 * 1e308
@pytest.mark.parametrize("version,port,height,scale,message", [
    (3, "UInt8_in", 1.0, 256.0, "256.0 is out of the range [0, 255] of UInt8"),
    (3, "Int64_in", 1.0, 2.0 ** 63, "9.223372036854776e+18 is out of the range "
     "[-9223372036854775808, 9223372036854775807] of Int64"),  # 2^63 - 1 is no double
    (3, "UInt64_in", 1.0, -0.5, "-0.5 is out of the range [0, 18446744073709551615] of UInt64"),
    (3, "Enumeration_in", 1.0, 2.0 ** 64, "1.8446744073709552e+19 is out of the range "
     "[-9223372036854775808, 9223372036854775807] of Enumeration"),
    (2, "Int32_in", 1.0, 2147483647.5, "2147483647.5 is out of the range "
     "[-2147483648, 2147483647] of Integer"),  # rounded away from zero first
    (2, "Int32_in", 2.0, 1e308, "inf is not a Integer value"),
    (3, "Float32_in", 1.0, 2.0 ** 128 - 2.0 ** 103, "3.4028235677973366e+38 is out of the "
     "range of Float32 (it rounds to infinity: |value| >= 3.40282357e+38)"),  # was inf
    (1, "Enumeration_in", 1.0, -2.0 ** 63 - 2.0 ** 11, "-9.223372036854778e+18 is out of the "
     "range [-9223372036854775808, 9223372036854775807] of Enumeration"),
])
def test_a_value_out_of_range_fails_both_paths_alike(fmus, version, port, height, scale,
                                                     message, algorithm):
    """A step at 0.75 s drives the input out of its type's range: both paths fail at the same
    instant with the same message and keep the same three rows before it, under both masters
    at 0.75 s, setting the input at that exchange (Gauss-Seidel took the step block's value
    of 0.75 s early, over the step from 0.5 s, before the interface-timing fix)."""
    s = System("range")
    s.add_block("step", step_block(height), step=STEP)
    s.add_fmu("f", str(fmus("feedthrough", version, "cs")), interface="cs", step=STEP)
    s.connect("step.y", f"f.{port}", scale=scale)
    out = f"f.{port.replace('_in', '_out')}"
    runs = []
    for fast in (True, False):
        with pytest.raises(SimulationFailure) as failure:
            s.run(2.0, fast=fast, progress=False, record=[f"f.{port}", out],
                  algorithm=algorithm)
        runs.append(failure.value)
    native, reference = runs
    t = 0.75
    assert str(native) == str(reference) == \
        f"component 'f' at t = {t} s: value for input {port}: {message}"
    assert native.component == reference.component == "f"
    assert native.time == reference.time == t
    assert_identical(native.result, reference.result)
    assert not native.result.complete and list(native.result.time) == [0.0, 0.25, 0.5]
    assert list(native.result[out]) == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("solver", ["fixed_point", "newton"])
@pytest.mark.parametrize("version", [2, 3])
def test_an_algebraic_loop_through_integer_and_float_ports(fmus, version, solver):
    """The feedthrough's outputs depend on all its inputs: Int32_out -> n = 0.5 m + 3 ->
    Int32_in and Float64_out -> x = 0.5 y + 1 -> Float64_in are one loop, iterated with every
    trial rolled back through the FMU state; its solution: x = 2, and the integer fixed point
    m = round(0.5 m + 3) = 6 (0 -> 3 -> 4.5 rounds to 5 -> 5.5 to 6 -> 6)."""
    s = System("loop")
    s.add_fmu("f", str(fmus("feedthrough", version)), interface="cs", step=0.1)
    s.add_block("n", gain_block(), parameters={"r": 3.0}, step=0.1)
    s.add_block("x", gain_block(), step=0.1)
    s.connect("f.Int32_out", "n.u")
    s.connect("n.y", "f.Int32_in")
    s.connect("f.Float64_out", "x.u")
    s.connect("x.y", "f.Float64_in")
    record = ["f.Int32_in", "f.Int32_out", "f.Float64_out"]
    native, reference = native_and_reference(s, 0.5, record=record, loop_solver=solver)
    assert_equal_by_solver(native, reference, solver)
    assert np.all(native["f.Int32_out"] == 6)  # (Newton's last trial: 6 within its tolerance)
    assert np.allclose(native["f.Int32_in"], 6.0, rtol=0, atol=1e-6)
    assert np.allclose(native["f.Float64_out"], 2.0, rtol=0, atol=1e-8)


def test_an_fmi1_step_that_fails_stops_both_paths_at_the_same_instant(fmus):
    """The FMI 1.0 stair ends at its third event (1.5 s) by returning fmiDiscard from
    fmiDoStep (FMI 1.0 has no own stop): the step from 1.4 s fails on both paths, after the
    same rows. (FMPy declares fmiDoStep to return a string; fmus/fmu_instance.py reads the
    status.)"""
    s = System("stair")
    s.add_fmu("f", str(fmus("stair", 1, "cs")), step=0.1)
    s.add_block("sum", sum_block(), step=0.1, start={"b": 0.0})
    s.connect("f.y", "sum.a")
    failures = []
    for fast in (True, False):
        with pytest.raises(SimulationFailure) as failure:
            s.run(3.0, fast=fast, progress=False)
        failures.append(failure.value)
    native, reference = failures
    assert native.time == reference.time == pytest.approx(1.4)
    assert "status 2" in str(native) and "status 2" in str(reference)
    assert_identical(native.result, reference.result)
    assert list(native.result["f.counter"]) == [0] * 5 + [1] * 5 + [2] * 5  # 0 ... 1.4 s
    assert np.array_equal(native.result["sum.y"], native.result["f.y"])


def bounce_times(stop: float, h0=1.0, g=9.81, e=0.7) -> list[float]:
    """The ideal ball's bounce instants before ``stop``: t_1 = sqrt(2 h0 / g), then flights of
    2 e^k g t_1 / g."""
    t1 = np.sqrt(2 * h0 / g)
    times, speed = [t1], e * g * t1
    while times[-1] + 2 * speed / g < stop:
        times.append(times[-1] + 2 * speed / g)
        speed *= e
    return times


@pytest.mark.parametrize("version", [1, 2, 3])
def test_the_bouncing_balls_integer_count_feeds_a_symbolic_block_natively(fmus, version):
    s = System("ball")
    s.add_fmu("ball", str(fmus("bouncing_ball", version, "cs")), interface="cs", step=0.01)
    s.add_block("sum", sum_block(), step=0.01)
    s.connect("ball.bounces", "sum.a")
    s.connect("ball.height", "sum.b")
    native, reference = native_and_reference(s, 2.0)
    assert_identical(native, reference)
    t = native.time
    assert np.max(np.abs(native["ball.height"] - T.bouncing_ball(t))) < 1e-8
    bounces = native["ball.bounces"]
    # at each communication point: the number of bounces before it
    expected = [sum(b < ti - 1e-9 for b in bounce_times(2.0)) for ti in t]
    assert np.array_equal(bounces, expected) and bounces[-1] == 4
    assert np.array_equal(native["sum.y"], bounces + native["ball.height"])  # read at once


def test_an_fmi3_array_element_is_driven_natively_the_others_kept(fmus, tmp_path):
    """`smcosim run` of the array model (y[i] = p[i] + u[i mod 2]) with p[2] (a tunable
    parameter: connected, it becomes an input) driven by the ramp, p[1] set before the run,
    u[1] driven, u[2] and p[3] left: the arrays are set whole, the elements not driven keep
    those values."""
    path = tmp_path / "arrays.yaml"
    data = {
        "name": "arrays",
        "components": {"a": {"fmu": str(fmus("arrays", 3)), "step": STEP,
                             "parameters": {"p[1]": 10.0}, "start": {"u[2]": -4.0}}},
        "stimuli": {"r": {"type": "ramp", "slope": 2.0}},
        "connections": [{"from": "r.y", "to": "a.p[2]"},
                        {"from": "r.y", "to": "a.u[1]", "scale": -1.0, "offset": 0.5}],
        "experiment": {"stop": 1.0, "step": STEP},
        "record": ["a.y[1]", "a.y[2]", "a.y[3]", "a.p[2]", "a.u[1]"]}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    table = run_natively_as_reference(path, tmp_path / "out", 1.0)
    t = table[:, 0]
    r = 2.0 * t
    assert np.array_equal(table[:, 4], r) and np.array_equal(table[:, 5], 0.5 - r)
    assert np.array_equal(table[:, 1], 10.0 + (0.5 - r))  # p[1] as set, u[1] driven
    assert np.array_equal(table[:, 2], r - 4.0)  # p[2] driven, u[2] its start value
    assert np.array_equal(table[:, 3], 3.0 + (0.5 - r))  # p[3] its start value
