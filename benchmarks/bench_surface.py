"""Surface coarsening speed and quality vs fast-simplification and PyMeshLab's QEM.

Usage: .venv/bin/python benchmarks/bench_surface.py [--faces 500000] [--ratio 0.1]

Builds a bumpy torus with ``--faces`` triangles (a closed genus-1 surface, smooth
with bumps), coarsens it to ``--ratio`` of its faces with the three tools in the
same run and prints a markdown table (time, faces, Hausdorff by PyMeshLab, angles).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def bumpy_torus(n_faces: int):
    n = int(np.sqrt(n_faces / 2))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n, endpoint=False), np.linspace(0, 2 * np.pi, n, endpoint=False))
    r = 0.3 * (1 + 0.08 * np.sin(7 * u) * np.cos(5 * v))
    R = 1.0
    P = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * n + i).ravel()
    b = (j * n + (i + 1) % n).ravel()
    c = (((j + 1) % n) * n + (i + 1) % n).ravel()
    d = (((j + 1) % n) * n + i).ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return P, F


def main():
    import fast_simplification
    import pymeshlab

    from metriccoarsen.surface import coarsen_surface
    from metriccoarsen.surface._topo import min_angles_deg

    ap = argparse.ArgumentParser()
    ap.add_argument("--faces", type=int, default=500_000)
    ap.add_argument("--ratio", type=float, default=0.1)
    args = ap.parse_args()
    P, F = bumpy_torus(args.faces)
    diag = float(np.linalg.norm(P.max(0) - P.min(0)))
    rows = []

    def measure(name, Pc, Tc, t):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(P, F))
        ms.add_mesh(pymeshlab.Mesh(Pc, Tc))
        r1 = ms.get_hausdorff_distance(sampledmesh=0, targetmesh=1, samplevert=True, sampleface=True, samplenum=len(F))
        r2 = ms.get_hausdorff_distance(sampledmesh=1, targetmesh=0, samplevert=True, sampleface=True, samplenum=len(F))
        a = min_angles_deg(np.asarray(Pc, float), np.asarray(Tc, np.int64))
        rows.append((name, len(Tc), t, max(r1["max"], r2["max"]) / diag, max(r1["mean"], r2["mean"]) / diag,
                     float(a.min()), float(np.mean(a < 10))))

    t = time.perf_counter()
    res = coarsen_surface(P, F, target_ratio=args.ratio)
    measure("metriccoarsen", res.points, res.faces["triangle"], time.perf_counter() - t)
    t = time.perf_counter()
    Pf, Ff = fast_simplification.simplify(P, F, target_reduction=1 - args.ratio)
    measure("fast_simplification", Pf, Ff, time.perf_counter() - t)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(P, F))
    t = time.perf_counter()
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(args.ratio * len(F)))
    tq = time.perf_counter() - t
    measure("pymeshlab QEM", ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix(), tq)
    print(f"bumpy torus, {len(F)} faces -> {args.ratio:.0%}")
    print("| tool | faces | time_s | hausdorff_max | hausdorff_mean | min_angle_deg | frac_below_10 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.2f} | {r[3]:.2e} | {r[4]:.2e} | {r[5]:.2f} | {r[6]:.4f} |")
    print(f"passes {res.stats['passes']}, collapses {res.stats['collapses']}")


if __name__ == "__main__":
    main()
