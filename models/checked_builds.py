"""Which block builds passed their unit check (:mod:`models.unit_check`), so that a build of
the same equations is not checked again: the check of a sampled path's 10^4 nodes takes a
second, a run builds its blocks several times, and the check needs pint (~1 s to import).

Kept in this process for any block, and across processes for the built-in blocks, whose
equations are this package's code: remembered on disk (:mod:`models.disk_cache`) under a digest
of the package's source files and of the pint and CasADi installs.
"""
from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import pathlib
from typing import Hashable, Iterator

from models.disk_cache import AnswerCache

_PASSED = AnswerCache("unit_checks", libraries=["pint", "casadi"], sources=sorted(
    str(p) for p in pathlib.Path(__file__).resolve().parent.rglob("*.py")))
#: keys of the builds checked in this process (:func:`once`)
_CHECKED: set[Hashable] = set()
_SKIP = contextvars.ContextVar("skip_unit_checks", default=False)


@functools.lru_cache(maxsize=None)
def _file_digest(path: str) -> str:
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()[:16]


@contextlib.contextmanager
def once(key: Hashable, remembered: str | None = None,
         source: str | None = None) -> Iterator[None]:
    """Blocks built inside are unit-checked unless a build of the same ``key`` (a block,
    level and options: the same equations) passed before in this process or, when
    ``remembered`` names the build (built-in blocks only), in an earlier process; ``source``
    is the file outside this package whose code makes the equations (its digest is part of
    the name)."""
    if remembered is not None and source is not None:
        remembered = f"{remembered}@{_file_digest(source)}"
    skip = key in _CHECKED or remembered is not None and _PASSED.recall(remembered) is True
    token = _SKIP.set(skip)
    try:
        yield
    finally:
        _SKIP.reset(token)
    _CHECKED.add(key)  # reached when the build passed
    if remembered is not None and not skip:
        _PASSED.keep(remembered, True)


def wanted() -> bool:
    """False inside :func:`once` of a build checked before."""
    return not _SKIP.get()
