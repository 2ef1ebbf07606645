"""Volume comparison: metriccoarsen vs MMG (mmgpy) with the same coarse metric.

    .venv/bin/python benchmarks/compare_volume.py [--repeats 3] [--json OUT.json]

Meshes: SU2 brick_tets, UGAWG cube-cylinder (from ../shared/meshes, skipped when
absent), and generated hybrids (structured_hybrid 2D tri+quad, 3D hex+wedge) for
what MMG does with non-simplices. Prints a Markdown table (the volume part of
``## comparison`` in benchmarks/README.md).
"""

from __future__ import annotations

import argparse
import json
import os
import warnings
from importlib.metadata import version

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESHES = os.environ.get("METRICCOARSEN_MESHES", os.path.join(os.path.dirname(ROOT), "shared", "meshes"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    import metriccoarsen as mc
    from metriccoarsen.compare.volume import compare_volume
    from metriccoarsen.volume.default_mesh import structured_hybrid

    cases = []
    for rel, name in (("su2_testcases/brick_tets__mesh_brick_tets_ffd.su2", "brick_tets"),
                      ("ugawg/cube-cylinder__cube-cylinder.meshb", "cube-cylinder")):
        p = os.path.join(MESHES, rel)
        if os.path.exists(p):
            cases.append((name, lambda p=p: mc.read(p)))
    cases.append(("structured_hybrid 2D 20k", lambda: structured_hybrid(20000, dim=2)))
    cases.append(("structured_hybrid 3D 20k", lambda: structured_hybrid(20000, dim=3)))
    print(f"mmgpy {version('mmgpy')}, metriccoarsen {mc.__version__}; cf = 2; times = median of {args.repeats}")
    cols = ["mesh", "tool", "cells", "cells by type", "time (s)", "min scaled Jacobian", "inverted",
            "unit edges", "short", "long", "median L"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    out = []
    for name, make in cases:
        res = compare_volume(make(), name=name, repeats=args.repeats)
        out.append(res)
        for r in [res["input"]] + res["rows"]:
            types = ", ".join(f"{k} {v}" for k, v in r["cells_by_type"].items())
            if r.get("dropped"):
                types += " (dropped: " + ", ".join(f"{k} {v}" for k, v in r["dropped"].items()) + ")"
            print(f"| {name} | {r['tool']} | {r['cells']} | {types} | {r['time_s']:.3f} | "
                  f"{r['min_scaled_jacobian']:.3f} | {r['inverted_cells']} | {r['unit_edges']:.3f} | "
                  f"{r['short_edges']:.3f} | {r['long_edges']:.3f} | {r['edge_length_median']:.3f} |")
        for n in res["notes"]:
            print(f"| {name} | mmg | - | {n} | | | | | | | |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
