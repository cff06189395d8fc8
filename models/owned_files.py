"""Which files of an output folder are smcosim's own, and writing them there atomically.

A folder smcosim writes into under its lock (:class:`orchestrator.output.outputs.OutputLock`)
gets a manifest ``.smcosim-files.json``: the relative path, size and modification time (ns)
of every file smcosim put there. Only those files are ever replaced or removed:

* :func:`written` gives a temporary name (``NAME.<pid>-<random>.part``) for a file; when the
  writing succeeds the file is put in place by :func:`place`, else the temporary file is
  removed (nothing ``*.part`` is left, also on a full disk).
* :func:`place` refuses (:class:`InputError`, exit code 2) to replace a file that is not
  smcosim's - one the manifest does not list, or one changed since (size or mtime differ):
  the user's - and records the new file in the manifest, saved atomically at once or, while
  many files come (a sweep's points), every :data:`SAVE_INTERVAL` s or so and when the
  folder is released. A run killed half-way leaves a manifest naming what it wrote (but the
  last fraction of a second: those files then count as the user's, never removed).
* :meth:`Manifest.remove_own` removes smcosim's earlier files that are unchanged, and the
  folders left empty by that; everything else in the folder stays.

A folder is held (:func:`hold`) by the outermost lock of this process around it: a case
folder ``DIR/results/<case>/`` of a run into ``DIR`` is listed in ``DIR``'s manifest.
"""
from __future__ import annotations

import contextlib
import json
import os
import pathlib
import sys
import threading
import time
import uuid
from typing import Collection, Iterable, Iterator

from models.errors import InputError

MANIFEST = ".smcosim-files.json"
#: names smcosim keeps in every folder it holds (lock and manifest), never listed
BOOKKEEPING = (".smcosim.lock", MANIFEST)
#: seconds between saves of a manifest while files are recorded (and at the folder's release)
SAVE_INTERVAL = 0.5

_HELD: list["Manifest"] = []  # folders held by this process, outermost first
_GUARD = threading.Lock()
os.register_at_fork(after_in_child=_HELD.clear)  # a forked worker holds nothing of these


def temporary_name(path: pathlib.Path) -> pathlib.Path:
    """A unique temporary name in the folder of ``path``, ending in ``.part``."""
    return path.with_name(f"{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.part")


def _stamp(path: pathlib.Path) -> list[int] | None:
    """[size, mtime in ns] of a file, None when there is none."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return [st.st_size, st.st_mtime_ns]


class Manifest:
    """The files smcosim wrote into ``folder`` (``folder/.smcosim-files.json``)."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = pathlib.Path(folder).resolve()
        self.path = self.folder / MANIFEST
        try:
            files = json.loads(self.path.read_text(encoding="utf-8")).get("files", {})
        except (OSError, ValueError, AttributeError):
            files = {}  # none yet (or unreadable): no file of the folder is taken for ours
        self.files: dict[str, list[int]] = {
            k: v for k, v in files.items() if isinstance(v, list) and len(v) == 2
            and not k.startswith("/") and ".." not in k.split("/")}  # inside the folder only
        self.disowned: set[str] = set()  # listed, changed since: the user's now
        self._next_save = 0.0  # time.monotonic() from which a record saves again
        self._dirty = False

    def relative(self, path: str | os.PathLike) -> str | None:
        """``path`` relative to the folder (POSIX), None when it lies outside."""
        full = pathlib.Path(os.path.abspath(path))
        parent = full.parent.resolve()
        try:
            return (parent / full.name).relative_to(self.folder).as_posix()
        except ValueError:
            return None

    def own(self, rel: str) -> bool:
        """True when ``rel`` is listed and unchanged since smcosim wrote it."""
        return rel in self.files and _stamp(self.folder / rel) == self.files[rel]

    def claim(self, path: str | os.PathLike) -> None:
        """InputError when a file is at ``path`` that is not smcosim's own (it would be
        replaced)."""
        rel = self.relative(path)
        if rel is None or not os.path.lexists(self.folder / rel) or self.own(rel):
            return
        why = "changed since smcosim wrote it" if rel in self.files or rel in self.disowned \
            else "not written by smcosim"
        raise InputError(f"{self.folder / rel}: {why}; smcosim replaces only its own files - "
                         f"move it away or choose another output folder")

    def adopt(self, path: str | os.PathLike) -> None:
        """Take the file at ``path`` back as smcosim's own if the manifest lists it, changed or
        not: bookkeeping smcosim reads and rewrites itself (a damaged sweep point record is
        rerun and written again). A file the manifest does not list stays the user's."""
        rel = self.relative(path)
        stamp = _stamp(self.folder / rel) if rel is not None else None
        if stamp is not None and (rel in self.files or rel in self.disowned):
            self.files[rel] = stamp
            self.disowned.discard(rel)

    def record(self, path: str | os.PathLike) -> None:
        """List the file at ``path`` as smcosim's own (the manifest is saved)."""
        rel = self.relative(path)
        stamp = _stamp(self.folder / rel) if rel is not None else None
        if stamp is not None:
            self.files[rel] = stamp
            self._dirty = True
            if time.monotonic() >= self._next_save:  # many small files (a sweep's points):
                self.save()  # not one rewrite of the whole list per file

    def remove_own(self, folder: str | os.PathLike, names: Collection[str] | None = None
                   ) -> tuple[list[str], list[str]]:
        """Remove smcosim's earlier files in ``folder`` and below (only those directly in it
        named ``names`` when given) that are unchanged, and the folders left empty by that;
        returns (removed, kept: changed since), paths relative to the manifest's folder."""
        base = self.relative(pathlib.Path(folder) / MANIFEST)
        top = pathlib.PurePosixPath(base).parent if base is not None else None
        removed, kept = [], []
        for rel in sorted(self.files):
            path = pathlib.PurePosixPath(rel)
            if top is None or not (path.parent == top if names is not None else
                                   top == pathlib.PurePosixPath(".") or top in path.parents):
                continue
            if names is not None and path.name not in names:
                continue
            if self.own(rel):
                (self.folder / rel).unlink()
                removed.append(rel)
            elif os.path.lexists(self.folder / rel):
                kept.append(rel)
                self.disowned.add(rel)
            del self.files[rel]
        for rel in removed:
            self._remove_empty(pathlib.PurePosixPath(rel).parent)
        self.save()
        return removed, kept

    def _remove_empty(self, rel: pathlib.PurePosixPath) -> None:
        """Remove folder ``rel`` and its parents below the folder while they hold nothing
        but smcosim's lock and manifest."""
        while rel.parts:
            folder = self.folder / rel
            try:
                if set(os.listdir(folder)) - set(BOOKKEEPING):
                    return
                for name in BOOKKEEPING:
                    (folder / name).unlink(missing_ok=True)
                folder.rmdir()
            except OSError:
                return
            rel = rel.parent

    def save(self) -> None:
        """Write the manifest atomically."""
        started = time.monotonic()
        tmp = temporary_name(self.path)
        try:
            tmp.write_text(json.dumps({"files": self.files}, sort_keys=True),
                           encoding="utf-8")
            os.replace(tmp, self.path)
        finally:
            tmp.unlink(missing_ok=True)
        now = time.monotonic()  # a large manifest: saved at most ~5 % of the time
        self._next_save, self._dirty = now + max(SAVE_INTERVAL, 20 * (now - started)), False

    def flush(self) -> None:
        """Save the manifest if a file was recorded since the last save."""
        if self._dirty:
            self.save()


def hold(folder: str | os.PathLike) -> Manifest:
    """The manifest that lists files written into ``folder``: the one of an enclosing folder
    this process already holds, else ``folder``'s own (held until :func:`release`)."""
    with _GUARD:
        enclosing = _enclosing(pathlib.Path(folder) / MANIFEST)
        manifest = enclosing or Manifest(folder)
        _HELD.append(manifest)
        return manifest


def release(manifest: Manifest) -> None:
    """End one :func:`hold` of ``manifest``."""
    manifest.flush()
    with _GUARD:
        for k in range(len(_HELD) - 1, -1, -1):
            if _HELD[k] is manifest:
                del _HELD[k]
                return


def _enclosing(path: str | os.PathLike) -> Manifest | None:
    """The outermost held manifest whose folder holds ``path``."""
    return next((m for m in _HELD if m.relative(path) is not None), None)


def held(path: str | os.PathLike) -> Manifest | None:
    """The manifest that would list a file written at ``path`` (None outside held folders)."""
    with _GUARD:
        return _enclosing(path)


def adopt(path: str | os.PathLike) -> None:
    """:meth:`Manifest.adopt` of the manifest listing ``path`` (nothing outside held
    folders)."""
    manifest = held(path)
    if manifest is not None:
        manifest.adopt(path)


def claim(paths: Iterable[str | os.PathLike]) -> None:
    """InputError when one of ``paths`` is a file that is not smcosim's own (see
    :meth:`Manifest.claim`); paths outside held folders are not checked."""
    for path in paths:
        manifest = held(path)
        if manifest is not None:
            manifest.claim(path)


def place(tmp: str | os.PathLike, path: str | os.PathLike) -> pathlib.Path:
    """Rename the finished temporary file ``tmp`` to ``path``, refusing to replace a file
    that is not smcosim's own, and list it in its folder's manifest."""
    manifest = held(path)
    if manifest is not None:
        manifest.claim(path)
    os.replace(tmp, path)
    if manifest is not None:
        manifest.record(path)
    return pathlib.Path(path)


@contextlib.contextmanager
def written(path: str | os.PathLike) -> Iterator[pathlib.Path]:
    """``with written(path) as tmp: <write tmp>`` - the file is placed (:func:`place`) when
    the block ends normally, the temporary file removed in every case. An OSError (a full
    disk) names ``path``."""
    path = pathlib.Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        place(tmp, path)
    except OSError as exc:
        raise naming(exc, path) from None
    finally:
        tmp.unlink(missing_ok=True)


def save_png(fig, path: str | os.PathLike, **options) -> pathlib.Path:
    """Save the matplotlib figure ``fig`` as PNG through :func:`written`; a pyplot figure is
    closed (a figure on its own canvas needs no closing, and pyplot is not imported for it)."""
    try:
        with written(path) as tmp:
            fig.savefig(tmp, format="png", **options)
    finally:
        pyplot = sys.modules.get("matplotlib.pyplot")
        if pyplot is not None:
            pyplot.close(fig)
    return pathlib.Path(path)


def naming(exc: OSError, path: str | os.PathLike) -> OSError:
    """``exc`` naming ``path`` as the file it concerns (a write error of an open file names
    none)."""
    if exc.filename is None or str(exc.filename).endswith(".part"):
        exc.filename = str(path)
    return exc


__all__ = ["MANIFEST", "Manifest", "hold", "release", "held", "adopt", "claim", "place",
           "written",
           "save_png", "temporary_name", "naming"]
