"""Fixtures: where the shared benchmark maps are."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "benchmarks"


@pytest.fixture(scope="session")
def shared_benchmarks() -> Path:
    if not SHARED.exists():
        pytest.skip(f"shared benchmark maps not found at {SHARED}")
    return SHARED
