"""Run an exported Co-Simulation FMU in FMPy and compare it with the symbolic block.

:func:`run_cs` steps the FMU on a uniform grid ``t_k = k * step`` in the order a Gauss-Seidel
master uses: set the inputs u(t_k), read the outputs at t_k, ``doStep(t_k, step)``. Inputs are
held over each step, which is what :func:`models.simulate.simulate` does with inputs that are
float-only callables, so :func:`compare` can put both side by side.
"""
from __future__ import annotations

import pathlib
import tempfile
from typing import Callable, Mapping

import numpy as np

from fmus.variables import structured_name
from models.block import Block
from models.simulate import simulate

InputFunction = Callable[[float], float]


def _open(fmu_path: pathlib.Path, unzip: str):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu_path))
    extract(str(fmu_path), unzipdir=unzip)
    cls = FMU2Slave if md.fmiVersion.startswith("2") else FMU3Slave
    token = md.guid if md.fmiVersion.startswith("2") else md.instantiationToken
    fmu = cls(guid=token, unzipDirectory=unzip,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="crosscheck")
    return md, fmu


def run_cs(fmu_path: str | pathlib.Path, stop_time: float, step: float,
           inputs: Mapping[str, InputFunction] | None = None,
           values: Mapping[str, float] | None = None,
           record: list[str] | None = None) -> dict[str, np.ndarray]:
    """Time series of the ``record`` variables (default: all but time) on the grid.

    ``values`` are set before initialization (parameters, state start values); ``inputs`` are
    functions of time, sampled at each t_k and held over the step. Names are block names.
    """
    with tempfile.TemporaryDirectory(prefix="smcosim-check-") as unzip:
        md, fmu = _open(pathlib.Path(fmu_path), unzip)
        fmi2 = md.fmiVersion.startswith("2")
        vr = {v.name: v.valueReference for v in md.modelVariables}

        def ref(name: str) -> int:
            return vr[structured_name(name)]

        names = record or [v.name for v in md.modelVariables
                           if v.causality != "independent" and not v.name.startswith("der(")]
        get = fmu.getReal if fmi2 else fmu.getFloat64
        put = fmu.setReal if fmi2 else fmu.setFloat64
        record_refs = [vr[n] for n in names]
        input_refs = [ref(n) for n in (inputs or {})]
        input_funcs = list((inputs or {}).values())
        n_steps = int(round(stop_time / step))
        out = np.empty((n_steps + 1, len(names)))
        fmu.instantiate()
        try:
            if fmi2:
                fmu.setupExperiment(startTime=0.0)
            if values:
                put([ref(n) for n in values], [float(v) for v in values.values()])
            fmu.enterInitializationMode() if fmi2 else fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
            for k in range(n_steps + 1):
                t = k * step
                if input_refs:
                    put(input_refs, [float(f(t)) for f in input_funcs])
                out[k] = get(record_refs)
                if k < n_steps:
                    fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            fmu.terminate()
        finally:
            fmu.freeInstance()
    return {n.strip("'"): out[:, i] for i, n in enumerate(names)}


def held_input(f: InputFunction) -> InputFunction:
    """``f`` made float-only, so that :func:`simulate` samples and holds it per output step
    (it calls an input with a CasADi symbol first, and ``float()`` of a symbol gives NaN)."""

    def sampled(t):
        if not isinstance(t, (int, float, np.floating)):
            raise TypeError("sampled input")
        return float(f(float(t)))

    return sampled


def compare(block: Block, fmu_path: str | pathlib.Path, stop_time: float, step: float,
            inputs: Mapping[str, InputFunction] | None = None,
            parameters: Mapping[str, float] | None = None,
            start: Mapping[str, float] | None = None, rtol: float = 1e-12,
            atol: float = 1e-14) -> dict[str, float]:
    """Largest difference per signal between the FMU and :func:`simulate` (CVODES with
    ``rtol``/``atol``), relative to ``1 + max|signal|`` of the symbolic run (states, discrete
    states and outputs)."""
    held = {k: held_input(f) for k, f in (inputs or {}).items()}
    reference = simulate(block, stop_time, step, inputs=held, parameters=parameters,
                         start=start, rtol=rtol, atol=atol)
    names = block.names("states") + block.names("discrete_states") + block.names("outputs")
    values = {**(parameters or {}), **(start or {})}
    fmu = run_cs(fmu_path, stop_time, step, inputs=inputs, values=values,
                 record=[structured_name(n) for n in names])
    return {n: float(np.max(np.abs(fmu[n] - reference[n])) / (1.0 + np.max(np.abs(reference[n]))))
            for n in names}

