"""Volume comparison: metriccoarsen against MMG (PyPI ``mmgpy``) driven by the
same coarsened metric.

Both tools get the analysis metric scaled by the coarsening factor
(``analyse(mesh, cf=cf).coarse_metric``, (N, d, d)): metriccoarsen through
``coarsen(mesh, levels=1, cf=cf)`` (which computes the same analysis), MMG as
the per-vertex anisotropic tensor (MMG's "tensor" solution: 3 components
``m11 m12 m22`` in 2D, 6 components ``m11 m12 m13 m22 m23 m33`` in 3D).

Measured with the same code for both outputs: cells by type, time (median of
``repeats``), minimum scaled Jacobian (:func:`metriccoarsen.model.geometry.scaled_jacobian`),
inverted cells, and the metric edge-length distribution: each output edge's
length in the coarse metric, ``L = (|e|_{M(a)} + |e|_{M(b)}) / 2`` with ``M``
at an output point taken from the nearest input point, and the fraction of
edges with ``L`` in ``[1/sqrt(2), sqrt(2)]`` (unit edges in the target metric).

Hybrid inputs: MMG remeshes simplices only. In 3D it keeps prisms (wedges)
frozen and has no hexahedra or pyramids (they are not passed; the row says how
many were dropped); in 2D it keeps quads.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.spatial import cKDTree

from ..model import cells as C
from ..model import geometry as G

__all__ = ["mmg_missing", "run_mmg", "metric_edge_lengths", "mesh_edges", "volume_measures", "compare_volume"]

_IU = {2: [(0, 0), (0, 1), (1, 1)], 3: [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]}


def mmg_missing() -> str | None:
    """None when mmgpy imports, else the reason."""
    try:
        import mmgpy  # noqa: F401
    except Exception as e:  # noqa: BLE001
        return f"mmgpy is not importable ({type(e).__name__}: {e})"
    return None


def mesh_edges(points, blocks) -> np.ndarray:
    """(E, 2) int64 unique edges of cell blocks [(type, (n, k) conn), ...]."""
    rows = [conn[:, C.EDGES[t]].reshape(-1, 2) for t, conn in blocks if len(conn)]
    e = np.sort(np.concatenate(rows), axis=1)
    n = len(points)
    u = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([u // n, u % n], axis=1)


def metric_edge_lengths(points, edges, metric) -> np.ndarray:
    """(E,) metric lengths ``(sqrt(e.M_a.e) + sqrt(e.M_b.e)) / 2`` of edges (E, 2)
    with the point metric (N, d, d)."""
    P = np.asarray(points, np.float64)
    e = P[edges[:, 1]] - P[edges[:, 0]]
    la = np.sqrt(np.maximum(np.einsum("ei,eij,ej->e", e, metric[edges[:, 0]], e), 0))
    lb = np.sqrt(np.maximum(np.einsum("ei,eij,ej->e", e, metric[edges[:, 1]], e), 0))
    return 0.5 * (la + lb)


def volume_measures(points, blocks, ref_points, ref_metric, *, orientation: float = 1.0) -> dict:
    """Cells by type, min scaled Jacobian, inverted cells and the metric
    edge-length distribution (``unit_edges``: fraction in [1/sqrt 2, sqrt 2],
    ``short_edges`` < 1/sqrt 2, ``long_edges`` > sqrt 2, quartiles) of an output
    mesh (points, [(type, conn)]), in the reference metric (nearest reference
    point)."""
    P = np.asarray(points, np.float64)
    cells = {t: int(len(c)) for t, c in blocks if len(c)}
    sj, inv = [], 0
    for t, c in blocks:
        if len(c):
            sj.append(G.scaled_jacobian(P, t, c))
            inv += int(G.inverted_mask(P, t, c, orientation).sum())
    sj = np.concatenate(sj)
    _, near = cKDTree(np.asarray(ref_points, np.float64)).query(P)
    L = metric_edge_lengths(P, mesh_edges(P, blocks), np.asarray(ref_metric)[near])
    lo, hi = 1 / np.sqrt(2), np.sqrt(2)
    q = np.percentile(L, [25, 50, 75])
    return {"cells": int(sum(cells.values())), "cells_by_type": cells, "points": int(len(P)),
            "min_scaled_jacobian": float(sj.min()), "inverted_cells": inv,
            "unit_edges": float(np.mean((L >= lo) & (L <= hi))), "short_edges": float(np.mean(L < lo)),
            "long_edges": float(np.mean(L > hi)), "edge_length_q25": float(q[0]), "edge_length_median": float(q[1]),
            "edge_length_q75": float(q[2])}


def run_mmg(mesh, metric, *, hgrad: float | None = None, verbose: int = -1):
    """Remesh ``mesh`` with MMG (mmg2d / mmg3d through mmgpy) to ``metric`` (N, d, d).

    Triangles (2D) / tetrahedra (3D) are remeshed; quads (2D) / wedges (3D) are
    passed as MMG quadrilaterals / prisms (kept); hexahedra and pyramids cannot
    be represented and are dropped (counted in the returned ``dropped``).

    Returns
    -------
    points (n, d) float64, blocks [(type, conn)], dropped dict {type: count}
    """
    import mmgpy

    d = mesh.dim
    P = np.ascontiguousarray(np.asarray(mesh.points, np.float64)[:, :d])
    met = np.ascontiguousarray(np.stack([metric[:, i, j] for i, j in _IU[d]], axis=1))
    simplex, kept = ("triangle", "quad") if d == 2 else ("tetra", "wedge")
    S = np.ascontiguousarray(mesh.block(simplex), dtype=np.int32)
    K = np.ascontiguousarray(mesh.block(kept), dtype=np.int32)
    dropped = {b.type: len(b) for b in mesh.cells if b.type not in (simplex, kept) and len(b)}
    if d == 2:
        m = mmgpy.MmgMesh2D()
        m.set_mesh_size(vertices=len(P), triangles=len(S), quadrilaterals=len(K))
        m.set_vertices(P)
        if len(S):
            m.set_triangles(S)
        if len(K):
            m.set_quadrilaterals(K)
    else:
        m = mmgpy.MmgMesh3D()
        m.set_mesh_size(vertices=len(P), tetrahedra=len(S), prisms=len(K))
        m.set_vertices(P)
        if len(S):
            m.set_tetrahedra(S)
        if len(K):
            m.set_prisms(K)
    m.set_field("tensor", met)
    opts = {"verbose": verbose}
    if hgrad is not None:
        opts["hgrad"] = hgrad
    m.remesh(**opts)
    Po = np.asarray(m.get_vertices(), np.float64)
    if d == 2:
        blocks = [("triangle", np.asarray(m.get_triangles(), np.int64).reshape(-1, 3)),
                  ("quad", np.asarray(m.get_quadrilaterals(), np.int64).reshape(-1, 4))]
    else:
        blocks = [("tetra", np.asarray(m.get_tetrahedra(), np.int64).reshape(-1, 4)),
                  ("wedge", np.asarray(m.get_prisms(), np.int64).reshape(-1, 6))]
    return Po, [(t, c) for t, c in blocks if len(c)], dropped


def _median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def compare_volume(mesh, *, cf: float = 2.0, repeats: int = 3, name: str = "mesh") -> dict:
    """Coarsen ``mesh`` (volume, or planar 2D) with metriccoarsen and with MMG to
    the same coarse metric; score both with :func:`volume_measures`.

    Returns
    -------
    dict: ``input`` (measures of the input in the coarse metric), ``rows``
    (one dict per tool: ``tool``, ``mesh``, ``time_s``, the measures, and for
    MMG ``dropped``), ``notes`` (list of str).
    """
    from ..volume.analysis import analyse
    from ..volume.hierarchy import coarsen

    if mesh.dim == 2 and mesh.gdim == 3:
        from ..model.errors import InputError

        raise InputError(f"{name}: compare_volume needs a volume or planar 2D mesh, not a surface")
    a = analyse(mesh, cf=cf)
    Mc = a.coarse_metric
    P = np.asarray(mesh.points, np.float64)[:, :mesh.dim]
    orient = G.mesh_orientation(mesh)
    inp = volume_measures(P, [(b.type, b.data) for b in mesh.cells], P, Mc, orientation=orient)
    rows, notes = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res, t = _median_time(lambda: coarsen(mesh, levels=1, cf=cf), repeats)
    cm = res.meshes[-1]
    r = {"tool": "metriccoarsen", "mesh": name, "time_s": t}
    r.update(volume_measures(np.asarray(cm.points)[:, :mesh.dim], [(b.type, b.data) for b in cm.cells], P, Mc,
                             orientation=orient))
    rows.append(r)
    why = mmg_missing()
    if why:
        notes.append(f"mmg: skipped ({why})")
        warnings.warn(notes[-1], stacklevel=2)
    else:
        try:
            (Po, blocks, dropped), t = _median_time(lambda: run_mmg(mesh, Mc), repeats)
            r = {"tool": "mmg", "mesh": name, "time_s": t}
            r.update(volume_measures(Po, blocks, P, Mc, orientation=orient))
            r["dropped"] = dropped
            rows.append(r)
        except Exception as e:  # noqa: BLE001 - MMG's failure is a result of the comparison
            notes.append(f"mmg failed on {name}: {type(e).__name__}: {e}")
            warnings.warn(notes[-1], stacklevel=2)
    import mmgpy as _m  # noqa: F401  (version for the record)

    return {"input": dict(inp, tool="input", mesh=name, time_s=0.0), "rows": rows, "notes": notes,
            "cf": cf}
