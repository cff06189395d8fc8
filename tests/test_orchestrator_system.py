"""System building, timing and recording: unit conversion, connector causality, the integer time
base, incremental files and incomplete runs."""
from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest

from models.block import BlockBuilder
from models.errors import InputError, SimulationFailure
from orchestrator.output.recording import read_binary
from orchestrator.system import System
from orchestrator.stepping.timing import TimeBase, derive_tick


def source(unit: str = "rad/s", value: float = 2.0 * math.pi):
    b = BlockBuilder("src", "const", "constant source")
    k = b.parameter("k", unit, value, "value")
    b.output("y", unit, k, "value")
    return b.build()


def sink(unit: str):
    b = BlockBuilder("sink", "pass", "y = u")
    u = b.input("u", unit, 0.0, "input")
    b.output("y", unit, u, "copy")
    return b.build()


def test_compatible_units_are_converted_and_scaled():
    s = System()
    s.add_block("a", source(), step=0.1)
    s.add_block("b", sink("rpm"), step=0.1)
    s.add_block("c", sink("rad/s"), step=0.1)
    s.connect("a.y", "b.u")  # 2 pi rad/s = 60 rpm
    s.connect("b.y", "c.u", scale=2.0, offset=1.0)  # 2 * (60 rpm in rad/s) + 1
    r = s.run(0.2, progress=False)
    np.testing.assert_allclose(r["b.u"], 60.0)
    np.testing.assert_allclose(r["c.u"], 2.0 * 2.0 * math.pi + 1.0)


def test_connection_errors_name_the_ports():
    s = System()
    s.add_block("a", source("m"), step=0.1)
    s.add_block("b", sink("s"), step=0.1)
    s.add_block("c", sink("m"), step=0.1)
    with pytest.raises(InputError, match="unit mismatch on a.y -> b.u"):
        s.connect("a.y", "b.u")
    s.connect("a.y", "c.u")
    with pytest.raises(InputError, match="c.u is connected twice"):
        s.connect("a.y", "c.u")
    with pytest.raises(InputError, match="both are outputs"):
        s.connect("a.y", "c.y")
    with pytest.raises(InputError, match="'a.nope' is neither a port nor a connector"):
        s.connect("a.nope", "c.u")
    assert s.unconnected_inputs() == ["b.u"]


def test_connectors_connect_pairwise_and_check_causality():
    s = System()
    s.add_block("m1", "dc_motor", step=1e-3)
    s.add_block("m2", "dc_motor", step=1e-3)
    with pytest.raises(InputError, match="power-conjugate causality violated.*'tau' is an input on both"):
        s.connect("m1.flange", "m2.flange")
    with pytest.raises(InputError, match="connector kinds differ"):
        s.connect("m1.flange", "m2.pin")
    load = BlockBuilder("load", "viscous", "tau = c w")
    w = load.input("flange.w", "rad/s", 0.0, "speed")
    c = load.constant("c", "N.m.s/rad", 0.01, "viscous coefficient")
    load.output("flange.tau", "N.m", c * w, "torque")
    load.connector("flange", "rotational", w="flange.w", tau="flange.tau")
    s.add_block("load", load.build(), step=1e-3)
    made = s.connect("m1.flange", "load.flange")
    assert sorted(c.label for c in made) == ["load.flange.tau -> m1.flange.tau",
                                             "m1.flange.w -> load.flange.w"]


def test_time_base_is_exact_or_an_error():
    assert derive_tick({"a": 0.01, "b": 0.5}) == pytest.approx(0.01, rel=1e-15)
    assert derive_tick({"a": 0.001, "b": 0.0015}) == pytest.approx(0.0005, rel=1e-15)
    tb = TimeBase(1e-3)
    assert tb.ticks("step", 0.1) == 100 and tb.seconds(100) == pytest.approx(0.1)
    with pytest.raises(InputError, match="delay = 0.0015 s is not an integer multiple"):
        tb.ticks("delay", 0.0015)
    s = System(tick=1e-3)
    s.add_block("a", source(), step=0.0025)
    with pytest.raises(InputError, match="communication step of 'a'"):
        s.run(1.0, progress=False)


def test_sample_period_must_be_a_communication_point():
    b = BlockBuilder("ctrl", "held", "sampled")
    z = b.discrete_state("z", "1", 0.0, "count")
    ts = b.parameter("T_s", "s", 0.01, "period")
    b.sampled(ts)
    b.update(z, z + 1)
    x = b.state("x", "1", 0.0, "state")
    b.der(x, z / b.constant("second", "s", 1.0, "the unit of time"))
    b.output("y", "1", z, "count")
    s = System()
    s.add_block("c", b.build(), step=0.004)
    with pytest.raises(InputError, match="not a multiple of its communication step"):
        s.run(0.1, progress=False)


def exploding():
    """y = log(1 - t): -inf at t = 1 s, so the run fails there."""
    b = BlockBuilder("boom", "log", "y = log(1 - t)")
    b.output("y", "1", ca.log(1.0 - b.t / b.constant("second", "s", 1.0, "unit of time")),
             "log(1 - t)")
    return b.build()


def test_recording_files_complete_and_incomplete(tmp_path):
    s = System()
    s.add_block("a", source(), step=0.01)
    s.add_block("b", sink("rad/s"), step=0.01)
    s.connect("a.y", "b.u", delay=0.02)
    r = s.run(0.1, output_dir=str(tmp_path / "ok"), progress=False)
    csv = (tmp_path / "ok" / "results.csv").read_text().splitlines()
    assert csv[0].split(",")[:2] == ["time [s]", "a.y [rad/s]"]
    assert len(csv) == 1 + 11
    back = read_binary(tmp_path / "ok" / "results.bin")
    np.testing.assert_array_equal(back["b.u"], r["b.u"])
    meta = json.loads((tmp_path / "ok" / "metadata.json").read_text())
    assert meta["complete"] is True and meta["versions"]["casadi"]
    assert meta["timing"]["connections"][0]["delay_ticks"] == 2
    assert not list((tmp_path / "ok").glob("*.part"))

    f = System()
    f.add_block("boom", exploding(), step=0.1)
    with pytest.raises(SimulationFailure, match="boom.y") as err:
        f.run(2.0, output_dir=str(tmp_path / "bad"), progress=False)
    assert not (tmp_path / "bad" / "results.csv").exists()
    rows = (tmp_path / "bad" / "results.incomplete.csv").read_text().splitlines()
    assert len(rows) == 1 + 10  # t = 0 .. 0.9 s recorded, t = 1 s fails
    assert json.loads((tmp_path / "bad" / "metadata.json").read_text())["complete"] is False
    assert err.value.result.complete is False and len(err.value.result.time) == 10
