"""Shared fixtures: the folder of real meshes (skip when absent).

The test folders mirror the package (model/, volume/, surface/, io/, commands/,
compare/, multigrid/, adapters/ for the MeshLab and Blender adapters; blender/
runs in Blender's environment); test files are named for the module they test
and their names are unique across folders (pytest's default import mode).
Shared code: ``builders`` (test meshes), ``helpers`` (CLI runs, level checks),
``reference`` (reference forms the kernels are pinned against), importable
from any folder since pyproject puts tests/ on the path.
"""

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
