"""Benchmark 6: the cost of recording (issue 21: at most 0.1 us per recorded value).

* per value: the recorder (:class:`orchestrator.output.recording.Recorder`) with an output
  folder fed 100 000 rows of 6 random values + time, as the native loop does (blocks of 4096
  rows, ``write_rows``) and as the Python paths do (one row per ``write``), closed (all files
  written): wall time / recorded values;
* reference, in the same run: the text of the same rows made the old way (``repr`` of every
  value, one line per row, as the recorder before issue 21), written to a file;
* end to end: a CS FMU (the exported lag) run 100 000 steps of 1 ms by the native C loop into
  an output folder, recorded at every step and at 101 instants only.

Runs on the recorder before and after issue 21 alike (only ``write``/``write_rows``/``close``).
"""
from __future__ import annotations

import pathlib
import tempfile
import time

import numpy as np

from benchmarks.common import exported_fmu, lag_block, timed
from fmus.wrapper_config import SolverSettings
from orchestrator.output.recording import Recorder
from orchestrator.system import System

ROWS, SIGNALS, CHUNK, REPEATS = 100_000, 6, 4096, 3
STEP, STEPS = 1e-3, 100_000


def _record(rows: np.ndarray, folder: str, blocks: bool) -> None:
    """``rows`` through a recorder into ``folder``, as blocks or one row at a time."""
    recorder = Recorder([f"s{j}" for j in range(SIGNALS)], ["1"] * SIGNALS, folder, {})
    if blocks:
        for first in range(0, len(rows), CHUNK):
            recorder.write_rows(rows[first:first + CHUNK])
    else:
        for row in rows:
            recorder.write(row[0], row[1:])
    recorder.close(True)


def _old_text(rows: np.ndarray, folder: str) -> None:
    """The CSV text of ``rows`` as the recorder made it before issue 21, into a file."""
    with open(pathlib.Path(folder) / "old.csv", "w") as fh:
        for row in rows.tolist():
            fh.write(",".join(repr(v) for v in row) + "\n")


def _us_per_value(fn, **kwargs) -> tuple[float, float]:
    """(wall, CPU) us per value of ``fn(rows, folder)``, the least of :data:`REPEATS` runs."""
    rng = np.random.default_rng(0)
    rows = np.column_stack([np.arange(ROWS) * STEP, rng.standard_normal((ROWS, SIGNALS))])
    wall, cpu = zip(*(_in_folder(fn, rows, **kwargs) for _ in range(REPEATS)))
    return min(wall) / rows.size * 1e6, min(cpu) / rows.size * 1e6


def _in_folder(fn, *args, **kwargs) -> tuple[float, float]:
    """(wall, CPU) time in s of ``fn(*args, folder, **kwargs)`` into a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="bench-recording-") as folder:
        cpu = time.process_time()
        wall, _ = timed(fn, *args, folder, **kwargs)
        return wall, time.process_time() - cpu


def _fmu_run_s(record_interval: float | None) -> float:
    system = System("lag_cs")
    system.add_fmu("lag", str(exported_fmu(lag_block(), "lag_rk4",
                                           SolverSettings(method="rk4", rk4_substep=STEP))),
                   step=STEP)
    return min(_in_folder(lambda folder: system.run(STEPS * STEP, output_dir=folder,
                                                    record_interval=record_interval,
                                                    progress=False))[0]
               for _ in range(REPEATS))


def run() -> dict:
    every, sparse = _fmu_run_s(None), _fmu_run_s(STEPS * STEP / 100)
    out = {"rows": ROWS, "values_per_row": 1 + SIGNALS, "fmu_steps": STEPS,
           "fmu_run_every_step_s": every, "fmu_run_101_rows_s": sparse,
           "fmu_recording_us_per_row": (every - sparse) / STEPS * 1e6}
    for key, fn, kwargs in (("blocks", _record, {"blocks": True}),
                            ("rows", _record, {"blocks": False}),
                            ("old_repr_text", _old_text, {})):
        out[f"us_per_value_{key}"], out[f"us_per_value_{key}_cpu"] = _us_per_value(fn, **kwargs)
    return out


def markdown(r: dict) -> list[str]:
    """The section of benchmarks/results.md."""
    head = ["## 6. Recording (output folder: CSV, binary, metadata)", ""]
    if "error" in r:
        return head + [f"Not measured: {r['error']}", ""]
    return head + [
        f"{r['rows']} rows of {r['values_per_row']} values, the least of {REPEATS} runs.", "",
        "| path | us per recorded value (wall) | (CPU) |", "|---|---|---|",
        *[f"| {label} | {r[f'us_per_value_{key}']:.4f} | {r[f'us_per_value_{key}_cpu']:.4f} |"
          for key, label in (("blocks", "recorder, blocks (native loop, compiled mode)"),
                             ("rows", "recorder, single rows (Python paths)"),
                             ("old_repr_text", "reference: the CSV text by repr, row by row "
                                               "(the recorder before issue 21)"))], "",
        f"CS FMU, {r['fmu_steps']} steps by the native loop: {r['fmu_run_every_step_s']:.3f} s "
        f"recorded at every step, {r['fmu_run_101_rows_s']:.3f} s at 101 instants "
        f"({r['fmu_recording_us_per_row']:.2f} us per recorded row).", ""]
