"""Time collapse().

Default: one collapse() call on a ~1M-cell 2D quad/triangle mesh with ~25% of
the points as candidates (random edge to a neighbour, random priorities).

    python benchmarks/bench_collapse.py [--n 1000000] [--frac 0.25] [--profile]

With --level: every collapse() call made by one coarsening level
(``mc.coarsen(structured_hybrid(n, dim=d), levels=1)``, the engine benchmark's
meshes), one line per call (points, candidates, groups, rounds,
accepted, seconds; stage order as in hierarchy.coarsen_level) and the collapse
share of the level:

    python benchmarks/bench_collapse.py --level --sizes 250000,1000000 --dims 2,3 [--warm 20000]

With --record DIR (and --level): every collapse() call of the level is also
pickled to DIR (its input mesh with its caches, its arguments and its result);
--replay DIR runs the recorded calls again and compares every output exactly
(accepted, reason, rounds, fine_to_coarse, point_parent, cell / facet parents,
the output mesh's points, blocks, zones and data), timing each call:

    python benchmarks/bench_collapse.py --level --sizes 250000 --dims 2 --record /tmp/rec
    python benchmarks/bench_collapse.py --replay /tmp/rec
"""

from __future__ import annotations

import argparse
import glob
import os
import pickle
import time

import numpy as np

from metriccoarsen.model import topology as T
from metriccoarsen.volume.collapse import Reason, collapse
from metriccoarsen.model.mesh import HybridMesh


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


def level(sizes, dims, record=None, warm=0):
    """Time the collapse() calls of one coarsening level per (dim, size);
    with ``record`` (a directory) pickle every call and its result there;
    ``warm`` > 0: first one untimed level on a mesh of that many cells per
    dimension (numba kernels loaded, transition tables built)."""
    import metriccoarsen as mc
    from metriccoarsen.volume import collapse as CM
    from metriccoarsen.volume.default_mesh import structured_hybrid

    orig = CM.collapse
    for dim in dims if warm else ():
        mc.coarsen(structured_hybrid(warm, dim=dim), levels=1)
    for dim in dims:
        for n in sizes:
            mesh = structured_hybrid(n, dim=dim)
            calls = []

            def timed(m, remove, keep, **kw):
                blob = pickle.dumps((m, remove, keep, kw), protocol=5) if record else None
                t = time.perf_counter()
                r = orig(m, remove, keep, **kw)
                if record:
                    os.makedirs(record, exist_ok=True)
                    with open(os.path.join(record, f"{dim}d_{n}_{len(calls):02d}.pkl"), "wb") as fh:
                        pickle.dump((blob, r), fh, protocol=5)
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


def _mesh_arrays(m):
    """Every array of a mesh, flattened into (name, array) pairs (for exact comparison)."""
    out = [("points", m.points)]
    for i, b in enumerate(m.cells):
        out += [(f"cells[{i}].{b.type}", b.data), (f"cell_zone[{i}]", m.cell_zone[i])]
    for i, b in enumerate(m.facets):
        out += [(f"facets[{i}].{b.type}", b.data), (f"facet_zone[{i}]", m.facet_zone[i])]
    for k, v in m.point_data.items():
        out.append((f"point_data[{k}]", np.asarray(v)))
    for k, v in m.cell_data.items():
        out += [(f"cell_data[{k}][{i}]", np.asarray(a)) for i, a in enumerate(v)]
    return out


def compare(ref, got) -> list[str]:
    """Differences between two CollapseResults (empty when identical)."""
    diffs = []
    if ref.rounds != got.rounds:
        diffs.append(f"rounds {ref.rounds} != {got.rounds}")
    pairs = [(k, getattr(ref, k), getattr(got, k)) for k in ("accepted", "reason", "fine_to_coarse", "point_parent")]
    for k in ("cell_parent", "facet_parent"):
        a, b = getattr(ref, k), getattr(got, k)
        if len(a) != len(b):
            diffs.append(f"{k}: {len(a)} blocks != {len(b)}")
        pairs += [(f"{k}[{i}]", x, y) for i, (x, y) in enumerate(zip(a, b))]
    ma, mb = _mesh_arrays(ref.mesh), _mesh_arrays(got.mesh)
    if [n for n, _ in ma] != [n for n, _ in mb]:
        diffs.append(f"mesh layout {[n for n, _ in ma]} != {[n for n, _ in mb]}")
    pairs += [(f"mesh.{n}", x, y) for (n, x), (_, y) in zip(ma, mb)]
    if ref.mesh.zones != got.mesh.zones:
        diffs.append("mesh.zones differ")
    for name, x, y in pairs:
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(x, y):
            diffs.append(f"{name}: {x.dtype}{x.shape} != {y.dtype}{y.shape}")
    return diffs


def replay(dirname, repeat=1) -> int:
    """Run the recorded collapse() calls again; compare and time them (best of ``repeat``)."""
    files = sorted(glob.glob(os.path.join(dirname, "*.pkl")))
    if not files:
        print(f"no recorded calls in {dirname}")
        return 1
    bad, tot = 0, {}
    for fn in files:
        with open(fn, "rb") as fh:
            blob, ref = pickle.load(fh)
        best, diffs = np.inf, []
        for _ in range(repeat):
            m, remove, keep, kw = pickle.loads(blob)  # fresh mesh and caches every time
            t = time.perf_counter()
            got = collapse(m, remove, keep, **kw)
            best = min(best, time.perf_counter() - t)
            diffs = compare(ref, got)
        tag = os.path.basename(fn)[:-4]
        key = tag.rsplit("_", 1)[0]
        tot[key] = tot.get(key, 0.0) + best
        print(f"{tag}: {len(remove)} candidates, {got.n_accepted} accepted, {best:.3f} s "
              + ("identical" if not diffs else "DIFFERENT: " + "; ".join(diffs[:6])))
        bad += bool(diffs)
    for k, v in tot.items():
        print(f"{k}: collapse {v:.2f} s")
    print("all identical" if not bad else f"{bad} calls differ")
    return int(bad > 0)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--level", action="store_true")
    ap.add_argument("--sizes", default="250000,1000000")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--frac", type=float, default=0.25)
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--record", default=None, help="with --level: pickle every call to this directory")
    ap.add_argument("--replay", default=None, help="run and compare the calls recorded in this directory")
    ap.add_argument("--repeat", type=int, default=1, help="with --replay: best of this many runs per call")
    ap.add_argument("--warm", type=int, default=0, help="with --level: an untimed level on this many cells first")
    a = ap.parse_args(argv)
    if a.replay:
        return replay(a.replay, a.repeat)
    if a.level:
        return level([int(x) for x in a.sizes.split(",")], [int(x) for x in a.dims.split(",")], a.record, a.warm)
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
