"""Batched, independent edge collapses on triangle surfaces.

Pipeline of one call (each step vectorised; Python loops only over passes and
Luby rounds):

1. *Analysis* (:mod:`.curvature`): curvature metric (size along each principal
   direction at most ``sqrt(8 tol / |kappa|)``) intersected with the tangent-plane
   mesh metric scaled by the coarsening factor -> target metric ``M``.
   Quadric ``Q_v`` per vertex (Garland-Heckbert: area-weighted face planes, plus
   planes through border / feature edges perpendicular to the surface so that
   curves resist being straightened).
2. *Candidates* (policy): every edge, with the best allowed placement among
   {endpoint a, endpoint b, midpoint, QEM optimum}. Rules:
   free vertex (no feature edge) may move anywhere; a *curve* vertex (exactly two
   feature edges: border, dihedral > feature_angle, user feature edge) collapses
   only along one of its feature edges onto the other end (so curve points move
   only along the curve and the curve keeps its points); a *corner* (1 or >= 3
   feature edges, non-manifold) never moves. Cost = quadric error (normalised
   by tol^2 x mean face area) + ``shape_weight`` x squared length of the edge in
   the target metric (so that in flat parts the shortest edges go first and
   faces stay well shaped). Quadrics are summed in a compact (10, E) form and the
   optimum is the closed-form 3 x 3 inverse; the costs of edges with no point in
   the star of the previous pass's collapses are carried over.
3. *Independent batch*: link condition on the pool (common neighbours == faces on
   the edge), then Luby rounds with deterministic priorities (rank of the cost,
   ties by edge index). A candidate wins when it has the smallest rank over
   every face in its star (faces touching either end). Winners' stars are
   disjoint, so each can be checked and accepted or rejected alone.
4. *Check* (mechanism), on the winners only: no normal of a surviving star face
   turning by more than ``max_normal_deg`` (default 60 deg), no degenerate face,
   no face whose smallest angle falls below ``min(before, angle_floor_deg)``.
   The neighbours of rejected winners compete again (``validation_rounds``).
5. *Apply + compact* once per pass: ``remap[u] = v``; drop the two (one at a
   border) vanished faces; renumber; compose ``fine_to_coarse``. The last pass is
   trimmed by rank so the face count lands on the target.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..geometry import cross3  # component-wise, ~4x faster than np.cross here

from . import curvature as K
from ._topo import dihedral_feature_edges, edge_table, face_normals, in_sorted, pack, unit


@dataclass(frozen=True)
class TriOptions:
    target_faces: int
    tol: float  # absolute geometric tolerance (length units)
    preserve_boundary: bool = True
    preserve_features: bool = True
    feature_angle: float = 60.0
    max_normal_deg: float = 60.0
    angle_floor_deg: float = 10.0
    smooth_iter: int = 1
    shape_weight: float = 0.02
    pool_factor: float = 0.5
    luby_rounds: int = 8
    validation_rounds: int = 8
    max_passes: int = 200


# --------------------------------------------------------------------------- quadrics
def _plane_quadrics(normals_unit, pts_on_plane, weight):
    """(M, 4, 4) quadrics of planes n.x + d = 0 times weight."""
    d = -np.einsum("ij,ij->i", normals_unit, pts_on_plane)
    p = np.concatenate([normals_unit, d[:, None]], axis=1)
    return weight[:, None, None] * p[:, :, None] * p[:, None, :]


def _initial_quadrics(points, faces, fa, fb, face_of_fedge):
    N = len(points)
    fn, area = face_normals(points, faces)
    nu = unit(fn)
    Qf = _plane_quadrics(nu, points[faces[:, 0]], area)
    Q = np.zeros((N, 4, 4))
    for c in range(3):
        np.add.at(Q, faces[:, c], Qf)
    if len(fa):
        # constraint planes through each feature edge, perpendicular to an adjacent face
        e = points[fb] - points[fa]
        cn = unit(cross3(e, nu[face_of_fedge]))
        w = np.einsum("ij,ij->i", e, e) * 10.0 * max(float(np.mean(area)), 1e-300) / max(
            float(np.mean(np.einsum("ij,ij->i", e, e))), 1e-300
        )
        Qe = _plane_quadrics(cn, points[fa], w)
        np.add.at(Q, fa, Qe)
        np.add.at(Q, fb, Qe)
    return Q


_CI = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2, 3])
_CJ = np.array([0, 1, 2, 3, 1, 2, 3, 2, 3, 3])


def _edge_costs(ea, eb, cnt, feat, free, curve, P, Q, qscale, shape_weight, Mo):
    """Best collapse of edges (ea, eb) (M,): cost (M,) (inf: not allowed), position
    X (M, 3), removed point U (M,), kept point V (M,). Placement among {a, b, midpoint,
    QEM optimum} under the point classes (free / curve); cost = quadric error / qscale +
    shape_weight x squared metric length (Mo (6, n) compact metrics of the points)."""
    ok_edge = cnt <= 2
    both_free = free[ea] & free[eb] & ok_edge
    a_into_b = ok_edge & ((free[ea] & ~free[eb]) | (curve[ea] & feat))
    b_into_a = ok_edge & ((free[eb] & ~free[ea]) | (curve[eb] & feat))
    Cq = _compact(Q)
    Cs = Cq[:, ea] + Cq[:, eb]  # (10, M) summed quadrics, no (M, 4, 4) temporaries
    pa, pb = P[ea], P[eb]
    mid = 0.5 * (pa + pb)
    INF = np.inf
    c_a = np.where(b_into_a | both_free, _cerr(Cs, pa), INF)  # keep a's position
    c_b = np.where(a_into_b | both_free, _cerr(Cs, pb), INF)
    c_m = np.where(both_free, _cerr(Cs, mid), INF)
    xo, okq = _copt(Cs, mid)
    L = np.linalg.norm(pb - pa, axis=1)
    okq &= both_free & (np.linalg.norm(xo - mid, axis=1) < L)
    c_o = np.where(okq, _cerr(Cs, xo), INF)
    # best of the four (first minimum on ties, as argmin), without (M, 4) temporaries
    cost = c_a
    choice = np.zeros(len(ea), np.int8)
    for k, ck in ((1, c_b), (2, c_m), (3, c_o)):
        better = ck < cost
        cost = np.where(better, ck, cost)
        choice[better] = k
    X = xo
    for k, pk in ((0, pa), (1, pb), (2, mid)):
        sel = choice == k
        X[sel] = pk[sel]
    # removed u / kept v: choice 0 keeps a (removes b), otherwise removes a (keeps b)
    c0 = choice == 0
    U = np.where(c0, eb, ea)
    V = np.where(c0, ea, eb)
    cost = cost / qscale + shape_weight * _metric_len2(Mo, ea, eb, P)
    return cost, X, U, V


def _metric_len2(Mc, a, b, P):
    """Squared edge lengths (E,) in the endpoint-averaged metric; Mc (6, n) compact
    symmetric metrics (m00 m01 m02 m11 m12 m22)."""
    d = P[b] - P[a]
    d0, d1, d2 = (np.ascontiguousarray(d[:, i]) for i in range(3))
    m = [Mc[k][a] + Mc[k][b] for k in range(6)]
    return 0.5 * (m[0] * d0 * d0 + m[3] * d1 * d1 + m[5] * d2 * d2
                  + 2.0 * (m[1] * d0 * d1 + m[2] * d0 * d2 + m[4] * d1 * d2))


def _compact(Q):
    """(10, n) contiguous rows q00 q01 q02 q03 q11 q12 q13 q22 q23 q33 of symmetric
    quadrics Q (n, 4, 4)."""
    Qf = Q.reshape(len(Q), 16)
    return np.ascontiguousarray(Qf[:, _CI * 4 + _CJ].T)


def _cerr(C, x):
    """Quadric error (M,) of positions x (M, 3) under compact quadrics C (10, M)."""
    x0, x1, x2 = (np.ascontiguousarray(x[:, i]) for i in range(3))
    e = (C[0] * x0 * x0 + C[4] * x1 * x1 + C[7] * x2 * x2
         + 2.0 * (C[1] * x0 * x1 + C[2] * x0 * x2 + C[5] * x1 * x2 + C[3] * x0 + C[6] * x1 + C[8] * x2) + C[9])
    return np.maximum(e, 0.0)


def _copt(C, fallback):
    """QEM optimum (M, 3) of compact quadrics C (10, M) by the closed-form 3 x 3 inverse
    (cofactors); rows with a near-singular system keep ``fallback``. Returns (x, ok)."""
    a, b, c, d, e, f = C[0], C[1], C[2], C[4], C[5], C[7]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    ok = np.abs(det) > 1e-9 * (a + d + f) ** 3 + 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    g0, g1, g2 = C[3], C[6], C[8]
    x = np.empty_like(fallback)
    x[:, 0] = -(c00 * g0 + c01 * g1 + c02 * g2) * inv
    x[:, 1] = -(c01 * g0 + c11 * g1 + c12 * g2) * inv
    x[:, 2] = -(c02 * g0 + c12 * g1 + c22 * g2) * inv
    x[~ok] = fallback[~ok]
    return x, ok


# --------------------------------------------------------------------------- main engine
def coarsen_triangles(points, faces, *, options: TriOptions, extra_feature_edges=None, locked=None,
                      progress=None):
    """Coarsen a triangle surface to ``options.target_faces`` faces.

    Parameters
    ----------
    points : (N, 3) float64
    faces : (F, 3) int64, consistently oriented
    extra_feature_edges : (K, 2) int64 or None, edges kept as curves
    locked : (N,) bool or None, points that must survive unmoved

    Returns
    -------
    points : (n, 3) float64; faces : (f, 3) int64; fine_to_coarse : (N,) int64
    (-1 for points not referenced by any face); point_parent : (n,) int64;
    info : dict (passes, collapses, rejected, feature_edges_in, feature_edges_out,
    corners, stalled)
    """
    o = options
    P = np.array(points, np.float64, copy=True)
    T = np.array(faces, np.int64, copy=True)
    N0 = len(P)
    n = N0
    ea, eb, keys, cnt, fe = edge_table(T, n)
    feat = np.zeros(len(keys), bool)
    if o.preserve_boundary:
        feat |= cnt == 1
    if o.preserve_features:
        feat |= dihedral_feature_edges(P, T, fe, cnt, o.feature_angle)
    if extra_feature_edges is not None and len(extra_feature_edges):
        x = np.asarray(extra_feature_edges, np.int64)
        feat |= in_sorted(keys, np.unique(pack(x[:, 0], x[:, 1], n)))
    lock = np.zeros(n, bool) if locked is None else np.array(locked, bool, copy=True)
    nm = cnt > 2
    lock[ea[nm]] = True
    lock[eb[nm]] = True
    if not o.preserve_boundary:
        # borders still must not fold: keep them as curves for validity, but let
        # them be straightened (no perpendicular constraint planes below)
        feat |= cnt == 1
    # face adjacent to each feature edge (for constraint planes)
    fid = np.repeat(np.arange(len(T)), 3)
    first_face = np.full(len(keys), -1)
    first_face[fe.ravel()[::-1]] = fid[::-1]
    fa, fb = ea[feat], eb[feat]
    Q = _initial_quadrics(P, T, fa, fb, first_face[feat])
    fedges = np.stack([fa, fb], axis=1)
    fval0 = np.bincount(fa, minlength=n) + np.bincount(fb, minlength=n)
    lock |= (fval0 == 1) | (fval0 > 2)

    # ---------------------------------------------------------------- target metric
    k, d, nrm = K.curvature_tensors(P, T, ea, eb)
    bbox = float(np.linalg.norm(P.max(0) - P.min(0)))
    Mc = K.curvature_metric(k, d, o.tol, h_max=bbox)
    Mm = K.mesh_metric(P, T, nrm)
    c2 = max(len(T) / max(o.target_faces, 1), 1.0)  # area factor = length factor^2
    M = K.intersect_metrics(Mm / c2, Mc)
    Mcp = np.ascontiguousarray(M.reshape(len(M), 9)[:, [0, 1, 2, 4, 5, 8]].T)  # (6, N0) compact
    _, area0 = face_normals(P, T)
    qscale = o.tol**2 * max(float(area0.mean()), 1e-300)

    f2c = np.arange(N0)
    orig = np.arange(N0)
    info = dict(passes=0, collapses=0, rejected=0, stalled=False,
                feature_edges_in=int(feat.sum()), corners=int(lock.sum()))
    floor = o.angle_floor_deg
    maxn = o.max_normal_deg
    F_start = len(T)
    relaxed = 0
    pool_mult = 1.0
    cache = None
    for it in range(o.max_passes):
        F = len(T)
        need = F - o.target_faces
        if need <= 0:
            break
        if it > 0:
            ea, eb, keys, cnt, fe = edge_table(T, n)
        fkeys = np.unique(pack(fedges[:, 0], fedges[:, 1], n))
        feat = in_sorted(keys, fkeys) | (cnt == 1)
        fval = np.bincount(ea[feat], minlength=n) + np.bincount(eb[feat], minlength=n)
        free = (fval == 0) & ~lock
        curve = (fval == 2) & ~lock
        # ---------- candidates: remove u, keep v at position x (costs of the edges away
        # from the last pass's collapses are carried over)
        E = len(ea)
        if cache is not None:
            ck, ccost, cX, cU, cV = cache
            j = np.minimum(np.searchsorted(ck, keys), max(len(ck) - 1, 0))
            hit = ck[j] == keys if len(ck) else np.zeros(E, bool)
            sub = np.flatnonzero(~hit)
        else:
            hit = np.zeros(E, bool)
            sub = np.arange(E)
        cost = np.empty(E)
        X = np.empty((E, 3))
        U = np.empty(E, np.int64)
        V = np.empty(E, np.int64)
        if hit.any():
            jh = j[hit]
            cost[hit], X[hit], U[hit], V[hit] = ccost[jh], cX[jh], cU[jh], cV[jh]
        if len(sub):
            cost[sub], X[sub], U[sub], V[sub] = _edge_costs(ea[sub], eb[sub], cnt[sub], feat[sub], free, curve,
                                                            P, Q, qscale, o.shape_weight, Mcp[:, orig])
        fin = np.isfinite(cost)
        cand = np.flatnonzero(fin)
        if len(cand) == 0:
            info["stalled"] = True
            break
        # pool: the cheapest candidates (greedy order approximated)
        npool = int(min(len(cand), max(o.pool_factor * pool_mult * need, 64)))
        full_pool = npool >= len(cand)
        if npool < len(cand):
            cand = cand[np.argpartition(cost[cand], npool - 1)[:npool]]
        cand = cand[np.lexsort((cand, cost[cand]))]
        # link condition on the pool
        cand = cand[_link_ok(ea[cand], eb[cand], cnt[cand], ea, eb, n)]
        if len(cand) == 0:
            info["stalled"] = True
            break
        rank = np.empty(len(ea), np.int64)
        rank[cand] = np.arange(len(cand))
        # independent set first, geometric checks on its members only; the neighbours of
        # rejected members compete again in the next validation round
        accepted = []
        blocked = np.zeros(n, bool)
        pool = cand
        csr = _point_faces(T, n)
        for _vr in range(o.validation_rounds):
            w = _luby_rounds(pool, rank, U, V, T, n, o.luby_rounds, blocked=blocked)
            if len(w) == 0:
                break
            a = w[_valid(w, U, V, X, P, T, maxn, floor, csr=csr)]
            accepted.append(a)
            mark = np.zeros(n, bool)
            mark[U[a]] = True
            mark[V[a]] = True
            blocked[T[mark[T[:, 0]] | mark[T[:, 1]] | mark[T[:, 2]]].ravel()] = True
            done = np.zeros(len(ea), bool)
            done[w] = True
            pool = pool[~done[pool] & ~blocked[U[pool]] & ~blocked[V[pool]]]
            if len(pool) == 0:
                break
        accepted = np.concatenate(accepted) if accepted else np.zeros(0, np.int64)
        accepted = accepted[np.argsort(rank[accepted], kind="stable")]
        if len(accepted) < 0.05 * need and not full_pool:
            pool_mult *= 4.0
            if len(accepted) == 0:
                continue
        elif len(accepted) == 0:
            if relaxed < 2:
                relaxed += 1
                floor = floor * 0.3 if relaxed == 1 else 0.0
                maxn = min(maxn + 20.0, 89.0)
                continue
            info["stalled"] = True
            break
        # trim to the target: accepted are in rank order
        removed = cnt[accepted]
        cs = np.cumsum(removed)
        accepted = accepted[cs <= need] if cs[-1] > need else accepted
        if len(accepted) == 0:
            break
        u, v = U[accepted], V[accepted]
        remap = np.arange(n)
        remap[u] = v
        P[v] = X[accepted]
        Q[v] += Q[u]
        T = remap[T]
        keep = (T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 2] != T[:, 0])
        T = T[keep]
        fedges = remap[fedges]
        fedges = fedges[fedges[:, 0] != fedges[:, 1]]
        # compaction
        alive = np.zeros(n, bool)
        alive[T.ravel()] = True
        new_id = np.cumsum(alive) - 1
        comp = np.where(alive, new_id, -1)
        f2c = np.where(f2c >= 0, comp[remap[f2c]], -1)
        T = comp[T]
        fedges = comp[fedges]
        fedges = fedges[(fedges >= 0).all(axis=1)]
        P, Q, lock, orig = P[alive], Q[alive], lock[alive], orig[alive]
        # carry the costs of edges with no point in the star of a collapse (their points,
        # quadrics, classes and edge counts are unchanged; comp is monotone, so the
        # relabelled keys stay sorted)
        clean = ~blocked[ea] & ~blocked[eb]
        ck = pack(comp[ea[clean]], comp[eb[clean]], len(P))
        if len(ck) > 1 and not (ck[1:] > ck[:-1]).all():  # pragma: no cover - defensive
            o_ = np.argsort(ck)
            clean = np.flatnonzero(clean)[o_]
            ck = ck[o_]
        cache = (ck, cost[clean], X[clean], comp[U[clean]], comp[V[clean]])
        n = len(P)
        info["passes"] = it + 1
        info["collapses"] += len(accepted)
        if progress is not None:
            progress(min(1.0, (F_start - len(T)) / max(F_start - o.target_faces, 1)))
    fk = np.unique(pack(fedges[:, 0], fedges[:, 1], n)) if len(fedges) else np.zeros(0, np.int64)
    if o.smooth_iter > 0 and len(T):
        ea, eb, keys, cnt, fe = edge_table(T, n)
        feat = in_sorted(keys, fk) | (cnt == 1)
        fval = np.bincount(ea[feat], minlength=n) + np.bincount(eb[feat], minlength=n)
        free = (fval == 0) & ~lock
        for _ in range(o.smooth_iter):
            # only around faces below the angle floor: elsewhere QEM placement is better
            sm, _, _, _ = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])
            near = np.zeros(n, bool)
            near[T[sm < np.sin(np.radians(max(o.angle_floor_deg, 1.0)))].ravel()] = True
            if not (near & free).any():
                break
            P = _smooth(P, T, Q, free & near)
    info["feature_edges_out"] = int(len(fk))
    if len(T) > o.target_faces * 1.05:
        warnings.warn(
            f"surface coarsening stopped at {len(T)} faces (target {o.target_faces}): no further "
            f"valid collapse", RuntimeWarning, stacklevel=3)
        info["stalled"] = True
    info["feature_edges"] = np.stack([fk // n, fk % n], axis=1) if len(fk) else np.zeros((0, 2), np.int64)
    info["locked"] = lock
    return P, T, f2c, orig, info


def _link_ok(a, b, nf, ea, eb, n):
    """Link condition for candidate edges (a, b): #common neighbours == #faces on the edge."""
    src = np.concatenate([ea, eb])
    dst = np.concatenate([eb, ea])
    order = np.argsort(src, kind="stable")
    dst = dst[order]
    deg = np.bincount(src, minlength=n)
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(deg, out=ptr[1:])
    m = len(a)
    cid = np.arange(m)

    def nbrs(x):
        dx = deg[x]
        rep = np.repeat(cid, dx)
        off = np.arange(int(dx.sum())) - np.repeat(np.cumsum(dx) - dx, dx)
        return rep, dst[np.repeat(ptr[x], dx) + off]

    ra, na = nbrs(a)
    rb, nb = nbrs(b)
    ka = ra * n + na
    kb = rb * n + nb
    common = in_sorted(kb, np.sort(ka))
    ncommon = np.bincount(rb[common], minlength=m)
    return ncommon == nf


def _smooth(P, T, Q, free, weight=0.5):
    """One step of tangential relaxation of the free points, projected back along the
    normal onto their quadric (the planes of the fine surface they absorbed); moves that
    turn a face by more than 20 deg or lower its smallest angle are reverted.

    P (n, 3), T (f, 3), Q (n, 4, 4), free (n,) bool -> new P (n, 3)."""
    n = len(P)
    fn, area = face_normals(P, T)
    c = P[T].mean(axis=1)
    acc = np.zeros((n, 3))
    w = np.zeros(n)
    for k in range(3):
        np.add.at(acc, T[:, k], c * area[:, None])
        np.add.at(w, T[:, k], area)
    vn = np.zeros((n, 3))
    for k in range(3):
        np.add.at(vn, T[:, k], fn)
    vn = unit(vn)
    target = acc / np.maximum(w, 1e-300)[:, None]
    dlt = weight * (target - P)
    dlt -= np.einsum("ij,ij->i", dlt, vn)[:, None] * vn
    X = P + dlt
    # project along the normal onto the quadric: minimise (X + t n)^T Q (X + t n)
    A, b = Q[:, :3, :3], Q[:, :3, 3]
    den = np.einsum("ni,nij,nj->n", vn, A, vn)
    num = np.einsum("ni,ni->n", vn, np.einsum("nij,nj->ni", A, X) + b)
    t = np.where(den > 1e-300, -num / np.where(den > 1e-300, den, 1.0), 0.0)
    lim = np.linalg.norm(dlt, axis=1)
    t = np.clip(t, -lim, lim)
    X = X + t[:, None] * vn
    X[~free] = P[~free]
    s_old, n_old, a_old, _ = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])
    for _ in range(3):
        s_new, n_new, a_new, _ = _sin_min_angle(X[T[:, 0]], X[T[:, 1]], X[T[:, 2]])
        cosn = np.einsum("ij,ij->i", n_new, n_old) / np.maximum(a_new * a_old, 1e-300)
        bad = (cosn < np.cos(np.radians(20.0))) | (s_new < np.minimum(s_old, 0.5) - 1e-12)
        if not bad.any():
            break
        rv = np.zeros(n, bool)
        rv[T[bad].ravel()] = True
        X[rv] = P[rv]
    return X


def _cross(a, b):
    """Row-wise cross product (faster than np.cross for (M, 3))."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _sin_min_angle(p0, p1, p2):
    """Sine of the smallest angle of triangles (M,) and the doubled-area normals (M, 3).

    The smallest angle is opposite the shortest edge, so
    ``sin(theta_min) = 2 A l_min / (l0 l1 l2)``; it is < 60 deg, where sin is monotone."""
    nn = _cross(p1 - p0, p2 - p0)
    l0 = np.einsum("ij,ij->i", p1 - p0, p1 - p0)
    l1 = np.einsum("ij,ij->i", p2 - p1, p2 - p1)
    l2 = np.einsum("ij,ij->i", p0 - p2, p0 - p2)
    a2 = np.sqrt(np.einsum("ij,ij->i", nn, nn))
    lmin = np.sqrt(np.minimum(np.minimum(l0, l1), l2))
    den = np.sqrt(l0 * l1 * l2)
    return a2 * lmin / np.maximum(den, 1e-300), nn, a2, l0 + l1 + l2


def _point_faces(T, n):
    """Point -> faces CSR of triangles T (F, 3): (vf (3F,) face ids grouped by point,
    ptr (n + 1,), deg (n,))."""
    flat = T.ravel()
    order = np.argsort(flat, kind="stable")
    deg = np.bincount(flat, minlength=n)
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(deg, out=ptr[1:])
    return order // 3, ptr, deg


def _valid(cand, U, V, X, P, T, maxn, floor, csr=None):
    """Geometric check of candidate collapses (u -> v at X) on their stars.

    Every surviving face of star(u) U star(v) must keep a non-degenerate area, turn its
    normal by less than ``maxn`` degrees, and keep its smallest angle at least
    ``min(before, floor)``. ``csr``: :func:`_point_faces` of T (computed when None).
    Returns a (len(cand),) bool mask."""
    n = len(P)
    vf, ptr, deg = _point_faces(T, n) if csr is None else csr
    m = len(cand)
    u, v = U[cand], V[cand]
    cid = np.arange(m)
    du, dv = deg[u], deg[v]
    rep = np.concatenate([np.repeat(cid, du), np.repeat(cid, dv)])
    starts = np.concatenate([np.repeat(ptr[u], du), np.repeat(ptr[v], dv)])
    off = np.concatenate([np.arange(int(du.sum())) - np.repeat(np.cumsum(du) - du, du),
                          np.arange(int(dv.sum())) - np.repeat(np.cumsum(dv) - dv, dv)])
    f = vf[starts + off]
    tri = T[f]
    uu, vv = u[rep], v[rep]
    hasu = tri == uu[:, None]
    hasv = tri == vv[:, None]
    keep = ~(hasu.any(1) & hasv.any(1))
    f, tri, rep, hasu, hasv = f[keep], tri[keep], rep[keep], hasu[keep], hasv[keep]
    q0, q1, q2 = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    s_old, n_old, a_old, _ = _sin_min_angle(q0, q1, q2)
    moved = hasu | hasv
    xr = X[cand][rep]
    p0 = np.where(moved[:, :1], xr, q0)
    p1 = np.where(moved[:, 1:2], xr, q1)
    p2 = np.where(moved[:, 2:3], xr, q2)
    s_new, nn, a2, l2sum = _sin_min_angle(p0, p1, p2)
    degen = a2 <= 1e-10 * np.maximum(l2sum, 1e-300)
    cosn = np.einsum("ij,ij->i", nn, n_old) / np.maximum(a2 * a_old, 1e-300)
    bad = degen | (cosn < np.cos(np.radians(maxn)))
    if floor > 0:
        bad |= s_new < np.minimum(s_old, np.sin(np.radians(floor))) - 1e-12
    ok = np.ones(m, bool)
    ok[rep[bad]] = False
    return ok


def _luby_rounds(cand, rank, U, V, T, n, rounds, blocked=None):
    """Independent collapses among ``cand`` (rank-ordered edge ids): repeated
    Luby rounds; a candidate wins when its rank is the smallest over every face of
    its star; winners block the stars' vertices for later rounds. ``blocked`` (n,)
    bool: points already blocked (candidates touching them are out; not modified)."""
    BIG = np.iinfo(np.int64).max
    blocked = np.zeros(n, bool) if blocked is None else blocked.copy()
    c = cand[~(blocked[U[cand]] | blocked[V[cand]])]
    accepted = []
    Ts = T
    for _ in range(rounds):
        if len(c) == 0:
            break
        r = rank[c]
        cu, cv = U[c], V[c]
        vb = np.full(n, BIG)
        np.minimum.at(vb, cu, r)
        np.minimum.at(vb, cv, r)
        # column-wise reductions (axis=1 reductions over 3 columns are slow)
        fb = np.minimum(np.minimum(vb[Ts[:, 0]], vb[Ts[:, 1]]), vb[Ts[:, 2]])
        live = fb < BIG  # only the stars of live candidates matter
        Ts, fb = Ts[live], fb[live]
        vb2 = np.full(n, BIG)
        for k in range(3):
            np.minimum.at(vb2, Ts[:, k], fb)
        win = (vb2[cu] == r) & (vb2[cv] == r)
        w = c[win]
        accepted.append(w)
        mark = np.zeros(n, bool)
        mark[U[w]] = True
        mark[V[w]] = True
        blocked[Ts[mark[Ts[:, 0]] | mark[Ts[:, 1]] | mark[Ts[:, 2]]].ravel()] = True
        c = c[~(blocked[cu] | blocked[cv])]
    if not accepted:
        return np.zeros(0, np.int64)
    acc = np.concatenate(accepted)
    return acc[np.argsort(rank[acc], kind="stable")]


