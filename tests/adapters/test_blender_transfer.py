"""The Blender extension's bpy-free attribute transfer (blender_addon/transfer.py)."""

import importlib.util
from pathlib import Path

import numpy as np

spec = importlib.util.spec_from_file_location(
    "mc_blender_transfer", Path(__file__).resolve().parents[2] / "blender_addon" / "transfer.py")
T = importlib.util.module_from_spec(spec)
spec.loader.exec_module(T)

# two quads sharing the edge 1-2
FLAT = np.array([0, 1, 2, 3, 1, 4, 5, 2])
ST = np.array([0, 4])
SZ = np.array([4, 4])
UV = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, 0], [2, 0], [2, 1], [1, 1.0]])


def test_islands_join_continuous_uvs_and_split_at_seams():
    assert T.uv_islands(FLAT, ST, SZ, UV).tolist() == [0, 0]
    seam = UV.copy()
    seam[4] = [5, 5]  # the second quad's corner at point 1 has another UV: a seam
    isl = T.uv_islands(FLAT, ST, SZ, seam)
    assert isl[0] != isl[1]


def test_identity_transfer_returns_the_uvs():
    f2c = np.arange(6)
    out = T.transfer_uv(FLAT, ST, SZ, UV, FLAT, ST, SZ, f2c, f2c)
    assert np.array_equal(out, UV)
    assert T.match_parents(FLAT, ST, SZ, FLAT, ST, SZ, f2c, f2c).tolist() == [0, 1]


def test_merged_points_take_the_kept_points_uv_in_the_parent_island():
    # point 4 merges into 1 and 5 into 2: the second quad vanishes, the first stays
    f2c = np.array([0, 1, 2, 3, 1, 2])
    pp = np.array([0, 1, 2, 3])
    cflat, cst, csz = FLAT[:4], ST[:1], SZ[:1]
    assert T.match_parents(FLAT, ST, SZ, cflat, cst, csz, f2c, pp).tolist() == [0]
    out = T.transfer_uv(FLAT, ST, SZ, UV, cflat, cst, csz, f2c, pp)
    assert np.array_equal(out, UV[:4])
