"""Numpy forms of compiled passes of :mod:`metriccoarsen.volume.metric`
(``_metric_jit.surface_size_tensors`` and the 2D ``metric._point_metric_parts``
are pinned against them)."""

from __future__ import annotations

import numpy as np

from metriccoarsen.volume import _metric_jit
from metriccoarsen.volume import metric


def surface_size_tensor(b, pts, x) -> np.ndarray:
    """Size tensor of surface cells: tangent-plane tensor plus the normal
    direction at the cell's largest tangent size (eigenvalue 1 / h_max^2).

    b a surface cell block, pts (N, 3), x (n, ne, 3) its edge vectors
    (``_metric_jit.edge_vectors``) -> (n, 3, 3).
    """
    p = pts[b.data]
    if b.type == "triangle":
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    else:  # quad: cross of the diagonals (non-planar quads included)
        n = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])
    nn = np.linalg.norm(n, axis=1, keepdims=True)
    n = n / np.where(nn > 0, nn, 1.0)
    t1 = x[:, 0] - np.sum(x[:, 0] * n, axis=1, keepdims=True) * n
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
    t2 = np.cross(n, t1)
    tb = np.stack([t1, t2], axis=2)  # (n, 3, 2) tangent basis as columns
    x2 = np.einsum("nei,nik->nek", x, tb)  # edges in tangent coordinates
    g2 = np.einsum("nei,nej->nij", x2, x2) / (x.shape[1] / 2.0)
    w2, _ = metric.sym_eigh(g2)
    return np.einsum("nik,nkl,njl->nij", tb, g2, tb) + w2[:, 1, None, None] * n[:, :, None] * n[:, None, :]


def point_metric_parts_2d(mesh, *, correct: bool = True):
    """The 2D ``metric._point_metric_parts`` by scipy products and
    ``metric.sym_eigh``: (M (N, 2, 2), cell metric (n_cells, 2, 2), h (N, 2),
    U (N, 2, 2))."""
    size_t = metric._cell_size_tensors(mesh)
    n, d = size_t.shape[0], size_t.shape[1]
    w, y, x = _metric_jit.eig2_parts(np.ascontiguousarray(size_t))
    th = 0.5 * np.arctan2(y, x)
    s, half, cellM = _metric_jit.cell_parts2(w, np.cos(th), np.sin(th), metric._TINY)
    A = metric._mean_matrix(mesh)
    Hm = (A @ half.reshape(n, d * d)).reshape(-1, d, d)
    a, U = metric.sym_eigh(Hm)  # ascending sizes of the averaged tensor
    orphan = ~(np.asarray(A.sum(axis=1)).ravel() > 0)
    h = A @ s if correct else a
    h = np.where(orphan[:, None], 1.0, np.maximum(h, np.sqrt(metric._TINY)))
    if orphan.any():
        U[orphan] = np.eye(d)
    M = metric.compose(h ** -2.0, U)
    return M, cellM, h, U
