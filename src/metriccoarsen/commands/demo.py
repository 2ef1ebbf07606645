"""``metriccoarsen demo [OUTDIR]``: the main job on the built-in default mesh.

Builds the default 2D NACA0012 hybrid mesh
(:func:`metriccoarsen.volume.default_mesh.naca0012`: a 30-layer quad boundary layer,
a stretched wake, triangles elsewhere), coarsens it in 3 levels and writes
into OUTDIR:

* ``default.su2`` (the fine mesh) and ``default_L1.su2`` ... ``default_L3.su2``;
* ``report.json`` (the ``coarsen --report`` object);
* ``default_L<k>.png``: each level in green over its finer mesh in red, the
  whole domain and a zoom on the airfoil, like the paper's figures.

Unless ``--quiet``, it prints the fine mesh's ``info`` lines, one line per
level and the path of the report.
"""

from __future__ import annotations

import os
import sys

from .info import format_info

NAME = "demo"
HELP = "the main job on the built-in default mesh"

LEVELS = 3


def add_arguments(p) -> None:
    p.add_argument("outdir", nargs="?", default="demo_out")
    p.add_argument("--quiet", action="store_true")


def run(args) -> int:
    import metriccoarsen as mc

    from ..volume.default_mesh import naca0012
    from ..volume.plotting import plot_overlay
    from .coarsen import level_paths, progress_bar, progress_callback, write_json_atomic

    outdir = args.outdir
    os.makedirs(outdir, exist_ok=True)
    mesh = naca0012()
    fine_path = os.path.join(outdir, "default.su2")
    mc.write(mesh, fine_path)
    quiet = getattr(args, "quiet", False)
    if not quiet:
        print("\n".join(format_info(mc.info(mesh, format="su2"), fine_path)))
    bar = progress_bar(LEVELS, quiet)
    result = mc.coarsen(mesh, levels=LEVELS, progress=progress_callback(bar, LEVELS))
    if bar is not None:
        bar.close()
    paths = level_paths(fine_path, LEVELS)
    rep = result.report()
    rep["input"]["format"] = "su2"
    finer = mesh
    for lv, m, p in zip(rep["levels"], result.meshes, paths):
        mc.write(m, p)
        lv["format"] = "su2"
        lv["file"] = p
        png = p[: -len(".su2")] + ".png"
        plot_overlay(finer, m, png, windows=[(-0.6, 1.6, -0.6, 0.6), (0.85, 1.1, -0.06, 0.06)],
                     title=f"level {paths.index(p) + 1}: fine (red) and coarse (green)")
        finer = m
        if not quiet:
            cells = sum(lv["cells"].values())
            print(f"level {paths.index(p) + 1}: {cells} cells ({lv['cells']}), {lv['points']} points, "
                  f"{lv['inverted_cells']} inverted, {lv['layers']} boundary-layer layers on the finer mesh, "
                  f"{lv['time_s']:.2f} s -> {p}")
    write_json_atomic(rep, os.path.join(outdir, "report.json"))
    if not quiet:
        print(f"report: {os.path.join(outdir, 'report.json')}", file=sys.stdout)
    return 0
