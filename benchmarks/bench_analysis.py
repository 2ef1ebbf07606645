"""Benchmark of the mesh analysis (metric, H-shock, metric coarsening,
anisotropy, layering) on a 1M-cell 2D hybrid mesh and on the default airfoil.

    .venv/bin/python benchmarks/bench_analysis.py [--cells 1000000] [--profile]

Prints one Markdown table row per case (stage timings in seconds); the
``## analysis`` section of benchmarks/README.md records a run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def stages(mesh):
    from metriccoarsen.volume import metric as Mt
    from metriccoarsen.model import topology as T
    from metriccoarsen.volume.layering import aniso_classes, layer_points

    t = {}
    t0 = time.perf_counter()
    T.edges(mesh)
    T.point_cells(mesh)
    t["topology"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    M, _ = Mt.point_metric(mesh, return_cell_metric=True)
    t["point_metric"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    M, ch = Mt.hshock(mesh, M)
    t["hshock"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    h, V = Mt.sizes_directions(M)
    Mt.from_sizes(Mt.coarsen_sizes(h, 2.0), V)
    ratio = h[:, -1] / h[:, 0]
    aniso = ratio > 4.0
    aniso_classes(ratio)
    t["coarsen+classes"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    lay = layer_points(mesh, h, V, aniso)
    t["layering"] = time.perf_counter() - t0
    return t, lay, int(aniso.sum()), int(ch.sum())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=1_000_000)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    from metriccoarsen.volume.analysis import analyse
    from metriccoarsen.volume.default_mesh import naca0012, structured_hybrid

    cases = [("structured_hybrid 2D", lambda: structured_hybrid(args.cells, dim=2)),
             ("naca0012 default", lambda: naca0012())]
    print("| mesh | points | cells | analyse() s | topology | point metric | H-shock | coarsen+classes | layering | aniso pts | layers | hshock changed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, make in cases:
        mesh = make()
        t0 = time.perf_counter()
        a = analyse(mesh)
        total = time.perf_counter() - t0
        t, lay, na, nch = stages(make())  # fresh mesh: caches empty
        print(f"| {name} | {mesh.n_points} | {mesh.n_cells} | {total:.2f} | " + " | ".join(f"{v:.2f}" for v in t.values())
              + f" | {int(a.anisotropic.sum())} | {a.n_layers} | {a.hshock_changed} |")
        if args.profile:
            import cProfile
            import pstats

            m2 = make()
            cProfile.runctx("analyse(m2)", globals(), {"analyse": analyse, "m2": m2}, "/tmp/bench_analysis.prof")
            pstats.Stats("/tmp/bench_analysis.prof").sort_stats("tottime").print_stats(12)
    import numpy, scipy

    print(f"\nnumpy {numpy.__version__}, scipy {scipy.__version__}")


if __name__ == "__main__":
    main()
