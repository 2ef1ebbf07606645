"""Surface formats OBJ/PLY/OFF/STL: real files against raw counts, round trips, errors."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.model.mesh import HybridMesh

from helpers import assert_cli_error, run_cli
from conftest import shared_mesh


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _raw_off(p):
    """Independent count: header numbers and the face-size histogram of the face lines."""
    lines = [ln for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    nv, nf, _ = map(int, lines[1].split())
    sizes = [int(ln.split()[0]) for ln in lines[2 + nv : 2 + nv + nf]]
    return nv, nf, {k: sizes.count(k) for k in set(sizes)}


def _raw_obj(p):
    nv = nq = nt = 0
    for ln in p.read_text().splitlines():
        f = ln.split()
        if not f:
            continue
        if f[0] == "v":
            nv += 1
        elif f[0] == "f":
            nt += len(f) == 4
            nq += len(f) == 5
    return nv, nt, nq


@pytest.mark.parametrize("rel", ["pmp/bunny.off", "pmp/fandisk.off"])
def test_off_counts_match_raw_text(rel):
    p = shared_mesh(rel)
    nv, nf, hist = _raw_off(p)
    m = mc.read(p)
    assert m.n_points == nv
    assert m.cell_counts() == {"triangle": hist[3]} == {"triangle": nf}
    if rel.endswith("bunny.off"):
        assert nf == 69666 and nv == 34835
    assert m.points.shape == (nv, 3)
    assert m.n_facets == 0
    assert [(z.name, z.kind) for z in m.zones] == [("surface", "cell")]
    r = run_cli("info", p, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["cells"] == {"triangle": nf} and d["points"] == nv and d["dimension"] == 2


def test_suzanne_keeps_quads():
    p = shared_mesh("common3d/suzanne.obj")
    nv, nt, nq = _raw_obj(p)
    m = mc.read(p)
    assert m.n_points == nv == 507
    assert m.cell_counts() == {"triangle": nt, "quad": nq}
    assert nq == 468 and nt == 32
    assert m.point_data["normal"].shape == (nv, 3)


@pytest.mark.parametrize("ext", ["obj", "ply", "off"])
@pytest.mark.parametrize("rel", ["common3d/suzanne.obj", "pmp/fandisk.off"])
def test_round_trip_exact(tmp_path, rel, ext):
    p = shared_mesh(rel)
    before = _sha(p)
    m = mc.read(p)
    f = tmp_path / f"rt.{ext}"
    mc.write(m, f)
    r = mc.read(f)
    assert np.array_equal(r.points, m.points)
    assert [b.type for b in r.cells] == [b.type for b in m.cells]
    for a, b in zip(m.cells, r.cells):
        assert np.array_equal(a.data, b.data)
    assert r.cell_counts() == m.cell_counts()
    assert [(z.name, z.kind, z.id) for z in r.zones] == [(z.name, z.kind, z.id) for z in m.zones]
    if ext in ("obj", "ply") and "normal" in m.point_data:
        assert np.allclose(r.point_data["normal"], m.point_data["normal"], atol=1e-6)
    assert _sha(p) == before


def test_stl_round_trip_triangulates_quads(tmp_path):
    p = shared_mesh("common3d/suzanne.obj")
    m = mc.read(p)
    f = tmp_path / "s.stl"
    with pytest.warns(UserWarning, match="468 quads split"):
        mc.write(m, f)
    r = mc.read(f)
    assert r.cell_counts() == {"triangle": 32 + 2 * 468}
    # same geometry: every triangle's coordinates match (float32 precision)
    t_in = np.concatenate([m.block("triangle"), m.block("quad")[:, [0, 1, 2]], m.block("quad")[:, [0, 2, 3]]])
    a = np.sort(m.points[t_in].reshape(len(t_in), -1), axis=0)
    b = np.sort(r.points[r.block("triangle")].reshape(len(t_in), -1), axis=0)
    assert np.allclose(a, b, atol=1e-5)
    # and STL -> STL is exact
    g = tmp_path / "s2.stl"
    mc.write(r, g)
    r2 = mc.read(g)
    assert np.array_equal(r2.points, r.points) and np.array_equal(r2.block("triangle"), r.block("triangle"))


def test_ascii_stl_and_polygon_fan(tmp_path):
    f = tmp_path / "a.stl"
    f.write_text("solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n"
                 "  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 1 0 0\n   vertex 1 1 0\n"
                 "   vertex 0 1 0\n  endloop\n endfacet\nendsolid x\n")
    m = mc.read(f)
    assert m.n_points == 4  # shared corners merged
    assert np.array_equal(m.block("triangle"), [[0, 1, 2], [1, 3, 2]])
    g = tmp_path / "p.off"
    g.write_text("OFF\n# a pentagon and a quad\n7 2 0\n0 0 0\n1 0 0\n2 1 0\n1 2 0\n0 1 0\n3 0 0\n3 2 0\n"
                 "5 0 1 2 3 4\n4 1 5 6 2\n")
    with pytest.warns(UserWarning, match="1 polygons with more than 4 vertices were fan-triangulated"):
        m = mc.read(g)
    assert np.array_equal(m.block("triangle"), [[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    assert np.array_equal(m.block("quad"), [[1, 5, 6, 2]])
    assert m.n_points == 7  # nothing merged or cleaned


def test_unused_vertices_kept(tmp_path):
    g = tmp_path / "u.off"
    g.write_text("OFF\n5 1 0\n0 0 0\n1 0 0\n0 1 0\n5 5 5\n6 6 6\n3 0 1 2\n")
    m = mc.read(g)
    assert m.n_points == 5
    mc.write(m, tmp_path / "u.obj")
    assert mc.read(tmp_path / "u.obj").n_points == 5


@pytest.mark.parametrize("name, text, contains", [
    ("trunc.off", "OFF\n4 2 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n", "truncated OFF"),
    ("badtok.off", "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", "bad token 'x'"),
    ("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n", "outside [0, 3)"),
    ("hdr.off", "NOT\n3 1 0\n", "not an OFF file"),
    ("trunc.stl", "solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n", "truncated"),
    ("bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 x\n", None),
])
def test_broken_surfaces(tmp_path, name, text, contains):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(mc.MeshFormatError) as e:
        mc.read(f)
    assert str(f) in str(e.value)
    assert_cli_error("info", f, contains=contains)


def test_truncated_real_off(tmp_path):
    p = shared_mesh("pmp/fandisk.off")
    lines = p.read_text().splitlines()
    f = tmp_path / "fandisk_cut.off"
    f.write_text("\n".join(lines[:-100]) + "\n")
    msg = assert_cli_error("info", f, contains="truncated OFF")
    assert str(f) in msg


def test_write_volume_mesh_as_surface_is_an_error(tmp_path):
    m = HybridMesh(points=np.eye(4)[:, :3], cells=[("tetra", [[0, 1, 2, 3]])])
    with pytest.raises(mc.MeshFormatError, match="2D cells only"):
        mc.write(m, tmp_path / "x.obj")
    assert not (tmp_path / "x.obj").exists()
