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
from functools import partial

import numpy as np

from . import _coarsen_jit
from ._coarsen_flips_jit import improve_by_flips
from ._coarsen_jit import (BLOCK, NBINS, NGROUPS, RESERVE, ST_COLLAPSES, ST_ENTRIES, ST_FACES, ST_FREE_BLOCKS,
                           ST_FREE_HEAD, ST_LOW_BIN, ST_POPS, ST_PUSHES, ST_REFS_CAP, ST_REFS_END, ST_REJECTED,
                           ST_SIZE, ST_STATUS, STATUS_COMPACT_QUEUE, STATUS_COMPACT_REFS, STATUS_OK)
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
# first (its small faces are the cheapest), by the sequential sweep (a larger
# share leaves less to the single thread, at the same Hausdorff distance)
_SHARE = 0.95
_TWO_REGION_MIN_FACES = 200_000  # below, one thread is as fast (thread start, seam sweep)
_COUNTERS = (ST_COLLAPSES, ST_REJECTED, ST_POPS, ST_PUSHES)  # state slots summed over sweeps
_QUEUE_SLOTS = (ST_ENTRIES, ST_LOW_BIN, ST_FREE_HEAD, ST_FREE_BLOCKS)  # the queue's scalars


def _new_state(refs_end, refs_cap, faces):
    """State vector of :func:`._coarsen_jit.collapse_greedy` (ST_SIZE,) int64."""
    st = np.zeros(ST_SIZE, np.int64)
    st[ST_REFS_END], st[ST_FACES], st[ST_REFS_CAP] = refs_end, faces, refs_cap
    return st


def _new_queue(n_edges):
    """Bucket queue arrays sized for twice ``n_edges`` entries (see :mod:`._coarsen_jit`)."""
    cap = 2 * n_edges + 1024
    nblk = cap // BLOCK + NBINS + RESERVE + 16  # after compaction >= RESERVE free
    return (np.full(NBINS, -1, np.int64), np.zeros(NGROUPS, np.int64), np.empty((nblk, BLOCK, 2), np.int64),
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


@dataclass
class _Surface:
    """Working surface of one :func:`coarsen_triangles` call, points in Z-order
    (the kernels update the arrays in place).

    P (n, 3) float64 points; T (F0, 3) int64 faces; QM (n, 16) float64 quadric
    (compact, 10) and target metric (6) of each point; cls (n,) int8 point class
    (0 free, 1 curve, 2 locked); fnb (n, 2) int64 curve neighbours; start, vcnt
    (n,) int64 and refs the point -> faces lists, used up to ``rend``; fdead
    (F0,), vdead (n,) bool removed faces and points; ver (n,) int64 version
    stamps of the queue entries; parent (n,) int64 the point each removed point
    merged into (-1: alive); lock (n,) bool corners; fedges (K, 2) int64
    feature edges; ea, eb (E,) int64 the edges of the input; qscale the quadric
    error's scale (tol^2 x mean face area); c2 the area coarsening factor."""

    P: np.ndarray
    T: np.ndarray
    QM: np.ndarray
    cls: np.ndarray
    fnb: np.ndarray
    start: np.ndarray
    vcnt: np.ndarray
    refs: np.ndarray
    rend: int
    fdead: np.ndarray
    vdead: np.ndarray
    ver: np.ndarray
    parent: np.ndarray
    lock: np.ndarray
    fedges: np.ndarray
    ea: np.ndarray
    eb: np.ndarray
    qscale: float
    c2: float

    def arrays(self, cls=None):
        """The mesh arguments of the sweep kernels, with the point classes ``cls``
        (default: the surface's own)."""
        return (self.P, self.QM, self.T, self.cls if cls is None else cls, self.fnb, self.start, self.vcnt,
                self.refs, self.fdead, self.vdead, self.ver)


@dataclass
class _Sweep:
    """A queue and its scratch: queue arrays (head, gocc, blocks, bnext,
    bcount), st (ST_SIZE,) int64 state vector, fst (2,) float64 (largest
    accepted cost, repair cost cap), mark, nbuf (n,) int64 and work (2, 3)
    float64 scratch of the kernels."""

    queue: tuple
    st: np.ndarray
    fst: np.ndarray
    mark: np.ndarray
    nbuf: np.ndarray
    work: np.ndarray

    @classmethod
    def new(cls, n, n_edges, st, queue=None):
        return cls(_new_queue(n_edges) if queue is None else queue, st, np.zeros(2), np.zeros(n, np.int64),
                   np.zeros(n, np.int64), np.zeros((2, 3)))


def _zorder(points, faces, locked, extra_feature_edges):
    """Points renumbered along a Z-order curve, faces by their smallest point:
    (perm (n,), inv (n,), P (n, 3), T (F, 3), locked, extra_feature_edges) in the
    new numbering (``P = points[perm]``, ``inv[perm] = arange(n)``)."""
    P0 = np.ascontiguousarray(points, np.float64)
    n = len(P0)
    perm = _coarsen_jit.zorder(P0)
    inv = np.empty(n, np.int64)
    inv[perm] = np.arange(n)
    T = _coarsen_jit.renumber_faces(np.ascontiguousarray(faces, np.int64), inv, n)
    if locked is not None:
        locked = np.asarray(locked, bool)[perm]
    if extra_feature_edges is not None and len(extra_feature_edges):
        extra_feature_edges = inv[np.asarray(extra_feature_edges, np.int64)]
    return perm, inv, P0[perm], T, locked, extra_feature_edges


def _point_faces(T, n):
    """Point -> faces lists (start, count, refs, end) with room for the sweeps'
    appends, after dropping doubled faces (warned); returns (T, lists)."""
    def lists(T):
        return _coarsen_jit.build_refs(T, n, max(12 * len(T), 3 * len(T) + 4 * _coarsen_jit.REFS_RESERVE) + 64)

    refs = lists(T)
    dbl = _coarsen_jit.doubled_faces(T, *refs[:3])
    if dbl.any():
        # a doubled face makes its edges non-manifold and cannot be coarsened
        warnings.warn(f"dropped {int(dbl.sum())} doubled face(s) (same points as another face)",
                      RuntimeWarning, stacklevel=5)  # the caller of coarsen_triangles' caller
        T = np.ascontiguousarray(T[~dbl])
        refs = lists(T)
    return T, refs


def _analyse(P, T, o: TriOptions, extra_feature_edges, locked) -> _Surface:
    """Quadrics and target metric, feature edges and point classes of the surface
    (steps 1 and 2 of the module docstring)."""
    n = len(P)
    T, (start, vcnt, refs, rend) = _point_faces(T, n)
    F0 = len(T)
    ea, eb, cnt, ef0, ef1 = _coarsen_jit.edges_from_refs(T, start, vcnt, refs, n)
    c2 = max(F0 / max(o.target_faces, 1), 1.0)  # area factor = length factor^2
    Q, M, fn, smin, _, _, mean_area = _coarsen_jit.surface_fields(P, T, ea, eb, float(o.tol), _diagonal(P), c2)
    feat = np.zeros(len(ea), bool)
    if o.preserve_boundary:
        feat |= cnt == 1
    if o.preserve_features:
        feat |= _coarsen_jit.dihedral_cos(fn, ef0, ef1, cnt, smin, np.sin(np.radians(o.sliver_deg))) < np.cos(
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
    fval0 = np.bincount(fa, minlength=n) + np.bincount(fb, minlength=n)
    lock |= (fval0 == 1) | (fval0 > 2)
    curve = (fval0 == 2) & ~lock
    cls = np.zeros(n, np.int8)
    cls[curve] = 1
    cls[lock] = 2
    fnb = _curve_neighbours(fa, fb, curve, n)
    _coarsen_jit.feature_planes(Q, P, fn, ea[with_planes], eb[with_planes], ef0[with_planes], mean_area)
    return _Surface(P=P, T=T, QM=np.ascontiguousarray(np.concatenate([Q, M], axis=1)), cls=cls, fnb=fnb,
                    start=start, vcnt=vcnt, refs=refs, rend=rend, fdead=np.zeros(F0, bool), vdead=np.zeros(n, bool),
                    ver=np.zeros(n, np.int64), parent=np.full(n, -1, np.int64), lock=lock,
                    fedges=np.stack([fa, fb], axis=1), ea=ea, eb=eb, qscale=o.tol**2 * max(mean_area, 1e-300),
                    c2=c2)


def _collapse(s: _Surface, w: _Sweep, target, o: TriOptions, maxn, floor, *, cls=None, repair=False):
    """One call of the collapse kernel on sweep ``w`` down to ``target`` faces."""
    _coarsen_jit.collapse_greedy(*s.arrays(cls), s.parent, w.mark, w.nbuf, w.work, *w.queue, w.st, target,
                                 s.qscale, o.shape_weight, maxn, floor, w.fst, repair)


def _make_room(s: _Surface, w: _Sweep):
    """Compact what the last kernel call ran out of (queue blocks or refs slots)."""
    if w.st[ST_STATUS] == STATUS_COMPACT_QUEUE:
        _coarsen_jit.compact_queue(*w.queue, w.st, s.ver, len(s.P))
    elif w.st[ST_STATUS] == STATUS_COMPACT_REFS:
        w.st[ST_REFS_END] = _coarsen_jit.compact_refs(s.start, s.vcnt, s.refs, s.fdead, s.vdead)


def _region_sweep(s: _Surface, o: TriOptions, w: _Sweep, cls_par, region, r, target):
    """Cheapest-first collapses of the points of region ``r`` (their neighbours in
    the other region locked in ``cls_par``) down to ``target`` faces, or until its
    part of refs is full; runs in a thread of its own."""
    _coarsen_jit.fill_queue(*s.arrays(cls_par), s.qscale, o.shape_weight, w.mark, w.work, region, r, *w.queue, w.st)
    while w.st[ST_FACES] > target and w.st[ST_ENTRIES] > 0:
        _collapse(s, w, target, o, float(o.max_normal_deg), float(o.angle_floor_deg), cls=cls_par)
        if w.st[ST_STATUS] == STATUS_COMPACT_QUEUE:
            _coarsen_jit.compact_queue(*w.queue, w.st, s.ver, len(s.P))  # its own queue: safe in a thread
        elif w.st[ST_STATUS] == STATUS_COMPACT_REFS:
            break  # its part of refs is full: the sequential sweep goes on
    return w


def _two_region_sweeps(s: _Surface, o: TriOptions, target) -> tuple[_Sweep, bool]:
    """Large meshes: the first and the second half of the points in Z-order are
    swept at the same time by two threads, each with its own queue and part of
    refs; the points with a neighbour in the other half are locked then, so no
    collapse touches a face or a point list of the other half (the two sweeps
    read and write disjoint data: the result does not depend on the timing).
    Returns (sweep, prefilled): the sequential sweep that goes on from there,
    whose queue holds the merged queues of both plus the seam's edges
    (prefilled True), or is a new empty one when blocks ran out (False)."""
    n, F0 = len(s.P), len(s.T)
    ea, eb = s.ea, s.eb
    region = (np.arange(n) >= n // 2).astype(np.int8)
    seam = np.zeros(n, bool)
    cross = region[ea] != region[eb]
    seam[ea[cross]] = True
    seam[eb[cross]] = True
    cls_par = s.cls.copy()
    cls_par[seam] = 2
    seg = (len(s.refs) - s.rend) // 2
    share = _SHARE * (F0 - target)
    nf_r = np.bincount(region[s.T[:, 0]], minlength=2)
    sweeps = [_Sweep.new(n, len(s.ea), _new_state(s.rend + r * seg, s.rend + (r + 1) * seg, F0)) for r in range(2)]
    targets = [F0 - int(share * nf_r[r] / F0) for r in range(2)]
    with ThreadPoolExecutor(max_workers=2) as ex:
        jobs = [ex.submit(_region_sweep, s, o, sweeps[r], cls_par, region, r, targets[r]) for r in range(2)]
        w0, w1 = (job.result() for job in jobs)
    removed = sum(F0 - int(w.st[ST_FACES]) for w in (w0, w1))
    # classes: the sweeps' changes off the seam; on the seam the original class,
    # a curve left with one distinct neighbour becoming an end point
    s.cls[~seam] = cls_par[~seam]
    ends = seam & (s.cls == 1) & (s.fnb[:, 0] == s.fnb[:, 1])
    s.cls[ends] = 2
    # the sequential sweep's queue: region 1's live entries appended to region
    # 0's (no cost evaluated again), plus the edges of the seam points, which
    # were locked in the region sweeps (a full refill costs much more)
    st0 = w0.st
    st0[ST_STATUS] = STATUS_OK
    q1 = w1.queue
    _coarsen_jit.merge_queue(*w0.queue, st0, q1[0], q1[2], q1[3], q1[4], s.ver, n)
    if st0[ST_STATUS] == STATUS_OK:
        _coarsen_jit.push_point_edges(*s.arrays(), s.qscale, o.shape_weight, np.zeros(n, np.int64), np.zeros((2, 3)),
                                      seam, *w0.queue, st0)
    st_stats = np.sum([w0.st, w1.st], axis=0)
    s.rend = _coarsen_jit.compact_refs(s.start, s.vcnt, s.refs, s.fdead, s.vdead)
    st = _new_state(s.rend, len(s.refs), F0 - removed)
    for i in _COUNTERS:
        st[i] = st_stats[i]
    queue = None
    if st0[ST_STATUS] == STATUS_OK:
        queue = w0.queue
        for i in _QUEUE_SLOTS:
            st[i] = st0[i]
    w = _Sweep.new(n, len(s.ea), st, queue)
    w.fst[0] = max(w0.fst[0], w1.fst[0])
    return w, queue is not None


def _sweep(s: _Surface, o: TriOptions, w: _Sweep, target, prefilled, info, report):
    """Phases of cheapest-first collapses down to ``target`` faces (step 3 of the
    module docstring): each phase fills the queue with every edge (but the first
    when ``prefilled``) and collapses until the target or an empty queue; after a
    phase without a collapse the angle floor and the normal limit are relaxed
    twice, then the sweep reports a stall."""
    st = w.st
    relaxed = 0
    chunk = max((len(s.T) - target) // 20, 1000)  # collapses between two progress reports
    noregion = np.zeros(0, np.int8)
    floor, maxn = float(o.angle_floor_deg), float(o.max_normal_deg)
    for phase in range(o.max_passes):
        if st[ST_FACES] <= target:
            break
        if phase > 0 or not prefilled:
            _coarsen_jit.fill_queue(*s.arrays(), s.qscale, o.shape_weight, w.mark, w.work, noregion, -1, *w.queue, st)
        before = st[ST_COLLAPSES]
        while st[ST_FACES] > target and st[ST_ENTRIES] > 0:
            _collapse(s, w, max(target, int(st[ST_FACES]) - chunk), o, maxn, floor)
            _make_room(s, w)
            report(len(s.T) - st[ST_FACES])
        info["passes"] = phase + 1
        if st[ST_COLLAPSES] == before:
            if relaxed < 2:
                relaxed += 1
                floor = floor * 0.3 if relaxed == 1 else 0.0
                maxn = min(maxn + 20.0, 89.0)
                continue
            info["stalled"] = True
            break


def _repair(s: _Surface, o: TriOptions, w: _Sweep, target, info):
    """Faces below the angle floor that the sweep kept (needles and caps of the
    input next to locked points, or whose collapse cost more than the target
    needed): their edges are tried once more, worst face first, with the same
    checks and placement, a cost of at most _REPAIR_COST x the largest cost the
    sweep accepted (the geometric error stays of the sweep's order), and only
    when every face left is better than the worst face of the star. At most
    2 % of the target's faces go this way (step 4 of the module docstring)."""
    st = w.st
    if not (o.angle_floor_deg > 0 and w.fst[0] > 0):
        return
    sfl2 = np.sin(np.radians(o.angle_floor_deg)) ** 2
    w.fst[1] = _REPAIR_COST * w.fst[0]
    lowest = max(0, int(st[ST_FACES]) - max(10, int(0.02 * target)))
    for _ in range(3):
        _coarsen_jit.fill_repair(s.P, s.T, s.fdead, s.ver, sfl2, *w.queue, st)
        done = st[ST_COLLAPSES]
        while st[ST_FACES] > lowest and st[ST_ENTRIES] > 0:
            _collapse(s, w, lowest, o, float(o.max_normal_deg), float(o.angle_floor_deg), repair=True)
            _make_room(s, w)
        info["repaired"] = info.get("repaired", 0) + int(st[ST_COLLAPSES] - done)
        if st[ST_COLLAPSES] == done:
            break


def _compacted(s: _Surface, perm, inv):
    """The surviving points and faces, renumbered 0..n-1 in Z-order: (P (n, 3),
    T (f, 3), Q (n, 10) compact quadrics, lock (n,), fk sorted packed keys of the
    feature edges, fine_to_coarse (N,) in the input's numbering, point_parent (n,)
    input index of each point)."""
    n = len(s.P)
    root = _coarsen_jit.roots(s.parent)
    T = s.T[~s.fdead]
    alive = np.zeros(n, bool)
    alive[T.ravel()] = True
    comp = np.where(alive, np.cumsum(alive) - 1, -1)
    f2c = comp[root][inv]  # back to the input's numbering
    T = comp[T]
    fedges = comp[root[s.fedges]]
    fedges = fedges[(fedges >= 0).all(axis=1) & (fedges[:, 0] != fedges[:, 1])]
    orig = perm[np.flatnonzero(alive)]
    P, Q, lock = s.P[alive], s.QM[alive, :10], s.lock[alive]
    m = len(P)
    fk = np.unique(pack(fedges[:, 0], fedges[:, 1], m)) if len(fedges) else np.zeros(0, np.int64)
    return P, T, Q, lock, fk, f2c, orig


def _smooth_near_slivers(P, T, Q, lock, fk, o: TriOptions):
    """``o.smooth_iter`` steps of tangential relaxation of the free points of the
    faces below the angle floor (elsewhere the QEM placement is better); returns
    (P (n, 3), sine of each face's smallest angle (f,))."""
    n = len(P)
    sfl = np.sin(np.radians(max(o.angle_floor_deg, 1.0)))
    sm = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])[0]
    if o.smooth_iter > 0 and len(T) and bool((sm < sfl).any()):
        ea, eb, keys, cnt, fe = edge_table(T, n)
        feat = in_sorted(keys, fk) | (cnt == 1)
        fval = np.bincount(ea[feat], minlength=n) + np.bincount(eb[feat], minlength=n)
        free = (fval == 0) & ~lock
        Q4 = _expand(Q)
        for _ in range(o.smooth_iter):
            near = np.zeros(n, bool)
            near[T[sm < sfl].ravel()] = True
            if not (near & free).any():
                break
            P = _smooth(P, T, Q4, free & near)
            sm = _sin_min_angle(P[T[:, 0]], P[T[:, 1]], P[T[:, 2]])[0]
    return P, sm


def _flip_slivers(P, T, sm, fk, o: TriOptions, c2, info):
    """Faces still below the floor (both ends of their short edge locked, e.g. a
    lone crease edge of a scan): the diagonal of such a face and its neighbour is
    swapped when that raises the pair's smallest angle, the two faces bend by at
    most _FLIP_DIHEDRAL and the two diagonals are within the geometric tolerance
    of each other (points never move; feature edges and borders are never
    flipped). Returns the faces (f, 3)."""
    if o.angle_floor_deg > 0 and len(T) > 1 and bool((sm < np.sin(np.radians(o.angle_floor_deg))).any()):
        T, nflip = improve_by_flips(P, T, fk, max_dihedral_deg=_FLIP_DIHEDRAL, below_deg=o.angle_floor_deg,
                                    max_distance=_FLIP_TOL * float(o.tol) * np.sqrt(c2))
        info["flips"] = nflip
    return T


def _report(progress, total, removed):
    """Progress callback of the sweep: ``removed`` faces of ``total`` to remove."""
    if progress is not None:
        progress(min(1.0, removed / total))


def coarsen_triangles(points, faces, *, options: TriOptions, extra_feature_edges=None, locked=None,
                      progress=None):
    """Coarsen a triangle surface to ``options.target_faces`` faces.

    Parameters
    ----------
    points : (N, 3) float64
    faces : (F, 3) int64, consistently oriented
    options : TriOptions
    extra_feature_edges : (K, 2) int64 or None, edges kept as curves
    locked : (N,) bool or None, points that must survive unmoved
    progress : callable(fraction in [0, 1]) or None

    Returns
    -------
    points : (n, 3) float64; faces : (f, 3) int64; fine_to_coarse : (N,) int64
    (-1 for points not referenced by any face); point_parent : (n,) int64;
    info : dict (passes, collapses, rejected, feature_edges_in, feature_edges_out,
    corners, stalled, feature_edges (K, 2), locked (n,) bool)
    """
    o = options
    perm, inv, P, T, locked, extra = _zorder(points, faces, locked, extra_feature_edges)
    s = _analyse(P, T, o, extra, locked)
    F0, n = len(s.T), len(s.P)
    target = int(o.target_faces)
    info = dict(passes=0, collapses=0, rejected=0, stalled=False,
                feature_edges_in=int(len(s.fedges)), corners=int(s.lock.sum()))
    report = partial(_report, progress, max(F0 - target, 1))
    prefilled = False
    if F0 >= _TWO_REGION_MIN_FACES and F0 - target > 0.2 * F0:
        w, prefilled = _two_region_sweeps(s, o, target)
        report(F0 - w.st[ST_FACES])
    else:
        w = _Sweep.new(n, len(s.ea), _new_state(s.rend, len(s.refs), F0))
    _sweep(s, o, w, target, prefilled, info, report)
    _repair(s, o, w, target, info)
    info["collapses"] = int(w.st[ST_COLLAPSES])
    info["rejected"] = int(w.st[ST_REJECTED])
    info["pops"], info["pushes"] = int(w.st[ST_POPS]), int(w.st[ST_PUSHES])
    P, T, Q, lock, fk, f2c, orig = _compacted(s, perm, inv)
    P, sm = _smooth_near_slivers(P, T, Q, lock, fk, o)
    T = _flip_slivers(P, T, sm, fk, o, s.c2, info)
    n = len(P)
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


