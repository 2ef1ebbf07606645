"""``metriccoarsen solve-bench MESH [--levels N] [--json]``: multigrid
convergence with the coarse hierarchy against PyAMG (see
:mod:`metriccoarsen.multigrid.bench`)."""

from __future__ import annotations

import json

NAME = "solve-bench"
HELP = "multigrid convergence with the hierarchy vs PyAMG"


def add_arguments(p) -> None:
    p.add_argument("mesh")
    p.add_argument("--levels", type=int, default=4)
    p.add_argument("--json", action="store_true")


def run(args) -> int:
    from .. import io
    from ..multigrid.bench import solve_bench

    mesh = io.read(args.mesh)
    out = solve_bench(mesh, levels=args.levels)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.mesh}: Poisson, {mesh.n_points} points, residual reduction 1e-8")
    print(f"{'method':<14} {'iters':>6} {'factor':>7} {'pcg':>5} {'setup_s':>8} {'solve_s':>8}  levels")
    for name, e in out.items():
        print(f"{name:<14} {e['iterations']:>6d} {e['factor']:>7.3f} {e['pcg_iterations']:>5d} "
              f"{e['setup_s']:>8.3f} {e['solve_s']:>8.3f}  {e['levels']}")
    return 0
