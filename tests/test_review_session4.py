"""Leftovers of session 3, through the CLI: strict JSON in every file smcosim writes (NaN and
Infinity as null, named under 'non_finite'), the scenario file named by the errors of the
points of fit/tune/sweep, one message per bad design limit, --set libraries paths in
fitted.yaml and design_point.yaml. The library tests run the CLI in a process of their own (a
block name is defined once per process); the others in-process."""
from __future__ import annotations

import json
import pathlib
import shutil
import textwrap

import numpy as np
import pytest
import yaml

from models import strict_json
from native_paths import cli
from test_review_design_fit import BLOCKS, sled_loop, smcosim, step_response

#: the first-order motor under a 12 V step; 'settle' asks for a band around 10 000 rad/s
MOTOR = textwrap.dedent("""\
    name: motor_json
    components:
      motor: {block: dc_motor, level: first_order, parameters: {J: 1.0e-4, b: 0.02}}
    stimuli:
      voltage: {type: step, initial: 0.0, final: 12.0, time: 0.0, unit: V}
    connections:
      - {from: voltage.y, to: motor.pin.v}
    experiment: {stop: 0.05, step: 2.0e-4, record_step: 1.0e-3, mode: compiled, master: jacobi}
    record: [motor.flange.w]
    metrics:
      - {name: final_speed, kind: final_mean, signal: motor.flange.w, window: 0.02}
      - {name: settle, kind: settling_time, signal: motor.flange.w, reference: 10000}
    """)
MOTOR_LINE = 3  # the line of 'motor:' (components.motor)


def strict(path: pathlib.Path):
    """The file parsed as RFC 8259 JSON (NaN, Infinity and -Infinity refused)."""
    def refuse(token: str):
        raise AssertionError(f"{path}: {token} is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def motor(folder: pathlib.Path) -> pathlib.Path:
    path = folder / "motor.yaml"
    path.write_text(MOTOR)
    assert MOTOR.splitlines()[MOTOR_LINE - 1].strip().startswith("motor:")
    return path


def test_run_writes_strict_json_and_names_the_nan_metric(tmp_path):
    # the motor never comes near 10 000 rad/s: its settling time has no value (NaN)
    code, text = cli(["run", motor(tmp_path), "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    data = strict(tmp_path / "out" / "metrics.json")
    w = np.loadtxt(next((tmp_path / "out" / "results").iterdir()) / "results.csv",
                   delimiter=",", skiprows=1)[:, 1]
    assert w.max() < 0.98 * 10000  # never inside the 2 % band: no settling time
    assert data["cases"][0]["metrics"]["settle"] is None
    assert data["non_finite"] == {"/cases/0/metrics/settle": "NaN"}
    assert data["cases"][0]["metrics"]["final_speed"] == pytest.approx(w[-20:].mean(),
                                                                       rel=0.05)
    back = strict_json.read_json(tmp_path / "out" / "metrics.json")
    assert np.isnan(back["cases"][0]["metrics"]["settle"]) and "non_finite" not in back
    for meta in (tmp_path / "out" / "results").rglob("*.json"):
        strict(meta)


def test_sweep_points_are_strict_json_name_the_scenario_file_and_resume(tmp_path):
    # J ~ uniform(-1e-4, 1e-4), seed 0: J = 2.7e-5 runs, the two negative draws fail at the
    # build of the motor; their errors named '?' instead of the file
    scenario = motor(tmp_path)
    args = ["sweep", scenario, "--random", "components.motor.parameters.J=uniform(-1e-4,1e-4)",
            "--samples", "3", "--seed", "0", "-o", tmp_path / "sw", "--quiet"]
    code, text = cli(args)
    assert code == 1 and "3 point(s) run, 0 reused, 2 failed" in text, text
    records = [strict(p) for p in (tmp_path / "sw" / "points").glob("*.json")]
    failed = [r for r in records if r["status"] == "failed"]
    done = [r for r in records if r["status"] == "done"]
    assert len(failed) == 2 and len(done) == 1
    for r in failed:
        assert r["error"].startswith(f"{scenario}: line {MOTOR_LINE}: key 'components.motor'"
                                     f": dc_motor/first_order: 'J' = -"), r["error"]
    assert done[0]["cases"][0]["metrics"]["settle"] is None
    assert done[0]["non_finite"] == {"/cases/0/metrics/settle": "NaN"}
    strict(tmp_path / "sw" / "sweep.json")
    code, text = cli(args)  # the resume reads the points back: NaN again, not an empty cell
    assert code == 1 and "0 point(s) run, 3 reused, 2 failed" in text, text
    with open(tmp_path / "sw" / "table.csv") as fh:
        rows = [line.rstrip("\n").split(",") for line in fh]
    settle = rows[0].index("settle [s]")
    assert [row[settle] for row in rows[1:]] == ["nan"] * 3
    # a record whose note names no null is damaged: run again, not read as a number
    path = tmp_path / "sw" / "points" / f"{done[0]['id']}.json"
    path.write_text(path.read_text().replace('"/cases/0/metrics/settle"',
                                             '"/cases/0/metrics/final_speed"'))
    code, text = cli(args)
    assert code == 1 and "1 point(s) run, 2 reused, 2 failed" in text, text
    assert strict(path) == {**done[0], "run": strict(path)["run"],
                            "wall_time_s": strict(path)["wall_time_s"]}


@pytest.mark.parametrize("kind", ["fit", "tune"])
def test_fit_and_tune_json_is_strict_and_names_the_file_of_a_failed_evaluation(tmp_path,
                                                                               kind):
    # a discrete J whose middle choice is invalid (the bounds are checked before the search,
    # the middle only by its evaluation): its cost is infinite, its error names the file
    scenario = motor(tmp_path)
    goal = ["--target", "final_speed@motor_json=40"] if kind == "fit" else \
        ["--objective", "final_speed"]
    args = [kind, scenario, "--param", "components.motor.parameters.J=0.0001|-0.0001|0.0002",
            "--method", "global", "--popsize", "2", "--max-iterations", "2", *goal,
            "-o", tmp_path / "out", "--quiet"]
    code, text = cli(args)
    assert code == 0, text
    summary = strict(tmp_path / "out" / f"{kind}.json")
    bad = [i for i, h in enumerate(summary["history"])
           if h["values"]["components.motor.parameters.J"] < 0]
    assert bad and all(summary["history"][i]["cost"] is None for i in bad)
    assert {f"/history/{i}/cost": "Infinity" for i in bad}.items() \
        <= summary["non_finite"].items()
    errors = [r["error"] for r in map(strict, (tmp_path / "out" / "points").glob("*.json"))
              if r["error"]]
    assert errors and all(e.startswith(f"{scenario}: line {MOTOR_LINE}: key "
                                       f"'components.motor'") for e in errors), errors
    code, again = cli(args)  # resumed: every evaluation read back, none run again
    assert code == 0 and ", 0 new run(s)," in again, again
    assert strict_json.read_json(tmp_path / "out" / f"{kind}.json")["history"][bad[0]][
        "cost"] == float("inf")


def sled_design_case(folder: pathlib.Path) -> pathlib.Path:
    """The sled loop of test_review_design_fit in folder/a without its 'libraries' key: the
    library blocks.yaml lies beside it and comes in with --set."""
    (folder / "a").mkdir()
    scenario = sled_loop(folder / "a")
    data = yaml.safe_load(scenario.read_text())
    del data["libraries"]
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    return scenario


@pytest.mark.parametrize("override,key,says", [
    ("design.limit=F_maxx", "design.limit", "'F_maxx' is not a parameter of sled/linear"),
    ("design.surfaces.0.limit=F_maxx", "design.surfaces.0.limit",
     "'F_maxx' is not a parameter of sled/linear"),
    ("design.limit=true", "design.limit", "a number > 0 (|u| <= limit) or the name of a "
                                          "plant parameter, got True"),
    ("design.limit=-3", "design.limit", "the actuator limit -3 must be > 0"),
])
def test_a_bad_design_limit_gives_one_message_naming_its_key_once(tmp_path, override, key,
                                                                   says):
    scenario = sled_design_case(tmp_path)
    done = smcosim("design", str(scenario), "--no-run", "--out", str(tmp_path / "d"),
                   "--set", "libraries=[blocks.yaml]", "--set", override, cwd=tmp_path)
    code, text = done.returncode, done.stdout + done.stderr
    assert code == 2, text
    lines = [line for line in text.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and text.count("key '") == 1, text
    assert f"key '{key}': " in text and says in text, text
    assert text.count("limit:") == 0 and "Value error" not in text, text


@pytest.fixture(scope="module")
def sled_design(tmp_path_factory):
    """design of the sled with the spring (it never settles: a NaN settling time) and
    --set libraries=[blocks.yaml]; --json printout and the output folder out/."""
    folder = tmp_path_factory.mktemp("s4design")
    scenario = sled_design_case(folder)
    done = smcosim("design", str(scenario), "--out", str(folder / "out"), "--json",
                   "--set", "libraries=[blocks.yaml]",
                   "--set", "components.plant.parameters.k_s=50.0",
                   "--set", "design.iterations=1", cwd=folder)
    assert done.returncode == 0, done.stderr
    return folder, done.stdout


def test_design_report_json_is_strict_and_names_the_nan_settling_time(sled_design):
    folder, text = sled_design
    report = strict(folder / "out" / "design_report.json")
    assert report["design"]["specs"]["settling_time"]["measured"] is None
    assert report["non_finite"] == {"/design/runs/0/settling_time": "NaN",
                                    "/design/specs/settling_time/measured": "NaN"}
    printed = json.loads(text, parse_constant=lambda token: pytest.fail(f"{token} in --json"))
    assert printed["non_finite"] == report["non_finite"]
    back = strict_json.read_json(folder / "out" / "design_report.json")
    assert np.isnan(back["design"]["specs"]["settling_time"]["measured"])


def test_design_point_yaml_keeps_a_set_library_of_the_scenarios_folder(sled_design):
    folder, _ = sled_design
    point = yaml.safe_load((folder / "out" / "design_point.yaml").read_text())
    assert point["libraries"] == ["../a/blocks.yaml"]
    done = smcosim("check", str(folder / "out" / "design_point.yaml"), cwd=folder)
    assert done.returncode == 0 and "valid" in done.stdout, done.stderr


def test_fitted_yaml_keeps_a_set_library_when_the_folders_move(tmp_path):
    # fit k_s of the sled (m = 1, c = 20) to a final position of 0.25 m under 10 N, with the
    # library given by --set; then move both folders: out/fitted.yaml must still find
    # a/blocks.yaml (it was written as an absolute path)
    work = tmp_path / "before"
    (work / "a").mkdir(parents=True)
    (work / "a" / "blocks.yaml").write_text(yaml.safe_dump(BLOCKS))
    (work / "a" / "sled.yaml").write_text(yaml.safe_dump({
        "name": "sled_lib", "components": {"plant": {"block": "sled",
                                                     "parameters": {"m": 1.0, "c": 20.0}}},
        "stimuli": {"force": {"type": "step", "initial": 0.0, "final": 10.0, "time": 0.1,
                              "unit": "N"}},
        "connections": [{"from": "force.y", "to": "plant.f"}],
        "experiment": {"stop": 3.0, "step": 0.001, "mode": "compiled", "master": "jacobi"},
        "record": ["plant.pos"],
        "metrics": [{"name": "final_pos", "kind": "final_mean", "signal": "plant.pos"}]},
        sort_keys=False))
    done = smcosim("fit", str(work / "a" / "sled.yaml"), "--set", "libraries=[blocks.yaml]",
                   "--param", "components.plant.parameters.k_s=10:100",
                   "--target", "final_pos@sled_lib=0.25", "-o", str(work / "out"), "--quiet",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    (k_s,) = [p["best"] for p in strict(work / "out" / "fit.json")["parameters"]]
    moved = tmp_path / "after"
    shutil.move(work, moved)
    done = smcosim("run", str(moved / "out" / "fitted.yaml"), "-o", str(moved / "run"),
                   "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    final = strict(moved / "run" / "metrics.json")["cases"][0]["metrics"]["final_pos"]
    # the mean over the last 10 % of x(t) of x'' + 20 x' + k_s x = 10 N (solve_ivp)
    expected = np.mean(step_response(1.0, 20.0, k_s, np.linspace(0.0, 3.0, 3001))[2700:])
    assert final == pytest.approx(expected, abs=1e-4)
    assert final == pytest.approx(0.25, abs=1e-6)  # the target met


def test_a_base_scenarios_library_resolves_against_its_own_folder(tmp_path):
    # rebase_paths now rebases a base's libraries to the extending file's folder: a/sled.yaml
    # names blocks.yaml beside it, b/child.yaml extends it and c/child.yaml extends b/child.yaml
    (tmp_path / "a").mkdir()
    sled_loop(tmp_path / "a")
    for name, base in (("b", "../a/sled.yaml"), ("c", "../b/child.yaml")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "child.yaml").write_text(f"extends: {base}\nname: child_{name}\n")
    done = smcosim("check", str(tmp_path / "c" / "child.yaml"), cwd=tmp_path)
    assert done.returncode == 0 and "valid: 1 case(s), 3 components" in done.stdout, \
        done.stderr


def test_design_point_yaml_writes_a_list_item_override_as_the_whole_list(tmp_path):
    # --set libraries.0=other.yaml (a copy of blocks.yaml beside the scenario) was written as
    # the map {'0': other.yaml}: design_point.yaml was no valid scenario
    (tmp_path / "a").mkdir()
    scenario = sled_loop(tmp_path / "a")
    shutil.copy(tmp_path / "a" / "blocks.yaml", tmp_path / "a" / "other.yaml")
    done = smcosim("design", str(scenario), "--no-run", "--out", str(tmp_path / "out"),
                   "--set", "libraries.0=other.yaml", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    point = yaml.safe_load((tmp_path / "out" / "design_point.yaml").read_text())
    assert point["libraries"] == ["../a/other.yaml"]
    done = smcosim("check", str(tmp_path / "out" / "design_point.yaml"), cwd=tmp_path)
    assert done.returncode == 0 and "valid" in done.stdout, done.stderr
