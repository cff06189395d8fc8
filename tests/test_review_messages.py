"""The smaller items of issue 25, through the CLI: closed paths that repeat their
first point, ... Each test runs ``smcosim`` in-process (tests/native_paths.py ``cli``) unless
it needs a process of its own (signals, installed packages)."""
from __future__ import annotations

import math
import pathlib
import textwrap

import numpy as np
import pytest

from native_paths import cli


def path_scenario(folder: pathlib.Path, options: str, pose: tuple[float, float, float]) -> pathlib.Path:
    """A scenario of one sampled reference path (level and options in ``options``) seen from
    a constant pose (x, y, theta); its recorded error and look-ahead target."""
    x, y, theta = pose
    path = folder / "path.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: closed_path
        experiment: {{stop: 0.02, step: 0.01}}
        components:
          path: {{block: reference_path, {options}}}
        stimuli:
          px: {{type: constant, value: {x}, unit: m}}
          py: {{type: constant, value: {y}, unit: m}}
          th: {{type: constant, value: {theta}, unit: rad}}
        connections:
          - {{from: px.y, to: path.pose.x}}
          - {{from: py.y, to: path.pose.y}}
          - {{from: th.y, to: path.pose.theta}}
        record: [path.error, path.target.x, path.target.y]
        """))
    return path


def recorded(out: pathlib.Path) -> dict[str, np.ndarray]:
    """The columns of the one case's results.csv by signal name (units dropped)."""
    csv = next((out / "results").iterdir()) / "results.csv"
    header = [h.split(" [")[0] for h in csv.read_text().splitlines()[0].split(",")]
    table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return dict(zip(header, table.T))


def test_a_closed_waypoint_path_may_repeat_its_first_point(tmp_path):
    # the 4 m square, closed, written with its closing point: at (0, 0.5) heading -y on the
    # closing edge (0, 4) -> (0, 0), the error is 0 and the target 1 m (the default
    # look-ahead) further along, round the corner onto the first edge: (0.5, 0)
    square = "[[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]"
    scenario = path_scenario(tmp_path, f"level: waypoints, options: {{points: {square}, "
                                       f"closed: true}}", (0.0, 0.5, -math.pi / 2))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    signals = recorded(tmp_path / "out")
    assert np.allclose(signals["path.error"], 0.0, atol=1e-12)
    assert np.allclose(signals["path.target.x"], 0.5, atol=1e-12)
    assert np.allclose(signals["path.target.y"], 0.0, atol=1e-12)


@pytest.mark.parametrize("level", ["spline", "waypoints"])
def test_a_closed_path_of_two_points_is_refused_naming_the_component(tmp_path, level):
    scenario = path_scenario(tmp_path, f"level: {level}, options: {{points: [[0, 0], [10, 0]],"
                                       f" closed: true}}", (1.0, 1.0, 0.0))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 2, text
    assert "line 4: key 'components.path'" in text and "at least three distinct points" in text
    assert "Traceback" not in text


def test_an_open_two_point_spline_is_the_line_through_them(tmp_path):
    # (3, 1) lies 1 m left of the line (0, 0) -> (10, 0): error -1 m, target 1 m ahead
    scenario = path_scenario(tmp_path, "level: spline, options: {points: [[0, 0], [10, 0]]}",
                             (3.0, 1.0, 0.0))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    signals = recorded(tmp_path / "out")
    assert np.allclose(signals["path.error"], -1.0, atol=1e-9)
    assert np.allclose(signals["path.target.x"], 4.0, atol=1e-9)
