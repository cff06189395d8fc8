"""Benchmark 6: the cost of recording (issue 21: at most 0.1 us per recorded value).

* per value: the recorder (:class:`orchestrator.output.recording.Recorder`) with an output
  folder fed 100 000 rows of 6 random values + time, as the native loop does (blocks of 4096
  rows, ``write_rows``) and as the Python paths do (one row per ``write``), closed (all files
  written): wall time / recorded values;
* end to end: a CS FMU (the exported lag) run 100 000 steps of 1 ms by the native C loop into
  an output folder, recorded at every step and at 101 instants only.

Runs on the recorder before and after issue 21 alike (only ``write``/``write_rows``/``close``).
"""
from __future__ import annotations

import tempfile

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


def _us_per_value(blocks: bool) -> float:
    rng = np.random.default_rng(0)
    rows = np.column_stack([np.arange(ROWS) * STEP, rng.standard_normal((ROWS, SIGNALS))])
    return min(_in_folder(_record, rows, blocks=blocks) for _ in range(REPEATS)) \
        / rows.size * 1e6


def _in_folder(fn, *args, **kwargs) -> float:
    """Wall time of ``fn(*args, folder, **kwargs)`` into a temporary folder (removed after)."""
    with tempfile.TemporaryDirectory(prefix="bench-recording-") as folder:
        return timed(fn, *args, folder, **kwargs)[0]


def _fmu_run_s(record_interval: float | None) -> float:
    system = System("lag_cs")
    system.add_fmu("lag", str(exported_fmu(lag_block(), "lag_rk4",
                                           SolverSettings(method="rk4", rk4_substep=STEP))),
                   step=STEP)
    return min(_in_folder(lambda folder: system.run(STEPS * STEP, output_dir=folder,
                                                    record_interval=record_interval,
                                                    progress=False))
               for _ in range(REPEATS))


def run() -> dict:
    every, sparse = _fmu_run_s(None), _fmu_run_s(STEPS * STEP / 100)
    return {"rows": ROWS, "values_per_row": 1 + SIGNALS,
            "us_per_value_blocks": _us_per_value(True),
            "us_per_value_rows": _us_per_value(False),
            "fmu_steps": STEPS,
            "fmu_run_every_step_s": every, "fmu_run_101_rows_s": sparse,
            "fmu_recording_us_per_row": (every - sparse) / STEPS * 1e6}


def markdown(r: dict) -> list[str]:
    """The section of benchmarks/results.md."""
    return ["## 6. Recording (output folder: CSV, binary, metadata)", "",
            f"{r['rows']} rows of {r['values_per_row']} values.", "",
            "| path | us per recorded value |", "|---|---|",
            f"| blocks (native loop, compiled mode) | {r['us_per_value_blocks']:.4f} |",
            f"| single rows (Python paths) | {r['us_per_value_rows']:.4f} |", "",
            f"CS FMU, {r['fmu_steps']} steps by the native loop: {r['fmu_run_every_step_s']:.3f}"
            f" s recorded at every step, {r['fmu_run_101_rows_s']:.3f} s at 101 instants "
            f"({r['fmu_recording_us_per_row']:.2f} us per recorded row).", ""]
