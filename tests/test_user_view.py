"""What a user sees (issue 17): units on metrics and plots, error integrals, reports that follow
the overrides, a self-describing block and stimulus library, unconnected-input warnings,
start keys named like the outputs, progress bars, --version. Through the CLI."""
from __future__ import annotations

import csv
import fcntl
import importlib.metadata
import json
import math
import os
import pathlib
import pty
import struct
import subprocess
import sys
import termios

import numpy as np
import pytest
import yaml

from models import registry
from models.motor import gain_constant, time_constant
from orchestrator.cli import main
from orchestrator.output.plots import figure
from orchestrator.output.result import Result
from orchestrator.scenarios.schema import Plot, Stimulus, load_scenario

ROOT = pathlib.Path(__file__).resolve().parents[1]
VOLTS, STOP = 2.0, 0.1

MOTOR = {
    "name": "ux_motor",
    "components": {"motor": {"block": "dc_motor", "level": "first_order"}},
    "stimuli": {"supply": {"type": "constant", "value": VOLTS, "unit": "V"}},
    "connections": [{"from": "supply.y", "to": "motor.pin.v"}],
    "experiment": {"stop": STOP, "step": 1e-4, "mode": "compiled"},
    "plots": [{"name": "speed", "y": ["motor.flange.w", "motor.pin.i"]}],
}


def motor_constants() -> tuple[float, float]:
    """Steady speed [rad/s] at VOLTS and time constant [s] of the registry's motor (3.41)."""
    p = {v.name: v.start for v in registry.create("dc_motor", "first_order").parameters}
    k_m = gain_constant(p["R_a"], p["b"], p["K_T"], p["K_b"])
    return k_m * VOLTS, time_constant(p["R_a"], p["J"], p["b"], p["K_T"], p["K_b"])


def write(tmp_path, data, name="scenario.yaml") -> pathlib.Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run(tmp_path, data, *sets, out="out"):
    args = ["run", str(write(tmp_path, data)), "-o", str(tmp_path / out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    return main(args), tmp_path / out


def test_error_integrals_match_the_first_order_step_response_and_carry_units(tmp_path):
    w_ss, T = motor_constants()
    data = dict(MOTOR, metrics=[
        {"name": k, "kind": k, "signal": "motor.flange.w", "reference": w_ss}
        for k in ("iae", "ise", "itae", "rms")] + [
        {"name": "iae_late", "kind": "iae", "signal": "motor.flange.w", "reference": w_ss,
         "start": 0.05}])
    code, out = run(tmp_path, data)
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    m = metrics["cases"][0]["metrics"]
    decay = math.exp(-STOP / T)  # e(t) = -w_ss exp(-t/T)
    assert m["iae"] == pytest.approx(w_ss * T * (1 - decay), rel=1e-4)
    assert m["ise"] == pytest.approx(w_ss**2 * T / 2 * (1 - decay**2), rel=1e-4)
    assert m["itae"] == pytest.approx(w_ss * T**2 * (1 - (1 + STOP / T) * decay), rel=1e-4)
    assert m["rms"] == pytest.approx(math.sqrt(m["ise"] / STOP), rel=1e-9)
    assert m["iae_late"] == pytest.approx(w_ss * T * (math.exp(-0.05 / T) - decay), rel=1e-3)
    units = {"iae": "rad", "ise": "(rad/s)^2.s", "itae": "rad.s", "rms": "rad/s"}
    assert {k: metrics["metric_units"][k] for k in units} == units
    with open(out / "metrics.csv", newline="") as handle:
        header = next(csv.reader(handle))
    assert "iae [rad]" in header and "rms [rad/s]" in header
    report = (out / "report.md").read_text()
    assert "| iae [rad] |" in report and "itae [rad.s]" in report
    assert "thesis" not in report.split("## Metrics per case")[0]  # no thesis columns
    assert "N/A" not in report


def test_report_follows_overrides_and_writes_the_effective_scenario(tmp_path, capsys):
    noted = dict(MOTOR, notes=["Stop time 0.1 s covers five time constants.",
                               "The supply is 2 V."])
    code, out = run(tmp_path, noted, "components.motor.level=armature",
                    "experiment.stop=0.05")
    assert code == 0
    stale = "'Stop time 0.1 s covers five time constants.' quotes 0.1, which --set " \
            "experiment.stop changed to 0.05"
    assert stale in capsys.readouterr().err
    report = (out / "report.md").read_text()
    assert stale in report.split("## Warnings")[1] and "quotes 2" not in report
    as_run = report.split("## Scenario as run")[1]
    assert "| motor | dc_motor / armature |" in as_run and "stop 0.05 s" in as_run
    assert "- `components.motor.level=armature`" in as_run
    effective = out / "scenario.effective.yaml"
    scenario, _, _ = load_scenario(effective)  # a valid scenario on its own
    assert scenario.components["motor"].level == "armature"
    assert scenario.experiment.stop == 0.05
    capsys.readouterr()
    assert main(["check", str(effective)]) == 0


def test_a_reused_output_folder_loses_the_cases_of_the_earlier_run(tmp_path, capsys):
    matrix = dict(MOTOR, matrix={"rows": {
        "low": {"stimuli.supply.value": 1.0}, "high": {"stimuli.supply.value": 3.0}}})
    assert run(tmp_path, matrix)[0] == 0
    assert sorted(p.name for p in (tmp_path / "out" / "results").iterdir()) == ["high", "low"]
    code, out = run(tmp_path, MOTOR)
    assert code == 0
    assert [p.name for p in (out / "results").iterdir()] == ["ux_motor"]
    assert "removed 2 case folder(s)" in capsys.readouterr().err
    assert len(json.loads((out / "metrics.json").read_text())["cases"]) == 1


def test_unconnected_input_is_a_warning_or_with_strict_an_error(tmp_path, capsys):
    code, out = run(tmp_path, MOTOR)
    err = capsys.readouterr().err
    assert code == 0
    assert "warning: input motor.flange.tau is not connected and holds 0 N.m" in err
    warnings = (out / "report.md").read_text().split("## Warnings")[1].split("##")[0]
    assert "motor.flange.tau" in warnings
    assert main(["check", str(tmp_path / "scenario.yaml")]) == 0
    assert "warning: input motor.flange.tau is not connected" in capsys.readouterr().err
    # setting the value on purpose silences it
    quiet = dict(MOTOR, components={"motor": {"block": "dc_motor", "level": "first_order",
                                              "start": {"flange.tau": 0.0}}})
    assert run(tmp_path, quiet, out="quiet")[0] == 0
    assert "warning" not in capsys.readouterr().err
    code, _ = run(tmp_path, MOTOR, "experiment.strict=true", out="strict")
    err = capsys.readouterr().err
    assert code == 2
    assert "scenario.yaml" in err and "experiment.strict" in err and "motor.flange.tau" in err


def vehicle(start: dict) -> dict:
    """A kinematic vehicle driven straight at 0.5 m/s on both tracks."""
    return {
        "name": "straight",
        "components": {"vehicle": {"block": "tracked_vehicle", "level": "kinematic",
                                   "start": start | {"slip_R": 0.0, "slip_L": 0.0,
                                                     "terrain.mu_t": 0.9}}},
        "stimuli": {"v": {"type": "constant", "value": 0.5, "unit": "m/s"}},
        "connections": [{"from": "v.y", "to": "vehicle.track_R.v"},
                        {"from": "v.y", "to": "vehicle.track_L.v"}],
        "experiment": {"stop": 2.0, "step": 0.01, "mode": "compiled"},
        "metrics": [{"name": "y_end", "kind": "final_mean", "signal": "vehicle.y",
                     "window": 0.001}],
    }


def test_start_keys_are_the_output_names_and_old_state_names_still_work(tmp_path, capsys):
    code, out = run(tmp_path, vehicle({"y": 0.5, "theta": 0.3}), out="new")
    assert code == 0 and "deprecated" not in capsys.readouterr().err
    y_end = json.loads((out / "metrics.json").read_text())["cases"][0]["metrics"]["y_end"]
    assert y_end == pytest.approx(0.5 + 0.5 * 2.0 * math.sin(0.3), rel=1e-9)
    code, out = run(tmp_path, vehicle({"py": 0.5, "heading": 0.3}), out="old")
    err = capsys.readouterr().err
    assert code == 0
    assert "components.vehicle.start.py: write 'y'" in err and "deprecated" in err
    assert json.loads((out / "metrics.json").read_text())["cases"][0]["metrics"]["y_end"] \
        == y_end


def test_blocks_shows_defaults_ranges_states_with_start_keys_and_connectors(capsys):
    assert main(["blocks", "tracked_vehicle"]) == 0
    text = capsys.readouterr().out
    blk = registry.create("tracked_vehicle", "kinematic")
    for p in blk.parameters:
        assert f"{p.name} [{p.unit}] = {p.start:g}" in text
        if p.description:
            assert p.description in text
    assert "start.y [m] = 0 (state py)" in text and "start.theta [rad]" in text
    assert "track_R (translational)" in text and "(range 0 .. inf)" in text
    assert main(["blocks", "--json", "tracked_vehicle"]) == 0
    entries = json.loads(capsys.readouterr().out)
    keys = {s["name"]: s["start_key"] for s in entries[0]["states"]}
    assert keys == {"px": "x", "py": "y", "heading": "theta"}
    assert {o["name"] for o in entries[0]["outputs"]} >= set(keys.values())


def test_stimuli_lists_every_type_with_its_keys_and_units(capsys):
    assert main(["stimuli", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    types = Stimulus.model_fields["type"].annotation.__args__
    assert set(entries) == set(types)
    for kind, rows in entries.items():
        for row in rows:
            assert row["key"] in Stimulus.model_fields, (kind, row)
    # a scalar key is listed for a type exactly when changing it changes the signal
    from orchestrator.scenarios.stimuli import stimulus_block
    times = np.linspace(0.0, 3.0, 31)
    scalars = ["value", "initial", "final", "time", "slope", "amplitude", "frequency", "phase",
               "offset"]
    for kind in set(types) - {"table"}:
        def signal(**changes):
            blk = stimulus_block("s", Stimulus(**({"type": kind, "time": 1.0, "slope": 0.5}
                                                  | changes)))
            f = blk.functions["output"]
            return np.array([float(f(t, [], [], [], [])) for t in times])
        listed = {r["key"] for r in entries[kind]}
        base = signal()  # 1.7 differs from every default (and from time 1, slope 0.5)
        for key in scalars:
            changed = not np.allclose(signal(**{key: 1.7}), base)
            assert changed == (key in listed), (kind, key)
    sine = {r["key"]: r["unit"] for r in entries["sine"]}
    assert sine["frequency"] == "Hz" and sine["phase"] == "rad"
    assert main(["stimuli"]) == 0
    assert "frequency     [Hz]" in capsys.readouterr().out


def test_version_is_the_installed_package_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == \
        f"smcosim {importlib.metadata.version('smcosim')}"


def test_plot_axes_carry_port_units_and_fit_the_trajectories_not_the_surface():
    t = np.linspace(0, 1, 201)
    e = np.exp(-5 * t)
    res = Result(t, {"m.phi": 1 - e, "m.w": 5 * e}, {"m.phi": "rad", "m.w": "rad/s"})
    spec = Plot(name="phase", kind="phase", x="m.phi", y=["m.w"], reference=1.0,
                surface_slope=500.0)  # the surface line spans -500 .. 0 rad/s on e = 0..1
    fig = figure(spec, {"case": res})
    ax = fig.axes[0]
    assert ax.get_xlabel() == "e = 1 - m.phi [rad]"
    assert ax.get_ylabel() == "de/dt = -m.w [rad/s]"
    low, high = ax.get_ylim()
    assert -5.5 <= low < -5.0 and 0 < high <= 0.5  # the trajectory's -5..0 with a margin
    assert any("1/s" in text.get_text() for text in ax.get_legend().get_texts())
    time_plot = figure(Plot(name="t", y=["m.phi", "m.w"]), {"case": res}).axes[0]
    assert time_plot.get_xlabel() == "time [s]"
    labels = [text.get_text() for text in time_plot.get_legend().get_texts()]
    assert labels == ["case: m.phi [rad]", "case: m.w [rad/s]"]


def pty_run(args: list[str], env: dict) -> str:
    """Run the CLI with stderr on a pseudo-terminal 120 columns wide; its output."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *args], stdout=slave,
                            stderr=slave, env=env, cwd=ROOT)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(master)
    return b"".join(chunks).decode(errors="replace")


def test_progress_names_the_case_with_eta_in_every_mode_and_quiet_hides_it(tmp_path, capsys):
    modes = dict(MOTOR, experiment=dict(MOTOR["experiment"], stop=0.3), matrix={
        "rows": {"run": {}}, "columns": {m: {"experiment.mode": m}
                                         for m in ("compiled", "cosim", "fused")}})
    path = write(tmp_path, modes)
    env = dict(os.environ, SMCOSIM_PROGRESS_DELAY="0", PYTHONPATH=str(ROOT))
    text = pty_run(["run", str(path), "-o", str(tmp_path / "o")], env)
    for k, mode in enumerate(("compiled", "cosim", "fused"), 1):
        assert f"case {k}/3 run / {mode}:" in text, text[-2000:]
    assert "ETA" in text and "/0.9 s simulated" in text  # one bar over the 3 x 0.3 s of the run
    assert "ux_motor: checking:" in text and "/3 cases" in text  # before the first case runs
    assert "ux_motor: plots:" in text and "/3 plots" in text  # one figure per column
    quiet = pty_run(["run", str(path), "-o", str(tmp_path / "q"), "--quiet"], env)
    assert "ETA" not in quiet and "report:" in quiet
    assert main(["run", str(path), "-o", str(tmp_path / "p")]) == 0  # stderr: not a tty
    assert "ETA" not in capsys.readouterr().err
    sweep = pty_run(["sweep", str(write(tmp_path, MOTOR, "plain.yaml")), "--grid",
                     "stimuli.supply.value=1,2,3", "-o", str(tmp_path / "s")], env)
    assert "sweep ux_motor:" in sweep and "/3 points" in sweep, sweep[-2000:]


def test_design_shows_the_progress_of_its_closed_loop_runs(tmp_path):
    """Issue 21: the design's verification runs (minutes for the TAGV) showed nothing."""
    env = dict(os.environ, SMCOSIM_PROGRESS_DELAY="0", PYTHONPATH=str(ROOT))
    text = pty_run(["design", str(ROOT / "scenarios" / "motor_step.yaml"), "--out",
                    str(tmp_path / "d")], env)
    assert "motor_step:" in text and "/1.5 s simulated" in text, text[-2000:]


@pytest.mark.parametrize("text", ["", None])
def test_an_empty_scenario_file_is_named_in_the_message(tmp_path, capsys, text):
    path = "/dev/null" if text is None else str(write_text(tmp_path / "empty.yaml", text))
    assert main(["check", path]) == 2
    err = capsys.readouterr().err
    assert f"error: {path}: key 'name': required key is missing" in err and "?:" not in err


def write_text(path: pathlib.Path, text: str) -> pathlib.Path:
    path.write_text(text)
    return path


def test_a_step_longer_than_the_stop_time_is_named_as_such(tmp_path, capsys):
    data = dict(MOTOR, experiment={"stop": 0.2, "step": 0.5})
    code, _ = run(tmp_path, data)
    err = capsys.readouterr().err
    assert code == 2
    assert "stop time 0.2 s is shorter than the communication step of 'motor' = 0.5 s" in err
    assert "record interval" not in err


def test_an_exported_fmu_has_the_mode_of_a_normal_file(tmp_path):
    previous = os.umask(0o022)
    try:
        assert main(["export", "gearbox", "--level", "ideal", "-o",
                     str(tmp_path / "gear.fmu")]) == 0
    finally:
        os.umask(previous)
    assert (tmp_path / "gear.fmu").stat().st_mode & 0o777 == 0o644


def test_root_locus_marks_open_loop_poles_and_zeros_of_the_gain_loop():
    from models.design.root_locus import GainSweep, plot_root_locus  # noqa: F401
    # G(s) = (s + 2) / (s (s + 1) (s + 3)) in companion form, closed by the gain k
    den = np.polynomial.polynomial.polyfromroots([0.0, -1.0, -3.0])  # ascending powers
    a0 = np.zeros((3, 3))
    a0[0, 1] = a0[1, 2] = 1.0
    a0[2] = -den[:3]
    b, c = np.array([[0.0], [0.0], [1.0]]), np.array([[2.0, 1.0, 0.0]])
    locus = GainSweep(lambda k: a0 - k * b @ c, "k").locus(np.linspace(0.0, 20.0, 41))
    assert np.allclose(np.sort(locus.open_loop_poles.real), [-3.0, -1.0, 0.0], atol=1e-9)
    assert np.allclose(locus.open_loop_zeros, [-2.0], atol=1e-9)
    # and the closed loop follows 1 + k G = 0 at every gain (independent: numpy's roots)
    for k, poles in zip(locus.values[::10], locus.poles[::10]):
        expected = np.roots([1.0, 4.0, 3.0 + k, 2.0 * k])
        assert np.allclose(np.sort_complex(poles), np.sort_complex(expected), atol=1e-8)
    # a parameter that is not a loop gain (A quadratic in k) gets no open-loop markers
    assert GainSweep(lambda k: a0 - k * k * b @ c, "k").locus([0.0, 1.0]).open_loop_zeros \
        is None


def test_linearize_root_locus_names_the_case(tmp_path, capsys):
    loop = dict(MOTOR, components={
        "motor": {"block": "dc_motor", "level": "first_order", "start": {"flange.tau": 0.0}},
        "controller": {"block": "position_controller", "level": "p",
                       "parameters": {"kp": 2.0, "u_max": 1000.0}}},
        stimuli={"reference": {"type": "constant", "value": 0.0, "unit": "rad"}},
        connections=[{"from": "reference.y", "to": "controller.r"},
                     {"from": "motor.flange.phi", "to": "controller.y"},
                     {"from": "motor.flange.w", "to": "controller.y_dot"},
                     {"from": "controller.u", "to": "motor.pin.v"}],
        matrix={"rows": {"slow": {}, "fast": {"components.controller.parameters.kp": 9.0}}})
    out = tmp_path / "lin"
    assert main(["linearize", str(write(tmp_path, loop)), "--case", "fast", "--root-locus",
                 "controller.kp", "--range", "0:50", "--points", "11", "--out", str(out)]) == 0
    assert (out / "root_locus.png").stat().st_size > 0
    locus = json.loads((out / "linearization.json").read_text())["root_locus"]
    assert locus["title"] == "ux_motor, case fast: poles over controller.kp"
    # the P loop K_m kp / (s (T_m s + 1)): open-loop poles 0 and -1/T_m, no zeros
    _, T = motor_constants()
    poles = sorted(p[0] for p in locus["open_loop_poles"])
    assert poles == pytest.approx([-1 / T, 0.0], abs=1e-6 / T)
    assert locus["open_loop_zeros"] == []
