"""Gmsh .msh reader/writer: real files, gmsh-generated meshes, round trips, errors."""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from collections import Counter

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model.geometry import inverted_mask
from metriccoarsen.io import gmsh as G
from metriccoarsen.model import topology
from metriccoarsen.model.mesh import HybridMesh, Zone

from builders import hex_lattice
from helpers import assert_cli_error, run_cli
from conftest import shared_mesh

gmsh = pytest.importorskip("gmsh")

GMSH_NAME = {1: "line", 2: "triangle", 3: "quad", 4: "tetra", 5: "hexahedron", 6: "wedge", 7: "pyramid"}


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _raw_v2_counts(path):
    """Independent count from the raw text of a 2.x file: nodes, element type histogram
    of $Elements, physical tag per type, physical names."""
    text = path.read_text()
    nodes = int(text.split("$Nodes")[1].split()[0])
    body = text.split("$Elements")[1].split("$EndElements")[0].strip().splitlines()[1:]
    hist = Counter()
    phys = Counter()
    for ln in body:
        f = ln.split()
        hist[int(f[1])] += 1
        phys[(int(f[1]), int(f[3]))] += 1
    names = {}
    if "$PhysicalNames" in text:
        for ln in text.split("$PhysicalNames")[1].split("$EndPhysicalNames")[0].strip().splitlines()[1:]:
            d, t, n = re.match(r'(\d+) (\d+) "(.*)"', ln).groups()
            names[(int(d), int(t))] = n
    return nodes, hist, phys, names


def _assert_no_inverted(m):
    for b in m.cells:
        assert int(inverted_mask(m.points, b.type, b.data).sum()) == 0, b.type


def _assert_same_mesh(a: HybridMesh, b: HybridMesh):
    assert np.array_equal(a.points, b.points)
    assert [c.type for c in a.cells] == [c.type for c in b.cells]
    assert [c.type for c in a.facets] == [c.type for c in b.facets]
    for x, y in zip(a.cells + a.facets, b.cells + b.facets):
        assert np.array_equal(x.data, y.data)
    for x, y in zip(a.cell_zone + a.facet_zone, b.cell_zone + b.facet_zone):
        assert np.array_equal(x, y)
    assert [(z.name, z.kind, z.id) for z in a.zones] == [(z.name, z.kind, z.id) for z in b.zones]


# --------------------------------------------------------------- real file
def test_mesh_test_241_counts_match_raw_text_and_cli():
    p = shared_mesh("openfoam13/mesh-test-2.4.1-small.msh")
    before = _sha(p)
    nodes, hist, phys, names = _raw_v2_counts(p)
    m = mc.read(p)
    assert m.dim == 3
    assert m.n_points == nodes == 16040
    assert m.cell_counts() == {"hexahedron": hist[5], "wedge": hist[6]}
    assert m.facet_counts() == {"quad": hist[3], "triangle": hist[2]}
    assert sorted(z.name for z in m.zones) == sorted(names.values())
    # zone sizes from the raw physical tags
    for z in m.zones:
        dim, tag = z.meta["gmsh_dim"], z.meta["gmsh_tag"]
        assert names[(dim, tag)] == z.name
        want = sum(c for (t, ph), c in phys.items() if ph == tag and (t in (5, 6)) == (dim == 3))
        got = m.zone_counts()[z.name]
        assert got.get("cells", got.get("faces")) == want
    _assert_no_inverted(m)
    r = run_cli("info", p, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["format"] == "gmsh"
    assert d["points"] == nodes
    assert d["cells"] == {"hexahedron": hist[5], "wedge": hist[6]}
    assert d["boundary_faces"] == {"quad": hist[3], "triangle": hist[2]}
    assert set(d["zones"]) == set(names.values())
    assert d["inverted_cells"] == 0
    assert _sha(p) == before


def test_prism_permutation_is_needed():
    """Without the 1<->2, 4<->5 swap every wedge of the real file would be inverted."""
    p = shared_mesh("openfoam13/mesh-test-2.4.1-small.msh")
    m = mc.read(p)
    w = m.block("wedge")
    assert int(inverted_mask(m.points, "wedge", w).sum()) == 0
    assert int(inverted_mask(m.points, "wedge", w[:, G.WEDGE_PERM]).sum()) == len(w)


def test_real_file_round_trip(tmp_path):
    p = shared_mesh("openfoam13/mesh-test-2.4.1-small.msh")
    before = _sha(p)
    m = mc.read(p)
    out = tmp_path / "rt.msh"
    mc.write(m, out)
    _assert_same_mesh(m, mc.read(out))
    assert _sha(p) == before


# --------------------------------------------------------------- gmsh-made meshes
def _make(dim, out):
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("m")
        geo = gmsh.model.geo
        p = [geo.addPoint(x, y, 0, 0.25) for x, y in [(0, 0), (1, 0), (2, 0), (2, 1), (1, 1), (0, 1)]]
        l = [geo.addLine(p[i], p[(i + 1) % 6]) for i in range(6)]
        mid = geo.addLine(p[1], p[4])
        s1 = geo.addPlaneSurface([geo.addCurveLoop([l[0], mid, l[4], l[5]])])
        s2 = geo.addPlaneSurface([geo.addCurveLoop([l[1], l[2], l[3], -mid])])
        geo.mesh.setRecombine(2, s2)  # right half quads, left half triangles
        if dim == 3:
            ex = geo.extrude([(2, s1), (2, s2)], 0, 0, 0.5, numElements=[3], recombine=True)
        geo.synchronize()
        if dim == 2:
            gmsh.model.addPhysicalGroup(2, [s1], 1, "tri_zone")
            gmsh.model.addPhysicalGroup(2, [s2], 2, "quad_zone")
            gmsh.model.addPhysicalGroup(1, [l[5]], 1, "inlet")  # tag 1 in both dimensions
            gmsh.model.addPhysicalGroup(1, [l[2]], 3, "outlet")
            gmsh.model.addPhysicalGroup(1, [l[0], l[1], l[3], l[4]], 4, "walls")
        else:
            vols = [e[1] for e in ex if e[0] == 3]
            tops = [e[1] for e in ex if e[0] == 2][:1]
            gmsh.model.addPhysicalGroup(3, vols, 1, "block")
            gmsh.model.addPhysicalGroup(2, [s1, s2], 1, "bottom")
            gmsh.model.addPhysicalGroup(2, tops, 7)  # unnamed -> zone_7
        gmsh.model.mesh.generate(dim)
        files = {}
        for v in (2.2, 4.1):
            gmsh.option.setNumber("Mesh.MshFileVersion", v)
            f = out / f"m{dim}d_{v}.msh"
            gmsh.write(str(f))
            files[v] = f
    finally:
        gmsh.finalize()
    return files


def _gmsh_report(path):
    """Counts and physical groups as the gmsh API reports them."""
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(path))
        counts = {}
        for d in (1, 2, 3):
            types, tags, _ = gmsh.model.mesh.getElements(d)
            for t, tg in zip(types, tags):
                counts[(d, GMSH_NAME[int(t)])] = counts.get((d, GMSH_NAME[int(t)]), 0) + len(tg)
        groups = {}
        for d, t in gmsh.model.getPhysicalGroups():
            n = 0
            for e in gmsh.model.getEntitiesForPhysicalGroup(d, t):
                _, tags, _ = gmsh.model.mesh.getElements(d, e)
                n += sum(len(x) for x in tags)
            groups[(d, t)] = (gmsh.model.getPhysicalName(d, t), n)
        nodes = len(gmsh.model.mesh.getNodes()[0])
    finally:
        gmsh.finalize()
    return nodes, counts, groups


@pytest.fixture(scope="module")
def gmsh_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("gmsh")
    return {2: _make(2, d), 3: _make(3, d)}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("version", [2.2, 4.1])
def test_gmsh_generated_matches_gmsh_api(gmsh_files, dim, version):
    f = gmsh_files[dim][version]
    nodes, counts, groups = _gmsh_report(f)
    m = mc.read(f)
    assert m.dim == dim
    assert m.n_points == nodes
    assert m.points.shape[1] == dim  # 2D meshes get (N, 2) points
    want_cells = {t: n for (d, t), n in counts.items() if d == dim}
    assert m.cell_counts() == want_cells
    if dim == 2:
        assert set(want_cells) == {"triangle", "quad"}
    else:
        assert set(want_cells) == {"wedge", "hexahedron"}
    zc = m.zone_counts()
    assert len(m.zones) == len(groups)
    for (d, t), (name, n) in groups.items():
        zname = name or f"zone_{t}"
        assert zc[zname] == ({"kind": "cell", "cells": n} if d == dim else {"kind": "boundary", "faces": n})
        z = m.zone(zname)
        assert z.meta == {"gmsh_dim": d, "gmsh_tag": t}
    ids = [z.id for z in m.zones]
    assert len(set(ids)) == len(ids)
    # the tag shared by two dimensions: cell zone keeps it, boundary zone gets a fresh id
    cz = [z for z in m.zones if z.kind == "cell" and z.meta.get("gmsh_tag") == 1][0]
    bz = [z for z in m.zones if z.kind == "boundary" and z.meta.get("gmsh_tag") == 1][0]
    assert cz.id == 1 and bz.id != 1
    _assert_no_inverted(m)


@pytest.mark.parametrize("dim", [2, 3])
def test_written_file_read_by_gmsh_and_round_trip(gmsh_files, dim, tmp_path):
    src = gmsh_files[dim][4.1]
    before = _sha(src)
    m = mc.read(src)
    out = tmp_path / "ours.msh"
    mc.write(m, out)
    assert out.read_text().startswith("$MeshFormat\n2.2 0 8\n")
    m2 = mc.read(out)
    _assert_same_mesh(m, m2)
    assert _sha(src) == before
    # the real gmsh reads our file with the same counts and physical groups
    n0, c0, g0 = _gmsh_report(src)
    n1, c1, g1 = _gmsh_report(out)
    assert n1 == n0
    assert {k: v for k, v in c1.items() if k[0] >= dim - 1} == {k: v for k, v in c0.items() if k[0] >= dim - 1}
    # unnamed groups get their zone name written
    assert g1 == {k: (name or f"zone_{k[1]}", n) for k, (name, n) in g0.items()}
    _assert_no_inverted(m2)


def test_noncontiguous_tags_default_zone_and_dropped_facets(tmp_path):
    # no physical group anywhere: the cells go to the default zone, the line on
    # the boundary is kept in an unnamed zone, the diagonal inside is dropped
    f = tmp_path / "a.msh"
    f.write_text(
        "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n4\n"
        "10 0 0 0\n20 1 0 0\n30 1 1 0\n40 0 1 0\n$EndNodes\n"
        "$Elements\n5\n"
        "1 2 2 0 1 10 20 30\n"
        "2 2 2 0 1 10 30 40\n"
        "3 1 2 0 1 10 20\n"
        "5 1 2 0 2 10 30\n"
        "4 15 2 0 1 10\n$EndElements\n"
    )
    with pytest.warns(UserWarning, match="1 boundary elements without a physical group were dropped"):
        m = mc.read(f)
    assert m.points.shape == (4, 2)
    assert np.array_equal(m.cells[0].data, [[0, 1, 2], [0, 2, 3]])
    assert np.array_equal(m.facets[0].data, [[0, 1]])
    assert [(z.name, z.kind, z.id) for z in m.zones] == [("fluid", "cell", 0), ("boundary_0", "boundary", 1)]
    out = tmp_path / "b.msh"
    mc.write(m, out)
    _assert_same_mesh(m, mc.read(out))


def test_entities_without_physical_groups_keep_the_boundary(tmp_path):
    # a real mesh written with its groups taken away: one unnamed zone per
    # entity, every boundary element kept; with no boundary elements at all,
    # the free faces of the cells
    src = shared_mesh("openfoam13/mesh-test-2.4.1-small.msh")
    m = mc.read(src)
    mc.write(m, tmp_path / "in.msh")
    head, rest = (tmp_path / "in.msh").read_text().split("$Elements\n", 1)
    body, tail = rest.split("$EndElements", 1)
    lines = body.strip().split("\n")
    rows = [ln.split() for ln in lines[1:]]
    for r in rows:
        r[3] = "0"  # physical tag 0, elementary entity kept
    head = re.sub(r"\$PhysicalNames.*?\$EndPhysicalNames\n", "", head, flags=re.S)
    n_f = m.n_facets
    (tmp_path / "nophys.msh").write_text(
        head + "$Elements\n" + lines[0] + "\n" + "\n".join(" ".join(r) for r in rows) + "\n$EndElements" + tail)
    (tmp_path / "nobnd.msh").write_text(
        head + f"$Elements\n{len(rows) - n_f}\n" + "\n".join(" ".join(r) for r in rows[n_f:]) + "\n$EndElements" + tail)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is dropped
        a = mc.read(tmp_path / "nophys.msh")
        b = mc.read(tmp_path / "nobnd.msh")
    named = [z for z in m.zones if z.kind == "boundary"]
    unnamed = [z for z in a.zones if z.kind == "boundary"]
    assert [z.name for z in unnamed] == [f"boundary_{i}" for i in range(len(named))]
    assert sorted(c["faces"] for c in a.zone_counts().values() if c["kind"] == "boundary") == \
        sorted(c["faces"] for c in m.zone_counts().values() if c["kind"] == "boundary")
    for x in (a, b):
        assert {t.type: len(t) for t in x.facets} == {t.type: len(t) for t in m.facets}
        assert x.n_facets == 4700
    assert [z.name for z in b.zones if z.kind == "boundary"] == ["boundary_0"]
    # and the level keeps the boundary tagged
    lv = mc.coarsen(b, levels=1).meshes[0]
    assert sum(len(f) for f in topology.boundary_faces(lv).values()) == lv.n_facets > 0


def test_write_mesh_from_arrays_assigns_positive_tags(tmp_path):
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    m = HybridMesh(points=pts, cells=[("quad", [[0, 1, 2, 3]])], facets=[("line", [[0, 1], [1, 2]])],
                   cell_zone=[np.array([0])], facet_zone=[np.array([3, 5])],
                   zones=(Zone("inside", "cell", 0), Zone("a", "boundary", 3), Zone("b", "boundary", 5)))
    tags = G.physical_tags(m)
    assert tags[3] == 3 and tags[5] == 5 and tags[0] > 0
    out = tmp_path / "c.msh"
    mc.write(m, out)
    m2 = mc.read(out)
    assert [(z.name, z.kind) for z in m2.zones] == [("inside", "cell"), ("a", "boundary"), ("b", "boundary")]
    assert m2.zone_counts() == m.zone_counts()
    assert np.array_equal(m2.points, pts)


def test_large_file_reads_fast(tmp_path):
    import time

    n = 60  # 216k hexes + boundary
    x = np.linspace(0, 1, n + 1)
    pts, _, hexes = hex_lattice(x, x, x)
    m = HybridMesh(points=pts, cells=[("hexahedron", hexes)])
    out = tmp_path / "big.msh"
    mc.write(m, out)
    t = time.perf_counter()
    m2 = mc.read(out)
    dt = time.perf_counter() - t
    assert m2.n_cells == n**3
    assert np.array_equal(m2.cells[0].data, hexes)
    assert dt < 5.0, dt


# --------------------------------------------------------------- errors
_GOOD = ("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 0 0 0\n2 1 0 0\n3 0 1 0\n$EndNodes\n"
         "$Elements\n1\n1 2 2 1 1 1 2 3\n$EndElements\n")


@pytest.mark.parametrize(
    "text, contains",
    [
        (_GOOD.replace("1 2 2 1 1 1 2 3\n$EndElements\n", "1 2 2 1 1 1 2"), "not terminated"),
        (_GOOD.replace("1 2 2 1 1 1 2 3", "1 9 2 1 1 1 2 3 4 5 6"), "unsupported Gmsh element type 9"),
        (_GOOD.replace("2 1 0 0", "2 1 zz 0"), "bad token 'zz'"),
        (_GOOD.replace("1 2 2 1 1 1 2 3", "1 2 2 1 1 1 2 7"), "undefined node 7"),
        (_GOOD.replace("1 2 2 1 1 1 2 3", "1 2 2 1 1 1 2"), "expected 8"),
        (_GOOD.replace("2.2 0 8", "2.2 1 8"), "binary"),
        (_GOOD.replace("2.2 0 8", "3.0 0 8"), "unsupported Gmsh format version"),
        ("hello\n", "no $MeshFormat"),
    ],
)
def test_broken_files(tmp_path, text, contains):
    f = tmp_path / "bad.msh"
    f.write_text(text)
    with pytest.raises(mc.MeshFormatError, match=re.escape(contains)) as e:
        mc.read(f)
    assert str(f) in str(e.value)
    msg = assert_cli_error("info", f, contains=contains)
    assert str(f) in msg


def test_error_names_line(tmp_path):
    f = tmp_path / "bad.msh"
    f.write_text(_GOOD.replace("1 2 2 1 1 1 2 3", "1 9 2 1 1 1 2 3 4 5 6"))
    with pytest.raises(mc.MeshFormatError) as e:
        mc.read(f)
    assert e.value.line == 12


def test_41_truncated_elements(tmp_path, gmsh_files):
    text = gmsh_files[2][4.1].read_text()
    body = text.split("$Elements\n")[1].split("$EndElements")[0].splitlines()
    cut = text.split("$Elements\n")[0] + "$Elements\n" + "\n".join(body[:-3]) + "\n$EndElements\n"
    f = tmp_path / "t41.msh"
    f.write_text(cut)
    assert_cli_error("info", f, contains="truncated or malformed $Elements")
