"""Compiled kernels of :mod:`metriccoarsen.model.mesh` (numba): the rows of a
cell block with a repeated node, in one pass over the rows.

Imported lazily by ``mesh`` for blocks of at least ``mesh._KERNEL_MIN_ROWS``
rows, so small meshes stay in numpy and never import numba.
"""

from __future__ import annotations

import numba
import numpy as np

from ._shared_jit import JIT


@numba.njit(**JIT)
def repeated_node_rows(data):  # pragma: no cover - compiled
    """(m,) bool: rows of ``data`` (m, k) int64 with a repeated node, and their count.

    Every pair of entries of a row compared (k <= 8): the same mask as the
    pairwise column comparisons of :func:`metriccoarsen.model.mesh._repeated_node_rows`,
    one pass over the rows instead of k (k - 1) / 2 passes over the columns."""
    m, k = data.shape
    rep = np.zeros(m, np.bool_)
    count = 0
    for r in range(m):
        hit = False
        for i in range(k):
            x = data[r, i]
            for j in range(i + 1, k):
                if data[r, j] == x:
                    hit = True
                    break
            if hit:
                break
        if hit:
            rep[r] = True
            count += 1
    return rep, count
