"""Command line: ``metriccoarsen info|coarsen|metric|demo|compare|solve-bench``.

This is the only module that turns exceptions into exit codes: 0 success,
2 bad input or usage (one ``metriccoarsen: error:`` line on stderr, no
traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings

PROG = "metriccoarsen"


class UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise UsageError(message)


def _add_coarsen_options(p):
    p.add_argument("--levels", type=int, default=1, help="number of successively coarser meshes")
    p.add_argument("--cf", type=float, default=2.0, help="metric coarsening factor C_cf (default 2)")
    p.add_argument("--beta", type=float, default=None, help="spacing factor beta (default sqrt(2) in 2D, sqrt(3) in 3D)")
    p.add_argument("--aniso-threshold", type=float, default=None, help="h_max/h_min above which a point is anisotropic")
    p.add_argument("--smooth", type=int, default=1, help="smoothing passes (default 1)")
    p.add_argument("--hshock", type=float, default=None, help="H-shock gradation bound beta_shock")
    p.add_argument("--target-ratio", type=float, default=None, help="surfaces: fraction of faces kept; volumes: cap per level")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog=PROG, description="Metric-based coarsening of 2D/3D hybrid meshes.")
    ap.add_argument("--version", action="version", version=f"{PROG} " + _version())
    sub = ap.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("info", help="counts, zones and quality of a mesh")
    p.add_argument("mesh")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("coarsen", help="coarsen a mesh")
    p.add_argument("input")
    p.add_argument("output")
    p.add_argument("--report", default=None, help="write the report JSON here")
    p.add_argument("--plot", default=None, help="write a PNG of fine (red) over coarse (green)")
    _add_coarsen_options(p)

    p = sub.add_parser("metric", help="write the point metric, sizes, anisotropy and layers as VTU")
    p.add_argument("mesh")
    p.add_argument("output")
    p.add_argument("--plot", default=None)
    p.add_argument("--cf", type=float, default=2.0)
    p.add_argument("--hshock", type=float, default=None)
    p.add_argument("--aniso-threshold", type=float, default=None)

    p = sub.add_parser("demo", help="the main job on the built-in default mesh")
    p.add_argument("outdir", nargs="?", default="demo_out")
    p.add_argument("--quiet", action="store_true")

    p = sub.add_parser("compare", help="compare with QEM simplifiers")
    p.add_argument("mesh")
    p.add_argument("--tools", default=None)
    p.add_argument("--ratios", default="0.5,0.1")
    p.add_argument("--out", default="compare_out")

    p = sub.add_parser("solve-bench", help="multigrid convergence with the hierarchy vs PyAMG")
    p.add_argument("mesh")
    p.add_argument("--levels", type=int, default=4)
    p.add_argument("--json", action="store_true")
    return ap


def _version() -> str:
    from . import __version__

    return __version__


def _die(msg: str, code: int = 2) -> int:
    msg = " ".join(str(msg).split())  # one line
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return code


def cmd_info(args) -> int:
    from . import io
    from .volume.report import mesh_info

    mesh = io.read(args.mesh)
    d = mesh_info(mesh, format=io.format_of(args.mesh))
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print(f"{args.mesh}: {d['format']}, {d['dimension']}D, {d['points']} points")
        print("cells:          " + ", ".join(f"{k} {v}" for k, v in d["cells"].items()))
        print("boundary faces: " + (", ".join(f"{k} {v}" for k, v in d["boundary_faces"].items()) or "none"))
        for name, z in d["zones"].items():
            n = z.get("cells", z.get("faces"))
            print(f"zone {name!r}: {z['kind']}, {n} {'cells' if z['kind'] == 'cell' else 'faces'}")
        print(f"inverted cells: {d['inverted_cells']}, min scaled Jacobian {d['min_scaled_jacobian']:.4g}, "
              f"max aspect ratio {d['max_aspect_ratio']:.4g}")
    return 0


def _dispatch(args) -> int:
    if args.command == "info":
        return cmd_info(args)
    # the other commands live in their own modules (imported lazily)
    from importlib import import_module

    mod = import_module(f".commands.{args.command.replace('-', '_')}", __package__)
    return mod.run(args)


def main(argv=None) -> int:
    from .model.errors import InputError, MetricCoarsenError

    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except UsageError as e:
        return _die(e)
    if not args.command:
        return _die("missing command (info, coarsen, metric, demo, compare, solve-bench); see --help")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            return _dispatch(args)
    except UsageError as e:
        return _die(e)
    except (InputError, FileNotFoundError, IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        return _die(e)
    except ValueError as e:  # numpy parse errors and the like raised on bad input
        return _die(e)
    except MetricCoarsenError as e:
        return _die(f"internal: {e}", 1)
    except KeyboardInterrupt:
        return _die("interrupted", 130)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"{PROG}: warning: {message}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
