"""SU2 reader/writer: real files against an independent text count, the CLI,
exact round trips, hand-made hybrid meshes, multi-zone files, orientation."""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import metriccoarsen.io as mio
from metriccoarsen.model import cells as C
from metriccoarsen.model.geometry import inverted_mask, mesh_orientation, signed_measure
from metriccoarsen.io import su2
from metriccoarsen.model.mesh import HybridMesh, Zone

from builders import hex_lattice
from helpers import run_cli
from conftest import shared_mesh

REAL = [
    "MixElemsKnowles__mesh.su2",
    "brick_hex__mesh_brick_hex_ffd.su2",
    "brick_tets__mesh_brick_tets_ffd.su2",
    "cylinder__mesh_cylinder.su2",
    "naca0012__mesh_NACA0012_inv.su2",
    "naca0012__mesh_NACA0012_lam_hybrid_v1.su2",
    "naca0012__n0012_113-33.su2",
    "rae2822__mesh_RAE2822_turb.su2",
    "sphere__slice_2syms.su2",
]


def _sha(p) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def _raw_counts(path):
    """A deliberately simple, line-by-line reading of the file text: first
    tokens of element lines (the VTK ids), the NPOIN count, and per-marker
    element counts and types. Single-zone files only."""
    lines = [ln.split("%")[0].strip() for ln in Path(path).read_text(encoding="latin-1").splitlines()]
    lines = [ln for ln in lines if ln]
    out = {"cells": Counter(), "points": None, "markers": {}, "ndime": None}
    i = 0
    while i < len(lines):
        ln = lines[i]
        if "=" in ln:
            key, val = (s.strip() for s in ln.split("=", 1))
            key = key.upper()
            if key == "NDIME":
                out["ndime"] = int(val)
            elif key == "NELEM":
                n = int(val.split()[0])
                for ln2 in lines[i + 1:i + 1 + n]:
                    out["cells"][C.VTK_NAME[int(ln2.split()[0])]] += 1
                i += n
            elif key == "NPOIN":
                out["points"] = int(val.split()[0])
                i += out["points"]
            elif key == "MARKER_TAG":
                tag = val
            elif key == "MARKER_ELEMS":
                n = int(val)
                out["markers"][tag] = Counter(C.VTK_NAME[int(x.split()[0])] for x in lines[i + 1:i + 1 + n])
                i += n
        i += 1
    return out


@pytest.mark.parametrize("name", REAL)
def test_real_file_counts_match_raw_text(name):
    path = shared_mesh(f"su2_testcases/{name}")
    raw = _raw_counts(path)
    m = su2.read(path)
    assert m.n_points == raw["points"]
    assert m.points.shape == (raw["points"], raw["ndime"])
    assert m.cell_counts() == dict(raw["cells"])
    # zones: one cell zone 'fluid' (id 0), then one boundary zone per marker, ids 1.. in file order
    assert [z.name for z in m.zones] == ["fluid", *raw["markers"]]
    assert [z.id for z in m.zones] == list(range(len(raw["markers"]) + 1))
    assert [z.meta.get("su2_marker") for z in m.zones[1:]] == list(range(len(raw["markers"])))
    zc = m.zone_counts()
    assert zc["fluid"] == {"kind": "cell", "cells": sum(raw["cells"].values())}
    facet_total = Counter()
    for tag, cnt in raw["markers"].items():
        assert zc[tag] == {"kind": "boundary", "faces": sum(cnt.values())}
        facet_total.update(cnt)
        # per type within the marker
        zid = m.zone(tag).id
        got = Counter({b.type: int((z == zid).sum()) for b, z in zip(m.facets, m.facet_zone)})
        assert +got == cnt
    assert m.facet_counts() == dict(facet_total)
    # the element positions are a permutation of the file order
    idx = np.concatenate(m.cell_data["su2:index"])
    assert np.array_equal(np.sort(idx), np.arange(m.n_cells))


@pytest.mark.parametrize("name", REAL)
def test_real_file_cli_info_json(name):
    path = shared_mesh(f"su2_testcases/{name}")
    raw = _raw_counts(path)
    r = run_cli("info", path, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["format"] == "su2"
    assert d["points"] == raw["points"]
    assert d["cells"] == dict(raw["cells"])
    assert d["dimension"] == (3 if set(raw["cells"]) & {"tetra", "hexahedron", "wedge", "pyramid"} else 2)
    assert list(d["zones"]) == ["fluid", *raw["markers"]]
    for tag, cnt in raw["markers"].items():
        assert d["zones"][tag] == {"kind": "boundary", "faces": sum(cnt.values())}
    assert d["zones"]["fluid"]["cells"] == sum(raw["cells"].values())


# Inverted cells in our (VTK) convention, per file and type. SU2 itself accepts
# such files: it re-orients elements with a negative volume on loading
# (CPhysicalGeometry::Check_IntElem_Orientation, option REORIENT_ELEMENTS), so
# these are mirrored elements in the data, not a different node convention:
# every inverted cell below has *all* its corner Jacobians negative (a mirror
# image, not a fold), and the prisms of both 3D hybrid files are all positive.
INVERTED = {
    "MixElemsKnowles__mesh.su2": {"hexahedron": 3680, "pyramid": 2624},  # all 3680 hexes, 2624 of 3936 pyramids
    # 2D: 'inverted' relative to the orientation of the total area (clockwise
    # here): the 2565 quads are 1843 clockwise + 722 counter-clockwise
    "cylinder__mesh_cylinder.su2": {"quad": 722},
}


@pytest.mark.parametrize("name", REAL)
def test_real_file_orientation(name):
    path = shared_mesh(f"su2_testcases/{name}")
    m = su2.read(path)
    o = mesh_orientation(m)
    inv = {}
    for b in m.cells:
        bad = inverted_mask(m.points, b.type, b.data, o)
        if bad.any():
            inv[b.type] = int(bad.sum())
            # mirrored, not folded: the signed measure has the opposite sign throughout
            vol = signed_measure(m.points, b.type, b.data) * o
            assert (vol[bad] < 0).all()
        if b.type == "wedge":
            assert not bad.any()
    assert inv == INVERTED.get(name, {})


# cells flipped by reorient=True (all with a negative signed measure)
REORIENTED = {
    "MixElemsKnowles__mesh.su2": {"pyramid": 2624, "wedge": 0, "hexahedron": 3680},
    "cylinder__mesh_cylinder.su2": {"triangle": 1218, "quad": 1843},  # clockwise ones -> counter-clockwise
}


@pytest.mark.parametrize("name", sorted(INVERTED))
def test_reorient_flips_mirrored_cells_like_su2(name):
    path = shared_mesh(f"su2_testcases/{name}")
    m = su2.read(path)
    r = su2.read(path, reorient=True)
    assert mesh_orientation(r) == 1.0  # as SU2: every cell positive, 2D counter-clockwise
    for a, b in zip(m.cells, r.cells):
        assert a.type == b.type
        assert not inverted_mask(r.points, b.type, b.data, 1.0).any()
        # same node sets, same rows; the volumes' magnitudes are unchanged
        assert np.array_equal(np.sort(a.data, axis=1), np.sort(b.data, axis=1))
        va = signed_measure(m.points, a.type, a.data)
        vb = signed_measure(r.points, b.type, b.data)
        assert np.allclose(np.abs(va), np.abs(vb), rtol=1e-12, atol=0)
        flipped = (a.data != b.data).any(axis=1)
        assert np.array_equal(flipped, va < 0)
    n_flipped = {a.type: int((a.data != b.data).any(axis=1).sum()) for a, b in zip(m.cells, r.cells)}
    assert n_flipped == REORIENTED[name]
    # nothing to do on a mesh without mirrored cells: the same object back
    assert su2.reorient(r) is r


@pytest.mark.parametrize("name", REAL)
def test_real_file_round_trip(name, tmp_path):
    path = shared_mesh(f"su2_testcases/{name}")
    h0 = _sha(path)
    m = mio.read(path)
    out = tmp_path / "rt.su2"
    mio.write(m, out)
    m2 = mio.read(out)
    _assert_same(m, m2)
    # the writer restored the original element order: element lines equal the input's
    assert _elem_lines(out) == _elem_lines(path)
    assert _sha(path) == h0


def _elem_lines(path):
    """(type, nodes...) of the NELEM lines, trailing index dropped."""
    lines = [ln.split("%")[0].split() for ln in Path(path).read_text(encoding="latin-1").splitlines()]
    lines = [ln for ln in lines if ln]
    i = next(k for k, ln in enumerate(lines) if ln[0].upper().startswith("NELEM"))
    n = int(lines[i][-1].split("=")[-1])
    return [tuple(int(x) for x in ln[: 1 + C.NUM_NODES[C.VTK_NAME[int(ln[0])]]]) for ln in lines[i + 1:i + 1 + n]]


def _assert_same(a: HybridMesh, b: HybridMesh):
    assert a.points.shape == b.points.shape
    assert np.array_equal(a.points, b.points)  # exact
    assert [x.type for x in a.cells] == [x.type for x in b.cells]
    for x, y in zip(a.cells, b.cells):
        assert np.array_equal(x.data, y.data)
    assert [x.type for x in a.facets] == [x.type for x in b.facets]
    for x, y in zip(a.facets, b.facets):
        assert np.array_equal(x.data, y.data)
    for x, y in zip(a.cell_zone, b.cell_zone):
        assert np.array_equal(x, y)
    for x, y in zip(a.facet_zone, b.facet_zone):
        assert np.array_equal(x, y)
    assert [(z.name, z.kind, z.id) for z in a.zones] == [(z.name, z.kind, z.id) for z in b.zones]


# --------------------------------------------------------------------------- hand-made meshes
def _mesh_2d():
    # 2 x 1 rectangle: a quad [0,1]x[0,1] and two triangles on [1,2]x[0,1], all CCW
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [2, 0], [2, 1]], float) * [1.0, 0.1] + [0.1, 1 / 3]
    quads = np.array([[0, 1, 2, 3]])
    tris = np.array([[1, 4, 5], [1, 5, 2]])
    lines = np.array([[0, 1], [1, 4], [4, 5], [5, 2], [2, 3], [3, 0]])
    fz = np.array([1, 1, 2, 1, 1, 3])
    zones = (Zone("fluid", "cell", 0), Zone("wall", "boundary", 1), Zone("outlet", "boundary", 2),
             Zone("inlet", "boundary", 3))
    return HybridMesh(points=pts, cells=[("triangle", tris), ("quad", quads)], facets=[("line", lines)],
                      facet_zone=(fz,), zones=zones)


def _mesh_3d():
    # unit hex, a pyramid on its top, a wedge beside it (x in [1,2]), a tet on the wedge
    pts = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1],
         [0.5, 0.5, 1.7], [2, 0, 0], [2, 1, 0], [1.5, 0.5, 1.6]], float) + np.pi * 1e-3
    hexa = np.array([[0, 1, 2, 3, 4, 5, 6, 7]])
    pyr = np.array([[4, 5, 6, 7, 8]])
    # wedge: triangle (1, 9, 5) at y=0 and (2, 10, 6) at y=1; VTK wants the base
    # clockwise seen from the top triangle
    wedge = np.array([[1, 5, 9, 2, 6, 10]])
    tet = np.array([[5, 9, 6, 11]])
    m = HybridMesh(points=pts, cells=[("tetra", tet), ("pyramid", pyr), ("wedge", wedge), ("hexahedron", hexa)])
    # orient the hand-made cells with our own measure, so the test only relies on geometry.py
    cells = []
    for b in m.cells:
        d = b.data.copy()
        if signed_measure(m.points, b.type, d)[0] < 0:
            perm = {"tetra": [0, 2, 1, 3], "wedge": [0, 2, 1, 3, 5, 4]}[b.type]
            d = d[:, perm]
        cells.append((b.type, d))
    tris = np.array([[0, 1, 5], [9, 10, 6]])
    quads = np.array([[0, 3, 2, 1], [1, 2, 10, 9], [0, 4, 7, 3]])
    facets = [("triangle", tris), ("quad", quads)]
    fz = (np.array([1, 2]), np.array([1, 1, 2]))
    zones = (Zone("fluid", "cell", 0), Zone("bottom", "boundary", 1), Zone("side", "boundary", 2))
    return HybridMesh(points=pts, cells=cells, facets=facets, facet_zone=fz, zones=zones)


def _grouped_by_zone(m: HybridMesh) -> HybridMesh:
    """m with each facet block's rows stably sorted by zone (zone order of m.zones);
    m itself if already so."""
    rank = {z.id: k for k, z in enumerate(m.zones)}
    orders = [np.argsort(np.array([rank[i] for i in fz.tolist()], int), kind="stable") for fz in m.facet_zone]
    if all(np.array_equal(o, np.arange(len(o))) for o in orders):
        return m
    return m.replace(facets=tuple((b.type, b.data[o]) for b, o in zip(m.facets, orders)),
                     facet_zone=tuple(fz[o] for fz, o in zip(m.facet_zone, orders)))


def test_handmade_meshes_are_valid():
    for m in (_mesh_2d(), _mesh_3d()):
        o = mesh_orientation(m)
        assert o == 1.0
        for b in m.cells:
            assert not inverted_mask(m.points, b.type, b.data, o).any(), b.type


@pytest.mark.parametrize("make", [_mesh_2d, _mesh_3d])
def test_handmade_round_trip(make, tmp_path):
    m = make()
    p = tmp_path / "m.su2"
    su2.write(m, p)
    h = _sha(p)
    m2 = su2.read(p)
    # SU2 stores boundary elements marker by marker, so within a facet block the
    # rows come back grouped by zone (stable, zones in mesh order); the hand-made
    # 2D mesh interleaves its zones, the 3D one does not
    _assert_same(_grouped_by_zone(m), m2)
    assert (m is not _grouped_by_zone(m)) == (make is _mesh_2d)
    assert _sha(p) == h
    text = p.read_text()
    assert f"NDIME= {m.dim}" in text
    # 2D: two coordinates (+ index) per point line
    assert len(text.split("NPOIN=")[1].splitlines()[1].split()) == m.dim + 1
    # written twice -> the same bytes
    p2 = tmp_path / "m2.su2"
    su2.write(m2, p2)
    assert _sha(p2) == h


def test_2d_mesh_with_zero_z_writes_ndime_2(tmp_path):
    m = _mesh_2d()
    m3 = m.replace(points=np.column_stack([m.points, np.zeros(m.n_points)]))
    su2.write(m3, tmp_path / "a.su2")
    back = su2.read(tmp_path / "a.su2")
    assert back.points.shape == (m.n_points, 2)
    assert np.array_equal(back.points, m.points)


def test_written_text_layout(tmp_path):
    m = _mesh_2d()
    p = tmp_path / "m.su2"
    su2.write(m, p)
    lines = p.read_text().splitlines()
    assert lines[:2] == ["NDIME= 2", "NELEM= 3"]
    # block order (no su2:index): triangles, then the quad, with trailing indices
    assert lines[2:5] == ["5 1 4 5 0", "5 1 5 2 1", "9 0 1 2 3 2"]
    assert lines[5] == "NPOIN= 6"
    assert lines[6] == "0.10000000000000001 0.33333333333333331 0"  # %.17g: exact
    assert float(lines[6].split()[1]) == m.points[0, 1]
    i = lines.index("NMARK= 3")
    assert lines[i + 1:i + 4] == ["MARKER_TAG= wall", "MARKER_ELEMS= 4", "3 0 1"]
    assert "MARKER_TAG= outlet" in lines and "MARKER_TAG= inlet" in lines


# --------------------------------------------------------------------------- parsing variants
def test_sections_any_order_case_spacing_comments_and_ignored_blocks(tmp_path):
    text = """% a comment line
ndime=2
npoin=  4   4
0 0 0
1 0   1 % inline comment
1 1 2

0 1 3
Nelem =2
5 0 1 2 0
5 0 2 3
FFD_NBOX= 1
FFD_CORNER_POINTS= 2
0 0 0
1 1 1
NMARK=1
marker_tag=  far field
MARKER_ELEMS= 4
3 0 1
3 1 2
3 2 3
3 3 0
"""
    p = tmp_path / "v.su2"
    p.write_text(text)
    m = su2.read(p)
    assert m.points.shape == (4, 2)
    assert np.array_equal(m.points, [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert np.array_equal(m.block("triangle"), [[0, 1, 2], [0, 2, 3]])
    assert [z.name for z in m.zones] == ["fluid", "far field"]
    assert m.zone_counts()["far field"] == {"kind": "boundary", "faces": 4}


def test_crlf_and_mixed_types_keep_order(tmp_path):
    text = "NDIME= 2\r\nNELEM= 3\r\n9 0 1 4 3 0\r\n5 1 2 4 1\r\n9 3 4 6 5\r\nNPOIN= 7\r\n" + "".join(
        f"{x} {y} {i}\r\n" for i, (x, y) in enumerate([(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (0, 2), (1, 2)])
    ) + "NMARK= 0\r\n"
    p = tmp_path / "c.su2"
    p.write_bytes(text.encode())
    m = su2.read(p)
    assert m.cell_counts() == {"triangle": 1, "quad": 2}
    assert [b.type for b in m.cells] == ["triangle", "quad"]
    assert np.array_equal(m.cell_data["su2:index"][0], [1])
    assert np.array_equal(m.cell_data["su2:index"][1], [0, 2])
    out = tmp_path / "c2.su2"
    su2.write(m, out)
    assert _elem_lines(out) == [(9, 0, 1, 4, 3), (5, 1, 2, 4), (9, 3, 4, 6, 5)]


# --------------------------------------------------------------------------- multi-zone
TWO_ZONES = """NZONE= 2

IZONE= 1
NDIME= 2
NELEM= 2
5 0 1 2 0
5 0 2 3 1
NPOIN= 4
0 0 0
1 0 1
1 1 2
0 1 3
NMARK= 2
MARKER_TAG= wall
MARKER_ELEMS= 2
3 0 1
3 3 0
MARKER_TAG= interface
MARKER_ELEMS= 1
3 1 2

IZONE= 2
NDIME= 2
NELEM= 1
9 0 1 2 3 0
NPOIN= 4
1 0 0
2 0 1
2 1 2
1 1 3
NMARK= 2
MARKER_TAG= interface
MARKER_ELEMS= 1
3 3 0
MARKER_TAG= outlet
MARKER_ELEMS= 1
3 1 2
"""


def test_two_zone_file(tmp_path):
    p = tmp_path / "mz.su2"
    p.write_text(TWO_ZONES)
    m = su2.read(p)
    assert m.n_points == 8  # zones keep their own points (offset, not merged)
    assert np.array_equal(m.points[4:], [[1, 0], [2, 0], [2, 1], [1, 1]])
    assert np.array_equal(m.block("triangle"), [[0, 1, 2], [0, 2, 3]])
    assert np.array_equal(m.block("quad"), [[4, 5, 6, 7]])  # offset by zone 1's 4 points
    zc = m.zone_counts()
    assert zc["zone_1"] == {"kind": "cell", "cells": 2}
    assert zc["zone_2"] == {"kind": "cell", "cells": 1}
    # markers: ids 1..4 in file order; the repeated tag gets its zone as suffix
    bz = [(z.name, z.id, z.meta["su2_zone"], z.meta["su2_marker"]) for z in m.zones if z.kind == "boundary"]
    assert bz == [("wall", 1, 1, 0), ("interface_z1", 2, 1, 1), ("interface_z2", 3, 2, 0), ("outlet", 4, 2, 1)]
    lines = m.facets[0].data
    fz = m.facet_zone[0]
    assert np.array_equal(lines[fz == 3], [[7, 4]])
    assert np.array_equal(lines[fz == 4], [[5, 6]])
    # cell zones of the right cells
    tri_zone = m.cell_zone[[b.type for b in m.cells].index("triangle")]
    quad_zone = m.cell_zone[[b.type for b in m.cells].index("quad")]
    assert set(tri_zone.tolist()) == {m.zone("zone_1").id}
    assert set(quad_zone.tolist()) == {m.zone("zone_2").id}
    # round trip through the NZONE writer: same mesh, original tags in the file
    out = tmp_path / "mz2.su2"
    su2.write(m, out)
    text = out.read_text()
    assert text.startswith("NZONE= 2")
    assert text.count("MARKER_TAG= interface\n") == 2
    _assert_same(m, su2.read(out))


def test_cell_zones_sharing_points_written_as_one_zone(tmp_path):
    m = _mesh_2d()
    cz = (np.array([5, 5]), np.array([6]))  # triangles zone 'a', quad zone 'b': they share points 1, 2
    zones = m.zones[1:] + (Zone("a", "cell", 5), Zone("b", "cell", 6))
    m2 = m.replace(cell_zone=cz, zones=zones)
    with pytest.warns(UserWarning, match="share points"):
        su2.write(m2, tmp_path / "s.su2")
    back = su2.read(tmp_path / "s.su2")
    assert back.zone_counts()["fluid"] == {"kind": "cell", "cells": 3}
    assert np.array_equal(back.points, m.points)


def test_nzone_mismatch_is_an_error(tmp_path):
    p = tmp_path / "bad.su2"
    p.write_text(TWO_ZONES.replace("NZONE= 2", "NZONE= 3"))
    with pytest.raises(su2.MeshFormatError, match="NZONE= 3 but 2 IZONE"):
        su2.read(p)
    p.write_text(TWO_ZONES.replace("NZONE= 2", ""))
    with pytest.raises(su2.MeshFormatError, match="IZONE= blocks without NZONE"):
        su2.read(p)


# --------------------------------------------------------------------------- speed
def test_read_speed_synthetic(tmp_path):
    # 60^3 = 216k hexes, 227k points (~27 MB); 1M hexes read in ~3.3 s on this machine
    n = 60
    x = np.linspace(0, 1, n + 1)
    P, _, hexes = hex_lattice(x, x, x)
    m = HybridMesh(points=P, cells=[("hexahedron", hexes)])
    p = tmp_path / "big.su2"
    su2.write(m, p)
    t = time.perf_counter()
    m2 = su2.read(p)
    dt = time.perf_counter() - t
    assert np.array_equal(m2.points, P)
    assert np.array_equal(m2.cells[0].data, hexes)
    assert not inverted_mask(P, "hexahedron", hexes).any()
    assert dt < 10.0, dt  # generous: shared 2-core machine


def test_surface_mesh_and_empty_marker_round_trip(tmp_path):
    # two triangles folded along the x axis (2D cells in 3D) + a marker with no elements
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.5], [0, -1, 0.5]], float)
    tris = np.array([[0, 1, 2], [1, 0, 3]])
    lines = np.array([[1, 2], [2, 0]])
    zones = (Zone("fluid", "cell", 0), Zone("edge", "boundary", 1), Zone("unused", "boundary", 2))
    m = HybridMesh(points=pts, cells=[("triangle", tris)], facets=[("line", lines)],
                   facet_zone=(np.array([1, 1]),), zones=zones)
    p = tmp_path / "s.su2"
    su2.write(m, p)
    text = p.read_text()
    assert "NDIME= 3" in text and "MARKER_TAG= unused\nMARKER_ELEMS= 0\n" in text
    back = su2.read(p)
    _assert_same(m, back)
    assert back.zone_counts()["unused"] == {"kind": "boundary", "faces": 0}


def test_invalid_su2_index_falls_back_to_block_order(tmp_path):
    m = _mesh_2d()
    m = m.replace(cell_data={"su2:index": (np.array([0, 0]), np.array([1]))})  # not a permutation
    p = tmp_path / "f.su2"
    su2.write(m, p)
    assert _elem_lines(p) == [(5, 1, 4, 5), (5, 1, 5, 2), (9, 0, 1, 2, 3)]
