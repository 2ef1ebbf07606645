"""``metriccoarsen demo [OUTDIR]``: the main job on the built-in default mesh.

For now: build the default 2D NACA0012 hybrid mesh
(:func:`metriccoarsen.default_mesh.naca0012`), write it to
``OUTDIR/default.vtu`` and print its ``info`` summary. (The engine team will
make the demo coarsen it.)
"""

from __future__ import annotations

import os


def _write_vtu(mesh, path) -> None:
    """io.write if the VTU writer exists, else meshio directly (atomic rename)."""
    from .. import io

    try:
        io._module("vtk")
    except ImportError:
        import meshio

        tmp = os.path.join(os.path.dirname(path), ".mc-demo-tmp.vtu")
        cells = [(b.type, b.data) for b in mesh.cells]
        meshio.write_points_cells(tmp, mesh.points, cells, binary=True)
        os.replace(tmp, path)
        return
    io.write(mesh, path)


def format_info(d: dict, name: str) -> list[str]:
    """The text lines of ``info`` for an info dict ``d`` (as cli.cmd_info prints)."""
    lines = [
        f"{name}: {d['format']}, {d['dimension']}D, {d['points']} points",
        "cells:          " + ", ".join(f"{k} {v}" for k, v in d["cells"].items()),
        "boundary faces: " + (", ".join(f"{k} {v}" for k, v in d["boundary_faces"].items()) or "none"),
    ]
    for zname, z in d["zones"].items():
        n = z.get("cells", z.get("faces"))
        lines.append(f"zone {zname!r}: {z['kind']}, {n} {'cells' if z['kind'] == 'cell' else 'faces'}")
    lines.append(
        f"inverted cells: {d['inverted_cells']}, min scaled Jacobian {d['min_scaled_jacobian']:.4g}, "
        f"max aspect ratio {d['max_aspect_ratio']:.4g}"
    )
    return lines


def run(args) -> int:
    from ..default_mesh import naca0012
    from ..report import mesh_info

    outdir = args.outdir
    os.makedirs(outdir, exist_ok=True)
    mesh = naca0012()
    path = os.path.join(outdir, "default.vtu")
    _write_vtu(mesh, path)
    print("\n".join(format_info(mesh_info(mesh, format="vtu"), path)))
    return 0
