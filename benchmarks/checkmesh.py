"""OpenFOAM's ``checkMesh`` on fine meshes and on their coarse levels
(:mod:`metriccoarsen.compare.checkmesh`).

    python benchmarks/checkmesh.py [--levels 2] [--meshes a.su2,b.msh] [--readme]

For each mesh: read it, re-orient mirrored cells (as SU2 does on loading),
coarsen with the defaults, and hand the fine mesh and every level to
OpenFOAM (Debian package ``openfoam``): written as Gmsh 2.2, converted by
``gmshToFoam``, checked by ``checkMesh``. 2D meshes are extruded one cell
thick first (triangles -> wedges, quads -> hexahedra, boundary lines -> side
quads, and the two planes as a ``frontAndBack`` patch), as OpenFOAM needs.
Columns are checkMesh's own figures: failed checks, negative-volume cells,
incorrectly oriented faces, max / mean non-orthogonality (deg), faces over 70
deg ("severe"), max skewness, cells of aspect ratio over 1000 (checkMesh counts
them as a failed check; boundary layers have them by design). ``--readme`` replaces the ``## checkMesh``
section of benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from metriccoarsen.compare.checkmesh import available, check_mesh

HERE = Path(__file__).resolve().parent
MESHES = Path(os.environ.get("METRICCOARSEN_MESHES", HERE.parent.parent / "shared" / "meshes"))

DEFAULT = [
    "su2_testcases/naca0012__mesh_NACA0012_lam_hybrid_v1.su2",
    "su2_testcases/rae2822__mesh_RAE2822_turb.su2",
    "su2_testcases/naca0012__n0012_113-33.su2",
    "su2_testcases/incomp_rans__mesh_NACA0012_turb_449x129.su2",
    "su2_testcases/cavity__mesh_cavity_stretch.su2",
    "su2_testcases/MixElemsKnowles__mesh.su2",
    "su2_testcases/sphere__slice_2syms.su2",
    "su2_testcases/brick_hex__mesh_brick_hex_ffd.su2",
    "su2_testcases/brick_tets__mesh_brick_tets_ffd.su2",
    "openfoam13/mesh-test-2.4.1-small.msh",
    "foamextend4/rotateSphere.msh",
]

def run(paths, levels: int):
    import warnings

    import metriccoarsen as mc
    from metriccoarsen.model.geometry import reorient_mirrored

    rows = []
    work = Path(tempfile.mkdtemp(prefix="checkmesh_"))
    try:
        for rel in paths:
            path = Path(rel) if Path(rel).exists() else MESHES / rel
            if not path.exists():
                print(f"skipped (absent): {rel}", file=sys.stderr)
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fine, _ = reorient_mirrored(mc.read(str(path)))
                res = mc.coarsen(fine, levels=levels)
            for lv, m in enumerate([fine] + list(res.meshes)):
                r = check_mesh(m, work)
                r.update(mesh=path.name, level=lv, dim=m.dim)
                rows.append(r)
                print(format_row(r), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return rows


HEADER = ("| mesh | level | cells | failed checks | negative volumes | wrongly oriented faces "
          "| non-orth. max (deg) | non-orth. mean | faces > 70 deg | max skewness | cells of aspect ratio > 1000 |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def format_row(r) -> str:
    if "error" in r:
        return f"| {r['mesh']} | {r['level']} | {r['error']} | | | | | | | | |"
    return (f"| {r['mesh']} | {r['level']} | {r['cells']} | {r['failed']} | {r['negative']} | {r['wrong_oriented']} "
            f"| {r['nonortho_max']:.1f} | {r['nonortho_mean']:.1f} | {r['severe']} | {r['skew_max']:.3g} | {r['high_aspect']} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, default=2)
    ap.add_argument("--meshes", default=",".join(DEFAULT))
    ap.add_argument("--readme", action="store_true", help="replace the '## checkMesh' section of benchmarks/README.md")
    a = ap.parse_args(argv)
    if not available():
        sys.exit("checkMesh not found: apt-get install -y openfoam")
    rows = run([m for m in a.meshes.split(",") if m], a.levels)
    table = HEADER + "\n" + "\n".join(format_row(r) for r in rows)
    print(table)
    if a.readme:
        import datetime

        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True,
                                text=True).stdout.strip()
        section = (f"## checkMesh\n\n`python benchmarks/checkmesh.py --levels {a.levels} --readme` "
                   f"({datetime.date.today().isoformat()}, commit {commit}; OpenFOAM 1912 from Debian, "
                   f"defaults of `mc.coarsen`; level 0 = the input, mirrored cells re-oriented; 2D meshes "
                   f"extruded one cell thick).\n\n{table}\n\n")
        readme = HERE / "README.md"
        text = readme.read_text()
        m = re.search(r"^## checkMesh\n.*?(?=^## |\Z)", text, flags=re.S | re.M)
        text = text[:m.start()] + section + text[m.end():] if m else text.rstrip("\n") + "\n\n" + section
        readme.write_text(text)


if __name__ == "__main__":
    main()
