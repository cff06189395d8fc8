"""Benchmark 2: the TAGV closed loop of scenarios/tagv_circle.yaml (25 s, 1 ms steps).

Real-time factor = simulated time / wall time of the run (components built and loaded
beforehand; the JIT's one-off compile excluded, its time listed). Variants:

* fmu: every component an exported FMI 2.0 CS FMU, stepped by the master (its C loop);
* fmu_reference: the same with the Python reference loop (shorter stop time, stated);
* symbolic: every component a symbolic block, stepped by the master (shorter stop time);
* compiled: the whole system as one CasADi step function (CasADi virtual machine);
* fused: the same function generated as C, compiled and loaded (``jit=True``) - the fused
  monolithic CasADi system this benchmark reports as ``realtime_factor_fused``;
* fused_cvodes: the continuous fused model integrated by CVODES (mode: fused).
"""
from __future__ import annotations

import copy

import yaml

from benchmarks.common import BUILD, ROOT, timed
from fmus.export import export_fmu
from models import registry
from orchestrator.build import build_system, recorded_signals
from orchestrator.compiled import CompiledSystem
from orchestrator.scenario import Scenario

STOP, SHORT = 25.0, 2.0  # s; SHORT for the Python reference masters


def _scenario() -> dict:
    return yaml.safe_load((ROOT / "scenarios" / "tagv_circle.yaml").read_text())


def fmu_scenario(data: dict) -> dict:
    """The scenario with every component replaced by its exported FMU (built in build/)."""
    data = copy.deepcopy(data)
    folder = BUILD / "tagv_fmus"
    folder.mkdir(parents=True, exist_ok=True)
    for comp in data["components"].values():
        path = folder / f"{comp['block']}_{comp['level']}.fmu"
        if not path.is_file():
            export_fmu(registry.create(comp["block"], comp["level"]), path)
        comp["fmu"] = str(path)
        del comp["block"], comp["level"]
    data["experiment"]["mode"] = "cosim"
    return data


def _master(data: dict, stop: float, fast: bool | None) -> float:
    scenario = Scenario.model_validate(data)
    system = build_system(scenario)
    result = system.run(stop, algorithm="jacobi", record=recorded_signals(scenario, system),
                        record_interval=0.01, progress=False, fast=fast)
    return stop / result.metadata["stepping_wall_time"]


def _compiled(data: dict, jit: bool) -> tuple[float, float]:
    """(real-time factor, one-off compile time in s)."""
    scenario = Scenario.model_validate(data)
    system = build_system(scenario)
    signals = recorded_signals(scenario, system)
    compiled = CompiledSystem(system, 1e-3, 0.01, jit=jit)
    first, _ = timed(compiled.simulate, STOP, 0.01, signals)  # builds (and compiles) once
    runs = [timed(compiled.simulate, STOP, 0.01, signals)[0] for _ in range(7)]
    return STOP / min(runs), first - min(runs)


def _fused_cvodes(data: dict) -> float:
    scenario = Scenario.model_validate(data)
    system = build_system(scenario)
    fused = system.fuse()
    wall, _ = timed(fused.simulate, STOP, 0.01, signals=recorded_signals(scenario, system))
    return STOP / wall


def run() -> dict:
    data = _scenario()
    out: dict = {"stop_s": STOP, "step_s": 1e-3, "reference_stop_s": SHORT}
    fmus = fmu_scenario(data)
    out["realtime_factor_fmu"] = _master(fmus, STOP, None)
    out["realtime_factor_fmu_reference"] = _master(fmus, SHORT, False)
    out["realtime_factor_symbolic"] = _master(data, SHORT, None)
    out["realtime_factor_compiled"], _ = _compiled(data, jit=False)
    out["realtime_factor_fused"], out["jit_compile_s"] = _compiled(data, jit=True)
    out["wall_ms_fused"] = STOP / out["realtime_factor_fused"] * 1e3
    try:
        out["realtime_factor_fused_cvodes"] = _fused_cvodes(data)
    except Exception as exc:  # CVODES on the switching loop: report, do not stop the bench
        out["fused_cvodes_error"] = f"{type(exc).__name__}: {exc}"
    return out
