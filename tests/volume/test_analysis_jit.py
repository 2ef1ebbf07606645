"""The compiled paths of the analysis reproduce their numpy / reference forms
bit for bit: the metric composition and 2x2 eigen-solve, the row grouping,
the point-cell incidence and mean matrix, the edge index, the fused 2D point
means, the metric-free cell passes of ``point_classes`` (which equals
``analyse(...).aniso_class``), and the selection passes that follow."""

import numpy as np
import pytest
import scipy.sparse as sp

from metriccoarsen.volume import _metric_jit
from metriccoarsen.volume import _selection_jit
from metriccoarsen.volume import metric as Mt
from metriccoarsen.volume.analysis import _metric_sizes, analyse, point_classes
from metriccoarsen.volume.default_mesh import structured_hybrid
from metriccoarsen.model import topology as T
from metriccoarsen.model.mesh import HybridMesh
from reference import metric as ref_metric
from reference import selection as ref_selection


def _numpy_compose(w, V):
    n, d = w.shape
    out = np.empty((n, d, d))
    Vw = V * w[:, None, :]
    for i in range(d):
        for j in range(i, d):
            m = Vw[:, i, 0] * V[:, j, 0]
            for k in range(1, d):
                m += Vw[:, i, k] * V[:, j, k]
            out[:, i, j] = m
            out[:, j, i] = m
    return out


@pytest.mark.parametrize("d", [2, 3])
def test_compose_bit_identical(d):
    rng = np.random.default_rng(d)
    w = rng.random((500, d)) * 10.0 ** rng.integers(-8, 8, (500, d))
    V = rng.standard_normal((500, d, d))
    assert np.array_equal(Mt.compose(w, V), _numpy_compose(w, V))


def test_sym_eigh2_reconstructs():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((1000, 2, 2))
    A = A + A.transpose(0, 2, 1)
    w, V = Mt.sym_eigh(A)
    assert np.all(w[:, 0] <= w[:, 1])
    np.testing.assert_allclose(np.einsum("nij,nj,nkj->nik", V, w, V), A, atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(A), w, atol=1e-12)


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("hi", [3, 40, 5000])
def test_group_rows_matches_unique_axis0(k, hi):
    rng = np.random.default_rng(k * hi)
    a = rng.integers(0, hi, (3000, k))
    u, inv, cnt, first = T._group_rows(a)
    u2, f2, i2, c2 = np.unique(a, axis=0, return_index=True, return_inverse=True, return_counts=True)
    assert np.array_equal(u, u2) and np.array_equal(inv, i2.ravel()) and np.array_equal(cnt, c2)
    assert np.array_equal(first, f2)  # first occurrence (stable grouping)
    assert np.array_equal(T.unique_rows(a)[1], i2.ravel())


def test_point_cells_and_mean_matrix_match_coo_build():
    m = structured_hybrid(3000, dim=3)
    rows = np.concatenate([b.data.ravel() for b in m.cells])
    off = T.cell_offsets(m)
    cols = np.concatenate([np.repeat(np.arange(off[i], off[i + 1]), b.data.shape[1]) for i, b in enumerate(m.cells)])
    ref = sp.csr_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(m.n_points, int(off[-1])))
    P = T.point_cells(m)
    assert np.array_equal(P.indptr, ref.indptr) and np.array_equal(P.indices, ref.indices)
    assert np.array_equal(P.data, ref.data) and P.indices.dtype == ref.indices.dtype
    Pf = ref.astype(np.float64)
    deg = np.asarray(Pf.sum(axis=1)).ravel()
    Aref = (sp.diags(1.0 / deg) @ Pf).tocsr()
    A = Mt._mean_matrix(m)
    X = np.random.default_rng(1).random((A.shape[1], 9))
    assert np.array_equal(A @ X, Aref @ X)  # same summation order, bit for bit


def test_edge_index_sorted_and_consistent():
    m = structured_hybrid(3000, dim=3)
    ei = T.edge_index(m)
    e = ei.edges
    assert np.all(e[:, 0] < e[:, 1])
    key = e[:, 0] * m.n_points + e[:, 1]
    assert np.all(np.diff(key) > 0)
    for b, ce in zip(m.cells, ei.cell_edges):
        loc = b.data[:, __import__("metriccoarsen.model.cells", fromlist=["EDGES"]).EDGES[b.type]]
        assert np.array_equal(np.sort(loc, axis=2), e[ce])


@pytest.mark.parametrize("dim", [2, 3])
def test_point_classes_equal_analyse(dim):
    m = structured_hybrid(4000, dim=dim)
    a = analyse(m)
    edges = a.class_edges * np.array([1, 1, 1.3, 0.9])
    cls, e2 = point_classes(m.replace(), class_edges=edges)
    b = analyse(m.replace(), class_edges=edges)
    assert np.array_equal(cls, b.aniso_class) and np.array_equal(e2, b.class_edges)
    cls0, e0 = point_classes(m.replace())
    assert np.array_equal(cls0, a.aniso_class) and np.array_equal(e0, a.class_edges)


# ------------------------------------------------------------ point metric parts, sizes, classes
def _with_orphans(m):
    """The mesh plus two points in no cell (identity metric)."""
    pts = np.vstack([m.points, m.points[:2] + 0.123])
    return m.replace(points=pts)


def _same(a, b):
    assert (a is None) == (b is None)
    if a is not None:
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b)


@pytest.mark.parametrize("correct", [True, False])
@pytest.mark.parametrize("orphans", [False, True])
def test_point_metric_parts_2d_matches_numpy(correct, orphans):
    m = structured_hybrid(6000, dim=2)
    if orphans:
        m = _with_orphans(m)
    ref = ref_metric.point_metric_parts_2d(m, correct=correct)
    got = Mt._point_metric_parts(m, correct=correct)
    for g, r in zip(got, ref):
        _same(g, r)
    # the skipped parts leave the rest unchanged
    M, cM, h, U = Mt._point_metric_parts(m, correct=correct, parts=False, cells=False)
    assert cM is None and h is None and U is None
    _same(M, ref[0])
    _same(Mt.point_metric(m, correct=correct), ref[0])


def test_cell_kernels_without_metric():
    rng = np.random.default_rng(1)
    G3 = rng.standard_normal((300, 3, 3))
    G3 = G3 @ G3.transpose(0, 2, 1)
    s, half, cm = _metric_jit.cell_eigen3(G3, 1e-300)
    s2, half2, cm2 = _metric_jit.cell_eigen3(G3, 1e-300, False)
    assert np.array_equal(s, s2) and np.array_equal(half, half2) and cm2.shape == (0, 3, 3)
    w = np.sort(rng.random((300, 2)), axis=1)
    th = rng.random(300) * 3
    s, half, cm = _metric_jit.cell_parts2(w, np.cos(th), np.sin(th), 1e-300)
    s2, half2, cm2 = _metric_jit.cell_parts2(w, np.cos(th), np.sin(th), 1e-300, False)
    assert np.array_equal(s, s2) and np.array_equal(half, half2) and cm2.shape == (0, 2, 2)


@pytest.mark.parametrize("dim", [2, 3])
def test_metric_sizes_without_cells(dim):
    m = structured_hybrid(4000 if dim == 2 else 3000, dim=dim)
    full = _metric_sizes(m, 2.0, 100)
    lean = _metric_sizes(m.replace(), 2.0, 100, cells=False)
    assert lean[1] is None
    for i in (0, 2, 3, 4):
        _same(np.asarray(lean[i]), np.asarray(full[i]))
    a = analyse(m)
    c, e = point_classes(m.replace())
    assert np.array_equal(c, a.aniso_class) and np.array_equal(e, a.class_edges)


# ------------------------------------------------------------ selection
from metriccoarsen.volume import selection as S
from metriccoarsen.model import topology as T


def _corner_points_2d_numpy(mesh, turning_angle=30.0):
    """The former full-length (N) formulation of ``corner_points`` in 2D."""
    n = mesh.n_points
    corner = np.asarray(T.point_zones(mesh).sum(axis=1)).ravel() >= 2
    f = np.concatenate([b.data for b in mesh.facets if b.type == "line" and len(b)])
    d = mesh.points[f[:, 1]] - mesh.points[f[:, 0]]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    tin = np.zeros((n, d.shape[1]))
    tout = np.zeros((n, d.shape[1]))
    np.add.at(tin, f[:, 1], d)
    np.add.at(tout, f[:, 0], d)
    deg = np.bincount(f.ravel(), minlength=n)
    cos = (tin * tout).sum(1) / np.maximum(np.linalg.norm(tin, axis=1) * np.linalg.norm(tout, axis=1), 1e-300)
    corner |= (deg == 2) & (cos < np.cos(np.radians(turning_angle)))
    corner |= (deg > 0) & (deg != 2)
    return corner


@pytest.mark.parametrize("angle", [5.0, 30.0, 80.0])
def test_corner_points_2d_matches_full_length_form(angle):
    from metriccoarsen.volume.default_mesh import naca0012

    for m in (structured_hybrid(6000, dim=2), naca0012()):
        got = S.corner_points(m, turning_angle=angle)
        assert np.array_equal(got, _corner_points_2d_numpy(m, angle))


@pytest.mark.parametrize("dim", [2, 3])
def test_boundary_edge_mask_sorted_and_unsorted_edges(dim):
    m = structured_hybrid(6000 if dim == 2 else 3000, dim=dim)
    e = T.edges(m)
    ref = np.isin(e[:, 0] * m.n_points + e[:, 1], np.unique(np.concatenate(
        [np.sort(b.data[:, np.c_[np.arange(b.data.shape[1]), np.roll(np.arange(b.data.shape[1]), -1)]].reshape(-1, 2)
                 if b.data.shape[1] > 2 else b.data, axis=1) for b in m.facets if len(b)])
        @ np.array([m.n_points, 1])))
    assert ref.any()
    assert np.array_equal(S.boundary_edge_mask(m, e), ref)  # sorted: facet keys looked up
    perm = np.random.default_rng(0).permutation(len(e))
    assert np.array_equal(S.boundary_edge_mask(m, e[perm]), ref[perm])  # unsorted: edge keys looked up


@pytest.mark.parametrize("dim", [2, 3])
def test_moved_cells_matches_numpy(dim):
    m = structured_hybrid(6000 if dim == 2 else 3000, dim=dim)
    rng = np.random.default_rng(dim)
    e = T.edges(m)
    pick = e[rng.random(len(e)) < 0.1]
    remap = np.arange(m.n_points)
    remap[pick[:, 0]] = pick[:, 1]
    is_rem = np.zeros(m.n_points, bool)
    is_rem[pick[:, 0]] = True
    for b in m.cells:
        got = _selection_jit.moved_cells(b.data, is_rem, remap)
        ref = ref_selection.moved_cells(b.data, is_rem, remap)
        assert got.dtype == np.int64 and np.array_equal(got, ref)
        assert 0 < len(ref) < is_rem[b.data].any(axis=1).sum()  # both kinds of touched cells


def test_prune_candidates_unchanged_on_chords():
    from metriccoarsen.volume.analysis import analyse

    m = structured_hybrid(3000, dim=3)
    a = analyse(m)
    lay = S.structured_layers(m, a.layer, wake=a.wake_layer)
    c = S.chord_candidates(m, lay, a.directions[:, :, 0], anisotropic=a.anisotropic)
    p = S.prune_candidates(m, c, min_quality=0.0)
    assert 0 < len(p.remove) <= len(c.remove)
