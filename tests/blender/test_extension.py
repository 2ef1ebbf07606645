"""The extension in real Blender (PyPI bpy 5.0.x, headless), run by ``make test``
in .venv-blender: build the zip, install it into a temporary user folder,
enable it, run the operator."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("bpy")
ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    r = subprocess.run([sys.executable, str(ROOT / "blender_addon" / "build_extension.py"), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    z = Path(r.stdout.strip().splitlines()[-1])
    assert z.exists() and z.suffix == ".zip"
    return z


def run_scenario(zip_path, name, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender_user"))
    r = subprocess.run([sys.executable, str(HERE / "blender_scenarios.py"), str(zip_path), name],
                       capture_output=True, text=True, env=env, timeout=900)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    assert r.returncode == 0 and lines, (r.returncode, r.stdout[-3000:], r.stderr[-3000:])
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    return json.loads(lines[-1][7:])


def test_zip_layout(extension_zip):
    import zipfile

    with zipfile.ZipFile(extension_zip) as z:
        names = z.namelist()
        manifest = z.read("blender_manifest.toml").decode()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    wheels = [n for n in names if n.startswith("wheels/")]
    assert any("metriccoarsen-" in n for n in wheels) and any("scipy-" in n for n in wheels)
    assert not any(Path(n).name.startswith("numpy-") for n in wheels)  # never bundle numpy
    for w in wheels:
        assert f'"./{w}"' in manifest
    assert 'id = "metriccoarsen"' in manifest and 'blender_version_min = "4.2.0"' in manifest


def test_suzanne_half(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "suzanne", tmp_path)
    print(f"\nSuzanne ratio 0.5: metriccoarsen {r['faces_before']} -> {r['faces_after']} faces, "
          f"{100 * r['quad_after']:.0f}% quads | Decimate {r['decimate_faces']} faces, "
          f"{100 * r['decimate_quads']:.0f}% quads")
    assert r["ret"] == ["FINISHED"]
    assert abs(r["faces_after"] - 0.5 * r["faces_before"]) <= 0.1 * 0.5 * r["faces_before"]
    assert r["quad_after"] >= 0.85
    assert r["uv_layers"] >= 1
    (lo0, hi0), (lo1, hi1) = r["uv_before"], r["uv_after"]
    assert all(l1 >= l0 - 1e-6 for l0, l1 in zip(lo0, lo1)) and all(h1 <= h0 + 1e-6 for h0, h1 in zip(hi0, hi1))


def test_uv_grid_groups_materials(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "uvgrid", tmp_path)
    assert r["ret"] == ["FINISHED"]
    assert abs(r["faces_after"] - 0.25 * r["faces_before"]) <= 0.05 * r["faces_before"] * 0.25 + 2
    (lo0, hi0), (lo1, hi1) = r["uv_before"], r["uv_after"]
    assert lo1[0] >= lo0[0] - 1e-6 and hi1[0] <= hi0[0] + 1e-6
    # the grid's border is kept, so the UV square's corners survive
    assert lo1 == pytest.approx(lo0, abs=1e-6) and hi1 == pytest.approx(hi0, abs=1e-6)
    assert r["groups"] == ["left"] and r["materials"] == ["m0"]


def test_big_mesh_faster_than_decimate(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "big", tmp_path)
    print(f"\n{r['faces_before']} faces -> 10%: metriccoarsen {r['faces_after']} faces in {r['time_s']:.2f} s "
          f"| Decimate {r['decimate_faces']} faces in {r['decimate_time_s']:.2f} s "
          f"(best of 3 each, alternated: ours {r['runs_ours']}, Decimate {r['runs_decimate']})")
    assert r["faces_before"] >= 200_000
    assert r["ret"] == ["FINISHED"]
    assert abs(r["faces_after"] - 0.1 * r["faces_before"]) <= 0.05 * 0.1 * r["faces_before"]
    assert r["time_s"] < r["decimate_time_s"]


def test_undo(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "undo", tmp_path)
    assert "UNDO" in r["bl_options"] and "REGISTER" in r["bl_options"]
    assert r["faces_after"] < r["faces_before"]
    if r["undo_poll"]:
        assert r["faces_after_undo"] == r["faces_before"]
    else:
        # headless bpy (background mode) keeps no undo stack: after any change
        # ed.undo's poll fails ("context is incorrect"), so undo cannot be run
        # here; the operator is registered with UNDO for the real application (README)
        assert r["background"]


def test_errors_are_reported_not_raised(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "errors", tmp_path)
    assert r["poll_camera"] is False
    assert "empty_error" in r and "no faces" in r["empty_error"]


def test_register_unregister_cycle(extension_zip, tmp_path):
    r = run_scenario(extension_zip, "register_cycle", tmp_path)
    assert r["unregistered"] and r["registered_again"] and r["panel"]
