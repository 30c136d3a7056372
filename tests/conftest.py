"""Shared fixtures: paths to the repository's data and to the optional third-party clips."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_MOCAP = REPO.parent / "shared" / "mocap"


@pytest.fixture(scope="session")
def shared_mocap() -> Path:
    """The folder of real third-party clips; tests that need it skip where a clone does not have it."""
    if not SHARED_MOCAP.is_dir():
        pytest.skip(f"third-party clips not found at {SHARED_MOCAP} (only development machines have them)")
    return SHARED_MOCAP
