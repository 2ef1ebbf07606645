"""Multigrid benchmark (issue 8): V-cycle convergence with our coarse
hierarchy, the isotropic-only hierarchy and PyAMG (SA, RS), on the default
airfoil mesh, RAE2822, the NACA0012 C-grid (aspect ratios up to 2e7), a 3D
hex/wedge mesh, and structured stretched grids (semi- vs full coarsening).

Writes the section ``## multigrid`` of benchmarks/README.md (other sections kept).
Run: ``.venv/bin/python benchmarks/multigrid.py [--levels 4]``.
"""

from __future__ import annotations

import argparse
import platform
import re
import time
import traceback
from pathlib import Path

import numpy as np
import pyamg
import scipy

import metriccoarsen as mc
from metriccoarsen.multigrid import cycle as Cy
from metriccoarsen.multigrid import grids as G
from metriccoarsen.multigrid.bench import METHODS, geometric_entry, solve_bench
from metriccoarsen.multigrid.operators import diffusion_problem

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "meshes" / "su2_testcases"


def meshes():
    from metriccoarsen.volume.default_mesh import naca0012, naca0012_3d

    yield "default airfoil naca0012() (2D, tri+quad)", naca0012
    yield "RAE2822 (SU2, tri+quad)", lambda: mc.read(SHARED / "rae2822__mesh_RAE2822_turb.su2")
    yield "NACA0012 C-grid 113-33 (quads, AR 2e7)", lambda: mc.read(SHARED / "naca0012__n0012_113-33.su2")
    yield "naca0012_3d(n_cells=4000, nz=8) (hex+wedge)", lambda: naca0012_3d(n_cells=4000, nz=8)


def structured_rows():
    """Stretched quad grid 128 x 64 on [0,1] x [0,0.01]: full vs semi-coarsening."""
    L = (1.0, 0.01)
    out = {}
    for kind in ("full", "semi"):
        ms = ([G.quad_grid(128 // 2**k, 64 // 2**k, lengths=L) for k in range(5)] if kind == "full"
              else [G.quad_grid(128, 64 // 2**k, lengths=L) for k in range(5)])
        prob = diffusion_problem(ms[0])
        out[kind] = geometric_entry(prob, ms)
    return out


def fmt(e):
    if "error" in e:
        return f"| {e['method']} | failed: {e['error']} | | | | | |"
    return (f"| {e['method']} | {e['iterations']}{'' if e['converged'] else ' (no conv.)'} | {e['factor']:.3f} | "
            f"{e['pcg_iterations']} | {e['setup_s']:.2f} | {e['solve_s']:.2f} | {e['levels']} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", type=int, default=4)
    args = ap.parse_args()
    lines = ["## multigrid", "",
             f"`benchmarks/multigrid.py --levels {args.levels}` ({time.strftime('%Y-%m-%d')}, Python {platform.python_version()}, "
             f"numpy {np.__version__}, scipy {scipy.__version__}, pyamg {pyamg.__version__}, 2 shared cores; one run each).",
             "Poisson -lap u = 1, u = 0 on all boundary points, P1/Q1 elements; stand-alone V-cycles to a residual",
             "reduction of 1e-8 (max 200). Same smoother for all methods (1 forward Gauss-Seidel sweep before, 1 backward",
             "after), direct coarsest solve. `factor` = geometric mean residual reduction per cycle; `pcg` = CG iterations",
             "with one V-cycle as preconditioner; setup for ours = analysis + coarsening + prolongation + Galerkin + LU.",
             "Rows `+ line GS`: the same hierarchies with block Gauss-Seidel on the strong lines (-a_ij >= 0.3 a_ii)",
             "that hold two neighbouring F unknowns of the level's coarsening (multigrid/cycle.py): the couplings the",
             "coarsening did not remove (trailing-edge fan, wake root); setup includes finding and factorising the lines.",
             ""]
    for title, build in meshes():
        lines += [f"### {title}", "", "| method | iterations | factor | pcg | setup_s | solve_s | unknowns per level |",
                  "|---|---|---|---|---|---|---|"]
        try:
            mesh = build()
            lines[-4] = f"### {title}: {mesh.n_points} points, {mesh.cell_counts()}"
            res = solve_bench(mesh, levels=args.levels)
            for m in METHODS:
                lines.append(fmt(dict(res[m], method=m)))
            res = solve_bench(mesh, levels=args.levels, methods=("metriccoarsen", "isotropic"),
                              smoother="line_gauss_seidel")
            for m in ("metriccoarsen", "isotropic"):
                lines.append(fmt(dict(res[m], method=f"{m} + line GS (lines on {res[m]['line_points'][0]} fine unknowns)")))
        except Exception as e:  # record and go on: a benchmark table, not a test
            traceback.print_exc()
            lines.append(fmt({"method": "all", "error": f"{type(e).__name__}: {str(e)[:200]}"}))
        lines.append("")
        print("\n".join(lines[-10:]), flush=True)
    s = structured_rows()
    lines += ["### stretched quad grid 128 x 64, aspect ratio 156 (what semi-coarsening delivers)", "",
              "| hierarchy | iterations | factor | pcg | setup_s | solve_s | unknowns per level |", "|---|---|---|---|---|---|---|",
              fmt(dict(s["full"], method="full coarsening (2x in x and y)")),
              fmt(dict(s["semi"], method="semi-coarsening (2x across the thin direction only)")), ""]
    section = "\n".join(lines) + "\n"
    readme = HERE / "README.md"
    text = readme.read_text() if readme.exists() else "# Benchmarks\n\n"
    pat = re.compile(r"^## multigrid\n.*?(?=^## |\Z)", re.S | re.M)
    text = pat.sub(lambda _: section, text) if pat.search(text) else text.rstrip("\n") + "\n\n" + section
    readme.write_text(text)
    print(section)


if __name__ == "__main__":
    main()
