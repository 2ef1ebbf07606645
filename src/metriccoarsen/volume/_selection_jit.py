"""Compiled kernels of :mod:`metriccoarsen.volume.selection` (numba).

They compute metric edge lengths, the spacing criterion's conflicts, Luby
rounds of the independent sets, nearest kept targets, union-find forests of
the layer chords, BFS levels, the directed pairs of the layer chords and the
cells a dry-run contraction only moves.

Each kernel performs the operations of a numpy form in the same order (no
fast-math, no FMA contraction), so its results are bit-identical to it; it
saves the memory traffic of strided component arrays and of sort-based
grouping. The tests pin the kernels against those forms.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, metric_length, uf_find, uf_union


@numba.njit(**JIT)
def metric_edge_length(pts, M, E):  # pragma: no cover - compiled
    """Metric length of edges: pts (N, g) float64, M (N, d, d) float64 with
    d <= g, E (m, 2) int64 -> (m,) float64, ``0.5 (la + lb)`` with
    ``la = sqrt(v^T M_a v)``, v = (pts[b] - pts[a])[:d].

    The quadratic form sums ``v_i M_ij v_j`` with i outer, j inner, left to
    right from 0.0: the order of ``np.einsum("ei,eij,ej->e", ...)``, so the
    result equals the numpy form of ``selection.metric_edge_length`` bit for
    bit, without its (m, d, d) gathered metrics.
    """
    m = E.shape[0]
    d = M.shape[1]
    out = np.empty(m)
    v = np.empty(3)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        out[e] = metric_length(pts, M, a, b, a, b, d, v)
    return out


@numba.njit(**JIT)
def spacing_mask(E, L, n, beta):  # pragma: no cover - compiled
    """Spacing conflicts: E (m, 2) int64 edges, L (m,) float64 lengths, n
    points -> (m,) bool ``L < beta (Sp[a] + Sp[b])`` with ``Sp = 0.5 nn``,
    nn (n,) the smallest L at each point (inf where none; NaN propagates as
    in ``np.minimum.at``)."""
    m = E.shape[0]
    nn = np.full(n, np.inf)
    for e in range(m):
        x = L[e]
        for s in range(2):
            p = E[e, s]
            y = nn[p]
            if y != y:
                continue
            if x != x or x < y:
                nn[p] = x
    out = np.empty(m, np.bool_)
    for e in range(m):
        out[e] = L[e] < beta * (0.5 * nn[E[e, 0]] + 0.5 * nn[E[e, 1]])
    return out


@numba.njit(**JIT)
def _both_csr(E, n):  # pragma: no cover - compiled
    """CSR of an undirected edge list, both directions: E (m, 2) int64 ->
    indptr (n + 1,) int64, adj (2 m,) int64 (a row lists, edge by edge,
    the other end of every edge at the point)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    adj = np.empty(2 * m, np.int64)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        adj[pos[a]] = b
        pos[a] += 1
        adj[pos[b]] = a
        pos[b] += 1
    return indptr, adj


@numba.njit(**JIT)
def luby_rounds(E, pr, state, forced, max_rounds):  # pragma: no cover - compiled
    """Luby rounds of ``selection.luby_mis``, in place on ``state``.

    E (m, 2) int64 edges; pr (n,) float64 strict priorities; state (n,) int8
    (0 undecided, 1 in, -1 out; forced points already 1); forced (n,) bool.
    First the undecided neighbours of forced points go out; then, per round
    (at most ``max_rounds``), every undecided point whose priority is above
    the largest priority of its undecided neighbours (``np.maximum`` over
    them: NaN propagates, no neighbour = -inf) joins, and the undecided
    neighbours of the round's winners go out. Left undecided points join.
    The same rounds as the numpy form, evaluated on the undecided points only.
    """
    n = state.shape[0]
    indptr, adj = _both_csr(E, n)
    for p in range(n):
        if forced[p]:
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    state[q] = -1
    und = np.empty(n, np.int64)
    nu = 0
    for p in range(n):
        if state[p] == 0:
            und[nu] = p
            nu += 1
    win = np.empty(n, np.int64)
    for _r in range(max_rounds):
        if nu == 0:
            break
        nw = 0
        for i in range(nu):
            p = und[i]
            best = -np.inf
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    x = pr[q]
                    if best != best:
                        continue
                    if x != x or x > best:
                        best = x
            if pr[p] > best:
                win[nw] = p
                nw += 1
        for i in range(nw):
            state[win[i]] = 1
        for i in range(nw):
            p = win[i]
            for t in range(indptr[p], indptr[p + 1]):
                q = adj[t]
                if state[q] == 0:
                    state[q] = -1
        k = 0
        for i in range(nu):
            if state[und[i]] == 0:
                und[k] = und[i]
                k += 1
        nu = k
    for i in range(nu):
        state[und[i]] = 1


@numba.njit(**INLINE)
def _before(la, ba, lb, bb):  # pragma: no cover - compiled
    """(la, ba) before (lb, bb) in ``np.lexsort((b, L))`` order (NaN last)."""
    if la != la:
        if lb != lb:
            return ba < bb
        return False
    if lb != lb:
        return True
    if la < lb:
        return True
    if la > lb:
        return False
    return ba < bb


@numba.njit(**JIT)
def nearest_target(remove_mask, keep_mask, E, L, rank):  # pragma: no cover - compiled
    """``selection.nearest_target``: for every point p with remove_mask[p],
    the rank-th of its neighbours q (through E (m, 2) int64, both
    directions) with keep_mask[q], ordered by (L, q) (NaN lengths last).

    Returns (remove, keep) int64, ascending in remove (points with at most
    ``rank`` such neighbours are left out).
    """
    n = remove_mask.shape[0]
    m = E.shape[0]
    cnt = np.zeros(n + 1, np.int64)
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        if remove_mask[a] and keep_mask[b]:
            cnt[a + 1] += 1
        if remove_mask[b] and keep_mask[a]:
            cnt[b + 1] += 1
    for i in range(n):
        cnt[i + 1] += cnt[i]
    tot = cnt[n]
    nb = np.empty(tot, np.int64)
    nl = np.empty(tot)
    pos = cnt[:-1].copy()
    for e in range(m):
        a = E[e, 0]
        b = E[e, 1]
        if remove_mask[a] and keep_mask[b]:
            nb[pos[a]] = b
            nl[pos[a]] = L[e]
            pos[a] += 1
        if remove_mask[b] and keep_mask[a]:
            nb[pos[b]] = a
            nl[pos[b]] = L[e]
            pos[b] += 1
    nr = 0
    for p in range(n):
        if cnt[p + 1] - cnt[p] > rank:
            nr += 1
    rem = np.empty(nr, np.int64)
    tgt = np.empty(nr, np.int64)
    k = 0
    for p in range(n):
        lo = cnt[p]
        up = cnt[p + 1]
        if up - lo <= rank:
            continue
        # insertion sort of the row by (L, q): rows are short
        for s in range(lo + 1, up):
            xl = nl[s]
            xb = nb[s]
            t = s - 1
            while t >= lo and _before(xl, xb, nl[t], nb[t]):
                nl[t + 1] = nl[t]
                nb[t + 1] = nb[t]
                t -= 1
            nl[t + 1] = xl
            nb[t + 1] = xb
        rem[k] = p
        tgt[k] = nb[lo + rank]
        k += 1
    return rem, tgt


@numba.njit(**JIT)
def union_cells(data, rid, lay, parent):  # pragma: no cover - compiled
    """Join, cell by cell, the marked nodes of the same layer.

    data (n, k) int cell nodes; rid (N,) int64 index of a node among the
    marked ones (-1 unmarked); lay (R,) int64 layer of each marked node;
    parent (R,) int64 union-find forest, updated in place (a root is the
    smallest index of its set).
    """
    n, k = data.shape
    for c in range(n):
        for s in range(k):
            i = rid[data[c, s]]
            if i < 0:
                continue
            for t in range(s + 1, k):
                j = rid[data[c, t]]
                if j < 0 or lay[j] != lay[i]:
                    continue
                uf_union(parent, i, j)


@numba.njit(**JIT)
def forest_labels(parent):  # pragma: no cover - compiled
    """(R,) int64 component labels of a union-find forest whose roots are the
    smallest members, numbered by their smallest member (the labels of
    ``scipy.sparse.csgraph.connected_components``)."""
    R = parent.shape[0]
    lab = np.empty(R, np.int64)
    g = 0
    for i in range(R):
        r = uf_find(parent, i)
        if r == i:
            lab[i] = g
            g += 1
        else:
            lab[i] = lab[r]
    return lab


@numba.njit(**JIT)
def bfs_levels(E, use, seeds, n):  # pragma: no cover - compiled
    """Breadth-first levels from several seeds: E (m, 2) int64 edges, use (m,)
    bool edges that may be crossed (both ways), seeds (S,) int64 -> (n,)
    int64, 1 at the seeds, 1 + graph distance to the nearest seed, -1 where
    not reached (the distances of an unweighted shortest path from a
    virtual node joined to every seed)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        if use[e]:
            indptr[E[e, 0] + 1] += 1
            indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    adj = np.empty(indptr[n], np.int64)
    for e in range(m):
        if use[e]:
            a = E[e, 0]
            b = E[e, 1]
            adj[pos[a]] = b
            pos[a] += 1
            adj[pos[b]] = a
            pos[b] += 1
    d = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    qe = 0
    for s in seeds:
        if d[s] < 0:
            d[s] = 1
            queue[qe] = s
            qe += 1
    qh = 0
    while qh < qe:
        p = queue[qh]
        qh += 1
        for t in range(indptr[p], indptr[p + 1]):
            q = adj[t]
            if d[q] < 0:
                d[q] = d[p] + 1
                queue[qe] = q
                qe += 1
    return d


@numba.njit(**JIT)
def chord_pairs(E, layer):  # pragma: no cover - compiled
    """Directed edges from a point of an even layer to a neighbour of the
    layer below: E (m, 2) int64, layer (N,) int64 ->
    a, b (p,) int64, the pairs (E[:, 0] -> E[:, 1]) then (E[:, 1] -> E[:, 0])
    with ``layer[a] > 0``, ``layer[a]`` even and ``layer[b] == layer[a] - 1``
    (the order of ``np.r_[E[:, 0], E[:, 1]][ok]``)."""
    m = E.shape[0]
    cnt = 0
    for s in range(2):
        for e in range(m):
            la = layer[E[e, s]]
            if la > 0 and la % 2 == 0 and layer[E[e, 1 - s]] == la - 1:
                cnt += 1
    a = np.empty(cnt, np.int64)
    b = np.empty(cnt, np.int64)
    q = 0
    for s in range(2):
        for e in range(m):
            la = layer[E[e, s]]
            if la > 0 and la % 2 == 0 and layer[E[e, 1 - s]] == la - 1:
                a[q] = E[e, s]
                b[q] = E[e, 1 - s]
                q += 1
    return a, b


@numba.njit(**JIT)
def moved_cells(data, is_rem, remap):  # pragma: no cover - compiled
    """Cells a dry-run collapse only moves: data (n, nv) int64 cell nodes,
    is_rem (N,) bool removed points, remap (N,) int64 point -> its target.

    Returns (k,) int64 ascending ids of the cells with a removed node whose
    nodes stay pairwise distinct under ``remap``: ``np.flatnonzero`` of
    ``touched`` then of ``full`` in ``selection.prune_candidates``' numpy form
    (``is_rem[data].any(1)``, then the sorted remapped rows without repeats).
    """
    n, nv = data.shape
    out = np.empty(n, np.int64)
    k = 0
    for c in range(n):
        touched = False
        for i in range(nv):
            if is_rem[data[c, i]]:
                touched = True
                break
        if not touched:
            continue
        ok = True
        for i in range(nv):
            ri = remap[data[c, i]]
            for j in range(i + 1, nv):
                if remap[data[c, j]] == ri:
                    ok = False
                    break
            if not ok:
                break
        if ok:
            out[k] = c
            k += 1
    return out[:k].copy()
