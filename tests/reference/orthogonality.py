"""The numpy form of ``volume.orthogonality.worst_face_angle`` (the compiled
kernel is pinned against it)."""

import numpy as np

from metriccoarsen.model import cells as C
from metriccoarsen.model import topology as T


def worst_face_angle(points, conn, ctype, owner, n_groups):
    out = np.zeros(n_groups)
    N = len(points)
    if not len(conn):
        return out
    d = points.shape[1]
    cen = np.zeros((len(conn), d))
    keys, cell, nrm = [], [], []
    for tc in np.unique(ctype):
        t = C.TYPE_ORDER[int(tc)]
        loc = np.flatnonzero(ctype == tc)
        k = C.NUM_NODES[t]
        c = conn[loc, :k]
        x = points[c]
        cen[loc] = x.mean(axis=1)
        for f in C.FACES[t]:
            fn = c[:, list(f)]
            fx = points[fn]
            if d == 2:
                w = fx[:, 1] - fx[:, 0]
                n = np.c_[w[:, 1], -w[:, 0]]
            elif len(f) == 3:
                n = np.cross(fx[:, 1] - fx[:, 0], fx[:, 2] - fx[:, 0])
            else:
                n = np.cross(fx[:, 2] - fx[:, 0], fx[:, 3] - fx[:, 1])
            sk = np.full((len(loc), 4), N, np.int64)
            sk[:, :len(f)] = np.sort(fn, axis=1)
            keys.append(sk)
            cell.append(loc)
            nrm.append(n)
    keys = np.concatenate(keys)
    cell = np.concatenate(cell)
    nrm = np.concatenate(nrm)
    _, inv, cnt = T.unique_rows(keys)
    two = np.flatnonzero(cnt[inv] == 2)
    if not len(two):
        return out
    two = two[np.argsort(inv[two], kind="stable")]
    i, j = two[0::2], two[1::2]
    ci, cj = cell[i], cell[j]
    hit = (owner[ci] >= 0) | (owner[cj] >= 0)
    i, ci, cj = i[hit], ci[hit], cj[hit]
    v = cen[cj] - cen[ci]
    n = nrm[i]
    den = np.linalg.norm(v, axis=1) * np.linalg.norm(n, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", v, n)) / np.where(den > 0, den, 1.0)
    ang = np.where(den > 0, np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))), 90.0)
    for ow in (owner[ci], owner[cj]):
        m = ow >= 0
        np.maximum.at(out, ow[m], ang[m])
    return out
