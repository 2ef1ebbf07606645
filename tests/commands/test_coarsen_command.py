"""``metriccoarsen coarsen`` end to end: outputs, report, exit codes, atomicity."""

from __future__ import annotations

import hashlib
import json

import pytest

import metriccoarsen as mc
from helpers import assert_cli_error, run_cli

dm = pytest.importorskip("metriccoarsen.volume.default_mesh")


@pytest.fixture(scope="module")
def small_su2(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    p = d / "wing.su2"
    mc.write(dm.naca0012(n_cells=4000, layers=12), p)
    return p


def digest(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_one_level_report_and_plot(small_su2, tmp_path):
    before = digest(small_su2)
    out, rep, png = tmp_path / "c.su2", tmp_path / "r.json", tmp_path / "p.png"
    r = run_cli("coarsen", small_su2, out, "--report", rep, "--plot", png, "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""  # --quiet
    assert digest(small_su2) == before  # the input is never modified
    fine, coarse = mc.read(small_su2), mc.read(out)
    d = json.loads(rep.read_text())
    assert d["input"]["cells"] == fine.cell_counts() and d["input"]["format"] == "su2"
    (lv,) = d["levels"]
    for key in ("time_s", "anisotropic_points", "layers", "classes", "lost_volume", "boundary_points_removed",
                "max_boundary_points_removable", "inverted_cells", "min_scaled_jacobian", "max_aspect_ratio",
                "zones", "cells", "points", "dimension", "boundary_faces"):
        assert key in lv, key
    assert lv["cells"] == coarse.cell_counts() and lv["points"] == coarse.n_points
    assert lv["inverted_cells"] == 0 and coarse.n_cells < fine.n_cells
    assert set(lv["zones"]) == {"fluid", "airfoil", "farfield"}
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_levels_write_stem_L_files(small_su2, tmp_path):
    out = tmp_path / "c.vtu"
    r = run_cli("coarsen", small_su2, out, "--levels", "2")
    assert r.returncode == 0, r.stderr
    assert not out.exists()
    l1, l2 = mc.read(tmp_path / "c_L1.vtu"), mc.read(tmp_path / "c_L2.vtu")
    assert l2.n_cells < l1.n_cells < mc.read(small_su2).n_cells
    assert "level 2:" in r.stdout


@pytest.mark.parametrize("args, contains", [
    (["--cf", "0.5"], "cf"),
    (["--levels", "0"], "levels"),
    (["--beta", "-1"], "beta"),
    (["--smooth", "-2"], "smooth"),
    (["--target-ratio", "2"], "target_ratio"),
    (["--levels", "x"], "invalid int"),
])
def test_bad_options_exit_2_without_output(small_su2, tmp_path, args, contains):
    out = tmp_path / "c.su2"
    assert_cli_error("coarsen", small_su2, out, *args, contains=contains)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no partial or temporary file left


def test_bad_paths_exit_2(small_su2, tmp_path):
    assert_cli_error("coarsen", tmp_path / "missing.su2", tmp_path / "o.su2", contains="missing.su2")
    assert_cli_error("coarsen", small_su2, tmp_path / "o.xyz", contains=".xyz")
    assert_cli_error("coarsen", small_su2, tmp_path / "nodir" / "o.su2", contains="does not exist")
    assert_cli_error("coarsen", small_su2, small_su2, contains="input")
    assert_cli_error("info")
    assert_cli_error("frobnicate")


def test_python_api_contract(small_su2):
    mesh = mc.read(small_su2)
    res = mc.coarsen(mesh, levels=2)
    assert len(res.meshes) == len(res.reports) == len(res.point_parent) == len(res.fine_to_coarse) == 2
    assert len(res.fine_to_coarse[0]) == mesh.n_points
    assert len(res.point_parent[1]) == res.meshes[1].n_points
    with pytest.raises(TypeError):
        mc.coarsen(mesh, 2)  # options are keyword-only


def test_surface_target_ratio_is_fraction_of_faces_kept(tmp_path):
    from conftest import shared_mesh

    src = shared_mesh("pmp/fandisk.off")
    out, rep = tmp_path / "f.off", tmp_path / "r.json"
    r = run_cli("coarsen", src, out, "--target-ratio", "0.3", "--report", rep, "--quiet")
    assert r.returncode == 0, r.stderr
    fine, coarse = mc.read(src), mc.read(out)
    target = 0.3 * fine.n_cells
    assert abs(coarse.n_cells - target) <= 0.05 * target
    (lv,) = json.loads(rep.read_text())["levels"]
    for key in ("time_s", "anisotropic_points", "layers", "classes", "lost_volume", "boundary_points_removed",
                "max_boundary_points_removable", "inverted_cells", "cells"):
        assert key in lv, key
    assert lv["cells"] == coarse.cell_counts() and lv["lost_volume"] < 0.01


def test_volume_target_ratio_caps_the_reduction(small_su2):
    mesh = mc.read(small_su2)
    free = mc.coarsen(mesh, levels=1).meshes[0]
    capped = mc.coarsen(mesh, levels=1, target_ratio=0.8).meshes[0]
    assert free.n_points < 0.8 * mesh.n_points  # without the cap the level goes further
    assert capped.n_points >= int(0.8 * mesh.n_points)
    assert capped.n_points < mesh.n_points
