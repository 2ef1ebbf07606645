"""The built-in default mesh (NACA0012 hybrid), its extrusion, the benchmark
generator and the demo command."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, shortest_path

from helpers import run_cli
from metriccoarsen.model import topology as T
from metriccoarsen.volume.default_mesh import extrude, naca0012, naca0012_wall, structured_hybrid
from metriccoarsen.model.errors import ParameterError
from metriccoarsen.model.geometry import aspect_ratio, inverted_mask, quality_summary, signed_measure

pytest.importorskip("gmsh")

LAYERS = 12
FIRST = 2e-4
GROWTH = 1.2


@pytest.fixture(scope="module")
def coarse():
    return naca0012(n_cells=4000, layers=LAYERS, first_height=FIRST, growth=GROWTH)


@pytest.fixture(scope="module")
def default():
    return naca0012()


def _quad_graph(mesh):
    """Symmetric adjacency of points through quad edges only."""
    q = mesh.block("quad")
    e = q[:, [0, 1, 1, 2, 2, 3, 3, 0]].reshape(-1, 2)
    n = mesh.n_points
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return ((A + A.T) > 0).astype(np.int8).tocsr()


def _wall_points(mesh):
    z = mesh.zone("airfoil").id
    lines = mesh.facets[0].data[mesh.facet_zone[0] == z]
    return np.unique(lines), lines


def _layer_index(mesh):
    """Graph distance from the wall through quad edges, -1 if unreachable."""
    wall, _ = _wall_points(mesh)
    A = _quad_graph(mesh)
    # one super source joined to every wall point
    n = mesh.n_points
    S = sp.coo_matrix((np.ones(len(wall)), (np.full(len(wall), n), wall)), shape=(n + 1, n + 1))
    G = sp.bmat([[A, None], [None, sp.csr_matrix((1, 1))]]).tocsr() + S + S.T
    dist = shortest_path(G, unweighted=True, indices=[n], directed=False)[0][:n] - 1
    dist[~np.isfinite(dist)] = -1
    return dist.astype(np.int64)


def _walk_from_wall(mesh, start):
    """Walk from wall point ``start`` along quad edges leaving the wall, always
    straight on (the edge opposite the incoming one), until reaching a point
    that touches a non-quad cell. Returns the visited points."""
    quads = mesh.block("quad")
    tri = mesh.block("triangle")
    touches_tri = np.zeros(mesh.n_points, bool)
    touches_tri[tri.ravel()] = True
    wall, _ = _wall_points(mesh)
    on_wall = np.zeros(mesh.n_points, bool)
    on_wall[wall] = True
    qe = quads[:, [0, 1, 1, 2, 2, 3, 3, 0]].reshape(-1, 4, 2)

    def edges_at(p):
        rows = np.flatnonzero((quads == p).any(axis=1))
        out = []
        for r in rows:
            for a, b in qe[r]:
                if a == p:
                    out.append((int(b), int(r)))
                elif b == p:
                    out.append((int(a), int(r)))
        return out

    # first step: the wall point's quad edge to a point off the wall
    nxt = {b for b, _ in edges_at(start) if not on_wall[b]}
    assert len(nxt) == 1, nxt
    path = [start, nxt.pop()]
    while not touches_tri[path[-1]]:
        p, prev = path[-1], path[-2]
        e = edges_at(p)
        quads_of_in = {r for b, r in e if b == prev}
        beside = {b for b, r in e if r in quads_of_in}  # prev and the two side neighbours
        cand = {b for b, _ in e} - beside
        assert len(cand) == 1, (p, cand)
        path.append(cand.pop())
        assert len(path) < 10_000
    return path


def _mid_chord_wall_points(mesh, chord=1.0):
    wall, _ = _wall_points(mesh)
    x = mesh.points[wall, 0]
    return wall[(x > 0.3 * chord) & (x < 0.7 * chord)]


# ------------------------------------------------------------------ 2D geometry
def test_wall_formula_closed_trailing_edge():
    w = naca0012_wall(200)
    assert w.shape == (200, 2)
    np.testing.assert_allclose(w[0], [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(w[100], [0.0, 0.0], atol=1e-15)
    # maximum thickness 12% of the chord at x ~ 0.3
    t = 2 * w[:, 1].max()
    assert abs(t - 0.12) < 2e-4
    assert abs(w[np.argmax(w[:, 1]), 0] - 0.3) < 0.02
    # counter-clockwise ring: positive area (~0.0822 c^2 for the 0012)
    area = 0.5 * np.sum(w[:, 0] * np.roll(w[:, 1], -1) - np.roll(w[:, 0], -1) * w[:, 1])
    assert 0.081 < area < 0.083


def test_zones_blocks_and_facets(coarse):
    m = coarse
    assert m.points.shape[1] == 2
    assert [b.type for b in m.cells] == ["triangle", "quad"]
    assert {z.name: z.kind for z in m.zones} == {"fluid": "cell", "airfoil": "boundary", "farfield": "boundary"}
    zc = m.zone_counts()
    wall, wall_lines = _wall_points(m)
    n_wall = m.zone("fluid").meta["wall_points"]
    assert len(wall) == n_wall
    assert zc["airfoil"]["faces"] == len(wall_lines) == n_wall  # closed ring: segments = points
    assert zc["fluid"]["cells"] == m.n_cells
    assert [b.type for b in m.facets] == ["line"]
    # the tagged facets are exactly the boundary edges of the cells
    bf = np.sort(T.boundary_faces(m)[2], axis=1)
    tagged = np.sort(m.facets[0].data, axis=1)
    assert len(bf) == len(tagged) == m.n_facets
    assert len(T.unique_rows(np.concatenate([bf, tagged]))[0]) == len(bf)
    # farfield facets on the circle of radius 20 around mid-chord
    ff = m.facets[0].data[m.facet_zone[0] == m.zone("farfield").id]
    rad = np.linalg.norm(m.points[np.unique(ff)] - [0.5, 0.0], axis=1)
    np.testing.assert_allclose(rad, 20.0, rtol=1e-6)
    assert zc["farfield"]["faces"] == len(ff) >= 32


def test_valid_conforming_and_oriented(coarse):
    m = coarse
    assert T.nonconforming_faces(m) == 0
    for b in m.cells:
        a = signed_measure(m.points, b.type, b.data)
        assert (a > 0).all(), b.type  # every cell counter-clockwise
        assert not inverted_mask(m.points, b.type, b.data, 1.0).any()
    assert quality_summary(m)["inverted_cells"] == 0
    # area = disc - airfoil (the far field is a polygon through the circle points)
    area = sum(signed_measure(m.points, b.type, b.data).sum() for b in m.cells)
    ff = m.facets[0].data[m.facet_zone[0] == m.zone("farfield").id]
    p, q = m.points[ff[:, 0]], m.points[ff[:, 1]]
    polygon = 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])
    w = m.points[_wall_points(m)[1]]
    airfoil = -0.5 * np.sum(w[:, 0, 0] * w[:, 1, 1] - w[:, 1, 0] * w[:, 0, 1])  # lines run clockwise
    assert polygon > 0 and airfoil > 0
    assert abs(area - (polygon - airfoil)) < 1e-9 * polygon
    assert abs(airfoil - 0.0822) < 1e-3


def test_boundary_lines_have_domain_on_the_left(coarse):
    m = coarse
    # a boundary edge of a counter-clockwise cell, in the cell's order, has the
    # cell on its left: every tagged line must appear in that orientation
    fi = T.face_index(m)
    outward = fi.faces[2][fi.count[2] == 1]
    key = set(map(tuple, outward.tolist()))
    lines = m.facets[0].data
    assert len(outward) == len(lines)
    assert all(tuple(line) in key for line in lines.tolist())


@pytest.mark.parametrize("n", [4000, 15000])
def test_cell_count_follows_n_cells(n, coarse, default):
    m = coarse if n == 4000 else default
    assert abs(m.n_cells - n) <= 0.3 * n
    assert abs(m.n_cells - n) <= 0.15 * n  # measured: within ~6%


def test_default_parameters(default):
    m = default
    meta = m.zone("fluid").meta
    assert meta["layers"] == 30 and meta["first_height"] == 1e-4 and meta["growth"] == 1.15
    assert m.cell_counts()["quad"] >= 30 * meta["wall_points"]
    assert quality_summary(m)["inverted_cells"] == 0
    assert T.nonconforming_faces(m) == 0
    layer = _layer_index(m)
    n_wall = meta["wall_points"]
    assert [int((layer == k).sum()) for k in range(31)] == [n_wall] * 31


# ------------------------------------------------------------------ boundary layer
def test_layer_count_by_walking_along_quad_edges(coarse):
    m = coarse
    for start in _mid_chord_wall_points(m)[::7]:
        path = _walk_from_wall(m, int(start))
        assert len(path) - 1 == LAYERS


def test_each_layer_is_one_closed_ring(coarse):
    m = coarse
    layer = _layer_index(m)
    n_wall = len(_wall_points(m)[0])
    A = _quad_graph(m).tocoo()
    for k in range(LAYERS + 1):
        pts = np.flatnonzero(layer == k)
        assert len(pts) == n_wall, k
        sel = (layer[A.row] == k) & (layer[A.col] == k)
        sub = sp.coo_matrix((np.ones(sel.sum()), (A.row[sel], A.col[sel])), shape=A.shape).tocsr()[pts][:, pts]
        deg = np.asarray((sub > 0).sum(axis=1)).ravel()
        assert (deg == 2).all(), k  # a cycle: every point has two ring neighbours
        ncomp, _ = connected_components(sub, directed=False)
        assert ncomp == 1, k
    # the layer beyond the boundary layer is not a full ring (wake block only)
    assert (layer == LAYERS + 1).sum() < n_wall


def test_first_height_and_growth(coarse):
    m = coarse
    layer = _layer_index(m)
    for start in _mid_chord_wall_points(m)[::5]:
        path = _walk_from_wall(m, int(start))
        assert [layer[p] for p in path] == list(range(LAYERS + 1))
        h = np.linalg.norm(np.diff(m.points[path], axis=0), axis=1)
        assert abs(h[0] - FIRST) <= 0.1 * FIRST
        ratios = h[1:] / h[:-1]
        np.testing.assert_allclose(ratios, GROWTH, rtol=0.05)
        # heights are normal to the wall: the first edge is perpendicular to the wall
        w = m.points[path[0]]
        wall, lines = _wall_points(m)
        nb = lines[(lines == path[0]).any(axis=1)].ravel()
        nb = nb[nb != path[0]]
        t = m.points[nb[0]] - m.points[nb[1]]
        n = m.points[path[1]] - w
        assert abs(np.dot(t, n)) / (np.linalg.norm(t) * np.linalg.norm(n)) < 0.02


def test_other_layer_parameters():
    m = naca0012(n_cells=2500, layers=5, first_height=1e-3, growth=1.3, wake=False)
    assert m.zone("fluid").meta["wake_rows"] == 0
    layer = _layer_index(m)
    n_wall = m.zone("fluid").meta["wall_points"]
    assert [int((layer == k).sum()) for k in range(7)] == [n_wall] * 6 + [0]
    assert m.cell_counts()["quad"] == 5 * n_wall
    assert quality_summary(m)["inverted_cells"] == 0


# ------------------------------------------------------------------ wake
def test_wake_cells_are_stretched_downstream(coarse):
    m = coarse
    q = m.block("quad")
    c = m.points[q].mean(axis=1)
    ar = aspect_ratio(m.points, "quad", q)
    down = (c[:, 0] > 1.2) & (np.abs(c[:, 1]) < 0.2)
    meta = m.zone("fluid").meta
    assert meta["wake_rows"] >= 6
    assert down.sum() >= 0.4 * meta["wake_rows"] * meta["wake_stations"]
    assert (ar[down] > 10).sum() >= 0.5 * down.sum()
    # the wake reaches a few chords downstream
    assert c[down, 0].max() > 3.0
    # the long edges point along x
    p = m.points[q[down]]
    along = np.abs(p[:, 1] - p[:, 0])
    assert (along[:, 0] > along[:, 1]).mean() > 0.9


def test_parameter_errors():
    with pytest.raises(ParameterError, match="layers"):
        naca0012(layers=0)
    with pytest.raises(ParameterError, match="growth"):
        naca0012(growth=0.9)
    with pytest.raises(ParameterError, match="too thick"):
        naca0012(layers=80, growth=1.3)
    with pytest.raises(ParameterError, match="n_cells"):
        naca0012(n_cells=-5)
    with pytest.raises(ParameterError, match="nz"):
        naca0012(n_cells=2000, nz=3)


# ------------------------------------------------------------------ 3D
def test_extrusion_counts_volume_and_zones(coarse):
    nz, length = 3, 0.5
    m2 = coarse
    m3 = extrude(m2, length=length, nz=nz)
    assert m3.dim == 3 and m3.points.shape == (m2.n_points * (nz + 1), 3)
    cc = m3.cell_counts()
    assert cc["hexahedron"] == m2.cell_counts()["quad"] * nz
    assert cc["wedge"] == m2.cell_counts()["triangle"] * nz
    assert quality_summary(m3)["inverted_cells"] == 0
    for b in m3.cells:
        assert not inverted_mask(m3.points, b.type, b.data).any()
    assert T.nonconforming_faces(m3) == 0
    area = sum(signed_measure(m2.points, b.type, b.data).sum() for b in m2.cells)
    vol = sum(signed_measure(m3.points, b.type, b.data).sum() for b in m3.cells)
    assert abs(vol - area * length) <= 1e-10 * area * length
    zc = m3.zone_counts()
    z2 = m2.zone_counts()
    assert set(zc) == {"fluid", "airfoil", "farfield", "side_zmin", "side_zmax"}
    assert zc["airfoil"]["faces"] == z2["airfoil"]["faces"] * nz
    assert zc["farfield"]["faces"] == z2["farfield"]["faces"] * nz
    assert zc["side_zmin"]["faces"] == zc["side_zmax"]["faces"] == m2.n_cells
    assert zc["fluid"]["cells"] == m2.n_cells * nz
    assert m3.facet_counts() == {"triangle": 2 * z2["fluid"]["cells"] - 2 * m2.cell_counts()["quad"],
                                 "quad": (z2["airfoil"]["faces"] + z2["farfield"]["faces"]) * nz
                                 + 2 * m2.cell_counts()["quad"]}
    # tagged facets = boundary faces, and they point outwards (same orientation as the owner's face)
    fi = T.face_index(m3)
    for k in (3, 4):
        bnd = fi.faces[k][fi.count[k] == 1]
        tagged = np.concatenate([b.data for b in m3.facets if b.data.shape[1] == k])
        assert len(bnd) == len(tagged)
        # same cyclic orientation: compare rotated to start at the min node
        def canon(a):
            r = np.argmin(a, axis=1)
            idx = (r[:, None] + np.arange(k)) % k
            return np.take_along_axis(a, idx, axis=1)
        u, _, cnt = T.unique_rows(np.concatenate([canon(bnd), canon(tagged)]))
        assert (cnt == 2).all()
    # the caps: z = 0 and z = length
    zmin = m3.zone("side_zmin").id
    for b, z in zip(m3.facets, m3.facet_zone):
        sel = b.data[z == zmin]
        if len(sel):
            assert np.all(m3.points[sel, 2] == 0.0)


def test_naca0012_extrude_with_dz():
    m = naca0012(n_cells=2000, layers=6, first_height=1e-3, extrude=0.1, dz=0.02)
    z = np.unique(m.points[:, 2])
    np.testing.assert_allclose(z, np.linspace(0, 0.1, 6), atol=1e-15)
    assert m.cell_counts()["hexahedron"] % 5 == 0
    assert quality_summary(m)["inverted_cells"] == 0
    with pytest.raises(ParameterError, match="nz or dz"):
        naca0012(n_cells=2000, extrude=1.0, nz=2, dz=0.5)


def test_extrude_custom_levels_and_input_unchanged(coarse):
    fp = coarse.fingerprint()
    z = np.array([0.0, 0.001, 0.003, 0.01])
    m3 = extrude(coarse, z=z)
    assert coarse.fingerprint() == fp
    np.testing.assert_array_equal(np.unique(m3.points[:, 2]), z)
    assert quality_summary(m3)["inverted_cells"] == 0
    with pytest.raises(ParameterError, match="increasing"):
        extrude(coarse, z=[0.0, 0.0, 1.0])


# ------------------------------------------------------------------ benchmark generator
@pytest.mark.parametrize("dim", [2, 3])
def test_structured_hybrid(dim):
    n = 20000
    m = structured_hybrid(n, dim=dim)
    assert m.dim == dim
    assert abs(m.n_cells - n) <= 0.1 * n
    types = {"triangle", "quad"} if dim == 2 else {"wedge", "hexahedron"}
    assert set(m.cell_counts()) == types
    assert quality_summary(m)["inverted_cells"] == 0
    assert T.nonconforming_faces(m) == 0
    vol = sum(signed_measure(m.points, b.type, b.data).sum() for b in m.cells)
    assert abs(vol - 1.0) < 1e-12
    bf = T.boundary_faces(m)
    assert sum(len(v) for v in bf.values()) == m.n_facets
    assert {z.name for z in m.zones} >= {"fluid", "wall", "farfield"}
    ys = np.unique(m.points[:, 1])
    assert abs(ys[1] - 1e-4) < 1e-12


# ------------------------------------------------------------------ demo command
def test_demo_command_coarsens_default_mesh(tmp_path):
    import json

    import metriccoarsen as mc

    out = tmp_path / "demo"
    r = run_cli("demo", out)
    assert r.returncode == 0, r.stderr
    f = out / "default.su2"
    assert f.is_file() and f.stat().st_size > 10_000
    assert "inverted cells: 0" in r.stdout
    assert "zone 'airfoil': boundary" in r.stdout
    ref = naca0012()
    fine = mc.read(f)
    assert fine.cell_counts() == ref.cell_counts() and fine.n_points == ref.n_points
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["levels"]) == 3
    prev = fine.n_cells
    for k in (1, 2, 3):
        lv = mc.read(out / f"default_L{k}.su2")
        assert lv.n_cells < prev
        assert rep["levels"][k - 1]["cells"] == lv.cell_counts()
        assert rep["levels"][k - 1]["inverted_cells"] == 0
        assert {z.name for z in lv.zones} == {"fluid", "airfoil", "farfield"}
        png = out / f"default_L{k}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        prev = lv.n_cells


def test_chord_scales_lengths():
    m = naca0012(n_cells=3000, chord=2.0, layers=10, first_height=1e-3)
    n_wall = m.zone("fluid").meta["wall_points"]
    wall, _ = _wall_points(m)
    np.testing.assert_allclose(m.points[wall, 0].min(), 0.0, atol=1e-15)
    np.testing.assert_allclose(m.points[wall, 0].max(), 2.0, rtol=1e-15)
    # first height = first_height * chord, along the trailing-edge ray (index 0 -> n_wall)
    np.testing.assert_allclose(np.linalg.norm(m.points[n_wall] - m.points[0]), 2e-3, rtol=1e-12)
    ff = m.facets[0].data[m.facet_zone[0] == m.zone("farfield").id]
    np.testing.assert_allclose(np.linalg.norm(m.points[np.unique(ff)] - [1.0, 0.0], axis=1), 40.0, rtol=1e-6)
    assert quality_summary(m)["inverted_cells"] == 0
    assert abs(m.n_cells - 3000) <= 0.3 * 3000
