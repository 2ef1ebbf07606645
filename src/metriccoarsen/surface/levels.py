"""Surface levels of :func:`metriccoarsen.coarsen`: a graphics surface (2D cells
in 3D) coarsened level after level by :func:`metriccoarsen.surface.coarsen_surface_mesh`,
each level's report completed with the contract's level keys.

A surface has no layers and no anisotropy classes; its lost "volume" is the
change of the enclosed volume (closed surfaces, divergence theorem) or of the
area (open ones), and its boundary figures count border points.
"""

from __future__ import annotations

import time

import numpy as np

from ..model import geometry as G

#: fraction of the faces a surface level keeps when no target ratio is given
DEFAULT_TARGET_RATIO = 0.5


def coarsen_levels(mesh, *, levels: int, target_ratio: float | None, smooth: int, options: dict):
    """Coarsen the surface ``mesh`` ``levels`` times.

    Parameters
    ----------
    mesh : HybridMesh, triangles and / or quads in 3D.
    levels : number of levels (>= 1).
    target_ratio : fraction of faces each level keeps (None: ``DEFAULT_TARGET_RATIO``).
    smooth : smoothing iterations per level.
    options : the other options of :func:`metriccoarsen.surface.coarsen_surface`.

    Returns
    -------
    meshes : list of HybridMesh, level 1 .. ``levels``.
    reports : list of dicts, each level's report with :func:`level_keys`.
    point_parent : list of (n_coarse,) int64, each coarse point's index in the finer mesh.
    fine_to_coarse : list of (n_fine,) int64, the coarse point each fine point merged into.
    """
    from . import coarsen_surface_mesh

    ratio = DEFAULT_TARGET_RATIO if target_ratio is None else target_ratio
    meshes, reports, parents, f2cs = [], [], [], []
    cur = mesh
    for _ in range(levels):
        t0 = time.perf_counter()
        out, rep, f2c, pp = coarsen_surface_mesh(cur, target_ratio=ratio, smooth_iter=smooth, **options)
        rep = dict(rep)
        rep.setdefault("time_s", round(time.perf_counter() - t0, 4))
        for k, v in level_keys(cur, out, pp).items():
            rep.setdefault(k, v)
        meshes.append(out)
        reports.append(rep)
        parents.append(pp)
        f2cs.append(f2c)
        cur = out
    return meshes, reports, parents, f2cs


def level_keys(fine, coarse, point_parent: np.ndarray) -> dict:
    """The contract's level keys of a surface level.

    Parameters
    ----------
    fine, coarse : HybridMesh, the level's input and output surfaces.
    point_parent : (n_coarse,) int64 index of each coarse point in ``fine``.

    Returns
    -------
    dict with ``anisotropic_points`` (0), ``layers`` (0), ``classes`` ([]),
    ``lost_volume`` (relative change of the enclosed volume, or of the area
    of an open surface), ``boundary_points_removed`` and
    ``max_boundary_points_removable`` (half the border points).
    """
    bf = border_points(fine)
    removed = np.ones(fine.n_points, bool)
    removed[point_parent] = False
    if bf.any():
        vf, vc = G.total_measure(fine), G.total_measure(coarse)
    else:
        vf, vc = enclosed_volume(fine), enclosed_volume(coarse)
    return {"anisotropic_points": 0, "layers": 0, "classes": [],
            "lost_volume": abs(vf - vc) / vf if vf > 0 else 0.0,
            "boundary_points_removed": int((removed & bf).sum()),
            "max_boundary_points_removable": int(bf.sum()) // 2}


def border_points(mesh) -> np.ndarray:
    """(N,) bool: the end points of the face sides used by one face only."""
    e = np.concatenate([np.sort(b.data[:, np.c_[np.arange(b.data.shape[1]), np.roll(np.arange(b.data.shape[1]), -1)]]
                                .reshape(-1, 2), axis=1) for b in mesh.cells if len(b)])
    u, cnt = np.unique(e[:, 0] * mesh.n_points + e[:, 1], return_counts=True)
    pts = np.zeros(mesh.n_points, bool)
    b1 = u[cnt == 1]
    pts[b1 // mesh.n_points] = True
    pts[b1 % mesh.n_points] = True
    return pts


def enclosed_volume(mesh) -> float:
    """Absolute volume enclosed by a closed surface (divergence theorem, each
    face fanned from its centroid)."""
    vol = 0.0
    for b in mesh.cells:
        p = mesh.points[b.data]
        c = p.mean(axis=1, keepdims=True)
        vol += float((np.cross(p - c, np.roll(p, -1, axis=1) - c).sum(axis=1) * c[:, 0]).sum()) / 6.0
    return abs(vol)
