"""Issue 21 - the recorder's files stay exactly as they were, byte for byte.

The recorder writes float64 blocks and makes the CSV text of a whole block in C
(orchestrator/output/csv_rows.py); results.csv must still hold, per row,
``",".join(repr(v) for v in row)`` of the doubles in results.bin (shortest round-trip text,
``1e-05``, ``1e+16``, ``3.0`` for a whole number, integers and Booleans of FMUs as floats),
under the header ``time [s],name [unit],...``. :func:`old_csv` below is that rule written
again, independently of the code, and every file is compared with it:

* complete runs through ``smcosim run`` in every stepping path (native C loop, Python
  reference, compiled, fused), values spanning 1e-12 .. 3e16 so that every notation occurs;
* the ``.part`` files while a run goes on (rows streamed in blocks) and
  ``results.incomplete.csv`` of a run stopped by SIGINT/SIGTERM in every mode;
* FMU Integer, Boolean and String variables (``results.strings.csv``, RFC 4180);
* ``write_result`` (orchestrator/output/formats.py) for NaN, infinities, -0.0, subnormals;
* the recorded-values limit, now 1e8 (8 bytes a value in memory).
"""
from __future__ import annotations

import csv
import io
import json
import math
import pathlib
import signal

import numpy as np
import pytest
import yaml

import fmi_test_models as T
from orchestrator.api import write_result
from orchestrator.output.recording import read_binary
from orchestrator.output.result import Result
from test_robustness import cli, finish, interrupt, start, wait_for

#: a block whose outputs grow over 28 decades: x = 1e-12 exp(a t), L x, -x and a whole number
GROWTH = {"blocks": {"growth": {
    "description": "exponential growth over many decades",
    "parameters": {"a": {"unit": "1/s", "value": 90.0, "description": "growth rate"},
                   "L": {"unit": "m", "value": 1.0e5, "description": "length scale"}},
    "states": {"x": {"unit": "1", "start": 1.0e-12, "description": "the growing quantity"}},
    "outputs": {"small": {"unit": "1", "description": "x"},
                "big": {"unit": "m", "description": "L x"},
                "negative": {"unit": "1", "description": "-x"},
                "whole": {"unit": "1", "description": "three"}},
    "equations": {"der(x)": "a*x", "small": "x", "big": "L*x", "negative": "-x",
                  "whole": "3"}}}}
HEADER = ["time [s]", "g.small [1]", "g.big [m]", "g.negative [1]", "g.whole [1]"]


def old_csv(header: list[str], rows) -> bytes:
    """results.csv as the recorder always wrote it: the header, then repr of every float."""
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in rows]
    return ("\n".join(lines) + "\n").encode()


@pytest.fixture(scope="module")
def growth(tmp_path_factory) -> pathlib.Path:
    """The library of the growth block (one file: a block name is defined once a process)."""
    path = tmp_path_factory.mktemp("library") / "growth.yaml"
    path.write_text(yaml.safe_dump(GROWTH))
    return path


def growth_scenario(folder: pathlib.Path, library: pathlib.Path, **experiment) -> pathlib.Path:
    solver = experiment.pop("solver", None)
    data = {"name": "g", "libraries": [str(library)],
            "components": {"g": {"block": "growth"} | ({"solver": solver} if solver else {})},
            "experiment": {"stop": 0.6, "step": 1.0e-5} | experiment,
            "record": ["g.small", "g.big", "g.negative", "g.whole"]}
    path = folder / "g.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def table(folder: pathlib.Path, stem: str) -> np.ndarray:
    """Rows (time first) of ``stem``.bin."""
    binary = read_binary(folder / f"{stem}.bin")
    return np.column_stack([binary.time] + [binary[n] for n in binary.names])


@pytest.mark.parametrize("mode, extra, stepping", [
    ("cosim", {}, "fastloop (C)"),
    ("cosim", {"solver": "cvodes", "step": 1.0e-4}, "python reference"),
    ("compiled", {}, None),
    ("fused", {"fused_solver": "rk4"}, None)])
def test_results_csv_is_repr_of_every_recorded_double_in_every_mode(tmp_path, growth, mode,
                                                                    extra, stepping):
    path = growth_scenario(tmp_path, growth, mode=mode, **extra)
    code, text = cli("run", path, "-o", tmp_path / "out", "--quiet")
    assert code == 0, text
    case = tmp_path / "out" / "results" / "g"
    rows = table(case, "results")
    step = extra.get("step", 1.0e-5)
    assert len(rows) == round(0.6 / step) + 1  # several blocks of 65536 values
    # the values are the growth they stand for (so every notation of repr occurs below)
    t = rows[:, 0]
    assert np.allclose(rows[:, 1], 1e-12 * np.exp(90 * t), rtol=0.05)  # cvodes: 2 % at 0.6 s
    assert np.allclose(rows[:, 2], 1e5 * rows[:, 1], rtol=1e-15, atol=0)
    assert np.array_equal(rows[:, 3], -rows[:, 1]) and np.all(rows[:, 4] == 3.0)
    written = (case / "results.csv").read_bytes()
    assert written == old_csv(HEADER, rows.tolist())
    for notation in (b",1e-07,", b"e+16,", b"e-12,", b",-", b",3.0\n"):
        assert notation in written
    if stepping is not None:
        assert json.loads((case / "metadata.json").read_text())["stepping"] == stepping


def complete_lines(data: bytes) -> list[bytes]:
    return data[:data.rfind(b"\n") + 1].splitlines(keepends=True)


@pytest.mark.parametrize("mode, signum", [("cosim", signal.SIGINT),
                                          ("compiled", signal.SIGTERM),
                                          ("fused", signal.SIGINT)])
def test_rows_stream_to_disk_as_repr_and_an_interrupted_run_keeps_them(tmp_path, growth, mode,
                                                                       signum):
    path = growth_scenario(tmp_path, growth, mode=mode, stop=900.0, step=1.0e-4,
                           fused_solver="rk4")
    out = tmp_path / "out"
    case = out / "results" / "g"
    proc = start(["run", path, "-o", out, "--quiet", "--set",
                  "components.g.parameters.a=0.5"], tmp_path)

    def streamed() -> bool:
        return any(len(complete_lines(p.read_bytes())) > 2
                   for p in case.glob("results.csv.*.part"))
    wait_for(streamed, proc)
    # while it runs: the CSV so far (read first) is the text of the binary's first rows
    (csv_part,) = case.glob("results.csv.*.part")
    (bin_part,) = case.glob("results.bin.*.part")
    lines = complete_lines(csv_part.read_bytes())
    rows = np.fromfile(bin_part, dtype="<f8")
    rows = rows[:len(rows) // 5 * 5].reshape(-1, 5)
    assert lines[0] == old_csv(HEADER, [])
    assert b"".join(lines[1:]) == old_csv(HEADER, rows[:len(lines) - 1].tolist())[
        len(lines[0]):]
    code, text = interrupt(proc, signum)
    assert code == 1 and f"interrupted by {signum.name}" in text, text
    assert not (case / "results.csv").exists()
    rows = table(case, "results.incomplete")
    assert len(rows) >= len(lines) - 1
    assert (case / "results.incomplete.csv").read_bytes() == old_csv(HEADER, rows.tolist())


def test_fmu_integers_booleans_and_strings_are_written_as_before(tmp_path):
    fmu = T.builder(tmp_path / "fmus")("feedthrough", 2)
    data = {"name": "f",
            "components": {"f": {"fmu": str(fmu), "step": 0.1}},
            "stimuli": {"r": {"type": "ramp", "slope": 1.0}},
            "connections": [{"from": "r.y", "to": "f.Float64_in"},
                            {"from": "r.y", "to": "f.Int32_in"},
                            {"from": "r.y", "to": "f.Boolean_in"}],
            "experiment": {"stop": 2.0, "step": 0.1},
            "record": ["f.Float64_out", "f.Int32_out", "f.Boolean_out", "f.String_out"]}
    path = tmp_path / "f.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    code, text = cli("run", path, "-o", tmp_path / "out", "--quiet")
    assert code == 0, text
    case = tmp_path / "out" / "results" / "f"
    rows = table(case, "results")
    t = rows[:, 0]
    assert np.array_equal(rows[:, 1], t)
    assert np.array_equal(rows[:, 2], [math.floor(v + 0.5) for v in t])  # half away from 0
    assert np.array_equal(rows[:, 3], (t != 0).astype(float))
    assert (case / "results.csv").read_bytes() == old_csv(
        ["time [s]", "f.Float64_out []", "f.Int32_out []", "f.Boolean_out []"], rows.tolist())
    expected = io.StringIO()
    csv.writer(expected, lineterminator="\n").writerows(
        [["time [s]", "f.String_out"]] + [[repr(v), "hello"] for v in t.tolist()])
    assert (case / "results.strings.csv").read_text() == expected.getvalue()


def test_write_result_csv_keeps_repr_of_special_and_of_any_double(tmp_path):
    special = [math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 2.2250738585072014e-308,
               1.7976931348623157e308, 1e16, 1e15 + 0.5, 1e-5, 1e-4, 0.1 + 0.2, 3.0,
               -123456789.0, 2.0 ** 60]
    powers = [10.0 ** k for k in range(-323, 309)] + [2.0 ** k for k in range(-1074, 1024)]
    rng = np.random.default_rng(21)
    any_bits = rng.integers(-2 ** 63, 2 ** 63 - 1, size=200_000, dtype=np.int64).view(float)
    values = np.concatenate([special, powers, np.nextafter(powers, 0.0), any_bits,
                             rng.standard_normal(50_000), np.round(rng.uniform(-9, 9, 50_000), 3)])
    result = Result(np.arange(len(values)) * 0.1, {"a,b": values, "c": -values},
                    {"a,b": "m", "c": None})
    path = write_result(result, tmp_path / "r.csv")
    header = ["time [s]", '"a,b [m]"', "c []"]  # a name with a comma quoted, as before
    assert path.read_bytes() == old_csv(header, np.column_stack([result.time, values, -values]))


def test_the_recorded_values_limit_is_1e8(tmp_path, growth):
    # 1.2e7 rows x 5 columns = 6e7 values: over the old limit (5e7 as Python lists), within
    # the new one (float64 blocks, 8 bytes a value); 2.4e8 stays refused
    path = growth_scenario(tmp_path, growth, stop=120.0)
    code, text = cli("check", path)
    assert code == 0, text
    code, text = cli("check", path, "--set", "experiment.stop=480")
    assert code == 2 and "2.4e+08 values" in text and "limit of 1e+08" in text, text
