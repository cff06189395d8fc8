"""Issue 16 - nothing lost, nothing silent, through the ``smcosim`` command line.

* concurrent runs on one output folder: one holds the lock, the other stops with exit code 2;
  every file that claims to be complete is complete and consistent (CSV rows = binary rows =
  metadata rows);
* Ctrl-C / SIGTERM in every mode ends the command within 2 s with exit code 1, results so
  far in ``results.incomplete.*`` with metadata, a report saying INCOMPLETE; a sweep keeps its
  finished points and resumes;
* bounded work (grid size, recorded values) checked before any work;
* user mistakes: a table of inputs with the exit code and the message each must give;
* a fixed RK4 step beyond the stability limit of the linearised plant is a report warning,
  checked against the motor's own time constant (3.41);
* temporary folders of isolated FMU workers are removed when the worker segfaults or is
  SIGKILLed;
* a property-based test: random valid small scenarios interrupted at random instants keep
  the invariants (complete files complete, incomplete ones marked, nothing outside ``-o``).

The misbehaving FMU is tests/data/fault_fmu.c (hand-written C, FMI 2.0 CS, y = t), built and
packed by the helpers of tests/test_reliability_faults.py.
"""
from __future__ import annotations

import contextlib
import importlib
import io
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from models.motor import TABLE_4_1
from orchestrator import sweep as S
from orchestrator.cli import main
from orchestrator.interrupts import STOP
from orchestrator.output.outputs import LOCK_NAME, OutputLock
from orchestrator.output.recording import read_binary
from test_reliability_faults import MODEL_DESCRIPTION, fault_binary, write_fmu  # noqa: F401

ROOT = pathlib.Path(__file__).resolve().parents[1]

MOTOR = {
    "name": "m",
    "components": {
        "motor": {"block": "dc_motor", "level": "first_order"},
        "controller": {"block": "position_controller", "level": "smc",
                       "parameters": {"lambda": 110.0, "eta": 218.9, "u_max": 24.0}}},
    "stimuli": {"reference": {"type": "step", "final": 1.0, "unit": "rad"}},
    "connections": [{"from": "reference.y", "to": "controller.r"},
                    {"from": "motor.flange.phi", "to": "controller.y"},
                    {"from": "motor.flange.w", "to": "controller.y_dot"},
                    {"from": "controller.u", "to": "motor.pin.v"}],
    "experiment": {"stop": 1.0, "step": 0.0001, "record_step": 0.001, "master": "jacobi"},
    "record": ["motor.flange.phi", "motor.flange.w"],
    "metrics": [{"name": "final", "kind": "final_value", "signal": "motor.flange.phi"}],
}


def write_scenario(folder: pathlib.Path, name: str = "m", **experiment) -> pathlib.Path:
    data = json.loads(json.dumps(MOTOR)) | {"name": name}
    data["experiment"] |= experiment
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cli(*argv) -> tuple[int, str]:
    """In-process CLI call: (exit code, stdout + stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue() + err.getvalue()


def start(argv: list, cwd: pathlib.Path, tmpdir: pathlib.Path | None = None) -> subprocess.Popen:
    """The CLI in a process of its own (for signals and concurrency)."""
    env = os.environ | {"PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *map(str, argv)],
                            cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(proc: subprocess.Popen, timeout: float = 300) -> tuple[int, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:  # never leave a run behind
            proc.kill()
            proc.communicate()
    return proc.returncode, (out or "") + (err or "")  # None: not piped


def wait_for(condition, proc: subprocess.Popen, timeout: float = 180) -> None:
    """Poll until ``condition()`` while the process runs; fail if it ended first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the command ended before the signal: {finish(proc)}")
        if condition():
            return
        time.sleep(0.05)
    proc.kill()  # never leave the command running behind a failed test
    pytest.fail(f"the command never reached the state to interrupt: {finish(proc)}")


def interrupt(proc: subprocess.Popen, signum: signal.Signals) -> tuple[int, str]:
    """Send ``signum``; (exit code, output). How fast a run stops is measured by
    ``make bench`` ("what a user waits for"), not here."""
    proc.send_signal(signum)
    try:
        proc.wait(timeout=60)  # a hang guard
    except subprocess.TimeoutExpired:
        pass
    return finish(proc)


#: compile caches kept on purpose in the temporary folder (fmus/log_proxy.py, native.py)
CACHES = {f"smcosim-{os.getuid()}", "smcosim-native"}


def ours(tmp: pathlib.Path) -> list[pathlib.Path]:
    """Temporary files and folders of smcosim in ``tmp`` (those of gcc or Python and the
    compile caches aside)."""
    return [p for p in tmp.iterdir() if p.name.startswith("smcosim") and p.name not in CACHES]


def parts(folder: pathlib.Path) -> list[pathlib.Path]:
    return list(folder.rglob("*.part")) if folder.exists() else []


def check_case(folder: pathlib.Path) -> tuple[bool, np.ndarray]:
    """Check the invariants of one case folder; (complete, rows with time first)."""
    complete = (folder / "results.csv").exists()
    stem = "results" if complete else "results.incomplete"
    assert not (complete and (folder / "results.incomplete.csv").exists())
    lines = (folder / f"{stem}.csv").read_text().splitlines()[1:]
    csv = np.array([[float(v) for v in line.split(",")] for line in lines]).reshape(
        len(lines), -1 if lines else 1 + len(MOTOR["record"]))
    binary = read_binary(folder / f"{stem}.bin")
    header = json.loads((folder / f"{stem}.bin.json").read_text())
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["complete"] is complete and header["complete"] is complete
    assert header["rows"] == meta["rows"] == len(binary.time) == len(csv)
    assert np.array_equal(csv[:, 0], binary.time)
    assert np.all(np.diff(binary.time) > 0), "time must increase"
    for j, name in enumerate(header["columns"][1:]):
        assert np.array_equal(csv[:, j + 1], binary[name])
    return complete, csv


# ----------------------------------------------------------------------------- concurrency
@pytest.mark.parametrize("mode", ["cosim", "compiled"])
def test_a_second_run_on_a_folder_in_use_exits_2_and_the_folder_never_mixes_runs(tmp_path,
                                                                                 mode):
    first = write_scenario(tmp_path, "m", mode=mode, stop=1e4)
    second = write_scenario(tmp_path, "m_other", mode=mode, stop=0.05)
    out = tmp_path / "out"
    proc = start(["run", first, "-o", out, "--quiet"], tmp_path)
    wait_for(_results_part_written(out / "results" / "m"), proc)
    code, text = finish(start(["run", second, "-o", out, "--quiet"], tmp_path))
    assert code == 2 and "in use by another smcosim run" in text, text
    assert "Traceback" not in text and proc.poll() is None  # the first run goes on
    assert not (out / "results" / "m_other").exists()
    code, text = interrupt(proc, signal.SIGTERM)
    assert code == 1, text
    complete, rows = check_case(out / "results" / "m")
    assert not complete and len(rows) > 0
    code, text = finish(start(["run", second, "-o", out, "--quiet"], tmp_path))
    assert code == 0, text  # the folder is free again; the earlier run's cases are gone
    assert [p.name for p in (out / "results").iterdir()] == ["m_other"]
    complete, rows = check_case(out / "results" / "m_other")
    assert complete and len(rows) == 51 and rows[-1, 0] == pytest.approx(0.05)
    assert not parts(out)


def test_a_second_sweep_on_a_folder_in_use_exits_2(tmp_path):
    path = write_scenario(tmp_path, stop=300.0)
    out = tmp_path / "sweep"
    grid = "components.controller.parameters.lambda=" + ",".join(map(str, range(100, 112)))
    argv = ["sweep", path, "--grid", grid, "-o", out, "--quiet"]
    proc = start(argv, tmp_path)
    wait_for(lambda: any((out / "points").glob("*.json")), proc)
    code, text = finish(start(argv, tmp_path))
    assert code == 2 and "in use by another smcosim run" in text, text
    assert proc.poll() is None  # the first sweep goes on
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1, text
    table = (out / "table.incomplete.csv").read_text().splitlines()
    records = [json.loads(p.read_text()) for p in (out / "points").glob("*.json")]
    assert len(table) - 1 == len(records) >= 1 and all(r["status"] == "done"
                                                        for r in records)
    assert not parts(out)


# ----------------------------------------------------------------------------- interrupts
def _results_part_written(case: pathlib.Path):
    return lambda: any(p.stat().st_size > 0 for p in case.glob("results.bin.*.part"))


@pytest.mark.parametrize("mode, signum", [("compiled", signal.SIGINT),
                                          ("fused", signal.SIGTERM),
                                          ("cosim", signal.SIGINT)])
def test_interrupt_in_every_mode_keeps_incomplete_results(tmp_path, mode, signum):
    path = write_scenario(tmp_path, mode=mode, stop=1e4, fused_solver="rk4")
    out = tmp_path / "out"
    proc = start(["run", path, "-o", out, "--quiet"], tmp_path)
    case = out / "results" / "m"
    wait_for(_results_part_written(case), proc)  # every mode streams its rows to files
    code, text = interrupt(proc, signum)
    assert code == 1, text
    assert f"interrupted by {signum.name}" in text and "Traceback" not in text
    complete, rows = check_case(case)
    assert not complete and len(rows) > 0 and not parts(out)
    meta = json.loads((case / "metadata.json").read_text())
    assert signum.name in (meta.get("error") or meta["failure"])
    assert "INCOMPLETE" in (out / "report.md").read_text()


def _stop_inside_casadi(original, out: pathlib.Path, stop: str | None):
    """A stand-in for ``original`` CasADi code that, once the run holds ``out``, the signal
    ``stop`` reached: it re-raises the handler's KeyboardInterrupt as a SystemError or, with
    the stop request set, raises an unrelated RuntimeError (CasADi's "user interruption")."""
    def raising(*args, **kwargs):
        if not (out / LOCK_NAME).exists():  # validation before the run: untouched
            return original(*args, **kwargs)
        if stop is None:
            raise SystemError("returned a result with an exception set") \
                from KeyboardInterrupt("SIGTERM")
        STOP.signal = stop
        raise RuntimeError("Error in Function::call: user interruption")
    return raising


@pytest.mark.parametrize("mode, target, stop",
                         [("fused", "orchestrator.stepping.fusion.FusedSystem.simulate", None),
                          ("fused", "orchestrator.system.System.fuse", "SIGTERM"),
                          ("compiled", "orchestrator.stepping.compiled.CompiledSystem._runner",
                           "SIGINT")])
def test_an_interrupt_casadi_raises_as_another_exception_still_writes_the_case_and_report(
        tmp_path, monkeypatch, mode, target, stop):
    """CI defect: SIGTERM while the fused system was being built surfaced as a CasADi
    exception; the run said 'interrupted' but wrote neither the case's files nor the report."""
    module, owner, name = target.rsplit(".", 2)
    cls = getattr(importlib.import_module(module), owner)
    monkeypatch.setattr(cls, name, _stop_inside_casadi(getattr(cls, name), tmp_path / "out",
                                                       stop))
    code, text = cli("run", write_scenario(tmp_path, mode=mode), "-o", tmp_path / "out")
    assert code == 1 and f"interrupted by {stop or 'SIGTERM'}" in text, text
    assert "Traceback" not in text and "internal error" not in text and STOP.signal is None
    case = tmp_path / "out" / "results" / "m"
    complete, rows = check_case(case)
    assert not complete and len(rows) == 0 and not parts(tmp_path / "out")
    assert "INCOMPLETE" in (tmp_path / "out" / "report.md").read_text()


def test_a_fused_cvodes_failure_keeps_the_rows_before_it(tmp_path):
    """The SMC's switching stalls CVODES (CV_TOO_MUCH_WORK) after its first record
    intervals: those rows are kept, marked incomplete, and agree with fused RK4."""
    out = {}
    for solver in ("cvodes", "rk4"):
        path = write_scenario(tmp_path, f"m_{solver}", mode="fused", fused_solver=solver,
                              stop=0.05)
        code, text = cli("run", path, "-o", tmp_path / solver, "--quiet")
        out[solver] = (code, text, check_case(tmp_path / solver / "results" / f"m_{solver}"))
    code, text, (complete, rows) = out["cvodes"]
    assert code == 1 and "CV_TOO_MUCH_WORK" in text and "Traceback" not in text, text
    assert not complete and 2 <= len(rows) < 51
    meta = json.loads((tmp_path / "cvodes" / "results" / "m_cvodes" / "metadata.json")
                      .read_text())
    assert f"failed after t = {rows[-1, 0]} s" in meta["failure"]
    code, _, (complete, reference) = out["rk4"]
    assert code == 0 and complete and len(reference) == 51
    np.testing.assert_allclose(rows, reference[:len(rows)], rtol=1e-3, atol=1e-6)


def test_an_interrupted_run_ends_without_the_interpreters_finalisation(tmp_path):
    """Under load, a signal that cut an import of an extension module short made the
    interpreter's finalisation abort (SIGABRT) or re-raise SIGINT after the run had said
    'interrupted' and exited 1. Stand-in for such a finalisation: an atexit hook that aborts
    (it does abort a command that ends normally)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import atexit, os, signal\n"
        "atexit.register(lambda: os.kill(os.getpid(), signal.SIGABRT))\n")
    env = os.environ | {"PYTHONPATH": f"{ROOT}{os.pathsep}{site}", "PYTHONUNBUFFERED": "1"}

    def command(*argv: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *argv], cwd=tmp_path,
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    code, _ = finish(command("stimuli"))
    assert code == -signal.SIGABRT  # the stand-in works: a normal end is finalised
    proc = command("run", str(write_scenario(tmp_path, mode="compiled", stop=1e4)), "-o",
                   str(tmp_path / "out"), "--quiet")
    wait_for(_results_part_written(tmp_path / "out" / "results" / "m"), proc)
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1 and "interrupted by SIGINT" in text, (code, text)
    complete, rows = check_case(tmp_path / "out" / "results" / "m")
    assert not complete and len(rows) > 0


@pytest.mark.parametrize("workers, signum", [(1, signal.SIGINT), (2, signal.SIGTERM)])
def test_interrupted_sweep_keeps_finished_points_and_resumes(tmp_path, workers, signum):
    path = write_scenario(tmp_path, stop=30.0)  # points long enough to be interrupted (0.4 s)
    out = tmp_path / "sweep"
    grid = "components.controller.parameters.lambda=" + ",".join(map(str, range(100, 112)))
    argv = ["sweep", path, "--grid", grid, "-o", out, "--quiet", "--workers", workers]
    (tmp_path / "tmp").mkdir()
    proc = start(argv, tmp_path, tmp_path / "tmp")
    wait_for(lambda: len(list((out / "points").glob("*.json"))) >= 2, proc)
    code, text = interrupt(proc, signum)
    assert code == 1, text
    assert f"sweep interrupted by {signum.name}" in text and "resume" in text
    finished = {p.stem for p in (out / "points").glob("*.json")}
    assert 2 <= len(finished) < 12 and not (out / "table.csv").exists()
    partial = (out / "table.incomplete.csv").read_text().splitlines()[1:]
    assert {row.split(",")[1] for row in partial} == finished
    assert not ours(tmp_path / "tmp"), "temporary folders of the points left"
    records = {p: (out / "points" / f"{p}.json").read_text() for p in finished}
    code, text = finish(start(argv, tmp_path))
    assert code == 0, text
    assert f"{12 - len(finished)} point(s) run, {len(finished)} reused" in text
    assert all((out / "points" / f"{p}.json").read_text() == r for p, r in records.items())
    assert not (out / "table.incomplete.csv").exists()
    assert len((out / "table.csv").read_text().splitlines()) == 13


def _matrix_with_plots(folder: pathlib.Path) -> pathlib.Path:
    """The motor as a matrix of two cases, a short one and one long enough to be stopped,
    with two plots (drawn per column: four figures)."""
    data = json.loads(json.dumps(MOTOR)) | {"name": "mx", "plots": [
        {"name": "angle", "y": ["motor.flange.phi"]}, {"name": "speed", "y": ["motor.flange.w"]}]}
    data["experiment"] |= {"mode": "compiled"}
    data["matrix"] = {"rows": {"smc": {}}, "columns": {"short": {"experiment.stop": 0.5},
                                                      "long": {"experiment.stop": 1e4}}}
    path = folder / "mx.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_stopped_matrix_run_keeps_its_files_and_lists_the_plots_it_skipped(tmp_path):
    """Issue 21: Ctrl-C on a matrix run drew every plot of the finished cases first (6-11 s)
    before it ended. A stopped run draws none; the report and stderr name each one skipped."""
    out = tmp_path / "out"
    proc = start(["run", _matrix_with_plots(tmp_path), "-o", out, "--quiet"], tmp_path)
    wait_for(_results_part_written(out / "results" / "smc_long"), proc)
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1 and "Traceback" not in text, text
    skipped = "angle_short, speed_short, angle_long, speed_long"  # plots x columns, in order
    assert f"plots skipped because the run was stopped: {skipped}" in text, text
    assert f"Plots skipped because the run was stopped: {skipped}" in \
        (out / "report.md").read_text()
    assert json.loads((out / "metrics.json").read_text())["plots_skipped"] == skipped.split(", ")
    assert not list(out.rglob("*.png"))
    complete, rows = check_case(out / "results" / "smc_short")
    assert complete and len(rows) == 501  # 0.5 s every 1 ms
    complete, rows = check_case(out / "results" / "smc_long")
    assert not complete and len(rows) > 0 and not parts(out)


def test_a_stop_while_plots_are_drawn_still_writes_the_report_and_lists_the_rest(
        tmp_path, monkeypatch):
    """A signal during the plots of a finished run (here: raised by the second figure, as the
    handler would) skips the others, writes the report and exits 1 as interrupted."""
    drawn = []

    def draw(spec, *args, **kwargs):
        if drawn:
            raise KeyboardInterrupt("SIGINT")
        drawn.append(spec.name)
        return real(spec, *args, **kwargs)
    from orchestrator.output import plots  # the runner imports draw from it when it draws
    real = plots.draw
    monkeypatch.setattr(plots, "draw", draw)
    path = _matrix_with_plots(tmp_path)
    code, text = cli("run", path, "-o", tmp_path / "out", "--quiet", "--set",
                     "matrix.columns.long.experiment.stop=0.5")
    assert code == 1 and "interrupted by SIGINT" in text, text
    assert drawn == ["angle_short"] and (tmp_path / "out" / "plots" / "angle_short.png").exists()
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Plots skipped because the run was stopped: speed_short, angle_long, speed_long" \
        in report and "INCOMPLETE" not in report


def _start_logged(argv: list, cwd: pathlib.Path) -> tuple[subprocess.Popen, pathlib.Path]:
    """The CLI in a process of its own, its stderr in a file (read while it runs)."""
    log = cwd / "stderr.txt"
    env = os.environ | {"PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    with open(log, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *map(str, argv)],
                                cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=err)
    return proc, log


def test_a_sweep_of_hours_says_so_from_its_first_points_and_checks_its_grid_lazily(tmp_path):
    """Issue 21: a 3000-value grid was checked value by value (a model built each) for 38 s
    before the first point, and nothing said the sweep would take hours. Checked now: each
    key's first, smallest and largest number; any other invalid value (here .nan, the
    second) fails its point with its message."""
    path = write_scenario(tmp_path, stop=100.0)  # about a second a point: hours for 3000
    values = [1e-4 * (1 + k / 3000) for k in range(3000)]
    values[1] = ".nan"
    grid = "components.motor.parameters.J=" + ",".join(map(str, values))
    out = tmp_path / "sweep"
    proc, log = _start_logged(["sweep", path, "--grid", grid, "-o", out, "--quiet"], tmp_path)
    wait_for(lambda: "note: sweep m will take about" in log.read_text(), proc)
    code, _ = interrupt(proc, signal.SIGINT)
    text = log.read_text()
    assert code == 1 and "(3000 points, 1 worker(s)); Ctrl-C stops it" in text, text
    assert re.search(r"will take about [0-9.]+ (min|h|days) more", text), text
    records = [json.loads(p.read_text()) for p in (out / "points").glob("*.json")]
    nan = [r for r in records if r["index"] == 1]
    assert nan and nan[0]["status"] == "failed", records
    assert "'components.motor.parameters.J': Input should be a finite number" in \
        nan[0]["error"], nan
    assert S.checked_values([5, 3.5, 9, "a", 7]) == [5, 3.5, 9, "a"]


def test_a_run_of_hours_says_so_from_its_first_seconds(tmp_path):
    path = write_scenario(tmp_path, mode="compiled", stop=1e7, record_step=10.0)
    out = tmp_path / "out"
    proc, log = _start_logged(["run", path, "-o", out, "--quiet"], tmp_path)
    wait_for(lambda: "note: run m will take about" in log.read_text(), proc)
    code, _ = interrupt(proc, signal.SIGINT)
    text = log.read_text()
    assert code == 1 and "(1 case(s), 1e+07 s simulated); Ctrl-C stops it" in text, text
    assert re.search(r"will take about [0-9.]+ (h|days) more", text), text


def test_a_stop_while_native_blocks_compile_kills_the_compilers(tmp_path, monkeypatch):
    """Issue 21: the C loop compiles its blocks in threads; on Ctrl-C the run waited until
    the running compilers had finished (the threads never see the signal: ~2 s). They are
    killed now: no block library is added to the cold cache after the signal."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("SMCOSIM_BUILD_DIR", str(cache))  # a cold cache
    proc = start(["run", ROOT / "scenarios" / "tagv_circle.yaml", "--set",
                  "experiment.stop=0.1", "--set", "experiment.mode=cosim", "--quiet", "-o",
                  tmp_path / "out"], tmp_path)
    wait_for(lambda: any(cache.glob("smcosim_block_*.c")), proc)  # a block compiles
    libraries = set(cache.glob("smcosim_block_*.so"))
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1 and "interrupted by SIGINT" in text and "Traceback" not in text, text
    assert set(cache.glob("smcosim_block_*.so")) == libraries
    assert not [p for p in cache.glob("*.c") if not p.with_suffix(".so").exists()], \
        "a killed compiler's source was left"


def test_design_and_export_end_within_2_s_on_a_signal(tmp_path):
    path = write_scenario(tmp_path)
    design_out = tmp_path / "design"
    proc = start(["design", path, "--out", design_out], tmp_path)
    wait_for(design_out.exists, proc)
    code, text = interrupt(proc, signal.SIGTERM)
    assert code == 1 and "interrupted by SIGTERM" in text, text
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    fmu = tmp_path / "vehicle.fmu"
    proc = start(["export", "tracked_vehicle", "--level", "skid_dynamic", "-o", fmu],
                 tmp_path, tmp)
    wait_for(lambda: ours(tmp), proc)  # the build folder: code generation started
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1 and "interrupted by SIGINT" in text, text
    assert not fmu.exists() and not list(tmp_path.glob(".vehicle.fmu*"))
    assert not ours(tmp), "the export's build folder was left behind"


# ----------------------------------------------------------------------------- bounded work
#: a C compiler whose work outlives its driver, as gcc's cc1, as and ld do: it leaves a temporary
#: file in $TMPDIR, and a child that writes the output 1 s later (when the export has already
#: removed its build folder) and then stays
SLOW_COMPILER = """#!/bin/sh
out=""; prev=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
echo temporary > "$TMPDIR/cc-temporary.s"
( sleep 1; echo late > "$out" || true; exec sleep 60 ) </dev/null >/dev/null 2>&1 &
echo $! > "$COMPILER_CHILD"
wait
"""


def test_an_interrupted_export_kills_the_whole_compiler_and_leaves_nothing(tmp_path):
    """Under a loaded CI an interrupted export once left its build folder behind: the
    compiler's own children wrote into it after it was removed."""
    compiler, child, tmp = tmp_path / "slowcc", tmp_path / "child.pid", tmp_path / "tmp"
    compiler.write_text(SLOW_COMPILER)
    compiler.chmod(0o755)
    tmp.mkdir()
    env = os.environ | {"PYTHONPATH": str(ROOT), "TMPDIR": str(tmp), "CC": str(compiler),
                        "COMPILER_CHILD": str(child)}
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "export", "dc_motor",
                             "-o", str(tmp_path / "motor.fmu")], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: child.exists() and child.read_text().strip(), proc)
    code, text = interrupt(proc, signal.SIGINT)
    assert code == 1 and "interrupted by SIGINT" in text, text
    pid = int(child.read_text())
    time.sleep(1.5)  # past the moment the child would have written the output
    state = pathlib.Path(f"/proc/{pid}/status")
    assert not state.exists() or "(zombie)" in state.read_text(), "the compiler's child lives on"
    assert not list(tmp.iterdir()), "left behind: " + ", ".join(p.name for p in tmp.iterdir())
    assert not (tmp_path / "motor.fmu").exists()


def test_work_is_bounded_before_it_starts(tmp_path):
    path = write_scenario(tmp_path)
    big = ",".join(str(v) for v in range(1, 401))
    code, text = cli("sweep", path, "--grid", f"components.controller.parameters.lambda={big}",
                     "--grid", f"components.controller.parameters.eta={big}", "-o",
                     tmp_path / "sweep", "--quiet")
    assert code == 2 and "160000 points" in text and "limit of 100000" in text, text
    assert not (tmp_path / "sweep").exists()
    code, text = cli("check", path, "--set", "experiment.stop=1e6")
    assert code == 2 and "key 'experiment'" in text and "more than the limit" in text, text
    assert "record_step" in text


# ----------------------------------------------------------------------------- user mistakes
#: a second input sharing the value reference of u (1)
SHARED_VR = """
    <ScalarVariable name="u2" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
  </ModelVariables>"""


@pytest.fixture(scope="module")
def fmus(fault_binary, tmp_path_factory) -> dict[str, pathlib.Path]:
    """Good and broken variants of the fault FMU (tests/data/fault_fmu.c)."""
    folder = tmp_path_factory.mktemp("fmus")
    good = MODEL_DESCRIPTION.format(version="2.0")
    out = {"good": write_fmu(folder / "good.fmu", fault_binary),
           "shared_vr": write_fmu(folder / "shared_vr.fmu", fault_binary, description=good
                                  .replace("\n  </ModelVariables>", SHARED_VR))}
    not_elf = folder / "fault.so"
    not_elf.write_bytes(b"\x7fELF not a shared library")
    out["bad_binary"] = write_fmu(folder / "bad_binary.fmu", not_elf)
    damaged = bytearray(out["good"].read_bytes())
    info = zipfile.ZipFile(out["good"]).getinfo("binaries/linux64/fault.so")
    start_of_data = info.header_offset + 30 + len(info.filename) + len(info.extra)
    damaged[start_of_data + info.compress_size // 2] ^= 0xFF  # one byte of the binary
    out["crc"] = folder / "crc.fmu"
    out["crc"].write_bytes(bytes(damaged))
    return out


def fmu_scenario(folder: pathlib.Path, fmu: pathlib.Path, isolate: bool = False,
                 stop: float = 0.1, kind: float = 0.0) -> pathlib.Path:
    data = {"name": "f", "components": {"f": {"fmu": str(fmu), "isolate": isolate,
                                               "parameters": {"fault_time": 0.05,
                                                              "fault_kind": kind}}},
            "experiment": {"stop": stop, "step": 0.01}, "record": ["f.y"]}
    path = folder / "f.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _yaml(tmp: pathlib.Path, replace: tuple[str, str]) -> pathlib.Path:
    text = yaml.safe_dump(MOTOR, sort_keys=False)
    assert replace[0] in text
    path = tmp / "edited.yaml"
    path.write_text(text.replace(*replace, 1))
    return path


L = "components.controller.parameters.lambda"
J = "components.motor.parameters.J"
#: (name, argv builder (tmp, scenario, fmus) -> argv, expected exit code, message parts)
MISTAKES = [
    ("negative inertia", lambda t, s, f: ["run", s, "--set", f"{J}=-1", "-o", t / "o"],
     2, ["'J' = -1 must be > 0 kg.m2", "components.motor"]),
    ("zero resistance", lambda t, s, f: ["check", s, "--set",
                                         "components.motor.parameters.R_a=0"],
     2, ["'R_a' = 0 must be > 0 Ohm"]),
    ("export nan", lambda t, s, f: ["export", "dc_motor", "--set", "J=nan", "-o",
                                    t / "m.fmu"], 2, ["'J' = nan must be a finite number"]),
    ("sweep non-physical", lambda t, s, f: ["sweep", s, "--grid", f"{J}=1e-4,-1", "-o",
                                            t / "sw", "--quiet"],
     2, [f"--grid {J}: value -1", "must be > 0"]),
    ("bad grid value", lambda t, s, f: ["sweep", s, "--grid", f"{L}=[1,2", "-o", t / "sw"],
     2, [f"--grid {L}: value '[1' is not a number"]),
    ("too many samples", lambda t, s, f: ["sweep", s, "--random", f"{J}=uniform(1e-4,2e-4)",
                                          "--samples", "200000", "-o", t / "sw"],
     2, ["200000 points", "limit of 100000"]),
    ("sweep -o names a file", lambda t, s, f: ["sweep", s, "--grid", f"{L}=1,2", "-o", s],
     2, ["a file of that name exists"]),
    ("workers 0", lambda t, s, f: ["sweep", s, "--grid", f"{L}=1,2", "--workers", "0", "-o",
                                   t / "sw"], 2, ["--workers must be >= 1"]),
    ("duplicate key", lambda t, s, f: ["check", _yaml(t, ("  stop: 1.0\n",
                                                          "  stop: 1.0\n  stop: 2.0\n"))],
     2, ["key 'stop' is given twice", "line "]),
    ("bool as number", lambda t, s, f: ["check", s, "--set", f"{L}=true"],
     2, [f"key '{L}'", "got True"]),
    ("string as number", lambda t, s, f: ["check", _yaml(t, ("lambda: 110.0",
                                                             "lambda: '110'"))],
     2, [f"key '{L}'", "got '110'", "unquoted"]),
    ("case label dot", lambda t, s, f: ["check", s, "--set", "matrix={rows: {'.': {}}}"],
     2, ["case label '.'", "letter or digit"]),
    ("case label dotdot", lambda t, s, f: ["check", s, "--set",
                                           "matrix={rows: {'..': {}, a: {}}}"],
     2, ["case label '..'"]),
    ("-o names a file", lambda t, s, f: ["run", s, "-o", s], 2,
     ["a file of that name exists", "expected an output folder"]),
    ("-o unwritable", lambda t, s, f: ["run", s, "-o", "/proc/smcosim_out"], 2,
     ["/proc/smcosim_out", "cannot create the output folder"]),
    ("export -o folder", lambda t, s, f: ["export", "dc_motor", "-o", t], 2,
     ["is a folder; expected a .fmu file name"]),
    ("export-ssp -o folder", lambda t, s, f: ["export-ssp", s, "-o", t], 2,
     ["is a folder; expected a .ssp file name"]),
    ("damaged FMU member", lambda t, s, f: ["check", fmu_scenario(t, f["crc"])], 2,
     ["crc.fmu", "is damaged (its CRC-32 check failed)"]),
    ("inputs share a value reference", lambda t, s, f: ["check",
                                                        fmu_scenario(t, f["shared_vr"])],
     2, ["inputs 'u' and 'u2' share the value reference 1"]),
    ("binary cannot be loaded", lambda t, s, f: ["run", fmu_scenario(t, f["bad_binary"]),
                                                 "-o", t / "o", "--quiet"],
     2, ["bad_binary.fmu", "cannot be loaded", "components.f"]),
]


@pytest.mark.parametrize("name, argv, code, parts_",
                         MISTAKES, ids=[m[0] for m in MISTAKES])
def test_user_mistakes_exit_2_with_a_message_never_an_internal_error(
        tmp_path, fmus, monkeypatch, name, argv, code, parts_):
    monkeypatch.chdir(tmp_path)
    scenario = write_scenario(tmp_path)
    got, text = cli(*argv(tmp_path, scenario, fmus))
    assert got == code, text
    assert "internal error" not in text and "Traceback" not in text
    for part in parts_:
        assert part in text, (part, text)
    assert not parts(tmp_path) and not list(tmp_path.glob(".*.part"))
    assert not (tmp_path / "o" / "results").exists()  # a refused run writes no results


def test_numbers_in_scientific_notation_are_numbers(tmp_path):
    path = _yaml(tmp_path, ("step: 0.0001", "step: 1e-4"))
    code, text = cli("check", path, "--set", f"{L}=1.1e2")
    assert code == 0, text


def test_a_held_folder_is_refused_and_left_untouched(tmp_path):
    path = write_scenario(tmp_path, stop=0.01)
    out = tmp_path / "out"
    code, text = cli("run", path, "-o", out, "--quiet")
    assert code == 0, text
    def files() -> dict:
        return {p: p.stat().st_mtime_ns for p in out.rglob("*")
                if p.is_file() and p.name != LOCK_NAME}

    before = files()
    with OutputLock(out):  # another run holds it
        code, text = cli("run", path, "-o", out, "--quiet")
    assert code == 2 and "in use by another smcosim run" in text, text
    assert files() == before and len(before) > 5


# ----------------------------------------------------------------------------- stability
def _time_constant() -> float:
    """T_m = R_a J / (R_a b + K_T K_b) of (3.41), from Table 4.1 (not from the code)."""
    R, K_T, K_b, inertia, b = (TABLE_4_1[k][1] for k in ("R_a", "K_T", "K_b", "J", "b"))
    return R * inertia / (R * b + K_T * K_b)


def test_an_unstable_rk4_step_is_a_report_warning_naming_component_and_safe_step(tmp_path):
    t_m = _time_constant()  # 18 ms: the RK4 limit on -1/T_m is 2.785 T_m = 50 ms
    data = {"name": "open", "components": {"motor": {"block": "dc_motor",
                                                     "level": "first_order"}},
            "stimuli": {"volts": {"type": "constant", "value": 12.0, "unit": "V"}},
            "connections": [{"from": "volts.y", "to": "motor.pin.v"}],
            "record": ["motor.flange.w"]}
    speeds = {}
    for step in (0.1, 0.04):
        path = tmp_path / f"open_{step}.yaml"
        path.write_text(yaml.safe_dump(data | {"experiment": {"stop": 1.0, "step": step,
                                                              "mode": "compiled",
                                                              "master": "jacobi"}}))
        code, text = cli("run", path, "-o", tmp_path / str(step), "--quiet")
        assert code == 0, text  # a warning, not a failure
        report = (tmp_path / str(step) / "report.md").read_text()
        speeds[step] = read_binary(tmp_path / str(step) / "results" / "open" /
                                   "results.bin")["motor.flange.w"]
        if step == 0.1:
            assert "warning: the RK4 step 0.1 s of component 'motor' is beyond its " \
                   "stability limit" in report
            assert f"use a step <= {2.785 * t_m:.3g} s" in report
        else:
            assert "warning: the RK4 step" not in report
    # the warning is real: the flagged step blows up, the safe one settles (4.38)
    steady = TABLE_4_1["K_T"][1] * 12.0 / (TABLE_4_1["R_a"][1] * TABLE_4_1["b"][1]
                                           + TABLE_4_1["K_T"][1] * TABLE_4_1["K_b"][1])
    assert np.max(np.abs(speeds[0.1])) > 1e3 * steady
    assert speeds[0.04][-1] == pytest.approx(steady, rel=1e-3)


# ----------------------------------------------------------------------------- isolate
def test_isolated_worker_folders_are_removed_after_a_segfault_and_a_kill(tmp_path, fmus):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    path = fmu_scenario(tmp_path, fmus["good"], isolate=True, kind=6)  # segfault at 0.05 s
    code, text = finish(start(["run", path, "-o", tmp_path / "seg", "--quiet"], tmp_path,
                              tmp))
    assert code == 1 and "killed by SIGSEGV" in text, text
    assert not ours(tmp), list(tmp.iterdir())
    path = fmu_scenario(tmp_path, fmus["good"], isolate=True, stop=1e4)
    proc = start(["run", path, "-o", tmp_path / "kill", "--quiet"], tmp_path, tmp)
    case = tmp_path / "kill" / "results" / "f"
    wait_for(_results_part_written(case), proc)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                              text=True).stdout.split()
    workers = [int(c) for c in children
               if "spawn_main" in pathlib.Path(f"/proc/{c}/cmdline").read_text()]
    assert workers, children
    os.kill(workers[0], signal.SIGKILL)
    code, text = finish(proc)
    assert code == 1 and "killed by SIGKILL" in text, text
    assert not check_case(case)[0]
    assert not ours(tmp), list(tmp.iterdir())


# ----------------------------------------------------------------------------- property
def _handles_sigterm(pid: int) -> bool:
    """Whether process ``pid`` catches SIGTERM (Linux /proc): true from the first lines of
    orchestrator/cli.py on. Before them, under load the interpreter's own start-up, a signal
    takes Python's default way (SIGINT: a KeyboardInterrupt traceback; NOTES.md)."""
    try:
        status = pathlib.Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines()
                      if line.startswith("SigCgt:")), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


@settings(max_examples=4, deadline=None, suppress_health_check=list(HealthCheck))
@given(mode=st.sampled_from(["cosim", "compiled", "fused"]),
       stop=st.sampled_from([0.2, 1.0, 50.0]),
       delay=st.floats(0.0, 6.0),  # after the CLI's handlers are installed
       signum=st.sampled_from([signal.SIGINT, signal.SIGTERM]),
       inertia=st.floats(1e-4, 1e-3), friction=st.floats(0.0, 0.05))
def test_random_runs_interrupted_at_random_instants_keep_the_invariants(
        mode, stop, delay, signum, inertia, friction):
    with tempfile.TemporaryDirectory() as folder:
        work, tmp = pathlib.Path(folder) / "work", pathlib.Path(folder) / "tmp"
        work.mkdir()
        tmp.mkdir()
        path = write_scenario(work, mode=mode, stop=stop, fused_solver="rk4")
        proc = start(["run", path.name, "-o", "out", "--quiet", "--set",
                      f"{J}={inertia!r}", "--set",
                      f"components.motor.parameters.b={friction!r}"], work, tmp)
        wait_for(lambda: _handles_sigterm(proc.pid), proc)  # its code runs: delay from then
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(signum)
        code, text = finish(proc)
        assert "Traceback" not in text and "internal error" not in text, text
        if code == -signum:  # the signal came as the interpreter was ending (after the run,
            assert "report: out/report.md" in text  # its handlers are reset): a normal end
            code = 1 if "INCOMPLETE" in text else 0
        assert code in (0, 1), text
        assert sorted(p.name for p in work.iterdir()) == ["m.yaml", "out"] or code == 1 \
            and sorted(p.name for p in work.iterdir()) in (["m.yaml"], ["m.yaml", "out"])
        assert not ours(tmp), "temporary files left outside the output folder"
        out = work / "out"
        assert not parts(out)
        case = out / "results" / "m"
        if code == 0:
            complete, rows = check_case(case)
            assert complete and rows[-1, 0] == pytest.approx(stop)
            assert "INCOMPLETE" not in (out / "report.md").read_text()
        elif case.exists():  # interrupted once the case had started
            complete, rows = check_case(case)
            assert not complete and "INCOMPLETE" in (out / "report.md").read_text()
        else:  # interrupted while loading: nothing was written
            assert not (out / "results").exists()
