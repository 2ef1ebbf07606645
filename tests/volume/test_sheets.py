"""Sheets (3D) and chords (2D): edge classes, sides, proposals, collapses that
keep hexahedra hexahedra and quads quads."""

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model import geometry as G
from metriccoarsen.volume import sheets as SH
from metriccoarsen.model import topology as T
from metriccoarsen.volume.collapse import collapse
from metriccoarsen.volume.default_mesh import extrude
from metriccoarsen.model.errors import ParameterError
from metriccoarsen.model.mesh import HybridMesh, Zone

from builders import hex_lattice, quad_lattice, side_zoned
from conftest import shared_mesh

# ----------------------------------------------------------------------------- builders


def block(nx, ny, nz, *, x_zone=None, h=(1.0, 1.0, 1.0)):
    """Structured nx x ny x nz hex block, outward quad facets in six boundary
    zones (xmin..zmax), cell zone 1 for x >= x_zone (else 0). Returns (mesh, idx)."""
    pts, idx, hexes = hex_lattice(np.arange(nx + 1.0) * h[0], np.arange(ny + 1.0) * h[1], np.arange(nz + 1.0) * h[2])
    # boundary quads: the hex faces lying on the box faces (outward, cells.FACES order)
    faces = {"zmin": (0, 3, 2, 1), "zmax": (4, 5, 6, 7), "ymin": (0, 1, 5, 4), "xmax": (1, 2, 6, 5),
             "ymax": (2, 3, 7, 6), "xmin": (3, 0, 4, 7)}
    ci, cj, ck = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    ci, cj, ck = ci.ravel(), cj.ravel(), ck.ravel()
    on = {"xmin": ci == 0, "xmax": ci == nx - 1, "ymin": cj == 0, "ymax": cj == ny - 1,
          "zmin": ck == 0, "zmax": ck == nz - 1}
    names = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
    fac = np.concatenate([hexes[on[nm]][:, list(faces[nm])] for nm in names])
    fz = np.concatenate([np.full(int(on[nm].sum()), i + 2) for i, nm in enumerate(names)])
    zones = [Zone("left", "cell", 0), Zone("right", "cell", 1)] + [Zone(nm, "boundary", i + 2) for i, nm in enumerate(names)]
    cz = np.zeros(len(hexes), np.int64) if x_zone is None else (ci >= x_zone).astype(np.int64)
    m = HybridMesh(points=pts, cells=[("hexahedron", hexes)], facets=[("quad", fac)], cell_zone=(cz,),
                   facet_zone=(fz,), zones=zones)
    return m, idx


def grid2d(nx, ny, *, tri_cols=0):
    """nx x ny quad grid with line facets in four zones; the last ``tri_cols``
    columns of quads split into two triangles each."""
    pts, idx, q = quad_lattice(np.arange(nx + 1.0), np.arange(ny + 1.0))
    col = np.repeat(np.arange(nx), ny)
    split = col >= nx - tri_cols
    tris = np.r_[q[split][:, [0, 1, 2]], q[split][:, [0, 2, 3]]]
    cells = [("quad", q[~split])] + ([("triangle", tris)] if len(tris) else [])
    return side_zoned(pts, cells, idx), idx


def volume(m):
    return float(sum(G.signed_measure(m.points, b.type, b.data).sum() for b in m.cells))


def check_result(fine, coarse):
    q = G.quality_summary(coarse)
    assert q["inverted_cells"] == 0
    assert T.nonconforming_faces(coarse) == 0
    assert volume(coarse) == pytest.approx(volume(fine), rel=1e-12, abs=1e-12)
    # every zone that had cells / faces keeps some
    zin = fine.zone_counts()
    for name, info in coarse.zone_counts().items():
        if zin[name].get("faces", zin[name].get("cells")) > 0:
            assert info.get("faces", info.get("cells")) > 0, name
    # every tagged facet is a boundary face and every boundary face is tagged
    if fine.facets and sum(len(b) for b in fine.facets) == sum(
            int((c == 1).sum()) for c in T.face_index(fine).count.values()):
        fk = T.facet_keys(coarse)
        bf = T.boundary_faces(coarse)
        for k, (keys, _) in fk.items():
            b = np.sort(bf[k], axis=1)
            _, _, cnt = T.unique_rows(np.r_[keys, b])
            assert len(keys) == len(b) and (cnt == 2).all()


def distinct(values, tol=1e-9):
    v = np.sort(np.asarray(values))
    return int(1 + (np.diff(v) > tol).sum()) if len(v) else 0


# ----------------------------------------------------------------------------- classes and sides


@pytest.mark.parametrize("shape", [(3, 4, 5), (8, 8, 8), (1, 2, 1)])
def test_edge_classes_of_a_block(shape):
    nx, ny, nz = shape
    m, idx = block(nx, ny, nz)
    cls = SH.edge_classes(m)
    E = T.edges(m)
    assert cls.shape == (len(E),)
    # one class per sheet: nx x-layers, ny y-layers, nz z-layers
    assert len(np.unique(cls)) == nx + ny + nz
    # a class is exactly the edges of one direction between two neighbouring planes
    d = m.points[E[:, 1]] - m.points[E[:, 0]]
    axis = np.argmax(np.abs(d), axis=1)
    lo = np.minimum(m.points[E[:, 0]], m.points[E[:, 1]])[np.arange(len(E)), axis]
    key = axis * 100 + lo.astype(int)
    _, inv = np.unique(key, return_inverse=True)
    # the two labelings are the same partition
    pairs = np.unique(np.c_[cls, inv.ravel()], axis=0)
    assert len(pairs) == nx + ny + nz
    # sizes: an x-class has (ny + 1)(nz + 1) edges, etc.
    sizes = sorted(np.bincount(cls).tolist())
    assert sizes == sorted([(ny + 1) * (nz + 1)] * nx + [(nx + 1) * (nz + 1)] * ny + [(nx + 1) * (ny + 1)] * nz)


def test_edge_classes_quads_and_singletons():
    # 5 x 3 grid, columns 3 and 4 split into triangles: quads in columns 0..2
    m, idx = grid2d(5, 3, tri_cols=2)
    cls = SH.edge_classes(m)
    E = T.edges(m)
    assert len(E) == 5 * 4 + 6 * 3 + 6
    # 3 row chords (4 vertical edges x = 0..3 each), 3 column chords (4 horizontal
    # edges y = 0..3 each); the 14 edges of the triangle region and its 6 diagonals
    # are in no quad: singletons
    sizes = np.bincount(cls)
    assert np.bincount(sizes).tolist() == [0, 20, 0, 0, 6]
    d = m.points[E[:, 1]] - m.points[E[:, 0]]
    x0 = np.minimum(m.points[E[:, 0]], m.points[E[:, 1]])
    for j in range(3):  # row j: vertical edges from y = j, x = 0..3
        sel = (np.abs(d[:, 0]) < 1e-9) & np.isclose(x0[:, 1], j) & (x0[:, 0] < 3.5)
        assert sel.sum() == 4 and len(np.unique(cls[sel])) == 1 and sizes[cls[sel][0]] == 4
    for i in range(3):  # column i: horizontal edges from x = i
        sel = (np.abs(d[:, 1]) < 1e-9) & np.isclose(x0[:, 0], i)
        assert sel.sum() == 4 and len(np.unique(cls[sel])) == 1
    # cached on the mesh
    assert SH.edge_classes(m) is cls


def test_moebius_band_is_not_proposed():
    # a ring strip of quads closed with a half twist: the radial edges form one
    # class whose two sides are one (a Moebius band)
    n = 8
    t = np.arange(n) * 2 * np.pi / n
    pts = np.r_[np.c_[np.cos(t), np.sin(t), np.zeros(n)], np.c_[1.3 * np.cos(t), 1.3 * np.sin(t), np.zeros(n)]]
    i = np.arange(n - 1)
    q = np.c_[i, i + 1, i + 1 + n, i + n]
    q = np.r_[q, [[n - 1, n, 0, 2 * n - 1]]]  # the twist: inner end joins outer start
    m = HybridMesh(points=pts, cells=[("quad", q)])
    E = T.edges(m)
    cls = SH.edge_classes(m)
    radial = (E[:, 1] - E[:, 0]) % n == 0
    assert radial.sum() == n and len(np.unique(cls[radial])) == 1
    assert len(np.unique(cls)) == 1 + n  # plus n circumferential pairs (inner i, outer i)
    plan = SH.plan_sheets(m)
    assert plan.n_moebius == 1 and plan.n_eligible == n
    # the proposed chords are circumferential pairs, never the radial class
    assert not radial[plan.sheet_edges].any()
    assert plan.n_proposed == n // 2


# ----------------------------------------------------------------------------- blocks


def test_block_8_to_4_keeps_hexes():
    m, idx = block(8, 8, 8, x_zone=4)
    fp = m.fingerprint()
    plan = SH.plan_sheets(m)
    assert plan.n_classes == 24 and plan.n_pieces == 24 and plan.n_split == 0
    c = plan.candidates
    # one direction per call, every other sheet: 4 groups, removed sides point the same way
    assert plan.n_proposed == 4 and len(np.unique(c.group)) == 4
    assert len(c) == 4 * 81
    res = collapse(m, c.remove, c.keep, group=c.group, priority=c.priority, protect=SH.sheet_protect(m))
    assert res.accepted.all()
    assert res.mesh.cell_counts() == {"hexahedron": 8 * 8 * 4}
    check_result(m, res.mesh)
    # the full driver: three passes, one per direction
    r = SH.collapse_sheets(m)
    out = r.mesh
    assert out.cell_counts() == {"hexahedron": 64}
    assert [p["accepted_sheets"] for p in r.passes] == [4, 4, 4]
    check_result(m, out)
    for ax in range(3):
        assert distinct(out.points[:, ax]) == 5  # 4 cells per direction
    # the cell-zone interface x = 4 stays a plane of points
    assert np.isclose(out.points[:, 0], 4.0).sum() == 25
    assert out.zone_counts()["left"]["cells"] == out.zone_counts()["right"]["cells"] == 32
    assert G.quality_summary(out)["min_scaled_jacobian"] == pytest.approx(1.0)
    assert m.fingerprint() == fp
    # parent maps
    assert np.array_equal(r.fine_to_coarse[r.point_parent], np.arange(out.n_points))
    assert np.allclose(m.points[r.point_parent], out.points)


def test_block_odd_sizes_and_determinism():
    m, _ = block(7, 5, 6)
    r = SH.collapse_sheets(m)
    out = r.mesh
    assert set(out.cell_counts()) == {"hexahedron"}
    check_result(m, out)
    n = [distinct(out.points[:, ax]) - 1 for ax in range(3)]
    # about half per direction (+-1)
    assert all(abs(k - s / 2) <= 1 for k, s in zip(n, (7, 5, 6)))
    assert out.n_cells == int(np.prod(n))
    r2 = SH.collapse_sheets(m)
    assert np.array_equal(r2.mesh.points, out.points)


def test_grid2d_chords_keep_quads():
    m, idx = grid2d(10, 8)
    plan = SH.plan_sheets(m)
    assert plan.n_classes == 18 and plan.n_split == 0
    r = SH.collapse_sheets(m, passes=2)
    out = r.mesh
    assert out.cell_counts() == {"quad": 20}  # 5 x 4
    check_result(m, out)
    assert distinct(out.points[:, 0]) == 6 and distinct(out.points[:, 1]) == 5
    # corners stay
    for p in ([0, 0], [10, 0], [0, 8], [10, 8]):
        assert (np.abs(out.points - p).sum(1) == 0).any()
    assert m.n_cells / out.n_cells == 4.0


def test_active_and_protect():
    m, idx = block(6, 4, 4)
    active = np.ones(m.n_points, bool)
    active[idx[3, 2, 2]] = False  # an interior point: every sheet through it is left out
    plan = SH.plan_sheets(m, active=active)
    E = T.edges(m)
    touching = np.isin(E, [idx[3, 2, 2]]).any(axis=1)
    cls = SH.edge_classes(m)
    assert plan.n_inactive == len(np.unique(cls[touching])) == 6
    c = plan.candidates
    assert not np.isin(idx[3, 2, 2], np.r_[c.remove, c.keep])
    # protecting a point on one side of a sheet flips the sheet (the other side goes)
    base = SH.plan_sheets(m)
    r0 = base.candidates.remove[0]
    prot = np.zeros(m.n_points, bool)
    prot[r0] = True
    p2 = SH.plan_sheets(m, protect=prot)
    assert r0 not in set(p2.candidates.remove.tolist())
    with pytest.raises(ParameterError, match="active"):
        SH.plan_sheets(m, active=np.ones(3, bool))
    with pytest.raises(ParameterError, match="max_fraction"):
        SH.plan_sheets(m, max_fraction=0.0)
    with pytest.raises(ParameterError, match="metric"):
        SH.plan_sheets(m, max_length=1.0)


def test_metric_prefers_fine_sheets_and_max_length():
    # graded in x: spacing 0.2 for x < 4, 1 beyond; a unit target metric
    m, idx = block(8, 2, 2)
    xs = np.r_[np.arange(5) * 0.2, 0.8 + np.arange(1, 5) * 1.0]
    pts = m.points.copy()
    pts[:, 0] = xs[np.rint(m.points[:, 0]).astype(int)]
    m = m.replace(points=pts)
    M = np.tile(np.eye(3), (m.n_points, 1, 1))
    plan = SH.plan_sheets(m, metric=M, max_length=0.5)
    E = T.edges(m)
    d = np.abs(m.points[E[:, 1]] - m.points[E[:, 0]])
    xedge = d[:, 0] > 1e-9
    # long x-sheets (length 1) are not proposed; the y/z sheets (length 1) neither
    assert plan.n_too_long == 4 + 2 + 2
    assert (d[plan.sheet_edges, 0] < 0.5).all() and xedge[plan.sheet_edges].all()
    assert plan.n_proposed == 2


def test_max_fraction_caps_removed_points():
    m, _ = block(8, 8, 8)
    plan = SH.plan_sheets(m, max_fraction=0.25)  # 182 of 729 points: two sheets of 81
    assert len(plan.candidates) == 2 * 81
    assert plan.n_proposed == 2 and plan.n_capped == 2


# ----------------------------------------------------------------------------- hybrid


def test_extruded_hex_wedge_z_layers():
    m2, _ = grid2d(6, 4, tri_cols=3)
    m = extrude(m2, nz=6, length=6.0)
    assert set(m.cell_counts()) == {"hexahedron", "wedge"}
    cls = SH.edge_classes(m)
    E = T.edges(m)
    vert = np.abs(m.points[E[:, 1], 2] - m.points[E[:, 0], 2]) > 0.5
    # the z-edges form one class per z-layer (through hexes and wedges' lateral faces)
    zc = np.unique(cls[vert])
    assert len(zc) == 6
    assert not np.isin(cls[~vert], zc).any()
    # the z-sheets pass through hexes and wedges alike: every other z-layer goes
    # in one of the passes
    r = SH.collapse_sheets(m, passes=3)
    out = r.mesh
    assert set(out.cell_counts()) <= {"hexahedron", "wedge"}
    check_result(m, out)
    nzl = distinct(out.points[:, 2]) - 1
    assert nzl == 3
    # wedges stay wedges, hexes stay hexes: whole columns of each type
    cc = out.cell_counts()
    assert cc["wedge"] % nzl == 0 and cc["hexahedron"] % nzl == 0
    # per z-layer the 2D pattern is coarsened too (12 quads -> at most half)
    assert 1 <= cc["hexahedron"] // nzl <= 6
    assert m.n_cells / out.n_cells >= 4.0


def test_chords_stop_at_triangles_2d():
    m, idx = grid2d(8, 6, tri_cols=3)
    plan = SH.plan_sheets(m)
    assert plan.n_split > 0
    r = SH.collapse_sheets(m, passes=2)
    out = r.mesh
    check_result(m, out)
    assert out.n_cells < m.n_cells
    assert out.cell_counts()["quad"] <= m.cell_counts()["quad"] // 2


# ----------------------------------------------------------------------------- real meshes


@pytest.mark.parametrize("rel", ["su2_testcases/MixElemsKnowles__mesh.su2", "openfoam13/mesh-test-2.4.1-small.msh"])
def test_real_meshes(rel):
    m = mc.read(shared_mesh(rel))
    m, _ = G.reorient_mirrored(m)
    assert G.quality_summary(m)["inverted_cells"] == 0
    r = SH.collapse_sheets(m)
    out = r.mesh
    assert G.quality_summary(out)["inverted_cells"] == 0
    assert T.nonconforming_faces(out) == 0
    assert m.n_cells / out.n_cells >= 1.5
    assert set(out.cell_counts()) <= set(m.cell_counts())  # no cell type appears
    assert volume(out) == pytest.approx(volume(m), rel=1e-2)
    # every pass accepted most of what it proposed in the first pass
    assert r.passes[0]["accepted_sheets"] >= 0.5 * r.passes[0]["n_proposed"]
    for name, info in out.zone_counts().items():
        assert info.get("faces", info.get("cells")) > 0, name
