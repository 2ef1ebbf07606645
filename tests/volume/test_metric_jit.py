"""The compiled metric kernels (``volume._metric_jit``).

The 3x3 path of the analysis: the cyclic-Jacobi eigen-solver, the fused cell /
point kernels and the skipped eigen-solve after H-shock agree with the LAPACK
(``np.linalg.eigh``) formulation to rounding on the metric tensors, and keep
the relative accuracy of the thin sizes of very stretched cells.

The surface size tensor (``_metric_jit.surface_size_tensors``) against its
numpy reference (``reference.metric.surface_size_tensor``): same values, bit for
bit, on random triangle and quad surfaces (non-planar quads, degenerate cells)
and through the whole analysis of a surface mesh."""

import numpy as np
import pytest

from reference import metric as ref_metric
from metriccoarsen.volume import _metric_jit
from metriccoarsen.model import cells as C
from metriccoarsen.volume import metric as Mt
from metriccoarsen.volume.analysis import analyse
from metriccoarsen.volume.default_mesh import structured_hybrid
from metriccoarsen.model.mesh import HybridMesh

from builders import unit_hex_points


def _rel(a, b):
    """(n,) Frobenius distance of matrices relative to the norm of a."""
    a = a.reshape(len(a), -1)
    b = b.reshape(len(b), -1)
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(a, axis=1)


def test_eigh3_matches_lapack_on_random_symmetric():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((5000, 3, 3))
    A = A + A.transpose(0, 2, 1)
    A[:10] = 0.0  # zero matrices
    A[10:20] = np.eye(3) * 2.0  # triple eigenvalue
    w, V = _metric_jit.eigh3(A)
    assert np.all(np.diff(w, axis=1) >= 0)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(A), rtol=0, atol=1e-13)
    R = np.einsum("nij,nj,nkj->nik", V, w, V)
    assert np.abs(R - A).max() < 1e-13
    assert np.abs(np.einsum("nji,njk->nik", V, V) - np.eye(3)).max() < 1e-14
    assert np.array_equal(w[:10], np.zeros((10, 3))) and np.array_equal(w[10:20], np.full((10, 3), 2.0))
    # sym_eigh dispatches 3x3 batches to it
    w2, V2 = Mt.sym_eigh(A)
    assert np.array_equal(w2, w) and np.array_equal(V2, V)


@pytest.mark.parametrize("c", [1e-8, 1e-12, 1e-16])
def test_eigh3_small_eigenvalue_relative_accuracy(c):
    # [[1, e, 0], [e, c, 0], [0, 0, 1e-3]] with e = 0.3 sqrt(c): the small
    # eigenvalue is (c - e^2) / w_big exactly (w_big = the large root); an
    # eigen-solver with an absolute (norm-wise) error bound loses
    # ~1e-16 / c of it, Jacobi keeps it to a few ulps
    e = 0.3 * np.sqrt(c)
    A = np.zeros((1, 3, 3))
    A[0, 0, 0], A[0, 1, 1], A[0, 2, 2] = 1.0, c, 1e-3
    A[0, 0, 1] = A[0, 1, 0] = e
    big = 0.5 * (1 + c) + np.hypot(0.5 * (1 - c), e)
    small = (c - e * e) / big
    w, V = _metric_jit.eigh3(A)
    assert abs(w[0, 0] / small - 1) < 1e-14
    assert abs(w[0, 2] / big - 1) < 1e-15 and w[0, 1] == 1e-3


def _thin_hex(aspect, R):
    """One hexahedron 1 x 1 x 1/aspect rotated by R."""
    P = unit_hex_points()
    P[:, 2] /= aspect
    return HybridMesh(points=P @ R.T, cells=[("hexahedron", np.arange(8)[None])])


@pytest.mark.parametrize("aspect", [1e2, 1e4, 1e6])
def test_cell_metric_of_thin_cells(aspect):
    # axis-aligned: M_T = diag(1, 1, aspect^2) exactly (C_T = 4, 4 edges per direction)
    m = _thin_hex(aspect, np.eye(3))
    M = Mt.cell_metric(m)[0]
    assert np.array_equal(M, np.diag([1.0, 1.0, aspect ** 2]))
    # rotated: the size tensor's rounding (~1e-16 of its largest entry) limits
    # the thin size to ~1e-16 aspect^2 relative whatever the eigen-solver;
    # Jacobi stays within that bound, like LAPACK
    q, _ = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))
    m = _thin_hex(aspect, q)
    w, V = np.linalg.eigh(Mt.cell_metric(m)[0])  # M_T is well conditioned for its largest eigenvalue
    bound = 1e-15 * aspect ** 2
    assert abs(w[-1] ** -0.5 * aspect - 1) < bound
    wl = np.linalg.eigvalsh(Mt._cell_size_tensors(m))[0]
    assert abs(wl[0] ** 0.5 * aspect - 1) < bound
    assert abs(abs(V[:, -1] @ q[:, 2]) - 1) < 1e-12


def _reference_point_metric(mesh):
    """The LAPACK formulation of point_metric + cell metric (np.linalg.eigh)."""
    G = Mt._cell_size_tensors(mesh)
    w, V = np.linalg.eigh(G)
    w = np.maximum(w, Mt._TINY)
    s = np.sqrt(w)
    half = np.einsum("nik,nk,njk->nij", V, s, V)
    A = Mt._mean_matrix(mesh)
    Hm = (A @ half.reshape(len(G), 9)).reshape(-1, 3, 3)
    _, U = np.linalg.eigh(Hm)
    h = np.maximum(A @ s, np.sqrt(Mt._TINY))
    orphan = ~(np.asarray(A.sum(axis=1)).ravel() > 0)
    h[orphan] = 1.0
    U[orphan] = np.eye(3)
    return np.einsum("nik,nk,njk->nij", U, h ** -2.0, U), np.einsum("nik,nk,njk->nij", V, 1.0 / w, V)


def _size_tensor_reference(mesh):
    pts = mesh.points
    out = []
    for b in mesh.cells:
        e = np.asarray(C.EDGES[b.type])
        x = pts[b.data[:, e[:, 1]]] - pts[b.data[:, e[:, 0]]]
        out.append(np.einsum("nei,nej->nij", x, x) / (len(e) / 3.0))
    return np.concatenate(out)


def test_size_tensors3_match_edge_sums():
    m = structured_hybrid(3000, dim=3)
    G = Mt._cell_size_tensors(m)
    assert np.all(_rel(_size_tensor_reference(m), G) < 1e-15)
    assert np.array_equal(G, G.transpose(0, 2, 1))


@pytest.mark.parametrize("orphan", [False, True])
def test_point_metric_matches_lapack_formulation(orphan):
    m = structured_hybrid(6000, dim=3)
    if orphan:  # one point in no cell
        m = HybridMesh(points=np.r_[m.points, [[5.0, 5.0, 5.0]]], cells=[(b.type, b.data) for b in m.cells])
    M, cM = Mt.point_metric(m, return_cell_metric=True)
    Mr, cMr = _reference_point_metric(m)
    assert _rel(Mr, M).max() < 1e-12 and _rel(cMr, cM).max() < 1e-12
    if orphan:
        assert np.array_equal(M[-1], np.eye(3))
    # uncorrected sizes: the eigenvalues of the averaged tensor
    Mu = Mt.point_metric(m, correct=False)
    G = Mt._cell_size_tensors(m)
    w, V = np.linalg.eigh(G)
    half = np.einsum("nik,nk,njk->nij", V, np.sqrt(w), V)
    a, U = np.linalg.eigh((Mt._mean_matrix(m) @ half.reshape(-1, 9)).reshape(-1, 3, 3))
    keep = ~(np.abs(a).min(axis=1) == 0)
    ref = np.einsum("nik,nk,njk->nij", U, np.maximum(a, 1e-150) ** -2.0, U)
    assert _rel(ref[keep], Mu[keep]).max() < 1e-12


def test_analyse_sizes_directions_without_second_eigen_solve():
    m = structured_hybrid(8000, dim=3)
    a = analyse(m)
    assert a.hshock_changed > 0  # the scaled path is exercised
    h, V = Mt.sizes_directions(a.metric)
    np.testing.assert_allclose(a.sizes, h, rtol=1e-12, atol=0)
    assert np.all(np.diff(a.sizes, axis=1) >= 0)
    # M = V diag(h^-2) V^T to rounding, V orthonormal
    assert _rel(a.metric, Mt.from_sizes(a.sizes, a.directions)).max() < 1e-13
    assert np.abs(np.einsum("nji,njk->nik", a.directions, a.directions) - np.eye(3)).max() < 1e-13
    # the directions are those of the eigen-solve up to sign where the sizes are distinct
    gap = np.minimum(h[:, 1] / h[:, 0], h[:, 2] / h[:, 1]) - 1
    sep = gap > 1e-6
    c = np.abs(np.einsum("nik,nik->nk", a.directions[sep], V[sep]))
    assert sep.sum() > 100 and np.abs(c - 1).max() < 1e-9
    # H-shock off: sizes are the point metric's
    b = analyse(m.replace(), hshock=None)
    assert b.hshock_changed == 0
    assert _rel(Mt.point_metric(m.replace()), b.metric).max() == 0.0


def _hshock_reference(mesh, M, beta):
    """The all-edges numpy form of the H-shock sweeps."""
    from metriccoarsen.model import topology as T

    E = T.edges(mesh)
    pts = mesh.points[:, : M.shape[1]]
    x = pts[E[:, 1]] - pts[E[:, 0]]
    L = np.sqrt(np.einsum("ei,ei->e", x, x))
    v = x / L[:, None]
    P, Q = E[:, 0], E[:, 1]
    qP0, qQ0 = ref_metric.edge_quadratic_forms(M, P, Q, v)
    logb = np.log(beta)
    scale = np.ones(len(M))
    changed = np.zeros(len(M), bool)
    sweeps = 0
    for _ in range(100):
        qP, qQ = qP0 * scale[P], qQ0 * scale[Q]
        lr = 0.5 * (np.log(qP) - np.log(qQ))
        l = 0.5 * L * (np.sqrt(qP) + np.sqrt(qQ))
        bad = np.abs(lr) / l > logb * (1 + 1e-9)
        if not bad.any():
            break
        sweeps += 1
        leta = l[bad] * logb - np.abs(lr[bad])
        big = np.where(lr[bad] > 0, Q[bad], P[bad])
        le = np.zeros(len(M))
        np.minimum.at(le, big, leta)
        hit = le < 0
        scale[hit] *= np.exp(-2.0 * le[hit])
        changed |= hit
    return scale, changed, sweeps


@pytest.mark.parametrize("dim,beta", [(2, 2.0), (3, 2.0), (3, 1.2), (2, 1.05)])
def test_hshock_subset_sweeps_bit_identical(dim, beta):
    m = structured_hybrid(6000, dim=dim)
    M = Mt.point_metric(m)
    s_ref, ch_ref, sweeps = _hshock_reference(m, M, beta)
    if beta < 1.5:
        assert sweeps >= 3  # several sweeps: the subset path is exercised
    out, ch = Mt.hshock(m, M, beta=beta)
    assert np.array_equal(ch, ch_ref) and ch.any()
    assert np.array_equal(out, M * s_ref[:, None, None])


def _mixed_mesh():
    """Hexahedra, wedges, tetrahedra and pyramids with shuffled node ids."""
    m = structured_hybrid(3000, dim=3)
    perm = np.random.default_rng(3).permutation(m.n_points)
    pts = np.empty_like(m.points)
    pts[perm] = m.points
    w, h = m.cells[0].data, m.cells[1].data
    cells = [(b.type, perm[b.data]) for b in m.cells]
    cells += [("tetra", perm[w[:40, :4]]), ("pyramid", perm[h[:30, :5]])]
    return HybridMesh(points=pts, cells=cells)


@pytest.mark.parametrize("make", [_mixed_mesh, lambda: structured_hybrid(2000, dim=2)])
def test_face_index_matches_unique_rows_formulation(make):
    from metriccoarsen.model import topology as T

    m = make()
    fi = T.face_index(m)
    off = T.cell_offsets(m)
    rows, own = {}, {}
    for bi, b in enumerate(m.cells):
        for f in C.FACES[b.type]:
            rows.setdefault(len(f), []).append(b.data[:, list(f)])
            own.setdefault(len(f), []).append(np.arange(off[bi], off[bi + 1]))
    assert list(fi.faces) == list(rows)
    for k in rows:
        a = np.concatenate(rows[k])
        u, first, cnt = np.unique(np.sort(a, axis=1), axis=0, return_index=True, return_counts=True)
        assert np.array_equal(fi.sorted_faces[k], u) and fi.sorted_faces[k].dtype == np.int64
        assert np.array_equal(fi.faces[k], a[first]) and np.array_equal(fi.count[k], cnt)
        assert np.array_equal(fi.owner[k], np.concatenate(own[k])[first])
    ei = T.edge_index(m)
    allp = np.concatenate([np.sort(b.data[:, C.EDGES[b.type]], axis=2).reshape(-1, 2) for b in m.cells])
    u, inv = np.unique(allp, axis=0, return_inverse=True)
    assert np.array_equal(ei.edges, u) and ei.edges.dtype == np.int64
    assert np.array_equal(np.concatenate([c.ravel() for c in ei.cell_edges]), inv.ravel())


@pytest.mark.parametrize("dim", [2, 3])
def test_directed_csr_equals_sparse_sum(dim):
    import scipy.sparse as sp

    from metriccoarsen.volume import layering as Lg
    from metriccoarsen.model import topology as T

    m = structured_hybrid(5000, dim=dim)
    A, src, dst = Lg._directed(m)
    E = T.edges(m)
    n, ne = m.n_points, len(E)
    ids = np.arange(1, 2 * ne + 1, dtype=np.int64)
    R = sp.coo_matrix((ids, (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n)).tocsr()
    R.sort_indices()
    for k in ("indptr", "indices", "data"):
        assert np.array_equal(getattr(A, k), getattr(R, k)) and getattr(A, k).dtype == getattr(R, k).dtype
    assert A.has_sorted_indices
    assert np.array_equal(src[A.data - 1], np.repeat(np.arange(n), np.diff(A.indptr)))
    assert np.array_equal(dst[A.data - 1], A.indices)


# ----------------------------------------------------------------- surface size tensors
def _reference(mesh):
    """(n_cells, 3, 3) size tensors of a surface mesh by the numpy formulation."""
    pts = np.ascontiguousarray(mesh.points[:, :3])
    out = []
    for b in mesh.cells:
        e = np.ascontiguousarray(C.EDGES[b.type], dtype=np.int64)
        x = _metric_jit.edge_vectors(pts, np.ascontiguousarray(b.data, dtype=np.int64), e)  # (n, ne, 3)
        out.append(ref_metric.surface_size_tensor(b, pts, x))
    return np.concatenate(out)


def _random_surface(typ, n_cells, seed, scale):
    """Random cells on a cloud of N points (non-planar quads), plus
    degenerate cells: coincident corners, collinear corners, all corners at
    one position."""
    rng = np.random.default_rng(seed)
    nv = C.NUM_NODES[typ]
    N = 3 * n_cells
    P = rng.normal(size=(N, 3)) * scale + rng.normal(size=3) * scale
    data = np.stack([rng.choice(N, nv, replace=False) for _ in range(n_cells)])
    extra = [
        P[data[0, 0]],  # corner 1 of cell 0 on corner 0
        0.5 * (P[data[1, 0]] + P[data[1, 1]]),  # corner 2 of cell 1 on edge 0-1
        P[data[2, 0]],
        P[data[2, 0]],
        P[data[2, 0]],  # cell 2: all corners at one position
    ]
    P = np.r_[P, extra]
    data[0, 1] = N
    data[1, 2] = N + 1
    data[2, 1:] = [N + 2, N + 3, N + 4][: nv - 1]
    return HybridMesh(points=P, cells=[(typ, data)])


def _check(mesh, scale):
    ref = _reference(mesh)
    got = Mt._cell_size_tensors(mesh)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14 * scale**2)
    # the same operations in the same order: the same bits (zero signs included)
    assert got.tobytes() == ref.tobytes()


@pytest.mark.parametrize("typ", ["triangle", "quad"])
@pytest.mark.parametrize("scale", [1e-3, 1.0, 250.0])
def test_kernel_matches_numpy_reference(typ, scale):
    mesh = _random_surface(typ, 3000, seed=int(scale * 1000) % 97 + len(typ), scale=scale)
    assert Mt.metric_dim(mesh) == 3
    _check(mesh, scale)


def test_degenerate_cells_stay_finite():
    mesh = _random_surface("quad", 10, seed=3, scale=1.0)
    G = Mt._cell_size_tensors(mesh)
    assert np.isfinite(G).all()
    # all corners at one position: a zero tensor
    assert not G[2].any()


def _wavy_mixed(n=60, seed=5, int32=False):
    """Non-planar quad patch with every 7th quad split into two triangles
    (two blocks: triangles first)."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 3, n + 1), np.linspace(0, 1, n // 3 + 1), indexing="ij")
    z = 0.2 * np.sin(3 * u) * np.cos(5 * v)
    P = np.stack([u, v, z], -1).reshape(-1, 3) + rng.normal(scale=1e-3, size=(u.size, 3))
    m1 = v.shape[1]
    i, j = np.meshgrid(np.arange(n), np.arange(m1 - 1), indexing="ij")
    a = i * m1 + j
    b = (i + 1) * m1 + j
    Q = np.stack([a, b, b + 1, a + 1], -1).reshape(-1, 4)
    split = (i.ravel() % 7) == 0
    T = np.concatenate([Q[split][:, [0, 1, 2]], Q[split][:, [0, 2, 3]]])
    dt = np.int32 if int32 else np.int64
    return HybridMesh(points=P, cells=[("triangle", T.astype(dt)), ("quad", Q[~split].astype(dt))])


@pytest.mark.parametrize("int32", [False, True])
def test_mixed_blocks_match_reference(int32):
    _check(_wavy_mixed(int32=int32), 1.0)


def test_analysis_of_a_surface_matches_reference(monkeypatch):
    """The whole analysis (point metric, sizes, classes, layers) with the
    kernel equals the one with the numpy size tensors."""
    mesh = _wavy_mixed()
    fast = analyse(mesh)
    monkeypatch.setattr(Mt, "_cell_size_tensors", _reference)
    ref = analyse(_wavy_mixed())
    for k, v in vars(ref).items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(getattr(fast, k), v, equal_nan=True), k
