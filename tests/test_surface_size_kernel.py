"""The compiled surface size tensor (``_metric_jit.surface_size_tensors``) against
its numpy reference (``reference.metric.surface_size_tensor``): same values, bit
for bit, on random triangle and quad surfaces (non-planar quads, degenerate
cells) and through the whole analysis of a surface mesh."""

import numpy as np
import pytest

from metriccoarsen import HybridMesh
from metriccoarsen.volume import _metric_jit
from metriccoarsen.model import cells as C
from metriccoarsen.volume import metric as Mt
from metriccoarsen.volume.analysis import analyse
from reference import metric as ref_metric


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
