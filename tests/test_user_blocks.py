"""Blocks of a user's own: Python libraries, YAML equation blocks, installed packages, derived
parameters, and everything the built-in blocks get (modes, linearize, FMU export and back).

The shipped examples (scenarios/examples/) are checked against solutions computed here
independently: the exact zero-order-hold discretisation of the mass-spring-damper under the
sampled SMC, scipy's solve_ivp of the ball-and-beam loop, and the analytic closed-loop poles.
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import yaml

import models
from models import registry
from orchestrator import api
from orchestrator.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenarios" / "examples"
G = 9.81


def smcosim(*args: str, cwd: pathlib.Path | None = None, pythonpath: str | None = None
            ) -> subprocess.CompletedProcess:
    """The real command line in a process of its own."""
    env = dict(os.environ, PYTHONPATH=pythonpath or str(ROOT))
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=cwd or ROOT,
                          capture_output=True, text=True, env=env, timeout=300)


@pytest.fixture
def cli(capsys, monkeypatch):
    """The command line's entry point in this process (fast): (exit code, stdout, stderr);
    the libraries it loads are forgotten afterwards (other tests walk the registry)."""
    before = set(registry.loaded_libraries())

    def run(*args: str, cwd: pathlib.Path | None = None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        code = main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    yield run
    for path in set(registry.loaded_libraries()) - before:
        models.unload_library(path)


def results(out: pathlib.Path, label: str) -> dict[str, np.ndarray]:
    path = out / "results" / label / "results.csv"
    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name.split(" [")[0]: data[:, i] for i, name in enumerate(header)}




# ----------------------------------------------------------------------------- the examples
MSD = dict(m=2.0, k=50.0, c=4.0, lam=5.0, eta=2.0, phi=0.05, F_max=100.0, Ts=0.01, r=0.1)


def msd_sampled_smc_exact(n_steps: int) -> np.ndarray:
    """Positions at t_k of m x'' + c x' + k x = F_k with F_k held over each period (exact
    ZOH via the matrix exponential) and F_k the SMC law at t_k, written out here."""
    p = MSD
    A = np.array([[0.0, 1.0], [-p["k"] / p["m"], -p["c"] / p["m"]]])
    B = np.array([0.0, 1.0 / p["m"]])
    M = scipy.linalg.expm(np.block([[A, B[:, None]], [np.zeros((1, 3))]]) * p["Ts"])
    Ad, Bd = M[:2, :2], M[:2, 2]
    x = np.zeros(2)
    out = []
    for _ in range(n_steps):
        out.append(x[0])
        s = p["lam"] * (p["r"] - x[0]) - x[1]
        sat = np.clip(s / p["phi"], -1, 1)
        F = p["m"] * (-p["lam"] * x[1] + p["eta"] * sat) + p["c"] * x[1] + p["k"] * x[0]
        x = Ad @ x + Bd * np.clip(F, -p["F_max"], p["F_max"])
    return np.array(out)


def test_yaml_msd_with_sampled_smc_matches_the_exact_zoh_solution(tmp_path, cli):
    code, _, err = cli("run", str(EXAMPLES / "msd_smc.yaml"), "-o", str(tmp_path))
    assert code == 0, err
    r = results(tmp_path, "msd_smc")
    expected = msd_sampled_smc_exact(len(r["time"]))
    assert np.max(np.abs(r["plant.position"] - expected)) < 1e-7
    assert abs(expected[-1] - MSD["r"]) < 1e-3  # and the law does its job
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["expectations"][0]["passed"]


def ball_beam_closed_loop(t_eval: np.ndarray, kp=0.5, kd=0.5, u_max=0.3, g=G) -> np.ndarray:
    """r'' = 5/7 g sin(theta), theta = clip(kp (0 - r) - kd r', +-u_max), by solve_ivp."""
    k_b = 5.0 / 7.0 * g

    def f(t, x):
        theta = np.clip(-kp * x[0] - kd * x[1], -u_max, u_max)
        return [x[1], k_b * np.sin(theta)]

    sol = scipy.integrate.solve_ivp(f, (0, t_eval[-1]), [0.2, 0.0], t_eval=t_eval,
                                    rtol=1e-10, atol=1e-12, method="LSODA")
    return sol.y[0]


@pytest.mark.parametrize("mode,tol", [("fused", 1e-7), ("compiled", 2e-4)])
def test_python_ball_beam_matches_solve_ivp(tmp_path, cli, mode, tol):
    code, _, err = cli("run", str(EXAMPLES / "ball_beam.yaml"), "-o", str(tmp_path),
                       "--set", f"experiment.mode={mode}", "--set", "experiment.master=jacobi")
    assert code == 0, err
    r = results(tmp_path, "ball_beam")
    expected = ball_beam_closed_loop(r["time"])
    assert np.max(np.abs(r["beam.position"] - expected)) < tol


def test_linearized_ball_beam_has_the_analytic_poles_and_follows_a_set_of_g(cli):
    # closed loop s^2 + k_b kd s + k_b kp with the derived k_b = 5/7 g: --set g re-derives it
    for g in (G, 1.62):
        ss = api.linearize_scenario(EXAMPLES / "ball_beam.yaml",
                                    {"components.beam.parameters.g": g},
                                    at={"beam.r": 0.0, "beam.v": 0.0})
        k_b = 5.0 / 7.0 * g
        expected = np.sort_complex(np.roots([1.0, k_b * 0.5, k_b * 0.5]))
        assert np.allclose(np.sort_complex(np.linalg.eigvals(ss.A)), expected, atol=1e-9)


def export(cli, tmp_path: pathlib.Path, scenario: pathlib.Path, component: str, fmi: int,
           kind: str) -> pathlib.Path:
    out = tmp_path / f"{component}_{fmi}{kind}.fmu"
    code, _, err = cli("export", str(scenario), "--component", component, "--fmi", str(fmi),
                       "--kind", kind, "-o", str(out))
    assert code == 0, err
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(out)) == []
    return out


def with_fmus(tmp_path: pathlib.Path, scenario: pathlib.Path, fmus: dict[str, pathlib.Path],
              start: dict[str, dict] | None = None) -> pathlib.Path:
    """The scenario with components replaced by FMUs (run as a co-simulation); ``start``:
    their start values by FMU variable name."""
    data = yaml.safe_load(scenario.read_text())
    data["libraries"] = [str(scenario.parent / lib) for lib in data.get("libraries", [])]
    for name, fmu in fmus.items():
        data["components"][name] = {"fmu": str(fmu)} | (
            {"start": start[name]} if start and name in start else {}) | (
            {"rtol": 1e-10, "atol": 1e-12} if fmu.stem.endswith("me") else {})  # CVode: tight
    data["experiment"]["mode"] = "cosim"
    path = tmp_path / f"fmu_{scenario.name}"
    path.write_text(yaml.safe_dump(data))
    return path


def test_yaml_blocks_exported_as_fmus_run_back_like_the_symbolic_loop(tmp_path, cli):
    from fmpy import read_model_description, simulate_fmu
    scenario = EXAMPLES / "msd_smc.yaml"
    plant = export(cli, tmp_path, scenario, "plant", 3, "me")
    fmus = {"plant": plant, "controller": export(cli, tmp_path, scenario, "controller", 2, "cs")}
    code, _, err = cli("run", str(with_fmus(tmp_path, scenario, fmus)), "-o", str(tmp_path / "f"))
    assert code == 0, err
    code, _, err = cli("run", str(scenario), "-o", str(tmp_path / "s"),
                       "--set", "experiment.mode=cosim")
    assert code == 0, err
    a, b = results(tmp_path / "f", "msd_smc"), results(tmp_path / "s", "msd_smc")
    # the ME plant is integrated by the importer's solver, the symbolic one by RK4 at 10 ms
    exact = msd_sampled_smc_exact(len(a["time"]))
    for run in (a, b):
        assert np.max(np.abs(run["plant.position"] - exact)) < 1e-5
    assert np.max(np.abs(a["controller.F"] - b["controller.F"])) < 1e-3
    # the derived parameters are calculatedParameters, computed from the FMU's parameters
    md = read_model_description(str(plant))
    causality = {v.name: v.causality for v in md.modelVariables}
    assert causality["omega_n"] == causality["zeta"] == "calculatedParameter"
    res = simulate_fmu(str(plant), stop_time=0.01, output=["omega_n", "zeta"],
                       start_values={"m": 3.0, "k": 75.0, "c": 6.0})
    assert res["omega_n"][-1] == pytest.approx(np.sqrt(75.0 / 3.0), rel=1e-12)
    assert res["zeta"][-1] == pytest.approx(6.0 / (2 * np.sqrt(75.0 * 3.0)), rel=1e-12)


def test_python_block_exported_as_fmu_runs_back_like_the_symbolic_loop(tmp_path, cli):
    scenario = EXAMPLES / "ball_beam.yaml"
    fmu = export(cli, tmp_path, scenario, "beam", 2, "cs")
    code, _, err = cli("run", str(with_fmus(tmp_path, scenario, {"beam": fmu},
                                            {"beam": {"r": 0.2}})),
                       "-o", str(tmp_path / "f"))
    assert code == 0, err
    code, _, err = cli("run", str(scenario), "-o", str(tmp_path / "s"))
    assert code == 0, err
    a, b = results(tmp_path / "f", "ball_beam"), results(tmp_path / "s", "ball_beam")
    assert np.max(np.abs(a["beam.position"] - b["beam.position"])) < 1e-6


def test_a_sweep_over_a_user_block_rederives_its_parameters(tmp_path, cli):
    # omega_n = sqrt(k/m) is derived; the sweep changes k and the linear plant's free
    # oscillation (controller force held at 0) has the period 2 pi / omega_d of each point
    code, _, err = cli("sweep", str(EXAMPLES / "msd_smc.yaml"), "--grid",
                       "components.plant.parameters.k=50,200", "-o", str(tmp_path),
                       "--set", "components.controller.parameters.F_max=0",
                       "--set", "components.plant.start.position=0.1",
                       "--set", "metrics.2.kind=final_mean",  # the mean over t = 1.8 .. 2.0 s
                       "--set", "metrics.2.window=0.205")
    assert code == 0, err
    rows = list(__import__("csv").DictReader((tmp_path / "table.csv").open()))
    finals = {round(float(r[next(k for k in r if k.startswith("components.plant"))])):
              float(r[next(k for k in r if k.startswith("final_position"))]) for r in rows}
    assert sorted(finals) == [50, 200]
    for k, final in finals.items():
        m, c = 2.0, 4.0
        wd = np.sqrt(k / m - (c / (2 * m)) ** 2)
        t = np.linspace(1.8, 2.0, 21)
        free = 0.1 * np.exp(-c / (2 * m) * t) * (np.cos(wd * t)
                                                 + c / (2 * m) / wd * np.sin(wd * t))
        assert final == pytest.approx(np.mean(free), abs=1e-6)


# ----------------------------------------------------------------------------- the library
def test_blocks_lists_user_blocks_with_their_origin(cli):
    code, out, err = cli("blocks", "--json", "--library", str(EXAMPLES / "ball_beam.py"))
    assert code == 0, err
    entries = {(e["block"], e["level"]): e for e in json.loads(out)}
    assert entries[("ball_beam", "nonlinear")]["origin"] == f"file {EXAMPLES / 'ball_beam.py'}"
    assert entries[("dc_motor", "armature")]["origin"] == "built-in"
    derived = {d["name"]: d for d in entries[("ball_beam", "linear")]["derived_parameters"]}
    assert derived["k_b"]["start"] == pytest.approx(5.0 / 7.0 * G)


def test_installed_package_blocks_come_through_the_entry_point_group(tmp_path):
    site = tmp_path / "site"
    (site / "crane_pkg").mkdir(parents=True)
    (site / "crane_pkg" / "__init__.py").write_text(textwrap.dedent('''
        from models import BlockBuilder, register

        @register("crane_trolley", "rigid")
        def rigid():
            b = BlockBuilder("crane_trolley", "rigid", "trolley of mass M pushed by a force")
            M = b.parameter("M", "kg", 10.0, "trolley mass")
            f = b.input("f", "N", 0.0, "force")
            x = b.state("x", "m", 0.0, "position")
            v = b.state("v", "m/s", 0.0, "speed")
            b.der(x, v)
            b.der(v, f / M)
            b.output("position", "m", x, "position")
            return b.build()
    '''))
    info = site / "crane_pkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crane-pkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[smcosim.blocks]\ncrane = crane_pkg\n")
    path = f"{ROOT}{os.pathsep}{site}"
    done = smcosim("blocks", "--json", "crane_trolley", pythonpath=path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)[0]["origin"] == "package crane-pkg"
    (site / "crane_pkg" / "__init__.py").write_text("raise RuntimeError('broken install')\n")
    done = smcosim("blocks", pythonpath=path)  # named; the built-in blocks still listed
    assert done.returncode == 0 and "dc_motor / " in done.stdout, done.stderr
    assert "package crane-pkg" in done.stderr and "broken install" in done.stderr


def test_nothing_of_a_user_module_runs_unless_the_scenario_names_it(tmp_path, cli):
    marker = tmp_path / "imported"
    (tmp_path / "helper_marks.py").write_text(f"MARK = {str(marker)!r}\n")
    (tmp_path / "my_blocks.py").write_text("from helper_marks import MARK  # a sibling module\n"
                                           "open(MARK, 'w').close()\n")
    scenario = yaml.safe_load((EXAMPLES / "ball_beam.yaml").read_text())
    scenario["libraries"] = [str(EXAMPLES / "ball_beam.py")]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    assert cli("check", "s.yaml", cwd=tmp_path)[0] == 0
    assert cli("blocks", cwd=tmp_path)[0] == 0
    assert not marker.exists()
    scenario["libraries"].append("my_blocks.py")
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    assert cli("check", "s.yaml", cwd=tmp_path)[0] == 0
    assert marker.exists()


def test_yaml_expressions_translate_to_casadi(tmp_path, cli):
    (tmp_path / "shapes.yaml").write_text(textwrap.dedent("""
        blocks:
          shaper:
            parameters:
              lambda: {unit: 1/s, value: 2.0}
              a: {unit: m, value: 0.5}
              b2: {unit: m2, value: a**2 + 1, description: derived with a literal}
              tiny: {unit: m, value: 1e-3, description: YAML 1.1 reads 1e-3 as text}
            inputs:
              x: {unit: m}
            outputs:
              ramp: {unit: m}
              smooth: {unit: "1"}
              band: {unit: "1"}
              rate: {unit: m/s}
              rms: {unit: m}
            equations:
              ramp: if_else(x > 0, x, 0)
              smooth: sat(x, a) + sign(x) * exp(-abs(x)/a) * (x >= -a and not x > a)
              band: 1 if -a <= x <= a else 0
              rate: lambda*clip(x, -a, a) + max(x, a)*0*lambda
              rms: sqrt(b2)*0 + hypot(x, a)
    """))
    code, _, err = cli("blocks", "--library", str(tmp_path / "shapes.yaml"), "shaper")
    assert code == 0, err
    blk = models.create("shaper")
    assert blk.origin == f"file {tmp_path / 'shapes.yaml'}"
    out = blk.functions["output"]
    for x in (-1.0, -0.3, 0.2, 0.9):
        y = np.array(out(0, [], [], x, blk.parameter_vector()).full()).ravel()
        sat = np.clip(x / 0.5, -1, 1)
        inside = -0.5 <= x <= 0.5
        assert y == pytest.approx([max(x, 0), sat + np.sign(x) * np.exp(-abs(x) / 0.5)
                                   * (x >= -0.5 and not x > 0.5), float(inside),
                                   2 * np.clip(x, -0.5, 0.5), np.hypot(x, 0.5)])
    assert "tiny" in blk.names("parameters") and blk.names("derived") == ["b2"]
    assert blk.parameter_values()["b2"] == pytest.approx(1.25)
    assert blk.with_values({"a": 2.0}).parameter_values()["b2"] == pytest.approx(5.0)


def test_tracked_vehicle_yaw_inertia_is_derived_from_mass_and_size():
    blk = models.create("tracked_vehicle", "skid_dynamic")
    iz = {v.name: v for v in blk.derived}["Iz"]
    L, W = 0.915, 0.435  # Table 3.1
    assert iz.start == pytest.approx(52.0 * (L**2 + W**2) / 12)
    heavier = blk.with_values({"m": 60.0})
    assert heavier.parameter_values()["Iz"] == pytest.approx(60.0 * (L**2 + W**2) / 12)
    with pytest.raises(KeyError, match="derived"):
        blk.with_values({"Iz": 5.0})


def test_levels_of_a_yaml_block_must_share_their_ports(tmp_path, cli):
    bad = tmp_path / "levels.yaml"
    bad.write_text(textwrap.dedent("""
        blocks:
          two:
            levels:
              a:
                inputs: {u: {unit: m}}
                outputs: {y: {unit: m}}
                equations: {y: u}
              b:
                inputs: {u: {unit: s}}
                outputs: {y: {unit: s}}
                equations: {y: u}
    """))
    code, _, err = cli("blocks", "--library", str(bad))
    assert code == 2
    assert str(bad) in err and "differ" in err


# ----------------------------------------------------------------------------- bad input
PLANT = """\
blocks:
  my_plant:
    parameters:
      m: {unit: kg, value: 1.0}
      c: {unit: N.s/m, value: 0.5}
      k: {unit: N/m, value: 4.0}
    inputs:
      F: {unit: N}
    states:
      x: {unit: m, start: 0}
      v: {unit: m/s, start: 0}
    outputs:
      y: {unit: m}
    equations:
      der(x): v
      der(v): (F - c*v - k*x)/m
      y: x
"""

BAD_YAML = {
    "syntax error": ("der(v): (F - c*v - k*x)/m", "der(v): (F - c*v - k*x/m",
                     "der(v)", "syntax error"),
    "unknown symbol": ("der(v): (F - c*v - k*x)/m", "der(v): (F - c*v - kk*x)/m",
                       "der(v)", "unknown symbol 'kk'"),
    "unit mismatch": ("der(v): (F - c*v - k*x)/m", "der(v): F - c*v - k*x",
                      "der(v)", "unit mismatch"),
    "duplicate name": ("      k: {unit: N/m, value: 4.0}",
                       "      k: {unit: N/m, value: 4.0}\n      k: {unit: N/m, value: 5.0}",
                       "k: {unit: N/m, value: 5.0}", "duplicate name 'k'"),
    "state without derivative": ("      der(x): v\n", "", "x: {unit: m, start: 0}",
                                 "state 'x' has no equation"),
    "derived cycle": ("      m: {unit: kg, value: 1.0}",
                      "      m: {unit: kg, value: 2*m2}\n      m2: {unit: kg, value: m/2}",
                      "m: {unit: kg, value: 2*m2}", "cycle"),
    "taken name": ("  my_plant:", "  dc_motor:", "dc_motor:", "already defined (built-in)"),
    "code injection": ("der(v): (F - c*v - k*x)/m", "der(v): __import__('os').getcwd()",
                       "der(v)", "unknown function '__import__('os').getcwd'"),
}


@pytest.mark.parametrize("case", sorted(BAD_YAML))
def test_bad_equation_blocks_exit_2_naming_file_line_and_key(tmp_path, cli, case):
    old, new, line_text, expected = BAD_YAML[case]
    assert old in PLANT
    text = PLANT.replace(old, new, 1)
    (tmp_path / "plant.yaml").write_text(text)
    (tmp_path / "s.yaml").write_text(textwrap.dedent("""
        name: bad
        libraries: [plant.yaml]
        components:
          p: {block: my_plant}
        experiment: {stop: 0.1}
    """))
    command = "run" if case == "unit mismatch" else "check"
    code, _, message = cli(command, "s.yaml", "-o", "out", cwd=tmp_path) \
        if command == "run" else cli(command, "s.yaml", cwd=tmp_path)
    assert code == 2, message
    line = next(i for i, t in enumerate(text.splitlines(), 1) if line_text in t)
    assert str(tmp_path / "plant.yaml") in message and f"line {line}:" in message
    assert "s.yaml: line 3" in message and expected in message
    assert "Traceback" not in message and len(message.splitlines()) == 1


def test_a_python_library_that_raises_on_import_exits_2_at_its_line(tmp_path, cli):
    (tmp_path / "broken.py").write_text("from models import register\n\n\nx = 1 / 0\n")
    (tmp_path / "s.yaml").write_text("name: bad\nlibraries: [broken.py]\ncomponents:\n"
                                     "  p: {block: dc_motor}\nexperiment: {stop: 0.1}\n")
    code, _, err = cli("check", "s.yaml", cwd=tmp_path)
    assert code == 2
    assert f"{tmp_path / 'broken.py'}: line 4" in err
    assert "ZeroDivisionError" in err and "s.yaml: line 2" in err
    (tmp_path / "s.yaml").write_text("name: bad\nlibraries: [missing.py]\ncomponents:\n"
                                     "  p: {block: dc_motor}\nexperiment: {stop: 0.1}\n")
    code, _, err = cli("check", "s.yaml", cwd=tmp_path)
    assert code == 2 and "not found" in err


def test_a_python_block_defined_wrong_and_a_set_derived_parameter_exit_2(tmp_path, cli):
    (tmp_path / "wrong.py").write_text(textwrap.dedent('''
        from models import BlockBuilder, register

        @register("leaky", "first")
        def first():
            b = BlockBuilder("leaky", "first", "a state without der()")
            b.state("x", "m", 0.0, "position")
            return b.build()
    '''))
    code, _, err = cli("blocks", "--library", str(tmp_path / "wrong.py"))
    assert code == 2
    assert f"{tmp_path / 'wrong.py'}: line 8" in err and "no der() for ['x']" in err
    code, _, err = cli("check", str(EXAMPLES / "ball_beam.yaml"),
                       "--set", "components.beam.parameters.k_b=7")
    assert code == 2
    assert "ball_beam.yaml: --set components.beam.parameters.k_b=7: key" in err
    assert "'k_b' is derived" in err


def test_yaml_connectors_join_role_by_role_with_power_conjugate_causality(tmp_path, cli):
    (tmp_path / "wall.yaml").write_text(textwrap.dedent("""
        blocks:
          damper_to_ground:
            parameters: {c_w: {unit: N.s/m, value: 6.0, description: damping to the ground}}
            inputs: {flange.v: {unit: m/s}}
            outputs: {flange.f: {unit: N}}
            connectors: {flange: {kind: translational, v: flange.v, f: flange.f}}
            equations: {flange.f: -c_w*flange.v}
    """))
    scenario = {
        "name": "wall", "libraries": [str(EXAMPLES / "msd_blocks.yaml"), "wall.yaml"],
        "components": {"plant": {"block": "mass_spring_damper", "start": {"position": 0.1}},
                       "wall": {"block": "damper_to_ground"}},
        "connections": [{"connect": ["plant.flange", "wall.flange"]}],
        "experiment": {"stop": 1.0, "step": 0.01, "mode": "fused"},
        "record": ["plant.position"]}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    code, _, err = cli("run", "s.yaml", "-o", "out", cwd=tmp_path)
    assert code == 0, err
    r = results(tmp_path / "out", "wall")
    m, k, c = 2.0, 50.0, 4.0 + 6.0  # the wall's damping adds to the plant's
    a, wd = c / (2 * m), np.sqrt(k / m - (c / (2 * m)) ** 2)
    t = r["time"]
    free = 0.1 * np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))
    assert np.max(np.abs(r["plant.position"] - free)) < 1e-6
    scenario["components"]["wall"] = {"block": "mass_spring_damper"}  # both impose v
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    code, _, err = cli("check", "s.yaml", cwd=tmp_path)
    assert code == 2 and "power-conjugate causality violated" in err and "line" in err


def test_design_derives_the_energy_coefficients_of_a_yaml_plant(tmp_path, cli):
    # m x'' + c x' + k x = F: with |input gain| = 1, beta = m, Gamma = c, alpha = k (4.12)
    data = yaml.safe_load((EXAMPLES / "msd_smc.yaml").read_text())
    data["libraries"] = [str(EXAMPLES / "msd_blocks.yaml")]
    data["design"] = {
        "plant": "plant", "input": "flange.f", "limit": 100.0, "control": "controller.F",
        "surfaces": [{"coordinate": "x", "rate": "v", "normalisation": "input",
                      "slope": "components.controller.parameters.lambda",
                      "gain": "components.controller.parameters.eta",
                      "signal": "plant.position", "reference": 0.1, "travel": 0.1}],
        "specs": {"settling_time": 6.0}}
    (tmp_path / "d.yaml").write_text(yaml.safe_dump(data))
    code, out, err = cli("design", str(tmp_path / "d.yaml"), "--out", str(tmp_path / "d"),
                         "--no-run", "--json", "--set", "components.plant.parameters.m=4")
    assert code == 0, err
    coefficients = json.loads(out)["design"]["surfaces"][0]["coefficients"]
    assert {k: coefficients[k]["value"] for k in ("beta", "Gamma", "alpha")} == \
        pytest.approx({"beta": 4.0, "Gamma": 4.0, "alpha": 50.0})
    assert coefficients["beta"]["formula"] == "m"


def test_ssp_export_of_user_blocks_runs_back(tmp_path, cli):
    code, _, err = cli("export-ssp", str(EXAMPLES / "msd_smc.yaml"), "-o", str(tmp_path / "s.ssp"))
    assert code == 0, err
    code, _, err = cli("import-ssp", str(tmp_path / "s.ssp"), "-o", str(tmp_path / "back.yaml"))
    assert code == 0, err
    code, _, err = cli("run", str(tmp_path / "back.yaml"), "-o", str(tmp_path / "out"))
    assert code == 0, err
    r = results(tmp_path / "out", "msd_smc")
    assert np.max(np.abs(r["plant.position"] - msd_sampled_smc_exact(len(r["time"])))) < 1e-5
