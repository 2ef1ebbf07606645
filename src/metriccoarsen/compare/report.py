"""compare.md / compare.json writers."""

from __future__ import annotations

import json
import os
import platform

import numpy as np

from ..model.atomic import write_text as _atomic_write
from .harness import REQUIRED_KEYS

__all__ = ["write_json", "write_markdown"]




def write_json(result: dict, path: str) -> None:
    """compare.json: the list of rows (one per tool and ratio)."""
    def clean(v):
        if isinstance(v, (np.integer,)):
            return int(v)
        if isinstance(v, (np.floating, float)):
            return float(v)
        return v
    rows = [{k: clean(v) for k, v in r.items()} for r in result["rows"]]
    _atomic_write(path, json.dumps(rows, indent=2) + "\n")


def _fmt(v, k):
    if isinstance(v, str):
        return v
    if k in ("faces", "nonmanifold_edges", "flipped_faces", "target_faces", "points"):
        return f"{int(v)}"
    if k.startswith("hausdorff"):
        return f"{v:.3e}"
    if k == "time_s":
        return f"{v:.3f}"
    if k == "ratio":
        return f"{v:g}"
    return f"{v:.3f}" if abs(v) < 1e4 else f"{v:.3g}"


COLUMNS = ("tool", "ratio", "target_faces", "faces", "time_s", "hausdorff_max", "hausdorff_mean", "min_angle_deg",
           "frac_angle_below_10", "quad_fraction", "border_length_ratio", "feature_kept", "flipped_faces",
           "nonmanifold_edges")


def markdown_table(rows, columns=COLUMNS) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[c], c) for c in columns) + " |")
    return "\n".join(lines)


def write_markdown(result: dict, path: str, *, mesh_path: str = "input", plots=()) -> None:
    """compare.md: input, normalisation, table, notes, plots."""
    inp = result["input"]
    from .harness import __doc__ as hdoc

    norm = hdoc.split("Target normalisation (also written into compare.md):", 1)[1].split("Times:", 1)[0]
    L = [f"# Comparison on `{os.path.basename(mesh_path)}`", "",
         f"Input: {inp['points']} points, {inp['triangles']} triangles, {inp['quads']} quads "
         f"({inp['triangulated_faces']} triangles when triangulated); bounding-box diagonal {inp['diagonal']:.4g}.",
         f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}.", "",
         "## Tools", ""]
    for name, (ver, desc) in result["tools"].items():
        L.append(f"- `{name}` {ver}: {desc}")
    L += ["", "## Target normalisation", "", "Target normalisation" + norm.rstrip(), "",
          "Times: median of 3 runs of each tool in the same process (Blender: median of the runs inside its "
          "subprocess, start-up excluded).", "",
          "## Results", "", markdown_table(result["rows"]), "",
          "Measures (one implementation for every tool, `metriccoarsen.compare.measures`):",
          "`hausdorff_max` / `hausdorff_mean`: symmetric, 50k area-weighted samples plus the vertices on each "
          "surface, exact point-triangle distances to the other, relative to the input's bounding-box diagonal "
          "(mean = mean of the two directions). `min_angle_deg`: smallest corner angle (quads: their 4 corners). "
          "`frac_angle_below_10`: fraction of faces whose smallest angle is below 10 deg. `border_length_ratio`: "
          "output/input border length (closed input: 1 + output border length / diagonal). `feature_kept`: "
          "fraction of the input's feature-edge length (dihedral > 60 deg) within 0.5 % of the diagonal of an "
          "output feature edge. `flipped_faces`: output faces whose normal is more than 90 deg from the nearest "
          "input triangle's normal at the centroid and at three points towards the corners. "
          "`nonmanifold_edges`: edges of more than two faces.", ""]
    if result["notes"]:
        L += ["## Notes", ""] + [f"- {n}" for n in result["notes"]] + [""]
    if plots:
        L += ["## Plots", ""] + [f"![{os.path.basename(p)}]({os.path.basename(p)})" for p in plots] + [""]
    _atomic_write(path, "\n".join(L))
