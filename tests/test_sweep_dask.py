"""Sweeps on a Dask distributed cluster (a LocalCluster) give the same table as the local run."""
from __future__ import annotations

import importlib
import json

import pytest

from orchestrator import api, sweep as S
from orchestrator.scenarios.schema import load_scenario

distributed = importlib.import_module("distributed")

# Table 6.1 reduced to two controllers at 2 % slip and a 1 s run, swept over the look-ahead
TABLE_6_1_SMALL = {
    "experiment.stop": 1.0,
    "matrix.rows": {"Hyper SMC": {"components.controller.level": "smc_hyper"},
                    "Proportional": {"components.controller.level": "p",
                                     "components.controller.parameters":
                                         {"V": 0.8, "k1": 5.0, "k2": 5.0}}},
    "matrix.columns": {"2%": {"components.vehicle.start.slip_R": 0.02},
                       "4%": {"components.vehicle.start.slip_R": 0.04}},
    "matrix.skip": [], "matrix.thesis": {},
}
LOOKAHEAD = {"components.path.parameters.lookahead": [0.75, 1.0]}


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local


def test_table_6_1_on_dask_equals_the_local_run(cluster, repo_root, tmp_path):
    scenario = repo_root / "scenarios" / "tagv_table_6_1.yaml"
    local = api.sweep(scenario, grid=LOOKAHEAD, overrides=TABLE_6_1_SMALL,
                      output=tmp_path / "local")
    remote = api.sweep(scenario, grid=LOOKAHEAD, overrides=TABLE_6_1_SMALL,
                       scheduler=cluster.scheduler_address, output=tmp_path / "dask")
    assert len(local) == 2 * 4 and set(local["status"]) == {"done"}
    assert local.equals(remote)
    assert local.attrs["units"] == remote.attrs["units"]
    assert local.attrs["units"]["tracking_error_mm"] == "mm"
    # the swept value reached the runs: errors differ between look-aheads for every case
    by_case = local.groupby("case")["tracking_error_mm"].nunique()
    assert (by_case == 2).all()


def test_interrupted_dask_sweep_resumes_with_only_the_missing_points(cluster, repo_root,
                                                                     tmp_path):
    scenario, _, folder = load_scenario(repo_root / "scenarios" / "motor_step.yaml",
                                        ["experiment.stop=0.1"])
    spec = S.SweepSpec.from_texts(["components.motor.parameters.b=0.01,0.02,0.03"])
    out = tmp_path / "sweep"

    def stop_after_first(record):
        raise KeyboardInterrupt

    with pytest.raises(S.SweepInterrupted, match="after 1 of 3 points"):
        S.run_sweep(scenario, folder, spec, out, scheduler=cluster.scheduler_address,
                    on_point=stop_after_first, plots=False)
    first = {p.name: json.loads(p.read_text()) for p in (out / "points").glob("*.json")}
    assert len(first) == 1
    resumed = S.run_sweep(scenario, folder, spec, out, scheduler=cluster.scheduler_address,
                          plots=False)
    assert (resumed.ran, resumed.reused) == (2, 1)
    for name, record in first.items():
        assert json.loads((out / "points" / name).read_text()) == record
    local = S.run_sweep(scenario, folder, spec, tmp_path / "local", plots=False)
    assert resumed.table.to_dataframe().equals(local.table.to_dataframe())  # NaN-aware
