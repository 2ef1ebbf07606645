"""OpenFOAM's ``checkMesh`` as the judge of a mesh: the check CFD users trust.

:func:`check_mesh` writes a mesh as Gmsh 2.2, converts it with ``gmshToFoam``
and runs ``checkMesh`` (Debian package ``openfoam``, binaries on the PATH) in a
throw-away case; :func:`parse_check_mesh` reads checkMesh's figures. 2D meshes
are extruded one cell thick first (:func:`extrude_2d`), as OpenFOAM needs.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..model.errors import MetricCoarsenError


class CheckMeshUnavailable(MetricCoarsenError):
    """OpenFOAM's gmshToFoam / checkMesh are not on the PATH."""


def available() -> bool:
    """True when ``gmshToFoam`` and ``checkMesh`` are on the PATH."""
    return shutil.which("checkMesh") is not None and shutil.which("gmshToFoam") is not None


_CONTROL = {
    "controlDict": "application simpleFoam; startFrom startTime; startTime 0; stopAt endTime;"
                   " endTime 1; deltaT 1; writeControl timeStep; writeInterval 1;",
    "fvSchemes": "ddtSchemes { default steadyState; } gradSchemes { default Gauss linear; }"
                 " divSchemes { default none; } laplacianSchemes { default Gauss linear corrected; }"
                 " interpolationSchemes { default linear; } snGradSchemes { default corrected; }",
    "fvSolution": "",
}


def foam_env() -> dict:
    """The environment OpenFOAM's binaries need (Debian's install keeps its etc/ there)."""
    env = dict(os.environ)
    env.setdefault("FOAM_ETC", "/usr/share/openfoam/etc")
    env.setdefault("WM_PROJECT_DIR", "/usr/share/openfoam")
    return env


def extrude_2d(mesh):
    """A planar 2D HybridMesh extruded one cell thick in z.

    Triangles become wedges and quads hexahedra (nodes ``i`` on z = 0 and
    ``i + N`` on z = dz), boundary lines side quads of their zone, and both
    planes one new boundary zone ``frontAndBack``. The thickness dz is 1 % of the
    bounding-box diagonal: checkMesh's non-orthogonality and skewness of the side
    faces do not depend on it (its aspect ratios do).

    Parameters
    ----------
    mesh : HybridMesh, dim 2, points (N, 2) or planar (N, 3)

    Returns
    -------
    HybridMesh
        3D, points (2 N, 3), the same cells in the same order and zones.
    """
    from ..model.geometry import reorient_mirrored
    from ..model.mesh import CellBlock, HybridMesh, Zone

    p = np.asarray(mesh.points, dtype=np.float64)[:, :2]
    n = len(p)
    dz = 0.01 * float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    pts = np.r_[np.c_[p, np.zeros(n)], np.c_[p, np.full(n, dz)]]
    up = {"triangle": "wedge", "quad": "hexahedron"}
    cells, czone, planes = [], [], {}
    for b, z in zip(mesh.cells, mesh.cell_zone):
        cells.append(CellBlock(up[b.type], np.c_[b.data, b.data + n]))
        czone.append(np.asarray(z))
        planes.setdefault(b.type, []).extend([b.data, b.data[:, ::-1] + n])
    facets, fzone = [], []
    for b, z in zip(mesh.facets, mesh.facet_zone):
        a, c = b.data[:, 0], b.data[:, 1]
        facets.append(CellBlock("quad", np.c_[a, c, c + n, a + n]))
        fzone.append(np.asarray(z))
    fb_id = max([zz.id for zz in mesh.zones] + [0]) + 1
    for t, parts in planes.items():
        f = np.concatenate(parts)
        facets.append(CellBlock(t, f))
        fzone.append(np.full(len(f), fb_id, np.int64))
    zones = tuple(mesh.zones) + (Zone("frontAndBack", "boundary", fb_id),)
    out = HybridMesh(points=pts, cells=cells, cell_zone=czone, facets=facets, facet_zone=fzone, zones=zones)
    out, _ = reorient_mirrored(out)  # wedges / hexahedra of clockwise cells come out mirrored
    return out


def check_mesh(mesh, workdir=None) -> dict:
    """checkMesh's figures for ``mesh`` (2D meshes extruded first).

    Parameters
    ----------
    mesh : HybridMesh
        a 2D planar or 3D volume mesh.
    workdir : path, optional
        where the throw-away case folder is made (default: the system's temporary folder).

    Returns
    -------
    dict
        :func:`parse_check_mesh`'s figures, or ``{"error": message}`` when
        gmshToFoam refuses the mesh.
    """
    from .. import io

    if not available():
        raise CheckMeshUnavailable("gmshToFoam / checkMesh not found (Debian: apt-get install -y openfoam)")
    if mesh.dim == 2:
        mesh = extrude_2d(mesh)
    case = Path(tempfile.mkdtemp(dir=workdir, prefix="checkmesh_"))
    (case / "system").mkdir()
    for name, body in _CONTROL.items():
        (case / "system" / name).write_text(
            f"FoamFile {{ version 2.0; format ascii; class dictionary; object {name}; }}\n{body}\n")
    try:
        io.write(mesh, str(case / "mesh.msh"))
        env = foam_env()
        g = subprocess.run(["gmshToFoam", "mesh.msh"], cwd=case, env=env, capture_output=True, text=True)
        if g.returncode != 0:
            return {"error": "gmshToFoam: " + (g.stdout + g.stderr).strip().splitlines()[-1]}
        c = subprocess.run(["checkMesh"], cwd=case, env=env, capture_output=True, text=True)
        return parse_check_mesh(c.stdout)
    finally:
        shutil.rmtree(case, ignore_errors=True)


def parse_check_mesh(text: str) -> dict:
    """The figures of one checkMesh log (OpenFOAM 1912 wording).

    Returns
    -------
    dict
        cells, failed (checks failed; 0 for "Mesh OK", -1 when the log has
        neither), negative (cells of zero or negative volume), wrong_oriented
        (faces in the face-pyramid error), nonortho_max / nonortho_mean (deg),
        severe (faces over 70 deg), skew_max, total_volume, high_aspect (cells
        of aspect ratio over 1000; checkMesh counts them as a failed check).
    """
    F = r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"  # a number, without the sentence's full stop

    def num(pattern, default=0.0):
        m = re.search(pattern, text)
        return float(m.group(1)) if m else default

    failed = re.search(r"Failed (\d+) mesh checks", text)
    return {
        "cells": int(num(r"\n\s+cells:\s+(\d+)")),
        "failed": int(failed.group(1)) if failed else (0 if "Mesh OK" in text else -1),
        "negative": int(num(r"Number of negative volume cells: (\d+)")),
        "wrong_oriented": int(num(r"(\d+) faces are incorrectly oriented")),
        "nonortho_max": num(rf"Mesh non-orthogonality Max: ({F})"),
        "nonortho_mean": num(rf"Mesh non-orthogonality Max: {F} average: ({F})"),
        "severe": int(num(r"severely non-orthogonal \(> 70 degrees\) faces: (\d+)")),
        "skew_max": num(rf"Max skewness = ({F})"),
        "total_volume": num(rf"Total volume = ({F})"),
        "high_aspect": int(num(rf"High aspect ratio cells found, Max aspect ratio: {F}, number of cells (\d+)")),
    }
