"""`smcosim linearize`: one component alone, the loop between two points, --set after --case,
the operating point's report, bounded options and interruption."""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys

import numpy as np
import yaml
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
    for line in proc.stderr:  # said once loading and fusing are done
        if "simulating the trajectory to t = 2500 s" in line:
            break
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


# ----------------------------------------------------------------- a sampled-data loop
def _msd_sampled_loop_poles(T: float = 0.01) -> np.ndarray:
    """The discrete-time poles of msd_smc.yaml's loop at its equilibrium, derived here: the
    plant m y'' + c y' + k y = F discretised exactly with a zero-order hold over T (matrix
    exponential), the law F_k = m(-lambda v + (eta/phi)(lambda (r - y) - v)) + c v + k y
    (inside its boundary layer, below the force limit) sampled at t_k and held; the map
    w = (y, v, F) -> (Ad x + Bd F_k, F_k)."""
    from scipy.linalg import expm

    m, k, c, lam, eta, phi = 2.0, 50.0, 4.0, 5.0, 2.0, 0.05  # msd_blocks.yaml's values
    Ac = np.array([[0.0, 1.0], [-k / m, -c / m]])
    Bc = np.array([[0.0], [1.0 / m]])
    M = expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * T)
    Ad, Bd = M[:2, :2], M[:2, 2:]
    K = np.array([[k - m * eta * lam / phi, c - m * (lam + eta / phi)]])  # dF_k/d(y, v)
    Phi = np.block([[Ad + Bd @ K, np.zeros((2, 1))], [K, np.zeros((1, 1))]])
    return np.sort_complex(np.linalg.eigvals(Phi))


def test_a_sampled_loop_is_linearised_in_discrete_time(tmp_path, capsys):
    """Broken: linearize of msd_smc.yaml (a 10 ms sampled SMC) printed the open-loop plant's
    poles -1 +- 4.9j as the loop's. Now: the one-period map's poles in z and ln(z)/T."""
    path = ROOT / "scenarios" / "examples" / "msd_smc.yaml"
    assert main(["linearize", str(path), "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "sampled-data loop" in text and "zero-order hold" in text, text
    assert "asymptotically stable" in text and "at a fixed point" in text, text
    data = json.loads((tmp_path / "linearization.json").read_text())
    assert data["period_s"] == pytest.approx(0.01)
    ours = np.sort_complex(np.array([complex(*p) for p in data["poles_z"]]))
    assert ours == pytest.approx(_msd_sampled_loop_poles(), abs=1e-6)
    plant = np.linalg.eigvals(np.array([[0.0, 1.0], [-25.0, -2.0]]))  # open loop: -1 +- 4.9j
    finite = [complex(*p) for p in data["poles_s"] if None not in p]
    assert all(abs(s - q) > 0.5 for s in finite for q in plant)
    assert sorted(s.real for s in finite) == pytest.approx(
        sorted(np.log(z).real / 0.01 for z in _msd_sampled_loop_poles() if abs(z) > 1e-12),
        rel=1e-6)


@pytest.mark.parametrize("args, option", [(["--root-locus", "controller.lambda",
                                            "--range", "1:10"], "--root-locus"),
                                           (["--input", "controller.F"], "--input")])
def test_a_sampled_loop_refuses_what_a_continuous_linearisation_would_answer(args, option,
                                                                             tmp_path, capsys):
    path = ROOT / "scenarios" / "examples" / "msd_smc.yaml"
    assert main(["linearize", str(path), "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert option in err and "sampled" in err and "Traceback" not in err, err


def test_a_sampled_controller_beside_an_fmu_plant_is_refused_not_frozen(tmp_path, capsys):
    """With an FMU plant the loop is joined from component linearisations, which would hold the
    sampled controller's output frozen (the open-loop plant's poles): refused, naming it."""
    scenario = ROOT / "scenarios" / "examples" / "msd_smc.yaml"
    fmu = tmp_path / "plant.fmu"
    assert main(["export", str(scenario), "--component", "plant", "--kind", "me",
                 "-o", str(fmu)]) == 0
    data = yaml.safe_load(scenario.read_text())
    data["libraries"] = [str(scenario.parent / "msd_blocks.yaml")]
    data["components"]["plant"] = {"fmu": str(fmu)}
    path = tmp_path / "fmu_loop.yaml"
    path.write_text(yaml.safe_dump(data))
    capsys.readouterr()
    assert main(["linearize", str(path), "--out", str(tmp_path / "lin")]) == 2
    err = capsys.readouterr().err
    assert "'controller' is sampled" in err and "open-loop" in err, err


def test_the_api_refuses_a_continuous_state_space_of_a_sampled_loop():
    from models.errors import InputError
    from orchestrator import api
    with pytest.raises(InputError, match="sampled-data loop"):
        api.linearize_scenario(ROOT / "scenarios" / "examples" / "msd_smc.yaml")
