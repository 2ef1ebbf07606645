"""The comparison harness: metriccoarsen against QEM simplifiers on surfaces
(:mod:`.harness`, :mod:`.tools`, :mod:`.measures`, :mod:`.report`,
:mod:`.plots`) and against MMG on volume meshes (:mod:`.volume`).

>>> from metriccoarsen.compare import run_compare
>>> res = run_compare(points, faces, tools="metriccoarsen,pymeshlab-qem", ratios=[0.5, 0.1])  # doctest: +SKIP
>>> res["rows"][0]["hausdorff_max"]                                                          # doctest: +SKIP
"""

from __future__ import annotations

from .harness import REQUIRED_KEYS, parse_ratios, run_compare, surface_arrays, targets
from .tools import DEFAULT_TOOLS, TOOLS, get_tools

__all__ = ["REQUIRED_KEYS", "parse_ratios", "run_compare", "surface_arrays", "targets", "TOOLS",
           "DEFAULT_TOOLS", "get_tools", "compare_files"]


def compare_files(mesh_path: str, out_dir: str, *, tools=None, ratios="0.5,0.1", repeats: int = 3,
                  n_samples: int = 50_000, plots: bool = True) -> dict:
    """Read ``mesh_path``, run :func:`run_compare`, write ``out_dir/compare.json``,
    ``compare.md`` and the PNGs (``compare_errors.png``, ``compare_render_R.png``).
    Returns the :func:`run_compare` result plus ``files`` (list of paths)."""
    import os

    from .. import io
    from .plots import plot_error_curves, plot_renders
    from .report import write_json, write_markdown

    tl = get_tools(tools)  # validate before reading
    rl = parse_ratios(ratios)
    mesh = io.read(mesh_path)
    P, F = surface_arrays(mesh, mesh_path)
    res = run_compare(P, F, tools=tl, ratios=rl, repeats=repeats, n_samples=n_samples)
    os.makedirs(out_dir, exist_ok=True)
    files = [os.path.join(out_dir, "compare.json")]
    write_json(res, files[0])
    pngs = []
    if plots and res["rows"]:
        pngs.append(plot_error_curves(res["rows"], os.path.join(out_dir, "compare_errors.png")))
        for r in rl:
            pngs.append(plot_renders(P, F, res["outputs"], res["rows"], r,
                                     os.path.join(out_dir, f"compare_render_{r:g}.png")))
    md = os.path.join(out_dir, "compare.md")
    write_markdown(res, md, mesh_path=mesh_path, plots=pngs)
    res["files"] = files + [md] + pngs
    return res
