"""Time collapse().

Default: one collapse() call on a ~1M-cell 2D quad/triangle mesh with ~25% of
the points as candidates (random edge to a neighbour, random priorities).

    python benchmarks/bench_collapse.py [--n 1000000] [--frac 0.25] [--profile]

With --level: every collapse() call made by one coarsening level
(``mc.coarsen(structured_hybrid(n, dim=d), levels=1)``, the engine benchmark's
meshes), one line per call (points, candidates, groups, rounds,
accepted, seconds; stage order as in hierarchy.coarsen_level) and the collapse
share of the level:

    python benchmarks/bench_collapse.py --level --sizes 250000,1000000 --dims 2,3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from metriccoarsen import topology as T
from metriccoarsen.collapse import Reason, collapse
from metriccoarsen.mesh import HybridMesh


def build(n_cells: int, seed: int = 0) -> HybridMesh:
    """Structured grid of about n_cells cells: 80% quads, 20% of the quads split in two triangles."""
    nx = int(np.sqrt(n_cells / 1.1))
    ny = nx
    x, y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="ij")
    pts = np.c_[x.ravel(), y.ravel()]
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    q = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    split = np.random.default_rng(seed).random(len(q)) < 0.1
    tris = np.r_[q[split][:, [0, 1, 2]], q[split][:, [0, 2, 3]]]
    return HybridMesh(points=pts, cells=[("triangle", tris), ("quad", q[~split])])


def candidates(m: HybridMesh, frac: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    A = T.point_adjacency(m)
    u = np.flatnonzero(rng.random(m.n_points) < frac)
    deg = np.diff(A.indptr)[u]
    j = (rng.random(len(u)) * deg).astype(np.int64)
    v = A.indices[A.indptr[u] + j].astype(np.int64)
    return u, v, rng.random(len(u))


def level(sizes, dims):
    """Time the collapse() calls of one coarsening level per (dim, size)."""
    import metriccoarsen as mc
    from metriccoarsen import collapse as CM
    from metriccoarsen.default_mesh import structured_hybrid

    orig = CM.collapse
    for dim in dims:
        for n in sizes:
            mesh = structured_hybrid(n, dim=dim)
            calls = []

            def timed(m, remove, keep, **kw):
                t = time.perf_counter()
                r = orig(m, remove, keep, **kw)
                g = kw.get("group")
                ng = len(np.unique(g)) if g is not None else len(remove)
                calls.append((m.n_points, len(remove), ng, r.rounds, r.n_accepted, time.perf_counter() - t))
                return r

            CM.collapse = timed
            try:
                t0 = time.perf_counter()
                mc.coarsen(mesh, levels=1)
                tl = time.perf_counter() - t0
            finally:
                CM.collapse = orig
            print(f"{dim}D {mesh.n_cells} cells: level {tl:.2f} s, collapse {sum(c[-1] for c in calls):.2f} s "
                  f"in {len(calls)} calls")
            for c in calls:
                print(f"   points {c[0]} candidates {c[1]} groups {c[2]} rounds {c[3]} accepted {c[4]}: {c[5]:.2f} s")
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--level", action="store_true")
    ap.add_argument("--sizes", default="250000,1000000")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--frac", type=float, default=0.25)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args(argv)
    if a.level:
        return level([int(x) for x in a.sizes.split(",")], [int(x) for x in a.dims.split(",")])
    t0 = time.perf_counter()
    m = build(a.n)
    u, v, pri = candidates(m, a.frac)
    m = m.replace()  # fresh caches: the call pays for its topology
    t1 = time.perf_counter()
    print(f"mesh: {m.n_cells} cells ({m.cell_counts()}), {m.n_points} points, {len(u)} candidates; build {t1 - t0:.2f} s")
    if a.profile:
        import cProfile
        import pstats

        cProfile.runctx("res = collapse(m, u, v, priority=pri, max_rounds=a.rounds)", globals(), locals(), "/tmp/collapse.prof")
        pstats.Stats("/tmp/collapse.prof").sort_stats("cumulative").print_stats(25)
        return 0
    t2, c2 = time.perf_counter(), time.process_time()
    res = collapse(m, u, v, priority=pri, max_rounds=a.rounds)
    t3, c3 = time.perf_counter(), time.process_time()
    counts = {Reason(k).name: int((res.reason == k).sum()) for k in np.unique(res.reason)}
    print(f"collapse: {t3 - t2:.2f} s wall, {c3 - c2:.2f} s cpu, rounds {res.rounds}, accepted {res.n_accepted}, reasons {counts}")
    print(f"result: {res.mesh.n_cells} cells {res.mesh.cell_counts()}, {res.mesh.n_points} points")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
