"""Speed of ``metriccoarsen info FILE --json`` on ~1M-cell hybrid meshes.

Builds the meshes (2D: the default NACA0012 mesh at 1M cells; 3D: the default
mesh at 1M/nz cells extruded in nz layers, hexahedra + wedges), writes each as
.su2 (falls back to .vtu if the SU2 writer is missing) into a temporary folder,
then runs ``python -m metriccoarsen info FILE --json`` as a subprocess RUNS
times and reports the median wall clock (target: < 10 s).

    python benchmarks/bench_info.py [--cells 1000000] [--dims 2,3] [--runs 3]
                                    [--generator naca|structured] [--readme benchmarks/README.md]

Prints a Markdown table; with ``--readme`` it also replaces the section
"## info on a 1M-cell mesh" of that file (other sections are left alone).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HEADING = "## info on a 1M-cell mesh"
TARGET_S = 10.0


def build(dim: int, cells: int, generator: str, nz: int):
    from metriccoarsen.volume.default_mesh import naca0012, structured_hybrid

    if generator == "structured":
        return structured_hybrid(cells, dim=dim), f"structured_hybrid(dim={dim})"
    if dim == 2:
        return naca0012(n_cells=cells), "naca0012"
    return naca0012(n_cells=cells // nz, extrude=1.0, nz=nz), f"naca0012 extruded, nz={nz}"


def write(mesh, folder: Path, stem: str) -> Path:
    from metriccoarsen import io

    for ext in (".su2", ".vtu"):
        try:
            io._module(io.format_of("x" + ext, for_writing=True))
        except ImportError:
            continue
        path = folder / (stem + ext)
        io.write(mesh, path)
        return path
    raise SystemExit("no SU2 or VTU writer available")


def time_info(path: Path, runs: int):
    times, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "metriccoarsen", "info", str(path), "--json"],
                           capture_output=True, text=True)
        times.append(time.perf_counter() - t)
        if r.returncode != 0:
            raise SystemExit(f"info failed on {path}: {r.stderr.strip()}")
        out = json.loads(r.stdout)
    return times, out


def profile_stages(path: Path) -> dict:
    """In-process split of one ``info`` run: read, then the quality summary
    (inverted cells, scaled Jacobian, aspect ratio), then the rest of mesh_info."""
    from metriccoarsen import io
    from metriccoarsen.model.geometry import quality_summary
    from metriccoarsen.volume.report import mesh_info

    t = time.perf_counter()
    mesh = io.read(path)
    t_read = time.perf_counter() - t
    t = time.perf_counter()
    quality_summary(mesh)
    t_quality = time.perf_counter() - t
    t = time.perf_counter()
    mesh_info(mesh, format=io.format_of(path))
    t_info = time.perf_counter() - t
    return {"read_s": t_read, "quality_s": t_quality, "info_s": t_info}


def machine() -> str:
    import numpy
    import scipy

    return (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {numpy.__version__}, scipy {scipy.__version__}")


def update_readme(readme: Path, section: str) -> None:
    text = readme.read_text() if readme.exists() else "# Benchmarks\n"
    lines = text.splitlines(keepends=True)
    start = next((i for i, ln in enumerate(lines) if ln.strip() == HEADING), None)
    if start is None:
        new = text.rstrip("\n") + "\n\n" + section
    else:
        end = next((j for j in range(start + 1, len(lines)) if lines[j].startswith("## ")), len(lines))
        new = "".join(lines[:start]) + section + ("\n" if end < len(lines) else "") + "".join(lines[end:])
    readme.write_text(new)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=1_000_000)
    ap.add_argument("--dims", default="2,3")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--nz", type=int, default=8, help="z layers of the 3D mesh")
    ap.add_argument("--generator", choices=("naca", "structured"), default="naca")
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)

    rows = []
    with tempfile.TemporaryDirectory(prefix="mc-bench-info-") as tmp:
        for dim in map(int, args.dims.split(",")):
            t = time.perf_counter()
            mesh, what = build(dim, args.cells, args.generator, args.nz)
            t_build = time.perf_counter() - t
            t = time.perf_counter()
            path = write(mesh, Path(tmp), f"bench{dim}d")
            t_write = time.perf_counter() - t
            size_mb = path.stat().st_size / 1e6
            times, info = time_info(path, args.runs)
            stages = profile_stages(path)
            assert info["points"] == mesh.n_points and sum(info["cells"].values()) == mesh.n_cells
            med = statistics.median(times)
            rows.append({
                "mesh": f"{dim}D {what}",
                "cells": ", ".join(f"{k} {v}" for k, v in info["cells"].items()),
                "total": mesh.n_cells, "points": mesh.n_points,
                "file": f"{path.suffix} {size_mb:.0f} MB",
                "build_s": t_build, "write_s": t_write,
                "runs": times, "median_s": med, "ok": med < TARGET_S, **stages,
            })
            print(f"# {dim}D: {mesh.n_cells} cells, build {t_build:.1f} s, write {t_write:.1f} s, "
                  f"info runs {', '.join(f'{x:.2f}' for x in times)} s", file=sys.stderr)

    table = [
        "| mesh | cells | points | file | build (s) | write (s) | `info --json` runs (s) | median (s) | < 10 s "
        "| in-process: read (s) | quality_summary (s) | mesh_info (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        table.append(
            f"| {r['mesh']} | {r['total']:,} ({r['cells']}) | {r['points']:,} | {r['file']} | {r['build_s']:.1f} "
            f"| {r['write_s']:.1f} | {', '.join(f'{x:.2f}' for x in r['runs'])} | **{r['median_s']:.2f}** "
            f"| {'yes' if r['ok'] else 'NO'} | {r['read_s']:.2f} | {r['quality_s']:.2f} | {r['info_s']:.2f} |"
        )
    md = "\n".join(table)
    print(md)
    if args.readme is not None:
        section = (
            f"{HEADING}\n\n"
            f"`python benchmarks/bench_info.py` ({datetime.date.today().isoformat()}; {machine()}; "
            f"shared machine, wall clock of the `metriccoarsen info FILE --json` subprocess including "
            f"Python start-up and imports, median of {args.runs} runs; target < {TARGET_S:.0f} s).\n\n"
            f"{md}\n\n"
            "Build = mesh generation in-process (`naca0012` meshes its triangles with gmsh, single "
            "thread; `--generator structured` uses the numpy-only `structured_hybrid`, ~0.6 s per 1M "
            "cells). The in-process columns split one `info` run (no interpreter start-up): reading the "
            "file, then `geometry.quality_summary`, then the whole `report.mesh_info` (which calls "
            "`quality_summary` again).\n"
        )
        update_readme(args.readme, section)
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
