"""Reliability (issue 8): run-time faults stop a run with exit code 1, a message naming the
component, the time and the signal, and results marked incomplete that hold every step computed
before the fault; bad FMU files are input errors (exit 2) naming the file and the variable.

The misbehaving FMU is tests/data/fault_fmu.c (FMI 2.0 Co-Simulation, y = t), compiled here: it
returns fmi2Error / fmi2Fatal / fmi2Discard from the doStep that starts at ``fault_time``, or
outputs NaN / Inf from then on, or crashes (segmentation fault, abort) - the crashes only in the
separate-process mode (``isolate: true``), which must survive them. The expected rows are
independent of the code under test: y = t exactly, and the other signals equal those of a
fault-free run of the same system, row for row.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest
import yaml

from fmus.compile import c_compiler, fmi_header_dir
from fmus.export import export_fmu
from models import registry
from orchestrator.cli import main
from orchestrator.output.recording import read_binary

DATA = pathlib.Path(__file__).parent / "data"
ROOT = pathlib.Path(__file__).resolve().parents[1]
FAULT_TIME = 0.05
STEP = 0.01
KINDS = {"error": 1, "fatal": 2, "discard": 3, "nan": 4, "inf": 5, "segfault": 6, "abort": 7}

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{version}" modelName="fault" guid="{{8c4e810f-3df3-4a00-8276-176fa3c9f000}}"
  generationTool="smcosim reliability tests" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="fault" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="fault_time" valueReference="2" causality="parameter"
      variability="fixed"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="fault_kind" valueReference="3" causality="parameter"
      variability="fixed"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="1" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def write_fmu(path: pathlib.Path, binary: pathlib.Path | None, version: str = "2.0",
              platform: str = "linux64", description: str | None = None) -> pathlib.Path:
    with zipfile.ZipFile(path, "w") as zf:
        if description is not False:
            zf.writestr("modelDescription.xml",
                        description or MODEL_DESCRIPTION.format(version=version))
        if binary is not None:
            zf.write(binary, f"binaries/{platform}/fault.so")
    return path


@pytest.fixture(scope="module")
def fault_binary(tmp_path_factory) -> pathlib.Path:
    out = tmp_path_factory.mktemp("fault_fmu") / "fault.so"
    subprocess.run([c_compiler(), "-std=c11", "-O1", "-fPIC", "-shared",
                    f"-I{fmi_header_dir()}", str(DATA / "fault_fmu.c"), "-o", str(out), "-lm"],
                   check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def fault_fmu(fault_binary, tmp_path_factory) -> pathlib.Path:
    return write_fmu(tmp_path_factory.mktemp("fmus") / "fault.fmu", fault_binary)


def cli(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue() + err.getvalue()


def scenario(tmp: pathlib.Path, fmu: pathlib.Path, kind: int, *, with_block: bool,
             isolate: bool = False, name: str = "faulty") -> pathlib.Path:
    data = {"name": name,
            "components": {"f": {"fmu": str(fmu), "isolate": isolate,
                                 "parameters": {"fault_time": FAULT_TIME,
                                                "fault_kind": float(kind)}}},
            "experiment": {"stop": 0.1, "step": STEP},
            "record": ["f.y"]}
    if with_block:  # a symbolic block too: the Python reference master steps the system
        data["components"]["motor"] = {"block": "dc_motor", "level": "first_order"}
        data["stimuli"] = {"volts": {"type": "constant", "value": 12.0, "unit": "V"}}
        data["connections"] = [{"from": "volts.y", "to": "motor.pin.v"}]
        data["record"] += ["motor.flange.w", "motor.pin.i"]
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def check_incomplete(folder: pathlib.Path) -> tuple[np.ndarray, dict]:
    """The rows of results.incomplete.* after checking that the files are well formed and
    that no complete-looking file exists; returns (rows with time first, metadata)."""
    assert not (folder / "results.csv").exists() and not (folder / "results.bin").exists()
    assert not list(folder.glob("*.part"))
    csv = np.genfromtxt(folder / "results.incomplete.csv", delimiter=",", skip_header=1,
                        ndmin=2)
    binary = read_binary(folder / "results.incomplete.bin")
    header = json.loads((folder / "results.incomplete.bin.json").read_text())
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["complete"] is False and header["complete"] is False
    assert header["rows"] == meta["rows"] == len(binary.time) == len(csv)
    assert np.array_equal(csv[:, 0], binary.time)
    for j, name in enumerate(header["columns"][1:]):
        assert np.array_equal(csv[:, j + 1], binary[name])
    return csv, meta


def reference_rows(tmp: pathlib.Path, fmu: pathlib.Path, with_block: bool) -> np.ndarray:
    """The complete fault-free run of the same system."""
    path = scenario(tmp, fmu, 0, with_block=with_block, name="healthy")
    code, text = cli(["run", path, "-o", tmp / "healthy", "--quiet"])
    assert code == 0, text
    return np.genfromtxt(tmp / "healthy" / "results" / "healthy" / "results.csv",
                         delimiter=",", skip_header=1, ndmin=2)


CASES = [(kind, block, False) for kind in ("error", "fatal", "discard", "nan", "inf")
         for block in (True, False)]
CASES += [(kind, True, True) for kind in ("error", "nan", "segfault", "abort")]


@pytest.mark.parametrize("kind, with_block, isolate", CASES,
                         ids=[f"{k}-{'master' if b else 'fastloop'}{'-isolated' if i else ''}"
                              for k, b, i in CASES])
def test_fmu_fault_stops_the_run_with_the_steps_before_it(fault_fmu, tmp_path, kind,
                                                          with_block, isolate):
    path = scenario(tmp_path, fault_fmu, KINDS[kind], with_block=with_block, isolate=isolate)
    code, text = cli(["run", path, "-o", tmp_path / "out", "--quiet"])
    assert code == 1, text
    assert "Traceback" not in text and "internal error" not in text, text
    message = next(line for line in text.strip().splitlines()
                   if not line.startswith("warning:"))  # e.g. the unconnected input f.u
    assert "'f'" in message or "f.y" in message, message
    assert f"t = {FAULT_TIME}" in message, message
    if kind in ("nan", "inf"):
        assert "f.y" in message and kind in message.lower(), message
    if kind == "segfault":
        assert "SIGSEGV" in message and "died" in message, message
    if kind == "abort":
        assert "SIGABRT" in message, message
    if kind in ("error", "fatal", "discard") and with_block:
        assert f"fmi2{kind.capitalize()}" in message, message  # the FMU's own log message
    rows, meta = check_incomplete(tmp_path / "out" / "results" / "faulty")
    # doStep faults: the outputs at the fault time were computed; NaN/Inf there were not
    last = FAULT_TIME if kind not in ("nan", "inf") else FAULT_TIME - STEP
    expected_times = np.arange(0.0, last + STEP / 2, STEP)
    assert np.allclose(rows[:, 0], expected_times, rtol=0, atol=1e-12)
    assert np.allclose(rows[:, 1], rows[:, 0], rtol=0, atol=1e-12)  # y = t
    full = reference_rows(tmp_path, fault_fmu, with_block)
    assert np.array_equal(rows, full[:len(rows)])
    report = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert not report["cases"][0]["complete"] if "cases" in report else True


def test_fatal_is_not_followed_by_further_fmi_calls(fault_fmu, tmp_path):
    """After fmi2Fatal the standard allows no call; terminate/free would fail or crash, and
    must not turn the run's failure into an internal error."""
    path = scenario(tmp_path, fault_fmu, KINDS["fatal"], with_block=True)
    code, text = cli(["run", path, "-o", tmp_path / "out", "--quiet"])
    assert code == 1 and "internal error" not in text


def run_scenario_data(tmp: pathlib.Path, data: dict, name: str) -> tuple[int, str, pathlib.Path]:
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, **data}, sort_keys=False))
    code, text = cli(["run", path, "-o", tmp / name, "--quiet"])
    return code, text, tmp / name / "results" / name


def test_diverging_step_is_caught_at_the_first_non_finite_value(tmp_path):
    """Explicit RK4 with a step 9x the armature time constant L_a/R_a diverges (gain about
    200 per step) until the current overflows; the run stops there with its steps kept."""
    data = {"components": {"motor": {"block": "dc_motor", "level": "armature", "step": 0.02}},
            "stimuli": {"volts": {"type": "constant", "value": 12.0, "unit": "V"}},
            "connections": [{"from": "volts.y", "to": "motor.pin.v"}],
            "experiment": {"stop": 20.0, "step": 0.02}, "record": ["motor.pin.i",
                                                                     "motor.flange.w"]}
    code, text, folder = run_scenario_data(tmp_path, data, "diverge")
    assert code == 1, text
    rows, _ = check_incomplete(folder)
    t_fail = float(text.split("t = ")[1].split(" s")[0])
    assert "motor." in text and ("inf" in text or "nan" in text), text
    assert np.all(np.isfinite(rows)) and rows[-1, 0] < t_fail <= rows[-1, 0] + 0.02 + 1e-12
    growth = np.abs(rows[-1, 1] / rows[-2, 1])
    assert growth > 10, "the current grows geometrically before the overflow"
    # the same system stopped before the fault: every kept step, bit for bit
    data["experiment"]["stop"] = round(float(rows[-1, 0]), 10)
    code, text, folder = run_scenario_data(tmp_path, data, "diverge_short")
    assert code == 0, text
    short = np.genfromtxt(folder / "results.csv", delimiter=",", skip_header=1, ndmin=2)
    assert np.array_equal(short, rows)


def test_algebraic_loop_that_does_not_converge(tmp_path):
    """w_R = (V + B/2 yaw)/(r n) fed back as yaw = k w_R: the fixed-point map has the gain
    k B / (2 r n) = 3, so the iteration diverges as soon as V steps away from 0 at 0.05 s."""
    ik = registry.create("inverse_kinematics", "differential")
    p = dict(zip(ik.names("parameters"), ik.parameter_vector()))
    k = float(3.0 * 2 * p["r"] * p["n"] / p["B"])
    data = {"components": {"ik": {"block": "inverse_kinematics", "level": "differential"}},
            "stimuli": {"speed": {"type": "step", "time": FAULT_TIME, "final": 1.0,
                                  "unit": "m/s"}},
            "connections": [{"from": "speed.y", "to": "ik.speed_cmd"},
                            {"from": "ik.w_R_ref", "to": "ik.yaw_rate_cmd", "scale": k}],
            "experiment": {"stop": 0.1, "step": STEP}, "record": ["ik.w_R_ref", "ik.w_L_ref"]}
    code, text, folder = run_scenario_data(tmp_path, data, "loop")
    assert code == 1, text
    assert "algebraic loop" in text and "ik.yaw_rate_cmd" in text and "did not converge" in text
    assert f"t = {FAULT_TIME}" in text, text
    rows, _ = check_incomplete(folder)
    assert np.allclose(rows[:, 0], np.arange(0.0, FAULT_TIME - STEP / 2, STEP), atol=1e-12)
    assert np.all(rows[:, 1:] == 0.0)  # the loop's fixed point while V = 0


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupt_writes_incomplete_well_formed_results(tmp_path, signum):
    data = {"components": {"motor": {"block": "dc_motor", "level": "first_order"}},
            "stimuli": {"volts": {"type": "constant", "value": 12.0, "unit": "V"}},
            "connections": [{"from": "volts.y", "to": "motor.pin.v"}],
            "experiment": {"stop": 10000.0, "step": 0.001, "record_step": 0.001},
            "record": ["motor.flange.w", "motor.pin.i"]}
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump({"name": "long", **data}))
    out = tmp_path / "out"
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(path), "-o",
                             str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        parts = list((out / "results" / "long").glob("results.bin.*.part"))
        if parts and parts[0].stat().st_size > 3 * 8 * 2000:  # flushed rows
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signum)
    try:
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # never leave the run behind
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    assert f"interrupted by {signum.name}" in stderr and "t = " in stderr, stderr
    rows, meta = check_incomplete(out / "results" / "long")
    assert len(rows) >= 2000 and signum.name in meta["error"]
    assert np.allclose(np.diff(rows[:, 0]), 0.001, rtol=0, atol=1e-9)
    # every kept row equals a complete run of the first 0.5 s
    data["experiment"]["stop"] = 0.5
    code, text, folder = run_scenario_data(tmp_path, data, "short")
    assert code == 0, text
    short = np.genfromtxt(folder / "results.csv", delimiter=",", skip_header=1, ndmin=2)
    assert np.array_equal(rows[:len(short)], short)
    report = json.loads((out / "metrics.json").read_text())
    assert "interrupted" in json.dumps(report)


# ----------------------------------------------------------------------------- bad FMU files
@pytest.fixture(scope="module")
def good_fmu(tmp_path_factory) -> pathlib.Path:
    return export_fmu(registry.create("gearbox", "ideal"),
                      tmp_path_factory.mktemp("good") / "gear.fmu")


def fmu_scenario(tmp: pathlib.Path, fmu: pathlib.Path, **component) -> pathlib.Path:
    path = tmp / "uses_fmu.yaml"
    path.write_text(yaml.safe_dump({"name": "uses_fmu",
                                    "components": {"load": {"fmu": str(fmu), **component}},
                                    "experiment": {"stop": 0.1, "step": 0.01}}))
    return path


def rewrite(source: pathlib.Path, target: pathlib.Path, change) -> pathlib.Path:
    """Copy an FMU archive with ``change(name, data) -> (name, data) | None`` per member."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for info in zin.infolist():
            kept = change(info.filename, zin.read(info.filename))
            if kept is not None:
                zout.writestr(kept[0], kept[1])
    return target


def bad_fmus(good: pathlib.Path, tmp: pathlib.Path, binary: pathlib.Path) -> dict:
    def md_edit(old: bytes, new: bytes):
        return lambda n, d: (n, d.replace(old, new) if n == "modelDescription.xml" else d)

    not_zip = tmp / "text.fmu"
    not_zip.write_text("this is not an FMU")
    return {
        "not a zip": (not_zip, "not a zip archive"),
        "no model description": (rewrite(good, tmp / "nomd.fmu", lambda n, d: None if
                                         n == "modelDescription.xml" else (n, d)),
                                 "no modelDescription.xml"),
        "corrupt model description": (rewrite(good, tmp / "corrupt.fmu", lambda n, d: (
            n, d[:len(d) // 2] if n == "modelDescription.xml" else d)),
            "modelDescription.xml cannot be read"),
        "no binary for this platform": (rewrite(good, tmp / "win.fmu", lambda n, d: (
            n.replace("/linux64/", "/win64/"), d)), "no binary for this platform"),
        "an FMI 2.0 description labelled 1.0": (write_fmu(tmp / "fmi1.fmu", binary,
                                                          version="1.0"),
                                                "modelDescription.xml cannot be read"),
        "FMI 4.0": (write_fmu(tmp / "fmi4.fmu", binary, version="4.0"), "fmiVersion"),
        "unsafe member": (rewrite(good, tmp / "evil.fmu", lambda n, d: (
            "../evil.txt" if n == "sources/fmu_core.c" else n, d)), "unsafe member"),
        "broken binary": (write_fmu(tmp / "broken.fmu", DATA / "fault_fmu.c"),
                          "cannot be loaded"),
    }


def test_bad_fmu_files_are_input_errors_naming_the_file(good_fmu, fault_binary, tmp_path):
    cwd = os.getcwd()
    for label, (fmu, words) in bad_fmus(good_fmu, tmp_path, fault_binary).items():
        path = fmu_scenario(tmp_path, fmu)
        for command in ("check", "run"):
            argv = [command, path] + (["-o", tmp_path / "out", "--quiet"]
                                      if command == "run" else [])
            code, text = cli(argv)
            assert code == 2, f"{label} {command}: {text}"  # check loads the binary too
            assert str(fmu) in text and words in text, f"{label}: {text}"
            assert "components.load" in text, text
            assert "Traceback" not in text and "\n\n" not in text.strip(), text
            # FMPy leaves the binary's (removed) folder as working directory when loading fails
            assert os.getcwd() == cwd, f"{label} {command}: the working directory moved"


@pytest.mark.parametrize("component, words", [
    ({"parameters": {"zz_gain": 1.0}}, "zz_gain"),
    ({"start": {"track.zz": 1.0}}, "track.zz"),
    ({"parameters": {"track.v": 1.0}}, "track.v"),   # an output is not settable
])
def test_unknown_fmu_variables_are_input_errors(good_fmu, tmp_path, component, words):
    code, text = cli(["check", fmu_scenario(tmp_path, good_fmu, **component)])
    assert code == 2 and words in text and str(good_fmu) in text, text
    assert "line" in text and "components.load" in text, text


def test_unknown_fmu_port_in_a_connection(good_fmu, tmp_path):
    path = tmp_path / "con.yaml"
    path.write_text(yaml.safe_dump({
        "name": "con", "components": {"load": {"fmu": str(good_fmu)}},
        "stimuli": {"w": {"type": "constant", "value": 1.0, "unit": "rad/s"}},
        "connections": [{"from": "w.y", "to": "load.flange_a.zz"}],
        "experiment": {"stop": 0.1, "step": 0.01}}))
    code, text = cli(["check", path])
    assert code == 2 and "flange_a.zz" in text and "connections.0" in text, text


def test_fmu_archive_size_limits(good_fmu, tmp_path, monkeypatch):
    import fmus.fmu_instance as F
    monkeypatch.setattr(F, "MAX_BYTES", 1000)
    code, text = cli(["check", fmu_scenario(tmp_path, good_fmu)])
    assert code == 2 and "limits" in text, text


def test_extracted_fmus_live_in_private_folders_removed_after_the_run(fault_fmu, tmp_path,
                                                                     monkeypatch):
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    seen = []
    import fmus.fmu_instance as F
    real = F.fmpy.extract

    def spy(path, target, *args, **kwargs):
        seen.append((pathlib.Path(target), os.stat(target).st_mode & 0o777))
        return real(path, target, *args, **kwargs)

    monkeypatch.setattr(F.fmpy, "extract", spy)
    for kind in (0, KINDS["error"]):
        path = scenario(tmp_path, fault_fmu, kind, with_block=True)
        cli(["run", path, "-o", tmp_path / "out", "--quiet"])
    assert len(seen) == 2 and all(mode == 0o700 for _, mode in seen)
    assert not any(folder.exists() for folder, _ in seen)


#: z = sqrt(x - 1/2) with x = exp(-2 t): NaN from t = ln(2)/2 = 0.3466 s on
NAN_BLOCK = {"fading_root": {
    "parameters": {"T": {"unit": "s", "value": 1.0}, "L": {"unit": "m", "value": 1.0}},
    "states": {"x": {"unit": "m", "start": 1.0}}, "outputs": {"z": {"unit": "m"}},
    "equations": {"der(x)": "-2*x/T", "z": "sqrt((x - 0.5*L)*L)"}}}
#: x' = x^2 / (T L), x(0) = 1: x = 1/(1 - t), infinite at t = 1 s
BLOW_UP_BLOCK = {"blow_up": {
    "parameters": {"T": {"unit": "s", "value": 1.0}, "L": {"unit": "m", "value": 1.0}},
    "states": {"x": {"unit": "m", "start": 1.0}}, "outputs": {"z": {"unit": "m"}},
    "equations": {"der(x)": "x*x/(T*L)", "z": "x"}}}


@pytest.fixture(scope="module")
def block_file(tmp_path_factory) -> pathlib.Path:
    """One file of both blocks for the module (a block name is defined once per process)."""
    path = tmp_path_factory.mktemp("blocks") / "blocks.yaml"
    path.write_text(yaml.safe_dump({"blocks": NAN_BLOCK | BLOW_UP_BLOCK}, sort_keys=False))
    return path


def _block_scenario(block_file: pathlib.Path, block: str, stop: float, **experiment) -> dict:
    return {"libraries": [str(block_file)], "components": {"k": {"block": block}},
            "experiment": {"stop": stop, "step": 0.01} | experiment, "record": ["k.z"]}


@pytest.mark.parametrize("mode", ["cosim", "compiled", "fused"])
def test_a_nan_output_stops_every_mode_at_its_first_record(tmp_path, block_file, mode):
    """Fused runs once wrote the NaN rows as a complete run (exit 0)."""
    data = _block_scenario(block_file, "fading_root", 1.0, mode=mode, fused_solver="rk4")
    code, text, folder = run_scenario_data(tmp_path, data, f"nan_{mode}")
    assert code == 1 and "k.z" in text and "nan" in text.lower(), text
    rows, _ = check_incomplete(folder)
    assert np.all(np.isfinite(rows)) and rows[-1, 0] == pytest.approx(0.34)
    assert float(text.split("t = ")[1].split(" s")[0]) == pytest.approx(0.35)
    np.testing.assert_allclose(rows[:, 1], np.sqrt(np.exp(-2 * rows[:, 0]) - 0.5), rtol=1e-7)


def test_a_fused_cvodes_blow_up_stops_in_one_message_with_the_rows_before_it(tmp_path,
                                                                             block_file):
    """CVODES once printed 125 000 lines of its own warnings before the failure."""
    data = _block_scenario(block_file, "blow_up", 2.0, mode="fused")
    path = tmp_path / "blow.yaml"
    path.write_text(yaml.safe_dump({"name": "blow", **data}, sort_keys=False))
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(path), "-o",
                           str(tmp_path / "out"), "--quiet"], capture_output=True, text=True,
                          env=os.environ | {"PYTHONPATH": str(ROOT)}, cwd=tmp_path, timeout=300)
    lines = (done.stdout + done.stderr).strip().splitlines()
    assert done.returncode == 1 and len(lines) <= 2 and "CV_TOO_MUCH_WORK" in lines[0], lines
    rows, _ = check_incomplete(tmp_path / "out" / "results" / "blow")
    assert 0.98 <= rows[-1, 0] < 1.0
    np.testing.assert_allclose(rows[:, 1], 1 / (1 - rows[:, 0]), rtol=1e-5)
