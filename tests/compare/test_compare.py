"""The comparison harness: measures against analytic values, every tool's row
filled, target normalisation, identity = zero error, CLI errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import metriccoarsen as mc
from metriccoarsen.compare import REQUIRED_KEYS, TOOLS, compare_files, run_compare, targets
from metriccoarsen.compare import measures as Ms

from helpers import assert_cli_error, run_cli
from builders import icosphere


# ------------------------------------------------------------------ test meshes
def quad_torus(n: int = 40, m: int = 20, R: float = 1.0, r: float = 0.35):
    u, v = np.meshgrid(np.arange(n) * 2 * np.pi / n, np.arange(m) * 2 * np.pi / m, indexing="ij")
    P = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    idx = lambda a, b: (a % n) * m + (b % m)  # noqa: E731
    Q = np.stack([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)], -1).reshape(-1, 4)
    return P, Q


def installed(names):
    return [n for n in names if TOOLS[n].missing() is None]


# ------------------------------------------------------------------ analytic measures
SQUARE_P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
SQUARE_T = np.array([[0, 1, 2], [0, 2, 3]])


def test_hausdorff_shifted_square_is_shift_over_diagonal():
    Q = SQUARE_P + [0, 0, 0.1]
    hmax, hmean = Ms.hausdorff(SQUARE_P, {"triangle": SQUARE_T}, Q, {"triangle": SQUARE_T}, n_samples=2000)
    assert hmax == pytest.approx(0.1 / math.sqrt(2), rel=1e-12)
    assert hmean == pytest.approx(0.1 / math.sqrt(2), rel=1e-12)


def test_hausdorff_of_identical_surfaces_is_zero():
    P, F = icosphere(2)
    hmax, hmean = Ms.hausdorff(P, {"triangle": F}, P.copy(), {"triangle": F.copy()}, n_samples=3000)
    assert hmax < 1e-12 and hmean < 1e-13


def test_hausdorff_square_against_half_square():
    # a unit square against its left half (x <= 0.5): the far side is 0.5 away
    half = np.array([[0, 0, 0], [0.5, 0, 0], [0.5, 1, 0], [0, 1, 0]], float)
    hmax, _ = Ms.hausdorff(SQUARE_P, {"triangle": SQUARE_T}, half, {"triangle": SQUARE_T}, n_samples=2000)
    assert hmax == pytest.approx(0.5 / math.sqrt(2), rel=1e-12)  # the vertices x = 1 are sampled


def test_point_triangle_distance_regions():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    p = np.array([[0.2, 0.2, 3.0],      # above the interior: 3
                  [-1.0, -1.0, 0.0],    # vertex a region: sqrt(2)
                  [0.5, -2.0, 0.0],     # edge ab region: 2
                  [1.0, 1.0, 0.0],      # edge bc region: 1/sqrt(2)
                  [3.0, 0.0, 4.0]])     # vertex b region: sqrt(4 + 16)
    cp = Ms.closest_point_triangle(p, *(np.tile(x, (len(p), 1)) for x in (a, b, c)))
    d = np.linalg.norm(p - cp, axis=1)
    np.testing.assert_allclose(d, [3.0, math.sqrt(2), 2.0, 1 / math.sqrt(2), math.sqrt(20)], rtol=1e-14)


def test_distance_to_surface_matches_brute_force():
    rng = np.random.default_rng(3)
    P = rng.random((200, 3))
    P[:4] *= 8.0  # a few very large triangles (search subdivides them)
    T = rng.integers(0, 200, (150, 3))
    T = T[(T[:, 0] != T[:, 1]) & (T[:, 1] != T[:, 2]) & (T[:, 0] != T[:, 2])]
    q = rng.random((400, 3)) * 3
    d, near = Ms.distance_to_surface(q, P, T)
    M, k = len(q), len(T)
    brute = Ms._pair_dist(np.repeat(q, k, 0), P, T, np.tile(np.arange(k), M)).reshape(M, k)
    np.testing.assert_allclose(d, brute.min(axis=1), atol=1e-13)
    np.testing.assert_allclose(brute[np.arange(M), near], d, atol=1e-13)


def test_min_angle_equilateral_and_right_triangle():
    P = np.array([[0, 0, 0], [1, 0, 0], [0.5, math.sqrt(3) / 2, 0], [0, 1, 0]], float)
    assert Ms.min_angles(P, {"triangle": np.array([[0, 1, 2]])})[0] == pytest.approx(60.0, abs=1e-12)
    assert Ms.min_angles(P, {"triangle": np.array([[0, 1, 3]])})[0] == pytest.approx(45.0, abs=1e-12)
    sq = {"quad": np.array([[0, 1, 2, 3]])}
    assert Ms.min_angles(SQUARE_P, sq)[0] == pytest.approx(90.0, abs=1e-12)


def test_nonmanifold_edge_counted():
    # three triangles on the edge (0, 1): one non-manifold edge; two: none
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    T = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert Ms.nonmanifold_edges({"triangle": T}) == 1
    assert Ms.nonmanifold_edges({"triangle": T[:2]}) == 0


def test_flipped_faces_border_and_features():
    P, F = icosphere(2)
    f = {"triangle": F}
    assert Ms.flipped_faces(P, f, P, f) == 0
    assert Ms.flipped_faces(P, {"triangle": F[:, ::-1]}, P, f) == len(F)
    half = F[:10, ::-1]
    assert Ms.flipped_faces(P, {"triangle": np.concatenate([half, F[10:]])}, P, f) == 10
    # square: border length 4; a cube's 12 edges are features (dihedral 90 > 60)
    assert Ms.border_length(SQUARE_P, {"triangle": SQUARE_T}) == pytest.approx(4.0)
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    cq = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    fe = Ms.feature_edges(cube, {"quad": cq})
    assert len(fe) == 12
    assert Ms.feature_kept(cube, fe, cube, fe, tol=1e-9) == 1.0
    assert Ms.feature_kept(cube, fe, cube, fe[:6], tol=1e-9) == pytest.approx(0.5)


def test_targets_count_quads_as_two_triangles():
    assert targets(100, 50, 0.5) == {"faces": 75, "triangles": 100}
    assert targets(10, 0, 0.01) == {"faces": 1, "triangles": 1}


# ------------------------------------------------------------------ the harness
def _check_rows(rows):
    for r in rows:
        for k in REQUIRED_KEYS:
            assert k in r, (r["tool"], k)
        for k, v in r.items():
            if k in ("tool", "version", "input"):
                continue
            assert isinstance(v, (int, float)) and math.isfinite(v), (r["tool"], k, v)


def test_compare_sphere_every_installed_tool(tmp_path):
    P, F = icosphere(3)  # 1280 triangles
    src = tmp_path / "sphere.off"
    mc.write(mc.HybridMesh(points=P, cells=[("triangle", F)]), str(src))
    names = installed(["metriccoarsen", "fast-simplification", "trimesh", "pymeshlab-qem", "open3d",
                       "blender-decimate"]) + ["identity"]
    res = compare_files(str(src), str(tmp_path / "out"), tools=",".join(names), ratios="0.5", repeats=1,
                        n_samples=5000)
    rows = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert [r["tool"] for r in rows] == names
    _check_rows(rows)
    for r in rows:
        assert r["ratio"] == 0.5
        if r["tool"] == "identity":
            assert r["faces"] == 1280 and r["hausdorff_max"] < 1e-12 and r["hausdorff_mean"] < 1e-13
            assert r["min_angle_deg"] > 50 and r["flipped_faces"] == 0
            continue
        assert r["target_faces"] == 640
        assert abs(r["faces"] - 640) <= 0.05 * 640, r
        assert 0 < r["hausdorff_max"] < 0.05, r
        assert r["nonmanifold_edges"] == 0 and r["quad_fraction"] == 0.0
        assert r["border_length_ratio"] == 1.0  # closed in, closed out
        assert r["time_s"] > 0
    md = (tmp_path / "out" / "compare.md").read_text()
    assert "Target normalisation" in md and "| identity | 0.5 |" in md
    for p in ("compare_errors.png", "compare_render_0.5.png"):
        assert (tmp_path / "out" / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(res["files"]) == 4


def test_compare_quads_triangulated_for_qem_tools():
    P, Q = quad_torus()  # 800 quads = 1600 triangles
    names = installed(["metriccoarsen", "fast-simplification"])
    if not names:
        pytest.skip("no tool installed")
    res = run_compare(P, {"quad": Q}, tools=",".join(names), ratios=[0.5], repeats=1, n_samples=4000)
    _check_rows(res["rows"])
    by = {r["tool"]: r for r in res["rows"]}
    if "fast-simplification" in by:
        r = by["fast-simplification"]
        assert r["target_faces"] == 800 and r["input"] == "triangulated"
        assert r["quad_fraction"] == 0.0 and abs(r["faces"] - 800) <= 40
    if "metriccoarsen" in by:
        r = by["metriccoarsen"]
        assert r["target_faces"] == 400 and r["input"] == "as is"
        assert r["quads"] > 0 and r["quad_fraction"] > 0.3
        assert abs(r["faces"] - 400) <= 0.06 * 400


def test_missing_tool_is_a_note_not_an_error(monkeypatch):
    from metriccoarsen.compare import tools as T

    fake = T.Tool("open3d", "x", True, lambda: "not here", lambda: "?", T._o3_run)
    P, F = icosphere(1)
    with pytest.warns(UserWarning, match="open3d: not installed"):
        res = run_compare(P, {"triangle": F}, tools=[fake, T.TOOLS["identity"]], ratios=[0.5], repeats=1,
                          n_samples=500)
    assert [r["tool"] for r in res["rows"]] == ["identity"]
    assert any("open3d: not installed" in n for n in res["notes"])


def test_cli_unknown_tool_and_bad_ratio(tmp_path):
    P, F = icosphere(1)
    src = tmp_path / "s.off"
    mc.write(mc.HybridMesh(points=P, cells=[("triangle", F)]), str(src))
    line = assert_cli_error("compare", src, "--tools", "metriccoarsen,qslim", "--out", tmp_path / "o",
                            contains="unknown tool 'qslim'")
    assert "pymeshlab-qem" in line and "fast-simplification" in line
    assert_cli_error("compare", src, "--ratios", "0.5,2", "--out", tmp_path / "o", contains="--ratios")
    assert_cli_error("compare", tmp_path / "missing.off", "--out", tmp_path / "o")


def test_cli_compare_writes_json(tmp_path):
    P, F = icosphere(2)
    src = tmp_path / "s.off"
    mc.write(mc.HybridMesh(points=P, cells=[("triangle", F)]), str(src))
    r = run_cli("compare", src, "--tools", "identity", "--ratios", "1.0", "--out", tmp_path / "o")
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "o" / "compare.json").read_text())
    assert len(rows) == 1 and rows[0]["faces"] == 320 and rows[0]["hausdorff_max"] < 1e-12


# ------------------------------------------------------------------ volume: MMG
def test_metric_edge_length_analytic():
    from metriccoarsen.compare.volume import metric_edge_lengths

    P = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0]], float)
    M = np.tile(np.diag([0.25, 1.0, 1.0]), (3, 1, 1))  # unit length = 2 along x
    L = metric_edge_lengths(P, np.array([[0, 1], [0, 2]]), M)
    np.testing.assert_allclose(L, [1.0, 3.0])


def test_mmg_vs_metriccoarsen_on_cube_cylinder():
    from conftest import shared_mesh
    from metriccoarsen.compare.volume import compare_volume, mmg_missing

    if mmg_missing():
        pytest.skip(mmg_missing())
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh = mc.read(str(shared_mesh("ugawg/cube-cylinder__cube-cylinder.meshb")))
    res = compare_volume(mesh, name="cube-cylinder", repeats=1)
    assert res["input"]["cells"] == 952 and res["input"]["cells_by_type"] == {"tetra": 952}
    by = {r["tool"]: r for r in res["rows"]}
    assert set(by) == {"metriccoarsen", "mmg"}, res["notes"]
    for r in by.values():
        assert set(r["cells_by_type"]) == {"tetra"} and r["cells"] > 0
        assert r["inverted_cells"] == 0 and r["min_scaled_jacobian"] > 0
        assert 0 < r["unit_edges"] <= 1
        assert r["unit_edges"] + r["short_edges"] + r["long_edges"] == pytest.approx(1.0)
        assert r["time_s"] > 0
    assert by["metriccoarsen"]["cells"] < 952  # coarser than the input
    assert by["mmg"]["dropped"] == {}


def test_mmg_keeps_quads_of_a_2d_hybrid():
    from metriccoarsen.compare.volume import compare_volume, mmg_missing
    from metriccoarsen.volume.default_mesh import structured_hybrid

    if mmg_missing():
        pytest.skip(mmg_missing())
    mesh = structured_hybrid(3000, dim=2)
    nq = len(mesh.block("quad"))
    res = compare_volume(mesh, name="hyb2d", repeats=1)
    by = {r["tool"]: r for r in res["rows"]}
    assert by["mmg"]["cells_by_type"]["quad"] == nq  # MMG2D keeps quads frozen
    assert by["mmg"]["cells_by_type"]["triangle"] < len(mesh.block("triangle"))
