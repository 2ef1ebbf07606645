"""Fast paths of the analysis (second batch) against their reference forms,
bit for bit: the fused 2D point means, the metric-free cell passes of
``point_classes``."""

import numpy as np
import pytest

from metriccoarsen.volume import _metric_jit
from metriccoarsen.volume import _selection_jit
from metriccoarsen.volume import metric as Mt
from metriccoarsen.volume.analysis import _metric_sizes, analyse, point_classes
from metriccoarsen.volume.default_mesh import structured_hybrid
from metriccoarsen.model.mesh import HybridMesh
from reference import metric as ref_metric
from reference import selection as ref_selection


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
