"""Third-party FMUs (built here with pythonfmu, FMI 2.0 CS) in the orchestrator.

Expectations are analytic: the exact step of a first-order lag under a held input, a gain, the
rectangle sums an Euler integrator of a held signal must produce (forward for Jacobi, backward
for Gauss-Seidel), the closed-form decay (1 - k h)^n of an Euler loop, and the fixed point
c / (1 - a b) of an algebraic loop of two gains.
"""
from __future__ import annotations

import importlib
import math
import textwrap
import zipfile

import numpy as np
import pytest

pythonfmu = importlib.import_module("pythonfmu")
from pythonfmu.builder import FmuBuilder  # noqa: E402

from models.errors import InputError  # noqa: E402
from orchestrator.stepping.loops import AlgebraicLoopError  # noqa: E402
from orchestrator.system import System  # noqa: E402

HEADER = """
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

def _param(name):
    return Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
"""

SOURCES = {
    "Lag": """
class Lag(Fmi2Slave):
    description = "first-order lag T dy/dt = u - y, exact step for a held input"
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.y, self.T = 2.0, 0.0, 0.5
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(_param("T"))
    def do_step(self, current_time, step_size):
        self.y = self.u + (self.y - self.u) * math.exp(-step_size / self.T)
        return True
""",
    "Gain": """
class Gain(Fmi2Slave):
    description = "y = k u + c (direct feedthrough)"
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.k, self.c = 0.0, 1.0, 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u + self.c))
        self.register_variable(_param("k"))
        self.register_variable(_param("c"))
    def do_step(self, current_time, step_size):
        return True
""",
    "Integrator": """
class Integrator(Fmi2Slave):
    description = "dx/dt = u, explicit Euler per step"
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u, self.x = 0.0, 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
    def do_step(self, current_time, step_size):
        self.x += step_size * self.u
        return True
""",
}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """name -> path of the built FMUs; 'GainState' can get/set its state."""
    root = tmp_path_factory.mktemp("pythonfmu")
    out = {}
    for name, body in SOURCES.items():
        script = root / f"{name}.py"
        script.write_text(textwrap.dedent(HEADER) + textwrap.dedent(body))
        out[name] = str(FmuBuilder.build_FMU(script, dest=root / "plain"))
    out["GainState"] = str(FmuBuilder.build_FMU(root / "Gain.py", dest=root / "state",
                                                canGetAndSetFMUstate=True))
    return out


def _chain(fmus, h: float) -> System:
    s = System("chain")
    s.add_fmu("lag", fmus["Lag"], step=h, units={"u": "m/s", "y": "m/s"})
    s.add_fmu("gain", fmus["Gain"], step=h, parameters={"k": 3.0},
              units={"u": "m/s", "y": "km/h"})
    s.add_fmu("int", fmus["Integrator"], step=h, units={"u": "m/s", "x": "m"})
    s.connect("lag.y", "gain.u")
    s.connect("gain.y", "int.u")  # km/h -> m/s: the unit conversion 1/3.6 is applied
    return s


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss_seidel"])
def test_chain_of_fmus_matches_the_analytic_discrete_solution(fmus, algorithm):
    h = 0.1
    r = _chain(fmus, h).run(2.0, algorithm=algorithm, progress=False)
    t = r.time
    lag = 2.0 * (1.0 - np.exp(-t / 0.5))  # lag.u unconnected: keeps its start value 2
    np.testing.assert_allclose(r["lag.y"], lag, atol=1e-12)
    np.testing.assert_allclose(r["gain.y"], 3.0 * lag, atol=1e-12)
    u = 3.0 * lag / 3.6
    if algorithm == "jacobi":  # forward rectangles: the input held from the step's start
        held = u
    else:  # Gauss-Seidel: the integrator reads the gain's output at the step's end (FMUs of
        held = np.append(u[1:], u[-1])  # another tool: read after their step)
    np.testing.assert_allclose(r["int.u"], held, atol=1e-12)  # recorded as held over the step
    expected = 1.0 + h * np.concatenate([[0.0], np.cumsum(held[:-1])])
    np.testing.assert_allclose(r["int.x"], expected, atol=1e-12)
    exact = 1.0 + (6.0 / 3.6) * (t - 0.5 * (1.0 - np.exp(-t / 0.5)))
    assert np.max(np.abs(r["int.x"] - exact)) < 0.2  # O(h) from the held input
    assert r.units["gain.y"] == "km/h" and r.units["int.x"] == "m"


def test_model_structure_without_dependencies_is_feedthrough_and_loop_is_reported(fmus):
    s = System("loop")
    s.add_fmu("int", fmus["Integrator"], step=0.01)
    s.add_fmu("gain", fmus["Gain"], step=0.01, parameters={"k": -2.0})
    s.connect("int.x", "gain.u")
    s.connect("gain.y", "int.u")
    with pytest.raises(AlgebraicLoopError) as err:
        s.run(1.0, progress=False)
    assert set(err.value.variables) == {"int.x", "gain.u", "gain.y", "int.u"}
    assert "cannot save and restore" in str(err.value)


def test_feedthrough_override_breaks_the_false_loop(fmus):
    h = 0.01
    s = System("loop")
    s.add_fmu("int", fmus["Integrator"], step=h, feedthrough={"x": ()})
    s.add_fmu("gain", fmus["Gain"], step=h, parameters={"k": -2.0})
    s.connect("int.x", "gain.u")
    s.connect("gain.y", "int.u")
    r = s.run(1.0, progress=False)
    n = np.round(r.time / h)
    np.testing.assert_allclose(r["int.x"], (1.0 - 2.0 * h) ** n, rtol=1e-12)
    assert abs(r["int.x"][-1] - math.exp(-2.0)) < 0.01


def _gain_loop(path: str) -> System:
    s = System("algebraic")
    s.add_fmu("g1", path, step=0.1, parameters={"k": 0.5, "c": 1.0})
    s.add_fmu("g2", path, step=0.1, parameters={"k": -0.8})
    s.connect("g1.y", "g2.u")
    s.connect("g2.y", "g1.u")
    return s


@pytest.mark.parametrize("solver", ["fixed_point", "newton"])
def test_algebraic_loop_of_fmus_is_iterated_with_rollback(fmus, solver):
    r = _gain_loop(fmus["GainState"]).run(0.3, loop_solver=solver, progress=False)
    y1 = 1.0 / (1.0 - 0.5 * -0.8)
    np.testing.assert_allclose(r["g1.y"], y1, rtol=1e-9)
    np.testing.assert_allclose(r["g2.y"], -0.8 * y1, rtol=1e-9)


def test_same_loop_without_rollback_is_reported_with_its_variables(fmus):
    with pytest.raises(AlgebraicLoopError) as err:
        _gain_loop(fmus["Gain"]).run(0.3, progress=False)
    assert set(err.value.variables) == {"g1.y", "g2.u", "g2.y", "g1.u"}
    assert "g1.y" in str(err.value) and "no rollback" in str(err.value)
    with pytest.raises(AlgebraicLoopError, match="switched off"):
        _gain_loop(fmus["GainState"]).run(0.3, loop_solver=None, progress=False)


def test_bad_fmu_files_are_input_errors(fmus, tmp_path):
    s = System()
    with pytest.raises(InputError, match="does not exist"):
        s.add_fmu("a", str(tmp_path / "missing.fmu"))
    text = tmp_path / "text.fmu"
    text.write_text("not a zip")
    with pytest.raises(InputError, match="not a zip"):
        s.add_fmu("a", str(text))
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(InputError, match="no modelDescription.xml"):
        s.add_fmu("a", str(empty))
    nobin = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(fmus["Gain"]) as src, zipfile.ZipFile(nobin, "w") as dst:
        for item in src.infolist():
            if "linux" not in item.filename:
                dst.writestr(item, src.read(item))
    with pytest.raises(InputError, match="no binary for this platform"):
        s.add_fmu("a", str(nobin))
    evil = tmp_path / "evil.fmu"
    with zipfile.ZipFile(fmus["Gain"]) as src, zipfile.ZipFile(evil, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item))
        dst.writestr("../escape.txt", "x")
    with pytest.raises(InputError, match="unsafe member"):
        s.add_fmu("a", str(evil))
    with pytest.raises(InputError, match="unknown variables"):
        s.add_fmu("a", fmus["Gain"], parameters={"gain": 2.0})
    s.add_fmu("ok", fmus["Gain"], units={"y": "m"})
    s.add_fmu("ok2", fmus["Gain"], units={"u": "s"})
    with pytest.raises(InputError, match="unit mismatch"):
        s.connect("ok.y", "ok2.u")
