"""VTU/VTK and Medit (meshio-based): round trips, zones, foreign files, errors."""

from __future__ import annotations

import hashlib
import re

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.io.medit import read_sol
from metriccoarsen.model.mesh import HybridMesh, Zone

from helpers import assert_cli_error
from conftest import shared_mesh


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _same(a: HybridMesh, b: HybridMesh, *, data=True):
    assert np.array_equal(a.points, b.points)
    assert [(c.type, len(c)) for c in a.cells] == [(c.type, len(c)) for c in b.cells]
    assert [(c.type, len(c)) for c in a.facets] == [(c.type, len(c)) for c in b.facets]
    for x, y in zip(a.cells + a.facets, b.cells + b.facets):
        assert np.array_equal(x.data, y.data)
    for x, y in zip(a.cell_zone + a.facet_zone, b.cell_zone + b.facet_zone):
        assert np.array_equal(x, y)
    assert [(z.name, z.kind, z.id) for z in a.zones] == [(z.name, z.kind, z.id) for z in b.zones]
    if data:
        assert sorted(a.point_data) == sorted(b.point_data)
        for k in a.point_data:
            assert np.array_equal(a.point_data[k], b.point_data[k])
        assert sorted(a.cell_data) == sorted(b.cell_data)
        for k in a.cell_data:
            for x, y in zip(a.cell_data[k], b.cell_data[k]):
                assert np.array_equal(x, y)


def _hybrid2d():
    # 2 triangles + 1 quad, lines on the boundary, names with spaces and quotes
    pts = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1.5]])
    return HybridMesh(
        points=pts,
        cells=[("triangle", [[0, 1, 4], [0, 4, 3]]), ("quad", [[1, 2, 5, 4]])],
        facets=[("line", [[0, 1], [1, 2], [2, 5], [3, 0]])],
        cell_zone=[np.array([0, 0]), np.array([7])],
        facet_zone=[np.array([2, 2, 3, 3])],
        zones=(Zone("fluid a", "cell", 0), Zone('wall "x"', "boundary", 2), Zone("in/out", "boundary", 3),
               Zone("solid", "cell", 7)),
        point_data={"p": np.arange(6.0), "v": np.arange(12.0).reshape(6, 2)},
        cell_data={"q": (np.array([1.5, 2.5]), np.array([3.5])), "k": (np.array([1, 2]), np.array([3]))},
    )


@pytest.mark.parametrize("ext", ["vtu", "vtk"])
def test_vtk_round_trip_synthetic(tmp_path, ext):
    m = _hybrid2d()
    f = tmp_path / f"a.{ext}"
    mc.write(m, f)
    r = mc.read(f)
    assert r.points.shape == (6, 2)
    _same(m, r)
    assert m.fingerprint() == r.fingerprint()


@pytest.mark.parametrize("ext", ["vtu", "vtk"])
def test_vtk_round_trip_real_hybrid(tmp_path, ext):
    p = shared_mesh("openfoam13/mesh-test-2.4.1-small.msh")
    before = _sha(p)
    m = mc.read(p)
    m = m.replace(point_data={"x": m.points[:, 0].copy()})
    f = tmp_path / f"b.{ext}"
    mc.write(m, f)
    r = mc.read(f)
    _same(m, r)
    assert [z.meta for z in r.zones] == [z.meta for z in m.zones]
    assert r.cell_counts() == {"wedge": 3900, "hexahedron": 11700}
    assert _sha(p) == before


def test_foreign_vtu_with_gmsh_physical(tmp_path):
    meshio = pytest.importorskip("meshio")
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    mm = meshio.Mesh(pts, [("line", np.array([[0, 1], [1, 2]])), ("triangle", np.array([[0, 1, 2], [0, 2, 3]])),
                           ("vertex", np.array([[0]]))],
                     cell_data={"gmsh:physical": [np.array([1, 4]), np.array([1, 2]), np.array([9])]})
    f = tmp_path / "foreign.vtu"
    meshio.write(f, mm)
    m = mc.read(f)
    assert m.points.shape == (4, 2)
    assert m.cell_counts() == {"triangle": 2} and m.facet_counts() == {"line": 2}
    zc = m.zone_counts()
    assert zc["zone_1"] == {"kind": "cell", "cells": 1}
    assert zc["zone_2"] == {"kind": "cell", "cells": 1}
    assert zc["zone_4"] == {"kind": "boundary", "faces": 1}
    # boundary tag 1 clashes with the cell zone 1: new id, name kept apart
    b1 = [z for z in m.zones if z.kind == "boundary" and z.meta["tag"] == 1][0]
    assert b1.id not in (1, 2, 4) and zc[b1.name] == {"kind": "boundary", "faces": 1}


def test_foreign_vtu_without_tags(tmp_path):
    meshio = pytest.importorskip("meshio")
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    mm = meshio.Mesh(pts, [("tetra", np.array([[0, 1, 2, 3]])), ("triangle", np.array([[0, 2, 1]]))])
    f = tmp_path / "plain.vtu"
    meshio.write(f, mm)
    m = mc.read(f)
    assert m.dim == 3 and m.n_cells == 1 and m.n_facets == 1
    assert [z.kind for z in m.zones] == ["cell", "boundary"]


@pytest.mark.parametrize("rel, tets, tris", [
    ("ugawg/cube__cube-linear-00.mesh", None, None),
    ("ugawg/cube-cylinder__cube-cylinder.meshb", None, None),
])
def test_medit_real_files(tmp_path, rel, tets, tris):
    p = shared_mesh(rel)
    before = _sha(p)
    m = mc.read(p)
    if p.suffix == ".mesh":
        text = p.read_text()

        def count(kw):
            return int(re.search(rf"^\s*{kw}\s*\n\s*(\d+)", text, re.M).group(1))

        assert m.n_points == count("Vertices")
        assert m.cell_counts() == {"tetra": count("Tetrahedra")}
        assert m.facet_counts() == {"triangle": count("Triangles")}
        # refs from the raw text: last column of the Triangles rows
        lines = text.split("Triangles")[1].split("\n")[2 : 2 + count("Triangles")]
        refs = np.array([int(ln.split()[-1]) for ln in lines])
        zc = m.zone_counts()
        for r in np.unique(refs):
            assert zc[f"zone_{r}"]["faces"] == int((refs == r).sum())
    else:
        assert m.n_points == 286
        assert m.cell_counts() == {"tetra": 952} and m.facet_counts() == {"triangle": 418}
    assert sum(v.get("faces", 0) for v in m.zone_counts().values()) == m.n_facets
    for ext in ("mesh", "meshb"):
        f = tmp_path / f"rt.{ext}"
        mc.write(m, f)
        _same(m, mc.read(f))
    assert _sha(p) == before


def test_medit_hybrid_round_trip(tmp_path):
    m = _hybrid2d().replace(point_data={}, cell_data={})
    f = tmp_path / "h.mesh"
    mc.write(m, f)
    r = mc.read(f)
    # Medit has no names: zone_<ref>, ids and counts kept
    assert [(z.kind, z.id) for z in r.zones] == [("cell", 0), ("cell", 7), ("boundary", 2), ("boundary", 3)]
    assert [z.name for z in r.zones] == ["zone_0", "zone_7", "zone_2", "zone_3"]
    mc.write(r, tmp_path / "h2.mesh")
    _same(r, mc.read(tmp_path / "h2.mesh"))


def test_read_sol():
    p = shared_mesh("ugawg/cube__cube-linear-00.sol")
    s = read_sol(p)
    assert s.shape == (64, 6)
    first = [float(x) for x in p.read_text().split("1 3")[1].split()[:6]]
    assert np.array_equal(s[0], first)


def test_broken_vtu_and_medit(tmp_path):
    f = tmp_path / "garbage.vtu"
    f.write_bytes(b"\x00\x01\xffgarbage" * 50)
    assert_cli_error("info", f, contains=str(f))
    with pytest.raises(mc.MeshFormatError):
        mc.read(f)
    g = tmp_path / "trunc.vtk"
    mc.write(_hybrid2d(), g)
    g.write_bytes(g.read_bytes()[:300])
    assert_cli_error("info", g, contains=str(g))
    h = tmp_path / "bad.mesh"
    h.write_text("MeshVersionFormatted 2\nDimension 3\nVertices\n4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n"
                 "Tetrahedra\n1\n1 2 3 4 0\nEnd\n")
    assert_cli_error("info", h, contains=str(h))
