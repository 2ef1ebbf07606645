"""The fast analysis kernels reproduce the numpy forms bit for bit, and
``point_classes`` equals ``analyse(...).aniso_class``."""

import numpy as np
import pytest
import scipy.sparse as sp


from metriccoarsen.volume import metric as Mt
from metriccoarsen.model import topology as T
from metriccoarsen.volume.analysis import analyse, point_classes
from metriccoarsen.volume.default_mesh import structured_hybrid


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
