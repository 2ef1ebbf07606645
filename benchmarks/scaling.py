"""Scaling of read, analysis, one coarsening level and write with the mesh size.

    .venv/bin/python benchmarks/scaling.py [--max-cells 2000000] [--budget 540] [--png scaling.png]

Families (generated, numpy only):

* ``hybrid2d``: :func:`metriccoarsen.volume.default_mesh.structured_hybrid` (dim=2:
  stretched quad layer + triangles), written/read as SU2;
* ``hybrid3d``: the same extruded (dim=3: hexahedra + wedges), SU2;
* ``surface``: a closed triangulated torus (``2 n m`` triangles), OFF.

Sizes 10k, 30k, 100k, 300k, 1M, 2M (up to ``--max-cells``). Each size runs in
its own subprocess (so the peak resident memory, ``ru_maxrss``, is that run's);
stages: write (the generated mesh to a file), read, ``analyse``, ``coarsen``
(one level: it repeats the analysis inside), and write of the coarse mesh.
A size is skipped when its predicted time (previous size x ratio^1.2) would not
fit in the remaining ``--budget`` seconds, so the whole run stays under 10
minutes on a 2-core machine. The exponent ``b`` of ``time ~ cells^b`` is
fitted (least squares in log-log) per family and stage over the largest four
sizes run (target: b <= 1.1, linear).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time

SIZES = (10_000, 30_000, 100_000, 300_000, 1_000_000, 2_000_000)
FAMILIES = ("hybrid2d", "hybrid3d", "surface")
STAGES = ("write", "read", "analysis", "coarsen", "write_coarse")


def torus(n_faces: int):
    """Closed triangulated torus with about ``n_faces`` triangles (2 n m, n = 2 m)."""
    import numpy as np

    from metriccoarsen import HybridMesh

    m = max(3, int(round(math.sqrt(n_faces / 4.0))))
    n = 2 * m
    u, v = np.meshgrid(np.arange(n) * 2 * np.pi / n, np.arange(m) * 2 * np.pi / m, indexing="ij")
    R, r = 1.0, 0.4
    P = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, ((i + 1) % n) * m + j
    c, d = ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
    T = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return HybridMesh(points=P, cells=[("triangle", T)])


def worker(family: str, n: int, tmp: str) -> dict:
    import warnings

    warnings.simplefilter("ignore")
    import metriccoarsen as mc
    from metriccoarsen.volume.analysis import analyse
    from metriccoarsen.volume.default_mesh import structured_hybrid

    def rss():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # MiB (Linux: KiB)

    t0 = time.perf_counter()
    if family == "surface":
        mesh, ext = torus(n), ".off"
    else:
        mesh, ext = structured_hybrid(n, dim=2 if family == "hybrid2d" else 3), ".su2"
    out = {"family": family, "target": n, "cells": int(mesh.n_cells), "points": int(mesh.n_points),
           "generate": time.perf_counter() - t0, "rss_generate": rss()}
    path = os.path.join(tmp, f"{family}_{n}{ext}")
    t0 = time.perf_counter()
    mc.write(mesh, path)
    out["write"] = time.perf_counter() - t0
    del mesh
    t0 = time.perf_counter()
    mesh = mc.read(path)
    out["read"], out["rss_read"] = time.perf_counter() - t0, rss()
    t0 = time.perf_counter()
    analyse(mesh)
    out["analysis"], out["rss_analysis"] = time.perf_counter() - t0, rss()
    mesh = mc.read(path)  # fresh caches: coarsen does its own analysis
    t0 = time.perf_counter()
    res = mc.coarsen(mesh, levels=1)
    out["coarsen"], out["rss_coarsen"] = time.perf_counter() - t0, rss()
    coarse = res.meshes[-1]
    out["coarse_cells"] = int(coarse.n_cells)
    t0 = time.perf_counter()
    mc.write(coarse, os.path.join(tmp, f"{family}_{n}_coarse{ext}"))
    out["write_coarse"] = time.perf_counter() - t0
    out["peak_rss_mib"] = rss()
    for f in os.listdir(tmp):
        os.remove(os.path.join(tmp, f))
    return out


def fit_exponent(cells, times) -> float:
    import numpy as np

    x, y = np.log(np.asarray(cells, float)), np.log(np.maximum(np.asarray(times, float), 1e-6))
    if len(x) < 2:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-cells", type=int, default=2_000_000)
    ap.add_argument("--budget", type=float, default=540.0, help="seconds for the whole run (default 540)")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--png", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "scaling.png"))
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", nargs=3, metavar=("FAMILY", "N", "TMP"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        fam, n, tmp = args.worker
        print(json.dumps(worker(fam, int(n), tmp)))
        return 0
    fams = [f for f in args.families.split(",") if f]
    sizes = [s for s in SIZES if s <= args.max_cells]
    if args.max_cells not in sizes and args.max_cells > sizes[-1]:
        sizes.append(args.max_cells)
    start = time.perf_counter()
    rows, skipped = [], []
    last = {}
    with tempfile.TemporaryDirectory(prefix="mc-scaling-") as tmp:
        for n in sizes:
            for fam in fams:
                left = args.budget - (time.perf_counter() - start)
                if fam in last:
                    pn, pt = last[fam]
                    pred = pt * (n / pn) ** 1.2
                    if pred > left or last[fam] is None:
                        skipped.append((fam, n, f"predicted {pred:.0f} s > {left:.0f} s left"))
                        last[fam] = (n, pred)
                        continue
                t0 = time.perf_counter()
                try:
                    r = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", fam, str(n), tmp],
                                       capture_output=True, text=True, timeout=max(5.0, left))
                except subprocess.TimeoutExpired:
                    skipped.append((fam, n, "timed out"))
                    last[fam] = (n, 1e9)
                    continue
                wall = time.perf_counter() - t0
                if r.returncode != 0:
                    skipped.append((fam, n, "failed: " + (r.stderr.strip().splitlines() or ["?"])[-1]))
                    last[fam] = (n, 1e9)
                    continue
                row = json.loads(r.stdout.strip().splitlines()[-1])
                row["wall"] = wall
                row["total"] = sum(row[s] for s in STAGES)
                rows.append(row)
                last[fam] = (n, wall)
                print(f"{fam:9s} {row['cells']:>9d} cells: " + ", ".join(f"{s} {row[s]:.2f}" for s in STAGES)
                      + f", total {row['total']:.2f} s, peak {row['peak_rss_mib']:.0f} MiB", flush=True)
    elapsed = time.perf_counter() - start
    print(f"\nelapsed {elapsed:.0f} s (budget {args.budget:.0f} s)\n")
    cols = ["family", "cells", "points", "coarse cells"] + [f"{s} (s)" for s in STAGES] + ["total (s)", "peak RSS (MiB)"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print(f"| {r['family']} | {r['cells']:,} | {r['points']:,} | {r['coarse_cells']:,} | "
              + " | ".join(f"{r[s]:.2f}" for s in STAGES) + f" | {r['total']:.2f} | {r['peak_rss_mib']:.0f} |")
    print()
    print("| family | " + " | ".join(f"b {s}" for s in STAGES) + " | b total | b peak RSS | linear (b total <= 1.1) |")
    print("|---|" + "---|" * (len(STAGES) + 3))
    fits = {}
    for fam in fams:
        rs = sorted((r for r in rows if r["family"] == fam), key=lambda r: r["cells"])[-4:]
        if len(rs) < 2:
            continue
        c = [r["cells"] for r in rs]
        b = {s: fit_exponent(c, [r[s] for r in rs]) for s in STAGES + ("total",)}
        b["rss"] = fit_exponent(c, [r["peak_rss_mib"] for r in rs])
        fits[fam] = b
        print(f"| {fam} | " + " | ".join(f"{b[s]:.2f}" for s in STAGES) + f" | {b['total']:.2f} | {b['rss']:.2f} | "
              + ("yes" if b["total"] <= 1.1 else "NO") + " |")
    for fam, n, why in skipped:
        print(f"skipped {fam} {n}: {why}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "fits": fits, "skipped": skipped, "elapsed": elapsed}, f, indent=2)
    if rows and args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axs = plt.subplots(1, 2, figsize=(12, 4.5))
        for fam in fams:
            rs = sorted((r for r in rows if r["family"] == fam), key=lambda r: r["cells"])
            if not rs:
                continue
            c = [r["cells"] for r in rs]
            ln, = axs[0].loglog(c, [r["total"] for r in rs], "o-", label=f"{fam} total (b={fits.get(fam, {}).get('total', float('nan')):.2f})")
            for s, mk in (("read", "--"), ("analysis", ":"), ("coarsen", "-.")):
                axs[0].loglog(c, [r[s] for r in rs], mk, color=ln.get_color(), alpha=0.6)
            axs[1].loglog(c, [r["peak_rss_mib"] for r in rs], "o-", label=fam)
        c0 = [sizes[0], sizes[-1]]
        axs[0].loglog(c0, [1.0, c0[1] / c0[0]], "k:", lw=0.8, label="linear")
        axs[0].set_xlabel("cells"), axs[0].set_ylabel("time (s): total, read --, analysis :, coarsen -.")
        axs[1].set_xlabel("cells"), axs[1].set_ylabel("peak RSS (MiB)")
        for ax in axs:
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
