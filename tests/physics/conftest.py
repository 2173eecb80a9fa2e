"""Shared fixtures of the physics correctness tests (tests/physics/).

The reference model (``reference_model.py`` next to this file) is imported as
``tests.physics.reference_model`` (pytest.ini puts the repository root on sys.path).
Reference runs are slow (seconds each), so the ones several tests share are computed once
per session and kept in memory; nothing is cached on disk.
"""

import functools

import pytest

from tests.physics import reference_model as rm


@functools.lru_cache(maxsize=None)
def reference_critical_speed(case: int, **overrides) -> float:
    """Critical speed [m/s] of Table II ``case`` from the reference's own linearisation."""
    result = rm.critical_speed(rm.case_params(case, **overrides))
    assert result is not None, f"reference: case {case} has no critical speed in 0.05..15 m/s"
    return result[0]


@pytest.fixture(scope="session")
def vcrit():
    """``vcrit(case, **overrides)`` -> the reference critical speed [m/s]."""
    return reference_critical_speed
