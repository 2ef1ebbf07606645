"""Edge-flip pass on triangle surfaces (metriccoarsen.surface._coarsen_flips_jit.improve_by_flips)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import shared_mesh

from metriccoarsen.surface._coarsen_flips_jit import improve_by_flips


# --------------------------------------------------------------------------- helpers


def min_angles(P, T):
    """(F,) float64 smallest angle of each triangle in degrees."""
    a, b, c = P[T[:, 0]], P[T[:, 1]], P[T[:, 2]]

    def ang(u, v, w):
        x, y = v - u, w - u
        return np.degrees(np.arctan2(np.linalg.norm(np.cross(x, y), axis=1), (x * y).sum(1)))

    return np.minimum(np.minimum(ang(a, b, c), ang(b, c, a)), ang(c, a, b))


def normals(P, T):
    return np.cross(P[T[:, 1]] - P[T[:, 0]], P[T[:, 2]] - P[T[:, 0]])


def edge_keys(T, n):
    """(3F,) int64 undirected keys of the half-edges, (3F,) int64 directed keys."""
    h0, h1 = T.ravel(), T[:, [1, 2, 0]].ravel()
    return np.minimum(h0, h1) * n + np.maximum(h0, h1), h0 * n + h1


def border_keys(T, n):
    und, _ = edge_keys(T, n)
    k, c = np.unique(und, return_counts=True)
    return k[c == 1]


def euler(T, n):
    und, _ = edge_keys(T, n)
    return len(np.unique(T)) - len(np.unique(und)) + len(T)


def check_invariants(P, T0, T1, feature_keys=()):
    n = len(P)
    assert T1.shape == T0.shape and T1.dtype == np.int64
    # points are kept: the same point set is used
    np.testing.assert_array_equal(np.unique(T1), np.unique(T0))
    und, dirk = edge_keys(T1, n)
    # no duplicate directed half-edge (consistent orientation, manifold), at most 2 faces per edge
    assert len(np.unique(dirk)) == len(dirk)
    assert np.unique(und, return_counts=True)[1].max() <= 2
    # no degenerate face, no duplicated face
    assert (T1[:, 0] != T1[:, 1]).all() and (T1[:, 1] != T1[:, 2]).all() and (T1[:, 0] != T1[:, 2]).all()
    assert len(np.unique(np.sort(T1, axis=1), axis=0)) == len(T1)
    assert euler(T1, n) == euler(T0, n)
    np.testing.assert_array_equal(border_keys(T1, n), border_keys(T0, n))
    assert np.isin(np.asarray(feature_keys, np.int64), und).all()
    # orientation: each row's normal keeps its sign against the old normal of that row
    assert ((normals(P, T1) * normals(P, T0)).sum(1) > 0).all()
    # the global smallest angle never decreases
    assert min_angles(P, T1).min() >= min_angles(P, T0).min() - 1e-12


def rhombus(h=0.2, z=0.0):
    """Two skinny triangles (a, b, c), (b, a, d) with the long diagonal a-b."""
    P = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, h, z], [0, -h, 0]])
    T = np.array([[0, 1, 2], [1, 0, 3]], np.int64)
    return P, T


def jittered_grid(nx=14, ny=9, seed=3):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float) * 0.35, indexing="ij")
    P = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    inner = ((x > 0) & (x < nx - 1) & (y > 0) & (y < y.max())).ravel()
    P[inner, :2] += rng.uniform(-0.25, 0.25, (inner.sum(), 2)) * [1.0, 0.3]
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    p00 = (i * ny + j).ravel()
    p10, p01, p11 = p00 + ny, p00 + 1, p00 + ny + 1
    flip = rng.random(p00.size) < 0.5
    t1 = np.where(flip[:, None], np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
    t2 = np.where(flip[:, None], np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
    return P, np.concatenate([t1, t2]).astype(np.int64)


def uv_sphere(nlon=48, nlat=12, seed=5):
    th = np.linspace(0, np.pi, nlat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, nlon, endpoint=False)
    T_, F_ = np.meshgrid(th, ph, indexing="ij")
    rng = np.random.default_rng(seed)  # jitter in (theta, phi): quads are not rectangles
    T_ = T_ + rng.uniform(-0.2, 0.2, T_.shape) * (np.pi / nlat)
    F_ = F_ + rng.uniform(-0.3, 0.3, F_.shape) * (2 * np.pi / nlon)
    P = np.concatenate([[[0, 0, 1.0]],
                        np.stack([np.sin(T_) * np.cos(F_), np.sin(T_) * np.sin(F_), np.cos(T_)], -1).reshape(-1, 3),
                        [[0, 0, -1.0]]])
    ring = lambda r, k: 1 + r * nlon + (k % nlon)  # noqa: E731
    k = np.arange(nlon)
    tris = [np.stack([np.zeros(nlon, np.int64), ring(0, k), ring(0, k + 1)], 1)]
    for r in range(nlat - 2):
        tris.append(np.stack([ring(r, k), ring(r + 1, k), ring(r + 1, k + 1)], 1))
        tris.append(np.stack([ring(r, k), ring(r + 1, k + 1), ring(r, k + 1)], 1))
    s = len(P) - 1
    tris.append(np.stack([np.full(nlon, s), ring(nlat - 2, k + 1), ring(nlat - 2, k)], 1))
    T = np.concatenate(tris).astype(np.int64)
    # outward orientation
    assert ((normals(P, T) * P[T].mean(1)).sum(1) > 0).all()
    return P, T


# --------------------------------------------------------------------------- hand-built cases


def test_rhombus_single_flip_analytic():
    h = 0.2
    P, T = rhombus(h)
    T1, nf = improve_by_flips(P, T, np.zeros(0, np.int64))
    assert nf == 1
    np.testing.assert_array_equal(T1, [[2, 0, 3], [3, 1, 2]])  # (c, a, d), (d, b, c)
    und, _ = edge_keys(T1, 4)
    assert 2 * 4 + 3 in und and 0 * 4 + 1 not in und       # diagonal c-d, not a-b
    assert min_angles(P, T).min() == pytest.approx(math.degrees(math.atan(h)), abs=1e-12)
    assert min_angles(P, T1).min() == pytest.approx(math.degrees(2 * math.atan(h)), abs=1e-12)
    assert (normals(P, T1)[:, 2] > 0).all()
    check_invariants(P, T, T1)
    # a second pass has nothing to do; the input array is not modified
    assert improve_by_flips(P, T1, np.zeros(0, np.int64))[1] == 0
    np.testing.assert_array_equal(T, [[0, 1, 2], [1, 0, 3]])


def test_rhombus_other_orientation():
    P, T = rhombus()
    T = T[:, ::-1].copy()  # both faces reversed: still consistent
    T1, nf = improve_by_flips(P, T, [])
    assert nf == 1
    assert ((normals(P, T1)[:, 2]) < 0).all()
    check_invariants(P, T, T1)


def test_feature_key_is_never_flipped():
    P, T = rhombus()
    T1, nf = improve_by_flips(P, T, np.array([0 * 4 + 1], np.int64))
    assert nf == 0
    np.testing.assert_array_equal(T1, T)


def test_min_gain():
    P, T = rhombus(0.2)  # gain of the flip: 2 atan(0.2) - atan(0.2) = 11.31 deg
    assert improve_by_flips(P, T, [], min_gain_deg=11.4)[1] == 0
    assert improve_by_flips(P, T, [], min_gain_deg=11.2)[1] == 1


def test_dihedral_limit():
    h, z = 0.2, 0.05
    P, T = rhombus(h, z)
    n = normals(P, T)
    dih = math.degrees(math.acos(n[0] @ n[1] / np.linalg.norm(n[0]) / np.linalg.norm(n[1])))
    assert dih == pytest.approx(math.degrees(math.atan(z / h)), abs=1e-9)  # 14.04 deg
    T1, nf = improve_by_flips(P, T, [])  # limit 10 deg
    assert nf == 0
    np.testing.assert_array_equal(T1, T)
    assert improve_by_flips(P, T, [], max_dihedral_deg=14.0)[1] == 0
    T2, nf = improve_by_flips(P, T, [], max_dihedral_deg=14.1)  # new normals within 7.3 deg of both
    assert nf == 1
    check_invariants(P, T, T2)


def test_below_deg_only_flips_bad_pairs():
    P, T = rhombus(0.2)  # smallest angle atan(0.2) = 11.31 deg, 22.62 after the flip
    assert improve_by_flips(P, T, [], below_deg=11.3)[1] == 0
    assert improve_by_flips(P, T, [], below_deg=11.4)[1] == 1


def test_max_distance_bounds_the_move_of_the_surface():
    # c and d lifted by z: the diagonals a-b (z = 0) and c-d (z = zc) are zc apart
    h, zc = 0.2, 0.01
    P, T = rhombus(h)
    P = P.copy()
    P[2:, 2] = zc
    assert improve_by_flips(P, T, [], max_dihedral_deg=20.0, max_distance=0.99 * zc)[1] == 0
    T1, nf = improve_by_flips(P, T, [], max_dihedral_deg=20.0, max_distance=1.01 * zc)
    assert nf == 1
    check_invariants(P, T, T1)


def test_no_fold_on_nonconvex_quad():
    # d pulled beyond a: quad a, d, b, c is not convex; the flip would invert a face
    P = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 0.2, 0], [-1.5, -0.05, 0]])
    T = np.array([[0, 1, 2], [1, 0, 3]], np.int64)
    T1, nf = improve_by_flips(P, T, [], max_dihedral_deg=90.0)
    assert nf == 0
    np.testing.assert_array_equal(T1, T)


def test_existing_edge_blocks_flip():
    # closed tetrahedron: flipping a-b would create c-d, which is already an edge
    P = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 0.2, 0], [0, -0.2, 0.6]])
    T = np.array([[0, 1, 2], [1, 0, 3], [0, 2, 3], [1, 3, 2]], np.int64)
    assert ((normals(P, T) * (P[T].mean(1) - P.mean(0))).sum(1) < 0).all()  # consistent (inward)
    # alone, the pair (a, b, c), (b, a, d) would flip with this limit
    assert improve_by_flips(P, T[:2], [], max_dihedral_deg=179.0)[1] == 1
    T1, nf = improve_by_flips(P, T, [], max_dihedral_deg=179.0)
    assert nf == 0
    np.testing.assert_array_equal(T1, T)


def test_nonmanifold_edge_is_never_flipped():
    P, T = rhombus()
    P = np.vstack([P, [[0, 0, 0.3]]])
    T = np.vstack([T, [[0, 1, 4]]])  # third face on a-b
    T1, nf = improve_by_flips(P, T, [], max_dihedral_deg=180.0)
    assert nf == 0
    np.testing.assert_array_equal(T1, T)


def test_jittered_grid_invariants_and_determinism():
    P, T = jittered_grid()
    n = len(P)
    und, _ = edge_keys(T, n)
    rng = np.random.default_rng(0)
    fk = np.unique(rng.choice(np.unique(und), 20, replace=False))
    T1, nf = improve_by_flips(P, T, fk, max_sweeps=100)
    assert nf > 20
    check_invariants(P, T, T1, fk)
    # the border edges are the same rows' edges (never flipped), features kept
    assert min_angles(P, T1).min() > min_angles(P, T).min() + 1.0
    assert (min_angles(P, T1) < 15).sum() < (min_angles(P, T) < 15).sum()
    T2, nf2 = improve_by_flips(P, T, fk, max_sweeps=100)
    assert nf2 == nf
    np.testing.assert_array_equal(T2, T1)
    # converged: a further pass flips nothing; a one-sweep pass flips fewer or equal
    assert improve_by_flips(P, T1, fk)[1] == 0
    assert improve_by_flips(P, T, fk, max_sweeps=1)[1] <= nf
    assert improve_by_flips(P, T, fk, max_sweeps=0) [1] == 0


def test_planar_flips_reach_a_local_max_min_angle():
    # after convergence, no interior non-feature edge can be flipped with a gain
    P, T = jittered_grid(10, 7, seed=11)
    T1, _ = improve_by_flips(P, T, [], max_sweeps=100, min_gain_deg=0.0)
    n = len(P)
    und, _ = edge_keys(T1, n)
    k, c = np.unique(und, return_counts=True)
    for key in k[c == 2]:
        a, b = divmod(int(key), n)
        f = np.flatnonzero((T1 == a).any(1) & (T1 == b).any(1))
        c_, d_ = [int(np.setdiff1d(T1[g], [a, b])[0]) for g in f]
        old = min_angles(P, T1[f]).min()
        new = min_angles(P, np.array([[c_, a, d_], [d_, b, c_]])).min()
        cross = normals(P, np.array([[c_, a, d_], [d_, b, c_]]))[:, 2]
        if (cross > 0).all() or (cross < 0).all():  # convex quad: the flip is legal
            assert new <= old + 1e-9


def test_sphere_closed_surface():
    P, T = uv_sphere()
    T1, nf = improve_by_flips(P, T, [], max_dihedral_deg=20.0)
    assert nf > 0
    check_invariants(P, T, T1)
    assert euler(T1, len(P)) == 2
    assert len(border_keys(T1, len(P))) == 0
    # new faces stay outward
    assert ((normals(P, T1) * P[T1].mean(1)).sum(1) > 0).all()


def test_bad_input():
    P, T = rhombus()
    from metriccoarsen.model.errors import InvalidMeshError, ParameterError

    with pytest.raises(InvalidMeshError, match="triangle 1"):
        improve_by_flips(P, np.array([[0, 1, 2], [1, 0, 7]]), [])
    with pytest.raises(ParameterError, match="max_dihedral_deg"):
        improve_by_flips(P, T, [], max_dihedral_deg=-1.0)
    with pytest.raises(ParameterError, match="below_deg"):
        improve_by_flips(P, T, [], below_deg=0.0)
    with pytest.raises(ParameterError, match="max_distance"):
        improve_by_flips(P, T, [], max_distance=-1.0)


# --------------------------------------------------------------------------- real mesh


def test_bunny_after_coarsening():
    from metriccoarsen import io
    from metriccoarsen.surface import coarsen_surface

    m = io.read(shared_mesh("pmp/bunny.off"))
    res = coarsen_surface(np.asarray(m.points), np.asarray(m.block("triangle")), target_ratio=0.1)
    P, T = res.points, res.faces["triangle"]
    n = len(P)
    fe = np.asarray(res.feature_edges, np.int64)
    fk = np.unique(fe.min(1) * n + fe.max(1))
    T1, nf = improve_by_flips(P, T, fk)
    a0, a1 = min_angles(P, T), min_angles(P, T1)
    assert nf > 100
    check_invariants(P, T, T1, fk)
    # smallest angle: never lower. The worst faces of this mesh are needles (one short edge
    # opposite the smallest angle): no flip inside the 10 deg dihedral limit lifts them.
    assert a1.min() >= a0.min()
    assert (a1 < 10).sum() <= (a0 < 10).sum()
    assert (a1 < 20).sum() < 0.85 * (a0 < 20).sum()
    assert np.percentile(a1, 5) > np.percentile(a0, 5) + 0.5
    assert a1.mean() > a0.mean() + 1.0
