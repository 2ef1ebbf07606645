"""Prolongation from a coarse mesh to a finer one by shape-function interpolation.

Every fine point is located in a coarse cell, its local (reference)
coordinates in that cell are computed, and the row of the prolongation holds
the cell's shape functions evaluated there (:mod:`.shape`). Rows therefore sum
to 1 and linear functions are reproduced exactly wherever the fine point lies
inside the coarse mesh. Fine points that survived into the coarse level
(``point_parent``) get an identity row.

Point location, vectorised (loops only over cell types, chunks and candidate
rounds):

1. candidates for each fine point: the coarse cells around its nearest coarse
   nodes (robust on stretched boundary-layer cells, whose centroids can be far
   from a point inside them), the cells around a hinted coarse point (the
   engine's ``fine_to_coarse``) and the k nearest coarse cell centroids
   (``scipy.spatial.cKDTree``);
2. local coordinates for all (point, candidate) pairs of one cell type at once:
   one step for triangles/tetrahedra (affine), a few batched Newton steps on the
   isoparametric map for quads, hexahedra, wedges and pyramids;
3. per point, the candidate with the smallest distance outside its reference
   domain (0 = inside) wins; points still outside after a second, wider round
   (fine points beyond a curved coarse wall) keep the best candidate with its
   local coordinates clipped into the reference domain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..model import topology
from ..model.errors import InputError
from .shape import AFFINE, REF_CENTER, clip_reference, inv_small, outside_distance, shape

_SUPPORTED = ("triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron")


def mesh_coords(mesh) -> np.ndarray:
    """(N, dim) float64 point coordinates in the cells' dimension (planar 2D
    meshes stored with a z column drop it)."""
    p = np.asarray(mesh.points, dtype=np.float64)
    return p[:, : mesh.dim] if p.shape[1] > mesh.dim else p


@dataclass(frozen=True)
class CellTable:
    """Global cell index -> (type, row in the per-type connectivity).

    types : tuple of str, the cell types present.
    conn : dict type -> (n_t, k_t) int64 connectivity (all blocks of the type).
    gid_type : (n_cells,) int64 index into ``types``.
    gid_local : (n_cells,) int64 row in ``conn[type]``.
    """

    types: tuple
    conn: dict
    gid_type: np.ndarray
    gid_local: np.ndarray


def cell_table(mesh) -> CellTable:
    types = []
    for b in mesh.cells:
        if b.type not in _SUPPORTED:
            raise InputError(f"multigrid: cell type {b.type!r} is not supported (volume cells {_SUPPORTED})")
        if b.type not in types:
            types.append(b.type)
    n = mesh.n_cells
    gt = np.empty(n, np.int64)
    gl = np.empty(n, np.int64)
    count = {t: 0 for t in types}
    o = 0
    for b in mesh.cells:
        m = len(b)
        gt[o : o + m] = types.index(b.type)
        gl[o : o + m] = count[b.type] + np.arange(m)
        count[b.type] += m
        o += m
    return CellTable(tuple(types), {t: mesh.block(t) for t in types}, gt, gl)


def cell_centroids(mesh) -> np.ndarray:
    """(n_cells,) x dim centroids (node averages) in global cell order."""
    x = mesh_coords(mesh)
    return np.concatenate([x[b.data].mean(axis=1) for b in mesh.cells])


def local_coordinates(cell_type: str, X: np.ndarray, target: np.ndarray, *, iterations: int = 12):
    """Inverse isoparametric map, batched.

    Parameters
    ----------
    cell_type : meshio name.
    X : (m, k, d) float64 node coordinates of m cells.
    target : (m, d) float64 physical points.

    Returns
    -------
    xi : (m, d) float64 reference coordinates with x(xi) = target (to round-off
        where Newton converged).
    outside : (m,) float64 distance of xi outside the reference domain (0 inside).
    """
    m, k, d = X.shape
    xi = np.tile(REF_CENTER[cell_type], (m, 1))
    n_it = 2 if AFFINE[cell_type] else iterations
    # the scale of each cell, for a relative stopping test
    h = np.abs(X - X.mean(axis=1, keepdims=True)).max(axis=(1, 2)) + 1e-300
    active = np.arange(m)
    for _ in range(n_it):
        if len(active) == 0:
            break
        N, dN = shape(cell_type, xi[active])
        Xa = X[active]
        x = np.einsum("mk,mkd->md", N, Xa)
        J = np.einsum("mkd,mke->mde", Xa, dN)
        Jinv, _ = inv_small(J)
        delta = np.einsum("mde,me->md", Jinv, target[active] - x)
        xi[active] = np.clip(xi[active] + delta, -2.0, 3.0)
        res = np.abs(target[active] - x).max(axis=1) / h[active]
        active = active[(res > 1e-14) | (np.abs(delta).max(axis=1) > 1e-13)]
    return xi, outside_distance(cell_type, xi)


def _evaluate_pairs(table: CellTable, x_coarse, pts, cells, targets):
    """Local coordinates of points ``targets`` (M, d) in coarse cells ``cells`` (M,)."""
    M = len(cells)
    d = x_coarse.shape[1]
    xi = np.zeros((M, d))
    out = np.full(M, np.inf)
    ct = table.gid_type[cells]
    for ti, t in enumerate(table.types):
        sel = np.flatnonzero(ct == ti)
        if len(sel) == 0:
            continue
        conn = table.conn[t][table.gid_local[cells[sel]]]
        xi_t, o_t = local_coordinates(t, x_coarse[conn], targets[sel])
        xi[sel] = xi_t
        out[sel] = o_t
    return xi, out


def _expand_csr(indptr, indices, rows):
    """For each entry of ``rows``, the column indices of that CSR row:
    returns (owner (M,) position in ``rows``, cols (M,))."""
    start = indptr[rows]
    cnt = indptr[rows + 1] - start
    owner = np.repeat(np.arange(len(rows)), cnt)
    base = np.repeat(start - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt)
    return owner, indices[base + np.arange(int(cnt.sum()))]


@dataclass(frozen=True)
class Location:
    """Where fine points lie in the coarse mesh.

    cell : (m,) int64 global coarse cell index.
    xi : (m, d) float64 local coordinates (clipped into the reference domain).
    outside : (m,) float64 reference-space distance outside the cell before
        clipping (0 for points inside the coarse mesh).
    """

    cell: np.ndarray
    xi: np.ndarray
    outside: np.ndarray


def locate(coarse_mesh, x: np.ndarray, *, hint=None, k: int = 6, k_wide: int = 48, tol: float = 1e-9,
           chunk: int = 100_000) -> Location:
    """Locate points ``x`` (m, dim) in the cells of ``coarse_mesh``.

    hint : optional (m,) int64 coarse point index near each point (-1 = none);
        the cells around it are added to the candidates.
    k : nearest centroids and (half as many) nearest nodes tried first;
    k_wide : nearest centroids tried for the points not found in the first round.
    tol : reference-space tolerance for "inside".
    """
    x = np.asarray(x, dtype=np.float64)
    xc = mesh_coords(coarse_mesh)
    if x.ndim != 2 or x.shape[1] != xc.shape[1]:
        raise InputError(f"locate: points must have shape (m, {xc.shape[1]}), got {x.shape}")
    table = cell_table(coarse_mesh)
    n_cells = coarse_mesh.n_cells
    cent = cell_centroids(coarse_mesh)
    ctree = cKDTree(cent)
    ntree = cKDTree(xc)
    pc = topology.point_cells(coarse_mesh)
    indptr, indices = pc.indptr, pc.indices.astype(np.int64)
    m = len(x)
    best_cell = np.zeros(m, np.int64)
    best_xi = np.zeros((m, xc.shape[1]))
    best_out = np.full(m, np.inf)

    def run(ids, cand_pts, cand_cells):
        # unique (point, cell) pairs, evaluate, keep the least-outside per point
        key = cand_pts * n_cells + cand_cells
        key = np.unique(key)
        pp, cc = key // n_cells, key % n_cells
        xi, out = _evaluate_pairs(table, xc, pp, cc, x[ids[pp]])
        order = np.lexsort((out, pp))
        first = np.ones(len(order), bool)
        first[1:] = pp[order[1:]] != pp[order[:-1]]
        w = order[first]
        tgt = ids[pp[w]]
        better = out[w] < best_out[tgt]
        tgt, w = tgt[better], w[better]
        best_cell[tgt] = cc[w]
        best_xi[tgt] = xi[w]
        best_out[tgt] = out[w]

    kn = max(1, min(k // 2, len(xc)))
    kc = max(1, min(k, n_cells))
    for lo in range(0, m, chunk):
        ids = np.arange(lo, min(m, lo + chunk))
        loc = np.arange(len(ids))
        _, nn = ntree.query(x[ids], k=kn)
        nn = nn.reshape(len(ids), -1)
        owner, cc1 = _expand_csr(indptr, indices, nn.ravel())
        p1 = np.repeat(loc, nn.shape[1])[owner]
        _, cn = ctree.query(x[ids], k=kc)
        cn = cn.reshape(len(ids), -1)
        p2 = np.repeat(loc, cn.shape[1])
        parts_p, parts_c = [p1, p2], [cc1, cn.ravel().astype(np.int64)]
        if hint is not None:
            h = np.asarray(hint, dtype=np.int64)[ids]
            ok = np.flatnonzero(h >= 0)
            owner, cc3 = _expand_csr(indptr, indices, h[ok])
            parts_p.append(ok[owner])
            parts_c.append(cc3)
        run(ids, np.concatenate(parts_p), np.concatenate(parts_c))
    # second round, wider, for the points not found
    miss = np.flatnonzero(best_out > tol)
    if len(miss):
        kw = max(1, min(k_wide, n_cells))
        for lo in range(0, len(miss), max(1, chunk // 8)):
            ids = miss[lo : lo + max(1, chunk // 8)]
            _, cn = ctree.query(x[ids], k=kw)
            cn = cn.reshape(len(ids), -1)
            _, nn = ntree.query(x[ids], k=min(len(xc), 4 * kn))
            nn = nn.reshape(len(ids), -1)
            owner, cc1 = _expand_csr(indptr, indices, nn.ravel())
            p1 = np.repeat(np.arange(len(ids)), nn.shape[1])[owner]
            run(ids, np.concatenate([np.repeat(np.arange(len(ids)), cn.shape[1]), p1]),
                np.concatenate([cn.ravel().astype(np.int64), cc1]))
    # clip into the reference domain (no-op for points inside)
    ct = table.gid_type[best_cell]
    for ti, t in enumerate(table.types):
        sel = ct == ti
        if sel.any():
            best_xi[sel] = clip_reference(t, best_xi[sel])
    return Location(best_cell, best_xi, best_out)


def interpolation_matrix(coarse_mesh, x: np.ndarray, *, hint=None, drop: float = 1e-12, **locate_opts):
    """(m, n_coarse) CSR matrix whose rows interpolate coarse nodal values at
    the points ``x`` (m, dim) with the shape functions of the containing cell.

    Weights below ``drop`` are removed and the row is renormalised to sum 1.
    Returns (matrix, Location)."""
    loc = locate(coarse_mesh, x, hint=hint, **locate_opts)
    table = cell_table(coarse_mesh)
    rows, cols, vals = [], [], []
    ct = table.gid_type[loc.cell]
    for ti, t in enumerate(table.types):
        sel = np.flatnonzero(ct == ti)
        if len(sel) == 0:
            continue
        N, _ = shape(t, loc.xi[sel])
        conn = table.conn[t][table.gid_local[loc.cell[sel]]]
        rows.append(np.repeat(sel, conn.shape[1]))
        cols.append(conn.ravel())
        vals.append(N.ravel())
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    keep = np.abs(v) > drop
    r, c, v = r[keep], c[keep], v[keep]
    s = np.bincount(r, weights=v, minlength=len(x))
    v = v / s[r]
    M = sp.csr_matrix((v, (r, c)), shape=(len(x), coarse_mesh.n_points))
    M.sum_duplicates()
    return M, loc


def prolongation(fine_mesh, coarse_mesh, *, point_parent=None, fine_to_coarse=None, tol: float = 1e-9,
                 k: int = 6) -> sp.csr_matrix:
    """Prolongation P, (n_fine, n_coarse) CSR float64, from coarse to fine nodal values.

    Parameters
    ----------
    fine_mesh, coarse_mesh : HybridMesh of the same dimension.
    point_parent : optional (n_coarse,) int64, index in the fine mesh of each
        coarse point (coarse points are fine points that survived): those fine
        points get the identity row ``P[point_parent[j], j] = 1``.
    fine_to_coarse : optional (n_fine,) int64, the coarse point each fine point
        merged into: used as a location hint (the cells around it).
    tol : reference-space tolerance for "inside a cell".

    Every row sums to 1; linear functions are reproduced exactly at fine points
    inside the coarse mesh. Fine points outside it (beyond a curved coarse wall)
    use the nearest candidate cell with clipped local coordinates.
    """
    if fine_mesh.dim != coarse_mesh.dim:
        raise InputError(f"prolongation: fine mesh is {fine_mesh.dim}D, coarse mesh {coarse_mesh.dim}D")
    xf = mesh_coords(fine_mesh)
    nf, nc = len(xf), coarse_mesh.n_points
    todo = np.ones(nf, bool)
    if point_parent is not None:
        pp = np.asarray(point_parent, dtype=np.int64)
        if pp.shape != (nc,):
            raise InputError(f"prolongation: point_parent must have shape ({nc},), got {pp.shape}")
        if nc and (pp.min() < 0 or pp.max() >= nf):
            bad = int(np.flatnonzero((pp < 0) | (pp >= nf))[0])
            raise InputError(f"prolongation: point_parent[{bad}] = {int(pp[bad])} is not a fine point index [0, {nf})")
        todo[pp] = False
    ids = np.flatnonzero(todo)
    hint = None
    if fine_to_coarse is not None:
        f2c = np.asarray(fine_to_coarse, dtype=np.int64)
        if f2c.shape != (nf,):
            raise InputError(f"prolongation: fine_to_coarse must have shape ({nf},), got {f2c.shape}")
        hint = np.where((f2c >= 0) & (f2c < nc), f2c, -1)[ids]
    parts = []
    if len(ids):
        M, _ = interpolation_matrix(coarse_mesh, xf[ids], hint=hint, tol=tol, k=k)
        M = M.tocoo()
        parts.append((ids[M.row], M.col, M.data))
    if point_parent is not None:
        parts.append((pp, np.arange(nc), np.ones(nc)))
    r = np.concatenate([p[0] for p in parts])
    c = np.concatenate([p[1] for p in parts])
    v = np.concatenate([p[2] for p in parts])
    P = sp.csr_matrix((v, (r, c)), shape=(nf, nc))
    P.sum_duplicates()
    return P
