"""Batched edge collapse: rejection reasons, compound chords/sheets, random batches."""

import numpy as np
import pytest

from metriccoarsen.volume import collapse as CO
from metriccoarsen.model import geometry as G
from metriccoarsen.model import topology as T
from metriccoarsen.volume.collapse import Reason, collapse
from metriccoarsen.model.errors import ParameterError
from metriccoarsen.model.mesh import HybridMesh, Zone

from builders import quad_lattice, side_zoned


@pytest.fixture(autouse=True, params=["numpy", "kernel"])
def check_path(request, monkeypatch):
    """Every test twice: the duplicate-cell and face checks of collapse._check,
    the transition tables and the cell geometry through numpy (the reference)
    and through the compiled passes."""
    for name in ("_CHECK_KERNEL_MIN_CELLS", "_TABLE_KERNEL_MIN_ROWS", "_GEOM_KERNEL_MIN_CELLS"):
        monkeypatch.setattr(CO, name, 0 if request.param == "kernel" else 1 << 62)
    return request.param


# ----------------------------------------------------------------------------- builders


def grid2d(nx, ny, *, tri_frac=0.0, seed=0, zones=True):
    """Structured nx x ny quad grid, a fraction of the quads split into two
    triangles, with line facets in four boundary zones. Returns (mesh, idx)."""
    pts, idx, q = quad_lattice(np.arange(nx + 1.0), np.arange(ny + 1.0))
    rng = np.random.default_rng(seed)
    split = rng.random(len(q)) < tri_frac
    tris = np.r_[q[split][:, [0, 1, 2]], q[split][:, [0, 2, 3]]]
    cells = [("triangle", tris), ("quad", q[~split])] if split.any() else [("quad", q)]
    if not zones:
        return HybridMesh(points=pts, cells=cells), idx
    return side_zoned(pts, cells, idx), idx


def extrude(m2, nz):
    """Extrude a 2D quad/triangle mesh into hexahedra/wedges, nz layers of height 1,
    with facets: 'bottom', 'top' and the extruded 2D boundary zones."""
    n = m2.n_points
    pts = np.concatenate([np.c_[m2.points, np.full(n, float(k))] for k in range(nz + 1)])
    hexes, wedges = [], []
    for k in range(nz):
        lo, hi = k * n, (k + 1) * n
        q = m2.block("quad")
        t = m2.block("triangle")
        if len(q):
            hexes.append(np.c_[q + lo, q + hi])
        if len(t):
            tt = t[:, [0, 2, 1]]  # VTK wedge: base clockwise seen from the top
            wedges.append(np.c_[tt + lo, tt + hi])
    cells = []
    if wedges:
        cells.append(("wedge", np.concatenate(wedges)))
    if hexes:
        cells.append(("hexahedron", np.concatenate(hexes)))
    zl = [Zone("fluid", "cell", 0), Zone("zmin", "boundary", 1), Zone("zmax", "boundary", 2)]
    fac = {"triangle": ([], []), "quad": ([], [])}
    for t, key in (("triangle", "triangle"), ("quad", "quad")):
        b = m2.block(t)
        if len(b):
            fac[key][0].append(b[:, ::-1])
            fac[key][1].append(np.full(len(b), 1))
            fac[key][0].append(b + nz * n)
            fac[key][1].append(np.full(len(b), 2))
    zid = 3
    for z in m2.zones:
        if z.kind != "boundary":
            continue
        lines = np.concatenate([b.data[fz == z.id] for b, fz in zip(m2.facets, m2.facet_zone)])
        for k in range(nz):
            fac["quad"][0].append(np.c_[lines + k * n, lines[:, ::-1] + (k + 1) * n])
            fac["quad"][1].append(np.full(len(lines), zid))
        zl.append(Zone(z.name, "boundary", zid))
        zid += 1
    facets, fzs = [], []
    for t in ("triangle", "quad"):
        if fac[t][0]:
            facets.append((t, np.concatenate(fac[t][0])))
            fzs.append(np.concatenate(fac[t][1]))
    cz = tuple(np.zeros(len(c[1]), np.int64) for c in cells)
    return HybridMesh(points=pts, cells=cells, facets=facets, cell_zone=cz, facet_zone=tuple(fzs), zones=zl)


def tri_mesh(pts, tris):
    pts = np.asarray(pts, float)
    tris = np.asarray(tris)
    # orient every triangle counter-clockwise
    a = G.signed_measure(pts, "triangle", tris)
    tris = np.where((a < 0)[:, None], tris[:, [0, 2, 1]], tris)
    return HybridMesh(points=pts, cells=[("triangle", tris)])


def check_valid(res, mesh, orient=1.0):
    out = res.mesh
    assert G.quality_summary(out, orientation=orient)["inverted_cells"] == 0
    assert T.nonconforming_faces(out) == 0
    n_c = out.n_points
    assert np.array_equal(res.fine_to_coarse[res.point_parent], np.arange(n_c))
    assert n_c == mesh.n_points - res.n_accepted
    assert (res.accepted == (res.reason == Reason.ACCEPTED)).all()
    # every tagged facet is a boundary face of the result, and every boundary face is tagged
    if mesh.facets:
        fk = T.facet_keys(out)
        bf = T.boundary_faces(out)
        for k, (keys, _) in fk.items():
            b = np.sort(bf[k], axis=1)
            _, _, cnt = T.unique_rows(np.r_[keys, b])
            assert len(keys) == len(b) and (cnt == 2).all()
        for name, info in out.zone_counts().items():
            assert info.get("faces", info.get("cells")) > 0, name
    # total measure unchanged (collapses keep the boundary exactly on a rectangle/box)
    vol_in = sum(G.signed_measure(mesh.points, b.type, b.data).sum() for b in mesh.cells)
    vol_out = sum(G.signed_measure(out.points, b.type, b.data).sum() for b in out.cells)
    return vol_in, vol_out


# ----------------------------------------------------------------------------- compound groups


def test_chord_collapse_removes_one_row_of_quads():
    m, idx = grid2d(8, 6)
    fp = m.fingerprint()
    rem, kp = idx[:, 3], idx[:, 2]  # every normal edge between layers 2 and 3
    res = collapse(m, rem, kp, group=np.zeros(len(rem), int))
    assert res.accepted.all() and res.n_accepted == 9
    assert res.mesh.cell_counts() == {"quad": 8 * 5}
    assert res.mesh.n_points == 9 * 6
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi)
    # the quads of the vanished row are gone, all others survive
    par = res.cell_parent[0]
    row = np.arange(8 * 6).reshape(8, 6)[:, 2]
    assert set(par.tolist()) == set(range(48)) - set(row.tolist())
    # removed points map onto their kept partner
    assert np.array_equal(res.fine_to_coarse[rem], res.fine_to_coarse[kp])
    assert m.fingerprint() == fp
    # the two boundary lines of the chord vanished; the facets of the other lines stretched
    assert res.mesh.facet_counts() == {"line": m.n_facets - 2}


def test_chord_rejected_as_one_group():
    m, idx = grid2d(6, 4)
    rem, kp = idx[:, 2], idx[:, 1]
    prot = np.zeros(m.n_points, bool)
    prot[idx[3, 2]] = True
    res = collapse(m, rem, kp, group=np.zeros(len(rem), int), protect=prot)
    assert not res.accepted.any()
    assert res.reason[3] == Reason.PROTECTED
    assert (res.reason == Reason.PROTECTED).all()  # the whole group carries the reason
    assert res.mesh.n_points == m.n_points


def test_sheet_collapse_on_hex_grid_keeps_hexes():
    m2, _ = grid2d(4, 3)
    m = extrude(m2, 5)
    n2 = m2.n_points
    fp = m.fingerprint()
    rem = np.arange(n2) + 3 * n2  # layer 3 into layer 2
    kp = np.arange(n2) + 2 * n2
    res = collapse(m, rem, kp, group=np.zeros(n2, int))
    assert res.accepted.all()
    assert res.mesh.cell_counts() == {"hexahedron": 12 * 4}
    assert res.mesh.n_points == n2 * 5
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi)
    assert m.fingerprint() == fp


def test_sheet_of_wedges_and_hexes():
    m2, _ = grid2d(4, 4, tri_frac=0.4, seed=3)
    m = extrude(m2, 3)
    n2 = m2.n_points
    res = collapse(m, np.arange(n2) + n2, np.arange(n2), group=np.zeros(n2, int))
    assert res.accepted.all()
    c_in = m.cell_counts()
    assert res.mesh.cell_counts() == {t: c * 2 // 3 for t, c in c_in.items()}
    check_valid(res, m)


# ----------------------------------------------------------------------------- rejection reasons


def test_accepted_single_interior_collapse_quad_to_triangles():
    m, idx = grid2d(4, 4)
    res = collapse(m, [idx[2, 2]], [idx[2, 1]])
    assert res.reason.tolist() == [Reason.ACCEPTED]
    # the two quads on the edge become triangles, the two above stretch
    assert res.mesh.cell_counts() == {"triangle": 2, "quad": 16 - 2}
    check_valid(res, m)


def test_protected():
    m, idx = grid2d(3, 3)
    prot = np.zeros(m.n_points, bool)
    prot[idx[1, 1]] = True
    res = collapse(m, [idx[1, 1], idx[2, 2]], [idx[1, 2], idx[2, 1]], protect=prot)
    assert res.reason.tolist() == [Reason.PROTECTED, Reason.ACCEPTED]


def test_not_an_edge():
    m, idx = grid2d(4, 4)
    res = collapse(m, [idx[1, 1], idx[2, 2], idx[1, 2]], [idx[2, 2], idx[2, 2], idx[3, 3]])
    # a quad diagonal, remove == keep, two points with no common cell
    assert res.reason.tolist() == [Reason.NOT_AN_EDGE] * 3
    assert res.mesh.n_points == m.n_points


def test_inverted_triangle_fan():
    u, v, e, a, b, c = [0, 0], [3, 0], [0.1, 0.1], [0, 1], [-1, 0], [0, -1]
    pts = [u, v, e, a, b, c]
    m = tri_mesh(pts, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5], [0, 5, 1]])
    res = collapse(m, [0], [1])
    assert res.reason.tolist() == [Reason.INVERTED]
    # the other way round is fine: v moves onto the centre... but v is a boundary corner
    res2 = collapse(m, [0], [2])
    assert res2.reason.tolist() == [Reason.ACCEPTED]
    check_valid(res2, m)


def test_low_quality():
    m, idx = grid2d(4, 4)
    # quads -> right isosceles triangles (scaled Jacobian 0.816) and stretched
    # quads with a 45 degree corner (0.707)
    res = collapse(m, [idx[2, 2]], [idx[2, 1]], min_quality=0.75)
    assert res.reason.tolist() == [Reason.LOW_QUALITY]
    res = collapse(m, [idx[2, 2]], [idx[2, 1]], min_quality=0.7)
    assert res.reason.tolist() == [Reason.ACCEPTED]


def test_boundary_point_pulled_inside():
    m, idx = grid2d(4, 4)
    res = collapse(m, [idx[0, 2]], [idx[1, 2]])
    assert res.reason.tolist() == [Reason.BOUNDARY]
    # along its boundary line it is fine, and the facets follow
    res = collapse(m, [idx[0, 2]], [idx[0, 1]])
    assert res.reason.tolist() == [Reason.ACCEPTED]
    assert res.mesh.facet_counts() == {"line": 15}
    assert res.mesh.zone_counts()["left"]["faces"] == 3
    check_valid(res, m)
    # interior point into a boundary point is fine too
    res = collapse(m, [idx[1, 2]], [idx[0, 2]])
    assert res.reason.tolist() == [Reason.ACCEPTED]
    check_valid(res, m)
    # without the boundary rule the pull is topologically legal (the boundary
    # line 0-2 is now the triangle's edge to the inner point): accepted, area lost
    res = collapse(m, [idx[0, 2]], [idx[1, 2]], check_boundary=False)
    assert res.reason.tolist() == [Reason.ACCEPTED]
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi - 1.0)


def test_corner_across_two_zones():
    m, idx = grid2d(4, 4)
    res = collapse(m, [idx[0, 0]], [idx[1, 0]])
    assert res.reason.tolist() == [Reason.BOUNDARY]
    # without the zone rule the corner slides along the bottom (the left zone shrinks)
    res = collapse(m, [idx[0, 0]], [idx[1, 0]], zone_rule=False)
    assert res.reason.tolist() == [Reason.ACCEPTED]
    assert G.quality_summary(res.mesh)["inverted_cells"] == 0


def test_zone_junction_in_3d():
    m2, idx = grid2d(3, 3)
    m = extrude(m2, 3)
    n2 = m2.n_points
    # a point on the vertical edge shared by zones 'left' and 'bottom' (2D corner (0,0))
    # moves along the junction line: allowed; a sheet keeps it legal for hexes
    sheet_r = np.arange(n2) + 2 * n2
    sheet_k = np.arange(n2) + n2
    res = collapse(m, sheet_r, sheet_k, group=np.zeros(n2, int))
    assert res.accepted.all()
    # the same point moved across the 'left' face (off the junction): rejected
    p = idx[0, 0] + 2 * n2
    q = idx[0, 1] + 2 * n2
    res = collapse(m, [p], [q])
    assert res.reason.tolist() == [Reason.BOUNDARY]


def test_single_hex_edge_is_illegal():
    m2, idx = grid2d(3, 3)
    m = extrude(m2, 3)
    n2 = m2.n_points
    res = collapse(m, [idx[1, 1] + n2], [idx[1, 2] + n2])
    assert res.reason.tolist() == [Reason.ILLEGAL_TRANSITION]
    assert res.mesh.fingerprint() == m.fingerprint()


def test_duplicate_cell():
    # two triangles on edge a-b (one each side), u above, v below; u -> v along T3
    a, b, u, v, c = [0, 0], [1, 0], [0.5, 1], [0.5, -1], [2, 0]
    m = tri_mesh([a, b, u, v, c], [[0, 1, 2], [1, 0, 3], [2, 3, 4]])
    res = collapse(m, [2], [3])
    assert res.reason.tolist() == [Reason.DUPLICATE_CELL]


def test_face_shared_by_three_cells():
    # v-w is shared by two triangles; u -> v turns (u, w, r) into a third one on v-w
    v, w, p, q, u, r = [0, 0], [1, 0], [0.5, 1], [0.5, -1], [-1, 1.2], [1.5, 1.5]
    s = [-1.5, 0]
    m = tri_mesh([v, w, p, q, u, r, s], [[0, 1, 2], [1, 0, 3], [4, 1, 5], [4, 0, 6]])
    res = collapse(m, [4], [0], check_boundary=False)
    assert res.reason.tolist() == [Reason.NONMANIFOLD_FACE]


def test_bad_group_and_conflict():
    m, idx = grid2d(5, 5)
    # one point removed twice in a group
    res = collapse(m, [idx[2, 2], idx[2, 2]], [idx[2, 1], idx[2, 3]], group=[0, 0])
    assert res.reason.tolist() == [Reason.BAD_GROUP] * 2
    # two candidates on the same star: with one round only one of them goes
    res = collapse(m, [idx[2, 2], idx[2, 3]], [idx[2, 1], idx[2, 4]], priority=[1.0, 2.0], max_rounds=1)
    assert res.reason.tolist() == [Reason.CONFLICT, Reason.ACCEPTED]
    # a chain u -> v, v -> w: v absorbs nothing before it is removed ... the higher goes
    res = collapse(m, [idx[2, 2], idx[2, 3]], [idx[2, 3], idx[2, 4]], priority=[2.0, 1.0])
    assert res.reason.tolist() == [Reason.ACCEPTED, Reason.CONFLICT]
    check_valid(res, m)


def test_deterministic_and_input_unchanged():
    m, idx = grid2d(10, 10, tri_frac=0.3, seed=1)
    rng = np.random.default_rng(5)
    e = T.edges(m)
    pick = e[rng.choice(len(e), 60, replace=False)]
    fp = m.fingerprint()
    r1 = collapse(m, pick[:, 0], pick[:, 1])
    r2 = collapse(m, pick[:, 0], pick[:, 1])
    assert np.array_equal(r1.reason, r2.reason)
    assert r1.mesh.fingerprint() == r2.mesh.fingerprint()
    assert m.fingerprint() == fp


def test_parameter_errors():
    m, idx = grid2d(2, 2)
    with pytest.raises(ParameterError, match="keep"):
        collapse(m, [0, 1], [1])
    with pytest.raises(ParameterError, match=r"remove\[0\]"):
        collapse(m, [99], [1])
    with pytest.raises(ParameterError, match="protect"):
        collapse(m, [0], [1], protect=np.zeros(3, bool))
    with pytest.raises(ParameterError, match="min_quality"):
        collapse(m, [0], [1], min_quality=2.0)


def test_point_and_cell_data_carried():
    m, idx = grid2d(4, 4)
    m = m.replace(point_data={"x": m.points[:, 0].copy()}, cell_data={"id": (np.arange(16.0),)})
    res = collapse(m, [idx[2, 2]], [idx[2, 1]])
    out = res.mesh
    assert np.array_equal(out.point_data["x"], out.points[:, 0])
    for blk, par, d in zip(out.cells, res.cell_parent, out.cell_data["id"]):
        assert np.array_equal(d, par.astype(float))


# ----------------------------------------------------------------------------- random batches


def random_candidates(m, frac, seed):
    rng = np.random.default_rng(seed)
    e = T.edges(m)
    pick = e[rng.random(len(e)) < frac]
    flip = rng.random(len(pick)) < 0.5
    pick = np.where(flip[:, None], pick[:, ::-1], pick)
    return pick[:, 0], pick[:, 1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_batch_2d(seed):
    m, idx = grid2d(20, 15, tri_frac=0.4, seed=seed)
    fp = m.fingerprint()
    rem, kp = random_candidates(m, 0.2, seed)
    res = collapse(m, rem, kp, priority=np.random.default_rng(seed).random(len(rem)))
    assert res.n_accepted > 20
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi)
    assert m.fingerprint() == fp
    # a second pass on the result, through the maps
    r2, k2 = random_candidates(res.mesh, 0.2, seed + 10)
    res2 = collapse(res.mesh, r2, k2)
    check_valid(res2, res.mesh)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_batch_3d(seed):
    m2, _ = grid2d(6, 5, tri_frac=0.5, seed=seed)
    m = extrude(m2, 4)
    fp = m.fingerprint()
    rem, kp = random_candidates(m, 0.15, seed)
    res = collapse(m, rem, kp)
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi)
    assert m.fingerprint() == fp
    # wedges with a collapsed lateral edge become pyramids / tets: mixed, still valid
    assert res.n_accepted > 0
    reasons = set(res.reason.tolist())
    assert Reason.ILLEGAL_TRANSITION in reasons


def test_random_batch_perturbed_2d():
    m, idx = grid2d(16, 16, tri_frac=0.5, seed=4)
    rng = np.random.default_rng(4)
    inner = ~T.boundary_points(m)
    pts = m.points + np.where(inner[:, None], rng.uniform(-0.3, 0.3, m.points.shape), 0)
    m = m.replace(points=pts)
    rem, kp = random_candidates(m, 0.4, 4)
    res = collapse(m, rem, kp)
    vi, vo = check_valid(res, m)
    assert vo == pytest.approx(vi)
    assert {Reason.ACCEPTED, Reason.CONFLICT} <= set(res.reason.tolist())


def test_row_ids_hash_path_matches_unique_rows():
    from metriccoarsen.volume.collapse import _ids

    rng = np.random.default_rng(0)
    base = np.sort(rng.integers(0, 10**9, (50, 4)), axis=1)  # 4 x 30 bits: no packed key
    rows = base[rng.integers(0, 50, 400)]
    (a, b), nu = _ids([rows[:300], rows[300:]])
    _, inv, _ = T.unique_rows(rows)
    ids = np.r_[a, b]
    assert nu == len(np.unique(inv))
    # same partition of the rows into classes
    pairs = np.unique(np.c_[ids, inv], axis=0)
    assert len(pairs) == nu


@pytest.mark.parametrize("k", [3, 4])
def test_row_ids_hash_collisions_resolved_exactly(monkeypatch, k):
    """Equal hashes of different rows (forced: every row hashes alike, or only
    some do) still give exact, dense ids."""
    from metriccoarsen.volume import collapse as CM

    rng = np.random.default_rng(1)
    base = np.sort(rng.integers(0, 10**9, (60, k)), axis=1)
    rows = base[rng.integers(0, 60, 500)]
    _, inv, _ = T.unique_rows(rows)
    n_distinct = len(np.unique(inv))
    for K in (np.zeros(8, np.uint64), np.r_[np.zeros(k - 1), np.ones(9 - k)].astype(np.uint64)):
        monkeypatch.setattr(CM, "_HASH_K", K)
        (a, b), nu = CM._ids([rows[:123], rows[123:]])
        ids = np.r_[a, b]
        assert nu == n_distinct
        assert set(ids.tolist()) == set(range(nu))
        assert len(np.unique(np.c_[ids, inv], axis=0)) == nu


def _luby_reference(nG, grank, pg, pc, cg, cu, cv, n_cells, n_pts, cap=64):
    """The independent-set rule of collapse() spelled out: every iteration
    re-examines every undecided group (star cells and the points it removes
    and keeps), at most 64 iterations."""
    undec = np.zeros(nG, bool)
    undec[cg] = True
    sel = np.zeros(nG, bool)
    cell_taken = np.zeros(n_cells, bool)
    rem_taken = np.zeros(n_pts, bool)
    keep_taken = np.zeros(n_pts, bool)
    for _ in range(cap):
        pm, cm = undec[pg], undec[cg]
        if not cm.any():
            break
        cellmax = np.full(n_cells, -1, np.int64)
        np.maximum.at(cellmax, pc[pm], grank[pg[pm]])
        remmax = np.full(n_pts, -1, np.int64)
        keepmax = np.full(n_pts, -1, np.int64)
        np.maximum.at(remmax, cu[cm], grank[cg[cm]])
        np.maximum.at(keepmax, cv[cm], grank[cg[cm]])
        lose = np.zeros(nG, bool)
        lose[pg[pm & (cellmax[pc] != grank[pg])]] = True
        r = grank[cg]
        lose[cg[cm & ((keepmax[cu] > r) | (remmax[cv] > r) | (remmax[cu] > r))]] = True
        win = undec & ~lose
        if not win.any():
            break
        sel |= win
        cell_taken[pc[win[pg]]] = True
        rem_taken[cu[win[cg]]] = True
        keep_taken[cv[win[cg]]] = True
        undec &= ~win
        blk = np.zeros(nG, bool)
        blk[pg[undec[pg] & cell_taken[pc]]] = True
        blk[cg[undec[cg] & (keep_taken[cu] | rem_taken[cu] | rem_taken[cv])]] = True
        undec &= ~blk
    return sel


@pytest.mark.parametrize("case", ["random", "chain", "groups"])
def test_independent_set_matches_reference_rule(case):
    """The frontier-based independent set selects exactly the groups of the
    plain rule, including the 64-iteration cap (the 'chain' ranks need more)."""
    from metriccoarsen.volume.collapse import _expand_rows, _independent_groups

    rng = np.random.default_rng(7)
    if case == "chain":
        # a strip of quads, every bottom point towards its right neighbour:
        # each star overlaps the next, so the winners advance one cell per iteration
        m, idx = grid2d(300, 2, tri_frac=0.2, seed=3, zones=False)
        u, v = idx[:-1, 0], idx[1:, 0]
    else:
        m, idx = grid2d(40, 30, tri_frac=0.4, seed=3, zones=False)
        u, v = random_candidates(m, 0.6, 7)
    m_c = len(u)
    if case == "groups":
        gid = rng.integers(0, m_c // 3, m_c)
    else:
        gid = np.arange(m_c)
    # drop what collapse() rejects before (a point removed twice or removed and kept in a group)
    n = m.n_points
    kr, kk = gid * n + u, gid * n + v
    _, first, cnt = np.unique(kr, return_index=True, return_counts=True)
    ok = np.isin(kr, kr[first[cnt == 1]]) & ~np.isin(kr, kk)
    u, v, gid = u[ok], v[ok], gid[ok]
    _, gid = np.unique(gid, return_inverse=True)
    nG = int(gid.max()) + 1
    if case == "chain":
        # ranks growing along x: one winner front moving across the grid
        gx = np.zeros(nG)
        np.maximum.at(gx, gid, m.points[u, 0] * 1000 + m.points[u, 1])
        grank = np.argsort(np.argsort(gx, kind="stable"), kind="stable").astype(np.int64)
    else:
        grank = rng.permutation(nG).astype(np.int64)
    A = T.point_cells(m)
    pos, which = _expand_rows(A.indptr.astype(np.int64), u)
    pc = A.indices[pos].astype(np.int64)
    got = _independent_groups(nG, grank, which, pc, gid, m.n_cells)
    ref = _luby_reference(nG, grank, gid[which], pc, gid, u, v, m.n_cells, n)
    assert got.sum() > 0
    assert np.array_equal(got, ref)
    if case == "chain":
        # the cap matters here: without it more groups would be selected
        uncapped = _luby_reference(nG, grank, gid[which], pc, gid, u, v, m.n_cells, n, cap=10**6)
        assert uncapped.sum() > ref.sum()


@pytest.mark.parametrize("cell_type", ["tetra", "pyramid", "wedge", "hexahedron"])
def test_inverted_and_sj_3d_bitwise_as_geometry(cell_type):
    """The coordinate-wise 3D validity pass gives bit for bit the values of the
    (n, c, 3) definitions in geometry (corner determinants, sub-tet volumes,
    corner edge lengths), on random cells (valid, folded and inverted)."""
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume.collapse import _inverted_and_sj

    ref = {
        "tetra": [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
        "pyramid": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)],
        "wedge": [(0, 0, 0), (0, 1, 0), (1, 0, 0), (0, 0, 1), (0, 1, 1), (1, 0, 1)],
        "hexahedron": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    }[cell_type]
    rng = np.random.default_rng(5)
    n, k = 20000, C.NUM_NODES[cell_type]
    sigma = rng.uniform(0, 0.6, (n, 1, 1))
    pts = (np.array(ref, float)[None] + sigma * rng.standard_normal((n, k, 3))).reshape(-1, 3)
    conn = np.arange(n * k).reshape(n, k)
    cn = C.CORNERS[cell_type]
    p = pts[conn]
    vecs = [p[:, cn[:, j]] - p[:, cn[:, 0]] for j in range(1, 4)]
    d = G.corner_dets(pts, cell_type, conn)
    for orient in (1.0, -1.0):
        inv_ref = (d * orient <= 0).any(axis=1)
        if cell_type != "tetra":
            inv_ref |= (G.sub_tet_volumes(pts, cell_type, conn) <= 0).any(axis=1)
        den = np.ones(d.shape)
        for w in vecs:
            den = den * np.sqrt((w * w).sum(-1))
        sj_ref = d / np.maximum(den, 1e-300)
        if cell_type == "tetra":
            sj_ref = sj_ref * np.sqrt(2.0)
        inv, sj = _inverted_and_sj(pts, cell_type, conn, orient)
        if orient == 1.0:
            assert 0.1 < inv.mean() < 0.9  # valid, folded and inverted cells
        assert np.array_equal(inv, inv_ref)
        assert np.array_equal(sj, sj_ref.min(axis=1))


@pytest.mark.parametrize("cell_type", ["triangle", "quad"])
def test_inverted_and_sj_2d_bitwise(cell_type):
    """The coordinate-wise planar pass equals the (n, c, 2) form bit for bit."""
    from metriccoarsen.model import cells as C
    from metriccoarsen.volume.collapse import _inverted_and_sj

    ref = {"triangle": [(0, 0), (1, 0), (0, 1)], "quad": [(0, 0), (1, 0), (1, 1), (0, 1)]}[cell_type]
    rng = np.random.default_rng(6)
    n, k = 20000, C.NUM_NODES[cell_type]
    sigma = rng.uniform(0, 0.6, (n, 1, 1))
    pts = (np.array(ref, float)[None] + sigma * rng.standard_normal((n, k, 2))).reshape(-1, 2)
    conn = np.arange(n * k).reshape(n, k)
    cn = C.CORNERS[cell_type]
    p = pts[conn]
    vecs = [p[:, cn[:, j]] - p[:, cn[:, 0]] for j in (1, 2)]
    d = vecs[0][..., 0] * vecs[1][..., 1] - vecs[0][..., 1] * vecs[1][..., 0]
    den = np.ones(d.shape)
    for w in vecs:
        den = den * np.sqrt((w * w).sum(-1))
    sj_ref = d / np.maximum(den, 1e-300)
    if cell_type == "triangle":
        sj_ref = sj_ref * (2.0 / np.sqrt(3.0))
    for orient in (1.0, -1.0):
        inv, sj = _inverted_and_sj(pts, cell_type, conn, orient)
        if orient == 1.0:
            assert 0.05 < inv.mean() < 0.95
        assert np.array_equal(inv, (d * orient <= 0).any(axis=1))
        assert np.array_equal(sj, sj_ref.min(axis=1))


def _same_result(a, b):
    """Two CollapseResults are identical (every array, every block)."""
    assert a.rounds == b.rounds
    for k in ("accepted", "reason", "fine_to_coarse", "point_parent"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and np.array_equal(x, y), k
    for k in ("cell_parent", "facet_parent"):
        assert len(getattr(a, k)) == len(getattr(b, k))
        for x, y in zip(getattr(a, k), getattr(b, k)):
            assert np.array_equal(x, y), k
    assert a.mesh.fingerprint() == b.mesh.fingerprint()
    for ba, bb in zip(a.mesh.cells + a.mesh.facets, b.mesh.cells + b.mesh.facets):
        assert ba.type == bb.type and np.array_equal(ba.data, bb.data)


def _random_groups(n, seed, size=3):
    """Random compound groups of 1..size consecutive candidates."""
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.random(n) < 1.0 / size)


@pytest.mark.parametrize("case", ["2d", "2d_perturbed", "2d_groups", "3d", "3d_groups", "3d_perturbed"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_check_kernels_match_numpy(monkeypatch, check_path, case, seed):
    """The compiled duplicate-cell / face checks give the same accepted sets,
    reasons, meshes and parent maps as the numpy formulation, on random
    batches with every kind of rejection (perturbed points, compound groups
    that merge several edges of one cell, wedges and hexahedra)."""
    if check_path == "numpy":
        pytest.skip("one comparison per case")
    rng = np.random.default_rng(seed)
    if case.startswith("2d"):
        m, _ = grid2d(18, 14, tri_frac=0.4, seed=seed)
    else:
        m2, _ = grid2d(6, 5, tri_frac=0.5, seed=seed)
        m = extrude(m2, 4)
    if case.endswith("perturbed"):
        inner = ~T.boundary_points(m)
        m = m.replace(points=m.points + np.where(inner[:, None], rng.uniform(-0.3, 0.3, m.points.shape), 0))
    rem, kp = random_candidates(m, 0.3, seed)
    kw = dict(priority=rng.random(len(rem)))
    if case.endswith("groups"):
        kw["group"] = _random_groups(len(rem), seed)
    out = {}
    for path, thr in (("numpy", 1 << 62), ("kernel", 0)):
        for name in ("_CHECK_KERNEL_MIN_CELLS", "_TABLE_KERNEL_MIN_ROWS", "_GEOM_KERNEL_MIN_CELLS"):
            monkeypatch.setattr(CO, name, thr)
        out[path] = collapse(m.replace(), rem, kp, **kw)
    _same_result(out["numpy"], out["kernel"])
    reasons = set(out["kernel"].reason.tolist())
    assert len(reasons) >= 3
    if not case.endswith("groups"):
        assert Reason.ACCEPTED in reasons
