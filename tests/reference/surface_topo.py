"""Reference forms of :mod:`metriccoarsen.surface._topo` for the tests (not used by the package)."""

from __future__ import annotations

import numpy as np

from metriccoarsen.surface._topo import face_normals, unit


def dihedral_feature_edges(points, faces, face_edge, count, feature_angle_deg):
    """Mask (E,) of interior manifold edges whose dihedral angle (angle between the
    two face normals) exceeds ``feature_angle_deg``; faces (F, 3), face_edge (F, 3)
    and count (E,) as returned by ``_topo.edge_table``."""
    E = len(count)
    nf = unit(face_normals(points, faces)[0])
    fe = face_edge.ravel()
    fid = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(fe, kind="stable")
    fid_s = fid[order]
    start = np.zeros(E + 1, np.int64)
    np.cumsum(count, out=start[1:])
    two = np.flatnonzero(count == 2)
    f0 = fid_s[start[two]]
    f1 = fid_s[start[two] + 1]
    cosang = np.einsum("ij,ij->i", nf[f0], nf[f1])
    out = np.zeros(E, bool)
    out[two] = cosang < np.cos(np.radians(feature_angle_deg))
    return out
