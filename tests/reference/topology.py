"""The key-column build of :func:`metriccoarsen.model.topology.edge_index`
(its compiled bucket pass ``_topology_jit.edge_table`` is pinned against it):
sorted node pairs written as two key columns, grouped by the counting sort
``_topology_jit.lex_group``."""

from __future__ import annotations

import numba
import numpy as np

from metriccoarsen.model import _topology_jit
from metriccoarsen.model import cells as C
from metriccoarsen.model.topology import EdgeIndex


@numba.njit(cache=False)
def edge_keys(data, E, c0, k1, off):  # pragma: no cover - compiled
    """Sorted node pairs of the local edges of a block straight into key
    arrays: data (n, nv) int cell nodes, E (ne, 2) int64 local edges, c0, k1
    (m,) int32/int64 outputs, row ``off + c * ne + e`` = (min, max) of cell
    c's edge e."""
    n = data.shape[0]
    ne = E.shape[0]
    for c in range(n):
        for e in range(ne):
            p = data[c, E[e, 0]]
            q = data[c, E[e, 1]]
            r = off + c * ne + e
            if p <= q:
                c0[r] = p
                k1[r] = q
            else:
                c0[r] = q
                k1[r] = p


def edge_index_keys(mesh) -> EdgeIndex:
    """``topology.edge_index(mesh)`` (not cached) from key columns grouped by
    ``lex_group``."""
    hi = int(mesh.n_points)
    sizes = [(len(b), len(C.EDGES[b.type])) for b in mesh.cells]
    m = int(sum(n * ne for n, ne in sizes))
    it = np.int32 if max(m, hi) < 2**31 - 1 else np.int64
    c0 = np.empty(m, it)
    k1 = np.empty(m, it)
    o = 0
    for b, (n, ne) in zip(mesh.cells, sizes):
        edge_keys(np.ascontiguousarray(b.data), np.ascontiguousarray(C.EDGES[b.type], dtype=np.int64), c0, k1, o)
        o += n * ne
    order, inv, starts = _topology_jit.lex_group(c0, k1, np.zeros(0, it), max(hi, 1))
    first = order[starts[:-1]]
    uniq = np.empty((len(first), 2), np.int64)
    uniq[:, 0] = c0[first]
    uniq[:, 1] = k1[first]
    ce, o = [], 0
    for n, ne in sizes:
        ce.append(inv[o : o + n * ne].reshape(n, ne))
        o += n * ne
    return EdgeIndex(uniq, tuple(ce))
