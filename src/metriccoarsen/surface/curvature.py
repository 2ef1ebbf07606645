"""Curvature tensors and the surface metric (paper: metric field, adapted to surfaces).

Per vertex we build, all vectorised with ``np.add.at``/``bincount``:

* the vertex normal ``n`` (area-weighted face normals) and a tangent frame
  ``(t1, t2)``;
* the second fundamental form ``II`` (2x2, in the tangent frame) fitted by least
  squares to the normal curvatures of the incident edges
  (``kappa_ij = 2 n_i . (p_j - p_i) / |p_j - p_i|^2``, the osculating-circle
  estimate), giving principal curvatures ``k1, k2`` and directions;
* the *curvature metric*: along each principal direction the size is at most
  ``h_i = sqrt(8 tol / |k_i|)`` (the sagitta of a chord of length ``h`` on a circle
  of radius ``1/|k|`` is ``h^2 |k| / 8``), i.e. ``M_curv = sum_i (|k_i| / 8 tol) d_i d_i^T``;
* the *tangent-plane mesh metric*: the inverse of the length distribution tensor
  (mean of ``e e^T`` over the edges of each face, averaged at vertices), which
  describes the current edge lengths;
* the target metric = intersection (simultaneous reduction) of the mesh metric
  scaled by the coarsening factor with the curvature metric.

Shapes: points (N, 3) float64, faces (F, 3) int64; tensors (N, 3, 3) float64.
"""

from __future__ import annotations

import numpy as np

from ..geometry import cross3  # component-wise, ~4x faster than np.cross here

from ._topo import face_normals, unit


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (N, 3)."""
    fn, _ = face_normals(points, faces)
    vn = np.zeros_like(points)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    return unit(vn)


def tangent_frame(n: np.ndarray):
    """Two unit tangents (N, 3) orthogonal to the unit normals ``n``."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = unit(cross3(n, helper))
    t2 = cross3(n, t1)
    return t1, t2


def curvature_tensors(points: np.ndarray, faces: np.ndarray, ea: np.ndarray, eb: np.ndarray):
    """Principal curvatures and directions per vertex.

    Parameters
    ----------
    points : (N, 3) float64; faces : (F, 3) int64; ea, eb : (E,) int64 unique edges.

    Returns
    -------
    k : (N, 2) float64 principal curvatures (signed, |k[:,0]| >= |k[:,1]|)
    d : (N, 2, 3) float64 unit principal directions
    normal : (N, 3) float64
    """
    N = len(points)
    nrm = vertex_normals(points, faces)
    t1, t2 = tangent_frame(nrm)
    i = np.concatenate([ea, eb])
    j = np.concatenate([eb, ea])
    d = points[j] - points[i]
    l2 = np.einsum("ij,ij->i", d, d)
    l2 = np.where(l2 > 0, l2, 1.0)
    kap = 2.0 * np.einsum("ij,ij->i", nrm[i], d) / l2
    x = np.einsum("ij,ij->i", d, t1[i])
    y = np.einsum("ij,ij->i", d, t2[i])
    r2 = x * x + y * y
    r2 = np.where(r2 > 0, r2, 1.0)
    a = np.stack([x * x / r2, 2 * x * y / r2, y * y / r2], axis=1)  # (2E, 3)
    AtA = np.zeros((N, 3, 3))
    Atb = np.zeros((N, 3))
    np.add.at(AtA, i, a[:, :, None] * a[:, None, :])
    np.add.at(Atb, i, a * kap[:, None])
    # regularise toward the isotropic fit (vertices with < 3 edge directions)
    tr = np.trace(AtA, axis1=1, axis2=2)
    AtA += (1e-6 * tr + 1e-12)[:, None, None] * np.eye(3)
    sol = np.linalg.solve(AtA, Atb[:, :, None])[:, :, 0]
    sol[~np.isfinite(sol).all(axis=1)] = 0.0
    A, B, C = sol[:, 0], sol[:, 1], sol[:, 2]
    # closed-form eigen of [[A, B], [B, C]]
    m = 0.5 * (A + C)
    q = np.sqrt(0.25 * (A - C) ** 2 + B * B)
    l1, l2_ = m + q, m - q
    big = np.abs(l1) >= np.abs(l2_)
    kmax = np.where(big, l1, l2_)
    kmin = np.where(big, l2_, l1)
    # eigenvector of kmax: (B, kmax - A) or (kmax - C, B)
    v1 = np.stack([B, kmax - A], axis=1)
    v1b = np.stack([kmax - C, B], axis=1)
    use_b = np.linalg.norm(v1, axis=1) < np.linalg.norm(v1b, axis=1)
    v1 = np.where(use_b[:, None], v1b, v1)
    nv = np.linalg.norm(v1, axis=1)
    v1 = np.where(nv[:, None] > 1e-300, v1 / np.where(nv > 0, nv, 1)[:, None], np.array([[1.0, 0.0]]))
    D1 = v1[:, :1] * t1 + v1[:, 1:] * t2
    D2 = cross3(nrm, D1)
    return np.stack([kmax, kmin], axis=1), np.stack([D1, D2], axis=1), nrm


def curvature_metric(k: np.ndarray, d: np.ndarray, tol: float, *, h_max: float) -> np.ndarray:
    """(N, 3, 3) metric whose size along principal direction i is
    ``min(h_max, sqrt(8 tol / |k_i|))``; the normal direction gets size ``h_max``."""
    lam = np.maximum(np.abs(k) / (8.0 * tol), 1.0 / h_max**2)  # (N, 2) = 1 / h^2
    M = np.einsum("ni,nia,nib->nab", lam, d, d)
    nrm = cross3(d[:, 0], d[:, 1])
    return M + (1.0 / h_max**2) * nrm[:, :, None] * nrm[:, None, :]


def mesh_metric(points: np.ndarray, faces: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Tangent-plane metric of the current mesh (N, 3, 3): inverse of the vertex
    average of the faces' length distribution tensors ``(1/3) sum_e e e^T``
    (plus the normal direction at the mean edge length)."""
    N = len(points)
    p = points[faces]
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
    L = np.einsum("fei,fej->fij", e, e) / 3.0
    acc = np.zeros((N, 3, 3))
    cnt = np.bincount(faces.ravel(), minlength=N).astype(float)
    for c in range(3):
        np.add.at(acc, faces[:, c], L)
    acc /= np.maximum(cnt, 1)[:, None, None]
    h2 = np.trace(acc, axis1=1, axis2=2) / 2.0
    acc += np.maximum(h2, 1e-300)[:, None, None] * normal[:, :, None] * normal[:, None, :]
    acc += 1e-12 * np.maximum(h2, 1e-300)[:, None, None] * np.eye(3)
    acc[cnt == 0] = np.eye(3)  # points used by no face
    return np.linalg.inv(acc)


def intersect_metrics(M1: np.ndarray, M2: np.ndarray) -> np.ndarray:
    """Metric intersection by simultaneous reduction (N, 3, 3): in the basis that
    diagonalises both, keep the larger eigenvalue (the smaller size)."""
    w, V = np.linalg.eigh(M1)
    w = np.maximum(w, 1e-300)
    S = V * (1.0 / np.sqrt(w))[:, None, :]  # M1^{-1/2} = S S^T
    K = np.einsum("nji,njk,nkl->nil", S, M2, S)
    mu, U = np.linalg.eigh(K)
    mu = np.maximum(mu, 1.0)
    Sinv = V * np.sqrt(w)[:, None, :]  # M1^{1/2}
    B = np.einsum("nij,njk->nik", Sinv, U)
    return np.einsum("nij,nj,nkj->nik", B, mu, B)


def metric_length2(M: np.ndarray, a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Squared metric length of edges (a, b) with the endpoint-averaged metric (E,)."""
    d = points[b] - points[a]
    Ma = np.einsum("ei,eij,ej->e", d, M[a], d)
    Mb = np.einsum("ei,eij,ej->e", d, M[b], d)
    return 0.5 * (Ma + Mb)
