"""Shared fixtures: the folder of real meshes (skip when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MESHES = Path(os.environ.get("METRICCOARSEN_MESHES", ROOT.parent / "shared" / "meshes"))


def shared_mesh(rel: str) -> Path:
    """Path of a real mesh under ../shared/meshes, or skip the test."""
    p = MESHES / rel
    if not p.exists():
        pytest.skip(f"real mesh {rel} not available (set METRICCOARSEN_MESHES)")
    return p


@pytest.fixture
def meshes_dir() -> Path:
    if not MESHES.is_dir():
        pytest.skip("../shared/meshes not available")
    return MESHES
