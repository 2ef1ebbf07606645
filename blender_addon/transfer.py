"""Carrying face-corner and face attributes to the coarse mesh (no bpy here).

The core returns, per coarse point, the fine point it kept (``point_parent``)
and, per fine point, the coarse point it merged into (``fine_to_coarse``).
Faces and face corners are matched from that:

* a coarse face's *parent* is a fine face whose mapped nodes
  ``fine_to_coarse[face]`` (duplicates dropped) are exactly the coarse face's
  nodes; failing that, a fine face of the coarse face's first kept node;
* a coarse face corner takes the UV of its kept fine point *in the UV island
  of the parent face* (islands are split at seams, so UVs never mix across a
  seam); where that point has no corner in the island, the mean UV of the
  point.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def face_keys(faces_flat: np.ndarray, starts: np.ndarray, sizes: np.ndarray, n_nodes: int):
    """A key per face from its sorted distinct nodes (faces of up to 4 nodes).

    faces_flat : (L,) node per corner; starts, sizes : (F,) corner ranges.
    Returns (keys (F,) int64, equal for faces with the same node set;
    nodes (F, 4) int64 sorted distinct nodes padded with -1 in front).
    """
    F = len(starts)
    pad = np.full((F, 4), -1, np.int64)
    cols = np.arange(4)
    mask = cols[None, :] < np.minimum(sizes, 4)[:, None]
    idx = starts[:, None] + cols[None, :]
    pad[mask] = faces_flat[idx[mask]]
    pad = np.sort(pad, axis=1)
    # drop duplicate nodes (collapsed corners) by marking repeats as -1 and resorting
    rep = np.zeros_like(pad, bool)
    rep[:, 1:] = pad[:, 1:] == pad[:, :-1]
    pad[rep] = -1
    pad = np.sort(pad, axis=1)
    order = np.lexsort(pad.T[::-1])
    s = pad[order]
    new = np.r_[True, (s[1:] != s[:-1]).any(axis=1)]
    rank = np.empty(F, np.int64)
    rank[order] = np.cumsum(new) - 1
    return rank, pad


def match_parents(fine_flat, fine_starts, fine_sizes, coarse_flat, coarse_starts, coarse_sizes,
                  fine_to_coarse, point_parent):
    """(Fc,) index of a parent fine face for every coarse face."""
    mapped = fine_to_coarse[fine_flat]
    both_flat = np.r_[mapped, coarse_flat]
    both_starts = np.r_[fine_starts, coarse_starts + len(mapped)]
    both_sizes = np.r_[fine_sizes, coarse_sizes]
    keys, _ = face_keys(both_flat, both_starts, both_sizes, int(both_flat.max()) + 1)
    kf, kc = keys[: len(fine_starts)], keys[len(fine_starts):]
    first = np.full(keys.max() + 1, -1, np.int64)
    ordf = np.arange(len(kf))[::-1]
    first[kf[ordf]] = ordf  # smallest fine face index per key
    parent = first[kc]
    miss = parent < 0
    if miss.any():
        # fallback: any fine face containing the kept fine point of the coarse face's first corner
        v = point_parent[coarse_flat[coarse_starts[miss]]]
        face_of_corner = np.repeat(np.arange(len(fine_starts)), fine_sizes)
        any_face = np.full(len(fine_to_coarse), -1, np.int64)
        any_face[fine_flat[::-1]] = face_of_corner[::-1]
        parent[miss] = any_face[v]
    return parent


def uv_islands(fine_flat, fine_starts, fine_sizes, uv, *, tol=1e-6):
    """(F,) island id per fine face: faces joined through edges whose two
    corners have the same UVs on both sides.

    Half-edges (corner i -> next corner) are paired through one int64 key per
    undirected edge (one sort); a pair continues the island when the UVs at
    each of its two points agree within ``tol``.
    """
    F = len(fine_starts)
    face = np.repeat(np.arange(F), fine_sizes)
    nxt = np.arange(len(fine_flat)) + 1
    last = fine_starts + fine_sizes - 1
    nxt[last] = fine_starts
    a, b = fine_flat, fine_flat[nxt]
    n = int(fine_flat.max()) + 1 if len(fine_flat) else 1
    fwd = a <= b
    key = np.where(fwd, a, b).astype(np.int64) * n + np.where(fwd, b, a)
    uv_lo = np.where(fwd[:, None], uv, uv[nxt])  # UV at the smaller point id of the edge
    uv_hi = np.where(fwd[:, None], uv[nxt], uv)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = ks[1:] == ks[:-1]
    i0, i1 = order[:-1][same], order[1:][same]
    cont = (np.abs(uv_lo[i0] - uv_lo[i1]).max(axis=1) <= tol) & (np.abs(uv_hi[i0] - uv_hi[i1]).max(axis=1) <= tol)
    i0, i1 = i0[cont], i1[cont]
    A = sp.csr_matrix((np.ones(len(i0)), (face[i0], face[i1])), shape=(F, F))
    return connected_components(A, directed=False)[1]


def transfer_uv(fine_flat, fine_starts, fine_sizes, uv, coarse_flat, coarse_starts, coarse_sizes,
                fine_to_coarse, point_parent, parent_face=None):
    """(Lc, 2) UV per coarse face corner (see the module docstring)."""
    if parent_face is None:
        parent_face = match_parents(fine_flat, fine_starts, fine_sizes, coarse_flat, coarse_starts,
                                    coarse_sizes, fine_to_coarse, point_parent)
    isl = uv_islands(fine_flat, fine_starts, fine_sizes, uv)
    n = len(fine_to_coarse)
    face = np.repeat(np.arange(len(fine_starts)), fine_sizes)
    # (point, island) -> uv of that corner
    key_f = fine_flat.astype(np.int64) * (isl.max() + 1) + isl[face]
    uk, first = np.unique(key_f, return_index=True)
    cface = np.repeat(np.arange(len(coarse_starts)), coarse_sizes)
    vfine = point_parent[coarse_flat]
    key_c = vfine.astype(np.int64) * (isl.max() + 1) + isl[parent_face[cface]]
    pos = np.searchsorted(uk, key_c)
    pos = np.minimum(pos, len(uk) - 1)
    hit = uk[pos] == key_c
    out = np.empty((len(coarse_flat), 2))
    out[hit] = uv[first[pos[hit]]]
    if (~hit).any():
        mean = np.zeros((n, 2))
        cnt = np.bincount(fine_flat, minlength=n)
        np.add.at(mean, fine_flat, uv)
        mean /= np.maximum(cnt, 1)[:, None]
        out[~hit] = mean[vfine[~hit]]
    return out
