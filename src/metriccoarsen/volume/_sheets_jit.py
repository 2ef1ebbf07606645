"""Compiled kernels of :mod:`metriccoarsen.volume.sheets` (numba): edge lookups,
the end components of the quad faces, ranks of edge classes, the sides and
graph of sheet pieces, and the removal rules of their points.

Each kernel does in one or two linear passes what a numpy / scipy form does
with a sort or a hash (``np.unique``, ``searchsorted`` over packed keys,
``scipy.sparse.csgraph.connected_components``), with exactly the same values
(``tests/volume/test_sheets_jit.py`` pins every kernel against its numpy form).

Conventions: an edge ``e`` is the sorted point pair ``E[e] = (lo, hi)`` of
``topology.edges`` (lexicographically sorted); its two *ends* are the nodes
``2 e + s`` with ``s = 0`` for ``lo`` and ``s = 1`` for ``hi``.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, uf_find, uf_union


# ------------------------------------------------------------------ edges
@numba.njit(**INLINE)
def _lookup1(ptr, E1, x, y):  # pragma: no cover - compiled
    """Edge id of the point pair (x, y), either order; -1 when no edge."""
    if x > y:
        x, y = y, x
    if x < 0 or y >= ptr.shape[0] - 1:
        return -1
    for j in range(ptr[x], ptr[x + 1]):
        v = E1[j]
        if v == y:
            return j
        if v > y:
            return -1
    return -1


@numba.njit(**JIT)
def lookup_edges(ptr, E1, a, b):  # pragma: no cover - compiled
    """Edge ids of the point pairs ``(a[i], b[i])`` (either order); -1 where
    the pair is no edge.

    ptr (N + 1,) int64: the edges whose smaller point is ``p`` are
    ``ptr[p]:ptr[p + 1]`` (lexicographic order); E1 (E,) int64 their larger
    points (sorted within a row); a, b (m,) int64 point ids. Returns (m,) int64.
    Same as a ``searchsorted`` of the packed keys ``lo * N + hi``.
    """
    m = a.shape[0]
    out = np.empty(m, np.int64)
    for i in range(m):
        out[i] = _lookup1(ptr, E1, a[i], b[i])
    return out


# ------------------------------------------------------------------ components
@numba.njit(**INLINE)
def _link_face(parent, Q, f, e01, e12, e23, e30, elig, use):  # pragma: no cover - compiled
    """Union the end nodes across quad face f (see end_components)."""
    f0 = Q[f, 0]
    f1 = Q[f, 1]
    f2 = Q[f, 2]
    f3 = Q[f, 3]
    if not use or (elig[e01] and elig[e23]):
        sa = 1 if f0 > f1 else 0  # end bit of f0 in e01
        sb = 1 if f3 > f2 else 0  # end bit of f3 (f0's partner) in e23
        uf_union(parent, 2 * e01 + sa, 2 * e23 + sb)
        uf_union(parent, 2 * e01 + 1 - sa, 2 * e23 + 1 - sb)
    if not use or (elig[e12] and elig[e30]):
        sa = 1 if f1 > f2 else 0  # end bit of f1 in e12
        sb = 1 if f0 > f3 else 0  # end bit of f0 (f1's partner) in e30
        uf_union(parent, 2 * e12 + sa, 2 * e30 + sb)
        uf_union(parent, 2 * e12 + 1 - sa, 2 * e30 + 1 - sb)


@numba.njit(**JIT)
def _label(parent):  # pragma: no cover - compiled
    """Component labels of a union-find forest, numbered in the order of every
    component's smallest node (as scipy's connected_components)."""
    nn = parent.shape[0]
    lab = np.empty(nn, parent.dtype)
    rl = np.full(nn, -1, parent.dtype)  # label of each root
    k = 0
    for v in range(nn):
        r = uf_find(parent, v)
        if rl[r] < 0:
            rl[r] = k
            k += 1
        lab[v] = rl[r]
    return lab


@numba.njit(**JIT)
def end_components(nE, Q, qe, elig, proto):  # pragma: no cover - compiled
    """(2 nE,) component label of every edge-end node, the ends linked
    across the quad faces.

    Q (F, 4) int64 quad faces ``f0 f1 f2 f3`` (cyclic), qe (F, 4) int64 the
    edge ids of f0-f1, f1-f2, f2-f3, f3-f0 (faces with a -1 are skipped);
    elig (nE,) bool, or (0,) for all edges: a pair of opposite edges links
    only when both are eligible. proto (0,) int32 or int64: the integer type
    of the work arrays and of the labels (int32 halves the memory traffic of
    the random accesses; needs 2 nE < 2**31). Across a face, ``f0 ~ f3`` and
    ``f1 ~ f2`` (pair f0-f1 / f2-f3) and ``f1 ~ f0``, ``f2 ~ f3`` (pair
    f1-f2 / f3-f0).

    Labels are numbered in the order of every component's smallest node, as
    ``scipy.sparse.csgraph.connected_components`` numbers them.
    """
    nn = 2 * nE
    use = elig.shape[0] == nE
    parent = np.empty(nn, proto.dtype)
    for v in range(nn):
        parent[v] = v
    for f in range(Q.shape[0]):
        e01 = qe[f, 0]
        e12 = qe[f, 1]
        e23 = qe[f, 2]
        e30 = qe[f, 3]
        if e01 < 0 or e12 < 0 or e23 < 0 or e30 < 0:
            continue
        _link_face(parent, Q, f, e01, e12, e23, e30, elig, use)
    return _label(parent)


@numba.njit(**JIT)
def quad_topology(ptr, E1, Q, nE, proto):  # pragma: no cover - compiled
    """Edge ids, end components and facts of the quad faces in one pass.

    ptr, E1: the edge table (lookup_edges), Q (F, 4) int64 quad faces, nE
    edges, proto as in end_components. Returns qe (F, 4) int64 (the
    edge ids of the sides f0-f1, f1-f2, f2-f3, f3-f0; -1: no edge), lab (2 nE,) (end_components over all faces),
    has_q (nE,) bool (edge of a quad face) and cross (F', 2) int64 (the
    edges f0-f1, f1-f2 of the faces whose four sides exist, in face order).
    """
    F = Q.shape[0]
    nn = 2 * nE
    parent = np.empty(nn, proto.dtype)
    for v in range(nn):
        parent[v] = v
    qe = np.empty((F, 4), np.int64)
    has_q = np.zeros(nE, np.bool_)
    cross = np.empty((F, 2), np.int64)
    nf = 0
    el = np.zeros(0, np.bool_)
    for f in range(F):
        full = True
        for j in range(4):
            e = _lookup1(ptr, E1, Q[f, j], Q[f, (j + 1) % 4])
            qe[f, j] = e
            if e >= 0:
                has_q[e] = True
            else:
                full = False
        if full:
            cross[nf, 0] = qe[f, 0]
            cross[nf, 1] = qe[f, 1]
            nf += 1
            _link_face(parent, Q, f, qe[f, 0], qe[f, 1], qe[f, 2], qe[f, 3], el, False)
    return qe, _label(parent), has_q, cross[:nf].copy()


@numba.njit(**JIT)
def rank_pairs(c0, c1, K):  # pragma: no cover - compiled
    """Ranks of the unordered pairs ``{c0[i], c1[i]}`` (values in [0, K)):
    ((m,) int64 id of each pair among the distinct (min, max) pairs in
    lexicographic order, number of distinct pairs), as ``np.unique(min * K +
    max, return_inverse=True)``. Two stable counting sorts (max, then min)."""
    m = c0.shape[0]
    lo = np.empty(m, np.int64)
    hi = np.empty(m, np.int64)
    for i in range(m):
        if c0[i] <= c1[i]:
            lo[i] = c0[i]
            hi[i] = c1[i]
        else:
            lo[i] = c1[i]
            hi[i] = c0[i]
    cnt = np.zeros(K + 1, np.int64)
    for i in range(m):
        cnt[hi[i] + 1] += 1
    for v in range(K):
        cnt[v + 1] += cnt[v]
    o1 = np.empty(m, np.int64)
    for i in range(m):
        o1[cnt[hi[i]]] = i
        cnt[hi[i]] += 1
    cnt[:] = 0
    for i in range(m):
        cnt[lo[i] + 1] += 1
    for v in range(K):
        cnt[v + 1] += cnt[v]
    o2 = np.empty(m, np.int64)
    for t in range(m):
        i = o1[t]
        o2[cnt[lo[i]]] = i
        cnt[lo[i]] += 1
    ids = np.empty(m, np.int64)
    g = -1
    pl = -1
    ph = -1
    for t in range(m):
        i = o2[t]
        if lo[i] != pl or hi[i] != ph:
            g += 1
            pl = lo[i]
            ph = hi[i]
        ids[i] = g
    return ids, g + 1


@numba.njit(**JIT)
def rank_ends(lab, pe):  # pragma: no cover - compiled
    """Class (piece) ids of the edges ``pe`` from their end components:
    ((m,) int64 rank of the unordered pair ``{lab[2 e], lab[2 e + 1]}`` among
    the distinct pairs of the edges pe, lexicographic; number of pairs), as
    ``rank_pairs(lab[2 pe], lab[2 pe + 1])``.

    Every link of the end graph has a twin between the two other ends
    (end_components), so the end swap ``2 e + s -> 2 e + 1 - s`` maps
    components onto components: a component c has a single partner (the
    component of the other ends of its edges) and the pair is fixed by its
    smaller component. The rank is then the rank of the smaller label, one
    pass over the labels; should a label meet two partners (never, by the
    argument above) the two counting sorts of rank_pairs are used.
    """
    m = pe.shape[0]
    K = lab.shape[0]
    partner = np.full(K, -1, lab.dtype)
    unique_partner = True
    for i in range(m):
        x = lab[2 * pe[i]]
        y = lab[2 * pe[i] + 1]
        if y < x:
            x, y = y, x
        if partner[x] < 0:
            partner[x] = y
        elif partner[x] != y:
            unique_partner = False
    if not unique_partner:
        l0 = np.empty(m, np.int64)
        l1 = np.empty(m, np.int64)
        for i in range(m):
            l0[i] = lab[2 * pe[i]]
            l1[i] = lab[2 * pe[i] + 1]
        return rank_pairs(l0, l1, K)
    rank = partner  # reused: rank of every smaller label in use
    k = 0
    for c in range(K):
        if partner[c] >= 0:
            rank[c] = k
            k += 1
    ids = np.empty(m, np.int64)
    for i in range(m):
        ids[i] = rank[min(lab[2 * pe[i]], lab[2 * pe[i] + 1])]
    return ids, k


# ------------------------------------------------------------------ sides of the pieces
@numba.njit(**JIT)
def piece_sides(piece, pe, lab, E, P, n):  # pragma: no cover - compiled
    """Sides of the pieces and the (piece, point) keys met twice.

    piece (m,) int64 in [0, P) the piece of every eligible edge, pe (m,) int64
    its edge id, lab (2 nE,) int64 end components, E (nE, 2) int64 edges, n
    the number of points. Side A of a piece is the end component of end 0 of
    its first edge (in entry order).

    Returns a_pt, b_pt (m,) int64 the A-side / B-side point of every entry;
    bad (P,) bool pieces with a Moebius edge (both ends in one component) or
    a point on both sides; multiA, multiB (m,) bool entries whose A (B) point
    is the A (B) point of another edge of the same piece.
    """
    m = piece.shape[0]
    # first entry and entry count of every piece
    first = np.full(P, -1, np.int64)
    start = np.zeros(P + 1, np.int64)
    for i in range(m):
        p = piece[i]
        if first[p] < 0:
            first[p] = i
        start[p + 1] += 1
    for p in range(P):
        start[p + 1] += start[p]
    # sides of every entry, also written grouped by piece (counting sort) so
    # that the per-piece passes below read sequentially
    a_pt = np.empty(m, np.int64)
    b_pt = np.empty(m, np.int64)
    bad = np.zeros(P, np.bool_)
    sa = np.empty(m, np.int64)
    sb = np.empty(m, np.int64)
    si = np.empty(m, np.int64)
    pos = start[:-1].copy()
    for i in range(m):
        p = piece[i]
        e = pe[i]
        ref = lab[2 * pe[first[p]]]
        s = 0 if lab[2 * e] == ref else 1
        x = E[e, s]
        y = E[e, 1 - s]
        a_pt[i] = x
        b_pt[i] = y
        if lab[2 * e] == lab[2 * e + 1]:
            bad[p] = True
        q = pos[p]
        sa[q] = x
        sb[q] = y
        si[q] = i
        pos[p] = q + 1
    # per piece: how often each point is an A / a B point
    cA = np.zeros(n, np.int32)
    cB = np.zeros(n, np.int32)
    multiA = np.zeros(m, np.bool_)
    multiB = np.zeros(m, np.bool_)
    for p in range(P):
        for t in range(start[p], start[p + 1]):
            cA[sa[t]] += 1
            cB[sb[t]] += 1
        for t in range(start[p], start[p + 1]):
            if cA[sa[t]] > 1:
                multiA[si[t]] = True
            if cB[sb[t]] > 1:
                multiB[si[t]] = True
            if cB[sa[t]] > 0:
                bad[p] = True
        for t in range(start[p], start[p + 1]):
            cA[sa[t]] = 0
            cB[sb[t]] = 0
    return a_pt, b_pt, bad, multiA, multiB


@numba.njit(**INLINE)
def _removable1(hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz, e, p):  # pragma: no cover - compiled
    """Point p may be merged along edge e into its other end (the rules of
    sheets._removable): not hard, a boundary point along a boundary edge, a
    curve point along a feature edge, every zone bit of p set on e. Written
    without early exits (a branch-free form, the faster one in numba)."""
    z = np.uint64(0)
    for w in range(pz.shape[1]):
        z |= pz[p, w] & ~ez[e, w]
    for w in range(pcz.shape[1]):
        z |= pcz[p, w] & ~ecz[e, w]
    bad = hard[p] | (bnd[p] > bedge[e]) | (curve[p] > fedge[e])
    return (not bad) and z == 0


@numba.njit(**JIT)
def removable(hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz, e, p):  # pragma: no cover - compiled
    """(m,) bool: point ``p[i]`` may be merged along edge ``e[i]`` into its
    other end. hard, bnd, curve (N,) bool; bedge, fedge (E,) bool; pz, pcz
    (N, W) uint64 and ez, ecz (E, W') uint64 zone bit sets (sheets._Rules)."""
    m = e.shape[0]
    out = np.empty(m, np.bool_)
    for i in range(m):
        out[i] = _removable1(hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz, e[i], p[i])
    return out


@numba.njit(**JIT)
def side_rules(piece, pe, a_pt, b_pt, multiA, multiB, active, P, n,
               hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz):  # pragma: no cover - compiled
    """Per piece facts of its two sides.

    Returns inact (P,) bool (an entry with an inactive end), canA, canB (P,)
    bool (every A / B point removable along its edge and used by one edge of
    the side), nbA, nbB (P,) float64 boundary points per side, minA, minB
    (P,) int64 smallest point id per side (n when empty).
    """
    inact = np.zeros(P, np.bool_)
    canA = np.ones(P, np.bool_)
    canB = np.ones(P, np.bool_)
    nbA = np.zeros(P, np.float64)
    nbB = np.zeros(P, np.float64)
    minA = np.full(P, n, np.int64)
    minB = np.full(P, n, np.int64)
    for i in range(piece.shape[0]):
        p = piece[i]
        e = pe[i]
        x = a_pt[i]
        y = b_pt[i]
        if not (active[x] and active[y]):
            inact[p] = True
        if multiA[i] or not _removable1(hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz, e, x):
            canA[p] = False
        if multiB[i] or not _removable1(hard, bnd, bedge, curve, fedge, pz, ez, pcz, ecz, e, y):
            canB[p] = False
        if bnd[x]:
            nbA[p] += 1.0
        if bnd[y]:
            nbB[p] += 1.0
        if x < minA[p]:
            minA[p] = x
        if y < minB[p]:
            minB[p] = y
    return inact, canA, canB, nbA, nbB, minA, minB


# ------------------------------------------------------------------ quad faces and crossings
@numba.njit(**JIT)
def crossing_flags(cross, pe_loc, n_el, ti, tj):  # pragma: no cover - compiled
    """(n_pairs,) bool: the touching pairs (ti[k], tj[k]) (ti < tj, local piece ids
    in [0, n_el)) that also *cross*: some quad face has its two opposite-edge
    pairs in the two pieces.

    cross (F', 2) int64 the first edges of the two pairs of every full quad
    face (sheets._cross_pairs), pe_loc (E,) int64 the local piece of every
    edge (-1: none). Same as ``np.isin(ti * n_el + tj, np.unique(cmin * n_el
    + cmax))`` over the faces whose two pieces exist and differ.
    """
    Fc = cross.shape[0]
    n_pairs = ti.shape[0]
    # crossing neighbours per smaller piece (CSR, with repeats)
    cnt = np.zeros(n_el + 1, np.int64)
    for f in range(Fc):
        u = pe_loc[cross[f, 0]]
        v = pe_loc[cross[f, 1]]
        if u >= 0 and v >= 0 and u != v:
            cnt[min(u, v) + 1] += 1
    for r in range(n_el):
        cnt[r + 1] += cnt[r]
    nb = np.empty(cnt[n_el], np.int64)
    pos = cnt[:-1].copy()
    for f in range(Fc):
        u = pe_loc[cross[f, 0]]
        v = pe_loc[cross[f, 1]]
        if u >= 0 and v >= 0 and u != v:
            r = min(u, v)
            nb[pos[r]] = max(u, v)
            pos[r] += 1
    # touching pairs per row
    tc = np.zeros(n_el + 1, np.int64)
    for k in range(n_pairs):
        tc[ti[k] + 1] += 1
    for r in range(n_el):
        tc[r + 1] += tc[r]
    tord = np.empty(n_pairs, np.int64)
    tpos = tc[:-1].copy()
    for k in range(n_pairs):
        tord[tpos[ti[k]]] = k
        tpos[ti[k]] += 1
    stamp = np.full(n_el, -1, np.int64)
    out = np.zeros(n_pairs, np.bool_)
    for r in range(n_el):
        if cnt[r] == cnt[r + 1] or tc[r] == tc[r + 1]:
            continue
        for q in range(cnt[r], cnt[r + 1]):
            stamp[nb[q]] = r
        for q in range(tc[r], tc[r + 1]):
            k = tord[q]
            out[k] = stamp[tj[k]] == r
    return out


@numba.njit(**JIT)
def piece_graph(pl, a_pt, b_pt, n_el, n):  # pragma: no cover - compiled
    """Pairs of pieces that touch (share a point) and which of their sides
    touch the other piece.

    pl (m,) int64 local piece in [0, n_el) of every entry (an edge of a
    piece), a_pt, b_pt (m,) int64 its A-side / B-side point, n points.
    Returns ti, tj (n_pairs,) int64 the distinct touching pairs, ti < tj, grouped
    by ti (the upper triangle of ``S S^n_pairs``, S the (n_el, n) piece-point
    incidence), and (n_pairs,) bool flags: ``uA`` (``uB``) some A-side (B-side)
    point of ti is a point of tj; ``vA``, ``vB`` the same for tj towards ti.

    Gustavson's row-by-row product: the (piece, side bits) of every point
    (merged per point), the points of every piece (its entries' ends), then
    per piece u the pieces v > u met at its points, marked in a dense
    (n_el,) array.
    """
    m = pl.shape[0]
    # 1. (piece, side bits) records grouped by point (counting sort), merged per point
    start = np.zeros(n + 1, np.int64)
    for i in range(m):
        start[a_pt[i] + 1] += 1
        start[b_pt[i] + 1] += 1
    for x in range(n):
        start[x + 1] += start[x]
    rp = np.empty(2 * m, np.int64)
    rs = np.empty(2 * m, np.int8)  # 1: side A, 2: side B
    pos = start[:-1].copy()
    for i in range(m):
        q = pos[a_pt[i]]
        rp[q] = pl[i]
        rs[q] = 1
        pos[a_pt[i]] = q + 1
        q = pos[b_pt[i]]
        rp[q] = pl[i]
        rs[q] = 2
        pos[b_pt[i]] = q + 1
    nd = np.zeros(n, np.int64)  # distinct pieces of every point, in rp[start[x]:start[x] + nd[x]]
    for x in range(n):
        s0 = start[x]
        k = 0
        for q in range(s0, start[x + 1]):
            p = rp[q]
            found = False
            for r in range(s0, s0 + k):
                if rp[r] == p:
                    rs[r] |= rs[q]
                    found = True
                    break
            if not found:
                rp[s0 + k] = p
                rs[s0 + k] = rs[q]
                k += 1
        nd[x] = k
    # 2. the points of every piece with its side there: the entries' two ends,
    # grouped by piece (a point met twice only repeats OR-ed flags below)
    pstart = np.zeros(n_el + 1, np.int64)
    for i in range(m):
        pstart[pl[i] + 1] += 2
    for u in range(n_el):
        pstart[u + 1] += pstart[u]
    ppt = np.empty(2 * m, np.int64)
    pps = np.empty(2 * m, np.int8)
    ppos = pstart[:-1].copy()
    for i in range(m):
        q = ppos[pl[i]]
        ppt[q] = a_pt[i]
        pps[q] = 1
        ppt[q + 1] = b_pt[i]
        pps[q + 1] = 2
        ppos[pl[i]] = q + 2
    # 3. per piece u: the pieces v > u at its points, their flags OR-ed
    mark = np.full(n_el, -1, np.int64)
    fl = np.zeros(n_el, np.int8)  # bits 1, 2: sides of u touching v; 4, 8: sides of v touching u
    buf = np.empty(n_el, np.int64)
    cap = max(16, 4 * n_el)
    ti = np.empty(cap, np.int64)
    tj = np.empty(cap, np.int64)
    tf = np.empty(cap, np.int8)
    n_pairs = 0
    for u in range(n_el):
        nb = 0
        for q in range(pstart[u], pstart[u + 1]):
            x = ppt[q]
            su = pps[q]
            for r in range(start[x], start[x] + nd[x]):
                v = rp[r]
                if v <= u:
                    continue
                if mark[v] != u:
                    mark[v] = u
                    fl[v] = 0
                    buf[nb] = v
                    nb += 1
                fl[v] |= su | (rs[r] << 2)
        if n_pairs + nb > cap:
            cap = max(2 * cap, n_pairs + nb)
            ti2 = np.empty(cap, np.int64)
            tj2 = np.empty(cap, np.int64)
            tf2 = np.empty(cap, np.int8)
            ti2[:n_pairs] = ti[:n_pairs]
            tj2[:n_pairs] = tj[:n_pairs]
            tf2[:n_pairs] = tf[:n_pairs]
            ti, tj, tf = ti2, tj2, tf2
        for k in range(nb):
            v = buf[k]
            ti[n_pairs] = u
            tj[n_pairs] = v
            tf[n_pairs] = fl[v]
            n_pairs += 1
    uA = np.empty(n_pairs, np.bool_)
    uB = np.empty(n_pairs, np.bool_)
    vA = np.empty(n_pairs, np.bool_)
    vB = np.empty(n_pairs, np.bool_)
    for t in range(n_pairs):
        uA[t] = (tf[t] & 1) != 0
        uB[t] = (tf[t] & 2) != 0
        vA[t] = (tf[t] & 4) != 0
        vB[t] = (tf[t] & 8) != 0
    return ti[:n_pairs].copy(), tj[:n_pairs].copy(), uA, uB, vA, vB


@numba.njit(**JIT)
def sets_per_item(n, vals, sid):  # pragma: no cover - compiled
    """(n,) int64 number of distinct sets holding every item: vals (m,) int64
    items in [0, n), sid (m,) int64 their set, each set's items contiguous."""
    cnt = np.zeros(n, np.int64)
    last = np.full(n, -1, np.int64)
    for i in range(vals.shape[0]):
        v = vals[i]
        if last[v] != sid[i]:
            last[v] = sid[i]
            cnt[v] += 1
    return cnt
