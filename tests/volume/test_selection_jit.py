"""The compiled selection paths equal the vectorised numpy forms they replace
(bit for bit: lengths, conflicts, independent sets, targets, chord groups,
structured layers)."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.csgraph import connected_components

from metriccoarsen.volume import selection as S
from metriccoarsen.model import topology as T
from metriccoarsen.volume.analysis import analyse
from metriccoarsen.volume.default_mesh import structured_hybrid


# ------------------------------------------------------------ reference forms
def _ref_metric_edge_length(points, M, e):
    v = points[e[:, 1]] - points[e[:, 0]]
    d = M.shape[1]
    v = v[:, :d]
    la = np.sqrt(np.einsum("ei,eij,ej->e", v, M[e[:, 0]], v))
    lb = np.sqrt(np.einsum("ei,eij,ej->e", v, M[e[:, 1]], v))
    return 0.5 * (la + lb)


def _ref_spacing(n, e, L, beta):
    nn = np.full(n, np.inf)
    np.minimum.at(nn, e[:, 0], L)
    np.minimum.at(nn, e[:, 1], L)
    sp_ = 0.5 * nn
    return L < beta * (sp_[e[:, 0]] + sp_[e[:, 1]])


def _ref_luby(n, edges, priority, *, active, forced):
    state = np.zeros(n, np.int8)
    state[~active] = -1
    state[forced] = 1
    if len(edges) == 0:
        state[state == 0] = 1
        return state == 1
    a, b = edges[:, 0], edges[:, 1]
    A = sp.csr_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
    pr = priority + 1e-12 * np.arange(n) / max(n, 1)
    out = A @ forced.astype(np.float64) > 0
    state[(state == 0) & out] = -1
    for _ in range(200):
        und = state == 0
        if not und.any():
            break
        pu = np.where(und, pr, -np.inf)
        nb = np.full(n, -np.inf)
        np.maximum.at(nb, a, pu[b])
        np.maximum.at(nb, b, pu[a])
        win = und & (pr > nb)
        state[win] = 1
        lose = (A @ win.astype(np.float64)) > 0
        state[(state == 0) & lose] = -1
    state[state == 0] = 1
    return state == 1


def _ref_nearest_target(remove_mask, keep_mask, edges, length, rank=0):
    a = np.r_[edges[:, 0], edges[:, 1]]
    b = np.r_[edges[:, 1], edges[:, 0]]
    L = np.r_[length, length]
    ok = remove_mask[a] & keep_mask[b]
    a, b, L = a[ok], b[ok], L[ok]
    if len(a) == 0:
        z = np.zeros(0, np.int64)
        return z, z
    order = np.lexsort((b, L, a))
    a, b = a[order], b[order]
    start = np.r_[True, a[1:] != a[:-1]]
    idx = np.flatnonzero(start)
    pos = np.arange(len(a)) - np.repeat(idx, np.diff(np.r_[idx, len(a)]))
    sel = pos == rank
    return a[sel].astype(np.int64), b[sel].astype(np.int64)


# ------------------------------------------------------------ meshes
@pytest.fixture(scope="module", params=[2, 3])
def case(request):
    m = structured_hybrid(6000, dim=request.param)
    return m, analyse(m)


def test_metric_edge_length_bit_identical(case):
    m, a = case
    e = T.edges(m)
    for M in (a.metric, a.coarse_metric):
        assert np.array_equal(S.metric_edge_length(m.points, M, e), _ref_metric_edge_length(m.points, M, e))


def test_metric_edge_length_planar_points_with_z():
    rng = np.random.default_rng(1)
    pts = rng.standard_normal((500, 3))
    A = rng.standard_normal((500, 2, 2))
    M = A @ A.transpose(0, 2, 1)
    e = np.sort(rng.integers(0, 500, (3000, 2)), axis=1)
    assert np.array_equal(S.metric_edge_length(pts, M, e), _ref_metric_edge_length(pts, M, e))


def test_spacing_conflicts_bit_identical(case):
    m, a = case
    e = T.edges(m)
    conf, L = S.spacing_conflicts(m, a.coarse_metric, beta=1.5, e=e)
    assert np.array_equal(L, _ref_metric_edge_length(m.points, a.coarse_metric, e))
    assert np.array_equal(conf, _ref_spacing(m.n_points, e, L, 1.5))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_luby_mis_matches_rounds(seed):
    rng = np.random.default_rng(seed)
    n = 3000
    e = rng.integers(0, n, (9000, 2))
    pr = S.hash_priority(n, seed)
    pr[rng.random(n) < 0.1] += 1.0  # priority classes, ties inside
    pr[:50] = 0.25  # exact ties: broken by index
    active = rng.random(n) < 0.9
    forced = active & (rng.random(n) < 0.05)
    got = S.luby_mis(n, e, pr, active=active, forced=forced)
    assert np.array_equal(got, _ref_luby(n, e, pr, active=active, forced=forced))
    assert got.any() and not got.all()


@pytest.mark.parametrize("rank", [0, 1, 2])
def test_nearest_target_matches_lexsort(rank):
    rng = np.random.default_rng(rank)
    n = 2000
    e = rng.integers(0, n, (8000, 2))
    L = rng.integers(0, 5, len(e)).astype(float)  # many ties: broken by the neighbour
    L[:20] = np.nan
    rm = rng.random(n) < 0.5
    km = ~rm | (rng.random(n) < 0.2)
    r, t = S.nearest_target(rm, km, e, L, rank=rank)
    r0, t0 = _ref_nearest_target(rm, km, e, L, rank=rank)
    assert np.array_equal(r, r0) and np.array_equal(t, t0)


def test_boundary_edge_mask_matches_isin(case):
    m, _ = case
    e = T.edges(m)
    got = S.boundary_edge_mask(m, e)
    parts = []
    for b in m.facets:
        k = b.data.shape[1]
        loc = np.c_[np.arange(k), np.roll(np.arange(k), -1)]
        parts.append(b.data if k == 2 else b.data[:, loc].reshape(-1, 2))
    fe = np.sort(np.concatenate(parts), axis=1)
    n = int(max(e.max(), fe.max())) + 1
    assert np.array_equal(got, np.isin(e[:, 0] * n + e[:, 1], fe[:, 0] * n + fe[:, 1]))
    assert got.any()


def _ref_chord_groups(mesh, rem, layer):
    pc = T.point_cells(mesh)[rem]
    share = (pc @ pc.T).tocoo()
    same = layer[rem[share.row]] == layer[rem[share.col]]
    R = len(rem)
    A = sp.csr_matrix((np.ones(int(same.sum())), (share.row[same], share.col[same])), shape=(R, R))
    _, grp = connected_components(A, directed=False)
    return np.unique(grp, return_inverse=True)[1]


def test_chord_groups_match_connected_components(case):
    m, a = case
    rng = np.random.default_rng(3)
    rem = np.flatnonzero(rng.random(m.n_points) < 0.4)
    layer = rng.integers(1, 4, m.n_points)
    assert np.array_equal(S.chord_groups(m, rem, layer), _ref_chord_groups(m, rem, layer))


def _ref_structured_layers(mesh, layer, wake):
    from scipy.sparse.csgraph import shortest_path

    from metriccoarsen.model import cells as C

    layer = np.asarray(layer).copy()
    n = mesh.n_points
    seeds = np.flatnonzero((layer == 1) & ~wake)
    only_struct = np.ones(n, bool)
    parts = []
    for b in mesh.cells:
        if b.type in {"quad", "hexahedron", "wedge"}:
            parts.append(b.data[:, C.EDGES[b.type]].reshape(-1, 2))
        else:
            only_struct[b.data.ravel()] = False
    layered = (layer > 0) & ~wake
    region = layered | (only_struct & ~wake)
    se = np.sort(np.concatenate(parts), axis=1)
    se = se[region[se[:, 0]] & region[se[:, 1]]]
    ae = T.edges(mesh)
    se = np.concatenate([se, ae[layered[ae[:, 0]] & layered[ae[:, 1]]]])
    rows = np.r_[se[:, 0], np.full(len(seeds), n)]
    cols = np.r_[se[:, 1], seeds]
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1))
    d = shortest_path(A, directed=False, unweighted=True, indices=[n])[0][:n]
    reached = np.isfinite(d) & region
    layer[reached] = d[reached].astype(np.int64)
    return layer


def test_structured_layers_match_shortest_path(case):
    m, a = case
    wake = np.asarray(a.wake_layer, bool)
    got = S.structured_layers(m, a.layer, wake=wake)
    assert np.array_equal(got, _ref_structured_layers(m, a.layer, wake))
    assert (got > 0).sum() >= (np.asarray(a.layer) > 0).sum()
    # a layering with holes and wake points
    rng = np.random.default_rng(5)
    lay = np.where(rng.random(m.n_points) < 0.7, np.asarray(a.layer), -1)
    wk = rng.random(m.n_points) < 0.05
    assert np.array_equal(S.structured_layers(m, lay, wake=wk), _ref_structured_layers(m, lay, wk))


# ------------------------------------------------------------ analysis inputs of the selection
def _ref_point_metric_2d(mesh):
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume import metric as Mt

    pts = Mt._coords(mesh)
    G = []
    for b in mesh.cells:
        e = C.EDGES[b.type]
        x = pts[b.data[:, e[:, 1]]] - pts[b.data[:, e[:, 0]]]
        G.append(Mt._outer_sum(x) / (len(e) / b.dim))
    G = np.concatenate(G)
    n, d = G.shape[0], 2
    w, V = Mt.sym_eigh(G)
    w = np.maximum(w, Mt._TINY)
    s = np.sqrt(w)
    half = Mt.compose(s, V)
    A = Mt._mean_matrix(mesh)
    Hm = (A @ half.reshape(n, d * d)).reshape(-1, d, d)
    a, U = Mt.sym_eigh(Hm)
    orphan = ~(np.asarray(A.sum(axis=1)).ravel() > 0)
    h = np.where(orphan[:, None], 1.0, np.maximum(A @ s, np.sqrt(Mt._TINY)))
    if orphan.any():
        U[orphan] = np.eye(d)
    return Mt.compose(h ** -2.0, U), Mt.compose(1.0 / w, V), h, U


def test_point_metric_2d_bit_identical():
    from metriccoarsen.volume import metric as Mt

    m = structured_hybrid(6000, dim=2)
    got = Mt._point_metric_parts(m)
    for g, r in zip(got, _ref_point_metric_2d(m)):
        assert np.array_equal(g, r)


def _ref_hshock_prelude(mesh, M):
    from metriccoarsen.volume import metric as Mt

    E = T.edges(mesh)
    pts = Mt._coords(mesh)
    x = pts[E[:, 1]] - pts[E[:, 0]]
    L = np.sqrt(np.einsum("ei,ei->e", x, x))
    v = x / L[:, None]
    d = v.shape[1]
    qP = np.zeros(len(E))
    qQ = np.zeros(len(E))
    for i in range(d):
        for j in range(i, d):
            w = v[:, i] * v[:, j] * (1.0 if i == j else 2.0)
            qP += M[E[:, 0], i, j] * w
            qQ += M[E[:, 1], i, j] * w
    return L, qP, qQ


@pytest.mark.parametrize("dim", [2, 3])
def test_hshock_edge_parts_bit_identical(dim):
    from metriccoarsen.volume import _metric_jit
    from metriccoarsen.volume import metric as Mt

    m = structured_hybrid(6000, dim=dim)
    M = Mt.point_metric(m)
    got = _metric_jit.edge_length_forms(Mt._coords(m), np.ascontiguousarray(M), T.edges(m))
    for g, r in zip(got, _ref_hshock_prelude(m, M)):
        assert np.array_equal(g, r)


# ------------------------------------------------------------ smoothing weights
def test_smoothing_weight_matrix_is_the_coo_matrix():
    from metriccoarsen.volume import smoothing as SM

    m = structured_hybrid(6000, dim=2)
    e = T.edges(m)
    w = np.random.default_rng(0).random(len(e)) + 0.1
    n = m.n_points
    W = SM._weight_matrix(e, w, n)
    R = sp.csr_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    assert np.array_equal(W.indptr, R.indptr) and np.array_equal(W.indices, R.indices)
    assert np.array_equal(W.data, R.data)
    assert np.array_equal(np.asarray(W.sum(axis=1)).ravel(), np.asarray(R.sum(axis=1)).ravel())
    assert np.array_equal(W @ m.points, R @ m.points)
    # a degenerate edge goes through the COO build
    e2 = np.r_[e, [[5, 5]]]
    w2 = np.r_[w, 2.0]
    W2 = SM._weight_matrix(e2, w2, n)
    R2 = sp.csr_matrix((np.r_[w2, w2], (np.r_[e2[:, 0], e2[:, 1]], np.r_[e2[:, 1], e2[:, 0]])), shape=(n, n))
    assert np.array_equal(W2.toarray(), R2.toarray())


# ------------------------------------------------------------- candidate pruning
def test_prune_candidates_matches_geometry_reference():
    """prune_candidates drops exactly the candidates whose moved cells fold or
    fall below the floor, computed here with geometry.inverted_mask / scaled_jacobian."""
    from metriccoarsen.model import geometry as G
    from metriccoarsen.volume import selection as S
    from metriccoarsen.volume.default_mesh import naca0012

    mesh = naca0012()
    e = T.edges(mesh)
    rng = np.random.default_rng(3)
    pick = rng.choice(len(e), 400, replace=False)
    rem, kp = e[pick, 0], e[pick, 1]
    c = S.Candidates(rem, kp, np.arange(len(rem)), np.ones(len(rem)), np.ones(len(rem), np.int8))
    orient = G.mesh_orientation(mesh)
    for mq in (0.0, 0.3):
        got = S.prune_candidates(mesh, c, orientation=orient, min_quality=mq, sweeps=1)
        # reference: one dry run
        remap = np.arange(mesh.n_points)
        remap[rem] = kp
        isr = np.zeros(mesh.n_points, bool)
        isr[rem] = True
        bad = np.zeros(mesh.n_points, bool)
        for b in mesh.cells:
            t = isr[b.data].any(axis=1)
            old = b.data[t]
            new = remap[old]
            s = np.sort(new, axis=1)
            full = (s[:, 1:] != s[:, :-1]).all(axis=1)
            old, new = old[full], new[full]
            inv = G.inverted_mask(mesh.points, b.type, new, orient)
            low = G.scaled_jacobian(mesh.points, b.type, new) * orient < np.minimum(
                mq, G.scaled_jacobian(mesh.points, b.type, old) * orient)
            bad[old[inv | low].ravel()] = True
        exp = ~bad[rem]
        assert 0 < len(got) < len(c) or mq == 0.0
        np.testing.assert_array_equal(got.remove, rem[exp])
        np.testing.assert_array_equal(got.keep, kp[exp])
