"""FMI 2.0 Model Exchange and FMI 3.0 (ME and CS) export: validation, simulation in FMPy
against the symbolic block, and ME directional derivatives against finite differences."""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu

from fmus.crosscheck import compare
from fmus.export import export_fmu
from models import registry
from models.simulate import simulate

TOLERANCE = 1e-6  # largest error / (1 + max|signal|), as in test_fmu_export


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Exported FMUs by (block, level, fmi version, kind), made on first use."""
    folder = tmp_path_factory.mktemp("me_fmi3")
    cache = {}

    def get(block: str, level: str, version: int, kind: str):
        key = (block, level, version, kind)
        if key not in cache:
            cache[key] = export_fmu(registry.create(block, level),
                                    folder / f"{block}_{level}_{version}{kind}.fmu",
                                    fmi_version=version, kind=kind)
        return cache[key]

    return get


def last_per_time(result: np.ndarray, times: np.ndarray, name: str) -> np.ndarray:
    """Values of ``name`` at ``times``, the post-event value where an event was recorded."""
    idx = [np.flatnonzero(np.isclose(result["time"], t, atol=1e-9))[-1] for t in times]
    return result[name][idx]


def me_matches(block: str, level: str, path, inputs: dict, values: dict, stop: float = 1.0):
    """Simulate the ME FMU in FMPy (CVode) and the block in CVODES; return the worst error."""
    blk = registry.create(block, level)
    parameters = {k: v for k, v in values.items() if k in blk.names("parameters")}
    start = {k: v for k, v in values.items() if k not in parameters}
    ref = simulate(blk, stop, 0.01, inputs=inputs, parameters=parameters, start=start,
                   rtol=1e-12, atol=1e-14)
    names = blk.names("outputs")
    res = simulate_fmu(str(path), stop_time=stop, output_interval=0.01, solver="CVode",
                       relative_tolerance=1e-11, start_values={**values, **inputs},
                       output=names)
    return max(float(np.max(np.abs(last_per_time(res, ref.time, n) - ref[n]))
                     / (1 + np.max(np.abs(ref[n])))) for n in names)


@pytest.mark.parametrize("version", [2, 3])
def test_me_fmu_validates_and_simulates_like_the_block(fmus, version):
    path = fmus("dc_motor", "armature", version, "me")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelExchange is not None and md.coSimulation is None
    assert [d.variable.name for d in md.derivatives] == ["der(phi)", "der(w)", "der(i_a)"]
    error = me_matches("dc_motor", "armature", path, {"pin.v": 12.0, "flange.tau": 0.05},
                       {"R_a": 0.55, "w": 20.0, "i_a": 1.0})
    assert error < TOLERANCE


@pytest.mark.parametrize("version", [2, 3])
def test_sampled_block_as_me_fmu_updates_at_time_events(fmus, version):
    inputs = {"estimate.V": 0.8, "estimate.yaw_rate": 0.2, "goal.x": 1.5, "goal.y": 0.3,
              "goal.theta": 0.4, "estimate.y": 0.05}
    error = me_matches("planner", "cubic", fmus("planner", "cubic", version, "me"), inputs,
                       {"max_goal_heading": 1.0})
    assert error < TOLERANCE


@pytest.mark.parametrize("block,level", [("dc_motor", "armature"), ("planner", "cubic")])
def test_fmi3_cs_fmu_validates_and_matches_the_block(fmus, block, level):
    path = fmus(block, level, 3, "cs")
    assert validate_fmu(str(path)) == []
    blk = registry.create(block, level)
    inputs = {v.name: (lambda t, s=v.start, i=i: s + 0.2 * (1 + abs(s)) * math.sin(4 * t + i))
              for i, v in enumerate(blk.inputs)}
    start = {v.name: v.start + 0.1 for v in blk.states}
    errors = compare(blk, path, 1.0, 0.01, inputs=inputs, start=start)
    assert max(errors.values()) < TOLERANCE


@pytest.mark.parametrize("block,level,inputs", [
    ("dc_motor", "armature", {"pin.v": 12.0, "flange.tau": 0.05}),
    ("tracked_vehicle", "skid_dynamic", {"track_R.v": 0.9, "track_L.v": 0.7, "slip_R": 0.02}),
])
def test_directional_derivatives_match_finite_differences(fmus, tmp_path, block, level, inputs):
    path = fmus(block, level, 2, "me")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    blk = registry.create(block, level)
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "u")),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="dd")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[k] for k in inputs], list(inputs.values()))
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    x0 = np.array([0.3 + 0.1 * i for i in range(len(blk.states))])
    n = len(x0)

    def set_states(x: np.ndarray) -> None:
        fmu.setContinuousStates((ctypes.c_double * n)(*x), n)

    set_states(x0)
    unknowns = [vr[f"der({s})"] for s in blk.names("states")] + [vr[o] for o in blk.names("outputs")]

    def evaluate() -> np.ndarray:
        dx = (ctypes.c_double * n)()
        fmu.getDerivatives(dx, n)
        return np.concatenate([np.array(dx), fmu.getReal([vr[o] for o in blk.names("outputs")])])

    knowns = blk.names("states") + list(inputs)
    for known in knowns:
        analytic = np.array(fmu.getDirectionalDerivative(unknowns, [vr[known]], [1.0]))
        eps = 1e-6
        columns = []
        for sign in (+1, -1):
            if known in blk.names("states"):
                x = x0.copy()
                x[blk.index("states", known)] += sign * eps
                set_states(x)
            else:
                fmu.setReal([vr[known]], [inputs[known] + sign * eps])
            columns.append(evaluate())
        set_states(x0)
        if known in inputs:
            fmu.setReal([vr[known]], [inputs[known]])
        numeric = (columns[0] - columns[1]) / (2 * eps)
        assert np.allclose(analytic, numeric, rtol=1e-5, atol=1e-6 * (1 + np.abs(numeric).max())), known
    fmu.terminate()
    fmu.freeInstance()
