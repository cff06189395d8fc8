"""FMU import of FMUs our exporter did not write, through `smcosim run/check` and the System API.

The FMUs are the hand-written C models of tests/data/fmi_models/ (tests/fmi_test_models.py
compiles each as FMI 2.0 and FMI 3.0, Co-Simulation and Model Exchange in one binary). Their
harness is strict: any call out of the order the FMI standard allows (e.g. a discrete input
or a tunable parameter set in continuous-time mode) returns Error, which would fail the run -
so every run here that completes shows that smcosim keeps the call order. Results are checked
against analytic solutions, SciPy and `fmpy.simulate_fmu` on the same FMU and grid.
"""
from __future__ import annotations

import importlib
import contextlib
import csv
import io
import json
import math
import pathlib
import zipfile

import numpy as np
import pytest
import yaml
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

import fmi_test_models as T
from models.errors import InputError
from orchestrator.cli import main
from orchestrator.system import System


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """(model name, FMI version[, 'me' | 'cs' for FMI 1.0]) -> the compiled FMU."""
    return T.builder(tmp_path_factory.mktemp("fmi_models"))


def cli(argv: list) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue() + err.getvalue()


def write_scenario(tmp: pathlib.Path, data: dict, name: str = "s") -> pathlib.Path:
    data = {"name": name, **data}
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run_scenario(tmp: pathlib.Path, data: dict, name: str = "s") -> tuple[int, str, dict]:
    """Run through the CLI; (exit code, messages, recorded columns of the case)."""
    path = write_scenario(tmp, data, name)
    code, text = cli(["run", path, "-o", tmp / "out", "--quiet"])
    found = [f for f in (tmp / "out" / "results").glob("*/results*.csv")
             if not f.name.startswith("results.strings")]  # numbers only
    table_file = found[0] if found else None
    columns = {}
    if table_file is not None:
        lines = [l for l in table_file.read_text().splitlines() if not l.startswith("#")]
        names = [h.split(" [")[0] for h in lines[0].split(",")]
        table = np.array([[float(x) for x in l.split(",")] for l in lines[1:]]).reshape(
            len(lines) - 1, len(names))
        columns = {n: table[:, i] for i, n in enumerate(names)} | {"_file": table_file}
    return code, text, columns


# ----------------------------------------------------------------------------- events, solvers
@pytest.mark.parametrize("version,interface,solver,options,tolerance", [
    (1, "cs", None, {}, 1e-8), (1, "me", None, {}, 1e-5),
    (2, "cs", None, {}, 1e-8), (3, "cs", None, {}, 1e-8),
    (2, "me", None, {}, 1e-5), (3, "me", "cvodes", {"rtol": 1e-9, "atol": 1e-12}, 1e-7),
    (3, "me", "rk45", {}, 1e-7), (2, "me", "rk4", {"substeps": 5}, 1e-7),
    (3, "me", "bdf", {"rtol": 1e-9, "atol": 1e-12}, 1e-5),
])
def test_bouncing_ball_state_events_are_located(fmus, version, interface, solver, options,
                                                 tolerance):
    # events handled only at the 10 ms communication points would be off by ~ g * 10 ms
    s = System("ball")
    extra = {"solver": solver} if solver else {}
    s.add_fmu("b", str(fmus("bouncing_ball", version, interface)), interface=interface,
              step=0.01, **extra, **options)
    r = s.run(2.0, progress=False)
    assert np.max(np.abs(r["b.height"] - T.bouncing_ball(r.time))) < tolerance
    assert r["b.bounces"][-1] == 4  # bounces at 0.45, 1.09, 1.54, 1.85 s
    assert r.complete


@pytest.mark.parametrize("solver", ["cvodes", "rk45"])
def test_the_ball_comes_to_rest_on_the_floor_and_stays_there(fmus, solver):
    # bounces accumulate at 2.56 s (Zeno); the model stops bouncing below v_min = 0.1 m/s:
    # every bounce must be found, or the ball falls through the floor
    s = System("rest")
    s.add_fmu("b", str(fmus("bouncing_ball", 3)), interface="me", step=0.01, solver=solver)
    r = s.run(4.0, progress=False)
    assert np.min(r["b.height"]) > -1e-6 and np.all(r["b.height"][r.time > 2.7] == 0)
    v_1 = 9.81 * math.sqrt(2 / 9.81)  # the impact speed; bounce k rebounds at 0.7^k v_1
    assert r["b.bounces"][-1] == math.ceil(math.log(0.1 / v_1) / math.log(0.7))


@pytest.mark.parametrize("version,interface", [(2, "me"), (3, "me"), (2, "cs"), (3, "cs")])
def test_results_match_fmpy_on_the_same_fmu_and_grid(fmus, version, interface, tmp_path):
    path = fmus("van_der_pol", version)
    me = {"rtol": 1e-10, "atol": 1e-12} if interface == "me" else {}
    code, text, cols = run_scenario(tmp_path, {
        "components": {"vdp": {"fmu": str(path), "interface": interface, **me}},
        "experiment": {"stop": 5.0, "step": 0.01}, "record": ["vdp.y0", "vdp.y1"]})
    assert code == 0, text
    ref = simulate_fmu(str(path), fmi_type="ModelExchange" if interface == "me" else
                       "CoSimulation", stop_time=5.0, output_interval=0.01,
                       relative_tolerance=1e-10, output=["y0", "y1"])
    times = np.unique(ref["time"])
    last = [np.flatnonzero(ref["time"] == t)[-1] for t in times]
    assert np.allclose(cols["time"], times)
    same = 1e-7 if interface == "me" else 1e-12  # CS: the FMU's own integrator both times
    assert np.max(np.abs(cols["vdp.y0"] - ref["y0"][last])) < same
    sol = solve_ivp(lambda t, x: [x[1], (1 - x[0] ** 2) * x[1] - x[0]], (0, 5), [2.0, 0.0],
                    method="DOP853", rtol=1e-12, atol=1e-12, t_eval=cols["time"])
    assert np.max(np.abs(cols["vdp.y1"] - sol.y[1])) < 1e-7


@pytest.mark.parametrize("solver", [None, "bdf"])
def test_stiff_robertson_runs_with_the_default_and_the_stiff_solver(fmus, solver, tmp_path):
    comp = {"fmu": str(fmus("robertson", 3)), "interface": "me"} | (
        {"solver": solver, "rtol": 1e-8, "atol": 1e-12} if solver else {})
    code, text, cols = run_scenario(tmp_path, {
        "components": {"rob": comp}, "experiment": {"stop": 40.0, "step": 0.4},
        "record": ["rob.o1", "rob.o2", "rob.o3"]})
    assert code == 0, text

    def rober(t, y):
        return [-0.04 * y[0] + 1e4 * y[1] * y[2],
                0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2, 3e7 * y[1] ** 2]

    ref = solve_ivp(rober, (0, 40), [1, 0, 0], method="Radau", rtol=1e-10, atol=1e-14,
                    t_eval=cols["time"])
    total = cols["rob.o1"] + cols["rob.o2"] + cols["rob.o3"]
    assert np.max(np.abs(total - 1)) < 1e-6  # mass is conserved
    assert np.max(np.abs(cols["rob.o1"] - ref.y[0])) < 1e-4
    assert abs(cols["rob.o1"][-1] - 0.7158) < 1e-3  # y1(40) of the standard problem


# ----------------------------------------------------------------------------- own stop
@pytest.mark.parametrize("version,interface,isolate", [
    (1, "me", False), (2, "cs", False), (2, "me", False), (3, "cs", False), (3, "me", False),
    (3, "me", True)])
def test_an_fmus_own_stop_is_a_normal_end(fmus, version, interface, isolate, tmp_path):
    # the stair counts at its time events t = 0.5, 1.0, 1.5 s and ends its simulation at 1.5 s;
    # its output y follows the counter only in a second event iteration
    code, text, cols = run_scenario(tmp_path, {
        "components": {"stair": {"fmu": str(fmus("stair", version, interface)),
                                 "interface": interface, "isolate": isolate}},
        "experiment": {"stop": 10.0, "step": 0.1}, "record": ["stair.counter", "stair.y"]})
    assert code == 0, text
    assert cols["_file"].name == "results.csv"  # complete, not results.incomplete.csv
    meta = json.loads((cols["_file"].parent / "metadata.json").read_text())
    fast = meta["stepping"] == "fastloop (C)"
    # FMI 2.0 fmi2Discard + fmi2Terminated, FMI 3.0 terminateSimulation: both in C (ME: the
    # native ME adapter reports the FMU's own stop as fmi2Terminated)
    assert fast == (version in (2, 3) and not isolate)
    assert np.allclose(cols["time"], np.arange(16) * 0.1, rtol=0, atol=1e-12)  # 0 ... 1.5 s
    expected = np.floor(cols["time"] / 0.5 + 1e-9)
    assert np.array_equal(cols["stair.counter"], expected)
    assert np.array_equal(cols["stair.y"], expected)  # set in the event's second iteration
    report = (tmp_path / "out" / "report.md").read_text()
    assert "stopped by component stair at t = 1.5 s" in report
    assert meta["stopped_by"]["component"] == "stair" and meta["complete"]
    assert "INCOMPLETE" not in report and "did not complete" not in report


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("master", ["gauss_seidel", "jacobi"])
def test_an_fmus_own_stop_gives_the_same_rows_in_the_c_loop_and_the_python_master(
        fmus, master, version, tmp_path):
    # the stair stops at 1.5 s between two other FMUs (one before it in the stepping order,
    # one after, fed by it); fast=True (the C loop) and fast=False (the reference master) give
    # identical rows, the last one at the stop time (FMI 2.0: fmi2Discard + fmi2Terminated,
    # FMI 3.0: terminateSimulation from fmi3DoStep with its lastSuccessfulTime)
    system = System("own_stop")
    system.add_fmu("a", str(fmus("van_der_pol", version)), interface="cs", step=0.1)
    system.add_fmu("stair", str(fmus("stair", version)), interface="cs", step=0.1)
    system.add_fmu("d", str(fmus("dahlquist", version)), interface="cs", step=0.05)
    system.connect("stair.y", "d.u")
    record = ["a.y0", "stair.counter", "stair.y", "d.u", "d.y"]
    runs = {fast: system.run(3.0, step=0.05, algorithm=master, record=record, fast=fast,
                             output_dir=str(tmp_path / str(fast))) for fast in (True, False)}
    assert runs[True].metadata["stepping"] == "fastloop (C)"
    assert runs[False].metadata["stepping"] == "python reference"
    for result in runs.values():
        assert result.metadata["complete"]
        assert result.metadata["stopped_by"] == {"component": "stair", "time": 1.5}
    t = runs[True].time
    assert np.array_equal(t, runs[False].time) and t[-1] == pytest.approx(1.5)
    for name in record:
        assert np.array_equal(runs[True][name], runs[False][name]), name
    assert runs[True]["stair.y"][-1] == 3.0 and runs[True]["d.u"][-1] == 3.0


# ----------------------------------------------------------------------------- types, arrays
FLOATS = {"Float64_in": 1.25, "Float32_in": 0.5, "discrete_in": 3.5}
INTEGERS = {"Int8_in": (-3.4, -3), "UInt8_in": (200, 200), "Int16_in": (-2.5, -3),
            "UInt16_in": (2.5, 3), "Int32_in": (-70000.0, -70000), "UInt32_in": (4e9, 4e9),
            "Int64_in": (-2.0 ** 40, -2.0 ** 40), "UInt64_in": (2.0 ** 50, 2.0 ** 50),
            "Boolean_in": (0.2, 1), "Enumeration_in": (2.0, 2)}


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_every_fmi_type_is_a_port(fmus, version, interface, tmp_path):
    # floats into integer inputs are rounded (halves away from zero), into Booleans != 0
    path = fmus("feedthrough", version, interface)
    ports = {p.name for p in System("x").add_fmu("f", str(path)).inputs}
    wanted = {k: (v, v) for k, v in FLOATS.items()} | INTEGERS
    wanted = {k: v for k, v in wanted.items() if k in ports}
    assert len(wanted) == (13 if version == 3 else 5)  # all but String (no numeric value)
    code, text, cols = run_scenario(tmp_path, {
        "components": {"f": {"fmu": str(path), "interface": interface, "step": 0.1}},
        "stimuli": {f"s{i}": {"type": "constant", "value": given}
                    for i, (given, _) in enumerate(wanted.values())},
        "connections": [{"from": f"s{i}.y", "to": f"f.{k}"} for i, k in enumerate(wanted)],
        "experiment": {"stop": 0.3, "step": 0.1},
        "record": [f"f.{k.replace('_in', '_out')}" for k in wanted]})
    assert code == 0, text
    for k, (_, expected) in wanted.items():
        assert np.all(cols[f"f.{k.replace('_in', '_out')}"] == expected), k


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_discrete_and_tunable_inputs_change_during_the_run(fmus, interface, tmp_path):
    # the strict FMU refuses a discrete input or tunable parameter set in continuous-time
    # mode: for ME they go through event mode; the Dahlquist rate k is driven by a step
    code, text, cols = run_scenario(tmp_path, {
        "components": {
            "f": {"fmu": str(fmus("feedthrough", 2)), "interface": interface, "step": 0.1},
            "d": {"fmu": str(fmus("dahlquist", 3)), "interface": interface, "step": 0.01}
            | ({"rtol": 1e-10, "atol": 1e-12} if interface == "me" else {})},
        "stimuli": {"n": {"type": "step", "time": 0.5, "initial": 1.0, "final": 4.6},
                    "k": {"type": "step", "time": 0.5, "initial": 1.0, "final": 2.0,
                          "unit": "1/s"}},
        "connections": [{"from": "n.y", "to": "f.Int32_in"}, {"from": "n.y", "to": "f.discrete_in"},
                        {"from": "k.y", "to": "d.k"}],
        "experiment": {"stop": 1.0, "step": 0.01, "master": "jacobi"},  # k(t) held over steps
        "record": ["f.Int32_out", "f.discrete_out", "d.y", "d.x"]})
    assert code == 0, text
    t = cols["time"]
    assert np.array_equal(cols["f.Int32_out"], np.where(t >= 0.5 - 1e-9, 5, 1))  # 4.6 -> 5
    assert np.array_equal(cols["f.discrete_out"], np.where(t >= 0.5 - 1e-9, 4.6, 1.0))
    x = np.where(t <= 0.5, np.exp(-t), np.exp(-0.5) * np.exp(-2 * (t - 0.5)))
    assert np.max(np.abs(cols["d.y"] - x)) < 1e-8
    assert np.array_equal(cols["d.x"], cols["d.y"])  # a state recorded like an output


@pytest.mark.parametrize("version,interface", [(2, "cs"), (3, "me")])
def test_a_string_variable_is_recorded_into_results_strings_csv(fmus, version, interface,
                                                                 tmp_path):
    # String_out copies String_in, whose start value in the model description is "hello"
    start = next(v.start for v in T.feedthrough(version).variables if v.name == "String_in")
    code, text, cols = run_scenario(tmp_path, {
        "components": {"f": {"fmu": str(fmus("feedthrough", version)), "interface": interface,
                             "step": 0.1}},
        "stimuli": {"s": {"type": "ramp", "slope": 1.0}},
        "connections": [{"from": "s.y", "to": "f.Float64_in"}],
        "experiment": {"stop": 0.5, "step": 0.1},
        "record": ["f.Float64_out", "f.String_out", "f.String_in"]})
    assert code == 0, text
    assert "f.String_out" not in cols  # numbers only in results.csv
    strings = cols["_file"].with_name("results.strings.csv")
    rows = list(csv.reader(io.StringIO(strings.read_text())))
    assert rows[0] == ["time [s]", "f.String_out", "f.String_in"]
    assert np.array_equal([float(r[0]) for r in rows[1:]], cols["time"])  # the same instants
    assert all(r[1:] == [start, start] for r in rows[1:]) and len(rows) == 7
    assert np.allclose(cols["f.Float64_out"], cols["time"])


def test_recorded_strings_of_a_failed_run_are_kept_marked_incomplete(fmus, tmp_path):
    # the ramp drives UInt8_in out of [0, 255] at t = 0.3 s: the run fails after 3 rows
    code, text, cols = run_scenario(tmp_path, {
        "components": {"f": {"fmu": str(fmus("feedthrough", 3)), "step": 0.1}},
        "stimuli": {"r": {"type": "ramp", "slope": 1000.0}},
        "connections": [{"from": "r.y", "to": "f.UInt8_in"}],
        "experiment": {"stop": 1.0, "step": 0.1}, "record": ["f.UInt8_out", "f.String_out"]})
    assert code == 1 and cols["_file"].name == "results.incomplete.csv", text
    folder = cols["_file"].parent
    assert not (folder / "results.strings.csv").exists()
    rows = list(csv.reader(io.StringIO((folder / "results.strings.incomplete.csv").read_text())))
    assert [float(r[0]) for r in rows[1:]] == list(cols["time"]) and len(rows) == 4


def test_a_string_variable_is_refused_as_a_connection_saying_so(fmus, tmp_path):
    path = write_scenario(tmp_path, {
        "components": {"f": {"fmu": str(fmus("feedthrough", 3))},
                       "g": {"fmu": str(fmus("feedthrough", 2))}},
        "connections": [{"from": "f.String_out", "to": "g.Float64_in"}],
        "experiment": {"stop": 0.5, "step": 0.1}, "record": ["f.String_out"]})
    code, text = cli(["check", path])
    assert code == 2 and "String variable" in text and "connections" in text, text
    assert "cannot be connected" in text, text
    system = System("x")
    system.add_fmu("f", str(fmus("feedthrough", 3)))
    with pytest.raises(InputError, match="String variable .* cannot be connected"):
        system.connect("f.String_out", "f.Float64_in")  # the Python API says the same


def test_value_out_of_an_integer_types_range_stops_the_run_naming_the_port(fmus, tmp_path):
    code, text, _ = run_scenario(tmp_path, {
        "components": {"f": {"fmu": str(fmus("feedthrough", 3)), "step": 0.1}},
        "stimuli": {"big": {"type": "constant", "value": 300}},
        "connections": [{"from": "big.y", "to": "f.UInt8_in"}],
        "experiment": {"stop": 0.5, "step": 0.1}})
    assert code == 1 and "UInt8_in" in text and "[0, 255]" in text, text


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_fmi3_arrays_are_vector_ports(fmus, interface, tmp_path):
    code, text, cols = run_scenario(tmp_path, {
        "components": {"a": {"fmu": str(fmus("arrays", 3)), "interface": interface,
                             "parameters": {"p[2]": 5.0}}},
        "stimuli": {"u": {"type": "ramp", "slope": 1.0}},
        "connections": [{"from": "u.y", "to": "a.u[2]"}],
        "experiment": {"stop": 1.0, "step": 0.01},
        "record": ["a.y[1]", "a.y[2]", "a.y[3]"]})
    assert code == 0, text
    t = cols["time"]  # y[i] = p[i] + u[(i - 1) mod 2 + 1], p = (1, 5, 3) with the override
    assert np.allclose(cols["a.y[1]"], 1.0) and np.allclose(cols["a.y[3]"], 3.0)
    assert np.allclose(cols["a.y[2]"], 5.0 + t)


# ----------------------------------------------------------------------------- check, keys
def _rewrite(source: pathlib.Path, target: pathlib.Path, change) -> pathlib.Path:
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            new = change(item.filename, data)
            if new is not None:
                zout.writestr(item.filename if isinstance(new, bytes) else new[0],
                              new if isinstance(new, bytes) else new[1])
    return target


def test_check_refuses_keys_that_do_not_apply_at_their_line(fmus, tmp_path):
    path = write_scenario(tmp_path, {
        "components": {"d": {"fmu": str(fmus("dahlquist", 2)), "solver": "rk4"}},
        "experiment": {"stop": 1.0, "step": 0.01}})
    code, text = cli(["check", path])
    assert code == 2 and "components.d.solver" in text and "line 5" in text, text
    assert "Co-Simulation" in text and "interface: me" in text, text
    path = write_scenario(tmp_path, {
        "components": {"d": {"fmu": str(fmus("dahlquist", 2)), "interface": "me",
                             "solver": "rk4", "rtol": 1e-9}},
        "experiment": {"stop": 1.0, "step": 0.01}}, "fixed")
    code, text = cli(["check", path])
    assert code == 2 and "components.d.rtol" in text and "substeps" in text, text
    for block, words in (({"solver": "bdf"}, "Model Exchange FMUs"),
                         ({"rtol": 1e-9}, "apply to solver: cvodes")):
        path = write_scenario(tmp_path, {
            "components": {"m": {"block": "dc_motor", **block}},
            "experiment": {"stop": 1.0, "step": 0.01}}, "blk")
        code, text = cli(["check", path])
        assert code == 2 and words in text and "components.m" in text, text


def test_check_opens_each_fmu(fmus, tmp_path):
    good = fmus("dahlquist", 3)
    empty = _rewrite(good, tmp_path / "empty.fmu", lambda n, d: None if n.startswith(
        "binaries/") else d)
    with zipfile.ZipFile(empty, "a") as zf:
        zf.writestr("binaries/x86_64-linux/", b"")
    clock = _rewrite(good, tmp_path / "clock.fmu", lambda n, d: d.replace(
        b"<ModelVariables>", b'<ModelVariables><Clock name="tick" valueReference="99" '
                             b'causality="input" variability="discrete" '
                             b'intervalVariability="constant" intervalDecimal="0.1"/>')
        if n == "modelDescription.xml" else d)
    token = _rewrite(good, tmp_path / "token.fmu", lambda n, d: d.replace(
        b'instantiationToken="{', b'instantiationToken="{0') if n == "modelDescription.xml"
        else d)
    for fmu, words in ((empty, "empty binaries/x86_64-linux/ folder"),
                       (clock, "clocks are not supported"),
                       (token, "instantiation failed")):  # the binary refuses the token
        path = write_scenario(tmp_path, {"components": {"d": {"fmu": str(fmu)}},
                                         "experiment": {"stop": 1.0, "step": 0.01}})
        code, text = cli(["check", path])
        assert code == 2 and words in text and "components.d" in text, text


def test_validate_false_runs_an_fmu_the_strict_check_refuses_with_a_warning(fmus, tmp_path):
    bad = _rewrite(fmus("dahlquist", 2), tmp_path / "bad.fmu", lambda n, d: d.replace(
        b'<Real start="1.0" unit="1/s"/>', b'<Real start="1.0" unit="furlong/s"/>')
        if n == "modelDescription.xml" else d)
    data = {"components": {"d": {"fmu": str(bad)}}, "experiment": {"stop": 0.1, "step": 0.01}}
    code, text = cli(["check", write_scenario(tmp_path, data)])
    assert code == 2 and "validate: false" in text, text
    data["components"]["d"]["validate"] = False
    code, text, cols = run_scenario(tmp_path, data)
    assert code == 0 and "warning" in text and "validation failed" in text, text


def test_the_fmus_default_experiment_step_is_used_when_the_scenario_gives_none(fmus, tmp_path):
    code, text, _ = run_scenario(tmp_path, {
        "components": {"bb": {"fmu": str(fmus("robertson", 2))},  # DefaultExperiment 0.4 s
                       "d": {"fmu": str(fmus("dahlquist", 2))}},  # 0.01 s
        "experiment": {"stop": 0.8, "step": 0.2}, "record": ["d.y"]})
    assert code == 0, text
    meta = json.loads(next((tmp_path / "out" / "results").glob("*/metadata.json")).read_text())
    steps = {n: c["step"] for n, c in meta["timing"]["components"].items()}
    assert steps == {"bb": 0.4, "d": 0.01}


# ----------------------------------------------------------------------------- our own exports
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_our_fmi3_exports_round_trip_through_our_import(kind, tmp_path):
    fmu = tmp_path / f"motor3{kind}.fmu"
    code, text = cli(["export", "dc_motor", "--fmi", "3", "--kind", kind, "-o", fmu])
    assert code == 0, text
    code, text, cols = run_scenario(tmp_path, {
        "components": {"fmu": {"fmu": str(fmu), "step": 0.001},
                       "ref": {"block": "dc_motor", "step": 0.001, "solver": "cvodes"}},
        "stimuli": {"v": {"type": "step", "time": 0.1, "final": 12.0, "unit": "V"}},
        "connections": [{"from": "v.y", "to": "fmu.pin.v"}, {"from": "v.y", "to": "ref.pin.v"}],
        "experiment": {"stop": 0.5, "step": 0.001}, "record": ["fmu.flange.w", "ref.flange.w"]})
    assert code == 0, text
    assert np.max(np.abs(cols["fmu.flange.w"])) > 1.0
    assert np.max(np.abs(cols["fmu.flange.w"] - cols["ref.flange.w"])) < 1e-4 * np.max(
        np.abs(cols["ref.flange.w"]))


# ----------------------------------------------------------------------------- the strict FMU
def test_the_strict_test_fmu_refuses_a_discrete_input_in_continuous_time_mode(fmus, tmp_path):
    """Control: the harness really returns Error on an out-of-order call (so the runs above
    that complete did not make one)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Model
    path = fmus("feedthrough", 2)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(path), tmp_path / "x"),
                    modelIdentifier="feedthrough")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    fmu.setReal([vr["Float64_in"]], [1.0])  # continuous: allowed
    with pytest.raises(FMICallException):
        fmu.setInteger([vr["Int32_in"]], [1])
    with pytest.raises(FMICallException):
        fmu.setReal([vr["discrete_in"]], [1.0])
    fmu.freeInstance()


# ----------------------------------------------------------------------------- pythonfmu3
def test_a_pythonfmu3_fmi3_fmu_runs_like_in_fmpy(tmp_path):
    builder = importlib.import_module("pythonfmu3.builder")
    script = tmp_path / "Counter.py"
    script.write_text(T.pythonfmu3_counter("Counter"))
    fmu = builder.FmuBuilder.build_FMU(script, dest=tmp_path)
    s = System("counter")
    s.add_fmu("c", str(fmu), step=0.1, parameters={"gain": 2.0}, start={"u": 1.0})
    r = s.run(1.0, progress=False, record=["c.x", "c.n", "c.positive"])
    ref = simulate_fmu(str(fmu), stop_time=1.0, output_interval=0.1,
                       start_values={"gain": 2.0, "u": 1.0}, output=["x", "n", "positive"])
    assert r["c.positive"][0] == 0 and r["c.positive"][-1] == 1  # x crosses 0 at 0.5 s
    assert np.allclose(r["c.x"], ref["x"]) and np.array_equal(r["c.n"], ref["n"])
    assert np.array_equal(r["c.positive"], ref["positive"].astype(float))


# ----------------------------------------------------------------------------- OSP's SSP
OSP_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription name="osp_demo" version="1.0"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
  <ssd:System name="demo">
    <ssd:Elements>
      <ssd:Component name="decay" source="resources/dahlquist.fmu">
        <ssd:Connectors>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:Annotations>
          <ssc:Annotation type="com.opensimulationplatform">
            <osp:StepSizeHint value="HINT"/>
          </ssc:Annotation>
        </ssd:Annotations>
      </ssd:Component>
      <ssd:Component name="echo" source="resources/feedthrough.fmu">
        <ssd:Connectors>
          <ssd:Connector name="Float64_in" kind="input"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="decay" startConnector="y" endElement="echo"
          endConnector="Float64_in"><ssc:LinearTransformation factor="2" offset="0"/>
      </ssd:Connection>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.6">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="BASE"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


@pytest.mark.parametrize("base, hint, step", [
    ("0.01", "0.03", "0.03"), ("0.1", "0.29", "0.2"), ("0.1", "0.3", "0.3"),
    ("0.01", "0.039", "0.03"), ("0.01", "0.005", "0.01")])
def test_import_ssp_of_an_osp_style_archive_runs_with_its_step_sizes(fmus, tmp_path, base,
                                                                      hint, step):
    """libcosim's calculate_decimation_factor: max(1, the integer quotient hint / base) base
    steps (0.29 s over 0.1 s: 2, not round(2.9) = 3), written without float noise (0.3, not
    3 * 0.1 = 0.30000000000000004)."""
    ssp = tmp_path / "osp.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", OSP_SSD.replace("HINT", hint).replace("BASE", base))
        zf.write(fmus("dahlquist", 2), "resources/dahlquist.fmu")
        zf.write(fmus("feedthrough", 2), "resources/feedthrough.fmu")
    code, text = cli(["import-ssp", ssp, "-o", tmp_path / "osp.yaml"])
    assert code == 0, text
    data = yaml.safe_load((tmp_path / "osp.yaml").read_text())
    assert data["experiment"]["step"] == float(base)  # the FixedStepAlgorithm's base step
    assert data["components"]["decay"]["step"] == float(step)  # whole base steps of its hint
    assert f"step: {step}\n" in (tmp_path / "osp.yaml").read_text()
    code, text = cli(["run", tmp_path / "osp.yaml", "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    csv = next((tmp_path / "out" / "results").glob("*/results.csv"))
    lines = [l for l in csv.read_text().splitlines() if not l.startswith("#")]
    names = [h.split(" [")[0] for h in lines[0].split(",")]
    table = np.array([[float(x) for x in l.split(",")] for l in lines[1:]])
    cols = {n: table[:, i] for i, n in enumerate(names)}
    h = float(step)
    held = np.exp(-np.floor(cols["time"] / h + 1e-9) * h)  # decay's output, held
    assert np.allclose(cols["decay.y"], held, atol=1e-9)
    assert np.allclose(cols["echo.Float64_out"], 2 * held, atol=1e-9)  # the SSP's factor 2


@pytest.mark.parametrize("base", ["0", "-0.1", "nan"])
def test_import_ssp_refuses_a_base_step_that_is_not_positive(fmus, tmp_path, base):
    ssp = tmp_path / "osp.ssp"
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.writestr("SystemStructure.ssd", OSP_SSD.replace("HINT", "0.03").replace("BASE", base))
        zf.write(fmus("dahlquist", 2), "resources/dahlquist.fmu")
        zf.write(fmus("feedthrough", 2), "resources/feedthrough.fmu")
    code, text = cli(["import-ssp", ssp, "-o", tmp_path / "osp.yaml"])
    assert code == 2 and "osp.ssp: osp:FixedStepAlgorithm: baseStepSize must be a positive " \
        f"number of seconds, got '{base}'" in text, text
    assert not (tmp_path / "osp.yaml").exists()
