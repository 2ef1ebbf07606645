"""``metriccoarsen coarsen INPUT OUTPUT [--levels N] [--report R] [--plot P] ...``:
coarsen a mesh (:func:`metriccoarsen.coarsen`) into OUTPUT, or for several
levels into ``STEM_L1.EXT`` ... ``STEM_LN.EXT`` beside it."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

NAME = "coarsen"
HELP = "coarsen a mesh"


def add_arguments(p) -> None:
    p.add_argument("input")
    p.add_argument("output")
    p.add_argument("--report", default=None, help="write the report JSON here")
    p.add_argument("--plot", default=None, help="write a PNG of fine (red) over coarse (green)")
    p.add_argument("--levels", type=int, default=1, help="number of successively coarser meshes")
    p.add_argument("--cf", type=float, default=2.0, help="metric coarsening factor C_cf (default 2)")
    p.add_argument("--beta", type=float, default=None, help="spacing factor beta (default sqrt(2) in 2D, sqrt(3) in 3D)")
    p.add_argument("--aniso-threshold", type=float, default=None, help="h_max/h_min above which a point is anisotropic")
    p.add_argument("--smooth", type=int, default=1, help="smoothing passes (default 1)")
    p.add_argument("--hshock", type=float, default=None, help="H-shock gradation bound beta_shock")
    p.add_argument("--target-ratio", type=float, default=None, help="surfaces: fraction of faces kept; volumes: cap per level")
    p.add_argument("--max-lost-volume", type=float, default=0.005,
                   help="volumes: most of the domain's area/volume one level may lose at the boundary (default 0.005)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def level_paths(output: str, levels: int) -> list[str]:
    """OUTPUT for one level; STEM_L1.EXT ... STEM_LN.EXT beside OUTPUT for more."""
    if levels == 1:
        return [output]
    p = Path(output)
    return [str(p.with_name(f"{p.stem}_L{i}{p.suffix}")) for i in range(1, levels + 1)]


def write_json_atomic(obj, path):
    from metriccoarsen.model.atomic import write_text

    write_text(path, json.dumps(obj, indent=2))


def progress_bar(total_levels: int, quiet: bool):
    """A tqdm bar on an interactive stderr, else None."""
    if quiet or not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total_levels, desc="coarsening", unit="level", file=sys.stderr)


def progress_callback(bar, total_levels: int):
    """The ``progress`` callable of :func:`metriccoarsen.coarsen` that moves
    ``bar`` to the levels done, or None without a bar."""
    if bar is None:
        return None
    return lambda frac: bar.update(round(frac * total_levels) - bar.n)


def run(args) -> int:
    import metriccoarsen as mc
    from metriccoarsen import io
    from metriccoarsen.model.errors import ParameterError, UnsupportedFormatError

    io.format_of(args.output, for_writing=True)  # unknown output format: fail before any work
    for name in ("report", "plot"):
        v = getattr(args, name)
        if v is not None and not os.path.isdir(os.path.dirname(os.path.abspath(v))):
            raise ParameterError(f"--{name} {v}: folder does not exist")
    if args.plot is not None and not args.plot.lower().endswith(".png"):
        raise UnsupportedFormatError(f"--plot {args.plot}: must be a .png file")
    if not os.path.isdir(os.path.dirname(os.path.abspath(args.output))):
        raise ParameterError(f"output {args.output}: folder does not exist")
    if os.path.abspath(args.output) == os.path.abspath(args.input):
        raise ParameterError(f"output {args.output} is the input file: the input is never overwritten")
    mesh = mc.read(args.input)
    bar = progress_bar(args.levels, args.quiet)
    try:
        result = mc.coarsen(mesh, levels=args.levels, cf=args.cf, beta=args.beta,
                            aniso_threshold=args.aniso_threshold, smooth=args.smooth,
                            hshock=args.hshock, target_ratio=args.target_ratio,
                            max_lost_volume=args.max_lost_volume, progress=progress_callback(bar, args.levels))
    finally:
        if bar is not None:
            bar.close()
    paths = level_paths(args.output, args.levels)
    for m, p in zip(result.meshes, paths):
        io.write(m, p)
    rep = result.report()
    rep["input"]["format"] = io.format_of(args.input)
    for lv, p in zip(rep["levels"], paths):
        lv["format"] = io.format_of(p, for_writing=True)
        lv["file"] = p
    if args.report:
        write_json_atomic(rep, args.report)
    if args.plot:
        from metriccoarsen.volume.plotting import plot_overlay

        plot_overlay(mesh, result.meshes[-1], args.plot)
    if not args.quiet:
        for i, (lv, p) in enumerate(zip(rep["levels"], paths), 1):
            print(f"level {i}: {sum(lv['cells'].values())} cells, {lv['points']} points, "
                  f"{lv['inverted_cells']} inverted -> {p}")
    return 0
