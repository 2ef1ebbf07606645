"""Surface coarsening (metriccoarsen.surface): counts, validity, features, quads, attributes."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import shared_mesh
from metriccoarsen.model.errors import InvalidMeshError, ParameterError
from metriccoarsen.surface import coarsen_surface, normalize_faces
from metriccoarsen.surface._topo import edge_table
from metriccoarsen.surface.quality import flipped_faces, nonmanifold_edges, polygon_edges, triangulate
from builders import icosphere, quad_lattice
from reference.surface_topo import dihedral_feature_edges


def grid(n=30, quads=False):
    xy, _, q = quad_lattice(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1), order="xy")
    x, y = np.ascontiguousarray(xy.T)
    P = np.c_[xy, 0.05 * np.sin(3 * x) * np.cos(2 * y)]
    if quads:
        return P, q
    return P, np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def euler(P, faces):
    e, _ = polygon_edges(faces)
    used = np.unique(np.concatenate([f.ravel() for f in faces.values()]))
    return len(used) - len(e) + sum(len(f) for f in faces.values())


def test_sphere_count_validity_and_genus():
    P, F = icosphere(4)  # 5120 faces
    res = coarsen_surface(P, F, target_ratio=0.2)
    T = res.faces["triangle"]
    assert abs(len(T) - 1024) <= 0.05 * 1024
    assert nonmanifold_edges(res.faces) == 0
    assert euler(res.points, res.faces) == 2
    assert flipped_faces(res.points, res.faces, P, F) == 0
    # points stay on the unit sphere up to the chord sagitta
    r = np.linalg.norm(res.points, axis=1)
    assert np.all(np.abs(r - 1) < 0.05)
    assert res.stats["min_angle_deg"] > 10.0
    # provenance
    assert len(res.fine_to_coarse) == len(P) and res.fine_to_coarse.min() >= 0
    assert len(res.point_parent) == len(res.points)
    assert np.all(np.bincount(res.fine_to_coarse, minlength=len(res.points)) >= 1)


def test_target_faces_absolute_and_input_unchanged():
    P, F = icosphere(3)
    P0, F0 = P.copy(), F.copy()
    res = coarsen_surface(P, F, target_faces=400)
    assert abs(res.stats["faces_after"] - 400) <= 20
    assert np.array_equal(P, P0) and np.array_equal(F, F0)


def test_open_grid_border_points_stay_on_border():
    P, F = grid(30)
    res = coarsen_surface(P, F, target_ratio=0.25)
    n = len(res.points)
    ea, eb, _, cnt, _ = edge_table(res.faces["triangle"], n)
    b = np.zeros(n, bool)
    b[ea[cnt == 1]] = True
    b[eb[cnt == 1]] = True
    q = res.points[b]
    on_side = (np.isclose(q[:, 0], 0) | np.isclose(q[:, 0], 1) | np.isclose(q[:, 1], 0) | np.isclose(q[:, 1], 1))
    assert on_side.all()
    # the four corners survive, exactly
    for cx, cy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        assert np.min(np.linalg.norm(res.points[:, :2] - [cx, cy], axis=1)) < 1e-12
    # the border is still one closed loop of the same length (4)
    e = np.stack([ea[cnt == 1], eb[cnt == 1]], 1)
    assert np.isclose(np.linalg.norm(res.points[e[:, 0], :2] - res.points[e[:, 1], :2], axis=1).sum(), 4.0)
    assert abs(res.stats["faces_after"] - 450) <= 23


def test_cube_sharp_edges_and_corners_kept():
    # a subdivided cube: 12 sharp edges (90 deg), 8 corners
    n = 8
    P, F = grid(n)
    P[:, 2] = 0
    faces, pts = [], []
    R = [np.eye(3), np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]])]
    base = P - [0.5, 0.5, 0]
    off = 0
    for Rm in R:
        for sgn in (1, -1):
            Q = (base + [0, 0, 0.5]) * [1, sgn, sgn] if False else base.copy()
            Q[:, 2] = 0.5
            FF = F.copy() if sgn > 0 else F[:, ::-1].copy()
            Q = Q @ Rm.T * sgn
            pts.append(Q)
            faces.append(FF + off)
            off += len(Q)
    P = np.concatenate(pts)
    F = np.concatenate(faces)
    # weld duplicate points along the cube edges
    key = np.round(P * 1e6).astype(np.int64)
    _, idx, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    P = P[idx]
    F = inv.ravel()[F]
    res = coarsen_surface(P, F, target_ratio=0.2)
    corners = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)])
    d = np.linalg.norm(res.points[None, :, :] - corners[:, None, :], axis=2).min(axis=1)
    assert np.all(d < 1e-12)
    # every point stays on the cube surface, sharp-edge points on the edges
    assert np.all(np.isclose(np.abs(res.points).max(axis=1), 0.5))
    T = res.faces["triangle"]
    ea, eb, _, cnt, fe = edge_table(T, len(res.points))
    sharp = dihedral_feature_edges(res.points, T, fe, cnt, 60.0)
    assert sharp.sum() == len(res.feature_edges)
    # feature edge lengths sum to 12 (cube edges kept as curves)
    L = np.linalg.norm(res.points[ea[sharp]] - res.points[eb[sharp]], axis=1).sum()
    assert np.isclose(L, 12.0)
    assert flipped_faces(res.points, res.faces, P, F) == 0


def test_user_feature_edges_kept():
    P, F = grid(20)
    # a diagonal polyline of user feature edges (like a Blender seam)
    idx = np.arange(21) * 22
    fe = np.stack([idx[:-1], idx[1:]], 1)
    res = coarsen_surface(P, F, target_ratio=0.2, feature_edges=fe)
    q = res.points[np.unique(res.feature_edges)]
    on_diag = np.isclose(q[:, 0], q[:, 1]) | np.isclose(q[:, 0] * (q[:, 0] - 1) * q[:, 1] * (q[:, 1] - 1), 0)
    assert on_diag.all()
    fp = res.points[res.feature_edges]
    diag = np.isclose(fp[:, :, 0], fp[:, :, 1]).all(axis=1)
    assert np.isclose(np.linalg.norm(fp[diag, 0, :2] - fp[diag, 1, :2], axis=1).sum(), 2**0.5)


def test_point_data_mean_over_merged_points():
    P, F = icosphere(3)
    col = np.random.default_rng(0).random((len(P), 3))
    res = coarsen_surface(P, F, target_ratio=0.3, point_data={"color": col, "id": np.arange(len(P))})
    c = res.point_data["color"]
    f2c = res.fine_to_coarse
    expect = np.zeros_like(c)
    np.add.at(expect, f2c, col)
    expect /= np.bincount(f2c, minlength=len(c))[:, None]
    assert np.allclose(c, expect)
    assert res.point_data["id"].dtype == np.arange(3).dtype


def test_quads_grid_stays_quad_dominant():
    P, Q = grid(24, quads=True)
    res = coarsen_surface(P, Q, target_ratio=0.5)
    assert abs(res.stats["faces_after"] - 288) <= 0.05 * 288
    assert res.stats["quad_fraction"] > 0.6
    assert nonmanifold_edges(res.faces) == 0


def test_half_triangulated_grid_keeps_quads_in_its_quad_half():
    # a 16 x 16 grid whose left half is split into triangles (128 quads + 256 triangles):
    # both parts are coarsened in proportion (taking the cheap flat chords first used to
    # remove every quad: 0 quads at 50 %, smallest angle 0.4 deg)
    P, Q = grid(16, quads=True)
    left = P[Q].mean(axis=1)[:, 0] < 0.5
    T = np.concatenate([Q[left][:, [0, 1, 2]], Q[left][:, [0, 2, 3]]])
    for ratio, quads_min in ((0.5, 30), (0.3, 10)):
        res = coarsen_surface(P, {"quad": Q[~left], "triangle": T}, target_ratio=ratio)
        st = res.stats
        assert abs(st["faces_after"] - st["target_faces"]) <= 0.05 * st["target_faces"]
        # measured: 48 and 18 quads, smallest angle 14.0 and 8.1 deg
        assert st["quads"] >= quads_min
        assert st["min_angle_deg"] > 5.0
        assert nonmanifold_edges(res.faces) == 0
        quad_x = res.points[res.faces["quad"]].mean(axis=1)[:, 0]
        assert (quad_x > 0.45).all()  # the quads stay where the quads were


def test_quad_path_stall_warns_with_the_final_counts():
    # every grid edge a user feature edge: every point is a corner, nothing may move
    P, Q = grid(8, quads=True)
    e, _ = polygon_edges({"quad": Q})
    with pytest.warns(RuntimeWarning, match=r"stopped at 64 faces \(target 32\)") as rec:
        res = coarsen_surface(P, Q, target_ratio=0.5, feature_edges=e)
    assert sum("stopped at" in str(w.message) for w in rec) == 1  # not the fallback's own
    assert res.stats["stalled"] and res.stats["faces_after"] == 64 and res.stats["quads"] == 64
    assert np.array_equal(res.points, P[res.point_parent])  # no point moved


def test_faces_as_list_and_dict():
    P, Q = grid(4, quads=True)
    lst = [list(q) for q in Q[:-1]] + [[Q[-1, 0], Q[-1, 1], Q[-1, 2]], [Q[-1, 0], Q[-1, 2], Q[-1, 3]]]
    d = normalize_faces(lst, len(P))
    assert d["quad"].shape == (15, 4) and d["triangle"].shape == (2, 3)
    d2 = normalize_faces({"quad": Q}, len(P))
    assert np.array_equal(d2["quad"], Q)
    with pytest.raises(InvalidMeshError, match="face 0"):
        normalize_faces([[0, 1]], len(P))
    with pytest.raises(InvalidMeshError, match="out of range"):
        normalize_faces(np.array([[0, 1, 99]]), len(P))


@pytest.mark.parametrize("kw,name", [({"target_ratio": 0}, "target_ratio"), ({"target_ratio": 1.5}, "target_ratio"),
                                     ({"target_faces": 10**9}, "target_faces"), ({"geom_tol": -1}, "geom_tol"),
                                     ({"feature_angle": 200}, "feature_angle"), ({"smooth_iter": -1}, "smooth_iter"),
                                     ({"feature_edges": np.array([[0, 10**6]])}, "feature_edges")])
def test_bad_parameters_name_the_parameter(kw, name):
    P, F = icosphere(1)
    with pytest.raises(ParameterError, match=name):
        coarsen_surface(P, F, **kw)


def test_progress_called_monotone():
    P, F = icosphere(3)
    seen = []
    coarsen_surface(P, F, target_ratio=0.2, progress=seen.append)
    assert seen and seen[-1] == 1.0 and all(0 <= x <= 1 for x in seen)
    assert all(b >= a - 1e-12 for a, b in zip(seen, seen[1:]))


@pytest.mark.shared
def test_hybridmesh_entry_point():
    import metriccoarsen as mc
    from metriccoarsen.surface import coarsen_surface_mesh

    m = mc.read(str(shared_mesh("pmp/fandisk.off")))
    out, rep, f2c, parent = coarsen_surface_mesh(m, target_ratio=0.5)
    assert abs(out.n_cells - 6473) <= 0.05 * 6473
    assert len(f2c) == m.n_points and len(parent) == out.n_points
    assert rep["faces_after"] == out.n_cells


def test_quad_grid_chords_keep_all_quads_and_corners():
    P, Q = grid(40, quads=True)
    res = coarsen_surface(P, Q, target_ratio=0.25)
    assert abs(res.stats["faces_after"] - 400) <= 20
    assert res.stats["quad_fraction"] >= 0.95
    assert nonmanifold_edges(res.faces) == 0
    for cx, cy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        assert np.min(np.linalg.norm(res.points[:, :2] - [cx, cy], axis=1)) < 1e-12
    assert euler(res.points, res.faces) == 1


def _read_obj_polygons(path):
    V, F = [], []
    for ln in open(path):
        s = ln.split()
        if s and s[0] == "v":
            V.append([float(x) for x in s[1:4]])
        elif s and s[0] == "f":
            F.append([int(x.split("/")[0]) - 1 for x in s[1:]])
    return np.array(V), F


def test_suzanne_default_feature_angle_quad_dominant_on_target():
    # at 60 deg 237 of Suzanne's 1005 edges are creases: the quad operators relax the
    # weakest creases (smallest dihedral first) instead of falling back to triangles
    from metriccoarsen.compare.measures import hausdorff

    P, F = _read_obj_polygons(shared_mesh("common3d/suzanne.obj"))
    res = coarsen_surface(P, F, target_ratio=0.5)
    st = res.stats
    assert st["target_faces"] == 250
    assert abs(st["faces_after"] - 250) <= 0.05 * 250
    assert st["quad_fraction"] >= 0.85
    assert st["nonmanifold_edges"] == 0
    fin = normalize_faces(F, len(P))
    # no face turns more than 90 deg from the input near it, whichever diagonal splits
    # an output quad and whichever splits an input quad (the host chooses): before the
    # unfold step 4 did under (0, 2) splits (eye sockets); it moves 9 points and
    # splits 4 quads (262 faces: the count stays within 5 %, at its edge)
    assert st["folded_faces"] == 0 and st["unfold_split"] <= 5
    for qin in (fin["quad"], fin["quad"][:, [1, 2, 3, 0]]):
        ref = triangulate({"triangle": fin["triangle"], "quad": qin})
        for qout in (res.faces["quad"], res.faces["quad"][:, [1, 2, 3, 0]]):
            assert flipped_faces(res.points, {"triangle": res.faces["triangle"], "quad": qout}, P, ref) == 0
    hmax, hmean = hausdorff(P, fin, res.points, res.faces, n_samples=20_000)
    # measured ~0.045 (max) / ~0.004 (mean) of the diagonal; PyMeshLab's QEM at 252
    # triangles: 0.025, at 484 triangles: 0.013 (the plugin test's 0.02 is not reached)
    assert hmax < 0.06 and hmean < 0.008


def test_doubled_faces_dropped_with_warning():
    P, T = grid(8)
    F = np.concatenate([T, T[:2], T[5:6, ::-1]])
    with pytest.warns(RuntimeWarning, match="dropped 3 doubled"):
        res = coarsen_surface(P, F, target_ratio=0.5)
    assert nonmanifold_edges(res.faces) == 0
    assert res.stats["faces_before"] == len(F)


def test_rows_in_exact_for_large_indices():
    from metriccoarsen.surface.chords import rows_in

    big = 3_000_000  # n^3 packing of (3e6)^3 overflows int64
    A = np.array([[big, big + 1, big + 2], [1, 2, 3], [big - 1, 5, big + 7], [0, 0, 1]], np.int64)
    B = np.array([[1, 2, 3], [big, big + 1, big + 2], [big - 1, 5, big + 8]], np.int64)
    assert rows_in(A, B).tolist() == [True, True, False, False]
    assert rows_in(A[:0], B).shape == (0,)


def test_relax_creases_drops_only_weak_creases():
    from metriccoarsen.surface._topo import pack
    from metriccoarsen.surface.chords import QuadState, _relax_creases

    # a strip of 4 unit quads folded along its 3 interior edges; the normals turn by
    # 70, 100 and 130 deg at x-edges 1, 2, 3
    turns = np.radians([0.0, 70.0, 100.0, 130.0])
    heading = np.cumsum(turns)
    xs = [np.zeros(2)]
    for h in heading:
        xs.append(xs[-1] + np.array([np.cos(h), np.sin(h)]))
    xs = np.array(xs)  # (5, 2) fold profile in the (x, z) plane
    P = np.array([[x, y, z] for (x, z) in xs for y in (0.0, 1.0)])
    quads = np.array([[2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1] for i in range(4)], np.int64)
    folds = np.array([[2 * i, 2 * i + 1] for i in (1, 2, 3)], np.int64)
    border = np.array([[0, 1], [8, 9]] + [[2 * i + s, 2 * i + 2 + s] for i in range(4) for s in (0, 1)], np.int64)
    fedges = np.concatenate([folds, border])
    st = QuadState(P, quads, np.zeros((0, 3), np.int64), fedges, np.zeros(len(P), bool), np.zeros((len(P), 4, 4)))
    st.hard = np.r_[np.zeros(3, bool), np.ones(len(border), bool)]
    st.fkeys = np.unique(pack(fedges[:, 0], fedges[:, 1], len(P)))
    assert _relax_creases(st, 60.0, 60.0) == 0
    assert _relax_creases(st, 90.0, 60.0) == 1  # the 70 deg fold
    left = {tuple(e) for e in st.fedges[~st.hard].tolist()}
    assert left == {(4, 5), (6, 7)}
    assert _relax_creases(st, 150.0, 60.0) == 2
    assert len(st.fedges) == len(border) and st.hard.all()  # borders are never relaxed
    assert len(st.fkeys) == len(border)


def test_quad_engine_row_helpers_match_numpy():
    # the comparison / sorting-network helpers of the quad engine against np.sort / np.unique
    from metriccoarsen.surface.chords import _distinct, _sorted_cols, _quadrics_area
    from reference.surface_chords import quadrics

    rng = np.random.default_rng(3)
    for k in (3, 4):
        F = rng.integers(0, 6, (500, k))
        assert np.array_equal(np.stack(_sorted_cols(F), axis=1), np.sort(F, axis=1))
        assert np.array_equal(_distinct(F), [len(np.unique(r)) for r in F])
    # quadrics of a flat unit square (two quads) at z = 0.5: q22 = area share, others on z only
    P = np.array([[0, 0, .5], [1, 0, .5], [2, 0, .5], [0, 1, .5], [1, 1, .5], [2, 1, .5]], float)
    Q4 = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    C, area = _quadrics_area(P, Q4, np.zeros((0, 3), np.int64))
    assert area == pytest.approx(2.0)
    Qf = quadrics(P, Q4, np.zeros((0, 3), np.int64))
    # error of lifting every point by 0.1 = sum of the area weights x 0.01
    h = np.c_[P + [0, 0, 0.1], np.ones(6)]
    err = np.einsum("ni,nij,nj->n", h, Qf, h)
    assert err.sum() == pytest.approx(0.01 * 3 * 2.0)  # each triangle counted at its 3 corners
    assert np.allclose(np.einsum("ni,nij,nj->n", np.c_[P, np.ones(6)], Qf, np.c_[P, np.ones(6)]), 0.0)


def test_two_region_sweep_on_a_large_mesh():
    """>= 200k faces: the two halves (Z-order) are swept by two threads, then the
    seam sequentially; counts, validity, genus and provenance as for one sweep,
    and the same result every time (the halves touch disjoint data)."""
    from metriccoarsen.surface import coarsen as C

    P, F = icosphere(7)  # 327,680 faces
    assert len(F) >= C._TWO_REGION_MIN_FACES
    res = coarsen_surface(P, F, target_ratio=0.1)
    T = res.faces["triangle"]
    assert abs(len(T) - 32768) <= 0.02 * 32768
    assert nonmanifold_edges(res.faces) == 0
    assert euler(res.points, res.faces) == 2
    assert flipped_faces(res.points, res.faces, P, F) == 0
    assert np.all(np.abs(np.linalg.norm(res.points, axis=1) - 1) < 1e-3)
    assert res.stats["min_angle_deg"] > 10.0
    assert res.fine_to_coarse.min() >= 0
    assert np.array_equal(res.fine_to_coarse[res.point_parent], np.arange(len(res.points)))
    again = coarsen_surface(P, F, target_ratio=0.1)
    assert np.array_equal(again.points, res.points) and np.array_equal(again.faces["triangle"], T)


def test_merge_queue_keeps_live_entries_in_bin_order():
    """The sequential sweep after the two region sweeps starts from their merged
    queues: every live entry of both, none of the stale ones, cheapest bin first."""
    from metriccoarsen.surface import _coarsen_jit as G
    from metriccoarsen.surface.coarsen import _new_queue, _new_state

    n = 64
    ver = np.zeros(n, np.int64)
    rng = np.random.default_rng(5)
    qa, qb = _new_queue(200), _new_queue(200)
    sa, sb = _new_state(0, 0, 0), _new_state(0, 0, 0)
    for q, s in ((qa, sa), (qb, sb)):
        G.init_queue(*q, s)
    pushed = []
    for q, s, lo in ((qa, sa, 0), (qb, sb, 32)):
        for _ in range(60):
            a, b = sorted(rng.choice(np.arange(lo, lo + 32), 2, replace=False))
            c = float(2.0 ** rng.uniform(-20, 5))
            G._push(*q, s, c, int(a), int(b), ver, n)
            pushed.append((G._bin(c), int(a), int(b)))
    ver[[3, 40]] = 1  # entries touching points 3 and 40 are stale
    sa[10] = 0
    G.merge_queue(*qa, sa, qb[0], qb[2], qb[3], qb[4], ver, n)
    assert sa[10] == 0
    got = []
    while True:
        key, stamp = G._pop(*qa, sa)
        if key < 0:
            break
        a, b = key >> 32, key & 0xFFFFFFFF
        if stamp == ((ver[a] << 32) | ver[b]):
            got.append((a, b, sa[8]))
    live = sorted((a, b) for k, a, b in pushed if a not in (3, 40) and b not in (3, 40))
    assert sorted((a, b) for a, b, _ in got) == live
    bins = [k for _, _, k in got]
    assert bins == sorted(bins)
