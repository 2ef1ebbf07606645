"""Edge flips that raise the smallest angle of a triangle surface (numba, ``cache=True``).

A face-count-preserving clean-up for the coarse surface: points never move,
only the diagonal of two adjacent, nearly coplanar triangles is swapped when
that raises the smaller of their two smallest angles.

Flip rule for an interior edge ``(a, b)`` with faces ``(a, b, c)`` and
``(b, a, d)`` (consistently oriented: the second face runs the edge as
``b -> a``). The quad boundary is ``a -> d -> b -> c``; the new faces
``(c, a, d)`` and ``(d, b, c)`` keep that orientation. The flip is done when

* the edge is not a border, not a feature edge, has exactly two faces and
  ``c != d`` and ``(c, d)`` is not an edge yet;
* the old faces' unit normals differ by at most ``max_dihedral_deg``;
* each new face's normal is within ``max_dihedral_deg`` of both old normals
  (no fold, no inverted face);
* ``min angle(new pair) > min angle(old pair) + min_gain_deg``.

Each flip strictly raises the sorted vector of smallest angles of the pair
and leaves the other faces unchanged, so the global smallest angle never
decreases and the sweeps terminate.

Data in the kernel (all kept current after each flip, no allocation in the
sweep): ``EV`` (E, 2) edge endpoints, ``EF`` (E, 2) the two faces of each edge,
``FE`` (F, 3) the edge of local side ``(T[f, i], T[f, (i + 1) % 3])``, and an
open-addressing hash (linear probing, backward-shift deletion) of packed edge
keys ``min * n + max`` -> edge id, used for the "(c, d) is an edge" test.
The sweep visits edges in id order (deterministic).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..model._shared_jit import INLINE, JIT, tri_squared
from ..model.errors import InvalidMeshError, ParameterError

__all__ = ["improve_by_flips"]

_GOLD = np.int64(-7046029254386353131)  # 0x9E3779B97F4A7C15 as a signed 64-bit integer


# --------------------------------------------------------------------------- hash of edge keys


@numba.njit(**INLINE)
def _home(key, shift, mask):
    return ((key * _GOLD) >> shift) & mask


@numba.njit(**INLINE)
def _h_find(hk, key, shift, mask):
    """Slot of ``key`` in the table ``hk`` (int64, -1 empty), or -1."""
    i = _home(key, shift, mask)
    while True:
        k = hk[i]
        if k == key:
            return i
        if k < 0:
            return -1
        i = (i + 1) & mask


@numba.njit(**INLINE)
def _h_insert(hk, hv, key, val, shift, mask):
    i = _home(key, shift, mask)
    while hk[i] >= 0:
        i = (i + 1) & mask
    hk[i] = key
    hv[i] = val


@numba.njit(**INLINE)
def _h_delete(hk, hv, slot, shift, mask):
    """Remove the entry at ``slot``; shift later entries of the run back."""
    i = slot
    j = slot
    while True:
        j = (j + 1) & mask
        k = hk[j]
        if k < 0:
            break
        h = _home(k, shift, mask)
        # the entry at j may move to i when its home is not cyclically in (i, j]
        if i <= j:
            stay = i < h <= j
        else:
            stay = h > i or h <= j
        if not stay:
            hk[i] = k
            hv[i] = hv[j]
            i = j
    hk[i] = -1
    hv[i] = -1


@numba.njit(**JIT)
def _build_hash(keys, bits):
    size = np.int64(1) << bits
    mask = size - 1
    shift = np.int64(64 - bits)
    hk = np.full(size, -1, np.int64)
    hv = np.full(size, -1, np.int64)
    for e in range(keys.shape[0]):
        _h_insert(hk, hv, keys[e], e, shift, mask)
    return hk, hv


# --------------------------------------------------------------------------- triangle measures


@numba.njit(**INLINE)
def _tri(px, py, pz, qx, qy, qz, rx, ry, rz):
    """(smallest angle in radians, n0, n1, n2, |n|) of triangle (p, q, r), n = (q-p) x (r-p)."""
    s2, nn, n0, n1, n2, _ = tri_squared(px, py, pz, qx, qy, qz, rx, ry, rz)
    # the smallest angle is opposite the shortest edge and is <= 60 deg: asin is monotone there
    ang = math.asin(math.sqrt(min(s2, 1.0)))
    return ang, n0, n1, n2, math.sqrt(nn)


@numba.njit(**INLINE)
def _cos(u0, u1, u2, un, v0, v1, v2, vn):
    d = un * vn
    return (u0 * v0 + u1 * v1 + u2 * v2) / d if d > 0.0 else -2.0


# --------------------------------------------------------------------------- sweep


@numba.njit(**JIT)
def _flip_sweeps(P, T, FE, EF, EV, locked, hk, hv, shift, mask, n, cosmax, gain, max_sweeps, below, dmax2):
    """Sequential flip sweeps, in place on T, FE, EF, EV, hk, hv. Returns the flip count."""
    E = EV.shape[0]
    flips = 0
    for _sweep in range(max_sweeps):
        changed = 0
        for e in range(E):
            if locked[e]:
                continue
            f1 = EF[e, 0]
            f2 = EF[e, 1]
            u = EV[e, 0]
            v = EV[e, 1]
            # local side i of f1 holding the edge; orient so that f1 runs a -> b
            i = -1
            for s in range(3):
                x = T[f1, s]
                y = T[f1, (s + 1) % 3]
                if (x == u and y == v) or (x == v and y == u):
                    i = s
            if i < 0:
                continue
            a = T[f1, i]
            b = T[f1, (i + 1) % 3]
            c = T[f1, (i + 2) % 3]
            j = -1
            for s in range(3):
                if T[f2, s] == b and T[f2, (s + 1) % 3] == a:
                    j = s
            if j < 0:  # the two faces disagree on orientation: leave the edge alone
                continue
            d = T[f2, (j + 2) % 3]
            if c == d:
                continue
            ax, ay, az = P[a, 0], P[a, 1], P[a, 2]
            bx, by, bz = P[b, 0], P[b, 1], P[b, 2]
            cx, cy, cz = P[c, 0], P[c, 1], P[c, 2]
            dx, dy, dz = P[d, 0], P[d, 1], P[d, 2]
            m1, p0, p1, p2, pn = _tri(ax, ay, az, bx, by, bz, cx, cy, cz)
            m2, q0, q1, q2, qn = _tri(bx, by, bz, ax, ay, az, dx, dy, dz)
            m3, r0, r1, r2, rn = _tri(cx, cy, cz, ax, ay, az, dx, dy, dz)
            m4, s0, s1, s2, sn = _tri(dx, dy, dz, bx, by, bz, cx, cy, cz)
            if min(m3, m4) <= min(m1, m2) + gain or not min(m1, m2) < below:
                continue
            if _cos(p0, p1, p2, pn, q0, q1, q2, qn) < cosmax:
                continue
            if (_cos(r0, r1, r2, rn, p0, p1, p2, pn) < cosmax or _cos(r0, r1, r2, rn, q0, q1, q2, qn) < cosmax
                    or _cos(s0, s1, s2, sn, p0, p1, p2, pn) < cosmax
                    or _cos(s0, s1, s2, sn, q0, q1, q2, qn) < cosmax):
                continue
            if dmax2 < np.inf:
                # the surface moves by about the distance between the two diagonals
                # (a, b) and (c, d): 6 vol(a, b, c, d) / |(b - a) x (d - c)|
                ex, ey, ez = bx - ax, by - ay, bz - az
                gx, gy, gz = dx - cx, dy - cy, dz - cz
                wx, wy, wz = ey * gz - ez * gy, ez * gx - ex * gz, ex * gy - ey * gx
                h = (cx - ax) * wx + (cy - ay) * wy + (cz - az) * wz
                if h * h > dmax2 * (wx * wx + wy * wy + wz * wz):
                    continue
            knew = min(c, d) * n + max(c, d)
            if _h_find(hk, knew, shift, mask) >= 0:
                continue
            # ---- flip: f1 = (c, a, d), f2 = (d, b, c)
            e_bc = FE[f1, (i + 1) % 3]
            e_ca = FE[f1, (i + 2) % 3]
            e_ad = FE[f2, (j + 1) % 3]
            e_db = FE[f2, (j + 2) % 3]
            T[f1, 0] = c
            T[f1, 1] = a
            T[f1, 2] = d
            T[f2, 0] = d
            T[f2, 1] = b
            T[f2, 2] = c
            FE[f1, 0] = e_ca
            FE[f1, 1] = e_ad
            FE[f1, 2] = e
            FE[f2, 0] = e_db
            FE[f2, 1] = e_bc
            FE[f2, 2] = e
            if EF[e_ad, 0] == f2:
                EF[e_ad, 0] = f1
            elif EF[e_ad, 1] == f2:
                EF[e_ad, 1] = f1
            if EF[e_bc, 0] == f1:
                EF[e_bc, 0] = f2
            elif EF[e_bc, 1] == f1:
                EF[e_bc, 1] = f2
            kold = min(a, b) * n + max(a, b)
            _h_delete(hk, hv, _h_find(hk, kold, shift, mask), shift, mask)
            _h_insert(hk, hv, knew, e, shift, mask)
            EV[e, 0] = min(c, d)
            EV[e, 1] = max(c, d)
            changed += 1
        flips += changed
        if changed == 0:
            break
    return flips


# --------------------------------------------------------------------------- public


def improve_by_flips(P, T, feature_keys, *, max_dihedral_deg=10.0, min_gain_deg=0.01, max_sweeps=10,
                     below_deg=180.0, max_distance=np.inf):
    """Flip edges of a triangle surface to raise its smallest angles.

    Parameters
    ----------
    P : (n, 3) float64 points (never moved)
    T : (F, 3) int64 consistently oriented triangles of a manifold surface (borders allowed)
    feature_keys : (K,) int64 sorted packed keys ``min(a, b) * n + max(a, b)`` of edges
        that are never flipped (borders, edges with more than two faces and edges
        whose two faces disagree on orientation are never flipped either)
    max_dihedral_deg : float in [0, 180], largest angle between the two old face
        normals, and between each new face normal and both old ones
    min_gain_deg : float >= 0, a flip must raise the pair's smallest angle by more than this
    max_sweeps : int >= 0, sweeps over all edges (stops earlier when one sweep flips nothing)
    below_deg : float > 0, only pairs whose smallest angle is below this are flipped
        (the clean-up of the faces below an angle floor; 180: any pair)
    max_distance : float >= 0, largest distance between the old and the new diagonal
        (how far the surface moves); inf: no bound

    Returns
    -------
    T_new : (F, 3) int64, same orientation; the flipped pair ``(a, b, c), (b, a, d)``
        becomes ``(c, a, d), (d, b, c)`` in the same rows
    n_flips : int
    """
    P = np.ascontiguousarray(P, dtype=np.float64)
    T = np.array(T, dtype=np.int64, copy=True, order="C")
    fk = np.asarray(feature_keys, dtype=np.int64).ravel()
    if P.ndim != 2 or P.shape[1] != 3:
        raise InvalidMeshError(f"points must have shape (n, 3), got {P.shape}")
    if T.ndim != 2 or T.shape[1] != 3:
        raise InvalidMeshError(f"triangles must have shape (F, 3), got {T.shape}")
    n = len(P)
    if len(T) and (T.min() < 0 or T.max() >= n):
        bad = int(np.flatnonzero(((T < 0) | (T >= n)).any(1))[0])
        raise InvalidMeshError(f"triangle {bad} has a point index out of range [0, {n}): {T[bad].tolist()}")
    if not 0.0 <= float(max_dihedral_deg) <= 180.0:
        raise ParameterError(f"max_dihedral_deg must be in [0, 180], got {max_dihedral_deg!r}")
    if not float(min_gain_deg) >= 0.0:
        raise ParameterError(f"min_gain_deg must be >= 0, got {min_gain_deg!r}")
    if not float(below_deg) > 0.0:
        raise ParameterError(f"below_deg must be > 0, got {below_deg!r}")
    if not float(max_distance) >= 0.0:
        raise ParameterError(f"max_distance must be >= 0, got {max_distance!r}")
    if int(max_sweeps) < 0:
        raise ParameterError(f"max_sweeps must be >= 0, got {max_sweeps!r}")
    F = len(T)
    if F < 2 or int(max_sweeps) == 0:
        return T, 0
    # ---- edges from the half-edges (f, i) = (T[f, i], T[f, i+1])
    h0 = T.ravel()
    h1 = T[:, [1, 2, 0]].ravel()
    hkey = np.minimum(h0, h1) * n + np.maximum(h0, h1)
    keys, inv, cnt = np.unique(hkey, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    E = len(keys)
    FE = inv.reshape(F, 3).astype(np.int64)
    order = np.argsort(inv, kind="stable")
    start = np.concatenate(([0], np.cumsum(cnt)[:-1]))
    EF = np.full((E, 2), -1, np.int64)
    EF[:, 0] = order[start] // 3
    two = cnt >= 2
    EF[two, 1] = order[start[two] + 1] // 3
    EV = np.stack([keys // n, keys % n], axis=1).astype(np.int64)
    locked = cnt != 2
    if len(fk):
        pos = np.clip(np.searchsorted(fk, keys), 0, len(fk) - 1)
        locked |= fk[pos] == keys
    bits = max(4, int(np.ceil(np.log2(2 * E + 1))) + 1)
    hk, hv = _build_hash(keys, bits)
    cosmax = float(np.cos(np.radians(float(max_dihedral_deg))))
    flips = _flip_sweeps(P, T, FE, EF, EV, locked, hk, hv, np.int64(64 - bits), np.int64((1 << bits) - 1),
                         np.int64(n), cosmax, float(np.radians(float(min_gain_deg))), int(max_sweeps),
                         float(np.radians(float(below_deg))), float(max_distance) ** 2)
    return T, int(flips)
