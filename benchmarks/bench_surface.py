"""Surface coarsening speed and quality vs fast-simplification and PyMeshLab's QEM.

Usage: .venv/bin/python benchmarks/bench_surface.py [--faces 500000] [--ratio 0.1] [--repeat 5]
       .venv-blender/bin/python benchmarks/bench_surface.py --uv-sphere [--repeat 3]

Builds a bumpy torus with ``--faces`` triangles (a closed genus-1 surface, smooth
with bumps), coarsens it to ``--ratio`` of its faces with the three tools in the
same run and prints a markdown table (time, faces, Hausdorff by PyMeshLab, angles).

``--uv-sphere``: the quad path alone on the mesh of the Blender test
(``primitive_uv_sphere_add(segments=512, ring_count=400)``: 203,776 quads + 1,024
pole triangles) with the Blender operator's defaults, without and with the UV seam
meridian as feature edges; prints wall and CPU time of each call (the first call
of a process pays the page faults of fresh memory, as the operator does).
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


def uv_sphere(segments: int = 512, rings: int = 400):
    """Blender-like UV sphere: (rings - 1) latitude circles of ``segments`` points plus
    the two poles; quads between circles, triangle fans at the poles. Returns points
    (N, 3), triangles (2 segments, 3), quads ((rings - 2) segments, 4) and the seam
    meridian edges (rings, 2) (where u wraps from 1 to 0)."""
    th = np.pi * np.arange(1, rings) / rings
    ph = 2 * np.pi * np.arange(segments) / segments
    T, F = np.meshgrid(th, ph, indexing="ij")
    P = np.stack([np.sin(T) * np.cos(F), np.sin(T) * np.sin(F), np.cos(T)], -1).reshape(-1, 3)
    P = np.vstack([P, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    top, bot = len(P) - 2, len(P) - 1
    r, s = np.meshgrid(np.arange(rings - 2), np.arange(segments), indexing="ij")
    a, b = r * segments + s, r * segments + (s + 1) % segments
    c, d = (r + 1) * segments + (s + 1) % segments, (r + 1) * segments + s
    Q = np.stack([a, d, c, b], -1).reshape(-1, 4)
    s = np.arange(segments)
    base = (rings - 2) * segments
    Tr = np.concatenate([np.stack([np.full(segments, top), s, (s + 1) % segments], -1),
                         np.stack([np.full(segments, bot), base + (s + 1) % segments, base + s], -1)])
    ring0 = np.arange(rings - 1) * segments
    seam = np.concatenate([np.stack([ring0[:-1], ring0[1:]], 1), [[top, 0], [bot, base]]])
    return P, Tr, Q, seam


def bench_uv_sphere(repeat: int):
    from metriccoarsen.surface import coarsen_surface

    P, T, Q, seam = uv_sphere()
    print(f"UV sphere 512 x 400: {len(Q)} quads + {len(T)} triangles -> 10 %, numpy {np.__version__}")
    print("| feature edges | call | wall_s | cpu_s | faces | quads | triangles | passes |")
    print("|---|---|---|---|---|---|---|---|")
    for name, fe in (("none (Blender's sphere has no seams marked)", np.zeros((0, 2), np.int64)),
                     ("seam meridian", seam)):
        for i in range(repeat):
            t, c = time.perf_counter(), time.process_time()
            r = coarsen_surface(P, {"triangle": T, "quad": Q}, target_ratio=0.1, geom_tol=0.001,
                                preserve_boundary=True, preserve_features=True, feature_angle=60.0,
                                feature_edges=fe, keep_quads=True, smooth_iter=1)
            t, c = time.perf_counter() - t, time.process_time() - c
            s = r.stats
            print(f"| {name} | {i + 1} | {t:.2f} | {c:.2f} | {s['faces_after']} | {s['quads']} | {s['triangles']} "
                  f"| {s['passes']} |")


def main():
    if "--uv-sphere" in __import__("sys").argv:
        ap = argparse.ArgumentParser()
        ap.add_argument("--uv-sphere", action="store_true")
        ap.add_argument("--repeat", type=int, default=3)
        bench_uv_sphere(ap.parse_args().repeat)
        return
    import fast_simplification
    import pymeshlab

    from metriccoarsen.surface import coarsen_surface
    from metriccoarsen.surface._topo import min_angles_deg

    ap = argparse.ArgumentParser()
    ap.add_argument("--faces", type=int, default=500_000)
    ap.add_argument("--ratio", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=5)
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

    # the first call of a process loads the compiled kernels from numba's cache
    # (compiles them once per install): timed apart; then best of --repeat,
    # ours and fast-simplification interleaved (the machine is shared)
    t = time.perf_counter()
    res = coarsen_surface(P, F, target_ratio=args.ratio)
    first = time.perf_counter() - t
    ours, fast = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        res = coarsen_surface(P, F, target_ratio=args.ratio)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        Pf, Ff = fast_simplification.simplify(P, F, target_reduction=1 - args.ratio)
        fast.append(time.perf_counter() - t)
    measure("metriccoarsen", res.points, res.faces["triangle"], min(ours))
    measure("fast_simplification", Pf, Ff, min(fast))
    tq = []
    for _ in range(2):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(P, F))
        t = time.perf_counter()
        ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(args.ratio * len(F)))
        tq.append(time.perf_counter() - t)
    measure("pymeshlab QEM", ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix(), min(tq))
    print(f"bumpy torus, {len(F)} faces -> {args.ratio:.0%}; time = best of {args.repeat} (QEM: of 2), same run")
    print("| tool | faces | time_s | hausdorff_max | hausdorff_mean | min_angle_deg | frac_below_10 |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.2f} | {r[3]:.2e} | {r[4]:.2e} | {r[5]:.2f} | {r[6]:.4f} |")
    print(f"\nmetriccoarsen / fast_simplification: {min(ours) / min(fast):.2f}x (target <= 2); "
          f"metriccoarsen / PyMeshLab QEM: {min(ours) / min(tq):.2f}x (target < 1); "
          f"first call of the process {first:.2f} s; all runs ours {[round(x, 2) for x in ours]}, "
          f"fast-simplification {[round(x, 2) for x in fast]}")
    print(f"passes {res.stats['passes']}, collapses {res.stats['collapses']}")


if __name__ == "__main__":
    main()
