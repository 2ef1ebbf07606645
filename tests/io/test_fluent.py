"""Fluent/ANSYS ASCII reader and writer (metriccoarsen.io.fluent)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from helpers import assert_cli_error, run_cli
from conftest import shared_mesh

from metriccoarsen import io as mio
from metriccoarsen.model.errors import MeshFormatError
from metriccoarsen.model.geometry import quality_summary, signed_measure
from metriccoarsen.io import fluent
from metriccoarsen.model.mesh import HybridMesh, Zone

ELBOW = "openfoam13/elbow.msh"
SPHERE = "foamextend4/rotateSphere.msh"


# ----------------------------------------------------------------- an independent small parser
def raw_parse(path):
    """Parse the section headers and bodies with plain Python (no shared code):
    nodes {file index: xyz}, face zones [(id, first, last, bc, [(nodes, c0, c1)])],
    cell zones [(id, first, last, elem)], names {id: (type, name)}."""
    txt = open(path).read()
    nodes = {}
    for m in re.finditer(r"\(10 \(([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+) [0-9a-fA-F]+(?: ([0-9a-fA-F]+))?\)\s*\(", txt):
        zid, first, last = (int(m.group(i), 16) for i in (1, 2, 3))
        if zid == 0:
            continue
        body = txt[m.end(): txt.index(")", m.end())].split()
        nd = len(body) // (last - first + 1)
        for i in range(last - first + 1):
            nodes[first + i] = [float(x) for x in body[i * nd:(i + 1) * nd]]
    faces = []
    for m in re.finditer(r"\(13 \(([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+)\)\s*\(", txt):
        zid, first, last, bc, ft = (int(m.group(i), 16) for i in range(1, 6))
        rows = []
        for line in txt[m.end(): txt.index(")", m.end())].strip().splitlines():
            v = [int(x, 16) for x in line.split()]
            if ft == 0:
                v = v[1:]
            rows.append((v[:-2], v[-2], v[-1]))
        assert len(rows) == last - first + 1
        faces.append((zid, first, last, bc, rows))
    cells = []
    for m in re.finditer(r"\(12 \(([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+) ([0-9a-fA-F]+)(?: ([0-9a-fA-F]+))?\)", txt):
        zid = int(m.group(1), 16)
        if zid:
            cells.append((zid, int(m.group(2), 16), int(m.group(3), 16), int(m.group(5), 16) if m.group(5) else 0))
    names = {int(m.group(1)): (m.group(2), m.group(3)) for m in re.finditer(r"\((?:39|45) \((\d+) (\S+) ([^\s)]+)", txt)}
    return nodes, faces, cells, names


def expected_counts(path):
    """Counts as the reader should report them, from the raw parse."""
    nodes, faces, cells, names = raw_parse(path)
    dim = 3 if len(next(iter(nodes.values()))) == 3 else 2
    nfaces = {}
    for _, _, _, _, rows in faces:
        for nn, c0, c1 in rows:
            for c in (c0, c1):
                if c:
                    nfaces[c] = nfaces.get(c, []) + [len(nn)]
    by_type = {}
    for c, sizes in nfaces.items():
        s = sorted(sizes)
        if dim == 2:
            t = {3: "triangle", 4: "quad"}[len(s)]
        else:
            t = {(3,) * 4: "tetra", (4,) * 6: "hexahedron", (3, 3, 4, 4, 4): "wedge", (3, 3, 3, 3, 4): "pyramid"}[tuple(s)]
        by_type[t] = by_type.get(t, 0) + 1
    zones = {}
    for zid, first, last, elem in cells:
        zones[names[zid][1]] = {"kind": "cell", "cells": last - first + 1}
    bfaces = 0
    for zid, first, last, bc, rows in faces:
        n = 0 if bc == 2 else last - first + 1
        zones[names[zid][1]] = {"kind": "boundary", "faces": n}
        bfaces += n
    return dim, len(nodes), by_type, bfaces, zones, names


def divergence_measure(path):
    """Total area/volume from the boundary faces alone (divergence theorem, sum of
    x . n / dim), with Fluent's rule: 3D right-hand normal points into c0; 2D c0 on
    the left of n0 -> n1. Faces are fanned around their node mean, as in
    geometry.signed_measure."""
    nodes, faces, _, _ = raw_parse(path)
    tot = 0.0
    for _, _, _, _, rows in faces:
        for nn, c0, c1 in rows:
            if c0 and c1:
                continue
            p = np.array([nodes[i] for i in nn])
            if c0 == 0:  # only c1: the face already points out of the domain
                p = p[::-1]
            if len(nn) == 2:  # c0 on the left: p0 -> p1 runs counter-clockwise
                tot += 0.5 * (p[0, 0] * p[1, 1] - p[0, 1] * p[1, 0])
            else:  # normal into c0: outward is the reversed face
                p = p[::-1]
                m = p.mean(axis=0)
                q = np.roll(p, -1, axis=0)
                tot += float(np.einsum("i,ji->", m, np.cross(p, q))) / 6.0
    return tot


def total_measure(mesh):
    return sum(float(signed_measure(mesh.points, b.type, b.data).sum()) for b in mesh.cells)


# ----------------------------------------------------------------- real files
@pytest.mark.parametrize("rel", [ELBOW, SPHERE])
def test_real_file_counts_match_raw_headers(rel):
    p = shared_mesh(rel)
    dim, npts, by_type, bfaces, zones, names = expected_counts(p)
    m = fluent.read(p)
    assert m.dim == dim
    assert m.n_points == npts
    assert m.cell_counts() == by_type
    assert m.n_facets == bfaces
    assert m.zone_counts() == zones
    for z in m.zones:
        assert z.meta["fluent_type"] == names[z.id][0]
    assert quality_summary(m)["inverted_cells"] == 0
    # positive orientation, not only relative to the mesh's sign
    for b in m.cells:
        assert (signed_measure(m.points, b.type, b.data) > 0).all()
    assert total_measure(m) == pytest.approx(divergence_measure(p), rel=1e-10)


def test_elbow_specifics():
    p = shared_mesh(ELBOW)
    m = fluent.read(p)
    assert m.cell_counts() == {"triangle": 918}
    assert m.n_points == 537  # two node zones (9b-219 listed before 1-9a)
    # the README's "6 boundary zones" are 6 face zones: 5 boundary + 1 interior
    assert len([z for z in m.zones if z.kind == "boundary"]) == 6
    assert len([z for z in m.zones if z.kind == "boundary" and z.meta["fluent_bc"] != 2]) == 5
    assert m.zone("wall-4").meta == {"fluent_type": "wall", "fluent_bc": 3}
    assert m.zone("internal-3").meta["fluent_type"] == "interior"
    # points in file-index order: node 1 is the first of zone 2, listed second in the file
    txt = open(p).read()
    first = txt[txt.index("(10 (2 1 9a 2 2) (") :].splitlines()[1].split()
    assert m.points[0].tolist() == [float(x) for x in first]


def test_sphere_specifics():
    m = fluent.read(shared_mesh(SPHERE))
    assert m.cell_counts() == {"hexahedron": 1664}
    assert m.facet_counts() == {"quad": 384}
    assert [z.name for z in m.zones] == ["BLOCKS", "int_BLOCKS", "surface"]
    assert m.zone("surface").meta == {"fluent_type": "pressure-outlet", "fluent_bc": 3}


@pytest.mark.parametrize("rel", [ELBOW, SPHERE])
def test_info_cli_matches(rel):
    p = shared_mesh(rel)
    dim, npts, by_type, bfaces, zones, _ = expected_counts(p)
    r = run_cli("info", p, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["format"] == "fluent"
    assert d["dimension"] == dim
    assert d["points"] == npts
    assert d["cells"] == by_type
    assert sum(d["boundary_faces"].values()) == bfaces
    assert d["zones"] == zones  # interior zones listed with 0 faces
    assert d["inverted_cells"] == 0


def _facet_sets(mesh):
    out = {}
    name = {z.id: z.name for z in mesh.zones}
    for b, z in zip(mesh.facets, mesh.facet_zone):
        for zid in np.unique(z):
            key = (b.type, name[int(zid)])
            out[key] = sorted(map(tuple, np.sort(b.data[z == zid], axis=1).tolist()))
    return out


def assert_round_trip(m, m2, *, exact_facets=True):
    assert np.array_equal(m.points[:, : m2.gdim], m2.points)
    assert m.cell_counts() == m2.cell_counts()
    for t in m.cell_counts():
        a = np.sort(m.block(t), axis=1)
        b = np.sort(m2.block(t), axis=1)
        assert sorted(map(tuple, a.tolist())) == sorted(map(tuple, b.tolist()))
    s1, s2 = _facet_sets(m), _facet_sets(m2)
    assert s1 == {k: v for k, v in s2.items() if k in s1}
    if exact_facets:
        assert m.facet_counts() == m2.facet_counts()
    if exact_facets:
        for a, b, za, zb in zip(m.facets, m2.facets, m.facet_zone, m2.facet_zone):
            assert a.type == b.type and np.array_equal(a.data, b.data) and np.array_equal(za, zb)
    z1 = {(z.name, z.kind, z.id, z.meta.get("fluent_type")) for z in m.zones}
    z2 = {(z.name, z.kind, z.id, z.meta.get("fluent_type")) for z in m2.zones}
    assert z1 <= z2
    assert m.zone_counts() == {k: v for k, v in m2.zone_counts().items() if k in m.zone_counts()}
    assert quality_summary(m2)["inverted_cells"] == 0


@pytest.mark.parametrize("rel", [ELBOW, SPHERE])
def test_real_round_trip(rel, tmp_path):
    p = shared_mesh(rel)
    before = p.read_bytes()
    m = fluent.read(p)
    out = tmp_path / "rt.msh"
    mio.write(m, out, format="fluent")
    m2 = mio.read(out)  # .msh starting with '(' -> fluent
    assert_round_trip(m, m2)
    assert [(z.name, z.kind, z.id, dict(z.meta)) for z in m.zones] == [(z.name, z.kind, z.id, dict(z.meta)) for z in m2.zones]
    assert p.read_bytes() == before
    # deterministic writer; .cas goes to the same writer
    out2 = tmp_path / "rt2.cas"
    mio.write(m, out2)
    assert out2.read_bytes() == out.read_bytes()


# ----------------------------------------------------------------- hand-made 2D
MESH2D = """(0 "hand-made: 1 quad + 2 triangles, hex node ids a..f, node zones out of order")
(1 "test")
(2 2)
(10 (0 1 f 0 2))
(12 (0 1 3 0))
(13 (0 1 8 0))
(10 (2 d f 1 2)(
0.0 1.0
1.0 1.0
2.0 1.0
))
(0 "nodes a b c: the bottom row")
(10 (1 a c 1 2)(
0 0
1 0
2 0
))
(12 (7 1 3 1 0)(
3 1 1
))
(13 (3 1 2 2 0)(
2 b e 1 3
2 b f 3 2
))
(13 (4 3 4 3 2)(
a b 1 0
b c 2 0
))
(13 (5 5 5 5 2)(c f 2 0))
(13 (6 6 7 3 2)(
f e 3 0
e d 1 0
))
(13 (8 8 8 a 2)(
d a 1 0
))
(45 (3 interior int-fluid)())
(45 (4 wall bottom)())
(45 (5 pressure-outlet right)())
(45 (6 wall top)())
(45 (8 velocity-inlet left)())
(39 (7 fluid fluid)(
(material air) (sources? #f) (some-setting "with (parens) inside")
))
"""


def test_hand_2d(tmp_path):
    p = tmp_path / "hand2d.msh"
    p.write_text(MESH2D)
    m = fluent.read(p)
    assert m.dim == 2 and m.gdim == 2
    assert m.points.tolist() == [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]]
    assert m.cell_counts() == {"triangle": 2, "quad": 1}
    q = m.block("quad")[0].tolist()
    assert q in ([0, 1, 4, 3], [1, 4, 3, 0], [4, 3, 0, 1], [3, 0, 1, 4])  # counter-clockwise
    assert sorted(map(sorted, m.block("triangle").tolist())) == [[1, 2, 5], [1, 4, 5]]
    for b in m.cells:
        assert (signed_measure(m.points, b.type, b.data) > 0).all()
    assert total_measure(m) == pytest.approx(2.0, rel=1e-14)
    assert divergence_measure(p) == pytest.approx(2.0, rel=1e-14)
    assert m.zone_counts() == {
        "fluid": {"kind": "cell", "cells": 3},
        "int-fluid": {"kind": "boundary", "faces": 0},
        "bottom": {"kind": "boundary", "faces": 2},
        "right": {"kind": "boundary", "faces": 1},
        "top": {"kind": "boundary", "faces": 2},
        "left": {"kind": "boundary", "faces": 1},
    }
    assert m.zone("left").meta == {"fluent_type": "velocity-inlet", "fluent_bc": 10}
    assert m.zone("fluid").meta == {"fluent_type": "fluid", "fluent_bc": 1}
    # facets outward: the boundary runs counter-clockwise
    lines = m.facets[0].data
    e = m.points[lines[:, 1]] - m.points[lines[:, 0]]
    mid = m.points[lines].mean(axis=1) - m.points.mean(axis=0)
    assert ((e[:, 1] * mid[:, 0] - e[:, 0] * mid[:, 1]) > 0).all()
    out = tmp_path / "rt.msh"
    fluent.write(m, out)
    m2 = fluent.read(out)
    assert_round_trip(m, m2)
    assert [(z.name, z.id) for z in m.zones] == [(z.name, z.id) for z in m2.zones]


def test_write_clockwise_2d_mesh_is_fixed(tmp_path):
    pts = np.array([[0.0, 0], [1, 0], [0, 1]])
    m = HybridMesh(points=pts, cells={"triangle": np.array([[0, 2, 1]])})  # clockwise
    fluent.write(m, tmp_path / "cw.msh")
    m2 = fluent.read(tmp_path / "cw.msh")
    assert signed_measure(m2.points, "triangle", m2.cells[0].data)[0] == pytest.approx(0.5)
    assert m2.zone_counts()["default_boundary"] == {"kind": "boundary", "faces": 3}


# ----------------------------------------------------------------- hand-made 3D
TET = """(0 "one tetrahedron, written by hand")
(2 3)
(10 (0 1 4 0 3))
(10 (1 1 4 1 3)
(
0 0 0
1 0 0
0 1 0
0 0 1))
(12 (2 1 1 1 2))
(13 (3 1 4 3 3)(
1 2 3 1 0
1 4 2 1 0
1 3 4 1 0
2 4 3 1 0
))
(45 (2 fluid solid-block)())
(45 (3 wall skin)())
"""


def test_hand_tet(tmp_path):
    p = tmp_path / "tet.msh"
    p.write_text(TET)
    m = fluent.read(p)
    assert m.cell_counts() == {"tetra": 1}
    assert sorted(m.cells[0].data[0].tolist()) == [0, 1, 2, 3]
    assert signed_measure(m.points, "tetra", m.cells[0].data)[0] == pytest.approx(1 / 6, rel=1e-14)
    assert m.facet_counts() == {"triangle": 4}
    # stored outward
    f = m.facets[0].data
    P = m.points
    n = np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]])
    assert ((n * (P[f].mean(axis=1) - P.mean(axis=0))).sum(axis=1) > 0).all()
    fluent.write(m, tmp_path / "rt.msh")
    assert_round_trip(m, fluent.read(tmp_path / "rt.msh"))


def _face_lines(pts, faces, cellsets, mixed):
    """Fluent face lines for faces given in any orientation: c0 = the cell the
    right-hand normal points into (decided from centroids, not by our writer)."""
    cent = {c: pts[list(s)].mean(axis=0) for c, s in cellsets.items()}
    out = []
    for f in faces:
        inc = [c for c, s in cellsets.items() if set(f) <= s]
        q = pts[list(f)]
        n = np.cross(q[1] - q[0], q[2] - q[0])
        m = q.mean(axis=0)
        into = {c: float(n @ (cent[c] - m)) > 0 for c in inc}
        if len(inc) == 1:
            c = inc[0]
            ff = list(f) if into[c] else list(f)[::-1]
            c0, c1 = c, 0
        else:
            a, b = inc
            ff = list(f)
            c0, c1 = (a, b) if into[a] else (b, a)
        pre = f"{len(ff)} " if mixed else ""
        out.append(pre + " ".join(f"{i + 1:x}" for i in ff) + f" {c0:x} {c1:x}")
    return out


def test_hand_pyramid_tet_mixed_faces(tmp_path):
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1], [2, 0.5, 0.5]], float)
    cellsets = {1: {0, 1, 2, 3, 4}, 2: {1, 2, 4, 5}}
    faces = [(0, 1, 2, 3), (0, 1, 4), (2, 3, 4), (3, 0, 4), (1, 2, 4), (1, 5, 2), (1, 4, 5), (2, 5, 4)]
    lines = _face_lines(pts, faces, cellsets, mixed=True)
    interior = [ln for ln, f in zip(lines, faces) if f == (1, 2, 4)]
    bnd = [ln for ln, f in zip(lines, faces) if f != (1, 2, 4)]
    txt = "(2 3)\n(10 (1 1 6 1 3)(\n" + "\n".join(" ".join(map(repr, p.tolist())) for p in pts) + "\n))\n"
    txt += "(12 (4 1 2 1 0)(5 2))\n"
    txt += f"(13 (5 1 1 2 0)(\n{interior[0]}\n))\n"
    txt += "(13 (6 2 8 3 0)(\n" + "\n".join(bnd) + "\n))\n"
    txt += "(45 (4 fluid fluid)())\n(45 (5 interior interior-5)())\n(45 (6 wall walls)())\n"
    # case-file settings around the mesh: skipped as balanced expressions (strings may hold parens)
    txt = '(1 "case")\n(0 "Variables:")\n(37 (\n(rp-seg? #t)\n(title "a ) b (")\n(nested ((1 2) (3 (4))))\n))\n' + txt
    txt += "(64 (6 (boundary-layer (rows 3))))\n(40 (x \"y\"))\n"
    p = tmp_path / "pt.cas"
    p.write_text(txt)
    before = p.read_bytes()
    m = mio.read(p)
    assert m.cell_counts() == {"tetra": 1, "pyramid": 1}
    pyr = m.block("pyramid")[0]
    assert pyr[4] == 4 and sorted(pyr[:4].tolist()) == [0, 1, 2, 3]
    assert signed_measure(m.points, "pyramid", m.block("pyramid"))[0] == pytest.approx(1 / 3, rel=1e-14)
    vt = abs(np.linalg.det(pts[[2, 4, 5]] - pts[1])) / 6
    assert signed_measure(m.points, "tetra", m.block("tetra"))[0] == pytest.approx(vt, rel=1e-14)
    assert m.facet_counts() == {"triangle": 6, "quad": 1}
    assert quality_summary(m)["inverted_cells"] == 0
    assert total_measure(m) == pytest.approx(divergence_measure(p), rel=1e-12)
    assert [z.name for z in m.zones] == ["fluid", "interior-5", "walls"]
    fluent.write(m, tmp_path / "rt.cas")
    assert_round_trip(m, mio.read(tmp_path / "rt.cas"))
    assert p.read_bytes() == before


def all_types_mesh():
    """hex [0,1]^3 + pyramid on top + wedge on the x=1 side + tet on the pyramid."""
    pts = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1],
         [0.5, 0.5, 1.5], [2, 0, 0.5], [2, 1, 0.5], [1.3, 0.5, 1.6]], float)
    hexa = np.array([[0, 1, 2, 3, 4, 5, 6, 7]])
    pyr = np.array([[4, 5, 6, 7, 8]])
    wedge = np.array([[1, 9, 5, 2, 10, 6]])
    tet = np.array([[5, 6, 8, 11]])
    if signed_measure(pts, "tetra", tet)[0] < 0:
        tet = tet[:, [0, 2, 1, 3]]
    cells = {"tetra": tet, "pyramid": pyr, "wedge": wedge, "hexahedron": hexa}
    cz = (np.array([20]), np.array([20]), np.array([10]), np.array([10]))
    # [4, 5, 6, 7]: the hex/pyramid interface, tagged as an internal wall (a baffle)
    facets = {"quad": np.array([[0, 3, 2, 1], [9, 10, 6, 5], [4, 5, 6, 7]]), "triangle": np.array([[6, 11, 8]])}
    fz = (np.array([30, 31, 32]), np.array([31]))
    zones = (
        Zone("fluid", "cell", 10, {"fluent_type": "fluid"}),
        Zone("solid", "cell", 20, {"fluent_type": "solid"}),
        Zone("floor", "boundary", 30, {"fluent_type": "wall"}),
        Zone("mixed", "boundary", 31, {"fluent_type": "pressure-far-field"}),
        Zone("baffle", "boundary", 32, {"fluent_type": "wall"}),
    )
    return HybridMesh(points=pts, cells=cells, cell_zone=cz, facets=facets, facet_zone=fz, zones=zones)


def test_all_cell_types_round_trip(tmp_path):
    m = all_types_mesh()
    assert quality_summary(m)["inverted_cells"] == 0
    out = tmp_path / "all.msh"
    fluent.write(m, out)
    m2 = fluent.read(out)
    assert_round_trip(m, m2, exact_facets=False)
    assert m2.cell_counts() == {"tetra": 1, "pyramid": 1, "wedge": 1, "hexahedron": 1}
    # VTK order and orientation: same signed volumes as the input cells
    for t in m.cell_counts():
        assert signed_measure(m2.points, t, m2.block(t)) == pytest.approx(signed_measure(m.points, t, m.block(t)), rel=1e-14)
    # wedge: base 0,1,2 and top 3,4,5 are the two triangles, 3 above 0 (same edge)
    w = m2.block("wedge")[0]
    assert {frozenset(w[:3]), frozenset(w[3:])} == {frozenset({1, 9, 5}), frozenset({2, 10, 6})}
    assert {frozenset(p) for p in zip(w[:3], w[3:])} == {frozenset({1, 2}), frozenset({9, 10}), frozenset({5, 6})}
    zc = m2.zone_counts()
    assert zc["fluid"] == {"kind": "cell", "cells": 2} and zc["solid"] == {"kind": "cell", "cells": 2}
    assert zc["floor"]["faces"] == 1 and zc["mixed"]["faces"] == 2 and zc["baffle"]["faces"] == 1
    # 20 cell faces, 3 shared -> 14 boundary faces, 3 of them tagged
    assert zc["default_boundary"]["faces"] == 11
    assert zc["interior"]["faces"] == 0
    # the baffle face keeps both cells: 2 interior faces + the baffle in the file
    nodes, faces, _, _ = raw_parse(out)
    by_bc = {bc: rows for _, _, _, bc, rows in faces}
    assert len(by_bc[2]) == 2
    assert all(c0 and c1 for _, c0, c1 in by_bc[2])
    (baffle_rows,) = [rows for zid, _, _, _, rows in faces if zid == 32]
    assert [(sorted(nn), bool(c0 and c1)) for nn, c0, c1 in baffle_rows] == [([5, 6, 7, 8], True)]
    assert m2.zone("mixed").meta["fluent_type"] == "pressure-far-field"
    assert m2.zone("mixed").meta["fluent_bc"] == 9
    assert m2.zone("interior").meta["fluent_type"] == "interior"
    assert total_measure(m2) == pytest.approx(divergence_measure(out), rel=1e-12)
    # second trip is exact
    fluent.write(m2, tmp_path / "all2.msh")
    m3 = fluent.read(tmp_path / "all2.msh")
    assert_round_trip(m2, m3)
    assert all(np.array_equal(a.data, b.data) for a, b in zip(m2.cells, m3.cells))


# ----------------------------------------------------------------- errors
def _broken(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def test_errors_cli(tmp_path):
    cases = []
    cases.append((_broken(tmp_path, "trunc.msh", TET[: TET.index("2 4 3 1 0")]), "never closed"))
    cases.append((_broken(tmp_path, "unbal.msh", TET.replace("(2 3)", "(2 3))")), "unbalanced"))
    cases.append((_broken(tmp_path, "badhex.msh", TET.replace("1 4 2 1 0", "1 4 zz 1 0")), "'zz'"))
    cases.append((_broken(tmp_path, "range.msh", TET.replace("1 4 2 1 0", "1 9 2 1 0")), "out of range"))
    cases.append((_broken(tmp_path, "binary.msh", TET.encode().replace(b"(13 (3 1 4 3 3)(", b"(3013 (3 1 4 3 3)(\x01\x00\x00)\x00") ), "binary"))
    cases.append((_broken(tmp_path, "short.msh", TET.replace("(13 (3 1 4 3 3)", "(13 (3 1 5 3 3)")), "5 faces announced"))
    cases.append((_broken(tmp_path, "nofit.msh", TET.replace("2 4 3 1 0\n", "").replace("(13 (3 1 4", "(13 (3 1 3")), "no 3D cell type"))
    cases.append((_broken(tmp_path, "nocell.msh", TET.replace(" 1 0\n", " 0 0\n")), "no cells"))
    for p, what in cases:
        msg = assert_cli_error("info", p, contains=str(p))
        assert what in msg, msg
        assert re.search(re.escape(str(p)) + r":\d+: ", msg) or what in ("no cells",), msg


def test_error_lines(tmp_path):
    p = _broken(tmp_path, "badhex.msh", TET.replace("1 4 2 1 0", "1 4 zz 1 0"))
    with pytest.raises(MeshFormatError) as e:
        fluent.read(p)
    assert e.value.line == TET.splitlines().index("1 4 2 1 0") + 1
    p = _broken(tmp_path, "range.msh", TET.replace("1 3 4 1 0", "1 3 1f 1 0"))
    with pytest.raises(MeshFormatError, match="1f") as e:
        fluent.read(p)
    assert e.value.line == TET.splitlines().index("1 3 4 1 0") + 1


def test_declared_type_mismatch(tmp_path):
    p = _broken(tmp_path, "decl.msh", TET.replace("(12 (2 1 1 1 2))", "(12 (2 1 1 1 4))"))
    with pytest.raises(MeshFormatError, match="declared element type 4") as e:
        fluent.read(p)
    assert e.value.line == TET.splitlines().index("(12 (2 1 1 1 2))") + 1


def test_periodic_section_warns(tmp_path):
    p = _broken(tmp_path, "per.msh", TET + "(18 (1 2 3 4)(\n1 2\n))\n")
    with pytest.warns(UserWarning, match="periodic"):
        m = fluent.read(p)
    assert m.cell_counts() == {"tetra": 1}


def test_inverted_cells_written_mirrored(tmp_path):
    m = all_types_mesh()
    hexa = m.block("hexahedron")[:, [0, 3, 2, 1, 4, 7, 6, 5]]  # mirrored: negative volume
    blocks = [(b.type, hexa if b.type == "hexahedron" else b.data) for b in m.cells]
    bad = m.replace(cells=blocks)
    assert quality_summary(bad)["inverted_cells"] == 1
    with pytest.warns(UserWarning, match="1 of 4 cells have a negative signed volume"):
        fluent.write(bad, tmp_path / "inv.msh")
    m2 = fluent.read(tmp_path / "inv.msh")
    assert quality_summary(m2)["inverted_cells"] == 0
    assert signed_measure(m2.points, "hexahedron", m2.block("hexahedron"))[0] == pytest.approx(1.0)
