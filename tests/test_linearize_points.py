"""`smcosim linearize`: one component alone, the loop between two points, --set after --case,
the operating point's report, bounded options and interruption."""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from orchestrator.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
MOTOR = str(ROOT / "scenarios" / "motor_step.yaml")
# Table 4.1 with b = 0.01 (independent of the blocks' code): T_m th'' + th' = K_m v (3.41)
R_a, K_T, K_b, b, J = 0.47, 0.041, 0.041, 0.01, 5e-5 + 50e-3 / 16**2
T_M, K_M = R_a * J / (R_a * b + K_T * K_b), K_T / (R_a * b + K_T * K_b)


def lin(tmp_path, *args) -> dict:
    assert main(["linearize", MOTOR, "--out", str(tmp_path), *args]) == 0
    return json.loads((tmp_path / "linearization.json").read_text())


def test_one_component_alone(tmp_path, capsys):
    data = lin(tmp_path, "--component", "motor")
    assert np.array(data["A"]) == pytest.approx(np.array([[0, 1], [0, -1 / T_M]]), rel=1e-9)
    assert np.array(data["B"])[:, data["inputs"].index("pin.v")] == pytest.approx(
        [0, K_M / T_M], rel=1e-9)
    assert "the start point is an equilibrium" in capsys.readouterr().out


def test_loop_between_points_with_set_after_case(tmp_path, capsys):
    kp = 2.0  # the case sets 2.17; --set must win, and say so
    data = lin(tmp_path, "--case", "P k=2.17 (thesis critical)", "--set",
               f"components.controller.parameters.kp={kp}", "--input", "controller.u",
               "--output", "motor.flange.phi")
    captured = capsys.readouterr()
    assert "applied last" in captured.err and "controller.parameters.kp" in captured.err
    poles = np.sort_complex(np.array([complex(*p) for p in data["poles"]]))
    expected = np.sort_complex(np.roots([T_M, 1.0, K_M * kp]))  # T_m s^2 + s + K_m kp
    assert poles == pytest.approx(expected, rel=1e-9)
    # from d (added to u) to theta: K_m / (T_m s^2 + s + K_m kp), DC gain 1/kp
    A, B, C, D = (np.array(data[k]) for k in "ABCD")
    assert (C @ np.linalg.solve(-A, B) + D).item() == pytest.approx(1 / kp, rel=1e-9)
    # the start (0 rad, reference 20 rad) is no equilibrium: said, with the distance
    assert "NOT an equilibrium" in captured.out and data["distance"] == pytest.approx(20.0)
    assert data["equilibrium_found"] and data["equilibrium_residual"] < 1e-9


@pytest.mark.parametrize("args, option", [
    (["--points", "0", "--root-locus", "controller.eta", "--range", "0:1"], "--points"),
    (["--points", "-5"], "--points"),
    (["--points", "100000000"], "--points"),
    (["--at", "time", "--time", "100"], "--time"),
    (["--output", "motor.flange.phi"], "--output"),
])
def test_bad_bounds_exit_2_naming_the_option(args, option, capsys):
    assert main(["linearize", MOTOR, *args]) == 2
    err = capsys.readouterr().err
    assert option in err and "Traceback" not in err


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_inside_the_trajectory_stops_linearize(tmp_path, signum):
    """The run stops and says so (how fast: `make bench`); nothing claims to be complete."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "linearize",
         str(ROOT / "scenarios" / "tagv_circle.yaml"), "--at", "time", "--out", str(tmp_path),
         # a trajectory of minutes, so the signal cannot come after the run ended
         # (the scenario's own 25 s took 5 s on a quiet machine: CI once finished first)
         "--set", "experiment.stop=2500"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)  # loading and fusing, then inside the trajectory
    if proc.poll() is not None:
        pytest.fail(f"linearize ended before the signal: {proc.communicate()}")
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=120)  # a hang guard, not a timing bound
    finally:
        if proc.poll() is None:  # never leave the run behind a failed test
            proc.kill()
            proc.communicate()
    assert "interrupted" in err and proc.returncode == 1, err
    assert "Traceback" not in err and not (tmp_path / "linearization.json").exists()


def test_loop_with_an_fmu_plant_equals_the_symbolic_loop(tmp_path):
    import yaml
    from fmus.export import export_fmu
    from models import registry
    fmu = tmp_path / "motor_me.fmu"
    export_fmu(registry.create("dc_motor", "first_order"), fmu, fmi_version=2, kind="me")
    data = yaml.safe_load(pathlib.Path(MOTOR).read_text())
    data["components"]["motor"] = {"fmu": str(fmu)}
    data.pop("design")
    data["experiment"]["mode"] = "cosim"
    path = tmp_path / "motor_fmu.yaml"
    path.write_text(yaml.safe_dump(data))
    args = ["--case", "SMC lambda=110", "--set", "matrix.rows={\"P\": {components.controller."
            "level: p, components.controller.parameters: {kp: 3.0}}}", "--set",
            "expectations=[]", "--case", "P", "--input", "controller.u", "--output",
            "motor.flange.phi"]
    assert main(["linearize", str(path), "--out", str(tmp_path / "f"), *args]) == 0
    got = json.loads((tmp_path / "f" / "linearization.json").read_text())
    poles = np.sort_complex(np.array([complex(*p) for p in got["poles"]]))
    assert poles == pytest.approx(np.sort_complex(np.roots([T_M, 1.0, K_M * 3.0])), rel=1e-7)
