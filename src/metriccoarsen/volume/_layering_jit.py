"""Compiled kernels of :mod:`metriccoarsen.volume.layering` (numba): the directed
CSR of the point adjacency that the layer sweeps walk (lower neighbours, then
upper ones, with the edge id of every entry).

The kernel builds, in two linear passes over the sorted edges, the same CSR
as the scipy form (sorted columns), without its sort.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import JIT


@numba.njit(**JIT)
def directed_csr(E, n, indptr, indices, data):  # pragma: no cover - compiled
    """CSR of the directed edges of a sorted edge list, in place.

    E (m, 2) int64 unique rows sorted lexicographically with E[:, 0] <
    E[:, 1]; n points; indptr (n + 1,), indices (2 m,) int32/int64, data
    (2 m,) int64 outputs. Row i lists its lower neighbours (edges (j, i),
    data = m + e + 1) then its upper ones (edges (i, j), data = e + 1), both
    ascending: the sorted CSR of ``U + U'`` with U (i, j) = e + 1 and the
    lower triangle ``m + e + 1``.
    """
    m = E.shape[0]
    for i in range(n + 1):
        indptr[i] = 0
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    for e in range(m):  # (j, i) for a fixed i in increasing j: E is sorted
        i = E[e, 1]
        q = pos[i]
        indices[q] = E[e, 0]
        data[q] = m + e + 1
        pos[i] = q + 1
    for e in range(m):
        i = E[e, 0]
        q = pos[i]
        indices[q] = E[e, 1]
        data[q] = e + 1
        pos[i] = q + 1
