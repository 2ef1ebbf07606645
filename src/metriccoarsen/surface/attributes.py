"""Carrying point data (colours, normals, UVs, scalars) to the coarse surface.

Rule (documented in :func:`transfer_point_data`): the value of a coarse point is
the **mean over the fine points merged into it** (``fine_to_coarse``); unit-vector
fields (names containing ``normal``) are renormalised afterwards. UV seams are
treated as borders by the caller (points with several UVs are split, so their
edges are border edges), hence UVs are never averaged across a seam.
"""

from __future__ import annotations

import numpy as np


def transfer_point_data(data: dict, fine_to_coarse: np.ndarray, n_coarse: int) -> dict:
    """Average each (N, ...) array over the fine points merged into each coarse point.

    Parameters
    ----------
    data : dict name -> (N, ...) array (numeric)
    fine_to_coarse : (N,) int64, -1 for fine points that are not in the coarse mesh
    n_coarse : int

    Returns
    -------
    dict name -> (n_coarse, ...) array (float64 for floats; integers are rounded back)
    """
    f2c = np.asarray(fine_to_coarse)
    m = f2c >= 0
    cnt = np.bincount(f2c[m], minlength=n_coarse).astype(np.float64)
    out = {}
    for name, v in data.items():
        v = np.asarray(v)
        flat = v.reshape(len(v), -1).astype(np.float64)
        acc = np.zeros((n_coarse, flat.shape[1]))
        np.add.at(acc, f2c[m], flat[m])
        acc /= np.maximum(cnt, 1.0)[:, None]
        if "normal" in name.lower() and flat.shape[1] == 3:
            acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-300)
        r = acc.reshape((n_coarse,) + v.shape[1:])
        if np.issubdtype(v.dtype, np.integer):
            r = np.rint(r).astype(v.dtype)
        out[name] = r
    return out
