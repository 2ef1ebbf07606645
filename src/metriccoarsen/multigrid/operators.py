"""Vertex-centred diffusion operators on hybrid meshes: P1/Q1 finite elements.

The operator is ``-div(K grad u) = f`` with conforming first-order elements on
every cell type (triangle, quad, tetra, pyramid, wedge, hexahedron; shape
functions and quadrature in :mod:`.shape`), assembled vectorised (one batched
element computation per cell type, then one ``scipy.sparse`` COO sum).
Dirichlet points (all boundary points, or the points of named boundary zones)
are eliminated symmetrically: the unknowns are the free points, and
``A_ff u_f = b_f - A_fd g_d``, so the reduced matrix is symmetric positive
definite whenever some Dirichlet point exists.

Finite elements were chosen over an edge-based finite-volume Laplacian because
they are symmetric by construction, exact for linear solutions on every cell
type (patch test) and converge at second order in nodal values, which the tests
check; the Galerkin coarse operators ``P^T A P`` of :mod:`.cycle` are then the
natural coarse discretisations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..model import topology
from ..model.errors import ParameterError
from .shape import inv_small, quadrature, shape
from .prolongation import cell_table, mesh_coords


def _gradients(cell_type, X):
    """Physical shape-function gradients and weights at the quadrature points.

    X : (m, k, d) node coordinates. Returns N (q, k), G (m, q, k, d), wdet (m, q)."""
    qp, qw = quadrature(cell_type)
    N, dN = shape(cell_type, qp)  # (q, k), (q, k, d)
    J = np.einsum("mkd,qke->mqde", X, dN)
    m, q, d, _ = J.shape
    Jinv, det = inv_small(J.reshape(m * q, d, d))
    Jinv = Jinv.reshape(m, q, d, d)
    G = np.einsum("qke,mqed->mqkd", dN, Jinv)
    return N, G, np.abs(det).reshape(m, q) * qw[None, :]


def _conductivity_per_cell(conductivity, n_cells, d):
    """(n_cells, d, d) tensor or None for the identity."""
    if conductivity is None:
        return None
    K = np.asarray(conductivity, dtype=np.float64)
    if K.ndim == 0:
        return np.broadcast_to(K * np.eye(d), (n_cells, d, d))
    if K.shape == (d, d):
        return np.broadcast_to(K, (n_cells, d, d))
    if K.shape == (n_cells,):
        return K[:, None, None] * np.eye(d)[None]
    if K.shape == (n_cells, d, d):
        return K
    raise ParameterError(
        f"conductivity must be a scalar, a ({d}, {d}) tensor, ({n_cells},) or ({n_cells}, {d}, {d}) per cell; got shape {K.shape}"
    )


def _blocks_by_type(mesh):
    """Yield (type, conn (n_t, k), global cell ids (n_t,)) per cell type."""
    table = cell_table(mesh)
    for ti, t in enumerate(table.types):
        gids = np.flatnonzero(table.gid_type == ti)
        gids = gids[np.argsort(table.gid_local[gids], kind="stable")]
        yield t, table.conn[t], gids


def stiffness_matrix(mesh, *, conductivity=None) -> sp.csr_matrix:
    """(N, N) CSR float64 stiffness ``A_ij = sum_cells int grad phi_i . K grad phi_j``.

    conductivity : None (identity), scalar, (d, d) tensor, (n_cells,) scalars or
        (n_cells, d, d) tensors in global cell order.
    """
    x = mesh_coords(mesh)
    d = x.shape[1]
    K = _conductivity_per_cell(conductivity, mesh.n_cells, d)
    rows, cols, vals = [], [], []
    for t, conn, gids in _blocks_by_type(mesh):
        _, G, wd = _gradients(t, x[conn])
        if K is None:
            Ke = np.einsum("mq,mqid,mqjd->mij", wd, G, G)
        else:
            KG = np.einsum("mde,mqje->mqjd", K[gids], G)
            Ke = np.einsum("mq,mqid,mqjd->mij", wd, G, KG)
        k = conn.shape[1]
        rows.append(np.repeat(conn, k, axis=1).ravel())
        cols.append(np.tile(conn, (1, k)).ravel())
        vals.append(Ke.ravel())
    n = mesh.n_points
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    A.sum_duplicates()
    # exact symmetry (round-off in the element sums)
    return ((A + A.T) * 0.5).tocsr()


def load_vector(mesh, source=1.0) -> np.ndarray:
    """(N,) float64 ``b_i = int f phi_i``.

    source : scalar, (N,) nodal values (interpolated with the shape functions),
        or a callable ``f(x)`` taking (q, d) physical points and returning (q,).
    """
    x = mesh_coords(mesh)
    n = mesh.n_points
    nodal = None
    if callable(source):
        pass
    else:
        f = np.asarray(source, dtype=np.float64)
        if f.ndim == 0:
            nodal = None
        elif f.shape == (n,):
            nodal = f
        else:
            raise ParameterError(f"source must be a scalar, ({n},) nodal values or a callable; got shape {f.shape}")
    b = np.zeros(n)
    for t, conn, _ in _blocks_by_type(mesh):
        N, _, wd = _gradients(t, x[conn])
        if callable(source):
            xq = np.einsum("qk,mkd->mqd", N, x[conn])
            fq = np.asarray(source(xq.reshape(-1, x.shape[1])), dtype=np.float64).reshape(wd.shape)
        elif nodal is not None:
            fq = nodal[conn] @ N.T  # (m, q)
        else:
            fq = np.full(wd.shape, float(f))
        be = np.einsum("mq,mq,qk->mk", wd, fq, N)
        b += np.bincount(conn.ravel(), weights=be.ravel(), minlength=n)
    return b


def dirichlet_mask(mesh, *, walls="all") -> np.ndarray:
    """(N,) bool: Dirichlet points. Points of no cell are always included
    (they have no equation).

    walls : ``"all"`` (every boundary point of the volume cells), ``None`` or
        ``"none"`` (no Dirichlet point), a sequence of boundary zone names (the
        points of those zones' facets), or an (N,) bool mask.
    """
    n = mesh.n_points
    # points of no cell (orphans) have no equation: always fixed
    orphan = np.ones(n, bool)
    for b in mesh.cells:
        orphan[b.data.ravel()] = False
    if walls is None or (isinstance(walls, str) and walls == "none"):
        return orphan
    if isinstance(walls, str) and walls == "all":
        return topology.boundary_points(mesh) | orphan
    if isinstance(walls, str):
        walls = [walls]
    arr = np.asarray(walls)
    if arr.dtype == bool:
        if arr.shape != (n,):
            raise ParameterError(f"walls mask must have shape ({n},), got {arr.shape}")
        return arr | orphan
    names = [str(w) for w in walls]
    known = {z.name: z for z in mesh.zones if z.kind == "boundary"}
    missing = [w for w in names if w not in known]
    if missing:
        raise ParameterError(f"walls: unknown boundary zone(s) {missing}; the mesh has {sorted(known)}")
    ids = {known[w].id for w in names}
    m = orphan
    for b, z in zip(mesh.facets, mesh.facet_zone):
        sel = np.isin(z, list(ids))
        m[b.data[sel].ravel()] = True
    return m


@dataclass(frozen=True)
class DiffusionProblem:
    """A diffusion problem reduced to its free points.

    A : (n_free, n_free) CSR, symmetric (positive definite when fixed is non-empty).
    b : (n_free,) right-hand side, Dirichlet values moved over.
    free : (n_free,) int64 indices of the free points; fixed : (n_fixed,) of the others.
    g : (n_fixed,) Dirichlet values at ``fixed``.
    n_points : N.

    :meth:`expand` maps a solution of ``A u = b`` back to the (N,) nodal vector.
    """

    A: sp.csr_matrix
    b: np.ndarray
    free: np.ndarray
    fixed: np.ndarray
    g: np.ndarray
    n_points: int

    def expand(self, u_free: np.ndarray) -> np.ndarray:
        """(N,) full nodal vector from the free values and the Dirichlet values."""
        u = np.empty(self.n_points)
        u[self.free] = u_free
        u[self.fixed] = self.g
        return u


def diffusion_problem(mesh, *, source=1.0, conductivity=None, walls="all", boundary_value=0.0) -> DiffusionProblem:
    """Assemble ``-div(K grad u) = f`` with ``u = g`` on the Dirichlet points and
    eliminate them symmetrically.

    boundary_value : scalar, (N,) array or callable ``g(x)`` on (n_fixed, d) points.
    Other options: see :func:`stiffness_matrix`, :func:`load_vector`, :func:`dirichlet_mask`.
    """
    A = stiffness_matrix(mesh, conductivity=conductivity)
    F = load_vector(mesh, source)
    fixed_m = dirichlet_mask(mesh, walls=walls)
    free = np.flatnonzero(~fixed_m)
    fixed = np.flatnonzero(fixed_m)
    x = mesh_coords(mesh)
    if callable(boundary_value):
        g = np.asarray(boundary_value(x[fixed]), dtype=np.float64).reshape(len(fixed))
    else:
        gv = np.asarray(boundary_value, dtype=np.float64)
        if gv.ndim == 0:
            g = np.full(len(fixed), float(gv))
        elif gv.shape == (mesh.n_points,):
            g = gv[fixed]
        else:
            raise ParameterError(f"boundary_value must be a scalar, ({mesh.n_points},) or a callable; got shape {gv.shape}")
    Aff = A[free][:, free].tocsr()
    b = F[free]
    if len(fixed):
        b = b - A[free][:, fixed] @ g
    return DiffusionProblem(Aff, b, free, fixed, g, mesh.n_points)


def reduced_prolongation(P: sp.csr_matrix, fine_free: np.ndarray, coarse_free: np.ndarray) -> sp.csr_matrix:
    """Restrict a prolongation to free points: (n_free_fine, n_free_coarse) CSR.
    Weights on coarse Dirichlet points are dropped (the correction vanishes there)."""
    return P[fine_free][:, coarse_free].tocsr()
