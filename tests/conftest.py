"""Fixtures: where the shared benchmark maps are."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "benchmarks"


@pytest.fixture(scope="session")
def shared_benchmarks() -> Path:
    """The shared benchmark maps. Missing maps fail the tests under CI (CI=true), where they must be
    there, and skip them elsewhere, with the reason either way."""
    if not SHARED.exists():
        message = f"shared benchmark maps not found at {SHARED}"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(message + " (CI=true: the map tests must run here)")
        pytest.skip(message)
    return SHARED


# The suite is deterministic by default, so CI passes or fails the same way every run; search new random
# examples with `pytest --hypothesis-profile=explore` (it passes too: benchmarks/README.md, the fit's own
# property bound, says why the fit property's bound is what it is).
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("repeatable")
