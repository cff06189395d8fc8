"""Pack an FMU archive: modelDescription.xml, the binary and the C sources.

Layout::

    modelDescription.xml
    binaries/<platform>/<modelIdentifier>.so
    sources/*.c, *.h             (compile with the standard FMI headers of the importing tool)
    sources/buildDescription.xml (FMI 3.0)

The archive is written to a temporary name and renamed, so a file that exists is complete.
"""
from __future__ import annotations

import os
import pathlib
import tempfile
import zipfile

from models.owned_files import naming


def write_fmu(path: pathlib.Path, model_description: str, binary: pathlib.Path,
              platform_folder: str, model_identifier: str, sources: list[pathlib.Path],
              build_description: str | None = None) -> pathlib.Path:
    """Write the FMU archive ``path`` and return it."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", model_description)
            zf.write(binary, f"binaries/{platform_folder}/{model_identifier}{binary.suffix}")
            for source in sources:
                zf.write(source, f"sources/{source.name}")
            if build_description is not None:
                zf.writestr("sources/buildDescription.xml", build_description)
        umask = os.umask(0o022)  # mkstemp made it 0600: give it a normal file's mode
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:  # e.g. a full disk: named, nothing left behind
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise naming(exc, path) from None
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path
