"""Compiled sequential kernels of the volume coarsening mechanism (numba,
``cache=True``), used where a numpy formulation needs a full sort.

Each kernel takes plain int64 arrays and returns plain arrays; they run the
same on numpy 1.26 and 2.x. numba is imported on first use (the import costs
about 0.3 s), so small meshes that never reach a kernel do not pay it.
"""

from __future__ import annotations

import numpy as np

_compiled = {}


def _get(name):
    f = _compiled.get(name)
    if f is None:
        from numba import njit

        f = njit(cache=True, nogil=True)(_PY[name])
        _compiled[name] = f
    return f


def _row_ids_py(rows):  # pragma: no cover - compiled
    """Dense ids of equal rows, by an open-addressing hash table.

    rows : (n, k) int64, C-contiguous, k >= 1. Returns ((n,) int64 ids in
    0..nu-1 numbered by first occurrence, nu). Rows are equal when all their
    entries are equal (exact: the hash only chooses the probe start).
    """
    n, k = rows.shape
    cap = 1
    while cap < 2 * n:
        cap *= 2
    mask = cap - 1
    slot = np.full(cap, -1, np.int64)  # id stored in each slot, -1 empty
    rep = np.empty(n, np.int64)  # first row of each id
    out = np.empty(n, np.int64)
    nu = 0
    for i in range(n):
        h = np.uint64(0x9E3779B97F4A7C15)
        for j in range(k):
            h = (h ^ np.uint64(rows[i, j])) * np.uint64(0xBF58476D1CE4E5B9)
            h ^= h >> np.uint64(29)
        p = np.int64(h & np.uint64(mask))
        while True:
            s = slot[p]
            if s < 0:
                slot[p] = nu
                rep[nu] = i
                out[i] = nu
                nu += 1
                break
            r = rep[s]
            same = True
            for j in range(k):
                if rows[r, j] != rows[i, j]:
                    same = False
                    break
            if same:
                out[i] = s
                break
            p = (p + 1) & mask
    return out, nu


_PY = {"row_ids": _row_ids_py}


def row_ids(rows: np.ndarray):
    """Ids of equal rows: ((n,) int64 ids numbered by first occurrence, number of distinct rows).

    rows : (n, k) integer array (converted to C-contiguous int64)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    if rows.ndim != 2:
        raise ValueError(f"rows must be 2-D, got shape {rows.shape}")
    if len(rows) == 0:
        return np.zeros(0, np.int64), 0
    if rows.shape[1] == 0:
        return np.zeros(len(rows), np.int64), 1
    ids, nu = _get("row_ids")(rows)
    return ids, int(nu)
