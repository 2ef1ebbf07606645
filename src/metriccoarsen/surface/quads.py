"""Quads: split into triangle pairs, and recombine triangle pairs into quads.

The quad path of :func:`metriccoarsen.surface.coarsen_surface` is the quad
engine of :mod:`.chords` (poly-chord, quad-diagonal and triangle-edge
collapses). This module is its fallback: when those operators stall above the
target, the quads are split into triangle pairs (:func:`split_quads`), the
triangle engine coarsens the surface and :func:`recombine` pairs the triangles
back into quads. :func:`recombine` also merges triangle pairs into quads for
the quad engine's last step (``chords._pair_triangles``) and for
:mod:`.folding`; with ``keep_quads=False`` the quads are only split. The
recombination is a maximal weighted matching on the dual graph computed by Luby
rounds (vectorised): every interior, non-feature edge between two triangles is a
candidate quad

::

        o0                 quad (y, o0, x, o1): the two triangles
       /  \\               (x, y, o0) and (y, x, o1) share x-y,
      x----y               which disappears.
       \\  /
        o1

scored by how close its four corners are to 90 degrees; candidates that are
non-convex, fold (dihedral > ``max_dihedral_deg``) or have a corner beyond
``max_corner_deg`` are dropped. A candidate wins a round when it has the best
score at both its triangles; winners' triangles leave the next rounds.
"""

from __future__ import annotations

import numpy as np

from ..model.geometry import cross3
from ._topo import edge_table, face_normals, in_sorted, unit


def split_quads(points, quads):
    """Split (F4, 4) quads along their shorter diagonal -> (2 F4, 3) triangles."""
    q = np.asarray(quads, np.int64)
    d02 = np.linalg.norm(points[q[:, 0]] - points[q[:, 2]], axis=1)
    d13 = np.linalg.norm(points[q[:, 1]] - points[q[:, 3]], axis=1)
    a = d02 <= d13
    t1 = np.where(a[:, None], q[:, [0, 1, 2]], q[:, [0, 1, 3]])
    t2 = np.where(a[:, None], q[:, [0, 2, 3]], q[:, [1, 2, 3]])
    return np.concatenate([t1, t2])


def _angles(p):
    prev = np.roll(p, 1, axis=1) - p
    nxt = np.roll(p, -1, axis=1) - p
    cr = np.linalg.norm(cross3(prev, nxt), axis=2)
    return np.degrees(np.arctan2(cr, np.einsum("fki,fki->fk", prev, nxt)))


def recombine(points, tris, *, feature_keys=None, max_dihedral_deg=40.0, max_corner_deg=150.0,
              min_corner_deg=25.0, rounds=12):
    """Pair triangles into quads.

    Parameters
    ----------
    points : (n, 3) float64; tris : (F, 3) int64
    feature_keys : sorted (K,) int64 packed keys (``min * n + max``) of edges that must stay

    Returns
    -------
    dict {'triangle': (F3, 3) int64, 'quad': (F4, 4) int64}
    """
    n = len(points)
    T = np.asarray(tris, np.int64)
    ea, eb, keys, cnt, fe = edge_table(T, n)
    cand_e = cnt == 2
    if feature_keys is not None and len(feature_keys):
        cand_e &= ~in_sorted(keys, feature_keys)
    flat = fe.ravel()
    order = np.argsort(flat, kind="stable")
    start = np.zeros(len(keys) + 1, np.int64)
    np.cumsum(cnt, out=start[1:])
    e = np.flatnonzero(cand_e)
    c0 = order[start[e]]
    c1 = order[start[e] + 1]
    f0, k0 = c0 // 3, c0 % 3
    f1, k1 = c1 // 3, c1 % 3
    x = T[f0, k0]
    y = T[f0, (k0 + 1) % 3]
    o0 = T[f0, (k0 + 2) % 3]
    o1 = T[f1, (k1 + 2) % 3]
    consistent = (T[f1, k1] == y) & (T[f1, (k1 + 1) % 3] == x)
    quad = np.stack([y, o0, x, o1], axis=1)
    ang = _angles(points[quad])
    fn, _ = face_normals(points, T)
    fn = unit(fn)
    dih = np.einsum("ij,ij->i", fn[f0], fn[f1])
    # convexity: the other diagonal's triangles must face the same way as the pair
    na = unit(cross3(points[x] - points[o0], points[o1] - points[o0]))
    nb = unit(cross3(points[y] - points[o1], points[o0] - points[o1]))
    avg = unit(fn[f0] + fn[f1])
    convex = (np.einsum("ij,ij->i", na, avg) > 0.2) & (np.einsum("ij,ij->i", nb, avg) > 0.2)
    ok = (consistent & convex & (dih > np.cos(np.radians(max_dihedral_deg)))
          & (ang.max(1) < max_corner_deg) & (ang.min(1) > min_corner_deg))
    score = np.abs(ang - 90.0).max(axis=1)
    idx = np.flatnonzero(ok)
    idx = idx[np.lexsort((idx, score[idx]))]  # best (smallest deviation) first
    rank = np.empty(len(e), np.int64)
    rank[idx] = np.arange(len(idx))
    BIG = np.iinfo(np.int64).max
    used = np.zeros(len(T), bool)
    alive = np.ones(len(idx), bool)
    chosen = []
    for _ in range(rounds):
        c = idx[alive]
        if len(c) == 0:
            break
        best = np.full(len(T), BIG)
        np.minimum.at(best, f0[c], rank[c])
        np.minimum.at(best, f1[c], rank[c])
        win = (best[f0[c]] == rank[c]) & (best[f1[c]] == rank[c])
        w = c[win]
        chosen.append(w)
        used[f0[w]] = True
        used[f1[w]] = True
        alive &= ~(used[f0[idx]] | used[f1[idx]])
    w = np.concatenate(chosen) if chosen else np.zeros(0, np.int64)
    return {"triangle": T[~used], "quad": quad[w]}
