"""metriccoarsen: metric-based coarsening of 2D and 3D hybrid meshes.

>>> import metriccoarsen as mc
>>> mesh = mc.read("wing.su2")                       # doctest: +SKIP
>>> result = mc.coarsen(mesh, levels=2)              # doctest: +SKIP
>>> mc.write(result.meshes[-1], "wing_coarse.su2")   # doctest: +SKIP
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from .volume.hierarchy import CoarsenResult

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
    """Counts, zones and quality of ``mesh``: the ``info --json`` dictionary (CONTRACT.md).

    Parameters
    ----------
    mesh : HybridMesh
        The mesh (volume or surface).
    format : str or None, optional
        Value of the ``"format"`` key (the CLI passes the file's format module
        name, e.g. ``"su2"``); None by default.

    Returns
    -------
    dict
        ``format`` (str or None), ``dimension`` (int, 2 or 3), ``points`` (int),
        ``cells`` and ``boundary_faces`` (dict cell type -> count), ``zones``
        (dict zone name -> ``{"kind": "cell" | "boundary", "cells" | "faces": count}``),
        ``inverted_cells`` (int), ``min_scaled_jacobian`` and ``max_aspect_ratio``
        (float, rounded to 6 decimals).
    """
    from .volume.report import mesh_info

    return mesh_info(mesh, format=format)


def coarsen(mesh, *, levels: int = 1, cf: float = 2.0, beta: float | None = None,
            aniso_threshold: float | None = None, smooth: int = 1, hshock: float | None = None,
            target_ratio: float | None = None, isotropic: bool = False, min_quality: float = 0.05,
            max_lost_volume: float = 0.005, seed: int = 0, progress=None, **extra) -> CoarsenResult:
    """Coarsen ``mesh`` into ``levels`` successively coarser meshes.

    A volume mesh goes through the paper's pipeline
    (:func:`metriccoarsen.volume.hierarchy.coarsen`); a surface mesh (2D cells
    on a non-planar surface in 3D, :attr:`HybridMesh.is_surface`) through
    :func:`metriccoarsen.surface.coarsen_surface_mesh`, which reads only
    ``levels``, ``target_ratio``, ``smooth`` and ``extra``. The input is never
    modified.

    Parameters
    ----------
    mesh : HybridMesh
        The fine mesh.
    levels : int, optional
        Number of coarse levels (>= 1; default 1).
    cf : float, optional
        Metric coarsening factor C_cf (> 1; default 2).
    beta : float or None, optional
        Spacing factor of the isotropic criterion (default sqrt(2) in 2D, sqrt(3) in 3D).
    aniso_threshold : float or None, optional
        h_max / h_min above which a point is anisotropic (> 1; None: the analysis default).
    smooth : int, optional
        Smoothing passes per level (>= 0; default 1).
    hshock : float or None, optional
        H-shock gradation bound (> 1; None: the analysis default).
    target_ratio : float or None, optional
        In (0, 1]. Surfaces: fraction of faces kept per level (None: 0.5);
        volumes: the lowest fraction of points a level may keep (caps the reduction).
    isotropic : bool, optional
        Ignore anisotropy (plain isotropic coarsening, for comparison).
    min_quality : float, optional
        Floor of the new cells' scaled Jacobian relative to the old (in [0, 1); default 0.05).
    max_lost_volume : float, optional
        Volumes: the most area (3D: volume) one level's boundary collapses may
        take from the domain, as a fraction of it (in [0, 1]; default 0.005).
    seed : int, optional
        Seed of the deterministic tie-breaking hash.
    progress : callable or None, optional
        Volumes: called with the fraction of levels done (a float in (0, 1])
        after each level; the CLI drives its progress bar with it.
    **extra
        Surfaces: options of :func:`metriccoarsen.surface.coarsen_surface`
        (others are ignored); volumes: none (any raises ParameterError).

    Returns
    -------
    CoarsenResult
        ``meshes``: list of ``levels`` HybridMesh, level 1 (the finest
        coarse mesh) to the coarsest (a volume mesh stops early, with a
        warning, when a level removes too few points);
        ``reports``: list of dicts, one per level (CONTRACT.md ``coarsen
        --report`` level keys);
        ``point_parent``: list, per level, of (n_coarse,) int64 arrays, the
        index of each coarse point in the finer mesh;
        ``fine_to_coarse``: list, per level, of (n_fine,) int64 arrays, the
        coarse point each fine point merged into;
        ``input_report``: the :func:`info` dict of the input.
        ``result.report()`` is the whole ``--report`` JSON object.

    Raises
    ------
    ParameterError
        Volumes: an option out of its range, or an unknown option in ``extra``.
    """
    from .volume.hierarchy import coarsen as _coarsen

    return _coarsen(mesh, levels=levels, cf=cf, beta=beta, aniso_threshold=aniso_threshold, smooth=smooth,
                    hshock=hshock, target_ratio=target_ratio, isotropic=isotropic, min_quality=min_quality,
                    max_lost_volume=max_lost_volume, seed=seed, progress=progress, **extra)
