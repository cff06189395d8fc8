"""Output folders hold the user's files too: smcosim replaces and removes only the files it
wrote itself (the folder's manifest ``.smcosim-files.json``), refuses (exit code 2) to
overwrite anything else, locks the folder for every command that writes one, says a full
disk in one line without leaving temporary files, and resolves a table path's CSV against
the scenario's folder whatever the working folder. All through the command line."""
from __future__ import annotations

import builtins
import errno
import json
import pathlib
import subprocess
import sys
import zipfile

import fmpy
import pytest
import yaml

import fmi_test_models as T
from native_paths import cli

ROOT = pathlib.Path(__file__).parents[1]

#: files of the user in an output folder: nested, hidden, in the folders smcosim writes
USER_FILES = {"results/from_matlab/exp1.mat": b"MATLAB 5.0", "results/.hidden": b"h",
              "plots/mine.png": b"not ours", "notes.txt": b"my notes", ".env": b"A=1",
              "points/keep/me.json": b"{}", "deep/er/file.csv": b"x,y\n"}


def table_scenario(folder: pathlib.Path, rows: list[float] | None = None,
                   plots: tuple[str, ...] = ("track",), name: str = "base.yaml"
                   ) -> pathlib.Path:
    """``folder/a/base.yaml``: a reference path through a/points.csv (the segment y = 0, the
    relative ``file:`` option) seen from the constant pose (1, py, 0): |path.error| = py m.
    ``rows``: a matrix of py values; ``plots``: path plots of the pose with the path."""
    (folder / "a").mkdir(exist_ok=True)
    (folder / "a" / "points.csv").write_text("x,y\n0,0\n10,0\n")
    doc = {
        "name": "table_base", "experiment": {"stop": 0.02, "step": 0.01},
        "components": {"path": {"block": "reference_path", "level": "table",
                                "options": {"file": "points.csv"}}},
        "stimuli": {"px": {"type": "constant", "value": 1.0, "unit": "m"},
                    "py": {"type": "constant", "value": 1.0, "unit": "m"},
                    "th": {"type": "constant", "value": 0.0, "unit": "rad"}},
        "connections": [{"from": "px.y", "to": "path.pose.x"},
                        {"from": "py.y", "to": "path.pose.y"},
                        {"from": "th.y", "to": "path.pose.theta"}],
        "metrics": [{"name": "error", "kind": "max_abs", "signal": "path.error"}],
        "plots": [{"name": p, "kind": "path", "x": "px.y", "y": ["py.y"], "path": "path"}
                  for p in plots]}
    if rows:
        doc["matrix"] = {"rows": {f"py{v:g}": {"stimuli.py.value": v} for v in rows}}
    path = folder / "a" / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def plant_user_files(out: pathlib.Path) -> None:
    for rel, data in USER_FILES.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)


def assert_user_files_intact(out: pathlib.Path) -> None:
    for rel, data in USER_FILES.items():
        assert (out / rel).read_bytes() == data, rel


def files_under(out: pathlib.Path) -> set[str]:
    return {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}


# ----------------------------------------------------------------------------- run
def test_run_keeps_every_file_of_the_user_and_replaces_its_own_stale_ones(tmp_path):
    out = tmp_path / "project"
    plant_user_files(out)
    scenario = table_scenario(tmp_path, rows=[1.0, 2.0], plots=("track", "old_view"))
    code, text = cli(["run", scenario, "-o", out, "--quiet"])
    assert code == 0, text
    assert {"results/py1/results.csv", "results/py2/results.csv",
            "plots/track.png", "plots/old_view.png", "report.md"} <= files_under(out)
    assert_user_files_intact(out)
    # the rerun has one case and one plot: the other case's folder and plot go, ours only
    table_scenario(tmp_path, plots=("track",))
    code, text = cli(["run", scenario, "-o", out, "--quiet"])
    assert code == 0, text
    assert "removed 2 case folder(s) of an earlier run" in text
    ours = files_under(out) - set(USER_FILES)
    assert not (out / "results" / "py1").exists() and not (out / "results" / "py2").exists()
    assert not (out / "plots" / "old_view.png").exists()
    assert {r for r in ours if r.startswith(("results/", "plots/"))} == {
        "results/table_base/results.csv", "results/table_base/results.bin",
        "results/table_base/results.bin.json", "results/table_base/metadata.json",
        "results/table_base/.smcosim.lock", "plots/track.png"}
    assert_user_files_intact(out)
    manifest = json.loads((out / ".smcosim-files.json").read_text())["files"]
    assert set(manifest) == {r for r in ours if not r.endswith((".smcosim.lock",
                                                              ".smcosim-files.json"))}
    assert not any(set(USER_FILES) & set(manifest))


def test_a_user_file_where_run_writes_one_of_its_own_is_refused_before_simulating(tmp_path):
    scenario = table_scenario(tmp_path)
    for rel in ("report.md", "plots/track.png", "results/table_base/results.csv"):
        out = tmp_path / rel.replace("/", "_")
        (out / rel).parent.mkdir(parents=True)
        (out / rel).write_text("the user's")
        code, text = cli(["run", scenario, "-o", out, "--quiet"])
        assert code == 2, text
        assert f"{out.resolve() / rel}: not written by smcosim" in text
        assert "move it away or choose another output folder" in text
        assert (out / rel).read_text() == "the user's"
        assert files_under(out) <= {rel, ".smcosim.lock", ".smcosim-files.json"}, rel


def test_a_file_of_ours_the_user_changed_is_kept_and_never_overwritten(tmp_path):
    out = tmp_path / "out"
    scenario = table_scenario(tmp_path, rows=[1.0, 2.0])
    assert cli(["run", scenario, "-o", out, "--quiet"])[0] == 0
    edited = out / "results" / "py1" / "results.csv"
    edited.write_text(edited.read_text() + "# checked by hand\n")
    table_scenario(tmp_path)  # one case: py1 is stale, but the user changed its CSV
    code, text = cli(["run", scenario, "-o", out, "--quiet"])
    assert code == 0, text
    assert edited.read_text().endswith("# checked by hand\n")
    assert f"kept {edited.resolve()}: changed since smcosim wrote it" in text
    assert not (out / "results" / "py2").exists()  # unchanged: removed
    report = out / "report.md"
    report.write_text(report.read_text() + "my conclusions\n")
    code, text = cli(["run", scenario, "-o", out, "--quiet"])
    assert code == 2, text
    assert f"{report.resolve()}: changed since smcosim wrote it" in text
    assert report.read_text().endswith("my conclusions\n")


def test_a_manifest_naming_files_outside_its_folder_removes_nothing_there(tmp_path):
    # a damaged or hand-edited manifest: entries outside the folder are never ours
    out = tmp_path / "out"
    out.mkdir()
    outside = tmp_path / "precious.txt"
    outside.write_text("keep")
    st = outside.stat()
    (out / ".smcosim-files.json").write_text(json.dumps({"files": {
        "../precious.txt": [st.st_size, st.st_mtime_ns],
        str(outside): [st.st_size, st.st_mtime_ns]}}))
    code, text = cli(["run", table_scenario(tmp_path), "-o", out, "--quiet"])
    assert code == 0, text
    assert outside.read_text() == "keep"


# ----------------------------------------------------------------------------- other commands
def _ssp(tmp_path: pathlib.Path) -> pathlib.Path:
    """An SSP of one hand-written FMU (stair), as another tool would write it."""
    fmu = T.builder(tmp_path / "fmus")("stair", 2, "cs")
    ssd = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="Stairs"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">
  <ssd:System name="Stairs"><ssd:Elements>
    <ssd:Component name="stair" source="resources/stair.fmu">
      <ssd:Connectors><ssd:Connector name="y" kind="output"/></ssd:Connectors>
    </ssd:Component></ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0"/>
</ssd:SystemStructureDescription>"""
    path = tmp_path / "stairs.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.write(fmu, "resources/stair.fmu")
    return path


def _commands(tmp_path: pathlib.Path) -> dict[str, tuple[list, pathlib.Path, str]]:
    """command -> (argv writing into its output folder, that folder, a file it writes)."""
    scenario = table_scenario(tmp_path)
    data = tmp_path / "data.csv"
    data.write_text("time,path.error\n0,-1.0\n0.01,-1.0\n0.02,-1.0\n")
    out = {c: tmp_path / f"out_{c}" for c in ("run", "sweep", "fit", "tune", "design",
                                              "linearize", "import-ssp")}
    search = ["--param", "stimuli.py.value=0.5:3", "--max-iterations", "3", "--quiet"]
    return {
        "run": (["run", scenario, "-o", out["run"], "--quiet"], out["run"], "report.md"),
        "sweep": (["sweep", scenario, "--grid", "stimuli.py.value=1,2", "-o", out["sweep"],
                   "--quiet"], out["sweep"], "table.csv"),
        "fit": (["fit", scenario, "--data", data, "--signals", "path.error", "-o",
                 out["fit"]] + search, out["fit"], "fitted.yaml"),
        "tune": (["tune", scenario, "--objective", "error", "-o", out["tune"]] + search,
                 out["tune"], "tune.json"),
        "design": (["design", ROOT / "scenarios" / "pendulum.yaml", "--no-run", "--out",
                    out["design"]], out["design"], "design_point.yaml"),
        "linearize": (["linearize", ROOT / "scenarios" / "motor_step.yaml", "--component",
                       "motor", "--out", out["linearize"]], out["linearize"],
                      "linearization.json"),
        "import-ssp": (["import-ssp", _ssp(tmp_path), "-o", out["import-ssp"].parent /
                        "out_import-ssp.yaml"], out["import-ssp"].parent / "out_import-ssp_fmus",
                       "stair.fmu"),
    }


@pytest.mark.parametrize("command", ["run", "sweep", "fit", "tune", "design", "linearize",
                                     "import-ssp"])
def test_every_command_keeps_the_users_files_and_refuses_to_overwrite_one(tmp_path, command):
    argv, out, ours = _commands(tmp_path)[command]
    plant_user_files(out)
    code, text = cli(argv)
    assert code == 0, text
    assert (out / ours).is_file()
    assert_user_files_intact(out)
    assert ours in json.loads((out / ".smcosim-files.json").read_text())["files"]
    code, text = cli(argv)  # again: its own files are replaced
    assert code == 0, text
    assert_user_files_intact(out)
    assert not [p for p in out.rglob("*.part")]
    (out / ours).write_bytes(b"the user's now")  # changed since: not overwritten
    code, text = cli(argv)
    assert code == 2, text
    assert "changed since smcosim wrote it" in text
    assert (out / ours).read_bytes() == b"the user's now"


@pytest.mark.parametrize("command", ["fit", "tune"])
def test_fit_and_tune_stop_at_a_folder_another_command_holds(tmp_path, command):
    argv, out, ours = _commands(tmp_path)[command]
    out.mkdir()
    holder = subprocess.Popen(  # e.g. a sweep running there: holds DIR/.smcosim.lock
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         f"fd = os.open({str(out / '.smcosim.lock')!r}, os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, b'4242'); print('held', flush=True)\n"
         "sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        code, text = cli(argv)
    finally:
        holder.stdin.close()
        holder.wait()
    assert code == 2, text
    assert "in use by another smcosim run (process 4242)" in text
    assert files_under(out) == {".smcosim.lock"}


# ----------------------------------------------------------------------------- a full disk
class _FullDisk:
    """A file whose device fills up after ``room`` bytes (write raises ENOSPC)."""

    def __init__(self, handle, room: int):
        self._handle, self._room = handle, room

    def write(self, data):
        self._room -= len(data)
        if self._room < 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self._handle.write(data)

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def __getattr__(self, name):
        return getattr(self._handle, name)


def test_a_full_disk_while_recording_is_one_line_and_leaves_no_temporary_file(
        tmp_path, monkeypatch):
    from orchestrator.output import recording
    scenario = table_scenario(tmp_path)
    out = tmp_path / "out"
    plant_user_files(out)
    monkeypatch.setattr(recording, "open", lambda *a, **k: _FullDisk(builtins.open(*a, **k),
                                                                      200), raising=False)
    code, text = cli(["run", scenario, "-o", out, "--quiet", "--set", "experiment.stop=2"])
    assert code == 1, text
    folder = (out / "results" / "table_base").resolve()
    assert f"error: no space left on device writing {folder / 'results.csv (.bin)'}" in text
    assert "internal error" not in text and "Traceback" not in text
    assert not [p for p in out.rglob("*") if ".part" in p.name or p.suffix == ".tmp"]
    assert_user_files_intact(out)


def test_a_full_disk_at_the_report_keeps_the_results_and_names_the_file(tmp_path,
                                                                        monkeypatch):
    scenario = table_scenario(tmp_path, plots=())
    out = tmp_path / "out"
    write_text = pathlib.Path.write_text

    def fill_up(self, text, *args, **kwargs):
        if self.name.startswith("metrics.csv."):  # its temporary name: half of it, then full
            write_text(self, text[:len(text) // 2], *args, **kwargs)
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_text(self, text, *args, **kwargs)

    monkeypatch.setattr(pathlib.Path, "write_text", fill_up)
    code, text = cli(["run", scenario, "-o", out, "--quiet"])
    assert code == 1, text
    assert f"error: no space left on device writing {out / 'metrics.csv'}" in text
    assert (out / "results" / "table_base" / "results.csv").is_file()  # written before
    assert not (out / "metrics.csv").exists()
    assert not [p for p in out.rglob("*") if ".part" in p.name or p.suffix == ".tmp"]


# ----------------------------------------------------------------------------- table files
def test_a_table_paths_relative_file_is_the_scenarios_also_for_its_plot(tmp_path,
                                                                       monkeypatch):
    scenario = table_scenario(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # no points.csv here
    code, text = cli(["run", scenario, "-o", "out", "--quiet"])
    assert code == 0, text
    out = elsewhere / "out"
    assert (out / "plots" / "track.png").is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["cases"][0]["metrics"]["error"] == pytest.approx(1.0, abs=1e-9)
    code, text = cli(["linearize", scenario, "--component", "path", "--out", "lin"])
    assert code == 0, text  # the block built from a/points.csv too
    assert "0 states" in text and (elsewhere / "lin" / "linearization.json").is_file()


# ----------------------------------------------------------------------------- stimuli, steps
def test_stimuli_says_what_table_times_the_schema_takes(tmp_path):
    code, text = cli(["stimuli"])
    assert code == 0
    line = next(row for row in text.splitlines() if row.strip().startswith("times"))
    assert "strictly" not in line and "at most twice" in line and "step" in line
    scenario = table_scenario(tmp_path)
    doc = yaml.safe_load(scenario.read_text())
    doc["stimuli"]["py"] = {"type": "table", "times": [0.0, 0.01, 0.01], "unit": "m",
                            "values": [1.0, 1.0, 3.0], "interpolation": "hold"}
    scenario.write_text(yaml.safe_dump(doc))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text  # a repeated time is taken, as a step to the later value
    rows = (tmp_path / "out" / "results" / "table_base" / "results.csv").read_text()
    header, *lines = rows.splitlines()
    py = header.split(",").index("py.y [m]")
    assert [float(r.split(",")[py]) for r in lines] == [1.0, 3.0, 3.0]
    doc["stimuli"]["py"]["times"] = [0.0, 0.01, 0.01, 0.01]
    doc["stimuli"]["py"]["values"] = [1.0, 1.0, 3.0, 4.0]
    scenario.write_text(yaml.safe_dump(doc))
    code, text = cli(["check", scenario])
    assert code == 2 and "at most twice" in text, text


def test_metadata_lists_the_step_an_fmu_runs_at_when_its_default_is_used(tmp_path):
    fmu = T.builder(tmp_path)("stair", 2, "cs")
    default = fmpy.read_model_description(str(fmu)).defaultExperiment.stepSize
    scenario = tmp_path / "stair.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "stair", "experiment": {"stop": 1.0, "step": 0.05},
        "components": {"stair": {"fmu": str(fmu), "interface": "cs"}}}))
    code, text = cli(["run", scenario, "-o", tmp_path / "out", "--quiet"])
    assert code == 0, text
    meta = json.loads((tmp_path / "out" / "results" / "stair" / "metadata.json").read_text())
    (listed,) = meta["system"]["components"]
    assert float(default) == 0.1
    assert listed["step"] == meta["timing"]["components"]["stair"]["step"] == 0.1
