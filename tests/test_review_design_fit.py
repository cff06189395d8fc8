"""Review of `smcosim design`, `linearize`, `fit` and `tune` on a plant that is not the thesis's.

The plant is a YAML equation block written here: a sled m x'' + c x' + k_s x = clip(f, +-F_max)
under the built-in switched-gain SMC used in other units (signal m, command N). Expected numbers
are derived by hand from (4.20) and (4.38)-(4.50) or integrated with scipy, never taken from
smcosim. Each test pins a defect found in review (see the commit messages).
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from models import strict_json

ROOT = pathlib.Path(__file__).resolve().parents[1]

BLOCKS = {"blocks": {"sled": {
    "description": "mass on a damper and a spring, force limited in the actuator",
    "default": "linear",
    "parameters": {
        "m": {"unit": "kg", "value": 2.0, "min": 0.001},
        "c": {"unit": "N.s/m", "value": 4.0, "min": 0},
        "k_s": {"unit": "N/m", "value": 50.0, "min": 0},
        "F_max": {"unit": "N", "value": 30.0, "min": 0}},
    "inputs": {"f": {"unit": "N", "start": 0}},
    "states": {"x": {"unit": "m", "start": 0}, "v": {"unit": "m/s", "start": 0}},
    "outputs": {"pos": {"unit": "m"}, "vel": {"unit": "m/s"}},
    "equations": {"der(x)": "v", "pos": "x", "vel": "v"},
    "levels": {"linear": {"equations": {"der(v)": "(clip(f, -F_max, F_max) - c*v - k_s*x)/m"}}},
}}}


def smcosim(*args: str, cwd: pathlib.Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def sled_loop(folder: pathlib.Path) -> pathlib.Path:
    """A 0.5 m step of the spring-less sled (c = 8) under the SMC, with a design section."""
    (folder / "blocks.yaml").write_text(yaml.safe_dump(BLOCKS))
    path = folder / "sled.yaml"
    path.write_text(yaml.safe_dump({
        "name": "sled", "libraries": ["blocks.yaml"],
        "components": {
            "plant": {"block": "sled", "parameters": {"k_s": 0.0, "c": 8.0}},
            "controller": {"block": "position_controller", "level": "smc",
                           "options": {"signal_unit": "m", "command_unit": "N"},
                           "parameters": {"lambda": 5.0, "eta": 70.0, "u_max": 30.0}}},
        "stimuli": {"reference": {"type": "step", "initial": 0.0, "final": 0.5, "time": 0.0,
                                  "unit": "m"}},
        "connections": [{"from": "reference.y", "to": "controller.r"},
                        {"from": "plant.pos", "to": "controller.y"},
                        {"from": "plant.vel", "to": "controller.y_dot"},
                        {"from": "controller.u", "to": "plant.f"}],
        "experiment": {"stop": 6.0, "step": 0.001, "mode": "compiled", "master": "jacobi"},
        "record": ["plant.pos", "plant.vel", "controller.u"],
        "metrics": [
            {"name": "overshoot", "kind": "overshoot", "signal": "plant.pos", "reference": 0.5},
            {"name": "settling_time", "kind": "settling_time", "signal": "plant.pos",
             "reference": 0.5},
            {"name": "effort", "kind": "control_effort", "signal": "controller.u"}],
        "design": {
            "plant": "plant", "input": "f", "limit": "F_max", "control": "controller.u",
            "boundary_layer": "components.controller.parameters.phi",
            "surfaces": [{"coordinate": "x", "rate": "v", "normalisation": "input",
                          "slope": "components.controller.parameters.lambda",
                          "gain": "components.controller.parameters.eta",
                          "signal": "plant.pos", "reference": 0.5, "travel": 0.5}],
            "specs": {"max_overshoot": 0.02, "settling_time": 3.0, "max_peak_input": 30.0}},
    }, sort_keys=False))
    return path


def sled_open_loop(folder: pathlib.Path) -> pathlib.Path:
    """A 10 N force step at 0.1 s on the sled, started at m = 1, c = 2 (truth 2, 4)."""
    (folder / "blocks.yaml").write_text(yaml.safe_dump(BLOCKS))
    path = folder / "sled_ol.yaml"
    path.write_text(yaml.safe_dump({
        "name": "sled_ol", "libraries": ["blocks.yaml"],
        "components": {"plant": {"block": "sled", "parameters": {"m": 1.0, "c": 2.0}}},
        "stimuli": {"force": {"type": "step", "initial": 0.0, "final": 10.0, "time": 0.1,
                              "unit": "N"}},
        "connections": [{"from": "force.y", "to": "plant.f"}],
        "experiment": {"stop": 3.0, "step": 0.001, "mode": "compiled", "master": "jacobi"},
        "record": ["plant.pos", "plant.vel"],
        "metrics": [{"name": "final_pos", "kind": "final_mean", "signal": "plant.pos"}],
    }, sort_keys=False))
    return path


def step_response(m: float, c: float, k_s: float, t: np.ndarray) -> np.ndarray:
    """x(t) of m x'' + c x' + k_s x = 10 N (from 0.1 s) by solve_ivp."""
    def rhs(time, y):
        return [y[1], ((10.0 if time >= 0.1 else 0.0) - c * y[1] - k_s * y[0]) / m]

    return solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0], t_eval=t, max_step=1e-3, rtol=1e-10,
                     atol=1e-12).y[0]


def noisy_step_data(folder: pathlib.Path, m: float, c: float, k_s: float = 50.0,
                    sigma: float = 0.004) -> pathlib.Path:
    """The step response with Gaussian noise, 151 samples over 3 s."""
    t = np.linspace(0.0, 3.0, 151)
    x = step_response(m, c, k_s, t) + np.random.default_rng(1).normal(0.0, sigma, t.size)
    path = folder / "data.csv"
    np.savetxt(path, np.c_[t, x], delimiter=",", header="time,plant.pos", comments="")
    return path


def sled_reach_time() -> float:
    """Time for the spring-less sled of sled_loop (m = 2, c = 8, F_max = 30) to cover its
    0.5 m travel from rest at full force: q(t) = w (t - tau (1 - e^(-t/tau))) = 0.5 (brentq),
    w = F_max/c, tau = m/c (shorter than the 4 tau = 1 s to full rate)."""
    w, tau = 30.0 / 8.0, 2.0 / 8.0
    return brentq(lambda t: w * (t - tau * (1 - np.exp(-t / tau))) - 0.5, 0.0, 1.0)


def metrics_of(folder: pathlib.Path) -> dict:
    return json.loads((folder / "metrics.json").read_text())["cases"][0]["metrics"]


def test_fitted_file_keeps_the_set_overrides(tmp_path):
    """Broken: fitted.yaml dropped the --set overrides of the fit, so `smcosim run fitted.yaml`
    ran the fitted value on another plant. The fit of c with m = 2 given by --set must also
    recover the truth within its standard errors."""
    scenario = sled_open_loop(tmp_path)
    data = noisy_step_data(tmp_path, m=2.0, c=4.0)
    out = tmp_path / "fit"
    done = smcosim("fit", str(scenario), "--set", "components.plant.parameters.m=2.0",
                   "--param", "components.plant.parameters.c=0.5:10", "--data", str(data),
                   "--signals", "plant.pos", "-o", str(out), "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "fit.json").read_text())
    (best,) = [p["best"] for p in summary["parameters"]]
    std = summary["statistics"]["std"]["components.plant.parameters.c"]
    assert abs(best - 4.0) < 3 * std and std < 0.1
    fitted = yaml.safe_load((out / "fitted.yaml").read_text())
    assert fitted["components"]["plant"]["parameters"]["m"] == 2.0
    run = smcosim("run", str(out / "fitted.yaml"), "-o", str(tmp_path / "run"), "--quiet",
                  cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    # the mean of x over the last 10 % of the fitted model m = 2, c = best (0.2003 with the
    # scenario's m = 1)
    expected = np.mean(step_response(2.0, best, 50.0, np.linspace(0.0, 3.0, 3001))[2700:])
    assert metrics_of(tmp_path / "run")["final_pos"] == pytest.approx(expected, abs=1e-4)


def test_tune_starts_at_the_whole_design_point(tmp_path):
    """Broken: `tune` said it started from the energy-based design point but took only the
    tuned key from it (lambda) and kept the scenario's eta = 70, so the start's effort was
    4.7 x the design point's. Now the start is the design point (measured by `design`), the
    constraint holds at the best point and `smcosim run` of fitted.yaml reproduces it."""
    scenario = sled_loop(tmp_path)
    design = smcosim("design", str(scenario), "--out", str(tmp_path / "design"), "--json",
                     cwd=tmp_path)
    assert design.returncode == 0, design.stderr
    report = json.loads((tmp_path / "design" / "design_report.json").read_text())["design"]
    measured = report["runs"][-1]
    # hand derivation, (4.20) with beta = m = 2, Gamma = c = 8, alpha = 0: k = lambda^2 + 8 lambda;
    # the settling bound ln(1/0.02) / (3 s - reach time) and phi = lambda 0.02 0.5 / 4
    lam = np.log(50.0) / (3.0 - sled_reach_time())
    point = report["design_point"]
    assert point["components.controller.parameters.lambda"] == pytest.approx(lam, rel=1e-9)
    assert point["components.controller.parameters.eta"] == pytest.approx(lam**2 + 8 * lam)
    assert point["components.controller.parameters.phi"] == pytest.approx(lam * 0.0025)
    out = tmp_path / "tune"
    done = smcosim("tune", str(scenario), "--param",
                   "components.controller.parameters.lambda=0.5:8", "--objective",
                   "settling_time", "--constraint", "effort<=4.5", "-o", str(out), "--quiet",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "tune.json").read_text())
    (effort,) = summary["constraints"]
    assert effort["start"] == pytest.approx(measured["max_control_effort"], rel=1e-6)
    assert summary["objective"]["start"] == pytest.approx(measured["settling_time"], rel=1e-6)
    assert effort["best"] <= 4.5 and summary["objective"]["best"] < measured["settling_time"]
    run = smcosim("run", str(out / "fitted.yaml"), "-o", str(tmp_path / "run"), "--quiet",
                  cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    got = metrics_of(tmp_path / "run")
    assert got["effort"] == pytest.approx(effort["best"], rel=1e-6)
    assert got["settling_time"] == pytest.approx(summary["objective"]["best"], rel=1e-6)


def test_unidentifiable_parameter_has_no_standard_error(tmp_path):
    """Broken: a parameter with no effect (the force limit, never reached by a 10 N step) was
    flagged unidentifiable but reported with standard error 0, i.e. known exactly. m and c
    must still be recovered within three standard errors."""
    scenario = sled_open_loop(tmp_path)
    data = noisy_step_data(tmp_path, m=2.0, c=4.0)
    out = tmp_path / "fit"
    done = smcosim("fit", str(scenario), "--param", "components.plant.parameters.m=0.5:5",
                   "--param", "components.plant.parameters.c=0.5:10",
                   "--param", "components.plant.parameters.F_max=20:100", "--data", str(data),
                   "--signals", "plant.pos", "-o", str(out), "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "F_max has no effect" in done.stderr
    stats = strict_json.read_json(out / "fit.json")["statistics"]  # inf: written as null
    std = stats["std"]
    assert std["components.plant.parameters.F_max"] == float("inf")
    best = {p["name"]: p["best"] for p in json.loads((out / "fit.json").read_text())
            ["parameters"]}
    for name, true in (("m", 2.0), ("c", 4.0)):
        key = f"components.plant.parameters.{name}"
        assert 0 < std[key] < 0.05 * true and abs(best[key] - true) < 3 * std[key]
    assert "| 30 | not determined" in (out / "fit.md").read_text()


@pytest.mark.parametrize("override, named, says", [
    # accepted before: a negative force limit gave a negative maximum rate c U/Gamma
    ("design.limit=-5", "'design.limit'", "must be > 0"),
    # before: written to design_point.yaml unchecked (--no-run), or "?: key 'components..."
    ("design.surfaces.0.slope=components.controller.parameters.lam",
     "'design.surfaces.0.slope'", "has no parameter 'lam'"),
    # before: the design point silently overwrote the plant's mass with the slope
    ("design.surfaces.0.gain=components.plant.parameters.m", "'design.surfaces.0.gain'",
     "is a value of the plant"),
])
def test_bad_design_keys_exit_2_at_the_key(tmp_path, override, named, says):
    scenario = sled_loop(tmp_path)
    done = smcosim("design", str(scenario), "--no-run", "--out", str(tmp_path / "d"),
                   "--set", override, cwd=tmp_path)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"{scenario}: --set {override}: key {named}" in done.stderr, done.stderr
    assert says in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "d" / "design_point.yaml").exists()


def test_fmu_plant_limit_named_by_its_parameter(tmp_path):
    """Broken: `limit: F_max` (the README: "a number or a plant parameter") was refused for an
    FMU plant ("give a number or one of []"). Now the FMU parameter's value is used, the
    scenario's when it sets one: max acceleration U/m (4.45) = 10 N / 2 kg, and with the
    'damping' normalisation beta = m/c, Gamma = 1, input gain 1/c, k = m lambda^2/(2c) +
    lambda + k_s/(2c) (4.20)."""
    scenario = sled_loop(tmp_path)
    fmu = tmp_path / "sled.fmu"
    export = smcosim("export", "sled", "--library", str(tmp_path / "blocks.yaml"), "--fmi",
                     "2", "--kind", "me", "-o", str(fmu), cwd=tmp_path)
    assert export.returncode == 0, export.stderr
    data = yaml.safe_load(scenario.read_text())
    data["components"]["plant"] = {"fmu": fmu.name, "parameters": {"F_max": 10.0}}
    data["experiment"]["mode"] = "cosim"
    data["design"]["surfaces"][0]["normalisation"] = "damping"
    path = tmp_path / "sled_fmu.yaml"
    path.write_text(yaml.safe_dump(data))
    done = smcosim("design", str(path), "--no-run", "--out", str(tmp_path / "d"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    (surface,) = json.loads((tmp_path / "d" / "design_report.json").read_text())["design"][
        "surfaces"]
    q = {k: v["value"] for k, v in surface["quantities"].items()}
    m, c, k_s = 2.0, 4.0, 50.0
    assert q["max_acceleration"] == pytest.approx(10.0 / m, rel=1e-6)
    assert q["beta"] == pytest.approx(m / c, rel=1e-6) and q["Gamma"] == pytest.approx(1.0)
    assert q["input_gain"] == pytest.approx(1 / c, rel=1e-6)
    assert q["alpha"] == pytest.approx(k_s / c, rel=1e-6)
    k = surface["relation"]["k(lambda) numeric"]
    lam = 3.0
    got = float(eval(k.replace("lambda", str(lam))))  # a polynomial printed by sympy
    assert got == pytest.approx(m * lam**2 / (2 * c) + lam + k_s / (2 * c), rel=1e-6)


def test_prime_mover_limits_carry_the_plant_units(tmp_path):
    """Broken: the maximum rate of a sled was printed in 1/s and its acceleration in 1/s^2
    (the motor's rad dropped), the travels without a unit. By hand, (4.38)-(4.49) with
    beta = m = 2 kg, Gamma = c = 8 N s/m, U = F_max = 30 N: U/c = 3.75 m/s, 4 tau U/c = 3.75 m,
    (U/c)/(2 c/m) = 0.46875 m, U/m = 15 m/s2."""
    scenario = sled_loop(tmp_path)
    done = smcosim("design", str(scenario), "--no-run", "--out", str(tmp_path / "d"),
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    (surface,) = json.loads((tmp_path / "d" / "design_report.json").read_text())["design"][
        "surfaces"]
    q = surface["quantities"]
    for name, value, unit in (("max_rate", 3.75, "m/s"), ("reach_travel", 3.75, "m"),
                              ("sliding_displacement", 0.46875, "m"),
                              ("max_acceleration", 15.0, "m/s2"), ("time_constant", 0.25, "s")):
        assert (q[name]["value"], q[name]["unit"]) == (pytest.approx(value), unit), name
    assert "| 3.75 | m/s |" in done.stdout


def test_unknown_option_names_the_command_once(tmp_path):
    """Broken: "error: smcosim smcosim: unrecognized arguments: ..." (the program's name
    twice). The message names the program once and where to read the options."""
    done = smcosim("linearize", "x.yaml", "--output", "a.b", "c.d", cwd=tmp_path)
    assert done.returncode == 2
    assert "smcosim smcosim" not in done.stderr
    assert "smcosim linearize: unrecognized arguments: c.d (see 'smcosim linearize --help')" \
        in done.stderr


def test_settling_bound_of_a_short_travel(tmp_path):
    """Broken: the settling bound always left 4 time constants (1 s) for reaching full rate,
    though the 0.5 m step is covered long before (full rate: 3.75 m/s). With a 1.2 s settling
    spec it declared the design INFEASIBLE (lambda >= 19.6 above the (4.50) bound 8) while the
    closed loop it then ran settled in 0.6 s; below 1 s it refused the spec (exit 2). Now the
    reaching phase is the time q(t) = w (t - tau (1 - e^(-t/tau))) takes to cover the travel,
    found here with scipy's brentq, and the closed loop meets the spec."""
    scenario = sled_loop(tmp_path)
    done = smcosim("design", str(scenario), "--out", str(tmp_path / "d"), "--set",
                   "design.specs.settling_time=1.2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "INFEASIBLE" not in done.stdout
    t_reach = sled_reach_time()
    report = json.loads((tmp_path / "d" / "design_report.json").read_text())["design"]
    lam = report["design_point"]["components.controller.parameters.lambda"]
    assert lam == pytest.approx(np.log(50.0) / (1.2 - t_reach), rel=1e-6)
    assert report["specs"]["settling_time"]["met"]
    assert report["specs"]["settling_time"]["measured"] <= 1.2


def test_report_says_when_the_coordinate_never_settles(tmp_path):
    """Broken: with the spring (k_s = 50 N/m) the switched-gain law u = eta |e| sat(s) holds
    the sled at e = k_s r/(eta + k_s) off the target, so it never settles; the report printed
    "measured nan s" and an empty "Verdicts: " line. The verdict is "not met" with the
    steady error predicted by hand (the run's final value)."""
    scenario = sled_loop(tmp_path)
    done = smcosim("design", str(scenario), "--out", str(tmp_path / "d"), "--set",
                   "components.plant.parameters.k_s=50.0", "--set",
                   "design.iterations=1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "| settling_time | 3 s | never within the band in the run | **not met** |" \
        in done.stdout
    assert "Verdicts: no checks" in done.stdout and "nan" not in done.stdout
    eta = json.loads((tmp_path / "d" / "design_report.json").read_text())["design"][
        "design_point"]["components.controller.parameters.eta"]
    run = smcosim("run", str(tmp_path / "d" / "design_point.yaml"), "-o", str(tmp_path / "r"),
                  "--quiet", "--set", "experiment.stop=12.0", "--set",
                  "metrics=[{name: final, kind: final_value, signal: plant.pos}]",
                  cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    # at rest s = lambda e > phi: eta e = k_s (r - e), e = k_s r / (eta + k_s)
    error = 50.0 * 0.5 / (eta + 50.0)
    assert error > 0.02 * 0.5  # outside the settling band: the verdict is right
    assert metrics_of(tmp_path / "r")["final"] == pytest.approx(0.5 - error, abs=1e-3)


def test_fit_names_the_metric_without_a_value(tmp_path):
    """Broken: a target on a metric that is NaN at the start (the spring-loaded sled never
    settles, see above) failed with "a metric is not a number" - which one, and why, unsaid."""
    scenario = sled_loop(tmp_path)
    done = smcosim("fit", str(scenario), "--set", "components.plant.parameters.k_s=50.0",
                   "--param", "components.controller.parameters.lambda=1:8", "--target",
                   "settling_time@sled=1.0", "-o", str(tmp_path / "f"), "--quiet",
                   cwd=tmp_path)
    assert done.returncode == 1, done.stderr
    assert "the metric(s) ['settling_time'] have no value there" in done.stderr
    assert "Traceback" not in done.stderr


def test_linearize_component_poles_of_the_sled(tmp_path):
    """`linearize --component` of the user plant alone: m s^2 + c s + k_s = 0 by hand, with
    k_s = 0: poles 0 and -c/m = -4 (c = 8, m = 2). Broken: the pole at the origin printed
    'zeta nan'."""
    scenario = sled_loop(tmp_path)
    done = smcosim("linearize", str(scenario), "--component", "plant", "--out",
                   str(tmp_path / "l"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "nan" not in done.stdout and "zeta - (a pole at the origin)" in done.stdout
    poles = json.loads((tmp_path / "l" / "linearization.json").read_text())["poles"]
    assert sorted(p[0] for p in poles) == pytest.approx([-4.0, 0.0], abs=1e-9)
    assert all(p[1] == 0 for p in poles)
