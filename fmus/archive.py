"""Checks of an FMU file before it is used: the archive's members are intact (before anything
is extracted) and the model description's inputs have distinct value references."""
from __future__ import annotations

import pathlib
import zipfile
import zlib

from models.errors import InputError


def check_members(path: pathlib.Path, zf: zipfile.ZipFile) -> None:
    """InputError naming the first member whose data are damaged (CRC-32 mismatch or a broken
    compressed stream); reads every member once."""
    try:
        bad = zf.testzip()
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:
        bad = f"? ({exc})"
    if bad is not None:
        zf.close()
        raise InputError(f"FMU '{path}': the archive member '{bad}' is damaged (its CRC-32 "
                         f"check failed); the FMU file is corrupt, export or download it again")


def check_value_references(path: pathlib.Path, model_description) -> None:
    """InputError when two inputs of the same type share a value reference: setting one would
    set the other, so one of them could never be given its value (FMPy model description).
    An FMI 3.0 ``<Alias>`` (FMPy's variable with ``alias`` set) is another name of the same
    variable, not a second input."""
    seen: dict[tuple[str, int], str] = {}
    for v in model_description.modelVariables:
        if v.causality != "input" or v.alias is not None:
            continue
        key = (v.type, int(v.valueReference))
        if key in seen:
            raise InputError(f"FMU '{path}': inputs '{seen[key]}' and '{v.name}' share the "
                             f"value reference {key[1]} ({v.type}) in modelDescription.xml; "
                             f"every input needs its own value reference")
        seen[key] = v.name
