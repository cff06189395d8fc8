"""Benchmark 4: FMU export time per block (CasADi code generation + C compile + packaging).

Every (block, level) of the registry exported as an FMI 2.0 Co-Simulation FMU; the time is the
wall time of :func:`fmus.export.export_fmu` (code generation, compile with the system C
compiler, modelDescription.xml, zip).
"""
from __future__ import annotations

import statistics
import tempfile

from benchmarks.common import timed
from fmus.export import export_fmu
from models import registry


def run() -> dict:
    per_block = {}
    with tempfile.TemporaryDirectory(prefix="smcosim-bench-export-") as tmp:
        for name, level in registry.catalogue():
            block = registry.create(name, level)
            wall, _ = timed(export_fmu, block, f"{tmp}/{name}_{level}.fmu")
            per_block[f"{name}/{level}"] = wall
    return {"per_block_s": per_block, "median_s": statistics.median(per_block.values()),
            "max_s": max(per_block.values()), "blocks": len(per_block)}
