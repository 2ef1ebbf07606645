"""Metric fields: analytic values on structured grids and regular cells, the
eigenvalue correction, H-shock and the metric-coarsening property test."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from metriccoarsen.volume import metric as Mt
from metriccoarsen.model.errors import ParameterError
from metriccoarsen.model.mesh import HybridMesh
from metriccoarsen.model.topology import boundary_points

from builders import hex_lattice, quad_lattice


def rot2(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def quad_grid(nx, ny, hx, hy, angle=0.0):
    pts, _, q = quad_lattice(np.arange(nx + 1.0) * hx, np.arange(ny + 1.0) * hy)
    return HybridMesh(points=pts @ rot2(angle).T, cells=[("quad", q)])


def hex_grid(n, h, R=np.eye(3)):
    X, _, hexes = hex_lattice(*(np.arange(k + 1.0) * s for k, s in zip(n, h)))
    return HybridMesh(points=X @ R.T, cells=[("hexahedron", hexes)])


def rotation3(seed=0):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("angle", [0.0, 0.7])
def test_quad_grid_point_metric_exact(angle):
    hx, hy = 0.3, 0.01
    m = quad_grid(6, 5, hx, hy, angle)
    M = Mt.point_metric(m)
    R = rot2(angle)
    want = R @ np.diag([1 / hx**2, 1 / hy**2]) @ R.T
    interior = ~boundary_points(m)
    assert interior.sum() == 5 * 4
    np.testing.assert_allclose(M[interior], np.broadcast_to(want, (20, 2, 2)), rtol=1e-10, atol=1e-10 * want.max())
    # all points of a uniform grid have the same metric (every cell is equal)
    np.testing.assert_allclose(M, np.broadcast_to(want, M.shape), rtol=1e-10, atol=1e-10 * want.max())
    h, V = Mt.sizes_directions(M)
    np.testing.assert_allclose(h[0], [hy, hx], rtol=1e-10)
    assert abs(abs(V[0, :, 0] @ R[:, 1]) - 1) < 1e-10  # h_min along the rotated y axis


def test_quad_grid_3d_points_planar_uses_2x2():
    m = quad_grid(3, 3, 0.5, 0.25)
    m3 = HybridMesh(points=np.c_[m.points, np.full(len(m.points), 2.0)], cells=m.cells)
    assert Mt.metric_dim(m3) == 2
    np.testing.assert_allclose(Mt.point_metric(m3), Mt.point_metric(m), rtol=1e-12)


@pytest.mark.parametrize("rot", [False, True])
def test_hex_grid_point_metric_exact(rot):
    h = (0.5, 0.1, 0.02)
    R = rotation3(3) if rot else np.eye(3)
    m = hex_grid((4, 3, 3), h, R)
    M = Mt.point_metric(m)
    want = R @ np.diag(1 / np.array(h) ** 2) @ R.T
    np.testing.assert_allclose(M, np.broadcast_to(want, M.shape), rtol=1e-10, atol=1e-10 * want.max())
    hs, _ = Mt.sizes_directions(M)
    np.testing.assert_allclose(hs[0], sorted(h), rtol=1e-10)


def test_regular_triangle_and_tet_give_identity_over_h2():
    h = 0.37
    tri = np.array([[0, 0], [h, 0], [h / 2, h * np.sqrt(3) / 2]])
    m = HybridMesh(points=tri @ rot2(0.3).T, cells=[("triangle", [[0, 1, 2]])])
    np.testing.assert_allclose(Mt.cell_metric(m)[0], np.eye(2) / h**2, rtol=1e-10)
    np.testing.assert_allclose(Mt.point_metric(m), np.broadcast_to(np.eye(2) / h**2, (3, 2, 2)), rtol=1e-10)
    tet = h / np.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    # orient positively
    if np.linalg.det(tet[1:] - tet[0]) < 0:
        tet = tet[[0, 2, 1, 3]]
    m3 = HybridMesh(points=tet @ rotation3(1).T, cells=[("tetra", [[0, 1, 2, 3]])])
    np.testing.assert_allclose(Mt.cell_metric(m3)[0], np.eye(3) / h**2, rtol=1e-10, atol=1e-10 / h**2)


def test_unit_cells_of_each_type():
    # unit square quad, unit cube hex: I
    sq = HybridMesh(points=[[0, 0], [1, 0], [1, 1], [0, 1]], cells=[("quad", [[0, 1, 2, 3]])])
    np.testing.assert_allclose(Mt.cell_metric(sq)[0], np.eye(2), atol=1e-12)
    cube = hex_grid((1, 1, 1), (1, 1, 1))
    np.testing.assert_allclose(Mt.cell_metric(cube)[0], np.eye(3), atol=1e-12)
    # wedge with equilateral base of side 1 and height 1: all 9 edges of length 1,
    # sum x x^T = 3 * (3/2 I_xy) / ... -> C = 9/3 = 3; base gives 3/2 I_2 per
    # triangle (x2), height edges 3 e_z e_z^T -> sum = diag(3, 3, 3) -> M = I
    b = np.array([[0, 0, 0], [0.5, np.sqrt(3) / 2, 0], [1, 0, 0]])  # clockwise seen from +z
    w = HybridMesh(points=np.r_[b, b + [0, 0, 1]], cells=[("wedge", [[0, 1, 2, 3, 4, 5]])])
    np.testing.assert_allclose(Mt.cell_metric(w)[0], np.eye(3), atol=1e-12)


def test_surface_triangle_tangent_and_normal():
    h = 2.0
    tri = np.array([[0, 0, 0], [h, 0, 0], [h / 2, h * np.sqrt(3) / 2, 0]]) @ rotation3(5).T
    tri[:, 2] += np.array([0, 0.0, 0])
    m = HybridMesh(points=np.r_[tri, [[9, 9, 9]]], cells=[("triangle", [[0, 1, 2]])])
    assert Mt.metric_dim(m) == 3
    np.testing.assert_allclose(Mt.cell_metric(m)[0], np.eye(3) / h**2, rtol=1e-10, atol=1e-12)
    # stretched surface quad: normal eigenvalue = 1 / h_max^2
    q = np.array([[0, 0, 0], [3, 0, 0], [3, 0.1, 0], [0, 0.1, 0]]) @ rotation3(7).T
    mq = HybridMesh(points=np.r_[q, [[5, 5, 5]]], cells=[("quad", [[0, 1, 2, 3]])])
    w = np.linalg.eigvalsh(Mt.cell_metric(mq)[0])
    np.testing.assert_allclose(w, [1 / 9, 1 / 9, 100], rtol=1e-10)


def test_eigen_correction_keeps_thin_size_at_a_corner():
    # two stretched quads with perpendicular thin directions meeting at point 0:
    # the plain average mixes the sizes, the correction keeps h_min = 0.01
    pts = np.array([[0, 0], [1, 0], [1, 0.01], [0, 0.01], [-0.01, 0], [-0.01, 1], [0, 1]], float)
    q = np.array([[0, 1, 2, 3], [4, 0, 6, 5]])
    m = HybridMesh(points=pts, cells=[("quad", q)])
    h_plain, _ = Mt.sizes_directions(Mt.point_metric(m, correct=False))
    h_corr, _ = Mt.sizes_directions(Mt.point_metric(m))
    np.testing.assert_allclose(h_corr[0], [0.01, 1.0], rtol=1e-10)
    assert h_plain[0, 0] > 0.4  # averaging two perpendicular ellipses gives a fat one


def test_sym_eigh_closed_form_matches_numpy():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(200, 2, 2))
    A = A @ np.swapaxes(A, 1, 2) + 1e-3 * np.eye(2)
    w, V = Mt.sym_eigh(A)
    np.testing.assert_allclose(w, np.linalg.eigvalsh(A), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Mt.compose(w, V), A, rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ H-shock
def test_hshock_bounds_the_shock_and_counts():
    # 1D-like strip of quads whose width jumps by 10 in the middle
    xs = np.r_[np.arange(0, 1.0, 0.1), 1 + np.arange(0, 5.01, 1.0)]
    pts = np.c_[np.r_[xs, xs], np.r_[np.zeros_like(xs), np.full_like(xs, 0.1)]]
    n = len(xs)
    q = np.c_[np.arange(n - 1), np.arange(1, n), np.arange(n + 1, 2 * n), np.arange(n, 2 * n - 1)]
    m = HybridMesh(points=pts, cells=[("quad", q)])
    M = Mt.point_metric(m)
    M2, changed = Mt.hshock(m, M, beta=1.5)
    assert changed.any() and changed.sum() < n * 2
    # the shock along every edge is now <= beta
    from metriccoarsen.model.topology import edges

    E = edges(m)
    v = m.points[E[:, 1]] - m.points[E[:, 0]]
    L = np.linalg.norm(v, axis=1)
    v /= L[:, None]
    hP = np.einsum("ei,eij,ej->e", v, M2[E[:, 0]], v) ** -0.5
    hQ = np.einsum("ei,eij,ej->e", v, M2[E[:, 1]], v) ** -0.5
    ll = 0.5 * (L / hP + L / hQ)
    c = np.maximum(hP / hQ, hQ / hP) ** (1 / ll)
    assert c.max() <= 1.5 * (1 + 1e-6)
    # sizes only shrink, stretching ratios are kept
    h1, _ = Mt.sizes_directions(M)
    h2, _ = Mt.sizes_directions(M2)
    assert (h2 <= h1 * (1 + 1e-12)).all()
    np.testing.assert_allclose(h2[:, 1] / h2[:, 0], h1[:, 1] / h1[:, 0], rtol=1e-10)
    # off and a uniform grid: nothing changes
    assert not Mt.hshock(m, M, beta=None)[1].any()
    g = quad_grid(4, 4, 1, 0.1)
    assert not Mt.hshock(g, Mt.point_metric(g), beta=1.2)[1].any()
    with pytest.raises(ParameterError, match="beta"):
        Mt.hshock(m, M, beta=1.0)


# ------------------------------------------------------------------ metric coarsening
def _spd(d, logs, angles):
    h = np.exp(np.asarray(logs[:d], float))
    if d == 2:
        R = rot2(angles[0])
    else:
        a, b, c = angles
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
        Rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
        R = Rz @ Ry @ Rx
    return R @ np.diag(h**-2.0) @ R.T


@settings(max_examples=300, deadline=None)
@given(
    d=st.sampled_from([2, 3]),
    logs=st.lists(st.floats(-5, 4), min_size=3, max_size=3),
    angles=st.lists(st.floats(0, 2 * np.pi), min_size=3, max_size=3),
    cf=st.floats(1.05, 4.0),
)
def test_coarsen_metric_properties(d, logs, angles, cf):
    M = _spd(d, logs, angles)[None]
    h, V = Mt.sizes_directions(M)
    Mc = Mt.coarsen_metric(M, cf=cf)
    hc, Vc = Mt.sizes_directions(Mc)
    h, hc = h[0], hc[0]
    # sizes never decrease, smallest always grows by cf, result ascending
    assert (hc >= h * (1 - 1e-6)).all()
    np.testing.assert_allclose(hc[0], cf * h[0], rtol=1e-6)
    assert (np.diff(hc) >= -1e-6 * hc[1:]).all()
    # exact rule for the largest size: unchanged iff h_d >= updated h_(d-1)
    prev = cf * h[0] if d == 2 else max(h[1], min(cf * h[1], cf * h[0]))
    if h[-1] >= prev * (1 + 1e-5):
        np.testing.assert_allclose(hc[-1], h[-1], rtol=1e-6)
    elif h[-1] < prev * (1 - 1e-5):
        assert hc[-1] > h[-1] * (1 + 1e-7)
    # eigenvectors preserved: the original eigenvectors diagonalise Mc with the
    # new sizes (robust to repeated eigenvalues)
    D = V[0].T @ Mc[0] @ V[0]
    np.testing.assert_allclose(D, np.diag(np.diag(D)), atol=1e-8 * np.abs(D).max())
    np.testing.assert_allclose(np.diag(D) ** -0.5, Mt.coarsen_sizes(h[None], cf)[0], rtol=1e-6)


def test_coarsen_isotropic_and_stretched():
    iso = np.eye(3)[None] / 0.5**2
    np.testing.assert_allclose(Mt.coarsen_metric(iso, cf=2.0), np.eye(3)[None] / 1.0**2, rtol=1e-12)
    h = Mt.coarsen_sizes(np.array([[0.01, 1.0], [0.6, 1.0], [1.0, 1.0]]), 2.0)
    np.testing.assert_allclose(h, [[0.02, 1.0], [1.2, 1.2], [2.0, 2.0]])
    h3 = Mt.coarsen_sizes(np.array([[0.01, 0.015, 1.0]]), 2.0)
    np.testing.assert_allclose(h3, [[0.02, 0.02, 1.0]])
    with pytest.raises(ParameterError, match="cf"):
        Mt.coarsen_metric(iso, cf=0)
