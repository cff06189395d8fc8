"""Numbers a scenario restates from its components follow them (issue 25).

Broken before: `--set components.path.parameters.R=5` on tagv_circle.yaml left
tracking_error_mm measured against R = 3 m (2800-3900 mm, exit 0) and the plot drew
"reference circle R = 3 m". Now the metric and the plot take the circle from the path
component, a literal that a case makes stale is warned about (an error with
experiment.strict), and every case lists what it was measured against in metrics.json.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import pathlib

import numpy as np
import pytest
import yaml

from orchestrator.cli import main
from orchestrator.runner import slug
from test_plots import surface_lines

ROOT = pathlib.Path(__file__).resolve().parents[1] / "scenarios"
SHORT = ["--set", "experiment.stop=3", "--set", "experiment.record_step=0.01"]


def run(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["run", *map(str, argv), "--quiet"])
    return code, err.getvalue()


def columns(case: pathlib.Path) -> dict[str, np.ndarray]:
    with open(case / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return {name.split(" [")[0]: np.array([float(r[i]) for r in rows[1:]])
            for i, name in enumerate(rows[0])}


def circle_error_mm(data: dict[str, np.ndarray], xc: float, yc: float, r: float,
                    window: float) -> float:
    """Table 6.1's signed error, computed here: mean of |p - c| - R over the final window."""
    t = data["time"]
    keep = t >= t[-1] - window
    return 1e3 * float(np.mean(np.hypot(data["vehicle.x"][keep] - xc,
                                        data["vehicle.y"][keep] - yc) - r))


def test_the_circle_of_the_tracking_error_and_the_plot_follows_set_radius(tmp_path):
    out = tmp_path / "r5"
    code, err = run(ROOT / "tagv_circle.yaml", "-o", out, *SHORT,
                    "--set", "components.path.parameters.R=5")
    assert code == 0, err
    case = json.loads((out / "metrics.json").read_text())["cases"][0]
    assert case["measured_against"]["metrics.tracking_error_mm.radius"] == 5.0
    assert case["measured_against"]["metrics.tracking_error_mm.center"] == [0.0, 5.0]
    assert case["measured_against"]["plots.tagv_path.circle"] == [0.0, 5.0, 5.0]
    data = columns(out / "results" / "tagv_circle")
    window = min(8.0, 3.0)  # the metric's 8 s window covers the whole 3 s run
    assert case["metrics"]["tracking_error_mm"] == pytest.approx(
        circle_error_mm(data, 0.0, 5.0, 5.0, window), abs=1e-9)
    # against the circle the vehicle follows, not the 3 m one (~2 m away)
    assert abs(case["metrics"]["tracking_error_mm"]) < 150
    # the texts written for 3 m are flagged, as is nothing else
    assert "the description quotes 3 m, the value of path.R = 3 m of the file, " \
           "which --set sets to 5" in err, err
    assert "restates" not in err, err
    # radius, centre, the boundary layer band (phi), the plot's circle
    assert "| tagv_circle | 5 | 0, 5 | 0.1 | 0, 5, 5 |" in (out / "report.md").read_text()


def test_a_matrix_of_radii_measures_each_case_against_its_own_circle(tmp_path):
    scenario = tmp_path / "radii.yaml"
    scenario.write_text(yaml.safe_dump({
        "extends": str(ROOT / "tagv_circle.yaml"), "name": "radii",
        "matrix": {"metric": "tracking_error_mm", "rows": {"SMC": {}},
                   "columns": {"R=2.5": {"components.path.parameters.R": 2.5},
                               "R=4.5": {"components.path.parameters.R": 4.5}}}}))
    out = tmp_path / "out"
    code, err = run(scenario, "-o", out, *SHORT)
    assert code == 0, err
    cases = {c["column"]: c for c in json.loads((out / "metrics.json").read_text())["cases"]}
    for column, r in (("R=2.5", 2.5), ("R=4.5", 4.5)):
        against = cases[column]["measured_against"]
        assert against["plots.tagv_path.circle"] == [0.0, r, r]
        data = columns(out / "results" / slug(f"SMC / {column}"))
        assert cases[column]["metrics"]["tracking_error_mm"] == pytest.approx(
            circle_error_mm(data, 0.0, r, r, 3.0), abs=1e-9)
    # the file's own matrix changes R: its 3 m texts are named with the cases that change it
    assert "the description quotes 3 m, the value of path.R = 3 m of the file, which case " \
           "'SMC / R=2.5' sets to 2.5; case 'SMC / R=4.5' sets to 4.5" in err, err


def test_a_literal_radius_an_override_makes_stale_warns_and_strict_refuses(tmp_path):
    scenario = tmp_path / "literal.yaml"
    data = yaml.safe_load((ROOT / "tagv_circle.yaml").read_text())
    data["metrics"][0] = {"name": "tracking_error_mm", "kind": "tracking_error_mm",
                          "signal": "vehicle.x", "signal_y": "vehicle.y", "radius": 3.0,
                          "center": [0.0, 3.0], "window": 1.0}
    data["description"] = ""
    data["plots"] = []
    scenario.write_text(yaml.safe_dump(data))
    code, err = run(scenario, "-o", tmp_path / "a", *SHORT)
    assert code == 0 and "warning" not in err, err  # the file's own model: nothing stale
    code, err = run(scenario, "-o", tmp_path / "b", *SHORT, "--set", "components.path.parameters.R=3")
    assert code == 0 and "warning" not in err, err  # a --set equal to the file's value
    code, err = run(scenario, "-o", tmp_path / "c", *SHORT, "--set", "components.path.parameters.R=5")
    assert code == 0, err
    assert "metric 'tracking_error_mm' radius 3 restates path.R = 3 m of the file, which --set " \
           "sets to 5; write 'path: <component>'" in err, err
    assert "metric 'tracking_error_mm' center y 3 restates path.R" in err, err
    code, err = run(scenario, "-o", tmp_path / "d", *SHORT, "--set", "components.path.parameters.R=5",
                    "--set", "experiment.strict=true")
    assert code == 2 and "experiment.strict" in err and "radius 3 restates path.R" in err, err
    assert not (tmp_path / "d" / "metrics.json").exists()


def test_named_surface_slopes_draw_one_line_per_case_level_that_has_one(monkeypatch, tmp_path):
    """motor_step's phase plot names controller.lambda: the SMC rows draw their own lambda,
    the P and PD rows (levels without lambda) none; a misspelt name is still refused."""
    lines = surface_lines(monkeypatch)
    code, err = run(ROOT / "motor_step.yaml", "-o", tmp_path / "m", "--set", "experiment.stop=0.05")
    assert code == 0 and "warning" not in err, err
    assert sorted(-v for v in lines.values()) == pytest.approx([15.42, 110.0, 150.0])
    code, err = run(ROOT / "motor_step.yaml", "-o", tmp_path / "n", "--set", "experiment.stop=0.05",
                    "--set", "plots.1.surface_slope=controller.lamda")
    assert code == 2 and "plots.1.surface_slope" in err and "lamda" in err, err


def test_the_boundary_layer_band_follows_phi(tmp_path):
    """inside_boundary_layer measures |s| <= phi with the case's phi (not a retyped 0.1)."""
    out = tmp_path / "phi"
    code, err = run(ROOT / "tagv_circle.yaml", "-o", out, *SHORT,
                    "--set", "components.controller.parameters.phi=0.3")
    assert code == 0, err
    case = json.loads((out / "metrics.json").read_text())["cases"][0]
    assert case["measured_against"]["metrics.inside_boundary_layer.band"] == 0.3
    data = columns(out / "results" / "tagv_circle")
    t, s = data["time"], data["controller.s"]
    keep = t >= t[-1] - 3.0  # the 8 s window covers the 3 s run
    inside = np.abs(s[keep]) <= 0.3
    # share of samples inside, against the metric's time share (linear between samples)
    assert case["metrics"]["inside_boundary_layer"] == pytest.approx(inside.mean(), abs=0.02)
