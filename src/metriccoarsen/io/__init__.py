"""Readers and writers, one module per format, chosen by extension (and for
``.msh`` by content: a Fluent/ANSYS file starts with ``(``, otherwise Gmsh).

Each format module defines ``read(path) -> HybridMesh`` and
``write(mesh, path)``. :func:`write` writes to a temporary file in the target
folder and renames it, so a failed write leaves no partial output.

Besides meshes, :func:`metriccoarsen.io.medit.read_sol` reads a Medit ``.sol``
solution file (e.g. an MMG metric) into an (N, k) array.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

from ..model.atomic import atomic_path
from ..model.errors import MeshFormatError, UnsupportedFormatError

#: extension -> module name in this package
_EXT = {
    ".su2": "su2",
    ".cas": "fluent",
    ".vtu": "vtk",
    ".vtk": "vtk",
    ".mesh": "medit",
    ".meshb": "medit",
    ".obj": "surface",
    ".ply": "surface",
    ".off": "surface",
    ".stl": "surface",
}

FORMATS = tuple(sorted(set(_EXT) | {".msh"}))


def format_of(path, *, for_writing: bool = False) -> str:
    """Module name of the format of ``path``: 'su2', 'fluent', 'gmsh', 'vtk', 'medit', 'surface'."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".msh":
        if for_writing or not p.exists():
            return "gmsh"
        with open(p, "rb") as f:
            head = f.read(4096).lstrip()
        return "fluent" if head.startswith(b"(") else "gmsh"
    if ext not in _EXT:
        raise UnsupportedFormatError(
            f"{path}: unknown mesh format {ext or '(no extension)'!r}; known: {', '.join(FORMATS)}"
        )
    return _EXT[ext]


def _module(name: str):
    return importlib.import_module(f".{name}", __name__)


def read(path, *, format: str | None = None):
    """Read a mesh file into a :class:`~metriccoarsen.model.mesh.HybridMesh`.

    Raises MeshFormatError (with file and line) for malformed files,
    FileNotFoundError for missing ones, UnsupportedFormatError for unknown
    extensions. The file is never modified.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    if os.path.isdir(path):
        raise MeshFormatError("is a directory, not a mesh file", path=path)
    fmt = format or format_of(path)
    return _module(fmt).read(path)


def write(mesh, path, *, format: str | None = None) -> None:
    """Write ``mesh`` to ``path`` atomically (temporary file + rename)."""
    path = os.fspath(path)
    fmt = format or format_of(path, for_writing=True)
    mod = _module(fmt)
    with atomic_path(path) as tmp:
        mod.write(mesh, tmp)
