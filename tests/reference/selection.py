"""Numpy forms of compiled passes of :mod:`metriccoarsen.volume.selection`
(``_selection_jit.chord_pairs`` and ``_selection_jit.moved_cells`` are pinned
against them)."""

from __future__ import annotations

import numpy as np


def chord_pairs(e: np.ndarray, layer: np.ndarray):
    """Directed edges (a -> b) from an even layer to the layer below, forward
    pairs then backward ones: e (E, 2), layer (N,) int64 -> a, b (m,)."""
    la, lb = layer[e[:, 0]], layer[e[:, 1]]
    a = np.r_[e[:, 0], e[:, 1]]
    b = np.r_[e[:, 1], e[:, 0]]
    l_a = np.r_[la, lb]
    l_b = np.r_[lb, la]
    ok = (l_a > 0) & (l_a % 2 == 0) & (l_b == l_a - 1)
    return a[ok], b[ok]


def moved_cells(data, is_rem, remap):
    """Indices of the cells of ``data`` (n, k) with a removed node whose
    nodes stay distinct through ``remap`` (N,) (only moved)."""
    touched = np.flatnonzero(is_rem[data].any(axis=1))
    s = np.sort(remap[data[touched]], axis=1)
    full = (s[:, 1:] != s[:, :-1]).all(axis=1)
    return touched[full]
