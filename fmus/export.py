"""Export a block as a self-contained FMU (FMI 2.0 / 3.0, Co-Simulation or Model Exchange).

Pipeline: CasADi C code of the block's functions (:mod:`fmus.codegen`) + the per-block
``model_config.h`` (:mod:`fmus.wrapper_config`) + our FMI wrapper (``fmus/templates``) ->
shared library by the system C compiler (:mod:`fmus.compile`) -> modelDescription.xml
(:mod:`fmus.model_description`) -> archive (:mod:`fmus.package`). The binary needs only libc
and libm at run time.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import json
import pathlib
import re
import shutil
import tempfile
import uuid
from typing import Mapping

import casadi as ca

from fmus import codegen, compile as cc, model_description, package, wrapper_config
from fmus.model_description import Experiment
from fmus.variables import variable_table
from fmus.wrapper_config import SolverSettings
from models.block import Block
from models.errors import InputError

TEMPLATES = pathlib.Path(__file__).parent / "templates"
_COMMON_SOURCES = ("fmu_core.h", "fmu_core.c")
_API_SOURCE = {2: "fmi2_api.c", 3: "fmi3_api.c"}


def model_identifier(block: Block) -> str:
    """C identifier and binary name of the FMU: ``<block>_<level>``."""
    return re.sub(r"\W", "_", f"{block.name}_{block.level}")


def default_experiment(block: Block) -> Experiment:
    """10 s with a 1 ms communication step (the sample period when that is not a multiple)."""
    step = 1e-3
    if block.is_sampled:
        ts = block.sample_period_value(block.parameter_vector())
        if abs(ts / step - round(ts / step)) > 1e-9 * ts / step:
            step = ts
    return Experiment(step_size=step)


def _configured(block: Block, parameters: Mapping[str, float] | None) -> Block:
    if not parameters:
        return block
    try:
        return block.with_values({k: float(v) for k, v in parameters.items()})
    except KeyError as exc:
        raise InputError(f"export of {block.name}/{block.level}: {exc.args[0]}; settable are "
                         f"the parameters {block.names('parameters')}, the states "
                         f"{block.names('states') + block.names('discrete_states')} and the "
                         f"inputs {block.names('inputs')}") from None
    except InputError as exc:  # out of the variable's physical range
        raise InputError(f"smcosim export: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"export of {block.name}/{block.level}: a value to set is not a "
                         f"number ({exc})") from None


def _generation_tool() -> str:
    try:
        version = importlib.metadata.version("smcosim")
    except importlib.metadata.PackageNotFoundError:
        version = "dev"
    return f"{model_description.TOOL} {version} (CasADi {ca.__version__})"


def _guid(block: Block, fmi_version: int, kind: str, solver: SolverSettings,
          files: list[pathlib.Path]) -> str:
    digest = hashlib.sha256(json.dumps(
        [block.describe(), fmi_version, kind, solver.__dict__], sort_keys=True,
        default=str).encode())
    for f in files:
        digest.update(f.read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"


def export_fmu(block: Block, path: str | pathlib.Path, fmi_version: int = 2, kind: str = "cs",
               parameters: Mapping[str, float] | None = None,
               solver: SolverSettings | None = None, experiment: Experiment | None = None,
               build_dir: str | pathlib.Path | None = None) -> pathlib.Path:
    """Export ``block`` to the FMU file ``path`` and return the path.

    ``parameters`` overrides parameter defaults and state / input start values by name (they
    stay tunable in the FMU). ``solver`` sets the internal integration of Co-Simulation FMUs,
    ``experiment`` the DefaultExperiment. ``build_dir`` keeps the generated sources (default: a
    temporary folder that is removed).
    """
    if fmi_version not in (2, 3):
        raise InputError(f"FMI version must be 2 or 3, got {fmi_version!r}")
    if kind not in ("cs", "me"):
        raise InputError(f"FMU kind must be 'cs' (Co-Simulation) or 'me' (Model Exchange), "
                         f"got {kind!r}")
    solver = solver or SolverSettings()
    if solver.method not in ("dopri5", "rk4"):
        raise InputError(f"solver method must be 'dopri5' or 'rk4', got {solver.method!r}")
    block = _configured(block, parameters)
    experiment = experiment or default_experiment(block)
    identifier = model_identifier(block)
    own_dir = build_dir is None
    work = pathlib.Path(tempfile.mkdtemp(prefix="smcosim-fmu-") if own_dir else build_dir)
    try:
        work.mkdir(parents=True, exist_ok=True)
        generated = codegen.generate(block, work)
        templates = [TEMPLATES / name for name in (*_COMMON_SOURCES, _API_SOURCE[fmi_version])]
        for t in templates:
            shutil.copyfile(t, work / t.name)
        guid = _guid(block, fmi_version, kind, solver, [generated.source, *templates])
        config = wrapper_config.write(
            work, wrapper_config.render(block, kind, guid, generated, solver))
        compiled = ["model.c", "fmu_core.c", _API_SOURCE[fmi_version]]
        binary = cc.compile_shared_library(
            [work / name for name in compiled], [work, cc.fmi_header_dir()],
            work / f"{identifier}{cc.shared_library_suffix()}")
        table = variable_table(block, kind)
        if fmi_version == 2:
            xml = model_description.fmi2(block, table, kind, identifier, guid, experiment,
                                         compiled, _generation_tool())
            build = None
        else:
            xml = model_description.fmi3(block, table, kind, identifier, guid, experiment,
                                         _generation_tool())
            build = model_description.build_description(identifier, compiled)
        sources = [generated.source, generated.header, config,
                   *(work / t.name for t in templates)]
        return package.write_fmu(pathlib.Path(path), xml, binary,
                                 cc.platform_folder(fmi_version), identifier, sources, build)
    finally:
        if own_dir:
            shutil.rmtree(work, ignore_errors=True)
