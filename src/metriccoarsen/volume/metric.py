"""Metric fields of a mesh: cell metric, point metric, eigenvalue correction,
H-shock (gradation) correction and metric coarsening.

The paper's "Metric Fields" section (PDF text garbled; corrected forms here).
A metric ``M`` is a symmetric positive definite (d, d) tensor; its eigenvectors
are the principal directions and its eigenvalues ``lambda_k`` give the sizes
``h_k = lambda_k ** -1/2`` (length units) in those directions.

``d`` is 2 for planar 2D meshes (points (N, 2), or (N, 3) with constant z: the
z column is ignored) and 3 for volume meshes and for surface meshes (2D cells
embedded in 3D).

1. Cell metric (length distribution tensor)::

       M_T = C_T * (sum_{edges e of T} x_e x_e^T)^-1,   C_T = n_edges(T) / d

   (3/2 triangle, 2 quad, 2 tet, 4 hex, 3 wedge, 8/3 pyramid) so that a regular
   cell of edge h gets exactly I / h^2. Surface cells: the tensor is built in
   the cell's tangent plane (2D coordinates in an orthonormal tangent basis) and
   the normal direction gets the cell's *largest* tangent size, eigenvalue
   1 / h_max^2, so the 3x3 tensor is SPD and a surface cell looks isotropic
   across the surface at its coarse size.
2. Point metric: ``M_i = (mean_T M_T^-1/2)^-2`` over the cells T of point i
   (log-free "size" interpolation), then the eigenvalue correction: keep the
   eigenvectors of M_i, replace its sizes (paired by rank, ascending) by the
   ascending sizes of its cells averaged rank by rank. This keeps the thinnest
   size (the boundary-layer thickness) through the averaging at corners and
   fans where the cells' directions disagree.
3. H-shock correction (gradation), see :func:`hshock`.
4. Metric coarsening with the factor ``C_cf``, see :func:`coarsen_sizes`.

Means over cells use the sparse point/cell incidence
(:func:`metriccoarsen.model.topology.point_cells`); eigen-decompositions are batched
(closed form for 2x2, ``np.linalg.eigh`` for 3x3).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _metric_jit
from ..model import cells as C
from ..model import topology as T
from ..model.errors import ParameterError

#: relative floor of a squared size (guards degenerate, zero-area cells)
_TINY = 1e-300

#: default H-shock bound beta_shock (None = off). 2.0 allows a size ratio of 2
#: per unit metric length between neighbouring points.
DEFAULT_HSHOCK = 2.0


# ---------------------------------------------------------------- eigen tools
def sym_eigh(M: np.ndarray):
    """Eigen-decomposition of a batch of symmetric matrices.

    Parameters
    ----------
    M : (n, d, d) float64, symmetric, d = 2 or 3.

    Returns
    -------
    w : (n, d) float64 eigenvalues, ascending.
    V : (n, d, d) float64, ``V[:, :, k]`` the unit eigenvector of ``w[:, k]``.

    2x2 uses a closed form, 3x3 a compiled cyclic Jacobi method
    (``_metric_jit.eigh3``: eigenvector signs may differ from LAPACK's),
    other sizes ``np.linalg.eigh``.
    """
    M = np.asarray(M, dtype=np.float64)
    if M.shape[-1] == 3 and M.ndim == 3:
        # cyclic Jacobi (numba): one pass over the batch, accurate to the
        # last bits on the small eigenvalues of thin cells
        return _metric_jit.eigh3(np.ascontiguousarray(M))
    if M.shape[-1] != 2:
        return np.linalg.eigh(M)
    # w = m -+ hypot((a - c) / 2, b), m = (a + c) / 2, b = (M01 + M10) / 2 (one
    # pass, numba); the angle with numpy's own trigonometry (bit-identical)
    w, y, x = _metric_jit.eig2_parts(np.ascontiguousarray(M))
    th = 0.5 * np.arctan2(y, x)  # direction of the largest eigenvalue
    cs, sn = np.cos(th), np.sin(th)
    V = np.stack([-sn, cs, cs, sn], axis=1).reshape(M.shape)  # V00, V01, V10, V11
    return w, V


def compose(w: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``V diag(w) V^T`` for a batch.

    Parameters
    ----------
    w : (n, d) float64 eigenvalues.
    V : (n, d, d) float64, ``V[:, :, k]`` the eigenvector of ``w[:, k]``.

    Returns
    -------
    (n, d, d) float64.
    """
    # one pass per matrix (numba); the same products and sums, in the same
    # order, as the numpy form ``Vw = V * w[:, None, :]``,
    # ``out[:, i, j] = sum_k Vw[:, i, k] * V[:, j, k]``
    w = np.ascontiguousarray(w, dtype=np.float64)
    V = np.ascontiguousarray(V, dtype=np.float64)
    return _metric_jit.compose(w, V)


def sizes_directions(metric: np.ndarray):
    """Sizes and directions of a batch of metrics.

    Parameters
    ----------
    metric : (n, d, d) SPD.

    Returns
    -------
    h : (n, d) float64 sizes ascending (h_1 <= ... <= h_d).
    V : (n, d, d) float64 unit directions as columns, ``V[:, :, k]`` for ``h[:, k]``.
    """
    w, V = sym_eigh(metric)
    w = np.maximum(w, _TINY)
    # ascending eigenvalues = descending sizes: reverse
    return w[:, ::-1] ** -0.5, V[:, :, ::-1]


def from_sizes(h: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Metric with the sizes ``h`` along the columns of ``V``.

    Parameters
    ----------
    h : (n, d) float64 sizes.
    V : (n, d, d) float64 unit directions as columns, ``V[:, :, k]`` for ``h[:, k]``.

    Returns
    -------
    (n, d, d) float64 SPD, ``V diag(h^-2) V^T``.
    """
    return compose(np.asarray(h, float) ** -2.0, V)


# ---------------------------------------------------------------- geometry
def metric_dim(mesh) -> int:
    """Dimension d of the metric of ``mesh`` (HybridMesh): 2 for planar 2D
    meshes, 3 for volume and surface meshes."""
    return 2 if (mesh.dim == 2 and not mesh.is_surface) else 3


def _coords(mesh) -> np.ndarray:
    d = metric_dim(mesh)
    return np.ascontiguousarray(mesh.points[:, :d])


def _cell_size_tensors(mesh) -> np.ndarray:
    """G_T = M_T^-1 = (sum x_e x_e^T) / C_T per cell: (n_cells, d, d) float64.

    Surface cells (triangles / quads of a 3D surface) get the tangent tensor
    plus the normal direction (``_metric_jit.surface_size_tensors``).
    """
    d = metric_dim(mesh)
    pts = _coords(mesh)
    # volume cells (3D), planar cells (2D) and surface cells (2D cells in 3D):
    # one compiled pass per block straight into the result (no (n, ne, d)
    # edge vectors, no concatenation)
    kerns = {(3, 3): _metric_jit.size_tensors3, (2, 2): _metric_jit.size_tensors2, (3, 2): _metric_jit.surface_size_tensors}
    out = np.empty((sum(len(b) for b in mesh.cells), d, d))
    o = 0
    for b in mesh.cells:
        e = np.ascontiguousarray(C.EDGES[b.type], dtype=np.int64)
        kern = kerns.get((d, b.dim))
        if kern is not None:
            kern(pts, np.ascontiguousarray(b.data), e, float(len(e) / b.dim), out[o : o + len(b)])
        elif len(b):  # other cells (e.g. lines): plain edge sum
            x = _metric_jit.edge_vectors(pts, np.ascontiguousarray(b.data, dtype=np.int64), e)  # (n, ne, d)
            out[o : o + len(b)] = _outer_sum(x) / (len(e) / b.dim)  # C_T = n_edges / dim
        o += len(b)
    return out


def _outer_sum(x: np.ndarray) -> np.ndarray:
    """sum_e x_e x_e^T for x (n, ne, d) -> (n, d, d)."""
    n, ne, d = x.shape
    S = np.empty((n, d, d))
    for i in range(d):
        for j in range(i, d):
            m = np.einsum("ne,ne->n", x[:, :, i], x[:, :, j])
            S[:, i, j] = m
            S[:, j, i] = m
    return S


def cell_metric(mesh) -> np.ndarray:
    """Cell metric ``M_T`` of every volume cell (global cell order).

    Parameters
    ----------
    mesh : HybridMesh

    Returns
    -------
    (n_cells, d, d) float64 SPD; a regular cell of edge h gives ``I / h^2``.
    """
    size_t = _cell_size_tensors(mesh)
    w, V = sym_eigh(size_t)
    return compose(1.0 / np.maximum(w, _TINY), V)


def _mean_matrix(mesh) -> sp.csr_matrix:
    """(N, n_cells) CSR row-normalised incidence: (A @ X)[i] = mean of X over the cells of i."""
    key = "metric_mean_matrix"
    if key not in mesh.cache:
        P = T.point_cells(mesh)
        if len(P.data) and P.data.min() != 1:  # a repeated node counts twice
            P = P.astype(np.float64)
            deg = np.asarray(P.sum(axis=1)).ravel()
            inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
            A = (sp.diags(inv) @ P).tocsr()
        else:
            deg = np.diff(P.indptr).astype(np.float64)
            inv = np.divide(1.0, deg, out=np.zeros_like(deg), where=deg > 0)
            # the layout of ``(sp.diags(inv) @ P).tocsr()`` (rows listed
            # backwards) without the sparse product: the same sums, bit for bit
            ind, dat = _metric_jit.reversed_rows(P.indptr, P.indices, inv)
            A = sp.csr_matrix((dat, ind, P.indptr.copy()), shape=P.shape)
            A.has_sorted_indices = False
        mesh.cache[key] = A
    return mesh.cache[key]


def point_metric(mesh, *, correct: bool = True, return_cell_metric: bool = False):
    """Point metric ``M_i = (mean_T M_T^-1/2)^-2`` with the eigenvalue correction.

    Parameters
    ----------
    mesh : HybridMesh
    correct : apply the eigenvalue correction (sizes replaced by the rank-wise
        means of the cells' sorted sizes, eigenvectors kept).
    return_cell_metric : also return the (n_cells, d, d) cell metric.

    Returns
    -------
    metric : (N, d, d) float64 SPD (points in no cell get the identity).
    """
    out = _point_metric_parts(mesh, correct=correct, parts=False, cells=return_cell_metric)
    if return_cell_metric:
        return out[0], out[1]
    return out[0]


def _point_metric_parts(mesh, *, correct: bool = True, parts: bool = True, cells: bool = True):
    """:func:`point_metric` with its decomposition.

    ``parts=False`` (2D only) skips h and U (None), ``cells=False`` the cell
    metric (None): the other outputs are unchanged.

    Returns
    -------
    metric : (N, d, d) float64 point metric.
    cell_metric : (n_cells, d, d) float64.
    h : (N, d) float64 ascending sizes, ``metric = U diag(h^-2) U^T``.
    U : (N, d, d) float64 unit directions (columns) of ``h``.
    """
    size_t = _cell_size_tensors(mesh)
    n, d = size_t.shape[0], size_t.shape[1]
    if d == 3:
        # one compiled pass per cell (Jacobi eigen, sqrt sizes, M_T^-1/2,
        # M_T) and one per point (weighted means, Jacobi eigen, compose)
        s, half, cellM = _metric_jit.cell_eigen3(np.ascontiguousarray(size_t), _TINY, bool(cells))
        A = _mean_matrix(mesh)
        M, h, U = _metric_jit.point_eigen3(A.indptr, A.indices, A.data, s, half, bool(correct), np.sqrt(_TINY))
        return M, (cellM if cells else None), h, U
    # sym_eigh's closed form (numpy's trigonometry for the angle), then the
    # clamped sizes s (ascending), M_T^-1/2 = G_T^1/2 and M_T in one compiled
    # pass, without the (n, 2, 2) eigenvector array
    w, y, x = _metric_jit.eig2_parts(np.ascontiguousarray(size_t))
    th = 0.5 * np.arctan2(y, x)
    s, half, cellM = _metric_jit.cell_parts2(w, np.cos(th), np.sin(th), _TINY, bool(cells))
    A = _mean_matrix(mesh)
    # per point, one compiled pass: Hm = A @ half (the averaged M_T^-1/2)
    # with its closed-form eigen-parts, hbar = A @ s (the rank-wise mean of
    # the cells' ascending sizes) and the orphans (points in no cell); the
    # same sums in the same order as scipy's products (pinned by
    # tests/volume/test_analysis_jit.py against reference.metric.point_metric_parts_2d)
    h, y, x, orphan = _metric_jit.point_means2(A.indptr, A.indices, A.data, s, half, bool(correct))
    th = 0.5 * np.arctan2(y, x)  # direction of the largest eigenvalue of Hm
    cs, sn = np.cos(th), np.sin(th)
    h = np.maximum(h, np.sqrt(_TINY))
    h[orphan] = 1.0
    M = _metric_jit.point_compose2(h ** -2.0, cs, sn, orphan)
    U = None
    if parts:
        U = np.stack([-sn, cs, cs, sn], axis=1).reshape(-1, d, d)
        if orphan.any():
            U[orphan] = np.eye(d)
    return M, (cellM if cells else None), (h if parts else None), U


# ---------------------------------------------------------------- H-shock
def hshock(mesh, metric: np.ndarray, *, beta: float | None = DEFAULT_HSHOCK, max_sweeps: int = 100):
    """H-shock (gradation) correction of a point metric.

    Along each edge PQ with unit direction v, ``h(P) = (v^T M_P v)^-1/2`` is the
    size of P along the edge and ``l = (|PQ|/h(P) + |PQ|/h(Q)) / 2`` the edge's
    metric length; the shock is ``c = max(h(P)/h(Q), h(Q)/h(P)) ** (1/l)``.
    Where ``c > beta`` the point with the larger size is refined: its *whole*
    tensor is scaled by ``eta^-2``, ``eta = (beta / c) ** l``, i.e. all its sizes
    shrink by eta. Scaling the whole tensor keeps it SPD and keeps its
    eigenvectors and its stretching ratio h_max/h_min, so boundary-layer and
    wake anisotropy survive the correction. Each sweep treats every edge at
    once and applies per point the strongest correction (``np.minimum.at``);
    sweeps repeat until no edge exceeds beta (relative tolerance 1e-9) or
    ``max_sweeps``.

    Parameters
    ----------
    mesh : HybridMesh (its unique edges are used)
    metric : (N, d, d) SPD point metric (not modified)
    beta : bound beta_shock > 1, or None for no correction.

    Returns
    -------
    metric : (N, d, d) corrected copy.
    changed : (N,) bool, points whose metric changed.
    """
    M = np.array(metric, dtype=np.float64, copy=True)
    scale, changed = _hshock_scale(mesh, M, beta=beta, max_sweeps=max_sweeps)
    if scale is not None:
        M *= scale[:, None, None]
    return M, changed


def _hshock_scale(mesh, M: np.ndarray, *, beta: float | None, max_sweeps: int):
    """The per-point factors of :func:`hshock`: corrected metric =
    ``scale[:, None, None] * M``.

    Returns
    -------
    scale : (N,) float64 >= 1, or None when ``beta`` is None.
    changed : (N,) bool.
    """
    changed = np.zeros(len(M), bool)
    if beta is None:
        return None, changed
    beta = float(beta)
    if not beta > 1.0:
        raise ParameterError(f"hshock: beta_shock must be > 1 (or None for off), got {beta}")
    E = T.edges(mesh)
    pts = _coords(mesh)
    logb = np.log(beta)
    scale = np.ones(len(M))
    # lengths and v^T M v (v the unit edge direction) from the d(d+1)/2
    # components in one pass over the edges (numba); v^T M v changes only by
    # the per-point scale: computed once, updated by scale
    L, qP0, qQ0 = _metric_jit.edge_length_forms(pts, np.ascontiguousarray(M), np.ascontiguousarray(E, dtype=np.int64))
    ok = L > 0
    if not ok.all():  # zero-length edges have no direction: left out
        E, L, qP0, qQ0 = E[ok], L[ok], qP0[ok], qQ0[ok]
    P = np.ascontiguousarray(E[:, 0], dtype=np.int64)
    Q = np.ascontiguousarray(E[:, 1], dtype=np.int64)
    thr = logb * (1 + 1e-9)
    # an edge whose end points kept their scale in a sweep keeps its verdict
    # (not shocked: a shocked edge changes its larger end), so after the
    # first sweep only the edges at the points just refined are evaluated
    sub = None
    le = np.zeros(len(M))
    for _ in range(int(max_sweeps)):
        if sub is None:
            qP, qQ, Ls, Ps, Qs = qP0, qQ0, L, P, Q  # scale == 1 everywhere
        else:
            Ps, Qs, Ls = P[sub], Q[sub], L[sub]
            qP = qP0[sub] * scale[Ps]
            qQ = qQ0[sub] * scale[Qs]
        # sizes h = q^-1/2; log ratio lr = log(h_Q / h_P) and metric length l;
        # shocked where |lr| / l > log beta: log eta = l log beta - |lr| (< 0)
        # at the point with the larger size, the strongest per point (numba)
        le[:] = 0.0
        if not _metric_jit.hshock_edges(np.log(qP), np.log(qQ), qP, qQ, Ls, Ps, Qs, logb, thr, le):
            break
        hit = le < 0
        scale[hit] *= np.exp(-2.0 * le[hit])
        changed |= hit
        sub = np.flatnonzero(hit[P] | hit[Q])
    return scale, changed


# ---------------------------------------------------------------- coarsening
def coarsen_sizes(h: np.ndarray, cf: float) -> np.ndarray:
    """Metric coarsening of ascending sizes (paper: "metric field coarsening").

    ``h_0 = cf * h_1``; for k = 1..d: ``h_k <- max(h_k, min(cf * h_k, h_{k-1}))``
    with the updated ``h_{k-1}``. An isotropic point grows by cf in every
    direction; a stretched point only in its small directions (semi-coarsening).
    Exact condition (d = 2): h_2 is unchanged iff ``h_2 >= cf * h_1``; in
    general h_k is unchanged iff ``h_k >= h'_{k-1}`` (the updated previous size).
    The result is ascending and never smaller than the input.

    Parameters
    ----------
    h : (n, d) float64, ascending sizes.
    cf : coarsening factor > 0 (1 = unchanged).

    Returns
    -------
    (n, d) float64 coarsened sizes, ascending.
    """
    h = np.asarray(h, dtype=np.float64)
    out = np.empty_like(h)
    prev = cf * h[:, 0]
    for k in range(h.shape[1]):
        hk = np.maximum(h[:, k], np.minimum(cf * h[:, k], prev))
        out[:, k] = hk
        prev = hk
    return out


def coarsen_metric(metric: np.ndarray, *, cf: float = 2.0) -> np.ndarray:
    """Coarsened metric: :func:`coarsen_sizes` on the sizes, same eigenvectors
    (the paper's metric coarsening step).

    Parameters
    ----------
    metric : (n, d, d) float64 SPD.
    cf : coarsening factor C_cf > 0.

    Returns
    -------
    (n, d, d) float64 SPD.
    """
    cf = _check_cf(cf)
    h, V = sizes_directions(metric)
    return from_sizes(coarsen_sizes(h, cf), V)


def _check_cf(cf) -> float:
    try:
        cf = float(cf)
    except (TypeError, ValueError):
        raise ParameterError(f"cf must be a number > 0, got {cf!r}") from None
    if not np.isfinite(cf) or cf <= 0:
        raise ParameterError(f"cf (metric coarsening factor C_cf) must be > 0, got {cf}")
    return cf
