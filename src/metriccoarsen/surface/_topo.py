"""Small vectorised helpers for triangle surfaces (private): edge table, packed
undirected edge keys and their lookup, face normals, unit vectors, smallest
angles. Arrays in, arrays out; nothing loops over faces, edges or points.
"""

from __future__ import annotations

import numpy as np

from ..model.geometry import cross3


def edge_table(faces: np.ndarray, n: int):
    """Unique undirected edges of a triangle mesh.

    Returns
    -------
    ea, eb : (E,) int64, ``ea < eb``
    keys : (E,) int64 sorted packed keys ``ea * n + eb``
    count : (E,) int64 faces on each edge (1 border, 2 interior, >2 non-manifold)
    face_edge : (F, 3) int64 edge id of local edges (0,1), (1,2), (2,0)
    """
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = np.minimum(e[:, 0], e[:, 1])
    hi = np.maximum(e[:, 0], e[:, 1])
    keys, inv, count = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    return keys // n, keys % n, keys, count, inv.reshape(-1, 3)


def pack(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Packed undirected keys ``min * n + max`` (int64)."""
    a = np.asarray(a, np.int64)
    b = np.asarray(b, np.int64)
    return np.minimum(a, b) * n + np.maximum(a, b)


def in_sorted(keys: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Boolean mask: which ``keys`` occur in the sorted array ``table``."""
    if len(table) == 0:
        return np.zeros(len(keys), bool)
    i = np.searchsorted(table, keys)
    i[i >= len(table)] = len(table) - 1
    return table[i] == keys


def face_normals(points: np.ndarray, faces: np.ndarray):
    """Unnormalised normals (F, 3) (length = 2 x area) and areas (F,)."""
    p = points[faces]
    n = cross3(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return n, 0.5 * np.linalg.norm(n, axis=1)


def unit(v: np.ndarray) -> np.ndarray:
    l = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(l > 0, l, 1.0)


def min_angles_deg(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smallest interior angle of each triangle, degrees (F,)."""
    p = points[faces]
    a = p[:, 1] - p[:, 0]
    b = p[:, 2] - p[:, 1]
    c = p[:, 0] - p[:, 2]

    def ang(u, v):
        cu = np.einsum("ij,ij->i", u, v)
        cr = np.linalg.norm(cross3(u, v), axis=1)
        return np.degrees(np.arctan2(cr, cu))

    return np.minimum(np.minimum(ang(a, -c), ang(b, -a)), ang(c, -b))
