"""Cheapest-first edge collapses on triangle surfaces.

Pipeline of one call:

1. *Analysis* (:func:`._coarsen_jit.surface_fields`, compiled): curvature metric
   (size along each principal direction at most ``sqrt(8 tol / |kappa|)``)
   intersected with the tangent-plane mesh metric scaled by the coarsening
   factor -> target metric ``M``; quadric ``Q_v`` per vertex (Garland-Heckbert:
   area-weighted face planes, plus planes through border / feature edges
   perpendicular to the surface so that curves resist being straightened).
2. *Point classes* (vectorised): a *free* point (no feature edge) may move
   anywhere; a *curve* point (exactly two feature edges: border, dihedral >
   feature_angle, user feature edge) collapses only along one of its feature
   edges onto the other end (curve points move only along the curve and the
   curve keeps its points); a *corner* (1 or >= 3 feature edges, non-manifold,
   user-locked) never moves.
3. *Collapses* (:func:`._coarsen_jit.collapse_greedy`, compiled): every edge with its
   best allowed placement among {endpoint a, endpoint b, midpoint, QEM optimum}
   and cost = quadric error (normalised by tol^2 x mean face area) +
   ``shape_weight`` x squared length of the edge in the target metric (so that
   in flat parts the shortest edges go first and faces stay well shaped), in a
   bucket priority queue (:mod:`._coarsen_jit`); the cheapest is checked and applied, the edges of the new star
   are pushed again. Checks: link condition, curve rules, no normal of a
   surviving star face turning by more than ``max_normal_deg`` (default
   60 deg), no degenerate face, no face whose smallest angle falls below
   ``min(before, angle_floor_deg)``. It stops on the target face count. When
   the queue runs dry first, every edge is pushed again (a *phase*: rejected
   edges may have become valid); after a phase with no collapse the angle floor
   and the normal limit are relaxed twice before the engine reports a stall.
4. *Repair* (same kernel, repair mode): the edges of the faces still below the
   angle floor are tried once more, worst face first, ignoring the ranking but
   with every check, a cost of at most 4x the largest the sweep accepted, and
   only when each face left is better than the worst face of the star (at most
   2 % of the target's faces; scanned needles next to a locked point).
5. *Compaction*, then ``smooth_iter`` steps of tangential relaxation around the
   faces still below the angle floor, then edge flips of the pairs holding such
   a face (:mod:`._coarsen_flips_jit`: bend <= 30 deg, the two diagonals within half the
   tolerance x the coarsening length factor; feature edges never flipped).

Why a compiled sequential kernel: see :mod:`._coarsen_jit`.
"""

from __future__ import annotations

import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ._topo import edge_table, face_normals, in_sorted, pack, unit


@dataclass(frozen=True)
class TriOptions:
    target_faces: int
    tol: float  # absolute geometric tolerance (length units)
    preserve_boundary: bool = True
    preserve_features: bool = True
    feature_angle: float = 60.0
    max_normal_deg: float = 60.0
    angle_floor_deg: float = 10.0
    sliver_deg: float = 1.0  # faces with a smaller angle give no creases (their normal is noise)
    smooth_iter: int = 1
    shape_weight: float = 0.02
    max_passes: int = 200  # queue refills (phases)


# --------------------------------------------------------------------------- quadrics
_CI = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2, 3])
_CJ = np.array([0, 1, 2, 3, 1, 2, 3, 2, 3, 3])


def _compact(Q):
    """(10, n) contiguous rows q00 q01 q02 q03 q11 q12 q13 q22 q23 q33 of symmetric
    quadrics Q (n, 4, 4)."""
    Qf = Q.reshape(len(Q), 16)
    return np.ascontiguousarray(Qf[:, _CI * 4 + _CJ].T)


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
def _diagonal(P):
    """Bounding-box diagonal of points (N, 3), column by column (faster than an
    axis-0 reduction)."""
    return float(np.sqrt(sum((P[:, i].max() - P[:, i].min()) ** 2 for i in range(P.shape[1]))))


_REPAIR_COST = 4.0  # repair collapses: cost cap / largest cost the sweep accepted
_FLIP_DIHEDRAL = 30.0  # clean-up flips: largest bend (deg) between the two faces
_FLIP_TOL = 0.5  # clean-up flips: largest distance between the two diagonals / (tol x length factor)
# fraction of the removal done by the two region sweeps; the rest, the seam
# first (its small faces are the cheapest), by the sequential sweep. Measured
# at 500k -> 50k faces, same run: 0.8 -> 0.92 s, 0.9 -> 0.83-0.89 s, 0.95 ->
# 0.82 s, Hausdorff max 1.03e-4 for all three
_SHARE = 0.95
_TWO_REGION_MIN_FACES = 200_000  # below, one thread is as fast (thread start, seam sweep)


def _new_state(refs_end, refs_cap, faces):
    """State vector of :func:`._coarsen_jit.collapse_greedy` (13,) int64."""
    st = np.zeros(13, np.int64)
    st[1], st[2], st[12] = refs_end, faces, refs_cap
    return st


def _new_queue(n_edges):
    """Bucket queue arrays sized for twice ``n_edges`` entries (see :mod:`._coarsen_jit`)."""
    from . import _coarsen_jit as G

    cap = 2 * n_edges + 1024
    nblk = cap // G.BLOCK + G.NBINS + G.RESERVE + 16  # after compaction >= RESERVE free
    return (np.full(G.NBINS, -1, np.int64), np.zeros(G.NGROUPS, np.int64), np.empty((nblk, G.BLOCK, 2), np.int64),
            np.empty(nblk, np.int64), np.zeros(nblk, np.int64))


def _curve_neighbours(fa, fb, curve, n):
    """(n, 2) int64: the two feature neighbours of each curve point (-1 elsewhere)."""
    src = np.concatenate([fa, fb])
    dst = np.concatenate([fb, fa])
    o = np.argsort(src, kind="stable")
    src, dst = src[o], dst[o]
    fnb = np.full((n, 2), -1, np.int64)
    c = np.flatnonzero(curve)
    first = np.searchsorted(src, c)
    fnb[c, 0] = dst[first]
    fnb[c, 1] = dst[first + 1]
    return fnb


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
    corners, stalled, feature_edges (K, 2), locked (n,) bool)
    """
    from . import _coarsen_jit as G

    o = options
    P0 = np.ascontiguousarray(points, np.float64)
    n = len(P0)
    # work in Z-order (points) and by smallest point (faces); undone at the end
    perm = G.zorder(P0)
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    P = P0[perm]
    T = G.renumber_faces(np.ascontiguousarray(faces, np.int64), inv, n)
    if locked is not None:
        locked = np.asarray(locked, bool)[perm]
    if extra_feature_edges is not None and len(extra_feature_edges):
        extra_feature_edges = inv[np.asarray(extra_feature_edges, np.int64)]
    F0 = len(T)

    def refs_of(T):
        return G.build_refs(T, n, max(12 * len(T), 3 * len(T) + 4 * G.REFS_RESERVE) + 64)

    start, vcnt, refs, rend = refs_of(T)
    dbl = G.doubled_faces(T, start, vcnt, refs)
    if dbl.any():
        # a doubled face makes its edges non-manifold and cannot be coarsened
        warnings.warn(f"dropped {int(dbl.sum())} doubled face(s) (same points as another face)",
                      RuntimeWarning, stacklevel=3)
        T = np.ascontiguousarray(T[~dbl])
        F0 = len(T)
        start, vcnt, refs, rend = refs_of(T)
    ea, eb, cnt, ef0, ef1 = G.edges_from_refs(T, start, vcnt, refs, n)
    bbox = _diagonal(P)
    c2 = max(F0 / max(o.target_faces, 1), 1.0)  # area factor = length factor^2
    Q, M, fn, smin, _, _, mean_area = G.surface_fields(P, T, ea, eb, float(o.tol), bbox, c2)
    feat = np.zeros(len(ea), bool)
    if o.preserve_boundary:
        feat |= cnt == 1
    if o.preserve_features:
        feat |= G.dihedral_cos(fn, ef0, ef1, cnt, smin, np.sin(np.radians(o.sliver_deg))) < np.cos(
            np.radians(o.feature_angle))
    if extra_feature_edges is not None and len(extra_feature_edges):
        x = np.asarray(extra_feature_edges, np.int64)
        feat |= in_sorted(pack(ea, eb, n), np.unique(pack(x[:, 0], x[:, 1], n)))
    lock = np.zeros(n, bool) if locked is None else np.array(locked, bool, copy=True)
    nm = cnt > 2
    lock[ea[nm]] = True
    lock[eb[nm]] = True
    # borders are always curves (a border must not fold); without preserve_boundary
    # they get no perpendicular constraint planes, so they may be straightened
    with_planes = feat.copy()
    feat |= cnt == 1
    fa, fb = ea[feat], eb[feat]
    fedges = np.stack([fa, fb], axis=1)
    fval0 = np.bincount(fa, minlength=n) + np.bincount(fb, minlength=n)
    lock |= (fval0 == 1) | (fval0 > 2)
    curve = (fval0 == 2) & ~lock
    cls = np.zeros(n, np.int8)
    cls[curve] = 1
    cls[lock] = 2
    fnb = _curve_neighbours(fa, fb, curve, n)
    G.feature_planes(Q, P, fn, ea[with_planes], eb[with_planes], ef0[with_planes], mean_area)
    qscale = o.tol**2 * max(mean_area, 1e-300)

    info = dict(passes=0, collapses=0, rejected=0, stalled=False,
                feature_edges_in=int(feat.sum()), corners=int(lock.sum()))
    fdead = np.zeros(F0, bool)
    vdead = np.zeros(n, bool)
    ver = np.zeros(n, np.int64)
    parent = np.full(n, -1, np.int64)
    QM = np.ascontiguousarray(np.concatenate([Q, M], axis=1))  # (n, 16): one record per point
    shared = (P, QM, T, cls, fnb, start, vcnt, refs, fdead, vdead, ver)
    E = len(ea)
    target = int(o.target_faces)
    floor, maxn = float(o.angle_floor_deg), float(o.max_normal_deg)
    sw = o.shape_weight

    def report(removed):
        if progress is not None:
            progress(min(1.0, removed / max(F0 - target, 1)))

    # ---------------------------------------------------------------- two regions
    # Large meshes: the first and the second half of the points in Z-order are
    # swept at the same time by two threads, each with its own queue and part of
    # refs; the points with a neighbour in the other half are locked then, so no
    # collapse touches a face or a point list of the other half (the two sweeps
    # read and write disjoint data: the result does not depend on the timing).
    # The last part of the work, the seam included, is one sequential sweep.
    rend0 = rend
    fst = np.zeros(2)  # largest accepted cost; repair cap
    queue = None
    if F0 >= _TWO_REGION_MIN_FACES and F0 - target > 0.2 * F0:
        region = (np.arange(n) >= n // 2).astype(np.int8)
        seam = np.zeros(n, bool)
        cross = region[ea] != region[eb]
        seam[ea[cross]] = True
        seam[eb[cross]] = True
        cls_par = cls.copy()
        cls_par[seam] = 2
        seg = (len(refs) - rend0) // 2
        share = _SHARE * (F0 - target)
        nf_r = np.bincount(region[T[:, 0]], minlength=2)
        jobs = []
        for r in range(2):
            st_r = _new_state(rend0 + r * seg, rend0 + (r + 1) * seg, F0)
            sh = (P, QM, T, cls_par, fnb, start, vcnt, refs, fdead, vdead, ver)
            jobs.append((r, sh, st_r, _new_queue(E), F0 - int(share * nf_r[r] / F0)))

        def run(job):
            r, sh, st_r, q, tgt = job
            mark, nbuf, work = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros((2, 3))
            G.fill_queue(*sh, qscale, sw, mark, work, region, r, *q, st_r)
            while st_r[2] > tgt and st_r[0] > 0:
                G.collapse_greedy(*sh, parent, mark, nbuf, work, *q, st_r, tgt, qscale, sw, maxn, floor,
                                  fsts[r], False)
                if st_r[10] == 1:
                    G.compact_queue(*q, st_r, ver, n)  # its own queue: safe in a thread
                elif st_r[10] == 2:
                    break  # its part of refs is full: the sequential sweep goes on
            return st_r

        fsts = [np.zeros(2), np.zeros(2)]
        with ThreadPoolExecutor(max_workers=2) as ex:
            outs = list(ex.map(run, jobs))
        removed = sum(F0 - int(x[2]) for x in outs)
        # classes: the sweeps' changes off the seam; on the seam the original class,
        # a curve left with one distinct neighbour becoming an end point
        cls[~seam] = cls_par[~seam]
        ends = seam & (cls == 1) & (fnb[:, 0] == fnb[:, 1])
        cls[ends] = 2
        # the sequential sweep's queue: region 1's live entries appended to region
        # 0's (no cost evaluated again), plus the edges of the seam points, which
        # were locked in the region sweeps (a full refill cost as much as a third
        # of the region sweeps)
        q0, q1 = jobs[0][3], jobs[1][3]
        st0 = outs[0]
        st0[10] = 0
        G.merge_queue(*q0, st0, q1[0], q1[2], q1[3], q1[4], ver, n)
        if st0[10] == 0:
            G.push_point_edges(*shared, qscale, sw, np.zeros(n, np.int64), np.zeros((2, 3)), seam, *q0, st0)
        st_stats = np.sum([x for x in outs], axis=0)
        rend = G.compact_refs(start, vcnt, refs, fdead, vdead)
        st = _new_state(rend, len(refs), F0 - removed)
        st[3:8] = st_stats[3:8]
        st[5] = 0
        fst[0] = max(fsts[0][0], fsts[1][0])
        if st0[10] == 0:
            queue = q0
            for i in (0, 8, 9, 11):  # the queue's scalars
                st[i] = st0[i]
        report(removed)
    else:
        st = _new_state(rend0, len(refs), F0)
    # ---------------------------------------------------------------- one sweep
    prefilled = queue is not None
    if not prefilled:
        queue = _new_queue(E)
    mark, nbuf, work = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros((2, 3))
    relaxed = 0
    chunk = max((F0 - target) // 20, 1000)
    noregion = np.zeros(0, np.int8)
    for phase in range(o.max_passes):
        if st[2] <= target:
            break
        if phase > 0 or not prefilled:
            G.fill_queue(*shared, qscale, sw, mark, work, noregion, -1, *queue, st)
        before = st[3]
        while st[2] > target and st[0] > 0:
            G.collapse_greedy(*shared, parent, mark, nbuf, work, *queue, st, max(target, int(st[2]) - chunk),
                              qscale, sw, maxn, floor, fst, False)
            if st[10] == 1:
                G.compact_queue(*queue, st, ver, n)
            elif st[10] == 2:
                st[1] = G.compact_refs(start, vcnt, refs, fdead, vdead)
            report(F0 - st[2])
        info["passes"] = phase + 1
        if st[3] == before:
            if relaxed < 2:
                relaxed += 1
                floor = floor * 0.3 if relaxed == 1 else 0.0
                maxn = min(maxn + 20.0, 89.0)
                continue
            info["stalled"] = True
            break
    # ---------------------------------------------------------------- repair
    # Faces below the angle floor that the sweep kept (needles and caps of the
    # input next to locked points, or whose collapse cost more than the target
    # needed): their edges are tried once more, worst face first, with the same
    # checks and placement, a cost of at most REPAIR_COST x the largest cost the
    # sweep accepted (the geometric error stays of the sweep's order), and only
    # when every face left is better than the worst face of the star. At most
    # 2 % of the target's faces go this way.
    sfl2 = np.sin(np.radians(o.angle_floor_deg)) ** 2
    if o.angle_floor_deg > 0 and fst[0] > 0:
        fst[1] = _REPAIR_COST * fst[0]
        lowest = max(0, int(st[2]) - max(10, int(0.02 * target)))
        for _ in range(3):
            G.fill_repair(P, T, fdead, ver, sfl2, *queue, st)
            done = st[3]
            while st[2] > lowest and st[0] > 0:
                G.collapse_greedy(*shared, parent, mark, nbuf, work, *queue, st, lowest, qscale, sw,
                                  float(o.max_normal_deg), float(o.angle_floor_deg), fst, True)
                if st[10] == 1:
                    G.compact_queue(*queue, st, ver, n)
                elif st[10] == 2:
                    st[1] = G.compact_refs(start, vcnt, refs, fdead, vdead)
            info["repaired"] = info.get("repaired", 0) + int(st[3] - done)
            if st[3] == done:
                break
    info["collapses"] = int(st[3])
    info["rejected"] = int(st[4])
    info["pops"], info["pushes"] = int(st[6]), int(st[7])
    # ---------------------------------------------------------------- compaction
    root = G.roots(parent)
    live = ~fdead
    T = T[live]
    alive = np.zeros(n, bool)
    alive[T.ravel()] = True
    comp = np.where(alive, np.cumsum(alive) - 1, -1)
    f2c = comp[root][inv]  # back to the input's numbering
    T = comp[T]
    fedges = comp[root[fedges]]
    fedges = fedges[(fedges >= 0).all(axis=1) & (fedges[:, 0] != fedges[:, 1])]
    orig = perm[np.flatnonzero(alive)]
    P, Q, lock = P[alive], QM[alive, :10], lock[alive]
    n = len(P)
    fk = np.unique(pack(fedges[:, 0], fedges[:, 1], n)) if len(fedges) else np.zeros(0, np.int64)
    sfl = np.sin(np.radians(max(o.angle_floor_deg, 1.0)))
    sm = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])[0]  # (f,) of the current points
    if o.smooth_iter > 0 and len(T) and bool((sm < sfl).any()):
        ea, eb, keys, cnt, fe = edge_table(T, n)
        feat = in_sorted(keys, fk) | (cnt == 1)
        fval = np.bincount(ea[feat], minlength=n) + np.bincount(eb[feat], minlength=n)
        free = (fval == 0) & ~lock
        Q4 = _expand(Q)
        for _ in range(o.smooth_iter):
            # only around faces below the angle floor: elsewhere QEM placement is better
            near = np.zeros(n, bool)
            near[T[sm < sfl].ravel()] = True
            if not (near & free).any():
                break
            P = _smooth(P, T, Q4, free & near)
            sm = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])[0]
    if o.angle_floor_deg > 0 and len(T) > 1 and bool((sm < np.sin(np.radians(o.angle_floor_deg))).any()):
        # faces still below the floor (both ends of their short edge locked, e.g.
        # a lone crease edge of a scan): the diagonal of such a face and its
        # neighbour is swapped when that raises the pair's smallest angle, the two
        # faces bend by at most FLIP_DIHEDRAL and the two diagonals are within the
        # geometric tolerance of each other (points never move; feature edges and
        # borders are never flipped)
        from ._coarsen_flips_jit import improve_by_flips

        T, nflip = improve_by_flips(P, T, fk, max_dihedral_deg=_FLIP_DIHEDRAL, below_deg=o.angle_floor_deg,
                                    max_distance=_FLIP_TOL * float(o.tol) * np.sqrt(c2))
        info["flips"] = nflip
    info["feature_edges_out"] = int(len(fk))
    if len(T) > o.target_faces * 1.05:
        warnings.warn(
            f"surface coarsening stopped at {len(T)} faces (target {o.target_faces}): no further "
            f"valid collapse", RuntimeWarning, stacklevel=3)
        info["stalled"] = True
    info["feature_edges"] = np.stack([fk // n, fk % n], axis=1) if len(fk) else np.zeros((0, 2), np.int64)
    info["locked"] = lock
    return P, T, f2c, orig, info


def _expand(C):
    """(n, 4, 4) symmetric quadrics from compact rows (n, 10)."""
    Q = np.empty((len(C), 4, 4))
    for r, (i, j) in enumerate(zip(_CI, _CJ)):
        Q[:, i, j] = C[:, r]
        Q[:, j, i] = C[:, r]
    return Q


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


