"""FMI 3.0 Co-Simulation FMUs in the native C loop (orchestrator/stepping/fastloop.py, kind
KIND_FMI3) against the Python reference master (``fast=False``), and against independent
expectations: the FMI 2.0 export of the same block, SciPy, the exact discretisation of a
linear ODE under a held input, an algebraic loop's equation, the ideal bouncing ball.

* Our own FMI 3.0 exports with a symbolic controller: native, bit for bit the reference and
  the FMI 2.0 export of the same block, through the System API and `smcosim run`.
* The hand-written C FMUs of tests/data/fmi_models/ (not our exporter) as FMI 3.0 CS: Van der
  Pol, Dahlquist, with a delay, multi-rate, Jacobi and Gauss-Seidel, with and without
  ``canGetAndSetFMUState``; an algebraic loop through an FMU, iterated with rollback through
  fmi3Get/SetFMUState; a diverging FMU fails at the same instant on both paths. (The stair's
  own stop: tests/test_fmu_import.py, FMI 2.0 and 3.0.)
* A pythonfmu3 FMU (another exporter, Python code in its doStep): native, as FMPy runs it.
* An isolated FMI 3.0 FMU (``isolate: true``) runs in the Python master, which the metadata
  and report name.
"""
from __future__ import annotations

import importlib
import json
import math
import pathlib
import zipfile

import numpy as np
import pytest
import yaml
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

import fmi_test_models as T
from native_paths import (assert_equal_by_solver, assert_identical, cli, gain_block,
                          native_and_reference, run_natively_as_reference)
from fmus.export import export_fmu
from models import registry
from models.errors import InputError, SimulationFailure
from orchestrator.system import System


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(model name, FMI version) -> the hand-written C test FMU."""
    return T.builder(tmp_path_factory.mktemp("fmi_models"))


@pytest.fixture(scope="module")
def motors(tmp_path_factory) -> dict[int, str]:
    """The armature-level DC motor exported as FMI 2.0 and 3.0 Co-Simulation FMUs."""
    folder = tmp_path_factory.mktemp("motor")
    block = registry.create("dc_motor", "armature")
    return {v: str(export_fmu(block, folder / f"motor{v}.fmu", fmi_version=v,
                              parameters={"b": 0.01})) for v in (2, 3)}


def servo(motor_fmu: str) -> System:
    """A motor FMU under the symbolic sliding-mode position controller, its speed measured
    with a 20 ms delay and its angle read with linear extrapolation."""
    s = System("servo")
    s.add_fmu("motor", motor_fmu, step=1e-3)
    s.add_block("ctrl", "position_controller", level="smc", step=1e-3, start={"r": 1.0})
    s.connect("motor.flange.phi", "ctrl.y", hold="linear")
    s.connect("motor.flange.w", "ctrl.y_dot", delay=0.02, initial=0.0)
    s.connect("ctrl.u", "motor.pin.v")
    return s


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_our_fmi3_export_with_a_symbolic_controller_is_native(motors, algorithm):
    native, reference = native_and_reference(servo(motors[3]), 1.0, algorithm=algorithm)
    assert_identical(native, reference)
    # the same generated model behind the FMI 2.0 API: the same numbers
    assert_identical(native, servo(motors[2]).run(1.0, algorithm=algorithm, progress=False))
    phi = native["motor.flange.phi"]
    assert phi[0] == 0.0 and 0.5 < phi[-1] < 1.05  # turning towards r = 1 rad


def test_smcosim_run_steps_an_fmi3_plant_natively(motors, fmus, tmp_path):
    """`smcosim run` of an FMI 3.0 plant FMU: metadata and report say native; the CSV holds
    the reference master's numbers exactly. A second FMU the loop cannot take (one isolated
    in a worker process) moves the run to Python, named in the report."""
    path = tmp_path / "servo.yaml"
    path.write_text(yaml.safe_dump({
        "name": "servo",
        "components": {"motor": {"fmu": motors[3], "step": 0.001},
                       "ctrl": {"block": "position_controller", "level": "smc",
                                "start": {"r": 1.0}}},
        "connections": [{"from": "motor.flange.phi", "to": "ctrl.y"},
                        {"from": "motor.flange.w", "to": "ctrl.y_dot", "delay": 0.005},
                        {"from": "ctrl.u", "to": "motor.pin.v"}],
        "experiment": {"stop": 0.3, "step": 0.001},
        "record": ["motor.flange.phi", "ctrl.u"]}, sort_keys=False))
    table = run_natively_as_reference(path, tmp_path / "out", 0.3)
    assert table.shape == (301, 3)

    data = yaml.safe_load(path.read_text())
    data["components"]["ball"] = {"fmu": str(fmus("bouncing_ball", 3)), "step": 0.01,
                                  "isolate": True}
    path.write_text(yaml.safe_dump(data))
    code, text = cli(["run", path, "-o", tmp_path / "mixed", "--quiet"])
    assert code == 0, text
    report = (tmp_path / "mixed" / "report.md").read_text()
    run = json.loads(report.split("## Run")[1].split("```")[1])
    assert run["stepping"].startswith("python reference (component 'ball' runs in a worker "
                                      "process of its own"), run


def van_der_pol(t: np.ndarray, mu: float = 1.0) -> np.ndarray:
    """x0 of the Van der Pol oscillator from (2, 0), by SciPy."""
    f = lambda _, x: [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]]  # noqa: E731
    return solve_ivp(f, (0, t[-1]), [2.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12).y[0]


def held_first_order(u: np.ndarray, h: float, k: float, x0: float) -> np.ndarray:
    """x' = -k x + u with u held over each step h: the exact discretisation
    x[n+1] = e^{-k h} x[n] + (1 - e^{-k h}) / k u[n]."""
    x = np.empty(len(u))
    x[0] = x0
    a = math.exp(-k * h)
    for n in range(len(u) - 1):
        x[n + 1] = a * x[n] + (1 - a) / k * u[n]
    return x


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_hand_written_fmi3_fmus_delayed_and_multi_rate(fmus, algorithm):
    """Van der Pol (20 ms) drives Dahlquist's x' = -x + u (10 ms) through a 40 ms delay."""
    s = System("vdp_dahlquist")
    s.add_fmu("vdp", str(fmus("van_der_pol", 3)), interface="cs", step=0.02)
    s.add_fmu("d", str(fmus("dahlquist", 3)), interface="cs", step=0.01)
    s.connect("vdp.y0", "d.u", delay=0.04, initial=0.5)
    native, reference = native_and_reference(s, 3.0, algorithm=algorithm)
    assert_identical(native, reference)
    t, y0, u = native.time, native["vdp.y0"], native["d.u"]  # rows every 10 ms
    assert np.max(np.abs(y0[::2] - van_der_pol(t[::2]))) < 1e-8
    assert np.all(u[:4] == 0.5) and np.array_equal(u[4:], y0[:-4])  # 4 rows of 10 ms
    assert np.max(np.abs(native["d.y"] - held_first_order(u, 0.01, 1.0, 1.0))) < 1e-10


@pytest.mark.parametrize("solver", ["fixed_point", "newton"])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_algebraic_loop_through_an_fmi3_fmu(fmus, solver, algorithm):
    """Dahlquist's y depends on u by its model structure: d.u = 0.5 d.y + 1 is a loop,
    iterated with every trial rolled back through fmi3GetFMUState / fmi3SetFMUState."""
    s = System("loop")
    s.add_fmu("d", str(fmus("dahlquist", 3)), interface="cs", step=0.01)
    s.add_block("g", gain_block(), step=0.01)
    s.connect("d.y", "g.u")
    s.connect("g.y", "d.u")
    native, reference = native_and_reference(s, 1.0, algorithm=algorithm, loop_solver=solver)
    assert_equal_by_solver(native, reference, solver)
    y, u = native["d.y"], native["d.u"]
    assert np.allclose(u, 0.5 * y + 1.0, rtol=0, atol=1e-9)  # the loop's equation
    assert np.max(np.abs(y - held_first_order(u, 0.01, 1.0, 1.0))) < 1e-10
    assert 1.2 < y[-1] < 2.0  # towards the fixed point x = 2 of x' = -x/2 + 1


def without_fmu_state(source: pathlib.Path, target: pathlib.Path) -> pathlib.Path:
    """``source`` with canGetAndSetFMUState="false" in its model description."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'canGetAndSetFMUState="true"',
                                    b'canGetAndSetFMUState="false"')
            zout.writestr(item, data)
    return target


def test_an_fmi3_fmu_without_fmu_state_is_native(fmus, tmp_path):
    """Gauss-Seidel reads the new output of a source without state (no rollback)."""
    s = System("no_state")
    s.add_fmu("vdp", str(without_fmu_state(fmus("van_der_pol", 3), tmp_path / "vdp.fmu")),
              interface="cs", step=0.01)
    s.add_fmu("d", str(fmus("dahlquist", 3)), interface="cs", step=0.01)
    s.connect("vdp.y1", "d.u")
    assert not s.components["vdp"].can_rollback
    native, reference = native_and_reference(s, 1.0, algorithm="gauss_seidel")
    assert_identical(native, reference)
    # Gauss-Seidel steps d from t_n with vdp's new output at t_(n+1), and d's input is
    # recorded so (at the stop: the one exchanged there, at the same instant)
    y1 = native["vdp.y1"]
    assert np.array_equal(native["d.u"], np.append(y1[1:], y1[-1]))
    stepped_with = np.append(y1[1:], np.nan)
    assert np.max(np.abs(native["d.y"] - held_first_order(stepped_with, 0.01, 1.0, 1.0))) < 1e-10


def test_a_pythonfmu3_fmu_is_native_like_in_fmpy(tmp_path):
    """An FMI 3.0 CS FMU of another exporter, whose doStep runs Python code (it takes the GIL
    the C loop's ctypes call released)."""
    builder = importlib.import_module("pythonfmu3.builder")
    # a class name of its own: pythonfmu imports the module by that name once per process
    # (test_orchestrator_fmus builds an FMI 2.0 "Integrator" in the same pytest worker)
    script = tmp_path / "Integrator3.py"
    script.write_text(T.pythonfmu3_counter("Integrator3", discrete=False))
    fmu = str(builder.FmuBuilder.build_FMU(script, dest=tmp_path))
    s = System("integrator")
    s.add_fmu("c", fmu, step=0.1, parameters={"gain": 2.0}, start={"u": 1.0})
    native, reference = native_and_reference(s, 1.0)
    assert_identical(native, reference)
    fmpy_run = simulate_fmu(fmu, stop_time=1.0, output_interval=0.1,
                            start_values={"gain": 2.0, "u": 1.0}, output=["x"])
    # FMPy's step sizes are differences of its output times: equal to rounding
    assert np.allclose(native["c.x"], fmpy_run["x"], rtol=0, atol=1e-14)
    assert np.allclose(native["c.x"], -1.0 + 2.0 * native.time, rtol=0, atol=1e-12)


def test_an_isolated_fmi3_fmu_runs_in_python_naming_why(fmus):
    """(Integer, Boolean, enumeration and array ports are native: tests/test_native_ports.py.)"""
    ball = System("ball")
    ball.add_fmu("ball", str(fmus("bouncing_ball", 3)), interface="cs", step=0.01,
                 isolate=True)
    result = ball.run(2.0, progress=False)
    assert result.metadata["stepping"] == "python reference"
    assert result.metadata["stepping_fallback"] == (
        "component 'ball' runs in a worker process of its own (isolate: true)")
    assert np.max(np.abs(result["ball.height"] - T.bouncing_ball(result.time))) < 1e-8
    with pytest.raises(InputError, match="component 'ball' runs in a worker process"):
        ball.run(0.1, fast=True, progress=False)


def test_a_diverging_fmi3_fmu_fails_at_the_same_instant_on_both_paths(fmus):
    """x' = 2000 x overflows: both paths stop at the first infinite output, rows kept."""
    s = System("diverge")
    s.add_fmu("d", str(fmus("dahlquist", 3)), interface="cs", step=0.01,
              parameters={"k": -2000.0})
    failures = []
    for fast in (True, False):
        with pytest.raises(SimulationFailure) as failure:
            s.run(1.0, fast=fast, progress=False)
        failures.append(failure.value)
    assert str(failures[0]) == str(failures[1]) == "output d.y is inf at t = 0.37 s"
    assert_identical(failures[0].result, failures[1].result)
    assert not failures[0].result.complete and len(failures[0].result.time) == 37
