"""Layering and anisotropy classes on synthetic boundary layers built in numpy:
quads, stretched triangles, hexahedra, wedges, two walls, closed rings."""

import numpy as np
import pytest

from metriccoarsen.volume.analysis import analyse
from metriccoarsen.model.errors import ParameterError
from metriccoarsen.volume.layering import aniso_classes
from metriccoarsen.model.mesh import HybridMesh, Zone

from builders import quad_lattice

NX, DX, H1, G, NL = 20, 0.1, 1e-3, 1.2, 12


def bl_heights():
    return np.r_[0, np.cumsum(H1 * G ** np.arange(NL))]  # (NL + 1,) point rows


def plate(*, split=False, walls=("bottom",), n_iso=6):
    """Quad (or split-triangle) boundary layer on y = 0 (and optionally a mirrored
    one on the top wall), isotropic triangles of size DX in between.

    Returns (mesh, row) with row[i] = point row index from the nearest wall (0 at
    the wall), -1 in the isotropic region."""
    y_bl = bl_heights()
    ytop = y_bl[-1]
    y_iso = ytop + DX * np.arange(1, n_iso + 1)
    ys = np.r_[y_bl, y_iso]
    rows = np.r_[np.arange(NL + 1), np.full(n_iso, -1)]
    if "top" in walls:
        H = ys[-1] + ytop + DX
        ys = np.r_[ys, H - y_bl[::-1]]
        rows = np.r_[rows, np.arange(NL + 1)[::-1]]
    nx = NX + 1
    pts, idx, quads = quad_lattice(np.arange(nx) * DX, ys, order="xy")
    row = np.repeat(rows, nx)
    # which row of cells is boundary layer (both points anisotropic rows)
    r0 = np.repeat(rows[:-1], NX)
    r1 = np.repeat(rows[1:], NX)
    is_bl = (r0 >= 0) & (r1 >= 0)
    tri_iso = np.r_[quads[~is_bl][:, [0, 1, 2]], quads[~is_bl][:, [0, 2, 3]]]
    blq = quads[is_bl]
    if split:
        cells = [("triangle", np.r_[tri_iso, blq[:, [0, 1, 2]], blq[:, [0, 2, 3]]])]
    else:
        cells = [("triangle", tri_iso), ("quad", blq)]
    bottom = np.c_[idx[0, :-1], idx[0, 1:]]
    top = np.c_[idx[-1, 1:], idx[-1, :-1]]
    sides = np.r_[np.c_[idx[1:, 0], idx[:-1, 0]], np.c_[idx[:-1, -1], idx[1:, -1]]]
    zones = [Zone("fluid", "cell", 0), Zone("bottom", "boundary", 1), Zone("top", "boundary", 2), Zone("sides", "boundary", 3)]
    facets = [("line", np.r_[bottom, top, sides])]
    fz = [np.r_[np.full(len(bottom), 1), np.full(len(top), 2), np.full(len(sides), 3)]]
    m = HybridMesh(points=pts, cells=cells, facets=facets, facet_zone=fz, zones=zones)
    return m, row


def extrude(m2, nz=3, dz=DX):
    """Extrude a planar mesh: quads -> hexahedra, triangles -> wedges; line facets -> quads."""
    n = m2.n_points
    pts = np.r_[[np.c_[m2.points, np.full(n, k * dz)] for k in range(nz + 1)]].reshape(-1, 3)
    cells = []
    for b in m2.cells:
        lo = np.concatenate([b.data + k * n for k in range(nz)])
        hi = lo + n
        if b.type == "quad":
            cells.append(("hexahedron", np.c_[lo, hi]))
        else:  # VTK wedge: base clockwise seen from the top -> reverse the ccw triangle
            lo = lo[:, ::-1]
            hi = hi[:, ::-1]
            cells.append(("wedge", np.c_[lo, hi]))
    f = m2.facets[0].data
    fq = np.concatenate([np.c_[f[:, 0] + k * n, f[:, 1] + k * n, f[:, 1] + (k + 1) * n, f[:, 0] + (k + 1) * n] for k in range(nz)])
    fz = np.tile(m2.facet_zone[0], nz)
    return HybridMesh(points=pts, cells=cells, facets=[("quad", fq)], facet_zone=[fz], zones=m2.zones)


def check_rows(a, row, n_rows_expected):
    assert a.n_layers == n_rows_expected
    bl = row >= 0
    # every boundary-layer point row k is exactly layer k + 1
    np.testing.assert_array_equal(a.layer[bl], row[bl] + 1)
    # nothing else is layered from the wall
    assert ((a.layer > 0) & ~a.wake_layer & ~bl).sum() == 0


@pytest.mark.parametrize("split", [False, True])
def test_plate_quads_and_stretched_triangles(split):
    m, row = plate(split=split)
    a = analyse(m)
    # the BL point rows below the top one are anisotropic (h_max / h_min >= DX / h > 4);
    # the top row touches the isotropic triangles: it is the layer "one step beyond"
    assert a.anisotropic[(row >= 0) & (row < NL)].all()
    assert not a.anisotropic[(row < 0) | (row == NL)].any()
    assert set(a.seeds.tolist()) == set(np.flatnonzero(row == 0).tolist())
    check_rows(a, row, NL + 1)
    assert not a.wake_layer.any()
    # every layer is a full row of NX + 1 points
    np.testing.assert_array_equal(np.bincount(a.layer[a.layer > 0]), np.r_[0, np.full(NL + 1, NX + 1)])


def test_plate_hex_and_wedge():
    for split in (False, True):
        m2, row2 = plate(split=split)
        m = extrude(m2)
        row = np.tile(row2, 4)
        a = analyse(m)
        assert a.metric.shape == (m.n_points, 3, 3)
        assert a.anisotropic[(row >= 0) & (row < NL)].all()
        assert not a.anisotropic[(row < 0) | (row == NL)].any()
        check_rows(a, row, NL + 1)


def test_two_walls_seeded_separately():
    m, row = plate(walls=("bottom", "top"))
    a = analyse(m)
    bl = row >= 0
    assert a.n_layers == NL + 1
    np.testing.assert_array_equal(a.layer[bl], row[bl] + 1)
    assert len(a.seeds) == 2 * (NX + 1)
    # each layer holds one row on each wall
    np.testing.assert_array_equal(np.bincount(a.layer[a.layer > 0])[1:], np.full(NL + 1, 2 * (NX + 1)))


def test_explicit_walls_and_bad_zone():
    m, row = plate()
    a = analyse(m, walls=["bottom"])
    check_rows(a, row, NL + 1)
    with pytest.raises(ParameterError, match="walls"):
        analyse(m, walls=["nope"])


def annulus(nt=64, r0=1.0, nl=22, h1=1e-3, g=1.3):
    r = r0 + np.r_[0, np.cumsum(h1 * g ** np.arange(nl))]
    t = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    R, Tt = np.meshgrid(r, t, indexing="ij")
    pts = np.c_[(R * np.cos(Tt)).ravel(), (R * np.sin(Tt)).ravel()]
    idx = np.arange(len(r) * nt).reshape(len(r), nt)
    nxt = np.roll(idx, -1, axis=1)
    q = np.c_[idx[:-1].ravel(), nxt[:-1].ravel(), nxt[1:].ravel(), idx[1:].ravel()]
    wall = np.c_[nxt[0], idx[0]]
    outer = np.c_[idx[-1], nxt[-1]]
    zones = [Zone("fluid", "cell", 0), Zone("wall", "boundary", 1), Zone("outer", "boundary", 2)]
    m = HybridMesh(points=pts, cells=[("quad", q)], facets=[("line", np.r_[wall, outer])],
                   facet_zone=[np.r_[np.ones(nt, int), np.full(nt, 2)]], zones=zones)
    return m, np.repeat(np.arange(len(r)), nt)


def test_closed_rings_around_a_curved_wall():
    m, ring = annulus()
    a = analyse(m)
    assert len(a.seeds) == 64  # the outer circle is isotropic: not a wall
    aniso_rings = np.unique(ring[a.anisotropic])
    # rings are contiguous from the wall: layers = anisotropic rings + one beyond
    assert aniso_rings.tolist() == list(range(len(aniso_rings)))
    assert a.n_layers == min(len(aniso_rings) + 1, ring.max() + 1)
    lay = a.layer > 0
    np.testing.assert_array_equal(a.layer[lay], ring[lay] + 1)
    for k in range(1, a.n_layers + 1):
        assert (a.layer == k).sum() == 64  # a full closed ring


def test_isotropic_mesh_has_no_layers():
    m, _ = plate()
    pts = m.points.copy()
    # a uniform triangle grid (no stretching)
    pts, idx, q = quad_lattice(np.arange(11.0), np.arange(11.0), order="xy")
    tri = np.r_[q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    mm = HybridMesh(points=pts, cells=[("triangle", tri)], facets=[("line", np.c_[idx[0, :-1], idx[0, 1:]])])
    a = analyse(mm)
    assert not a.anisotropic.any() and a.n_layers == 0 and (a.layer == -1).all() and len(a.seeds) == 0


def test_aniso_classes_bins():
    r = np.array([1.0, 2.0, 4.0, 4.5, 20.0, 100.0, 99.0])
    cls, edges = aniso_classes(r, threshold=4.0, n_classes=3)
    np.testing.assert_allclose(edges, [1, 4, 20, 100])
    assert cls.tolist() == [1, 1, 1, 2, 2, 3, 3]
    cls1, _ = aniso_classes(r, threshold=4.0, n_classes=1)
    assert (cls1 == 1).all()
    # reuse the edges of a finer level
    cls2, e2 = aniso_classes(np.array([500.0, 3.0]), edges=edges, n_classes=3)
    assert cls2.tolist() == [3, 1] and e2 is not None


def test_analyse_parameters_validated_and_classes_counted():
    m, row = plate()
    for kw, name in (({"cf": 0}, "cf"), ({"cf": -1}, "cf"), ({"hshock": 1.0}, "hshock"),
                     ({"aniso_threshold": 1.0}, "aniso_threshold"), ({"n_classes": 0}, "n_classes")):
        with pytest.raises(ParameterError, match=name):
            analyse(m, **kw)
    a = analyse(m, n_classes=4, aniso_threshold=3.0)
    assert sum(a.class_counts().values()) == m.n_points
    assert (a.aniso_class[~a.anisotropic] == 1).all() and (a.aniso_class[a.anisotropic] >= 2).all()
    # coarse metric: isotropic points grow by cf in every direction; BL points only across
    from metriccoarsen.volume.metric import sizes_directions

    hc, _ = sizes_directions(a.coarse_metric)
    np.testing.assert_allclose(hc[:, 0], 2 * a.h_min, rtol=1e-8)
    np.testing.assert_allclose(hc[:, 1], np.maximum(a.h_max, np.minimum(2 * a.h_max, 2 * a.h_min)), rtol=1e-8)
    round_ = a.ratio < 1 + 1e-9
    np.testing.assert_allclose(hc[round_], 2 * a.sizes[round_], rtol=1e-8)
    strong = a.ratio > 2.5
    np.testing.assert_allclose(hc[strong, 0], 2 * a.h_min[strong], rtol=1e-8)
    np.testing.assert_allclose(hc[strong, 1], a.h_max[strong], rtol=1e-8)
