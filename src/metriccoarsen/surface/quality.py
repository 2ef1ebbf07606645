"""Quality and validity measures of polygonal surfaces (vectorised).

Faces are given as a dict ``{'triangle': (F3, 3), 'quad': (F4, 4)}``; quads are
measured through their two triangles (0,1,2) and (0,2,3) for areas/normals, and
through their four corner angles for ``min_angle_deg``.
"""

from __future__ import annotations

import numpy as np

from ..model.geometry import cross3
from ._topo import unit


def _corner_angles(points, poly):
    """(F, k) interior angles in degrees of polygons (F, k)."""
    p = points[poly]
    prev = np.roll(p, 1, axis=1) - p
    nxt = np.roll(p, -1, axis=1) - p
    cr = np.linalg.norm(cross3(prev, nxt), axis=2)
    dt = np.einsum("fki,fki->fk", prev, nxt)
    return np.degrees(np.arctan2(cr, dt))


def min_angles(points, faces: dict) -> np.ndarray:
    """Smallest corner angle of every face, degrees (triangles first, then quads)."""
    parts = [_corner_angles(points, np.asarray(f)).min(axis=1) for f in faces.values() if len(f)]
    return np.concatenate(parts) if parts else np.zeros(0)


def triangulate(faces: dict) -> np.ndarray:
    """(F, 3) triangles: triangles as they are, quads split along (0, 2)."""
    tri = [np.asarray(faces.get("triangle", np.zeros((0, 3), np.int64)), np.int64).reshape(-1, 3)]
    q = np.asarray(faces.get("quad", np.zeros((0, 4), np.int64)), np.int64).reshape(-1, 4)
    if len(q):
        tri.append(q[:, [0, 1, 2]])
        tri.append(q[:, [0, 2, 3]])
    return np.concatenate(tri)


def polygon_edges(faces: dict):
    """Undirected edges of all polygons with their face counts: (E, 2) int64, (E,) int64."""
    rows = []
    for f in faces.values():
        f = np.asarray(f, np.int64)
        if len(f):
            rows.append(np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2))
    e = np.concatenate(rows)
    n = int(e.max()) + 1
    k = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
    u, c = np.unique(k, return_counts=True)
    return np.stack([u // n, u % n], axis=1), c


def nonmanifold_edges(faces: dict) -> int:
    """Number of edges shared by more than two faces."""
    _, c = polygon_edges(faces)
    return int((c > 2).sum())


def _nearest_best_cos(c, n, rc, rn, k=4):
    """(F,) largest cosine between unit normals n (F, 3) and the unit normals rn of the
    k reference faces whose centroids rc are nearest the centroids c (F, 3)."""
    from scipy.spatial import cKDTree

    if len(rc) == 0:
        raise ValueError("the reference surface has no faces")
    _, idx = cKDTree(rc).query(c, k=min(k, len(rc)))
    idx = np.asarray(idx).reshape(len(c), -1)
    return np.max(np.einsum("fi,fki->fk", n, rn[idx]), axis=1)


def flipped_faces(points, faces: dict, ref_points, ref_faces, *, max_deg: float = 90.0) -> int:
    """Faces whose normal differs by more than ``max_deg`` from the normal of the
    closest face of the reference (fine) surface at their centroid (needs scipy only:
    nearest reference face centroid)."""
    tri = triangulate(faces)
    if len(tri) == 0:
        return 0
    rt = np.asarray(ref_faces)
    rc = ref_points[rt].mean(axis=1)
    rn = unit(cross3(ref_points[rt[:, 1]] - ref_points[rt[:, 0]], ref_points[rt[:, 2]] - ref_points[rt[:, 0]]))
    c = points[tri].mean(axis=1)
    n = unit(cross3(points[tri[:, 1]] - points[tri[:, 0]], points[tri[:, 2]] - points[tri[:, 0]]))
    return int((_nearest_best_cos(c, n, rc, rn) < np.cos(np.radians(max_deg))).sum())


def newell_normals(points, faces: dict):
    """Centroids (F, 3) and unit Newell normals (F, 3) of all polygons (triangles first,
    then quads); a Newell normal is the polygon's vector area, whichever diagonal a
    host would split a bent quad along."""
    cen, nrm = [], []
    for f in faces.values():
        f = np.asarray(f, np.int64)
        if len(f):
            X = points[f]
            cen.append(X.mean(axis=1))
            nrm.append(unit(cross3(X, np.roll(X, -1, axis=1)).sum(axis=1)))
    if not cen:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(cen), np.concatenate(nrm)


def flipped_polygons(points, faces: dict, ref_points, ref_faces: dict, *, max_deg: float = 90.0) -> int:
    """Polygons whose Newell normal differs by more than ``max_deg`` from the Newell
    normal of each of the 4 reference polygons nearest their centroid (the measure of
    :func:`flipped_faces` on the polygons themselves, no triangulation chosen).
    Raises ValueError when the reference has no faces."""
    rc, rn = newell_normals(ref_points, ref_faces)
    c, n = newell_normals(points, faces)
    if len(c) == 0:
        return 0
    return int((_nearest_best_cos(c, n, rc, rn) < np.cos(np.radians(max_deg))).sum())


def summary(points, faces: dict) -> dict:
    """min_angle_deg, frac_angle_below_10, quad_fraction, nonmanifold_edges, faces."""
    a = min_angles(points, faces)
    nq = len(faces.get("quad", ()))
    nf = sum(len(f) for f in faces.values())
    return {
        "faces": int(nf),
        "min_angle_deg": float(a.min()) if len(a) else 0.0,
        "frac_angle_below_10": float(np.mean(a < 10.0)) if len(a) else 0.0,
        "quad_fraction": float(nq / nf) if nf else 0.0,
        "nonmanifold_edges": nonmanifold_edges(faces) if nf else 0,
    }
