"""The native stepping path (orchestrator/stepping/fastloop.py with symbolic blocks generated as C,
orchestrator/stepping/native_blocks.py) against the Python reference master, and against analytic
expectations where a feature has one.

* Every shipped scenario, run in `mode: cosim` for a shortened stop time, gives bit for bit the
  same recorded signals natively and in the Python reference loop.
* Delays, linear extrapolation, multi-rate and Gauss-Seidel: the delayed input is the source's
  output shifted by the delay; linear extrapolation of a ramp recovers the ramp; both paths
  agree bit for bit.
* Algebraic loops: fixed-point iteration (bit for bit) and Newton (to rounding) reach the
  closed-form solution y = r / (1 - a b) of a loop of two gains.
* What cannot run natively (CVODES blocks, SciPy-integrated ME FMUs, isolated FMUs) falls back to
  the Python master and is named in the run's metadata and report.
"""
from __future__ import annotations

import contextlib
import io
import json
import pathlib

import numpy as np
import pytest

from benchmarks.common import lag_block
from fmus.export import export_fmu
from models import registry
from models.block import Block, BlockBuilder
from models.errors import InputError, SimulationFailure
from orchestrator.scenarios.build import build_system, recorded_signals
from orchestrator.cli import main
from orchestrator.scenarios.schema import cases, load_scenario
from orchestrator.system import System

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENARIOS = sorted(p.name for p in (ROOT / "scenarios").glob("*.yaml"))
#: shortened stop time of the scenario comparison (s): through the first vision fix at 0.5 s
SHORT_STOP = 0.6


def assert_identical(a, b) -> None:
    assert a.names == b.names
    assert np.array_equal(a.time, b.time)
    for name in b.names:
        assert np.array_equal(a[name], b[name]), name


@pytest.fixture(scope="module")
def controller_fmu(tmp_path_factory) -> str:
    """The FMU tagv_controller_fmu.yaml expects in build/ (exported into a temporary folder)."""
    path = tmp_path_factory.mktemp("ctrl") / "controller.fmu"
    return str(export_fmu(registry.create("path_controller", "smc_hyper"), path))


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenario_native_equals_reference(name, controller_fmu):
    overrides = ["experiment.mode=cosim", f"experiment.stop={SHORT_STOP}"]
    if name == "tagv_controller_fmu.yaml":
        overrides.append(f"components.controller.fmu={controller_fmu}")
    scenario, sources, folder = load_scenario(ROOT / "scenarios" / name, overrides)
    row, col, case = cases(scenario)[-1]  # the last case: the one furthest from the defaults
    exp = case.experiment
    if exp.mode != "cosim":  # a matrix case that sets its own mode (compiled rows)
        row, col, case = cases(scenario)[0]
    system = build_system(case, sources, folder)
    kwargs = dict(algorithm=case.experiment.master, record=recorded_signals(case, system),
                  record_interval=case.experiment.record_step, progress=False)
    native = system.run(case.experiment.stop, fast=None, **kwargs)
    reference = system.run(case.experiment.stop, fast=False, **kwargs)
    assert native.metadata["stepping"] == "fastloop (C)", native.metadata["stepping_fallback"]
    assert reference.metadata["stepping"] == "python reference"
    assert len(native.time) > 10
    assert_identical(native, reference)


def ramp_block() -> Block:
    """dx/dt = 1, y = x: the time itself."""
    b = BlockBuilder("ramp", "clock", "y = t")
    x = b.state("x", "1", 0.0, "clock")
    b.der(x, 1.0)
    b.output("y", "1", x, "time in s")
    return b.build()


def gain_block(with_state: bool) -> Block:
    """y = a u + r (+ x with dx/dt = u - x): direct feedthrough, for algebraic loops."""
    b = BlockBuilder("gain", "stateful" if with_state else "static", "y = a u + r")
    u = b.input("u", "1", 0.0, "input")
    y = b.parameter("a", "1", 0.5, "gain") * u + b.parameter("r", "1", 0.0, "offset")
    if with_state:
        x = b.state("x", "1", 0.0, "lag state")
        b.der(x, (u - x) / b.constant("tau", "s", 1.0, "time constant of the lag"))
        y = y + x
    b.output("y", "1", y, "output")
    return b.build()


def drive(delay: float, hold: str, initial: float | None = None) -> System:
    s = System("drive")
    s.add_block("motor", "dc_motor", level="armature", parameters={"b": 0.01}, step=1e-3)
    s.add_block("ctrl", "position_controller", level="smc", step=1e-3, start={"r": 1.0})
    s.connect("motor.flange.phi", "ctrl.y", hold=hold)
    s.connect("motor.flange.w", "ctrl.y_dot", delay=delay, initial=initial)
    s.connect("ctrl.u", "motor.pin.v")
    return s


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
@pytest.mark.parametrize("delay, hold", [(0.05, "zoh"), (0.02, "linear"), (0.0, "linear")])
def test_delay_and_hold_native_equals_reference(algorithm, delay, hold):
    system = drive(delay, hold, initial=0.25)
    native = system.run(0.4, algorithm=algorithm, progress=False)
    reference = system.run(0.4, algorithm=algorithm, fast=False, progress=False)
    assert native.metadata["stepping"] == "fastloop (C)"
    assert_identical(native, reference)
    # the delayed input is the motor speed shifted by the delay, 0.25 before it arrives
    n = round(delay / 1e-3)
    w, seen = native["motor.flange.w"], native["ctrl.y_dot"]
    assert np.all(seen[:n] == 0.25)
    assert np.array_equal(seen[n:], w[:len(w) - n]) if n else True
    assert np.ptp(w) > 1.0


def test_linear_extrapolation_of_a_ramp_is_the_ramp():
    """A 10 ms source read every 1 ms: extrapolated from its last two points, y = t exactly
    (after the second point; zero-order hold before it)."""
    s = System("ramp")
    s.add_block("clock", ramp_block(), step=1e-2)
    s.add_block("reader", lag_block(), step=1e-3)
    s.connect("clock.y", "reader.u", hold="linear")
    for algorithm in ("jacobi", "gauss_seidel"):
        native = s.run(0.1, algorithm=algorithm, progress=False)
        assert_identical(native, s.run(0.1, algorithm=algorithm, fast=False, progress=False))
        t, u = native.time, native["reader.u"]
        late = t >= 0.01 - 1e-12
        assert np.max(np.abs(u[late] - t[late])) < 1e-12
        assert np.all(u[~late] == 0.0)


@pytest.mark.parametrize("solver", ["fixed_point", "newton"])
@pytest.mark.parametrize("with_state", [False, True])
def test_algebraic_loop_native(solver, with_state):
    """Two gains in a loop: y_a = a y_b + r, y_b = b y_a (+ its lag state)."""
    s = System("loop")
    s.add_block("a", gain_block(False), parameters={"a": 0.5, "r": 1.0}, step=1e-3)
    s.add_block("b", gain_block(with_state), parameters={"a": 0.4}, step=2e-3)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    kwargs = dict(algorithm="jacobi", loop_solver=solver, progress=False)
    native = s.run(0.05, **kwargs)
    reference = s.run(0.05, fast=False, **kwargs)
    assert native.metadata["stepping"] == "fastloop (C)"
    if solver == "fixed_point":
        assert_identical(native, reference)
    else:  # our Gaussian elimination against LAPACK's: equal to rounding
        for name in reference.names:
            assert np.allclose(native[name], reference[name], rtol=1e-12, atol=1e-14), name
    if not with_state:
        assert np.allclose(native["a.y"], 1.0 / (1 - 0.5 * 0.4), rtol=1e-9)
    else:  # y_b = 0.4 y_a + x, y_a = 0.5 y_b + 1 at every communication point
        ya, yb = native["a.y"], native["b.y"]
        assert np.allclose(ya, 0.5 * yb + 1.0, rtol=1e-9)
        assert np.ptp(yb) > 0.01


def test_loop_that_does_not_converge_fails_the_same_way():
    s = System("loop")
    s.add_block("a", gain_block(False), parameters={"a": 2.0, "r": 1.0}, step=1e-3)
    s.add_block("b", gain_block(False), parameters={"a": 1.0}, step=1e-3)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    messages = []
    for fast in (None, False):
        with pytest.raises(SimulationFailure) as failure:
            s.run(0.01, loop_max_iterations=20, fast=fast, progress=False)
        messages.append(str(failure.value))
        assert not failure.value.result.complete
    assert messages[0] == messages[1]
    assert "did not converge at t = 0.0 s" in messages[0]


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory) -> str:
    return str(export_fmu(lag_block(), tmp_path_factory.mktemp("lag") / "lag.fmu"))


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_mixed_fmus_and_blocks_two_rates_delayed(lag_fmu, algorithm):
    """FMU -> block -> FMU -> block at 1 ms and 5 ms, one connection delayed 12 ms."""
    s = System("mixed")
    s.add_fmu("f0", lag_fmu, step=1e-3)
    s.add_block("b1", lag_block(), step=5e-3)
    s.add_fmu("f2", lag_fmu, step=5e-3)
    s.add_block("b3", lag_block(), step=1e-3)
    s.connect("f0.y", "b1.u")
    s.connect("b1.y", "f2.u", delay=0.012)
    s.connect("f2.y", "b3.u", hold="linear")
    native = s.run(0.5, algorithm=algorithm, progress=False)
    reference = s.run(0.5, algorithm=algorithm, fast=False, progress=False)
    assert native.metadata["stepping"] == "fastloop (C)"
    assert native.metadata["native_blocks"] == 2
    assert_identical(native, reference)
    assert 0 < native["b3.y"][-1] < native["f0.y"][-1] < 1


def test_what_is_not_native_is_named(lag_fmu, tmp_path):
    s = System("cvodes")
    s.add_block("plant", lag_block(), step=1e-3, solver="cvodes")
    s.add_fmu("f", lag_fmu, step=1e-3)
    s.connect("plant.y", "f.u")
    result = s.run(0.01, progress=False)
    assert result.metadata["stepping"] == "python reference"
    assert "component 'plant' uses solver 'cvodes'" in result.metadata["stepping_fallback"]
    with pytest.raises(InputError, match="component 'plant' uses solver 'cvodes'"):
        s.run(0.01, fast=True, progress=False)
    me = System("me")
    me.add_fmu("f", str(export_fmu(lag_block(), tmp_path / "me.fmu", kind="me")), step=1e-3,
               solver="bdf")  # rk4, euler and cvodes ME FMUs are native (test_native_me.py)
    fallback = me.run(0.01, progress=False).metadata["stepping_fallback"]
    assert "component 'f' is a Model Exchange FMU with solver 'bdf'" in fallback


def _cli_run(tmp: pathlib.Path, data: dict, name: str) -> dict:
    """``smcosim run`` of a scenario written from ``data``; the report's Run section (JSON)."""
    path = tmp / f"{name}.yaml"
    path.write_text(json.dumps({"name": name, **data}))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["run", str(path), "-o", str(tmp / name), "--quiet"])
    assert code == 0, err.getvalue()
    report = (tmp / name / "report.md").read_text()
    return json.loads(report.split("## Run")[1].split("```")[1])


MOTOR = {"components": {"motor": {"block": "dc_motor", "level": "first_order"}},
         "stimuli": {"volts": {"type": "constant", "value": 12.0, "unit": "V"}},
         "connections": [{"from": "volts.y", "to": "motor.pin.v"}],
         "experiment": {"stop": 0.2, "step": 0.001}, "record": ["motor.flange.w"]}


def test_cold_run_compiles_once_and_the_report_says_so(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("SMCOSIM_BUILD_DIR", str(cache))  # an empty cache: a cold first run
    cold = _cli_run(tmp_path, MOTOR, "cold")
    warm = _cli_run(tmp_path, MOTOR, "warm")
    assert cold["stepping"].startswith("fastloop (C) (") and "us per component step" in \
        warm["stepping"]
    assert cold["native_compile_s"] > 0 and warm["native_compile_s"] == 0
    assert len(list(cache.glob("smcosim_block_dc_motor_first_order-*.so"))) == 1
    rows = [np.genfromtxt(tmp_path / n / "results" / n / "results.csv", delimiter=",",
                          skip_header=1) for n in ("cold", "warm")]
    assert np.array_equal(rows[0], rows[1])
    assert rows[0][-1, 1] > 10  # rad/s: the motor spins up


def test_report_names_what_falls_back_to_python(tmp_path):
    data = json.loads(json.dumps(MOTOR))
    data["components"]["motor"]["solver"] = "cvodes"
    run = _cli_run(tmp_path, data, "cvodes")
    assert run["stepping"].startswith("python reference (component 'motor' uses solver "
                                      "'cvodes'"), run
    meta = json.loads((tmp_path / "cvodes" / "results" / "cvodes" / "metadata.json").read_text())
    assert "cvodes" in meta["stepping_fallback"]
    # its cost: the stepping wall time over the component steps (the motor and the stimulus
    # 'volts', 0.2 s at 1 ms each)
    cost = meta["stepping_us_per_component_step"]
    assert cost == pytest.approx(1e6 * meta["stepping_wall_time"] / 400, rel=1e-9)
    assert f"{cost:.3g} us per component step" in run["stepping"]
