"""Compiled paths of the collapse mechanism give the same answers as the numpy
paths they replace (the engine switches to them on large inputs only), the
row-id kernel among them."""

import numpy as np
import pytest

from metriccoarsen.model import topology as T
from metriccoarsen.volume import collapse as CO

from builders import quad_lattice


def _pairs(rng, nG, n_cells, Q):
    cg = rng.integers(0, nG, Q)
    extra = rng.integers(0, Q, int(rng.integers(0, 2 * Q + 1)))
    pq = np.sort(np.r_[np.arange(Q), extra])  # every candidate has a star cell
    pc = rng.integers(0, n_cells, len(pq))
    return cg, pq, pc


@pytest.mark.parametrize("seed", range(6))
def test_greedy_groups_matches_luby_rounds(seed):
    from metriccoarsen.volume._collapse_jit import greedy_groups

    rng = np.random.default_rng(seed)
    for _ in range(40):
        nG, n_cells, Q = int(rng.integers(1, 300)), int(rng.integers(1, 150)), int(rng.integers(1, 400))
        cg, pq, pc = _pairs(rng, nG, n_cells, Q)
        grank = rng.permutation(nG).astype(np.int64)
        ref = CO._independent_groups(nG, grank, pq, pc, cg, n_cells)  # below the kernel threshold
        got = greedy_groups(nG, grank, pq, pc, cg, n_cells, 64)
        assert got.dtype == bool and got.shape == (nG,)
        assert np.array_equal(got, ref)
        # an independent set: no two selected groups share a star cell
        g = cg[pq]
        s = got[g]
        per_cell = np.unique(np.c_[pc[s], g[s]], axis=0)[:, 0]
        assert len(per_cell) == len(np.unique(per_cell))


def test_greedy_groups_iteration_cap():
    """A chain of 200 groups whose ranks rise along it: the rounds decide one
    group per iteration from the top and block the next, so the 64-iteration
    cap leaves the tail undecided: 64 selected, every other one of the top
    128, in the kernel as in the rounds."""
    from metriccoarsen.volume._collapse_jit import greedy_groups

    n = 200
    cg = np.arange(n)
    pq = np.repeat(np.arange(n), 2)
    pc = (np.arange(n)[:, None] + np.array([0, 1])).ravel()  # group i on cells i and i + 1
    for grank in (np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64)[::-1].copy()):
        ref = CO._independent_groups(n, grank, pq, pc, cg, n + 1)
        got = greedy_groups(n, grank, pq, pc, cg, n + 1, 64)
        assert np.array_equal(got, ref)
        top = np.argsort(-grank)[:128]
        assert got.sum() == 64 and got[top[::2]].all()
    # no cap reached: ranks alternating high/low select every local maximum at once
    grank = np.where(np.arange(n) % 2 == 0, np.arange(n) + n, np.arange(n)).astype(np.int64)
    grank = np.argsort(np.argsort(grank)).astype(np.int64)
    got = greedy_groups(n, grank, pq, pc, cg, n + 1, 64)
    assert np.array_equal(got, CO._independent_groups(n, grank, pq, pc, cg, n + 1))
    assert got.sum() == n // 2 and got[::2].all()


@pytest.mark.parametrize("cell_type", ["tetra", "pyramid", "wedge", "hexahedron"])
def test_geometry_kernel_bitwise_equal(cell_type):
    """The compiled inverted / scaled-Jacobian kernel gives the numpy path's
    values bit for bit, on valid cells (a perturbed reference cell) and on
    random, mostly inverted ones, for both orientations."""
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume._collapse_jit import inverted_and_sj_3d

    rng = np.random.default_rng(3)
    ref = {"tetra": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
           "pyramid": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]],
           "wedge": [[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1]],
           "hexahedron": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                          [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]}[cell_type]
    k = C.NUM_NODES[cell_type]
    n = 3000
    valid = (np.asarray(ref, float)[None] * rng.uniform(0.01, 10, (n, 1, 3))
             + rng.normal(scale=0.05, size=(n, k, 3)) + rng.normal(size=(n, 1, 3)))
    rand = rng.normal(size=(n, k, 3))
    pts = np.concatenate([valid, rand]).reshape(-1, 3)
    pts[: 10 * k] = 0.0  # fully degenerate cells (signed zeros)
    pts[10 * k] = np.nan
    conn = np.arange(len(pts)).reshape(-1, k)
    conn[20:40, 1] = conn[20:40, 0]  # a repeated node
    faces = () if cell_type == "tetra" else C.FACES[cell_type]
    for orient in (1.0, -1.0):
        inv0, sj0 = CO._inverted_and_sj_3d(pts, cell_type, conn, orient)
        inv1, sj1 = inverted_and_sj_3d(pts, conn, C.CORNERS[cell_type], faces, orient)
        assert np.array_equal(inv0, inv1)
        assert np.array_equal(sj0.view(np.int64), sj1.view(np.int64))
    # the perturbed reference cells are valid with orientation +1, random cells often not
    inv_pos, _ = inverted_and_sj_3d(pts, conn, C.CORNERS[cell_type], faces, 1.0)
    assert inv_pos[40:n].mean() < 0.05 and inv_pos[n:].mean() > 0.4
    # _inverted_and_sj: above the threshold (kernel) as below it (numpy)
    assert len(conn) >= CO._GEOM_KERNEL_MIN_CELLS > 100
    big = CO._inverted_and_sj(pts, cell_type, conn, 1.0)
    small = CO._inverted_and_sj(pts, cell_type, conn[:100], 1.0)
    assert np.array_equal(big[0][:100], small[0])
    assert np.array_equal(big[1][:100].view(np.int64), small[1].view(np.int64))  # NaN included


@pytest.mark.parametrize("cell_type", ["line", "triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron"])
def test_apply_table_kernel_matches_numpy(monkeypatch, cell_type):
    """The compiled transition pass gives the numpy lookup's kinds, types and
    nodes, for merges along edges, across the cell and onto outside points."""
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume.transitions import TYPE_CODE

    rng = np.random.default_rng(7)
    k = C.NUM_NODES[cell_type]
    n, W, N = 5000, 8, 8 * 5000
    conn = np.full((n, W), N, np.int64)
    conn[:, :k] = rng.permutation(N)[: n * k].reshape(n, k)
    ctype = np.full(n, TYPE_CODE[cell_type], np.int8)
    remap = np.arange(N + 1, dtype=np.int64)
    # merge 0..3 random local node pairs per cell (edges or not), or move onto an outside point
    for _ in range(3):
        pick = rng.random(n) < 0.5
        a, b = rng.integers(0, k, n), rng.integers(0, k, n)
        rows = np.flatnonzero(pick)
        remap[conn[rows, a[rows]]] = remap[conn[rows, b[rows]]]
    rows = rng.permutation(n)[: n - 7]
    out = {}
    for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
        monkeypatch.setattr(CO, "_TABLE_KERNEL_MIN_ROWS", thr)
        c2, t2 = conn.copy(), ctype.copy()
        kind = np.full(len(rows), -1, np.int8)
        CO._apply_table(c2, t2, rows, remap, kind, N)
        out[path] = (c2, t2, kind)
    for x, y in zip(out["numpy"], out["kernel"]):
        assert x.dtype == y.dtype and np.array_equal(x, y)
    assert len(np.unique(out["kernel"][2])) >= 2


@pytest.mark.parametrize("cell_type", ["triangle", "quad"])
def test_geometry_kernel_2d_bitwise_equal(cell_type):
    """The compiled planar inverted / scaled-Jacobian kernel gives the numpy
    path's values bit for bit: valid, random, degenerate (repeated points) and
    NaN cells, both orientations."""
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume._collapse_jit import inverted_and_sj_2d

    rng = np.random.default_rng(5)
    k = C.NUM_NODES[cell_type]
    n = 6000
    pts = rng.normal(size=(n * k, 2))
    pts[: 10 * k] = 0.0  # fully degenerate cells
    pts[10 * k] = np.nan
    conn = np.arange(len(pts)).reshape(-1, k)
    conn[20:40, 1] = conn[20:40, 0]  # a repeated node
    for orient in (1.0, -1.0):
        inv0, sj0 = CO._inverted_and_sj_2d(pts, cell_type, conn, orient)
        inv1, sj1 = inverted_and_sj_2d(pts, conn, C.CORNERS[cell_type], cell_type == "triangle", orient)
        assert np.array_equal(inv0, inv1)
        assert np.array_equal(sj0.view(np.int64), sj1.view(np.int64))
    assert len(conn) >= CO._GEOM_KERNEL_MIN_CELLS
    big = CO._inverted_and_sj(pts, cell_type, conn, 1.0)  # through the kernel
    ref = CO._inverted_and_sj_2d(pts, cell_type, conn, 1.0)
    assert np.array_equal(big[0], ref[0]) and np.array_equal(big[1].view(np.int64), ref[1].view(np.int64))


@pytest.mark.parametrize("seed", range(3))
def test_rank_order_is_the_lexsort(seed):
    """Group ranks: one argsort when the priorities are distinct, the lexsort
    (priority, hash of the first candidate) otherwise; the same order."""
    rng = np.random.default_rng(seed)
    n = 5000
    first = rng.permutation(3 * n)[:n].astype(np.int64)
    for pri in (rng.random(n), rng.integers(0, 50, n).astype(float), np.zeros(n),
                np.where(rng.random(n) < 0.5, -0.0, 0.0), rng.random(1), np.zeros(0)):
        f = first[: len(pri)]
        ref = np.lexsort((CO._splitmix64(f), pri))
        assert np.array_equal(CO._rank_order(pri, f), ref)


def _star_state(rng, n_cells=3000, N=2000):
    from metriccoarsen.volume.transitions import TYPE_CODE

    st = CO._State.__new__(CO._State)
    conn = np.full((n_cells, 4), N, np.int64)
    quad = rng.random(n_cells) < 0.6
    conn[:, :3] = rng.integers(0, N, (n_cells, 3))
    conn[quad, 3] = rng.integers(0, N, int(quad.sum()))
    st.conn = conn
    st.ctype = np.where(quad, TYPE_CODE["quad"], TYPE_CODE["triangle"]).astype(np.int8)
    st.alive = rng.random(n_cells) < 0.9
    import scipy.sparse as sp

    rows = np.repeat(np.arange(n_cells), 4)
    cols = conn.ravel()
    ok = cols < N
    A = sp.csr_matrix((np.ones(int(ok.sum())), (cols[ok], rows[ok])), shape=(N, n_cells))
    return st, A.indptr.astype(np.int64), A.indices.astype(np.int64), N


def test_star_pairs_and_live_pairs_kernels_match_numpy():
    from metriccoarsen.volume._collapse_jit import live_pairs, star_pairs

    rng = np.random.default_rng(3)
    st, indptr, indices, N = _star_state(rng)
    q = 6000
    u = rng.integers(0, N, q)
    v = np.where(rng.random(q) < 0.7, st.conn[rng.integers(0, len(st.conn), q), 1], rng.integers(0, N, q))
    pc, which, edge = CO._star_pairs_np(indptr, indices, st, u, v)
    he = np.bincount(which[edge], minlength=q) > 0
    for it in (np.int64, np.int32):  # the CSR's own int32 arrays are taken as they are
        got = star_pairs(indptr.astype(it), indices.astype(it), st.alive, st.conn, st.ctype, CO._ADJ, u, v)
        for x, y in zip((pc, which, edge, he), got):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        got = star_pairs(indptr.astype(it), indices.astype(it), st.alive, st.conn, st.ctype, CO._ADJ, u, v,
                         need_edge=False)
        for x, y in zip((pc, which, he), got[:2] + got[3:]):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        assert len(got[2]) == 0
    assert he.any() and not he.all()
    live = rng.random(q) < 0.8
    gci = rng.integers(0, 1000, q)
    keepc = live[which]
    ref = (pc[keepc], (np.cumsum(live) - 1)[which[keepc]], gci[which[keepc]])
    for x, y in zip(ref, live_pairs(pc, which, live, gci)):
        assert x.dtype == y.dtype and np.array_equal(x, y)


def test_compact_blocks_kernel_matches_numpy(monkeypatch):
    rng = np.random.default_rng(5)
    st, _, _, N = _star_state(rng, n_cells=9000)
    zone = rng.integers(0, 3, len(st.conn))
    coarse_ext = np.append(np.cumsum(rng.random(N) < 0.7) - 1, -1)
    out = {}
    for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
        monkeypatch.setattr(CO, "_TABLE_KERNEL_MIN_ROWS", thr)
        out[path] = CO._compact_blocks(st.conn, st.ctype, st.alive, zone, coarse_ext)
    (b0, z0, r0), (b1, z1, r1) = out["numpy"], out["kernel"]
    assert [b.type for b in b0] == [b.type for b in b1] == ["triangle", "quad"]
    for x, y in zip([b.data for b in b0] + z0 + r0, [b.data for b in b1] + z1 + r1):
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)


def _perturbed_grid_2d(n, seed):
    """n x n quads, 40% split into triangles, interior points jittered (so
    collapses fail for every reason), boundary lines in one zone."""
    from metriccoarsen.model.mesh import HybridMesh

    rng = np.random.default_rng(seed)
    pts, idx, q = quad_lattice(np.arange(n + 1.0), np.arange(n + 1.0))
    split = rng.random(len(q)) < 0.4
    tris = np.r_[q[split][:, [0, 1, 2]], q[split][:, [0, 2, 3]]]
    inner = np.ones(idx.shape, bool)
    inner[[0, -1], :] = inner[:, [0, -1]] = False
    pts[inner.ravel()] += rng.uniform(-0.35, 0.35, (int(inner.sum()), 2))
    ring = np.r_[idx[:-1, 0], idx[-1, :-1], idx[:0:-1, -1], idx[0, :0:-1]]
    lines = np.c_[ring, np.roll(ring, -1)]
    return HybridMesh(points=pts, cells=[("triangle", tris), ("quad", q[~split])], facets=[("line", lines)])


def test_face_check_2d_matches_generic_pass(monkeypatch):
    """The 2D face pass gives the generic pass's reasons and deferrals on the
    calls of real 2D collapses (single candidates and groups of several), and
    the whole collapse equals the numpy reference formulation."""
    from metriccoarsen.volume import _collapse_jit as K
    from metriccoarsen.model import geometry as G
    from metriccoarsen.model import topology as T

    calls = []
    orig = K.face_check

    def spy(*a):
        calls.append([x.copy() if isinstance(x, np.ndarray) else x for x in a])
        return orig(*a)

    monkeypatch.setattr(K, "face_check", spy)
    from metriccoarsen.model.mesh import HybridMesh

    # a third triangle on edge 0-1 (point 4 -> 0), a duplicate triangle (2 -> 3)
    small = [
        (HybridMesh(points=np.array([[0, 0], [1, 0], [0.5, 1], [0.5, -1], [-1, 1.2], [1.5, 1.5], [-1.5, 0]]),
                    cells=[("triangle", np.array([[0, 1, 2], [1, 0, 3], [4, 1, 5], [4, 0, 6]]))]), [4], [0]),
        (HybridMesh(points=np.array([[0, 0], [1, 0], [0.5, 1], [0.5, -1], [2, 0]]),
                    cells=[("triangle", np.array([[0, 1, 2], [1, 0, 3], [2, 3, 4]]))]), [2], [3]),
    ]
    failed = 0
    for seed in range(4 + len(small)):
        if seed < 4:
            m = _perturbed_grid_2d(40, seed)
            rng = np.random.default_rng(seed)
            e = T.edges(m)
            pick = e[rng.random(len(e)) < 0.35]
            pick = np.where((rng.random(len(pick)) < 0.5)[:, None], pick[:, ::-1], pick)
        else:
            m, r_, k_ = small[seed - 4]
            m = m.replace(cells=[("triangle", np.where((G.signed_measure(m.points, "triangle", m.cells[0].data)
                                                       < 0)[:, None], m.cells[0].data[:, [0, 2, 1]],
                                                      m.cells[0].data))])
            pick = np.c_[r_, k_]
        group = rng.integers(0, max(len(pick) // 2, 1), len(pick))  # groups of about two candidates
        pri = rng.random(len(pick))
        calls.clear()
        res = {}
        for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
            for name in ("_CHECK_KERNEL_MIN_CELLS", "_TABLE_KERNEL_MIN_ROWS", "_GEOM_KERNEL_MIN_CELLS",
                         "_KERNEL_MIN_ROWS"):
                monkeypatch.setattr(CO, name, thr)
            # no per-point boundary rule: the face checks see boundary points pulled inside
            res[path] = CO.collapse(m, pick[:, 0], pick[:, 1], group=group, priority=pri, check_boundary=False)
        a, b = res["numpy"], res["kernel"]
        assert np.array_equal(a.reason, b.reason) and a.rounds == b.rounds
        assert np.array_equal(a.mesh.points, b.mesh.points)
        for x, y in zip(a.mesh.cells, b.mesh.cells):
            assert x.type == y.type and np.array_equal(x.data, y.data)
        assert len(set(a.reason.tolist())) >= (4 if seed < 4 else 1)
        assert calls
        generic = K._face_check_kernel
        FT = K._face_tables()
        for c in calls:
            (N, dim, oc, ot, oo, opn, newrow, nc, nt, no, rc, rt, fc, ft, fo, inP, moved, remap,
             final, defer, r_nm, r_bnd) = c
            assert dim == 2
            f1, d1 = final.copy(), defer.copy()
            orig(N, dim, oc, ot, oo, opn, newrow, nc, nt, no, rc, rt, fc, ft, fo, inP, moved, remap, f1, d1, r_nm, r_bnd)
            f2, d2 = final.copy(), defer.copy()
            i64 = lambda x: np.ascontiguousarray(x, np.int64)  # noqa: E731
            generic(N, dim, *FT, i64(oc), i64(ot), i64(oo), opn, i64(newrow), i64(nc), i64(nt), i64(no), i64(rc),
                    i64(rt), i64(fc), i64(ft), i64(fo), inP, moved, i64(remap), f2, d2, r_nm, r_bnd)
            assert np.array_equal(f1, f2) and np.array_equal(d1, d2)
            failed += int(((f1 >= 0) & (final < 0)).sum())
    assert failed > 0  # some face-check failures were compared


def test_rest_kernel_matches_numpy(monkeypatch):
    """The neighbourhood without the changed and the dead cells, compiled and numpy."""
    rng = np.random.default_rng(11)
    st, indptr, indices, N = _star_state(rng, n_cells=6000)
    st.N = N
    st.cur = np.arange(N + 1)
    rm = rng.permutation(N)[:300]
    st.cur[rm] = rng.integers(0, N, 300)
    st.removed_ids = np.sort(rm).astype(np.int64)
    old = st.conn[rng.permutation(len(st.conn))[:5000]]
    A = np.sort(rng.permutation(len(st.conn))[:2500])
    out = {}
    for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
        monkeypatch.setattr(CO, "_CHECK_KERNEL_MIN_CELLS", thr)
        out[path] = CO._rest(st, old, A, indptr, indices)
        out[path + "32"] = CO._rest(st, old, A, indptr.astype(np.int32), indices.astype(np.int32))
    for k in ("numpy32", "kernel", "kernel32"):
        assert out["numpy"].dtype == out[k].dtype and np.array_equal(out["numpy"], out[k])
    assert 0 < len(out["kernel"]) < len(st.conn) - len(A)


def test_star_cells_kernel_matches_numpy(monkeypatch):
    rng = np.random.default_rng(13)
    st, _, _, N = _star_state(rng, n_cells=5000)
    nG = 700
    owner = rng.integers(0, nG, len(st.conn))  # every cell in the star of one group
    pc = rng.integers(0, len(st.conn), 9000)
    pg = owner[pc]
    sel = rng.random(nG) < 0.4
    out = {}
    for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
        monkeypatch.setattr(CO, "_KERNEL_MIN_ROWS", thr)
        out[path] = CO._star_cells(sel, pg, pc, st)
    for x, y in zip(out["numpy"], out["kernel"]):
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)
    assert 0 < len(out["kernel"][1]) < len(st.conn)


@pytest.mark.parametrize("dim", [2, 3])
def test_point_cell_csr_matches_topology(dim):
    from metriccoarsen.model import topology as T
    from metriccoarsen.volume._collapse_jit import point_cell_csr
    from metriccoarsen.volume.default_mesh import structured_hybrid

    m = structured_hybrid(3000, dim=dim)
    st = CO._State(m)
    A = T.point_cells(m)
    indptr, indices = point_cell_csr(st.conn, st.ctype, CO._NN, st.N)
    assert np.array_equal(indptr, A.indptr) and np.array_equal(indices, A.indices)
    assert indices.dtype == np.int32
    # a repeated node in a row counts once (as the summed COO matrix)
    conn = st.conn.copy()
    k = int(CO._NN[st.ctype[0]])
    conn[0, 1] = conn[0, 0]
    ip2, ix2 = point_cell_csr(conn, st.ctype, CO._NN, st.N)
    import scipy.sparse as sp

    rows = [(p, c) for c in range(len(conn)) for p in set(conn[c, : int(CO._NN[st.ctype[c]])].tolist())]
    r, c = np.array(rows).T
    B = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(st.N, len(conn)))
    B.sort_indices()
    assert k >= 2 and np.array_equal(ip2, B.indptr) and np.array_equal(ix2, B.indices)


@pytest.mark.parametrize("cell_type", ["triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron"])
def test_geometry_of_rows_in_place(cell_type):
    """_inverted_and_sj_rows (kernels reading rows of the padded connectivity
    in place) gives the values of _inverted_and_sj on the gathered rows."""
    from metriccoarsen.model import cells as C

    rng = np.random.default_rng(8)
    k = C.NUM_NODES[cell_type]
    d = 3 if C.CELL_DIM[cell_type] == 3 else 2
    n, W = 6000, 8
    pts = rng.normal(size=(n * k, d))
    conn = np.full((n, W), n * k, np.int64)
    conn[:, :k] = rng.permutation(n * k).reshape(n, k)
    rows = np.sort(rng.permutation(n)[: 5000])
    for orient in (1.0, -1.0):
        inv0, sj0 = CO._inverted_and_sj(pts, cell_type, conn[rows, :k], orient)
        for r in (rows, rows[:50]):  # the compiled pass, the numpy one
            inv1, sj1 = CO._inverted_and_sj_rows(pts, cell_type, conn, r, orient)
            assert np.array_equal(inv0[: len(r)], inv1)
            assert np.array_equal(sj0[: len(r)].view(np.int64), sj1.view(np.int64))


def test_id_counts_is_the_bincount():
    from metriccoarsen.volume._collapse_jit import id_counts

    rng = np.random.default_rng(2)
    arrs = [rng.integers(0, 500, (300, 3)), rng.integers(0, 500, (200, 4)), np.zeros((0, 4), np.int64)]
    ref = np.bincount(np.concatenate([a.ravel() for a in arrs]), minlength=600)
    got = id_counts(arrs, 600)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)
    with pytest.raises(ValueError):
        id_counts([np.array([[600]])], 600)


# ------------------------------------------------------------- row ids
def _same_partition(ids, ref):
    """Two id arrays split the rows into the same classes."""
    return len(np.unique(np.c_[ids, ref], axis=0)) == len(np.unique(ref)) == len(np.unique(ids))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_row_ids_kernel_matches_unique_rows(k):
    from metriccoarsen.volume._collapse_jit import row_ids

    rng = np.random.default_rng(k)
    base = np.sort(rng.integers(0, 10**12, (700, k)), axis=1)
    rows = base[rng.integers(0, 700, 5000)]
    ids, nu = row_ids(rows)
    _, inv, _ = T.unique_rows(rows)
    assert nu == len(np.unique(inv))
    assert ids.min() == 0 and ids.max() == nu - 1
    assert _same_partition(ids, inv)
    # numbered by first occurrence
    first = np.unique(ids, return_index=True)[1]
    assert (np.diff(first) > 0).all()


def test_row_ids_kernel_edge_cases():
    from metriccoarsen.volume._collapse_jit import row_ids

    ids, nu = row_ids(np.zeros((0, 3), np.int64))
    assert nu == 0 and len(ids) == 0
    ids, nu = row_ids(np.array([[5, 5, 5]] * 4, np.int32))
    assert nu == 1 and ids.tolist() == [0, 0, 0, 0]
    # rows that differ in the last column only
    r = np.array([[1, 2, 3], [1, 2, 4], [1, 2, 3], [1, 2, 4]])
    ids, nu = row_ids(r)
    assert nu == 2 and ids.tolist() == [0, 1, 0, 1]


@pytest.mark.parametrize("k", [3, 4])
def test_ids_kernel_path_matches_numpy_path(monkeypatch, k):
    from metriccoarsen.volume import collapse as CM

    rng = np.random.default_rng(10 + k)
    base = np.sort(rng.integers(0, 10**9, (400, k)), axis=1)  # no packed key
    rows = base[rng.integers(0, 400, 3000)]
    parts = [rows[:1000], rows[1000:2500], rows[2500:]]
    monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", 1 << 62)
    ref, nu_ref = CM._ids(parts)
    monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", 0)
    got, nu = CM._ids(parts)
    assert nu == nu_ref == 400 or nu == nu_ref
    assert [len(g) for g in got] == [1000, 1500, 500]
    assert _same_partition(np.concatenate(got), np.concatenate(ref))


def test_collapse_same_result_with_kernel_ids(monkeypatch):
    """A 3D sheet collapse gives the same mesh with either _ids path."""
    import metriccoarsen as mc
    from metriccoarsen.volume import collapse as CM
    from metriccoarsen.volume.default_mesh import structured_hybrid

    mesh = structured_hybrid(3000, dim=3)
    out = []
    for thr in (1 << 62, 0):
        monkeypatch.setattr(CM, "_KERNEL_MIN_ROWS", thr)
        res = mc.coarsen(mesh, levels=1)
        out.append(res)
    a, b = out
    assert a.meshes[0].n_cells < mesh.n_cells
    np.testing.assert_array_equal(a.meshes[0].points, b.meshes[0].points)
    assert [x.type for x in a.meshes[0].cells] == [x.type for x in b.meshes[0].cells]
    for x, y in zip(a.meshes[0].cells, b.meshes[0].cells):
        np.testing.assert_array_equal(x.data, y.data)
    np.testing.assert_array_equal(a.fine_to_coarse[0], b.fine_to_coarse[0])
