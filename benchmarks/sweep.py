"""Benchmark 3: a 64-point sweep of scenarios/tagv_table_6_1.yaml on 1 and 2 worker processes.

Reduced, as stated in the results: each point runs the Hyper SMC row of the table (its four
slip cases, 0/2/3/4 %) for the full 25 s instead of all 15 cases; the 64 points are 8 drive frictions
(``motor_R.parameters.b``) x 8 look-ahead distances (``path.parameters.lookahead``). The
scenario's mode (compiled) is kept. Throughput = points / wall time of the whole sweep
(``orchestrator.api.sweep``, including the start of the worker processes).
"""
from __future__ import annotations

import os

import numpy as np

from benchmarks.common import ROOT, timed
from orchestrator import api

STOP = 25.0
ONE_CASE = {
    "experiment.stop": STOP,
    "matrix.rows": {"Hyper SMC": {
        "components.controller.level": "smc_hyper",
        "components.controller.parameters": {"V": 0.8, "lambda1": 2.0, "lambda2": 20.0,
                                             "eta1": 5.0, "eta2": 5.0, "phi": 0.1}}},
    "matrix.columns": {f"{k}%": {"components.vehicle.start.slip_R": k / 100}
                       for k in (0, 2, 3, 4)},
    "matrix.skip": [],
    "matrix.thesis": {},
}
GRID = {"components.motor_R.parameters.b": list(np.linspace(2e-4, 6e-4, 8)),
        "components.path.parameters.lookahead": list(np.linspace(0.5, 1.0, 8))}


def run() -> dict:
    out: dict = {"points": 64, "cases_per_point": 4, "stop_s": STOP,
                 "load_average_before": list(os.getloadavg()),
                 "reduction": "the Hyper SMC row (4 slip cases) per point instead of the 15 "
                              "cases of the table"}
    walls = {}
    for workers in (1, 2):
        wall, table = timed(api.sweep, ROOT / "scenarios" / "tagv_table_6_1.yaml",
                            grid={k: [float(v) for v in vs] for k, vs in GRID.items()},
                            overrides=ONE_CASE, workers=workers)
        done = int((table["status"] == "done").sum())
        walls[workers] = wall
        out[f"wall_s_{workers}_worker{'s' if workers > 1 else ''}"] = wall
        out[f"points_done_{workers}"] = done
    out["speedup_2_workers"] = walls[1] / walls[2]
    return out
