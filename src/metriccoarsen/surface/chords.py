"""Quad-preserving coarsening: poly-chord collapses and quad-diagonal collapses.

A *chord* is a maximal sequence of quads joined through opposite edges (Daniels
et al. 2008; Bommes et al. 2013). Its *rungs* are the edges it crosses (local
edges ``d`` and ``d + 2`` of each of its quads, ``d`` the chord's direction in
that quad). Collapsing every rung of a chord at once (each rung's two points
merge) makes the chord's quads vanish and leaves every other quad a quad; a
triangle on a terminal rung vanishes too. A *diagonal collapse* merges two
opposite corners of one quad: that quad vanishes, its neighbours stay quads.

One pass (all vectorised; Python loops only over passes, Luby rounds and the
prune iterations of the dry run):

1. polygon edge table (quads + triangles), feature classes of the points
   (free / curve / corner, as in :mod:`.coarsen`);
2. chords = connected components of the (quad, direction) graph
   (``scipy.sparse.csgraph``); a chord is *invalid* when it crosses itself, a
   point lies on two of its rungs, a rung is non-manifold or a rung cannot be
   placed (corner-corner; a curve point leaving its curve);
3. rung placement: free-free -> best of {a, b, midpoint, QEM optimum}; a
   constrained point keeps its position; curve-curve only along a feature edge;
   cost of a chord = largest rung quadric error (normalised by tol^2 x mean face
   area) + ``shape_weight`` x mean squared rung length over the target size;
4. independent set of chords that share no point: Luby rounds on the
   (chord, point) incidences with the rank of the cost (ties broken by a fixed
   hash); winners are trimmed in rank order so the face count does not
   overshoot the target;
5. group validation (dry run): merge, then faces that are not meant to vanish
   must keep all their points, no edge may get more than two faces, no two faces
   may have the same points, no interior point may be left with two edges, no
   face normal may turn by more than ``max_normal_deg``, no quad may become
   non-convex; every group touching a bad face is dropped and the rest is
   checked again;
6. when the remaining face count to remove is below the smallest chord (or no
   chord is valid), the same machinery runs on quad diagonals (one face each),
   then on edges between two triangles (both vanish, quads stay quads);
7. when every operator stalls above the target, the weakest creases are relaxed
   (:func:`_relax_creases`: crease edges whose dihedral angle on the current mesh
   is below ``feature_angle + k x crease_step_deg``, up to ``crease_max_deg``;
   borders and user feature edges never), the corners are recomputed and the
   operators go on; the creases' constraint planes stay in the quadrics, which
   holds the shape. Then the normal-turn limit is relaxed, then triangle pairs
   are merged into quads. Within 0.5 % of the target the loop just stops.

Reductions use sorting + ``reduceat``/``bincount`` rather than ``ufunc.at``
(slow on numpy 1.26, which Blender bundles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..model.geometry import cross3
from ._topo import in_sorted, pack, unit
from .coarsen import _CI, _CJ, _compact, _copt

_HASH = np.uint64(0x9E3779B97F4A7C15)


def _hash01(i: np.ndarray) -> np.ndarray:
    """Deterministic pseudo-random numbers in [0, 1) from integer ids (M,) -> (M,) float64."""
    x = (np.asarray(i, np.uint64) + np.uint64(1)) * _HASH
    x ^= x >> np.uint64(29)
    x *= np.uint64(0xBF58476D1CE4E5B9)
    x ^= x >> np.uint64(32)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def group_min(keys: np.ndarray, vals: np.ndarray, n: int, fill) -> np.ndarray:
    """(n,) minimum of ``vals`` per key (``fill`` where a key has none), by sorting."""
    out = np.full(n, fill, dtype=np.asarray(vals).dtype)
    if len(keys) == 0:
        return out
    o = np.argsort(keys, kind="stable")
    k = keys[o]
    st = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    out[k[st]] = np.minimum.reduceat(vals[o], st)
    return out


def _tri_planes(X0, X1, X2):
    """Planes of triangles given by corner rows X0, X1, X2 (3, M): list of the four
    plane coefficients (nx, ny, nz, d) as (M,) arrays, and the areas (M,)."""
    nn = _cross_rows(X1 - X0, X2 - X0)
    l = np.sqrt(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2])
    nu = nn / np.where(l > 0, l, 1.0)
    d = -(nu[0] * X0[0] + nu[1] * X0[1] + nu[2] * X0[2])
    return [nu[0], nu[1], nu[2], d], 0.5 * l


def _quadrics_area(points, quads, tris, fa=None, fb=None, fface_normal=None):
    """Garland-Heckbert quadrics in compact form (10, n) float64 (rows q00 q01 q02 q03
    q11 q12 q13 q22 q23 q33, as :func:`.coarsen._compact`) from the face planes (quads
    through their two triangles (0,1,2), (0,2,3)), area weighted, plus planes through
    feature edges ``fa-fb`` perpendicular to the surface (normal ``fface_normal``
    (K, 3)), accumulated with ``bincount`` (a quad's corners 0 and 2 take the sum of
    its two triangles' quadrics). Returns (C, total area)."""
    n = len(points)
    PT = np.ascontiguousarray(np.asarray(points, np.float64).T)
    C = np.zeros((10, n))

    def acc(idx_cols, coefs):
        # idx_cols: list of (M,) point columns; coefs: list (same length) of callables r -> (M,)
        for r in range(10):
            for ix, cf in zip(idx_cols, coefs):
                C[r] += np.bincount(ix, weights=cf(r), minlength=n)

    total = 0.0
    areas = []
    if len(tris):
        tc = [np.ascontiguousarray(tris[:, k]) for k in range(3)]
        pl, ar = _tri_planes(PT[:, tc[0]], PT[:, tc[1]], PT[:, tc[2]])
        V = [ar * pl[i] * pl[j] for i, j in zip(_CI, _CJ)]
        acc(tc, [lambda r: V[r]] * 3)
        areas.append(ar)
    if len(quads):
        qc = [np.ascontiguousarray(quads[:, k]) for k in range(4)]
        X = [PT[:, c] for c in qc]
        plA, arA = _tri_planes(X[0], X[1], X[2])
        plB, arB = _tri_planes(X[0], X[2], X[3])
        VA = [arA * plA[i] * plA[j] for i, j in zip(_CI, _CJ)]
        VB = [arB * plB[i] * plB[j] for i, j in zip(_CI, _CJ)]
        for r in range(10):
            s02 = VA[r] + VB[r]
            C[r] += np.bincount(qc[0], weights=s02, minlength=n)
            C[r] += np.bincount(qc[2], weights=s02, minlength=n)
            C[r] += np.bincount(qc[1], weights=VA[r], minlength=n)
            C[r] += np.bincount(qc[3], weights=VB[r], minlength=n)
        areas += [arA, arB]
    area = np.concatenate(areas) if areas else np.zeros(0)
    total = float(area.sum())
    if fa is not None and len(fa):
        fa = np.asarray(fa, np.int64)
        fb = np.asarray(fb, np.int64)
        e = PT[:, fb] - PT[:, fa]
        cn = _unit_rows(_cross_rows(e, np.ascontiguousarray(np.asarray(fface_normal, np.float64).T)))
        l2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
        we = l2 * 10.0 * max(float(area.mean()) if len(area) else 0.0, 1e-300) / max(float(l2.mean()), 1e-300)
        Xa = PT[:, fa]
        pl = [cn[0], cn[1], cn[2], -(cn[0] * Xa[0] + cn[1] * Xa[1] + cn[2] * Xa[2])]
        V = [we * pl[i] * pl[j] for i, j in zip(_CI, _CJ)]
        acc([fa, fb], [lambda r: V[r]] * 2)
    return C, total


def _qerr_sum(C, a, b, x):
    """h^T (Q[a] + Q[b]) h with h = (x, 1): C (10, n) compact quadrics, a, b (M,) int,
    x (3, M) component rows -> (M,) float64 (not clipped)."""
    x0, x1, x2 = x[0], x[1], x[2]
    S = [C[r][a] + C[r][b] for r in range(10)]
    return (S[0] * x0 * x0 + S[4] * x1 * x1 + S[7] * x2 * x2
            + 2.0 * (S[1] * x0 * x1 + S[2] * x0 * x2 + S[5] * x1 * x2 + S[3] * x0 + S[6] * x1 + S[8] * x2) + S[9])


class _Edges:
    """Polygon edge table of quads (F4, 4) + triangles (F3, 3) on n points.

    Half-edge h < 4 F4 is local edge h % 4 (points k, k+1) of quad h // 4; the
    others are local edge (h - 4 F4) % 3 of triangle (h - 4 F4) // 3.
    Attributes: a, b (E,) with a < b; keys (E,) sorted; cnt (E,); he (H,) edge of
    each half-edge; h0, h1 (E,) first two half-edges of each edge (-1: none)."""

    def __init__(self, quads, tris, n):
        A = np.concatenate([np.asarray(quads, np.int64).ravel(), np.asarray(tris, np.int64).ravel()])
        B = np.concatenate([np.asarray(quads, np.int64)[:, [1, 2, 3, 0]].ravel(),
                            np.asarray(tris, np.int64)[:, [1, 2, 0]].ravel()])
        lo = np.minimum(A, B)
        hi = np.maximum(A, B, out=B)
        k = lo * n
        k += hi
        o = np.argsort(k, kind="stable")
        ks = k[o]
        H = len(ks)
        first = np.empty(H, bool)
        first[:1] = True
        np.not_equal(ks[1:], ks[:-1], out=first[1:])
        st = np.flatnonzero(first)
        cnt = np.empty(len(st), np.int64)
        cnt[:-1] = st[1:] - st[:-1]
        cnt[-1:] = H - st[-1:]
        he = np.empty(H, np.int64)
        he[o] = np.repeat(np.arange(len(st)), cnt)
        self.keys = ks[st]
        self.h0 = o[st]
        self.a, self.b = lo[self.h0], hi[self.h0]
        self.cnt = cnt
        self.he = he
        self.h1 = np.where(cnt >= 2, o[np.minimum(st + 1, H - 1)], -1)
        self.nq = len(quads)


def _face_of(h, nq):
    """Face of half-edges h (M,) of an :class:`_Edges` table with ``nq`` quads: the
    quads first, then the triangles (M,) int64."""
    return np.where(h < 4 * nq, h // 4, nq + (h - 4 * nq) // 3)


def _edges(st) -> _Edges:
    """Edge table of the current faces of ``st`` (reused when the last commit applied
    exactly the merges its validation checked: that table already describes them)."""
    c = getattr(st, "_E", None)
    if c is not None and c[1] is st.quads and c[2] is st.tris:
        return c[0]
    E = _Edges(st.quads, st.tris, st.n)
    st._E = (E, st.quads, st.tris)
    return E


def _classes(E: _Edges, fkeys, lock, n, dangling_moves=True):
    feat = in_sorted(E.keys, fkeys) | (E.cnt == 1)
    fval = np.bincount(E.a[feat], minlength=n) + np.bincount(E.b[feat], minlength=n)
    free = (fval == 0) & ~lock
    curve = ((fval == 2) | ((fval == 1) & dangling_moves)) & ~lock
    return feat, free, curve


def _cerr_T(C, x):
    """Quadric error (M,) of positions x (3, M) under compact quadrics C (10, M)."""
    x0, x1, x2 = x[0], x[1], x[2]
    e = (C[0] * x0 * x0 + C[4] * x1 * x1 + C[7] * x2 * x2
         + 2.0 * (C[1] * x0 * x1 + C[2] * x0 * x2 + C[5] * x1 * x2 + C[3] * x0 + C[6] * x1 + C[8] * x2) + C[9])
    return np.maximum(e, 0.0)


def _place(a, b, is_feat_edge, free, curve, P, C):
    """Placement of merges a-b (M,): keep (M,) point kept, gone (M,) point removed,
    x (M, 3) position, err (M,) quadric error (inf: not allowed). P (n, 3) points,
    C (10, n) compact quadrics."""
    fa, fb = free[a], free[b]
    ca, cb = curve[a], curve[b]
    Cs = C[:, a] + C[:, b]  # (10, M) summed quadrics
    PT = P.T
    pa, pb = PT[:, a], PT[:, b]  # (3, M)
    mid = 0.5 * (pa + pb)
    both = fa & fb
    # keep a: b must be free, or b a curve point moving along a feature edge onto a
    keep_a_ok = both | (fb & ~fa) | (cb & is_feat_edge & ~fa)
    keep_b_ok = both | (fa & ~fb) | (ca & is_feat_edge & ~fb)
    INF = np.inf
    e_a = np.where(keep_a_ok, _cerr_T(Cs, pa), INF)
    e_b = np.where(keep_b_ok, _cerr_T(Cs, pb), INF)
    e_m = np.where(both, _cerr_T(Cs, mid), INF)
    xo, okq = _copt(Cs, mid.T)
    xo = np.ascontiguousarray(xo.T)
    dd = xo - mid
    L2 = ((pb - pa) ** 2).sum(axis=0)
    okq &= both & ((dd * dd).sum(axis=0) < 0.5625 * L2)
    e_o = np.where(okq, _cerr_T(Cs, xo), INF)
    allc = np.stack([e_a, e_b, e_m, e_o])
    ch = np.argmin(allc, axis=0)
    err = np.choose(ch, allc)
    x = np.where(ch == 0, pa, np.where(ch == 1, pb, np.where(ch == 2, mid, xo)))
    keep = np.where(ch == 0, a, b)
    gone = np.where(ch == 0, b, a)
    return keep, gone, np.ascontiguousarray(x.T), err


def _newell(Pq):
    """Normals (M, 3) (not unit) of polygons Pq (M, k, 3)."""
    d1 = Pq[:, 2] - Pq[:, 0]
    d2 = Pq[:, 3] - Pq[:, 1] if Pq.shape[1] == 4 else Pq[:, 2] - Pq[:, 1]
    if Pq.shape[1] == 3:
        d2 = Pq[:, 2] - Pq[:, 1]
        d1 = Pq[:, 1] - Pq[:, 0]
    return cross3(d1, d2)


class QuadState:
    """Mutable state of the quad coarsener (arrays replaced, never modified in place
    by callers). ``Q``: quadrics, (n, 4, 4) or compact (10, n); kept compact as ``C``."""

    def __init__(self, P, quads, tris, fedges, lock, Q):
        self.P, self.quads, self.tris, self.fedges, self.lock = P, quads, tris, fedges, lock
        Q = np.asarray(Q, np.float64)
        self.C = _compact(Q) if Q.ndim == 3 else np.ascontiguousarray(Q)
        self.n = len(P)
        self.f2c = np.arange(len(P))
        self.orig = np.arange(len(P))
        self.hard = np.ones(len(fedges), bool)  # feature edges never relaxed (borders, user)
        self.lock0 = np.zeros(len(P), bool)  # points locked for good (non-manifold)
        self._E = None  # (_Edges, quads, tris): edge table of the current faces
        self._E_val = None  # (_Edges, keep, gone): table of the faces after the last validated merges

    @property
    def n_faces(self):
        return len(self.quads) + len(self.tris)


def _apply_merges(st: QuadState, keep, gone, x):
    """Merged faces (without compaction): returns remap (n,), quads', tris', P'."""
    remap = np.arange(st.n)
    remap[gone] = keep
    P = st.P.copy()
    P[keep] = x
    return remap, remap[st.quads], remap[st.tris], P


def _distinct(F):
    """(M,) number of distinct entries per row of F (M, k), by pairwise comparisons
    of the columns (much faster than a row sort for k <= 4)."""
    k = F.shape[1]
    cols = [np.ascontiguousarray(F[:, i]) for i in range(k)]
    out = np.ones(len(F), np.int64)
    for i in range(1, k):
        new = cols[i] != cols[0]
        for j in range(1, i):
            new &= cols[i] != cols[j]
        out += new
    return out


def _sorted_cols(F):
    """Columns of F (M, 3|4) int sorted per row (sorting network), as a list of (M,)."""
    c = [np.ascontiguousarray(F[:, i]) for i in range(F.shape[1])]
    net = ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2)) if len(c) == 4 else ((0, 1), (1, 2), (0, 1))
    for i, j in net:
        c[i], c[j] = np.minimum(c[i], c[j]), np.maximum(c[i], c[j])
    return c


def _cross_rows(u, v):
    """Cross products of (3, M) component rows -> (3, M)."""
    return np.stack([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def _face_normals_T(PT, F):
    """Newell normals (3, M) (not unit) of faces F (M, 3|4) on points PT (3, n)."""
    if F.shape[1] == 4:
        return _cross_rows(PT[:, F[:, 2]] - PT[:, F[:, 0]], PT[:, F[:, 3]] - PT[:, F[:, 1]])
    X0 = PT[:, F[:, 0]]
    return _cross_rows(PT[:, F[:, 1]] - X0, PT[:, F[:, 2]] - X0)


def _unit_rows(v):
    """(3, M) rows scaled to unit columns (zero columns stay zero)."""
    l = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return v / np.where(l > 0, l, 1.0)


def _bad_quads_T(PT, F, n_old, cosmax):
    """(M,) quads F (M, 4) on points PT (3, n) that turn by more than acos(cosmax)
    from the unit normals n_old (3, M), are degenerate (normal ~ 0 relative to the
    spread of the corners) or fold under both diagonal splits."""
    X = [PT[:, F[:, k]] for k in range(4)]
    nn = _cross_rows(X[2] - X[0], X[3] - X[1])
    nl = np.sqrt((nn * nn).sum(axis=0))
    cosn = (nn * n_old).sum(axis=0) / np.maximum(nl, 1e-300)
    m = 0.25 * (X[0] + X[1] + X[2] + X[3])
    spread = sum(((Xk - m) ** 2).sum(axis=0) for Xk in X)
    e = [X[(k + 1) % 4] - X[k] for k in range(4)]
    # corner k convex <=> triangle (k-1, k, k+1) faces nn; split 0-2 uses corners 1, 3
    up = [(_cross_rows(e[k - 1], e[k]) * nn).sum(axis=0) > 0 for k in range(4)]
    folded = ~((up[1] & up[3]) | (up[0] & up[2]))
    return (cosn < cosmax) | (nl <= 1e-12 * spread) | folded, nn


def _validate(st: QuadState, groups, keep, gone, x, vanish_q, vanish_t, maxn_deg, n_groups):
    """Dry-run validation of merge groups (keep/gone/x per merge, groups (M,) group id),
    with vanish_q/vanish_t the (F4,)/(F3,) group id of faces meant to vanish (-1 none).
    Returns a (n_groups,) bool mask of accepted groups."""
    ok = np.ones(n_groups, bool)
    n = st.n
    st._E_val = None
    cosmax = np.cos(np.radians(maxn_deg))
    # old normals (3, F) unit
    cN = getattr(st, "_N", None)
    if cN is not None and cN[2] is st.quads and cN[3] is st.tris:
        nq_old, nt_old = cN[0], cN[1]  # left by the last validated commit (same points, same formula)
    else:
        PT0 = np.ascontiguousarray(st.P.T)
        nq_old = _unit_rows(_face_normals_T(PT0, st.quads)) if len(st.quads) else np.zeros((3, 0))
        nt_old = _unit_rows(_face_normals_T(PT0, st.tris)) if len(st.tris) else np.zeros((3, 0))
    nq_new = nt_new = None
    for _ in range(8):
        sel = ok[groups]
        if not sel.any():
            break
        k, g, xx = keep[sel], gone[sel], x[sel]
        gid = np.full(n, -1)
        gid[k] = groups[sel]
        gid[g] = groups[sel]
        remap, Q4, T3, P = _apply_merges(st, k, g, xx)
        vq = (vanish_q >= 0) & ok[np.maximum(vanish_q, 0)]
        vt = (vanish_t >= 0) & ok[np.maximum(vanish_t, 0)]
        dq = _distinct(Q4) if len(Q4) else np.zeros(0, np.int64)
        dt = _distinct(T3) if len(T3) else np.zeros(0, np.int64)
        bad_q = np.where(vq, dq > 3, dq < 4)
        bad_t = np.where(vt, dt > 2, dt < 3)
        # surviving faces
        sq = ~vq & ~bad_q
        st3 = ~vt & ~bad_t
        touched_q = (gid[st.quads] >= 0).any(axis=1) & sq
        touched_t = (gid[st.tris] >= 0).any(axis=1) & st3
        PT = np.ascontiguousarray(P.T) if (touched_q.any() or touched_t.any()) else None
        if touched_q.any():
            iq = np.flatnonzero(touched_q)
            b, nn = _bad_quads_T(PT, Q4[iq], nq_old[:, iq], cosmax)
            nq_new = (iq, nn)
            bad_q[iq[b]] = True
        if touched_t.any():
            it_ = np.flatnonzero(touched_t)
            nn = _face_normals_T(PT, T3[it_])
            nl = np.sqrt((nn * nn).sum(axis=0))
            cosn = (nn * nt_old[:, it_]).sum(axis=0) / np.maximum(nl, 1e-300)
            b = cosn < cosmax
            nt_new = (it_, nn)
            bad_t[np.flatnonzero(touched_t)[b]] = True
        # topology of the surviving faces: non-manifold edges, duplicate faces, valence 2
        keepq = Q4[~vq]
        keept = T3[~vt]
        keepq_ok = ~bad_q[~vq]
        keept_ok = ~bad_t[~vt]
        # only faces with distinct points enter the edge table
        E = _Edges(keepq[keepq_ok], keept[keept_ok], n)
        badv = np.zeros(n, bool)
        nm = E.cnt > 2
        badv[E.a[nm]] = True
        badv[E.b[nm]] = True
        deg = np.bincount(E.a, minlength=n) + np.bincount(E.b, minlength=n)
        bord = np.zeros(n, bool)
        bord[E.a[E.cnt == 1]] = True
        bord[E.b[E.cnt == 1]] = True
        used = deg > 0
        badv |= used & (deg <= 2) & ~bord & (gid >= 0)
        # a touched quad whose diagonal is also an edge (would triangulate non-manifold)
        tq = np.flatnonzero(touched_q & ~bad_q)
        if len(tq):
            Qt = Q4[tq]
            dg = in_sorted(pack(Qt[:, 0], Qt[:, 2], n), E.keys) | in_sorted(pack(Qt[:, 1], Qt[:, 3], n), E.keys)
            kq = keepq[keepq_ok]
            dk = np.sort(np.concatenate([pack(kq[:, 0], kq[:, 2], n), pack(kq[:, 1], kq[:, 3], n)]))
            dd = np.unique(dk[1:][dk[1:] == dk[:-1]])
            dg |= in_sorted(pack(Qt[:, 0], Qt[:, 2], n), dd) | in_sorted(pack(Qt[:, 1], Qt[:, 3], n), dd)
            bad_q[tq[dg]] = True
        # duplicate faces (same point set): both are touched (an untouched face has no
        # merged point, a touched one has its kept point), so only those are compared
        for Fk, m in ((Q4, touched_q & ~bad_q), (T3, touched_t & ~bad_t)):
            if int(m.sum()) < 2:
                continue
            S = _sorted_cols(Fk[m])
            k1 = S[0] * n + S[1]
            k2 = S[2] * n + S[3] if len(S) == 4 else S[2]
            o = np.lexsort((k2, k1))
            a1, a2 = k1[o], k2[o]
            dup = np.flatnonzero((a1[1:] == a1[:-1]) & (a2[1:] == a2[:-1]))
            for c in S:
                badv[c[o[dup]]] = True
        # blame
        blame = np.concatenate([gid[st.quads[bad_q]].ravel(), gid[st.tris[bad_t]].ravel(),
                                gid[np.flatnonzero(badv)], gid[st.quads[bad_q]].ravel()])
        # faces of bad points (after remap): blame groups of any point of those faces
        if badv.any():
            fq = badv[Q4].any(axis=1)
            ft = badv[T3].any(axis=1)
            blame = np.concatenate([blame, gid[st.quads[fq]].ravel(), gid[st.tris[ft]].ravel()])
        blame = blame[blame >= 0]
        if len(blame) == 0:
            # unit normals of the surviving faces after these merges (for the next pass)
            NQ = nq_old.copy()
            if nq_new is not None:
                NQ[:, nq_new[0]] = _unit_rows(nq_new[1])
            NT = nt_old.copy()
            if nt_new is not None:
                NT[:, nt_new[0]] = _unit_rows(nt_new[1])
            st._E_val = (E, k, g, NQ[:, ~vq], NT[:, ~vt])
            return ok
        ok[np.unique(blame)] = False
    ok[:] = False
    return ok


def _luby(members, owner, rank, n_items, n_points, rounds=10, weight=None, need=None):
    """Independent items sharing no point. members (L,) point of each incidence,
    owner (L,) item of each incidence (duplicates allowed), rank (n_items,) int64
    (INT_MAX: not a candidate). Stops early once the accepted ``weight`` reaches
    ``need``. The incidences of items that are out (won or blocked) are dropped after
    every round. Returns accepted item ids sorted by rank."""
    BIG = np.iinfo(np.int64).max
    alive = rank < BIG
    acc = []
    o = np.argsort(members, kind="stable")
    m_s, own_s = members[o], owner[o]
    k = alive[own_s]
    m_s, own_s = m_s[k], own_s[k]
    got = 0
    for _ in range(rounds):
        if len(own_s) == 0:
            break
        first = np.empty(len(m_s), bool)
        first[0] = True
        np.not_equal(m_s[1:], m_s[:-1], out=first[1:])
        st = np.flatnonzero(first)
        r = rank[own_s]
        vmin = np.minimum.reduceat(r, st)[np.cumsum(first) - 1]
        # item wins if its rank equals the min at all of its points
        lose = np.zeros(n_items, bool)
        lose[own_s[vmin != r]] = True
        win = alive & ~lose
        if not win.any():
            break
        w = np.flatnonzero(win)
        acc.append(w)
        if need is not None:
            got += int(weight[w].sum())
            if got >= need:
                break
        # block: items sharing a point with a winner
        wp = np.zeros(n_points, bool)
        wp[m_s[win[own_s]]] = True
        alive[own_s[wp[m_s]]] = False
        k = alive[own_s]
        m_s, own_s = m_s[k], own_s[k]
    if not acc:
        return np.zeros(0, np.int64)
    a = np.concatenate(acc)
    return a[np.argsort(rank[a], kind="stable")]


def chord_pass(st: QuadState, need, *, qscale, h2, shape_weight, maxn_deg, min_size=1, pool_frac=None):
    """One pass of poly-chord collapses; returns (faces removed, groups accepted,
    smallest valid chord size or 0)."""
    n = st.n
    quads, tris = st.quads, st.tris
    F4 = len(quads)
    if F4 == 0:
        return 0, 0, 0
    E = _edges(st)
    feat, free, curve = _classes(E, st.fkeys, st.lock, n)
    H4 = 4 * F4
    # chord graph: node 2q + d; interior edges with two quad half-edges connect nodes
    two = (E.cnt == 2) & (E.h0 < H4) & (E.h1 < H4) & (E.h1 >= 0)
    h0, h1 = E.h0[two], E.h1[two]
    na = 2 * (h0 // 4) + (h0 % 4) % 2
    nb = 2 * (h1 // 4) + (h1 % 4) % 2
    NN = 2 * F4
    graph = sp.coo_matrix((np.ones(len(na)), (na, nb)), shape=(NN, NN)).tocsr()
    nc, lab = connected_components(graph, directed=False)
    size = np.bincount(lab, minlength=nc)
    bad = np.zeros(nc, bool)
    bad[lab[0::2][lab[0::2] == lab[1::2]]] = True  # self-crossing
    # rungs: edges of local index d, d+2 of node (q, d)
    qid = np.repeat(np.arange(F4), 2)
    d = np.tile([0, 1], F4)
    he_q = E.he[:H4].reshape(F4, 4)
    r1 = he_q[qid, d]
    r2 = he_q[qid, d + 2]
    rung = np.concatenate([r1, r2])
    rl = np.concatenate([lab, lab])
    chord_of_edge = np.full(len(E.keys), -1)
    chord_of_edge[rung] = rl
    re = np.flatnonzero(chord_of_edge >= 0)
    rc = chord_of_edge[re]
    bad[rc[E.cnt[re] > 2]] = True
    # a point on two rungs of the same chord
    pts = np.concatenate([E.a[re], E.b[re]])
    pc = np.concatenate([rc, rc])
    kk = np.sort(pc * n + pts)
    dupk = kk[1:][kk[1:] == kk[:-1]]
    bad[dupk // n] = True
    # placement allowed? (cheap); the cost uses the quadric error at the midpoint
    ra, rb = E.a[re], E.b[re]
    fa_, fb_ = free[ra], free[rb]
    allowed = (fa_ | fb_) | (feat[re] & (curve[ra] | curve[rb]))
    bad[rc[~allowed]] = True
    # terminal triangles (vanish with the chord)
    tri_h = E.he[H4:].reshape(-1, 3) if len(tris) else np.zeros((0, 3), np.int64)
    tri_ch = chord_of_edge[tri_h] if len(tris) else np.zeros((0, 3), np.int64)
    tri_vanish = tri_ch.max(axis=1) if len(tris) else np.zeros(0, np.int64)
    # a triangle on rungs of two chords, or two rungs of one: drop those chords
    if len(tris):
        nr = (tri_ch >= 0).sum(axis=1)
        mixed = (nr >= 2)
        bad[tri_ch[mixed][tri_ch[mixed] >= 0]] = True
    removed = size + np.bincount(tri_vanish[tri_vanish >= 0], minlength=nc)
    # cost
    PT = np.ascontiguousarray(st.P.T)
    pa, pb = PT[:, ra], PT[:, rb]  # (3, M) component rows
    dd = pa - pb
    dd *= dd
    L2 = (dd[0] + dd[1] + dd[2]) / h2
    # midpoint when both free, else the constrained end (weights exact: 0.5, 0, 1)
    w = np.where(fa_ & fb_, 0.5, np.where(fa_, 0.0, 1.0))
    xr = pa * w
    xr += pb * (1.0 - w)
    err = _qerr_sum(st.C, ra, rb, xr)
    emax = -group_min(rc, -np.maximum(err, 0.0), nc, 0.0)
    lmean = np.bincount(rc, weights=L2, minlength=nc) / np.maximum(np.bincount(rc, minlength=nc), 1)
    cost = emax / qscale + shape_weight * lmean
    valid = ~bad & (removed >= min_size)
    if not valid.any():
        return 0, 0, 0
    smallest = int(removed[valid].min())
    cand = valid & (removed <= need)
    if not cand.any():
        return 0, 0, smallest
    BIG = np.iinfo(np.int64).max
    pri = cost * (1.0 + 1e-3 * _hash01(np.arange(nc)))
    ci = np.flatnonzero(cand)
    ci = ci[np.argsort(pri[ci], kind="stable")]
    if pool_frac is not None:
        # only the cheapest chords compete (together up to pool_frac x need faces, at
        # least one): expensive chords wait until the cheap ones are used up
        cs = np.cumsum(removed[ci])
        ci = ci[: max(1, int(np.searchsorted(cs, pool_frac * need, side="right")))]
    rank = np.full(nc, BIG)
    rank[ci] = np.arange(len(ci))
    # (chord, point) incidences (duplicates are harmless for the independent set)
    # the rungs (each edge crossed by one chord) cover every point of the chord's quads
    acc = _luby(np.concatenate([ra, rb]), np.concatenate([rc, rc]), rank, nc, n, weight=removed, need=need)
    if len(acc) == 0:
        return 0, 0, smallest
    cs = np.cumsum(removed[acc])
    acc = acc[cs <= need]
    if len(acc) == 0:
        return 0, 0, smallest
    accm = np.zeros(nc, bool)
    accm[acc] = True
    sel = np.flatnonzero(accm[rc])
    keep, gone, x, perr = _place(ra[sel], rb[sel], feat[re[sel]], free, curve, st.P, st.C)
    fin = np.isfinite(perr)
    accm[rc[sel[~fin]]] = False
    keep, gone, x, sel = keep[fin], gone[fin], x[fin], sel[fin]
    m1 = accm[rc[sel]]  # rungs of chords that lost a rung above go with them
    keep, gone, x, sel = keep[m1], gone[m1], x[m1], sel[m1]
    vq = np.full(F4, -1)
    vq[qid] = np.where(accm[lab], lab, -1)  # both directions: last write wins, fine (one accepted at most)
    qlab = lab.reshape(F4, 2)
    vq = np.where(accm[qlab[:, 0]], qlab[:, 0], np.where(accm[qlab[:, 1]], qlab[:, 1], -1))
    vt = np.where((tri_vanish >= 0) & accm[np.maximum(tri_vanish, 0)], tri_vanish, -1) if len(tris) \
        else np.zeros(0, np.int64)
    m2 = accm[rc[sel]]
    keep, gone, x, sel = keep[m2], gone[m2], x[m2], sel[m2]
    okg = _validate(st, rc[sel], keep, gone, x, vq, vt, maxn_deg, nc)
    okg &= accm
    if not okg.any():
        return 0, 0, smallest
    s2 = okg[rc[sel]]
    return _commit(st, keep[s2], gone[s2], x[s2]), int(okg.sum()), smallest


def diagonal_pass(st: QuadState, need, *, qscale, h2, shape_weight, maxn_deg):
    """One pass of independent quad-diagonal collapses (each removes one quad)."""
    n = st.n
    quads = st.quads
    F4 = len(quads)
    if F4 == 0 or need <= 0:
        return 0, 0
    E = _edges(st)
    feat, free, curve = _classes(E, st.fkeys, st.lock, n)
    best = None
    for (i, j) in ((0, 2), (1, 3)):
        a, b = quads[:, i], quads[:, j]
        keep, gone, x, err = _place(a, b, np.zeros(F4, bool), free, curve, st.P, st.C)
        L2 = ((st.P[a] - st.P[b]) ** 2).sum(axis=1) / h2
        cost = err / qscale + shape_weight * L2
        if best is None:
            best = [keep, gone, x, cost]
        else:
            m = cost < best[3]
            best = [np.where(m, keep, best[0]), np.where(m, gone, best[1]), np.where(m[:, None], x, best[2]),
                    np.where(m, cost, best[3])]
    keep, gone, x, cost = best
    fin = np.isfinite(cost)
    if not fin.any():
        return 0, 0
    BIG = np.iinfo(np.int64).max
    ci = np.flatnonzero(fin)
    pri = cost[ci] * (1.0 + 1e-3 * _hash01(ci))
    # only the cheapest few times `need` compete
    npool = min(len(ci), max(4 * need, 16))
    if npool < len(ci):
        part = np.argpartition(pri, npool - 1)[:npool]
        ci, pri = ci[part], pri[part]
    rank = np.full(F4, BIG)
    rank[ci[np.argsort(pri, kind="stable")]] = np.arange(len(ci))
    acc = _luby(quads.ravel(), np.repeat(np.arange(F4), 4), rank, F4, n)
    acc = acc[:need]
    if len(acc) == 0:
        return 0, 0
    vq = np.full(F4, -1)
    vq[acc] = acc
    vt = np.full(len(st.tris), -1)
    okg = _validate(st, acc, keep[acc], gone[acc], x[acc], vq, vt, maxn_deg, F4)
    a2 = acc[okg[acc]]
    if len(a2) == 0:
        return 0, 0
    return _commit(st, keep[a2], gone[a2], x[a2]), len(a2)


def tri_edge_pass(st: QuadState, need, *, qscale, h2, shape_weight, maxn_deg):
    """One pass of independent collapses of edges between two triangles (each removes
    both triangles; every quad stays a quad). Returns (faces removed, collapses)."""
    n = st.n
    tris = st.tris
    if len(tris) < 2 or need <= 1:
        return 0, 0
    E = _edges(st)
    feat, free, curve = _classes(E, st.fkeys, st.lock, n)
    H4 = 4 * len(st.quads)
    e = np.flatnonzero((E.cnt == 2) & (E.h0 >= H4) & (E.h1 >= H4))
    if len(e) == 0:
        return 0, 0
    keep, gone, x, err = _place(E.a[e], E.b[e], feat[e], free, curve, st.P, st.C)
    L2 = ((st.P[E.a[e]] - st.P[E.b[e]]) ** 2).sum(axis=1) / h2
    cost = err / qscale + shape_weight * L2
    fin = np.isfinite(cost)
    if not fin.any():
        return 0, 0
    BIG = np.iinfo(np.int64).max
    ci = np.flatnonzero(fin)
    rank = np.full(len(e), BIG)
    rank[ci[np.argsort(cost[ci] * (1.0 + 1e-3 * _hash01(ci)), kind="stable")]] = np.arange(len(ci))
    t0, t1 = (E.h0[e] - H4) // 3, (E.h1[e] - H4) // 3
    mem = np.concatenate([tris[t0], tris[t1]], axis=1)
    acc = _luby(mem.ravel(), np.repeat(np.arange(len(e)), 6), rank, len(e), n)
    acc = acc[: need // 2]
    if len(acc) == 0:
        return 0, 0
    vt = np.full(len(tris), -1)
    vt[t0[acc]] = acc
    vt[t1[acc]] = acc
    vq = np.full(len(st.quads), -1)
    okg = _validate(st, acc, keep[acc], gone[acc], x[acc], vq, vt, maxn_deg, len(e))
    a2 = acc[okg[acc]]
    if len(a2) == 0:
        return 0, 0
    return _commit(st, keep[a2], gone[a2], x[a2]), len(a2)


def _commit(st: QuadState, keep, gone, x):
    """Apply merges, drop vanished faces, compact points; returns faces removed."""
    before = st.n_faces
    remap, Q4, T3, P = _apply_merges(st, keep, gone, x)
    Cd = st.C.copy()
    Cd[:, keep] += st.C[:, gone]
    dq = _distinct(Q4) if len(Q4) else np.zeros(0, np.int64)
    dt = _distinct(T3) if len(T3) else np.zeros(0, np.int64)
    Q4 = Q4[dq == 4]
    T3 = T3[dt == 3]
    fe = remap[st.fedges]
    kf = fe[:, 0] != fe[:, 1]
    fe = fe[kf]
    hard = st.hard[kf]
    alive = np.zeros(st.n, bool)
    alive[Q4.ravel()] = True
    alive[T3.ravel()] = True
    comp = np.where(alive, np.cumsum(alive) - 1, -1)
    st.f2c = np.where(st.f2c >= 0, comp[remap[np.maximum(st.f2c, 0)]], -1)
    st.quads, st.tris = comp[Q4], comp[T3]
    ev, st._E_val, st._E, st._N = st._E_val, None, None, None
    if ev is not None:
        E, k0, g0, NQ, NT = ev
        if (len(k0) == len(keep) and np.array_equal(k0, keep) and np.array_equal(g0, gone)
                and E.nq == len(Q4) and len(E.he) == 4 * len(Q4) + 3 * len(T3)):
            # same faces in the same order; compaction is monotone, so the keys stay sorted
            n2 = int(alive.sum())
            E.a, E.b = comp[E.a], comp[E.b]
            E.keys = E.a * n2 + E.b
            st._E = (E, st.quads, st.tris)
            if NQ.shape[1] == len(Q4) and NT.shape[1] == len(T3):
                st._N = (NQ, NT, st.quads, st.tris)
    fe = comp[fe]
    kf = (fe >= 0).all(axis=1)
    st.fedges, st.hard = fe[kf], hard[kf]
    st.P, st.C, st.lock, st.orig = P[alive], Cd[:, alive], st.lock[alive], st.orig[alive]
    st.lock0 = st.lock0[alive]
    st.n = len(st.P)
    st.fkeys = np.unique(pack(st.fedges[:, 0], st.fedges[:, 1], st.n)) if len(st.fedges) else np.zeros(0, np.int64)
    return before - st.n_faces


def _sharp_turns(P, fa, fb, fval, turn_deg):
    """(n,) mask of curve points (two feature edges) where the curve turns by more
    than ``turn_deg`` degrees (e.g. the corners of a square border)."""
    n = len(P)
    ends = np.concatenate([fa, fb])
    other = np.concatenate([fb, fa])
    o = np.argsort(ends, kind="stable")
    e_s, o_s = ends[o], other[o]
    two = fval[e_s] == 2
    e_s, o_s = e_s[two], o_s[two]
    out = np.zeros(n, bool)
    if len(e_s) == 0:
        return out
    p, q1, q2 = e_s[0::2], o_s[0::2], o_s[1::2]
    u = unit(P[q1] - P[p])
    v = unit(P[q2] - P[p])
    # turn = 180 deg - angle between the two edges
    out[p] = np.einsum("ij,ij->i", u, v) > -np.cos(np.radians(turn_deg))
    return out


def _relax_creases(st: QuadState, angle_deg, corner_turn_deg):
    """Drop the crease edges (not ``st.hard``) whose dihedral angle on the current
    mesh is below ``angle_deg``: they become ordinary edges (their constraint planes
    stay in the quadrics, which keeps the shape), and the corners are recomputed.
    Returns the number of feature edges dropped."""
    n = st.n
    if len(st.fedges) == 0 or st.hard.all():
        return 0
    E = _edges(st)
    fn = np.concatenate([unit(_newell(st.P[st.quads])) if len(st.quads) else np.zeros((0, 3)),
                         unit(_newell(st.P[st.tris])) if len(st.tris) else np.zeros((0, 3))])
    cosd = np.ones(len(E.keys))
    two = np.flatnonzero((E.cnt == 2) & (E.h1 >= 0))
    nq = len(st.quads)
    cosd[two] = np.einsum("ij,ij->i", fn[_face_of(E.h0[two], nq)], fn[_face_of(E.h1[two], nq)])
    cosd[E.cnt != 2] = -2.0  # borders / non-manifold edges: never relaxed
    k = pack(st.fedges[:, 0], st.fedges[:, 1], n)
    i = np.minimum(np.searchsorted(E.keys, k), len(E.keys) - 1)
    found = E.keys[i] == k
    weak = ~st.hard & found & (cosd[i] > np.cos(np.radians(angle_deg)))
    if not weak.any():
        return 0
    st.fedges, st.hard = st.fedges[~weak], st.hard[~weak]
    st.fkeys = np.unique(pack(st.fedges[:, 0], st.fedges[:, 1], n)) if len(st.fedges) else np.zeros(0, np.int64)
    fa, fb = st.fkeys // n, st.fkeys % n
    bk = E.keys[E.cnt == 1]
    fa, fb = np.r_[fa, bk // n], np.r_[fb, bk % n]
    ku = np.unique(pack(fa, fb, n))
    fa, fb = ku // n, ku % n
    fval = np.bincount(fa, minlength=n) + np.bincount(fb, minlength=n)
    st.lock = st.lock0 | (fval > 2) | _sharp_turns(st.P, fa, fb, fval, corner_turn_deg)
    return int(weak.sum())


def rows_in(A, B):
    """(M,) bool: which rows of A (M, k) int64 occur as rows of B (K, k) (exact, no
    packed keys, so no overflow for any point count)."""
    A = np.asarray(A, np.int64)
    B = np.asarray(B, np.int64)
    if len(A) == 0 or len(B) == 0:
        return np.zeros(len(A), bool)
    _, inv = np.unique(np.concatenate([A, B]), axis=0, return_inverse=True)
    inv = np.asarray(inv).ravel()
    hit = np.zeros(int(inv.max()) + 1, bool)
    hit[inv[len(A):]] = True
    return hit[inv[:len(A)]]


def covered_triangles(tris, quads):
    """(F3,) bool: the triangles of ``tris`` (F3, 3) whose three points are among the
    points of one of ``quads`` (F4, 4), i.e. the two triangles each quad was paired from."""
    ts = np.sort(np.asarray(tris, np.int64), axis=1)
    kq = np.sort(np.asarray(quads, np.int64), axis=1)
    inq = np.zeros(len(ts), bool)
    for a, b, c in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        inq |= rows_in(ts, kq[:, [a, b, c]])
    return inq


def _pair_triangles(st: QuadState, need):
    """Merge up to ``need`` pairs of adjacent triangles (non-feature shared edge, good
    shape) into quads (:func:`.quads.recombine`); returns the faces removed."""
    from .quads import recombine

    n = st.n
    # recombine works on the triangles alone: edges shared with quads look like borders
    out = recombine(st.P, st.tris, feature_keys=st.fkeys)
    q = out["quad"]
    if len(q) == 0:
        return 0
    q = q[:need]
    inq = covered_triangles(st.tris, q)
    if inq.sum() != 2 * len(q):
        return 0
    st.tris = st.tris[~inq]
    st.quads = np.concatenate([st.quads, q])
    return len(q)


def _quad_surface(points, quads, tris, *, preserve_boundary, preserve_features, feature_angle, extra_feature_edges,
                  corner_turn_deg):
    """Feature edges, corners and quadrics of the input (step 1 of the module
    docstring): returns (QuadState, input feature edge count, total face area)."""
    P = np.array(points, np.float64, copy=True)
    quads = np.asarray(quads, np.int64).reshape(-1, 4)
    tris = np.asarray(tris, np.int64).reshape(-1, 3)
    n = len(P)
    E = _Edges(quads, tris, n)
    PT = np.ascontiguousarray(P.T)
    nqT = _unit_rows(_face_normals_T(PT, quads)) if len(quads) else np.zeros((3, 0))
    ntT = _unit_rows(_face_normals_T(PT, tris)) if len(tris) else np.zeros((3, 0))
    fn = np.concatenate([nqT.T, ntT.T])
    feat = np.zeros(len(E.keys), bool)
    bord = E.cnt == 1
    feat |= bord  # borders are always curves (they must not fold); preserve_boundary adds planes
    if preserve_features:
        two = E.cnt == 2
        f0, f1 = _face_of(E.h0[two], len(quads)), _face_of(E.h1[two], len(quads))
        dih = np.einsum("ij,ij->i", fn[f0], fn[f1]) < np.cos(np.radians(feature_angle))
        feat[np.flatnonzero(two)[dih]] = True
    user = np.zeros(len(E.keys), bool)
    if extra_feature_edges is not None and len(extra_feature_edges):
        xk = np.asarray(extra_feature_edges, np.int64)
        user = in_sorted(E.keys, np.unique(pack(xk[:, 0], xk[:, 1], n)))
        feat |= user
    nm = E.cnt > 2
    lock0 = np.zeros(n, bool)  # non-manifold points: locked for good
    lock0[E.a[nm]] = True
    lock0[E.b[nm]] = True
    fa, fb = E.a[feat], E.b[feat]
    fval = np.bincount(fa, minlength=n) + np.bincount(fb, minlength=n)
    lock = lock0.copy()
    lock |= fval > 2  # junctions; the free end of a crease may slide along it
    lock |= _sharp_turns(P, fa, fb, fval, corner_turn_deg)
    planes = feat if preserve_boundary else feat & ~bord
    Q, area_sum = _quadrics_area(P, quads, tris, E.a[planes], E.b[planes], fn[_face_of(E.h0[planes], len(quads))])
    st = QuadState(P, quads, tris, np.stack([fa, fb], axis=1), lock, Q)
    st.fkeys = E.keys[feat]
    st._E = (E, st.quads, st.tris)  # the first pass reuses the input's edge table
    st._N = (nqT, ntT, st.quads, st.tris)  # and its unit face normals
    st.hard = (bord | user)[feat]
    st.lock0 = lock0
    return st, int(feat.sum()), area_sum


@dataclass(frozen=True)
class _Costs:
    """Cost scales of the quad operators: qscale (tol^2 x mean face area), h2
    (squared target edge length), shape_weight, chord_pool (see :func:`chord_pass`)."""

    qscale: float
    h2: float
    shape_weight: float
    chord_pool: float | None


def _quad_ops(st: QuadState, k, c: _Costs, maxn, info):
    """Chord collapses, or quad diagonals when no chord fits ``k`` faces: (removed, collapses)."""
    rem, ng, _ = chord_pass(st, k, qscale=c.qscale, h2=c.h2, shape_weight=c.shape_weight, maxn_deg=maxn,
                            pool_frac=c.chord_pool)
    if rem:
        info["chords"] += ng
        return rem, ng
    rem, ng = diagonal_pass(st, k, qscale=c.qscale, h2=c.h2, shape_weight=c.shape_weight, maxn_deg=maxn)
    info["diagonals"] += ng
    return rem, ng


def _tri_ops(st: QuadState, k, c: _Costs, maxn, info):
    """Collapses of edges between two triangles: (removed, collapses)."""
    rem, ng = tri_edge_pass(st, k, qscale=c.qscale, h2=c.h2, shape_weight=c.shape_weight, maxn_deg=maxn)
    info["tri_edges"] = info.get("tri_edges", 0) + ng
    return rem, ng


def _operator_pass(st: QuadState, need, share, c: _Costs, maxn, pair, info):
    """One pass of the operators (step 6 of the module docstring) towards removing
    ``need`` faces: quad operators and triangle-edge collapses, in proportion to
    the two parts' face counts when ``share``, else the quad operators first; when
    nothing goes and ``pair``, triangle pairs become quads. (removed, collapses)."""
    F4, F3 = len(st.quads), len(st.tris)
    need_t = int(round(need * F3 / (F3 + F4))) if share and F4 and F3 >= 2 else 0
    rem = ng = 0
    if need - need_t > 0:
        rem, ng = _quad_ops(st, need - need_t, c, maxn, info)
    if need_t > 1:
        rt, nt = _tri_ops(st, need_t, c, maxn, info)
        rem, ng = rem + rt, ng + nt
    if rem == 0 and need_t:
        rem, ng = _quad_ops(st, need, c, maxn, info)
    if rem == 0:
        rem, ng = _tri_ops(st, need, c, maxn, info)
    if rem == 0 and pair and len(st.tris) >= 2:
        rem = _pair_triangles(st, need)
        info["paired"] = info.get("paired", 0) + rem
        ng = rem
    return rem, ng


def coarsen_quads(points, quads, tris, *, target_faces, tol, preserve_boundary=True, preserve_features=True,
                  feature_angle=60.0, extra_feature_edges=None, max_normal_deg=60.0, shape_weight=0.05,
                  max_passes=200, corner_turn_deg=60.0, relax_creases=True, crease_step_deg=15.0,
                  crease_max_deg=150.0, chord_pool=None, progress=None):
    """Coarsen a quad-dominant surface with chord and diagonal collapses.

    Parameters
    ----------
    points : (N, 3) float64; quads : (F4, 4) int64; tris : (F3, 3) int64
    target_faces : int; tol : float, absolute geometric tolerance (length)
    extra_feature_edges : (K, 2) int64 or None, edges kept as curves
    progress : callable(fraction in [0, 1]) or None

    Returns
    -------
    points (n, 3), quads (f4, 4), tris (f3, 3), fine_to_coarse (N,) int64,
    point_parent (n,) int64, info dict (passes, collapses, chords, diagonals,
    feature_edges_in, feature_edges (K', 2), locked (n,) bool, stalled)
    """
    st, feat_in, area_sum = _quad_surface(points, quads, tris, preserve_boundary=preserve_boundary,
                                          preserve_features=preserve_features, feature_angle=feature_angle,
                                          extra_feature_edges=extra_feature_edges, corner_turn_deg=corner_turn_deg)
    crease_deg = float(feature_angle)
    F0 = st.n_faces
    mean_face = area_sum / max(F0, 1)
    costs = _Costs(qscale=tol**2 * max(mean_face, 1e-300), h2=max(mean_face * F0 / max(target_faces, 1), 1e-300),
                   shape_weight=shape_weight, chord_pool=chord_pool)
    info = dict(passes=0, collapses=0, chords=0, diagonals=0, feature_edges_in=feat_in,
                corners=int(st.lock.sum()), stalled=False)
    maxn = max_normal_deg
    relaxed = 0
    # A mesh with a large triangle part (>= 25 % of the faces) is coarsened in both
    # parts in proportion to their face counts: chords are the cheapest operators on
    # flat quads, and taking them first can remove every quad of a grid half split
    # into triangles and leave needle triangles. On quad-dominant meshes the quad
    # operators go first and the triangles when they stall (sharing there overshoots
    # the target by a few faces).
    share = len(st.tris) >= 0.25 * F0
    for it in range(max_passes):
        need = st.n_faces - target_faces
        if need <= 0:
            break
        rem, ng = _operator_pass(st, need, share, costs, maxn, relaxed >= 2, info)
        if rem == 0 and st.n_faces - target_faces <= max(0.005 * target_faces, 2):
            break  # close enough: relaxing the checks for the last few faces is not worth it
        if rem == 0 and relax_creases and preserve_features and crease_deg < crease_max_deg:
            # stalled on creases: let the weakest go (smallest dihedral first)
            dropped = 0
            while dropped == 0 and crease_deg < crease_max_deg:
                crease_deg = min(crease_deg + crease_step_deg, crease_max_deg)
                dropped = _relax_creases(st, crease_deg, corner_turn_deg)
            info["crease_angle"] = crease_deg
            info["creases_relaxed"] = info.get("creases_relaxed", 0) + dropped
            if dropped:
                continue
        if rem == 0:
            if relaxed < 2:
                relaxed += 1
                maxn = min(maxn + 15.0, 85.0)
                continue
            info["stalled"] = True
            break
        info["passes"] = it + 1
        info["collapses"] += ng
        if progress is not None:
            progress(min(1.0, (F0 - st.n_faces) / max(F0 - target_faces, 1)))
    info["feature_edges"] = st.fedges
    info["locked"] = st.lock
    return st.P, st.quads, st.tris, st.f2c, st.orig, info
