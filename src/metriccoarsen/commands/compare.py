"""``metriccoarsen compare MESH [--tools a,b] [--ratios 0.5,0.1] [--out DIR]``:
run metriccoarsen and the installed QEM simplifiers on the same surface at the
same face counts, score them with the same measures, and write
``DIR/compare.md``, ``DIR/compare.json`` and PNG plots
(:func:`metriccoarsen.compare.compare_files`)."""

from __future__ import annotations

import sys

NAME = "compare"
HELP = "compare with QEM simplifiers"


def add_arguments(p) -> None:
    p.add_argument("mesh")
    p.add_argument("--tools", default=None)
    p.add_argument("--ratios", default="0.5,0.1")
    p.add_argument("--out", default="compare_out")


def run(args) -> int:
    from ..compare import compare_files

    res = compare_files(args.mesh, args.out, tools=args.tools, ratios=args.ratios)
    for r in res["rows"]:
        print(f"{r['tool']:>20s}  ratio {r['ratio']:<5g} faces {r['faces']:>8d}  time {r['time_s']:8.3f} s  "
              f"H max {r['hausdorff_max']:.3e}  H mean {r['hausdorff_mean']:.3e}  min angle {r['min_angle_deg']:5.1f}")
    for n in res["notes"]:
        print(f"note: {n}", file=sys.stderr)
    print(f"wrote {', '.join(res['files'])}")
    return 0
