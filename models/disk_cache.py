"""Answers of pure functions kept on disk from one process to the next.

A process that asks only questions answered before then never imports the library that answers
them: pint takes about 1 s to import and 0.8 s to build its registry, a remembered answer a few
microseconds. The answers are a JSON file in the user's cache folder (:func:`cache_folder`),
named by a digest of the answering code (the source files given, and where and when the
libraries it calls were installed), so changing either starts a new file and an answer never
outlives the code that gave it. Values must survive JSON unchanged (strings, bools, floats: a
float's repr round-trips exactly; a top-level list comes back as the tuple it was).

Robust by construction: a missing, unreadable or corrupt file is an empty cache; a folder that
cannot be written is left alone (the answers are computed again by the next process); writers
replace the file atomically, so a reader never sees half a file.
"""
from __future__ import annotations

import atexit
import functools
import hashlib
import importlib.util
import json
import os
import pathlib
from typing import Any, Callable, Sequence

#: environment variable naming the cache folder; empty: no cache at all
CACHE_ENV = "SMCOSIM_CACHE_DIR"
#: answers kept per file at most (beyond: computed in every process, never written)
MAX_ANSWERS = 20000


def cache_folder() -> pathlib.Path | None:
    """The folder for smcosim's caches: ``$SMCOSIM_CACHE_DIR`` (empty: None, no caching),
    else ``$XDG_CACHE_HOME/smcosim``, else ``~/.cache/smcosim`` (None without a home)."""
    given = os.environ.get(CACHE_ENV)
    if given is not None:
        return pathlib.Path(given) if given else None
    base = pathlib.Path(os.environ.get("XDG_CACHE_HOME")
                        or os.path.join(os.path.expanduser("~"), ".cache"))
    return base / "smcosim" if base.is_absolute() else None  # "~" unresolved: no cache


def _digest(sources: Sequence[str], libraries: Sequence[str]) -> str:
    """A digest of the source files' bytes (this module's too: it encodes the answers) and of
    where and when each library was installed."""
    h = hashlib.sha256()
    for source in (__file__, *sources):
        h.update(pathlib.Path(source).read_bytes())
    for library in libraries:
        spec = importlib.util.find_spec(library)  # finds it without importing it
        origin = spec.origin if spec is not None and spec.origin else ""
        stat = os.stat(origin) if origin else None
        h.update(f"{library}={origin}:{stat.st_mtime_ns if stat else 0}:"
                 f"{stat.st_size if stat else 0}".encode())
    return h.hexdigest()[:16]


class AnswerCache:
    """The remembered answers of one module's functions (see :meth:`remember`)."""

    def __init__(self, name: str, sources: Sequence[str], libraries: Sequence[str] = ()):
        self.name, self.sources, self.libraries = name, tuple(sources), tuple(libraries)
        self._answers: dict[str, list] | None = None  # read on first use
        self._dirty = False

    @functools.cached_property
    def path(self) -> pathlib.Path | None:
        """The answers' file (None when caching is off)."""
        folder = cache_folder()
        if folder is None:
            return None
        return folder / f"{self.name}-{_digest(self.sources, self.libraries)}.json"

    def _read(self) -> dict[str, list]:
        """The answers in the file; none when it is missing, unreadable or corrupt."""
        try:
            loaded = json.loads(self.path.read_text(encoding="utf-8")) if self.path else {}
        except (OSError, ValueError):
            return {}
        return loaded if isinstance(loaded, dict) else {}

    def _load(self) -> dict[str, list]:
        if self._answers is None:
            self._answers = self._read()
        return self._answers

    def remember(self, kind: str, error: type[Exception]) -> Callable[[Callable], Callable]:
        """Decorator: the function's answers for string arguments are remembered on disk,
        its ``error`` exceptions as their message (raised again as ``error(message)``).
        Other arguments (not strings) are passed to the function each time."""
        def decorate(function: Callable) -> Callable:
            @functools.wraps(function)
            def remembered(*args: Any) -> Any:
                if not all(isinstance(a, str) for a in args):
                    return function(*args)
                answers = self._load()
                key = "\x1f".join((kind,) + args)
                known = answers.get(key)
                if not (isinstance(known, list) and len(known) == 2):
                    try:
                        known = ["value", function(*args)]
                    except error as exc:
                        known = ["error", str(exc)]
                    self._add(key, known)
                outcome, value = known
                if outcome == "error":
                    raise error(value)
                return tuple(value) if isinstance(value, list) else value
            return remembered
        return decorate

    def recall(self, key: str) -> Any:
        """The value kept under ``key`` (:meth:`keep`), None when there is none."""
        known = self._load().get(key)
        ok = isinstance(known, list) and len(known) == 2 and known[0] == "value"
        return known[1] if ok else None

    def keep(self, key: str, value: Any) -> None:
        """Keep ``value`` (JSON) under ``key`` for the next processes."""
        self._load()
        self._add(key, ["value", value])

    def _add(self, key: str, answer: list) -> None:
        if self.path is None or len(self._answers) >= MAX_ANSWERS:
            return
        self._answers[key] = answer
        if not self._dirty:
            self._dirty = True
            atexit.register(self.save)

    def save(self) -> None:
        """Add the new answers to the file's (another process may have written some since it
        was read) and replace it atomically; a failure is silent."""
        if not self._dirty or self.path is None:
            return
        self._dirty = False
        answers = {**self._read(), **self._answers}
        temporary = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            temporary.write_text(json.dumps(answers), encoding="utf-8")
            os.replace(temporary, self.path)
        except OSError:  # read-only or full: the next process computes them again
            pass
        finally:  # left only when writing or renaming it failed (or was interrupted)
            try:
                temporary.unlink(missing_ok=True)
            except OSError:
                pass
