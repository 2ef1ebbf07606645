"""Numpy forms of the sheet-sweep edge masks of :mod:`metriccoarsen.volume.hierarchy`
(``_hierarchy_jit.thin_edge_mask`` and ``_hierarchy_jit.aligned_edge_mask``
are pinned against them)."""

from __future__ import annotations

import numpy as np

from metriccoarsen.volume import selection
from metriccoarsen.volume.hierarchy import SHEET_MAX_LENGTH


def thin_edge_mask(cur, e, hd, dn):
    """e (E, 2) edges of ``cur``, hd (N, d) thin directions and dn (N,) bool
    done points of the current points -> (E,) bool: False where an end is
    done and the edge runs along its thin direction (|cos| >= 0.7)."""
    d = hd.shape[1]
    v = (cur.points[e[:, 1]] - cur.points[e[:, 0]])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    mask = np.ones(len(e), bool)
    for j in (0, 1):
        mask &= ~(dn[e[:, j]] & (np.abs((v * hd[e[:, j]]).sum(1)) >= 0.7))
    return mask


def aligned_edge_mask(cur, e, hd, an, Mc):
    """hd (N, d), an (N,) bool, Mc (N, d, d) of the current points -> (E,)
    bool: short in ``Mc`` and along both ends' thin directions (|cos| >= 0.8),
    both ends in ``an``."""
    d = hd.shape[1]
    v = (cur.points[e[:, 1]] - cur.points[e[:, 0]])[:, :d]
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    L = selection.metric_edge_length(cur.points, Mc, e)
    mask = L < SHEET_MAX_LENGTH
    for j in (0, 1):
        mask &= an[e[:, j]] & (np.abs((v * hd[e[:, j]]).sum(1)) >= 0.8)
    return mask
