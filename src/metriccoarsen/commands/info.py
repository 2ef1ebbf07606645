"""``metriccoarsen info MESH [--json]``: counts, zones and quality of a mesh
(the :func:`metriccoarsen.info` dictionary, as JSON or as text lines)."""

from __future__ import annotations

import json

NAME = "info"
HELP = "counts, zones and quality of a mesh"


def add_arguments(p) -> None:
    p.add_argument("mesh")
    p.add_argument("--json", action="store_true", help="print JSON")


def format_info(d: dict, name: str) -> list[str]:
    """The text lines of ``info`` for an info dict ``d`` of the mesh file ``name``."""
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
    from .. import io
    from ..volume.report import mesh_info

    mesh = io.read(args.mesh)
    d = mesh_info(mesh, format=io.format_of(args.mesh))
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print("\n".join(format_info(d, args.mesh)))
    return 0
