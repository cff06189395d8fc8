"""Units where numbers enter from a CSV file, through the CLI: fit data (``fit --data``), table
stimuli (``file:``) and path tables. A header ``name [unit]`` is converted to the port's unit,
a unit of another dimension (or Hz for a rad/s port: pint's 1 Hz = 1 rad/s) is exit 2 naming
the column, and a header without a unit means the port's unit, said once.

Expectations are independent of smcosim's conversion: the data are generated in rad/s by
solve_ivp (tests/test_calibration.py) and rewritten here by hand (rpm = rad/s * 60 / 2 pi,
ms = 1000 s, mV = 1000 V, mm = 1000 m); the fit must find the true motor, the runs must
equal the run of the same numbers written in the port's unit.
"""
from __future__ import annotations

import json
import pathlib
import subprocess

import numpy as np
import pytest
import yaml

from test_calibration import B_TRUE, J_TRUE, motor_data, motor_scenario, smcosim, within
from test_review_session3 import table_scenario

FIT = ("--param", "components.motor.parameters.J=1e-5:1e-3",
       "--param", "components.motor.parameters.b=1e-3:0.05", "--signals", "motor.flange.w")


def rewrite(data: pathlib.Path, path: pathlib.Path, header: str,
            scale: tuple[float, float]) -> pathlib.Path:
    """``data`` (time [s], w [rad/s]) with its columns multiplied by ``scale``."""
    table = np.loadtxt(data, delimiter=",", skiprows=1) * np.asarray(scale)
    np.savetxt(path, table, delimiter=",", comments="", header=header)
    return path


def fitted(tmp_path: pathlib.Path, data: pathlib.Path, out: str) -> dict:
    done = smcosim("fit", "motor_id.yaml", *FIT, "--data", str(data), "-o", out, "--quiet",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    return json.loads((tmp_path / out / "fit.json").read_text())


def test_fit_data_in_rpm_and_ms_fit_the_motor_as_in_rad_s(tmp_path):
    motor_scenario(tmp_path)
    data = motor_data(tmp_path)
    rpm = rewrite(data, tmp_path / "rpm.csv", "time [ms],motor.flange.w [rpm]",
                  (1000.0, 60.0 / (2 * np.pi)))
    in_rad_s, in_rpm = fitted(tmp_path, data, "rad_s"), fitted(tmp_path, rpm, "rpm")
    for result in (in_rad_s, in_rpm):  # the true motor, within three standard errors
        within(result, "components.motor.parameters.J", J_TRUE)
        within(result, "components.motor.parameters.b", B_TRUE)
    for a, b in zip(in_rad_s["parameters"], in_rpm["parameters"]):
        assert b["best"] == pytest.approx(a["best"], rel=1e-3), (a, b)
    # the residual is in the port's unit: the 2 rad/s noise, not 2 rpm
    assert in_rpm["data"]["signals"]["motor.flange.w"]["rms_residual"] == pytest.approx(
        in_rad_s["data"]["signals"]["motor.flange.w"]["rms_residual"], rel=1e-2)


@pytest.mark.parametrize("header, why", [
    ("time [s],motor.flange.w [m]", "not compatible with 'rad/s'"),
    ("time [s],motor.flange.w [furlong per blorp]", "cannot parse unit"),
    ("time [s],motor.flange.w [Hz]", "2 pi rad/s"),
    ("time [V],motor.flange.w [rad/s]", "not compatible with 's'"),
])
def test_a_column_that_does_not_convert_exits_2_naming_it(tmp_path, header, why):
    motor_scenario(tmp_path)
    data = rewrite(motor_data(tmp_path), tmp_path / "bad.csv", header, (1.0, 1.0))
    done = smcosim("fit", "motor_id.yaml", *FIT, "--data", str(data), "-o", "out",
                   cwd=tmp_path)
    column = header.split(",")[0 if header.startswith("time [V]") else 1]
    assert done.returncode == 2, done.stderr
    assert f"column '{column}'" in done.stderr and why in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "out" / "points").exists()  # refused before any run


def test_a_header_without_units_is_the_ports_unit_said_once(tmp_path):
    motor_scenario(tmp_path)
    data = rewrite(motor_data(tmp_path), tmp_path / "bare.csv", "time,motor.flange.w",
                   (1.0, 1.0))
    done = smcosim("fit", "motor_id.yaml", *FIT, "--data", str(data), "-o", "out",
                   "--max-iterations", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    notes = [line for line in done.stderr.splitlines() if line.startswith("note:")]
    assert len(notes) == 1, done.stderr
    assert "'time' in s" in notes[0] and "'motor.flange.w' in rad/s" in notes[0], notes


def stimulus_run(tmp_path: pathlib.Path, name: str, stimulus: dict) -> np.ndarray:
    """motor.flange.w of the first-order motor driven by ``stimulus`` (a 12 V ramp-step)."""
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({
        "name": name,
        "components": {"motor": {"block": "dc_motor", "level": "first_order"}},
        "stimuli": {"voltage": stimulus},
        "connections": [{"from": "voltage.y", "to": "motor.pin.v"}],
        "experiment": {"stop": 0.1, "step": 1e-3, "mode": "compiled"},
        "record": ["motor.flange.w"]}))
    done = smcosim("run", f"{name}.yaml", "-o", name, "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    return np.loadtxt(tmp_path / name / "results" / name / "results.csv", delimiter=",",
                      skiprows=1)


def test_a_table_stimulus_file_in_mv_drives_like_its_values_in_v(tmp_path):
    times, volts = [0.0, 0.02, 0.05, 0.05, 0.1], [0.0, 6.0, 6.0, 12.0, 12.0]
    (tmp_path / "mv.csv").write_text("time [ms],u [mV]\n" + "".join(
        f"{1000 * t!r},{1000 * v!r}\n" for t, v in zip(times, volts)))
    inline = stimulus_run(tmp_path, "inline", {"type": "table", "times": times,
                                               "values": volts, "unit": "V"})
    to_volts = stimulus_run(tmp_path, "to_volts", {"type": "table", "file": "mv.csv",
                                                   "column": "u", "unit": "V"})
    as_mv = stimulus_run(tmp_path, "as_mv", {"type": "table", "file": "mv.csv",
                                             "column": "u"})  # y in mV, converted on the way
    assert np.abs(inline[:, 1]).max() > 50  # the motor turns
    np.testing.assert_allclose(to_volts, inline, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(as_mv, inline, rtol=1e-12, atol=1e-9)


def test_a_table_stimulus_file_in_metres_for_a_voltage_exits_2(tmp_path):
    (tmp_path / "m.csv").write_text("time [s],u [m]\n0,0\n1,1\n")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({
        "name": "bad", "components": {"motor": {"block": "dc_motor", "level": "first_order"}},
        "stimuli": {"voltage": {"type": "table", "file": "m.csv", "column": "u",
                                "unit": "V"}},
        "connections": [{"from": "voltage.y", "to": "motor.pin.v"}],
        "experiment": {"stop": 0.1, "step": 1e-3}}))
    done = smcosim("run", "bad.yaml", "-o", "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "column 'u [m]'" in done.stderr and "m.csv" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def path_run(tmp_path: pathlib.Path, points: str) -> subprocess.CompletedProcess:
    """``smcosim run`` of a table path through ``points`` (CSV text) seen from the pose
    (1, 1, 0) (tests/test_review_session3.py's scenario a/base.yaml)."""
    table_scenario(tmp_path)
    (tmp_path / "a" / "points.csv").write_text(points)
    return smcosim("run", "a/base.yaml", "-o", "out", "--quiet", cwd=tmp_path)


def test_a_path_table_in_mm_is_the_same_path_in_m(tmp_path):
    # the segment y = 0 from x = 0 to 10 m, written in mm: the pose (1, 1) is 1 m from it
    done = path_run(tmp_path, "x [mm],y [mm]\n0,0\n10000,0\n")
    assert done.returncode == 0, done.stderr
    path = tmp_path / "out" / "results" / "table_base" / "results.csv"
    header = path.read_text().splitlines()[0].split(",")
    error = np.loadtxt(path, delimiter=",", skiprows=1)[:, header.index("path.error [m]")]
    np.testing.assert_allclose(np.abs(error), 1.0, rtol=0, atol=1e-9)


def test_a_path_table_in_seconds_exits_2_naming_the_column(tmp_path):
    done = path_run(tmp_path, "x [m],y [s]\n0,0\n10,0\n")
    assert done.returncode == 2, done.stderr
    assert "column 'y [s]'" in done.stderr and "points.csv" in done.stderr, done.stderr
