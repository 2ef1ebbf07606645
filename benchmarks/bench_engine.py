"""One coarsening level (analysis included) on generated hybrid meshes.

    python benchmarks/bench_engine.py [--sizes 250000,1000000] [--dims 2,3] [--repeat 3] [--readme]

Targets (engine issue): one level of a 1M-cell 2D hybrid mesh in <= 3 s and of
a 1M-cell 3D hybrid mesh in <= 10 s on this 2-core machine; 4x the cells costs
at most 5x the time. Meshes: ``default_mesh.structured_hybrid`` (stretched
quads/hexes at a wall under triangles/wedges). Prints a Markdown table; with
--readme replaces the "## engine" section of benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import time
from pathlib import Path

import numpy as np
import scipy

import metriccoarsen as mc
from metriccoarsen.volume.analysis import analyse
from metriccoarsen.volume.default_mesh import structured_hybrid


def run(sizes, dims, repeat=3):
    """Best of ``repeat`` per size (the machine is shared), after one warm-up level on
    a 20k-cell mesh (numba loads or compiles its kernels on the first call)."""
    rows = []
    for dim in dims:
        t0 = time.perf_counter()
        mc.coarsen(structured_hybrid(20_000, dim=dim), levels=1)
        print(f"{dim}D warm-up (kernel cache load / compile): {time.perf_counter() - t0:.1f} s", flush=True)
        for n in sizes:
            mesh = structured_hybrid(n, dim=dim)
            ta, tl, runs = [], [], []
            for _ in range(repeat):
                t0 = time.perf_counter()
                analyse(mesh)
                ta.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                res = mc.coarsen(mesh, levels=1)
                tl.append(time.perf_counter() - t0)
            c = res.meshes[0]
            rows.append(dict(dim=dim, cells=mesh.n_cells, coarse=c.n_cells, analysis_s=min(ta), level_s=min(tl),
                             runs=[round(x, 2) for x in tl], inverted=res.reports[0]["inverted_cells"],
                             stages=res.reports[0]["stages"]))
            print(rows[-1], flush=True)
    return rows


def table(rows):
    out = ["| dim | cells | coarse cells | reduction | analysis (s) | one level incl. analysis (s) | runs (s) | inverted |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['dim']}D | {r['cells']:,} | {r['coarse']:,} | {r['cells'] / r['coarse']:.2f}x | "
                   f"{r['analysis_s']:.2f} | {r['level_s']:.2f} | {', '.join(map(str, r['runs']))} | {r['inverted']} |")
    for dim in sorted({r["dim"] for r in rows}):
        rr = [r for r in rows if r["dim"] == dim]
        if len(rr) >= 2:
            a, b = rr[0], rr[-1]
            k = np.log(b["level_s"] / a["level_s"]) / np.log(b["cells"] / a["cells"])
            out.append(f"\n{dim}D: time exponent {k:.2f} between {a['cells']:,} and {b['cells']:,} cells "
                       f"({b['level_s'] / a['level_s']:.1f}x the time for {b['cells'] / a['cells']:.1f}x the cells).")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="250000,1000000")
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--readme", action="store_true")
    a = ap.parse_args()
    rows = run([int(s) for s in a.sizes.split(",")], [int(d) for d in a.dims.split(",")], a.repeat)
    t = table(rows)
    print(t)
    if a.readme:
        p = Path(__file__).with_name("README.md")
        text = p.read_text() if p.exists() else "# Benchmarks\n"
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        sec = (f"## engine\n\n{datetime.date.today()}, {platform.machine()}, 2 cores, numpy {np.__version__}, "
               f"scipy {scipy.__version__}; `python benchmarks/bench_engine.py --readme` (one level, analysis "
               f"included, best of {a.repeat} runs after a warm-up; load average {load:.1f} at the end).\n\n{t}\n")
        if "## engine" in text:
            text = re.sub(r"## engine\n.*?(?=\n## |\Z)", sec, text, flags=re.S)
        else:
            text = text.rstrip() + "\n\n" + sec
        p.write_text(text)


if __name__ == "__main__":
    main()
