"""Analysis on real meshes (SU2 test cases) and on the built-in default mesh.

The layer count is checked against a count derived independently from the quad
structure: a breadth-first walk from the wall along *quad edges only*, through
the quad region, numbers the quad rings; the detected layers must coincide with
these rings (apart from the few trailing-edge points where triangles shortcut
the graph) up to the last ring that still holds anisotropic points, plus the
one ring beyond."""

import numpy as np
import pytest
import scipy.sparse as sp

from conftest import shared_mesh
from metriccoarsen.model import cells as C
from metriccoarsen.volume.analysis import analyse


def read_su2(path):
    import metriccoarsen as mc

    try:
        return mc.read(str(path))
    except Exception:  # pragma: no cover - fallback while the SU2 reader is young
        import contextlib
        import io
        import warnings

        import meshio

        from metriccoarsen.model.mesh import HybridMesh, Zone

        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = meshio.read(path)
        cells, facets, fz = [], [], []
        for c, t in zip(m.cells, m.cell_data["su2:tag"]):
            if c.type == "line":
                facets.append((c.type, c.data))
                fz.append(np.asarray(t, np.int64))
            else:
                cells.append((c.type, c.data))
        ids = sorted(set(np.concatenate(fz).tolist()))
        zones = [Zone(f"zone_{i}", "boundary", int(i)) for i in ids] + [Zone("fluid", "cell", 0)]
        return HybridMesh(points=m.points[:, :2], cells=cells, facets=facets, facet_zone=fz, zones=zones)


def quad_rings(m, wall_zone_name):
    """Independent ring numbering: BFS from the wall along quad edges only."""
    q = m.block("quad")
    e = q[:, C.EDGES["quad"]].reshape(-1, 2)
    n = m.n_points
    A = sp.csr_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    zid = m.zone(wall_zone_name).id
    wall = np.unique(np.concatenate([b.data[z == zid].ravel() for b, z in zip(m.facets, m.facet_zone)]))
    d = np.full(n, -1)
    d[wall] = 1
    f, k = wall, 1
    while len(f):
        nb = np.unique(A[f].indices)
        nb = nb[d[nb] < 0]
        k += 1
        d[nb] = k
        f = nb
    return d


def wall_name(m):
    names = [z.name for z in m.zones if z.kind == "boundary"]
    return next(nm for nm in names if "airfoil" in nm.lower()) if any("airfoil" in nm.lower() for nm in names) else names[0]


@pytest.mark.parametrize("name", ["rae2822__mesh_RAE2822_turb.su2", "naca0012__mesh_NACA0012_lam_hybrid_v1.su2"])
def test_su2_quad_boundary_layer_detected(name):
    m = read_su2(shared_mesh(f"su2_testcases/{name}"))
    a = analyse(m)
    ring = quad_rings(m, wall_name(m))
    n_wall = int((ring == 1).sum())
    # rings that hold anisotropic points are contiguous from the wall
    aniso_rings = np.unique(ring[a.anisotropic & (ring > 0)])
    assert aniso_rings.tolist() == list(range(1, len(aniso_rings) + 1))
    assert not a.anisotropic[ring < 0].any()  # no anisotropic point outside the quad region
    expected = len(aniso_rings) + 1  # plus the ring one step beyond
    assert abs(a.n_layers - expected) <= 1, (a.n_layers, expected)
    # seeds: exactly the wall points
    np.testing.assert_array_equal(np.sort(a.seeds), np.flatnonzero(ring == 1))
    for k in range(1, a.n_layers + 1):
        rk = ring == k
        agree = (a.layer[rk] == k).sum()
        assert agree >= 0.9 * rk.sum(), (k, agree, rk.sum())
        # nearly a whole ring (the outermost may miss a few isotropic points)
        assert (a.layer == k).sum() >= (0.97 if k < a.n_layers else 0.6) * n_wall
    # far-field triangles are isotropic and unlayered
    far = m.zone([z.name for z in m.zones if z.kind == "boundary" and z.name != wall_name(m)][0])
    fp = np.unique(np.concatenate([b.data[z == far.id].ravel() for b, z in zip(m.facets, m.facet_zone)]))
    tri_pts = np.unique(m.block("triangle"))
    far_tri = np.intersect1d(fp, tri_pts)
    assert len(far_tri) > 10
    assert not a.anisotropic[far_tri].any() and (a.layer[far_tri] == -1).all()
    assert (a.ratio[far_tri] < 2.5).all()
    # no wake in these meshes: every layered point comes from the wall
    assert a.wake_layer.sum() <= 0.02 * m.n_points


def default_mesh():
    dm = pytest.importorskip("metriccoarsen.volume.default_mesh")
    return dm.naca0012()


def test_default_airfoil_layers_are_closed_rings_and_wake_layered():
    m = default_mesh()
    L = int(m.zone("fluid").meta.get("layers", 30))
    a = analyse(m)
    assert abs(a.n_layers - L) <= 1, (a.n_layers, L)
    ring = quad_rings(m, "airfoil")
    n_wall = int((ring == 1).sum())
    np.testing.assert_array_equal(np.sort(a.seeds), np.flatnonzero(ring == 1))
    for k in range(1, a.n_layers + 1):
        lk = (a.layer == k) & ~a.wake_layer
        # exactly the k-th quad ring: one closed ring of n_wall points
        np.testing.assert_array_equal(np.flatnonzero(lk), np.flatnonzero(ring == k))
        assert lk.sum() == n_wall
    # the wake is layered: many points, several layers, centreline seeds
    assert a.wake_layer.sum() > 200
    assert len(np.unique(a.layer[a.wake_layer])) >= 5
    assert len(a.wake_seeds) > 10
    # the wake lies behind the trailing edge (x > 1)
    assert (m.points[a.wake_layer, 0] > 0.99).all()


def test_default_airfoil_hshock_keeps_bl_anisotropy():
    m = default_mesh()
    a = analyse(m)  # default beta_shock = 2.0
    off = analyse(m, hshock=None)
    assert a.hshock == 2.0 and off.hshock_changed == 0
    bl = (off.layer > 0) & off.anisotropic & ~off.wake_layer
    assert bl.sum() > 1000
    assert a.anisotropic[bl].all()
    np.testing.assert_allclose(a.ratio, off.ratio, rtol=1e-9)
    # H-shock only refines
    assert (a.h_min <= off.h_min * (1 + 1e-12)).all()


# ------------------------------------------------------------------ CLI
def test_cli_metric_writes_point_data_and_plot(tmp_path):
    import meshio

    from helpers import run_cli

    src = shared_mesh("su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2")
    out = tmp_path / "m.vtu"
    png = tmp_path / "m.png"
    r = run_cli("metric", src, out, "--plot", png, "--cf", "2", "--aniso-threshold", "4")
    assert r.returncode == 0, r.stderr
    v = meshio.read(out)
    a = analyse(read_su2(src))
    assert set(["metric", "h_min", "h_max", "anisotropic", "aniso_class", "layer"]) <= set(v.point_data)
    assert v.point_data["metric"].shape == (len(v.points), 9)
    M = v.point_data["metric"].reshape(-1, 3, 3)
    np.testing.assert_allclose(M[:, :2, :2], a.metric, rtol=1e-12)
    assert (M[:, 2, 2] == 1).all() and (M[:, :2, 2] == 0).all()
    np.testing.assert_array_equal(v.point_data["layer"], a.layer)
    np.testing.assert_array_equal(v.point_data["anisotropic"], a.anisotropic.astype(int))
    np.testing.assert_allclose(v.point_data["h_min"], a.h_min, rtol=1e-12)
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("opt,val,word", [("--cf", "0", "--cf"), ("--hshock", "0.5", "--hshock"),
                                          ("--aniso-threshold", "1", "--aniso-threshold")])
def test_cli_metric_bad_options_exit_2(tmp_path, opt, val, word):
    from helpers import assert_cli_error

    src = shared_mesh("su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2")
    out = tmp_path / "m.vtu"
    assert_cli_error("metric", src, out, opt, val, contains=word)
    assert not out.exists()


def test_cli_metric_bad_output_extension(tmp_path):
    from helpers import assert_cli_error

    src = shared_mesh("su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2")
    assert_cli_error("metric", src, tmp_path / "m.txt", contains=".vtu")
