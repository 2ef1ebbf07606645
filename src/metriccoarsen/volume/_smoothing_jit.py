"""Compiled kernels of :mod:`metriccoarsen.volume.smoothing` (numba): the
symmetric CSR of the smoothing stencil (edge weights at (a, b) and (b, a)).

The kernel builds, in two linear passes over the sorted edges, the canonical
CSR scipy builds from the COO triplets (sorted columns, no duplicates),
without its sort.
"""

from __future__ import annotations

import numba
import numpy as np

from ..model._shared_jit import JIT


@numba.njit(**JIT)
def symmetric_csr(E, w, n):  # pragma: no cover - compiled
    """Canonical CSR of the symmetric matrix with entries w[e] at (a, b) and
    (b, a) for every edge e = (a, b) of E (m, 2) int64, unique rows sorted
    lexicographically with a < b: indptr (n + 1,) int64, indices (2 m,)
    int64, data (2 m,) float64; row i lists its lower neighbours then its
    upper ones, both ascending (sorted columns, no duplicates: the matrix
    scipy builds from the COO triplets)."""
    m = E.shape[0]
    indptr = np.zeros(n + 1, np.int64)
    for e in range(m):
        indptr[E[e, 0] + 1] += 1
        indptr[E[e, 1] + 1] += 1
    for i in range(n):
        indptr[i + 1] += indptr[i]
    pos = indptr[:-1].copy()
    indices = np.empty(2 * m, np.int64)
    data = np.empty(2 * m)
    for e in range(m):  # (j, i) for a fixed i in increasing j: E is sorted
        i = E[e, 1]
        q = pos[i]
        indices[q] = E[e, 0]
        data[q] = w[e]
        pos[i] = q + 1
    for e in range(m):
        i = E[e, 0]
        q = pos[i]
        indices[q] = E[e, 1]
        data[q] = w[e]
        pos[i] = q + 1
    return indptr, indices, data
