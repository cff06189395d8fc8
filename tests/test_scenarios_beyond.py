"""The beyond-the-thesis scenarios (PRODUCT.md 4, last bullet) run from the CLI, shortened.

Each scenario runs through ``orchestrator.cli.main`` with a reduced stop time (``--set``), and
its metrics are checked against expectations that do not come from the run itself:

* terrain change: the track thrust on each ground against (3.21)-(3.22) evaluated here with both
  values of mu_t, the jump between them, Wong's steerability condition for the 1.14 grass, the
  stiff skid_dynamic loop's step convergence (1 ms vs 0.5 ms);
* motor swap: the first-order motor's start current equals the stall current v_max / R_a, the
  path does not notice L_a (singular perturbation), the inductance smooths the current;
* controller FMU: exported by ``smcosim export``, the FMU in the loop follows the symbolic
  controller's trajectory to rounding, under the master and in the compiled step function;
* robustness sweep: ``smcosim sweep`` over slip x radius, the radius key alone moves the
  reference (no slip: no error at either radius), slip pushes the vehicle outside.
"""
from __future__ import annotations

import csv
import json
import pathlib

import pytest

from expectations import all_passed
from models import vehicle
from orchestrator.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
P = vehicle.defaults()
W = P["m"] * P["g"]  # vehicle weight, N


def run_cli(*argv: str) -> int:
    return main([str(a) for a in argv])


def cases_of(out: pathlib.Path) -> dict[str, dict[str, float]]:
    """Metrics per case label from DIR/metrics.json."""
    data = json.loads((out / "metrics.json").read_text())
    assert data["complete"]
    return {c["label"]: c["metrics"] for c in data["cases"]}


def expectations_of(out: pathlib.Path) -> list[dict]:
    return json.loads((out / "metrics.json").read_text())["expectations"]


def outer_inner_thrust_3_21(mu_t: float, V: float) -> tuple[float, float]:
    """(3.21)-(3.22): f_r W/2 +- mu_t W l / (4 B), f_r = f0 + fs V (3.18)."""
    f_r = P["f0"] + P["fs"] * V
    turn = mu_t * W * P["l"] / (4 * P["B"])
    return f_r * W / 2 + turn, f_r * W / 2 - turn


# ------------------------------------------------------------------ terrain change
#: change at 6 s (the concrete loop is steady by 5 s), run to 12 s, windows of 2 s
TERRAIN_SHORT = ["experiment.stop=12", "stimuli.terrain.time=6", "metrics.0.window=2",
                 "metrics.1.window=6", "metrics.2.window=2", "metrics.3.window=2",
                 "metrics.4.window=2", "metrics.5.window=2"]


def run_terrain(out: pathlib.Path, *extra: str) -> dict[str, dict[str, float]]:
    sets = [a for s in TERRAIN_SHORT + list(extra) for a in ("--set", s)]
    assert run_cli("run", SCENARIOS / "tagv_terrain_change.yaml", "-o", out, *sets) == 0
    return cases_of(out)


@pytest.fixture(scope="module")
def terrain(tmp_path_factory):
    out = tmp_path_factory.mktemp("terrain")
    return out, run_terrain(out)


def test_terrain_thrust_follows_3_21_on_concrete_and_on_grass(terrain):
    out, cases = terrain
    for label, mu_t in (("concrete", 0.9), ("grass 0.67", 0.67)):
        m = cases[label]
        outer, inner = outer_inner_thrust_3_21(mu_t, 0.8)
        # the loop holds V = 0.8 m/s on a circle about 3.05-3.13 m: (3.39)'s speed terms and
        # the wider circle are below 2 %
        assert m["outer_thrust_N"] == pytest.approx(outer, rel=0.02), label
        assert m["inner_thrust_N"] == pytest.approx(inner, rel=0.02), label
        assert m["yaw_rate"] == pytest.approx(0.8 / 3.0, rel=0.08), label  # still on the circle
    jump = (0.67 - 0.9) * W * P["l"] / (4 * P["B"])  # (3.21) on grass minus on concrete
    assert cases["grass 0.67"]["outer_thrust_N"] - cases["concrete"]["outer_thrust_N"] == \
        pytest.approx(jump, rel=0.05)
    assert cases["grass 0.67"]["inner_thrust_N"] - cases["concrete"]["inner_thrust_N"] == \
        pytest.approx(-jump, rel=0.05)
    # the drive was sized for it: the outer current stays below the 25 A limit on concrete
    assert cases["concrete"]["outer_current_A"] < 25.0
    # less turning resistance, less skid, less drift: closer to the path on grass 0.67
    assert 0 < cases["grass 0.67"]["tracking_error_mm"] < cases["concrete"]["tracking_error_mm"]
    assert all_passed(expectations_of(out)), expectations_of(out)


def test_hard_grass_is_beyond_the_steerability_limit(terrain):
    """mu_t = 1.14: the outer track would need more thrust (3.21) than its traction limit
    mu_a W / 2, so no drive and no controller can hold the circle."""
    _, cases = terrain
    assert outer_inner_thrust_3_21(1.14, 0.8)[0] > P["mu_a"] * W / 2
    assert outer_inner_thrust_3_21(0.9, 0.8)[0] < P["mu_a"] * W / 2  # concrete is steerable
    hard = cases["grass 1.14"]
    assert hard["tracking_error_mm"] > 500.0  # half a metre outside within 6 s
    assert abs(hard["yaw_rate"]) < 0.25 * 0.8 / 3.0
    assert hard["peak_error_after_change_m"] > cases["concrete"]["peak_error_after_change_m"]


def test_terrain_loop_is_converged_in_the_step(terrain, tmp_path):
    """skid_dynamic is stiff; the compiled 1 ms RK4 loop agrees with 0.5 ms steps."""
    _, coarse = terrain
    fine = run_terrain(tmp_path, "experiment.step=0.0005",
                       "matrix.rows={grass 0.67: {stimuli.terrain.final: 0.67}}", "expectations=[]")
    a, b = coarse["grass 0.67"], fine["grass 0.67"]
    assert b["tracking_error_mm"] == pytest.approx(a["tracking_error_mm"], abs=1.0)
    assert b["outer_thrust_N"] == pytest.approx(a["outer_thrust_N"], abs=1.0)
    assert b["peak_error_after_change_m"] == pytest.approx(a["peak_error_after_change_m"],
                                                           abs=1e-3)


# ------------------------------------------------------------------ motor swap
def test_motor_swap_changes_the_current_not_the_path(tmp_path):
    sets = ["experiment.stop=8", "metrics.0.window=3", "metrics.3.window=3"]
    assert run_cli("run", SCENARIOS / "tagv_motor_swap.yaml", "-o", tmp_path,
                   *[a for s in sets for a in ("--set", s)]) == 0
    cases = cases_of(tmp_path)
    first, armature = cases["first_order"], cases["armature"]
    # at t = 0 the speed loop asks full voltage of a motor at rest: the first-order current
    # is the stall current v_max / R_a at once (Table 4.1), the inductance delays the rise
    assert first["peak_current_A"] == pytest.approx(24.0 / 0.47, rel=1e-9)
    assert armature["peak_current_A"] < first["peak_current_A"]
    assert armature["current_variation_A_per_s"] < first["current_variation_A_per_s"]
    # L_a / R_a = 2.1 ms is fast against the loop: the path is the same to well below 1 mm
    assert armature["tracking_error_mm"] == pytest.approx(first["tracking_error_mm"], abs=0.1)
    assert armature["peak_error_m"] == pytest.approx(first["peak_error_m"], abs=1e-4)
    assert armature["electrical_energy_J"] == pytest.approx(first["electrical_energy_J"],
                                                            rel=0.01)
    assert all_passed(expectations_of(tmp_path))


# ------------------------------------------------------------------ controller FMU
def test_controller_fmu_follows_the_symbolic_controller(tmp_path):
    fmu = tmp_path / "controller.fmu"
    assert run_cli("export", "path_controller", "--level", "smc_hyper", "-o", fmu) == 0
    sets = [f"components.controller.fmu={fmu}", "experiment.stop=1.2", "metrics.0.window=0.5"]
    out = tmp_path / "run"
    assert run_cli("run", SCENARIOS / "tagv_controller_fmu.yaml", "-o", out,
                   *[a for s in sets for a in ("--set", s)]) == 0
    cases = cases_of(out)
    reference = cases["symbolic (cosim)"]
    assert reference["final_x_m"] > 0.8  # it did drive (from rest towards 0.8 m/s, 1.2 s)
    for label in ("FMU (cosim)", "symbolic (compiled)"):
        for name in ("final_x_m", "final_y_m", "peak_error_m"):
            assert cases[label][name] == pytest.approx(reference[name], abs=1e-9), (label, name)
        assert cases[label]["tracking_error_mm"] == pytest.approx(
            reference["tracking_error_mm"], abs=1e-6)
        assert cases[label]["chattering"] == pytest.approx(reference["chattering"], rel=1e-6)


def test_controller_fmu_missing_is_an_input_error(tmp_path, capsys):
    missing = tmp_path / "nowhere" / "controller.fmu"
    assert run_cli("check", SCENARIOS / "tagv_controller_fmu.yaml", "--set",
                   f"components.controller.fmu={missing}") == 2
    err = capsys.readouterr().err
    assert "components.controller" in err and str(missing) in err


# ------------------------------------------------------------------ robustness sweep
def test_robustness_sweep_over_slip_and_radius(tmp_path):
    out = tmp_path / "sweep"
    code = run_cli("sweep", SCENARIOS / "tagv_robustness_sweep.yaml",
                   "--grid", "components.vehicle.start.slip_R=0,0.04",
                   "--grid", "components.path.parameters.R=2,4",
                   "--set", "experiment.stop=10", "--set", "metrics.0.window=3",
                   "--set", "metrics.5.window=3", "--quiet", "-o", out)
    assert code == 0
    with open(out / "table.csv", newline="") as fh:  # header "name [unit]"
        rows = [{k.rsplit(" [", 1)[0]: v for k, v in r.items()} for r in csv.DictReader(fh)]
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows)
    point = {(float(r["components.vehicle.start.slip_R"]),
              float(r["components.path.parameters.R"])): r for r in rows}
    error = {k: float(r["tracking_error_m"]) for k, r in point.items()}
    radius = {k: float(r["turning_radius"]) for k, r in point.items()}
    for R in (2.0, 4.0):
        assert abs(error[0.0, R]) < 0.005  # no slip: on the circle of the swept radius
        assert error[0.04, R] > error[0.0, R] + 0.01  # outer slip widens the turn, (3.10)
        for slip in (0.0, 0.04):  # the fitted circle agrees with the path block's error
            assert radius[slip, R] == pytest.approx(R + error[slip, R], abs=0.01)
