"""Where results go: output folders taken under an exclusive lock, checked output file paths,
unique temporary names.

* :class:`OutputLock` - a run holds ``DIR/.smcosim.lock`` (``flock``, exclusive, released by
  the kernel when the process ends, even by SIGKILL) for as long as it writes into ``DIR``; a
  second run on the same folder stops at once with an :class:`InputError` (exit code 2).
* :func:`output_folder` / :func:`output_file` - the folder or file the user named with ``-o``
  is usable (not a file where a folder is wanted, not a folder where a file is wanted,
  writable), else an :class:`InputError` naming it.
* :func:`written` / :func:`temporary_name` (of :mod:`models.owned_files`) - files are
  written under ``NAME.<pid>-<random>.part`` next to the file they become and renamed: two
  writers never share a temporary file, and only smcosim's own files (those listed in the
  folder's manifest ``.smcosim-files.json``, unchanged since) are ever replaced or removed.
"""
from __future__ import annotations

import errno
import fcntl
import os
import pathlib

from models import owned_files
from models.errors import InputError
from models.owned_files import Manifest, temporary_name, written  # noqa: F401 - for writers

LOCK_NAME = ".smcosim.lock"


def output_folder(path: str | os.PathLike, option: str = "-o") -> pathlib.Path:
    """Create ``path`` as a folder (with parents); InputError when that is impossible."""
    path = pathlib.Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{option} {path}: a file of that name exists (or one of its parent "
                         f"folders is a file); expected an output folder") from None
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot create the output folder "
                         f"({exc.strerror or exc}); choose a writable folder") from None
    if not path.is_dir():
        raise InputError(f"{option} {path}: not a folder; expected an output folder")
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: the output folder is not writable; choose a "
                         f"writable folder")
    return path


def output_file(path: str | os.PathLike, option: str = "-o",
                suffix: str | None = None) -> pathlib.Path:
    """Check that ``path`` can be written as a file (its folder is created); InputError
    naming it otherwise. ``suffix`` (e.g. ".fmu") is what the message says is expected."""
    path = pathlib.Path(path)
    what = f"a {suffix} file" if suffix else "a file"
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; expected {what} name, e.g. "
                         f"{path / ('out' + (suffix or ''))}")
    output_folder(path.parent if str(path.parent) else ".", f"{option} {path}: folder")
    return path


class OutputLock:
    """Exclusive lock on an output folder for one run (a context manager).

    The folder is created first (:func:`output_folder`). Entering raises :class:`InputError`
    when another process holds the lock; the message names the folder and that process.
    While held, files written into the folder are listed in :attr:`manifest` (the folder's
    own, or the one of an enclosing folder this process holds).
    """

    def __init__(self, folder: str | os.PathLike, option: str = "-o"):
        self.folder = pathlib.Path(folder)
        self.option = option
        self._fd: int | None = None
        self.manifest: Manifest | None = None

    def __enter__(self) -> "OutputLock":
        output_folder(self.folder, self.option)
        path = self.folder / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InputError(f"{self.option} {self.folder}: cannot create the lock file "
                             f"{LOCK_NAME} ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise InputError(f"{self.option} {self.folder}: cannot lock the output folder "
                                 f"({exc.strerror or exc})") from None
            raise InputError(f"{self.option} {self.folder}: the output folder is in use by "
                             f"another smcosim run (process {holder}); wait for it to end or "
                             f"choose another output folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        self.manifest = owned_files.hold(self.folder)
        return self

    def __exit__(self, *exc_info) -> None:
        if self.manifest is not None:
            owned_files.release(self.manifest)
            self.manifest = None
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock; the file stays (no unlink race)
            self._fd = None
