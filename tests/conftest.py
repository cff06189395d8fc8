"""Shared pytest fixtures."""
from __future__ import annotations

import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> pathlib.Path:
    """The repository root (where scenarios/ lives)."""
    return ROOT


# Property-based tests draw the same examples on every machine and run (CI sees what we saw).
from hypothesis import settings  # noqa: E402

settings.register_profile("smcosim", derandomize=True, database=None)
settings.load_profile("smcosim")
