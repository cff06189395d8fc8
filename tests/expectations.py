"""Checks on a run's expectations (metrics.json ``expectations``)."""
from __future__ import annotations


def all_passed(expectations: list[dict]) -> bool:
    """True when the run checked at least one expectation and every one passed: ``all()`` of
    an empty list is True, so a scenario that lost its expectations would pass unseen."""
    return bool(expectations) and all(e["passed"] for e in expectations)
