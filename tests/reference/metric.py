"""Numpy forms of compiled passes of :mod:`metriccoarsen.volume.metric`
(``_metric_jit.surface_size_tensors`` and the 2D ``metric._point_metric_parts``
are pinned against them), and the edge quadratic forms of the H-shock
reference sweep."""

from __future__ import annotations

import numba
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


@numba.njit(cache=False)
def edge_quadratic_forms(M, P, Q, v):  # pragma: no cover - compiled
    """``v^T M_P v`` and ``v^T M_Q v`` per edge from the d(d+1)/2 components:
    M (N, d, d), P, Q (E,) int64, v (E, d) unit directions -> qP, qQ (E,).

    Same order as ``metric.hshock``'s component loop: for i <= j,
    ``w = v_i v_j (1 if i == j else 2)``, ``q += M_ij w``.
    """
    ne = P.shape[0]
    d = v.shape[1]
    qP = np.empty(ne)
    qQ = np.empty(ne)
    for e in range(ne):
        p = P[e]
        q = Q[e]
        ap = 0.0
        aq = 0.0
        for i in range(d):
            for j in range(i, d):
                f = 1.0 if i == j else 2.0
                w = v[e, i] * v[e, j] * f
                ap += M[p, i, j] * w
                aq += M[q, i, j] * w
        qP[e] = ap
        qQ[e] = aq
    return qP, qQ
