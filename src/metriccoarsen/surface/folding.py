"""Coarse faces that fold against the input surface, and their repair (vectorised).

Every check of the engines compares a face with its state one step before (the
normal-turn limit); over many steps a face can turn further. This module
compares the result with the *input* surface instead:

* a coarse triangle *folds* when its normal is more than ``max_deg`` (default
  90 degrees) from the normal of each of the ``k = 4`` input faces whose
  centroids are nearest its centroid (the measure of
  :func:`.quality.flipped_faces`);
* a quad is checked through its four corner triangles, i.e. both diagonal
  splits, because the host that draws or stores it chooses the diagonal
  (PyMeshLab splits every polygon along its shorter one; on Suzanne some quads
  fold only under that split).

Repair (:func:`unfold`):

1. *relaxation rounds*: each free point (no feature edge, not locked) of a
   folding face moves a full, half or quarter step towards the centroid of its
   polygon neighbours, then onto the plane of the input face (under the 0-2
   split of input quads) whose centroid is nearest. The points moved in one
   round share no face (one Luby round on hashed ranks), so each face sees at
   most one move; a move is kept only when its star then has fewer folding
   triangles, none that did not fold before, and no corner triangle whose
   smallest angle falls below ``min(before, 10 deg)``.
2. a quad that still folds under one split but not under the other becomes the
   two triangles of the good split (the face count grows by one per quad),
   unless that diagonal is already an edge (a third face on it);
3. when that leaves more faces than the target, up to that many pairs of
   triangles are merged into quads that fold under neither split (not across a
   feature edge, nor along a diagonal just split).

Folds can remain: a face whose corners are all feature or locked points cannot
be relaxed (a few such triangles on Suzanne at 30 %), and the count is
reported. The measure is the nearest-centroid one, so on thin parts (two
sheets closer than the face size) a face can count as folding when all its
nearest input faces are on the other sheet.
"""

from __future__ import annotations

import numpy as np

from ..model.geometry import cross3
from ._topo import in_sorted, pack, unit

_CORNER_TRIS = ((0, 1, 2), (0, 2, 3), (1, 2, 3), (1, 3, 0))  # split 0-2: rows 0, 1; split 1-3: rows 2, 3
_STEPS = (1.0, 0.5, 0.25)
_ANGLE_FLOOR = np.sin(np.radians(10.0))  # moves never push a corner triangle below min(before, 10 deg)


class _Reference:
    """Input surface as face centroids (kd-tree) and unit normals, once per way of
    splitting its quads: an input quad bent along one diagonal has triangles far
    apart in normal, and the host's split of the input is not known, so a face
    must pass against both (measured on Suzanne's nose: an output triangle equal
    to one triangle of an input quad faced away from PyMeshLab's split of it)."""

    def __init__(self, points, tris, quads=None, k=4):
        from scipy.spatial import cKDTree

        P = np.asarray(points, np.float64)
        t = np.asarray(tris, np.int64).reshape(-1, 3)
        q = np.zeros((0, 4), np.int64) if quads is None else np.asarray(quads, np.int64).reshape(-1, 4)
        self.refs = []
        if len(q) and _planar(P, q):
            # both splits give the same normal: one entry per polygon (a UV sphere's
            # trapezoids; tree and queries at a quarter of the two-split size)
            c = np.concatenate([P[t].mean(axis=1), P[q].mean(axis=1)])
            X = P[q]
            nrm = np.concatenate([cross3(P[t[:, 1]] - P[t[:, 0]], P[t[:, 2]] - P[t[:, 0]]),
                                  cross3(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1])])
            self.refs.append((c, unit(nrm), cKDTree(c)))
        else:
            splits = [t] if len(q) == 0 else [np.concatenate([t, q[:, [0, 1, 2]], q[:, [0, 2, 3]]]),
                                              np.concatenate([t, q[:, [1, 2, 3]], q[:, [1, 3, 0]]])]
            for rt in splits:
                X = P[rt]
                c = X.mean(axis=1)
                self.refs.append((c, unit(cross3(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])), cKDTree(c)))
        self.k = min(k, len(self.refs[0][0]))

    def best_cos(self, P, T):
        """(F,) for triangles T (F, 3) on points P: the largest cosine between their
        normal and the normals of the k input faces nearest their centroid, the
        smaller over the input's splits (-2 for a degenerate triangle)."""
        if len(T) == 0:
            return np.zeros(0)
        X = P[T]
        nn = cross3(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
        ln = np.linalg.norm(nn, axis=1)
        nu = nn / np.maximum(ln, 1e-300)[:, None]
        cen = X.mean(axis=1)
        cos = np.full(len(T), np.inf)
        for _, rn, tree in self.refs:
            _, idx = tree.query(cen, k=self.k, workers=-1)
            cos = np.minimum(cos, np.einsum("fi,fki->fk", nu, rn[idx.reshape(len(T), -1)]).max(axis=1))
        return np.where(ln > 0, cos, -2.0)

    def project(self, X):
        """Points X (M, 3) projected onto the plane of the input face nearest each."""
        c, rn, tree = self.refs[0]
        _, i = tree.query(X, k=1)
        n = rn[i]
        return X - np.einsum("mi,mi->m", X - c[i], n)[:, None] * n


def _planar(P, q, tol=1e-3):
    """True when every quad of q (M, 4) on points P is planar: its corner 3 within
    ``tol`` x its diagonal of the plane of corners 0, 1, 2 (then all four corner
    triangles have one normal)."""
    X = P[q]
    n = unit(cross3(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]))
    off = np.abs(np.einsum("ij,ij->i", X[:, 3] - X[:, 0], n))
    return bool((off <= tol * np.linalg.norm(X[:, 2] - X[:, 0], axis=1)).all())


def _sub_tris(quads, tris):
    """(F3 + 4 F4, 3) triangles: the triangles, then the four corner triangles of each quad
    (quad f's rows at F3 + 4 f + r, r as in ``_CORNER_TRIS``)."""
    parts = [np.asarray(tris, np.int64).reshape(-1, 3)]
    q = np.asarray(quads, np.int64).reshape(-1, 4)
    if len(q):
        parts.append(np.stack([q[:, list(c)] for c in _CORNER_TRIS], axis=1).reshape(-1, 3))
    return np.concatenate(parts)


def folded_faces(P, quads, tris, ref: _Reference, max_deg=90.0):
    """Folding state of each face: (F3,) bool for the triangles, (F4, 2) bool for the
    quads (column 0: split 0-2 folds, column 1: split 1-3 folds)."""
    S = _sub_tris(quads, tris)
    bad = ref.best_cos(P, S) < np.cos(np.radians(max_deg))
    F3 = len(tris)
    return bad[:F3], np.stack(_split_folds(bad[F3:]), axis=1)


def _split_folds(bad_corners):
    """Per quad, from its corner triangles' folding flags (4 F4,): (F4,) split 0-2
    folds, (F4,) split 1-3 folds."""
    bq = bad_corners.reshape(-1, 4)
    return bq[:, 0] | bq[:, 1], bq[:, 2] | bq[:, 3]


def _polygon_edges(quads, tris):
    """Directed polygon edges both ways: (2E,) from, (2E,) to."""
    from .quality import polygon_edges

    e, _ = polygon_edges({"quad": quads, "triangle": tris})
    return np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]])


def _sin_min_angle(P, T):
    """(F,) sine of the smallest angle of triangles T (F, 3) (:func:`.coarsen._sin_min_angle`)."""
    from .coarsen import _sin_min_angle as sin_min

    return sin_min(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])[0]


def _neighbour_centroids(P, a, b):
    """(n, 3) centroid of each point's polygon-edge neighbours (edges a -> b, both ways)."""
    n = len(P)
    cnt = np.maximum(np.bincount(a, minlength=n), 1)
    return np.stack([np.bincount(a, weights=P[b, i], minlength=n) for i in range(3)], axis=1) / cnt[:, None]


def _vertex_normals(P, tris, quads, at):
    """(N, 3) unit area-weighted normals of the input points ``at`` (M,); a quad
    counts through the cross product of its diagonals, i.e. twice its vector area.
    Only the faces touching those points are summed, so the other rows are partial
    sums (zero or not): use the rows of ``at`` only."""
    need = np.zeros(len(P), bool)
    need[at] = True
    acc = np.zeros((len(P), 3))
    for F, nn in ((tris, lambda X: cross3(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])),
                  (quads, lambda X: cross3(X[:, 2] - X[:, 0], X[:, 3] - X[:, 1]))):
        if len(F):
            F = F[need[F].any(axis=1)]
            v = nn(P[F])
            for k in range(F.shape[1]):
                for i in range(3):
                    acc[:, i] += np.bincount(F[:, k], weights=v[:, i], minlength=len(P))
    return unit(acc)


def _independent(cand, S, seed):
    """Subset of candidate points (mask (n,)) of which no two share a triangle of S
    (F, 3): a candidate is kept when its hashed rank is the smallest among the
    candidates of every triangle it is in."""
    n = len(cand)
    rank = np.full(n, np.inf)
    ids = np.flatnonzero(cand)
    rank[ids] = ((ids + 1 + seed) * 2654435761 % 4294967291).astype(np.float64)
    tmin = rank[S].min(axis=1)
    lose = cand[S] & (rank[S] > tmin[:, None])
    out = cand.copy()
    out[S[lose]] = False
    return out


def unfold(P, quads, tris, ref_points, ref_tris, ref_quads, movable, point_parent, *,
           max_deg=90.0, screen_deg=80.0, rounds=12, target_faces=None, feature_edges=None):
    """Repair faces that fold against the input surface (see the module docstring).

    Parameters
    ----------
    P : (n, 3) float64 coarse points; quads : (F4, 4) int64; tris : (F3, 3) int64
    ref_points : (N, 3) float64, ref_tris : (M3, 3) int64, ref_quads : (M4, 4) int64 -- the input
    movable : (n,) bool, points that may move (free points: no feature edge, not locked)
    point_parent : (n,) int64 input point each coarse point descends from
    target_faces : int or None; when the splits leave more faces than this, up to that
        many pairs of triangles (not across ``feature_edges`` (K, 2), nor along a
        diagonal just split) are merged into quads that fold under neither split
        (:func:`.quads.recombine`'s shape rules: bend <= 40 deg, corners 25-150 deg)

    Screen: when no corner triangle is more than ``screen_deg`` from the input
    normal at one of its corners' parents, nothing is measured (the kd-trees of the
    input, one per way of splitting its quads, are the cost of the step; the screen
    is a pass over the output's corner triangles); otherwise every face is. At 45
    deg the two pole triangles of Blender's UV sphere (60 deg from the pole's
    normal) set it off, hence 80 deg.

    Returns
    -------
    P (n, 3), quads (F4', 4), tris (F3', 3), info dict: moved (points), split (quads),
    folded_before, folded_after (faces: a triangle that folds, a quad that folds
    under at least one split before / under both, or under one that could not be
    split, after; -1 for both when the screen passed and nothing was measured)
    """
    P = np.array(P, np.float64, copy=True)
    quads = np.asarray(quads, np.int64).reshape(-1, 4)
    tris = np.asarray(tris, np.int64).reshape(-1, 3)
    P0 = np.asarray(ref_points, np.float64)
    rt = np.asarray(ref_tris, np.int64).reshape(-1, 3)
    rq = np.asarray(ref_quads, np.int64).reshape(-1, 4)
    info = {"folded_before": -1, "moved": 0, "split": 0, "folded_after": -1, "paired": 0}
    S = _sub_tris(quads, tris)
    n, F3 = len(P), len(tris)
    if len(S) == 0:
        return P, quads, tris, info
    # screen: corner triangles against the input normals at their corners' parents
    par = np.asarray(point_parent, np.int64)
    VN = _vertex_normals(P0, rt, rq, par)
    X = P[S]
    nn = cross3(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    area = np.linalg.norm(nn, axis=1)
    c_min = np.einsum("fi,fki->fk", nn / np.maximum(area, 1e-300)[:, None], VN[par[S]]).min(axis=1)
    # a quad's corner triangle of under 1 % of its largest is a sliver whose normal is
    # noise and which draws nothing (on Blender's UV sphere a near-degenerate quad at a
    # pole would set the screen off and pay the whole measure)
    big = np.ones(len(S), bool)
    if len(quads):
        aq = area[F3:].reshape(-1, 4)
        big[F3:] = (aq >= 0.01 * aq.max(axis=1, keepdims=True)).ravel()
    if not ((c_min < np.cos(np.radians(screen_deg))) & big).any():
        return P, quads, tris, info
    # something looks turned: measure every face against the whole input (on thin parts,
    # Suzanne's ears, the input faces nearest a face can be those of the other side
    # while its corners agree with their parents, so the screen alone would miss them)
    ref = _Reference(P0, rt, rq)
    cmax = np.cos(np.radians(max_deg))
    bad = ref.best_cos(P, S) < cmax
    info["folded_before"] = int(bad[:F3].sum() + bad[F3:].reshape(-1, 4).any(axis=1).sum())
    ea, eb = _polygon_edges(quads, tris)
    step = 0
    fails = 0
    for r in range(rounds * len(_STEPS)):
        if not bad.any() or fails == len(_STEPS):
            break
        cand = np.zeros(n, bool)
        cand[S[bad].ravel()] = True
        cand &= movable
        if not cand.any():
            break
        ids = np.flatnonzero(_independent(cand, S, r))
        cen = _neighbour_centroids(P, ea, eb)
        X = ref.project(P[ids] + _STEPS[step] * (cen[ids] - P[ids]))
        # star triangles of the moved points (each holds at most one of them)
        owner = np.full(n, -1)
        owner[ids] = np.arange(len(ids))
        o = owner[S].max(axis=1)
        hit = np.flatnonzero(o >= 0)
        oh = o[hit]
        Pn = P.copy()
        Pn[ids] = X
        bad_new = ref.best_cos(Pn, S[hit]) < cmax
        was = bad[hit]
        fixed = np.bincount(oh, weights=(was & ~bad_new).astype(float), minlength=len(ids))
        broke = np.bincount(oh, weights=(~was & bad_new).astype(float), minlength=len(ids))
        # smallest angle of each star, before and after (per moved point)
        s_before = np.full(len(ids), np.inf)
        s_after = np.full(len(ids), np.inf)
        np.minimum.at(s_before, oh, _sin_min_angle(P, S[hit]))
        np.minimum.at(s_after, oh, _sin_min_angle(Pn, S[hit]))
        shape_ok = s_after >= np.minimum(s_before, _ANGLE_FLOOR) * (1.0 - 1e-9)
        acc = (broke == 0) & (fixed > 0) & shape_ok
        if acc.any():
            P[ids[acc]] = X[acc]
            keep = acc[oh]
            bad[hit[keep]] = bad_new[keep]
            info["moved"] += int(acc.sum())
            fails = 0
            step = 0
        else:
            fails += 1
            step = (step + 1) % len(_STEPS)
    b02, b13 = _split_folds(bad[F3:])
    split = b02 ^ b13  # folds under exactly one split: keep the other as two triangles
    if split.any():
        # not when the good diagonal is already an edge (it would get a third face)
        diag_a = np.where(b02, quads[:, 1], quads[:, 0])
        diag_b = np.where(b02, quads[:, 3], quads[:, 2])
        split &= ~in_sorted(pack(diag_a, diag_b, n), np.sort(pack(ea[ea < eb], eb[ea < eb], n)))
    if split.any():
        q = quads[split]
        g02 = ~b02[split]
        t1 = np.where(g02[:, None], q[:, [0, 1, 2]], q[:, [1, 2, 3]])
        t2 = np.where(g02[:, None], q[:, [0, 2, 3]], q[:, [1, 3, 0]])
        tris = np.concatenate([tris, t1, t2])
        info["split"] = int(split.sum())
    info["folded_after"] = int(bad[:F3].sum() + ((b02 | b13) & ~split).sum())
    info["paired"] = 0
    if split.any():
        quads = quads[~split]
        over = len(quads) + len(tris) - target_faces if target_faces is not None else 0
        if over > 0:
            fk = np.zeros((0, 2), np.int64) if feature_edges is None else np.asarray(feature_edges, np.int64)
            keep_e = np.concatenate([fk.reshape(-1, 2), np.stack([diag_a[split], diag_b[split]], axis=1)])
            quads, tris, info["paired"] = _pair_back(P, quads, tris, ref, keep_e, over, cmax)
    return P, quads, tris, info


def _pair_back(P, quads, tris, ref, keep_edges, max_pairs, cmax):
    """Merge up to ``max_pairs`` pairs of triangles into quads (:func:`.quads.recombine`),
    never across ``keep_edges`` (K, 2), keeping only quads that fold under neither
    split. Returns quads, tris, pairs merged."""
    from .quads import recombine

    n = len(P)
    k = np.unique(np.minimum(keep_edges[:, 0], keep_edges[:, 1]) * n + np.maximum(keep_edges[:, 0], keep_edges[:, 1]))
    out = recombine(P, tris, feature_keys=k)
    q = out["quad"]
    if len(q) == 0:
        return quads, tris, 0
    ok = ~(ref.best_cos(P, _sub_tris(q, np.zeros((0, 3), np.int64))) < cmax).reshape(-1, 4).any(axis=1)
    q = q[ok][:max_pairs]
    if len(q) == 0:
        return quads, tris, 0
    from .chords import covered_triangles

    used = covered_triangles(tris, q)
    if used.sum() != 2 * len(q):
        return quads, tris, 0
    return np.concatenate([quads, q]), tris[~used], len(q)
