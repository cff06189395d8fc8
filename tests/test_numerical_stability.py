"""An explicit fixed step beyond its stability limit is said where the user looks (issue 25).

Broken before: the RK4 warning was only in report.md's discussion (console and metrics.json
silent, exit 0 with w = -1.2e40 rad/s), and a Model Exchange FMU with `solver: rk4` got no
check at all (a Dahlquist FMU with k = 100 at h = 0.1: x = 1.9e49, exit 0). Now the console,
metrics.json (per case `numerical_stability`, and the warnings) and the report say it, at the
start and at the end of the run, and `experiment.strict: true` refuses the run.

The expected limits are computed here from the methods' amplification polynomials: RK4 on the
negative real axis is stable up to the root of 1 - x + x^2/2 - x^3/6 + x^4/24 = 1 (2.7853),
on the imaginary axis up to 2 sqrt(2).
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import pathlib

import numpy as np
import pytest
import yaml

import fmi_test_models as T
from orchestrator.cli import main

LIBRARY = pathlib.Path(__file__).parent / "data" / "stiff_blocks.yaml"


def rk4_real_limit() -> float:
    """x > 0 with R(-x) = 1 for R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 (R stays positive on
    the real axis): the real root of x^3/24 - x^2/6 + x/2 - 1 = 0."""
    roots = np.roots([1 / 24, -1 / 6, 1 / 2, -1])
    return float(min(r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0))


def run(tmp_path: pathlib.Path, data: dict, *sets: str) -> tuple[int, str, dict | None]:
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["run", str(path), "-o", str(out), "--quiet", *sets])
    metrics = out / "metrics.json"
    return code, err.getvalue(), json.loads(metrics.read_text()) if metrics.exists() else None


def block_scenario(tmp_path: pathlib.Path, block: str, step: float, record: list[str]) -> dict:
    return {"name": "stiff", "libraries": [str(LIBRARY)],
            "components": {"plant": {"block": f"stiff_{block}"}},
            "experiment": {"stop": round(10 * step, 12), "step": step, "mode": "compiled"},
            "record": record}


def test_the_rk4_limit_is_said_on_the_console_in_metrics_json_and_the_report(tmp_path):
    code, err, data = run(tmp_path, block_scenario(tmp_path, "decay", 0.1, ["plant.y"]))
    assert code == 0, err
    assert "warning: the RK4 step 0.1 s of component 'plant' is beyond its stability limit " \
           "at the start of the run: its linearisation's eigenvalue -100 1/s" in err, err
    assert "case 'stiff': the RK4 step 0.1 s of component 'plant' is beyond its stability " \
           "limit at the end" in err, err
    found = data["cases"][0]["numerical_stability"]
    assert [f["when"] for f in found] == ["start", "end"]
    assert found[0]["eigenvalue"] == pytest.approx([-100.0, 0.0])
    assert found[0]["stable_step_s"] == pytest.approx(rk4_real_limit() / 100.0, rel=1e-6)
    assert any("beyond its stability limit" in w for w in data["warnings"])
    assert "beyond its stability limit" in (tmp_path / "out" / "report.md").read_text()
    # within the limit: silent
    code, err, data = run(tmp_path, block_scenario(tmp_path, "decay", 0.02, ["plant.y"]))
    assert code == 0 and "stability" not in err and data["cases"][0]["numerical_stability"] == []


def test_an_undamped_oscillator_is_checked_on_the_imaginary_axis(tmp_path):
    """Eigenvalues +-10j: RK4 damps them slightly below h w = 2 sqrt(2), amplifies above."""
    scenario = block_scenario(tmp_path, "oscillator", 0.3, ["plant.pos", "plant.vel"])
    code, err, data = run(tmp_path, scenario)
    found = data["cases"][0]["numerical_stability"]
    assert code == 0 and found and found[0]["eigenvalue"][0] == pytest.approx(0.0, abs=1e-9)
    assert abs(found[0]["eigenvalue"][1]) == pytest.approx(10.0)
    assert found[0]["stable_step_s"] == pytest.approx(2 * math.sqrt(2) / 10.0, rel=1e-6)
    # h w = 2.7: inside the imaginary-axis limit though beyond the real-axis one
    code, err, data = run(tmp_path, block_scenario(tmp_path, "oscillator", 0.27,
                                                   ["plant.pos", "plant.vel"]))
    assert code == 0 and data["cases"][0]["numerical_stability"] == [], err


def test_strict_refuses_an_unstable_step_before_the_run(tmp_path):
    scenario = block_scenario(tmp_path, "decay", 0.1, ["plant.y"])
    scenario["experiment"]["strict"] = True
    code, err, data = run(tmp_path, scenario)
    assert code == 2 and "experiment.strict" in err and "stability limit" in err, err
    assert "Traceback" not in err and data is None


@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory) -> pathlib.Path:
    """The hand-written Dahlquist FMU x' = -k x + u (FMI 2.0, ME and CS)."""
    return T.build(T.MODELS["dahlquist"], 2, tmp_path_factory.mktemp("dahlquist"))


@pytest.mark.parametrize("solver, limit", [("rk4", None), ("euler", 2.0)])
def test_a_model_exchange_fmu_with_a_fixed_step_is_checked(dahlquist, tmp_path, solver, limit):
    """k = 100 at h = 0.1 (one substep): h lambda = -10, far outside both regions; the
    stable step is 2.785/k (RK4) or 2/k (Euler: |1 + z| <= 1)."""
    scenario = {"name": "dq", "components": {"plant": {
        "fmu": str(dahlquist), "interface": "me", "solver": solver, "substeps": 1,
        "parameters": {"k": 100.0}}},
        "experiment": {"stop": 1.0, "step": 0.1, "mode": "cosim"}, "record": ["plant.x"]}
    code, err, data = run(tmp_path, scenario)
    assert code == 0, err
    found = data["cases"][0]["numerical_stability"]
    assert [f["when"] for f in found] == ["start", "end"], found
    assert found[0]["method"] == solver and found[0]["eigenvalue"][0] == pytest.approx(-100.0)
    expected = (limit or rk4_real_limit()) / 100.0
    assert found[0]["stable_step_s"] == pytest.approx(expected, rel=1e-6)
    assert f"the {solver.upper()} step 0.1 s of component 'plant'" in err, err
    scenario["components"]["plant"]["substeps"] = 100  # h = 1 ms: inside
    code, err, data = run(tmp_path, scenario)
    assert code == 0 and data["cases"][0]["numerical_stability"] == [], err
