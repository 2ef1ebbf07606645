"""The compiled per-cell kernels of ``metriccoarsen.model._geometry_jit`` give bit for bit
the values of the numpy formulations in ``metriccoarsen.model.geometry`` (corner
determinants, signed measures, the quality pass of ``info``),
for every cell type, on valid, inverted, mirrored, folded and degenerate cells,
and the engine's reports are unchanged by the switch to them."""

import numpy as np
import pytest

from metriccoarsen.model import cells as C
from metriccoarsen.model import geometry as G
from metriccoarsen.volume.default_mesh import structured_hybrid

K = pytest.importorskip("metriccoarsen.model._geometry_jit")

#: a valid reference cell per type (VTK orientation, see metriccoarsen.model.cells)
REF = {
    "triangle": [(0, 0), (1, 0), (0, 1)],
    "quad": [(0, 0), (1, 0), (1, 1), (0, 1)],
    "tetra": [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
    "pyramid": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)],
    "wedge": [(0, 0, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1), (0, 1, 1), (1, 0, 1)],
    "hexahedron": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
}
TYPES = list(REF)


def same(a, b) -> bool:
    """Equal shapes, NaN at the same places, and elsewhere the same bits (signed zeros count)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype == bool:
        return bool(np.array_equal(a, b))
    na, nb = np.isnan(a), np.isnan(b)
    return bool(np.array_equal(na, nb)) and bool(np.array_equal(a[~na].view(np.int64), b[~nb].view(np.int64)))


def random_cells(cell_type, n=6000, seed=0):
    """(points, conn) of n separate cells of one type: the reference cell scaled
    (1e-6 .. 1e6), rotated in 2D, shifted, jittered from nothing up to
    folding; a share mirrored, flattened, with repeated nodes, collapsed to a
    point, or with -0.0 coordinates."""
    rng = np.random.default_rng(seed)
    ref = np.array(REF[cell_type], float)
    k, g = ref.shape
    scale = 10.0 ** rng.uniform(-6, 6, n)
    jitter = rng.choice([0.0, 1e-12, 0.05, 0.3, 0.8], n)
    p = ref[None] + jitter[:, None, None] * rng.standard_normal((n, k, g))
    if g == 2:
        t = rng.uniform(0, 2 * np.pi, n)
        R = np.stack([np.stack([np.cos(t), -np.sin(t)], -1), np.stack([np.sin(t), np.cos(t)], -1)], -2)
        p = np.einsum("nij,nkj->nki", R, p)
    p = p * scale[:, None, None] + rng.uniform(-1, 1, (n, 1, g)) * scale[:, None, None] * rng.choice([0, 1, 1e3], n)[:, None, None]
    kind = rng.integers(0, 8, n)
    p[kind == 1] = p[kind == 1][:, G.MIRROR[cell_type]]  # mirrored
    if g == 3:
        p[kind == 2, :, 2] = 0.0  # flat
    r = np.flatnonzero(kind == 3)  # two nodes on one point
    i, j = rng.integers(0, k, len(r)), rng.integers(0, k, len(r))
    p[r, i] = p[r, j]
    p[kind == 4] = p[kind == 4][:, :1]  # all on one point
    z = p[kind == 5]
    z[z == 0] = -0.0
    z[:, 0] = -0.0  # signed zeros
    p[kind == 5] = z
    p[kind == 6] = np.round(p[kind == 6] / scale[kind == 6, None, None] * 4) / 4  # exact grid: exact zeros
    points = p.reshape(-1, g)
    conn = np.arange(n * k, dtype=np.int64).reshape(n, k)
    # kind 7: shuffled node order (folded / twisted cells)
    s = np.flatnonzero(kind == 7)
    conn[s] = np.take_along_axis(conn[s], np.argsort(rng.random((len(s), k)), axis=1), axis=1)
    return points, conn


def shared_cells(cell_type, seed=1):
    """(points, conn) of cells sharing nodes: random node tuples on a jittered grid."""
    rng = np.random.default_rng(seed)
    g = 2 if C.CELL_DIM[cell_type] == 2 else 3
    points = rng.integers(-3, 4, (800, g)).astype(float) + rng.choice([0.0, 1e-9, 0.3], (800, 1)) * rng.standard_normal((800, g))
    conn = rng.integers(0, len(points), (5000, C.NUM_NODES[cell_type]))
    conn[::50, 1] = conn[::50, 0]  # repeated nodes
    conn[::77] = conn[::77, :1]  # all nodes one
    return points, conn


CASES = [(t, f) for t in TYPES for f in (random_cells, shared_cells)]


@pytest.mark.parametrize("cell_type,make", CASES)
def test_corner_dets(cell_type, make):
    points, conn = make(cell_type)
    ref = G._corner_dets_np(points, cell_type, conn)
    got = K.corner_dets(points, cell_type, conn)
    assert same(got, ref)
    assert same(G.corner_dets(points, cell_type, conn), ref)  # dispatch (>= KERNEL_MIN_CELLS)


@pytest.mark.parametrize("cell_type,make", CASES)
def test_inverted_mask_takes_the_quality_pass_flag(cell_type, make):
    points, conn = make(cell_type)
    assert len(conn) >= G.KERNEL_MIN_CELLS  # the compiled path
    for o in (1.0, -1.0):
        ref = G._cells_quality_np(points, cell_type, conn, o)[0]
        assert ref.any()
        assert np.array_equal(G.inverted_mask(points, cell_type, conn, o), ref)


@pytest.mark.parametrize("cell_type,make", CASES)
def test_signed_measure(cell_type, make):
    points, conn = make(cell_type)
    ref = G._signed_measure_np(points, cell_type, conn)
    assert (ref < 0).any() and (ref == 0).any()
    assert same(K.signed_measure(points, cell_type, conn), ref)
    assert same(G.signed_measure(points, cell_type, conn), ref)


@pytest.mark.parametrize("cell_type,make", CASES)
def test_block_quality_per_cell(cell_type, make):
    points, conn = make(cell_type)
    for o in (1.0, -1.0):
        bad, sj, ar = G._cells_quality_np(points, cell_type, conn, o)
        assert bad.any() and (sj == 0).any() and ((~bad).any() or o < 0)
        inv, sj2, ar2 = K.block_quality(points, cell_type, conn, o, G._quality_scale(cell_type))
        assert same(inv, bad) and same(sj2, sj) and same(ar2, ar)
        assert G._block_quality(points, cell_type, conn, o) == G._block_quality_np(points, cell_type, conn, o)
        # the fused pass: the same quality and the signed measures
        inv, sj2, ar2, vol = K.block_quality(points, cell_type, conn, o, G._quality_scale(cell_type), True)
        assert same(inv, bad) and same(sj2, sj) and same(ar2, ar)
        assert same(vol, G._signed_measure_np(points, cell_type, conn))


@pytest.mark.parametrize("cell_type", TYPES)
def test_block_quality_nan_chunks(cell_type):
    """A NaN coordinate makes its chunk's min / max NaN, which the running min /
    max over chunks skips: the same in both paths."""
    points, conn = random_cells(cell_type, n=5000, seed=3)
    points[conn[[10, 4200], 1]] = np.nan
    for chunk in (1000, 131072):
        for o in (1.0, -1.0):
            a = G._block_quality(points, cell_type, conn, o, chunk)
            b = G._block_quality_np(points, cell_type, conn, o, chunk)
            assert same(np.array(a[1:]), np.array(b[1:])) and a[0] == b[0]
    bad, sj, ar = G._cells_quality_np(points, cell_type, conn, 1.0)
    inv, sj2, ar2 = K.block_quality(points, cell_type, conn, 1.0, G._quality_scale(cell_type))
    assert np.isnan(sj2[10]) and same(inv, bad) and same(sj2, sj) and same(ar2, ar)


def test_small_blocks_stay_numpy():
    points, conn = random_cells("hexahedron", n=100)
    assert G._kernels(points, "hexahedron", conn) is None
    points, conn = random_cells("hexahedron", n=G.KERNEL_MIN_CELLS)
    assert G._kernels(points, "hexahedron", conn) is not None
    assert G._kernels(points[:, :2], "hexahedron", conn) is None  # 3D cells need 3D points
    # out-of-range indices: the kernels stop (None) before reading there and
    # geometry keeps numpy's behaviour: an IndexError, or a negative index
    # counted from the end
    for t in TYPES:
        points, conn = random_cells(t, n=G.KERNEL_MIN_CELLS)
        bad = conn.copy()
        bad[-5, 1] = len(points)
        assert K.signed_measure(points, t, bad) is None and K.corner_dets(points, t, bad) is None
        assert K.block_quality(points, t, bad, 1.0, 1.0) is None
        for f in (G.signed_measure, G.corner_dets):
            with pytest.raises(IndexError):
                f(points, t, bad)
        with pytest.raises(IndexError):
            G._block_quality(points, t, bad, 1.0)
        neg = conn.copy()
        neg[7, 0] = -3
        assert same(G.signed_measure(points, t, neg), G._signed_measure_np(points, t, neg))
        assert G._block_quality(points, t, neg, 1.0) == G._block_quality_np(points, t, neg, 1.0)


def _reference_figures(mesh, orientation):
    q = {}
    for b in mesh.cells:
        q[b.type] = G._block_quality_np(mesh.points, b.type, b.data, orientation if mesh.gdim == 2 else 1.0)
    inv = sum(v[0] for v in q.values())
    msj = min([np.inf] + [v[1] for v in q.values()])
    mar = max([0.0] + [v[2] for v in q.values()])
    tot = float(sum(abs(G._signed_measure_np(mesh.points, b.type, b.data)).sum() for b in mesh.cells if len(b)))
    return {"inverted_cells": inv, "min_scaled_jacobian": msj, "max_aspect_ratio": mar}, tot


def _reference_sums(mesh):
    return tuple((float(v.sum()), float(abs(v).sum()))
                 for v in (G._signed_measure_np(mesh.points, b.type, b.data) for b in mesh.cells if len(b)))


@pytest.mark.parametrize("dim", [2, 3])
def test_quality_pass_keeps_measures(dim):
    """quality_summary of a mesh whose measures are unknown computes them in
    its compiled pass; total_measure and mesh_orientation then reuse them."""
    from metriccoarsen.model.geometry import total_measure

    mesh = structured_hybrid(30000, dim=dim)
    assert G._cached_sums(mesh) is None
    q = G.quality_summary(mesh, orientation=1.0)
    ref = _reference_sums(mesh)
    assert G._cached_sums(mesh) == ref
    assert q == _reference_figures(mesh, 1.0)[0]
    assert total_measure(mesh) == float(sum(a for _, a in ref))
    assert G.mesh_orientation(mesh) == 1.0
    # a small mesh stays in numpy and caches nothing in the quality pass
    small = structured_hybrid(2000, dim=dim)
    G.quality_summary(small, orientation=1.0)
    assert G._cached_sums(small) is None
    assert G.block_measure_sums(small) == _reference_sums(small)


@pytest.mark.parametrize("dim", [2, 3])
def test_mesh_figures_unchanged(dim):
    from metriccoarsen.model.geometry import total_measure

    mesh = structured_hybrid(30000, dim=dim)
    o = G.mesh_orientation(mesh)
    ref_q, ref_tot = _reference_figures(mesh, o)
    q = G.quality_summary(mesh, orientation=o)
    assert q == ref_q
    assert same(np.array([total_measure(mesh)]), np.array([ref_tot]))
    assert total_measure(mesh) == ref_tot  # cached: the same value
    if dim == 2:
        tot = sum(float(G._signed_measure_np(mesh.points, b.type, b.data).sum()) for b in mesh.cells if len(b))
        assert o == (1.0 if tot >= 0 else -1.0)
    # a mirrored copy: flagged and flipped back in both paths
    from metriccoarsen.model.mesh import CellBlock

    b0 = mesh.cells[-1]
    flip = np.zeros(len(b0.data), bool)
    flip[::7] = True
    d = b0.data.copy()
    d[flip] = d[flip][:, G.MIRROR[b0.type]]
    bent = mesh.replace(cells=mesh.cells[:-1] + (CellBlock(b0.type, d),))
    fixed, n = G.reorient_mirrored(bent, o)
    assert n == flip.sum() and np.array_equal(fixed.cells[-1].data, b0.data)
    assert G.quality_summary(bent, orientation=o) == _reference_figures(bent, o)[0]
