"""metriccoarsen: metric-based coarsening of 2D and 3D hybrid meshes.

>>> import metriccoarsen as mc
>>> mesh = mc.read("wing.su2")                       # doctest: +SKIP
>>> result = mc.coarsen(mesh, levels=2)              # doctest: +SKIP
>>> mc.write(result.meshes[-1], "wing_coarse.su2")   # doctest: +SKIP
"""

from __future__ import annotations

from .model.errors import (
    CoarseningError,
    InputError,
    InvalidMeshError,
    MeshFormatError,
    MetricCoarsenError,
    ParameterError,
    UnsupportedFormatError,
)
from .io import read, write
from .model.mesh import CellBlock, HybridMesh, Zone

__version__ = "0.1.0"

__all__ = [
    "CellBlock",
    "HybridMesh",
    "Zone",
    "read",
    "write",
    "info",
    "coarsen",
    "MetricCoarsenError",
    "InputError",
    "InvalidMeshError",
    "MeshFormatError",
    "ParameterError",
    "UnsupportedFormatError",
    "CoarseningError",
]


def info(mesh, *, format: str | None = None) -> dict:
    """The ``info --json`` dictionary of a mesh (see CONTRACT.md)."""
    from .volume.report import mesh_info

    return mesh_info(mesh, format=format)


def coarsen(mesh, **options):
    """Coarsen ``mesh``; see :func:`metriccoarsen.volume.hierarchy.coarsen`."""
    from .volume.hierarchy import coarsen as _coarsen

    return _coarsen(mesh, **options)
