"""The layout rules of src/ (STYLE.md, "Compiled code" and "Comments and docstrings").

* the package root holds only ``__init__.py``, ``__main__.py``, ``cli.py`` and
  the wings (folders); no module is named like a grab-bag of kernels;
* every compiled module (one that imports numba) is imported by exactly one
  module, beside it in the same folder, except the shared options and helpers
  ``model/_shared_jit.py``;
* no comment or docstring holds a timing, a history figure or a speed ratio
  (the rules of the refactor's comment check: tokenize for comments, ast for
  docstrings);
* a one-letter module alias means one module across the package;
* every module-level function of src/ serves production code (src/, benchmarks/,
  the MeshLab plugin, the Blender add-on), or is public API documented for users
  (the allow-list below, one reason each).

Everything here reads the files (ast, tokenize); nothing is imported.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
PKG = SRC / "metriccoarsen"
PRODUCTION = [SRC, ROOT / "benchmarks", ROOT / "meshlab_plugin", ROOT / "blender_addon"]
SHARED_JIT = "metriccoarsen.model._shared_jit"


def _files(root: Path):
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


MODULES = {_module_name(p): p for p in _files(PKG)}
TREES = {name: ast.parse(p.read_text(), filename=str(p)) for name, p in MODULES.items()}


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """Absolute name of the module an ``ImportFrom`` of ``module`` reads from."""
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if not _is_package(MODULES[module]):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imported_modules(module: str, tree: ast.AST):
    """(imported module name, alias or None) of every import in the file, lazy
    ones included; ``from pkg import name`` counts as importing ``pkg.name``
    when that is a module of the package, else as importing ``pkg``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, a.asname
        elif isinstance(node, ast.ImportFrom):
            src = _resolve(module, node)
            for a in node.names:
                full = f"{src}.{a.name}"
                if full in MODULES:
                    yield full, a.asname
                else:
                    yield src, None


# ----------------------------------------------------------------- a. package root
def test_package_root_holds_only_entry_points_and_wings():
    allowed = {"__init__.py", "__main__.py", "cli.py"}
    stray = sorted(p.name for p in PKG.iterdir()
                   if p.is_file() and p.suffix == ".py" and p.name not in allowed)
    assert not stray, f"modules at the package root (move them into a wing): {stray}"


def test_no_module_named_for_kernels():
    bad = sorted(name for name in MODULES if re.fullmatch(r"_?[a-z]kernels", name.rsplit(".", 1)[-1]))
    assert not bad, f"grab-bag kernel modules (name the compiled file after its one user): {bad}"


# ----------------------------------------------------------------- b. compiled modules
def _compiled_modules():
    out = []
    for name, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "numba" for a in node.names):
                out.append(name)
                break
            if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] == "numba":
                out.append(name)
                break
    return sorted(out)


COMPILED = _compiled_modules()


def test_compiled_modules_found():
    assert SHARED_JIT in COMPILED and len(COMPILED) > 5, COMPILED


def _importers():
    users = defaultdict(set)
    for name, tree in TREES.items():
        for mod, _ in _imported_modules(name, tree):
            if mod != name:
                users[mod].add(name)
    return users


@pytest.mark.parametrize("compiled", [c for c in COMPILED if c != SHARED_JIT])
def test_compiled_module_has_one_user_beside_it(compiled):
    users = sorted(_importers()[compiled])
    folder = compiled.rsplit(".", 1)[0]
    assert len(users) == 1, f"{compiled} is imported by {len(users)} modules: {users}"
    assert users[0].rsplit(".", 1)[0] == folder, f"{compiled} is imported by {users[0]}, not a module of {folder}"


# ----------------------------------------------------------------- c. comments and docstrings
# the regexes of the refactor's comment check (commentcheck.py)
TIMING = re.compile(r"(?<![\w.])\d+(?:\.\d+)?\s?(?:s|ms|us|µs|sec|secs|seconds?|minutes?|min)\b(?![\w(])")
SPEED = re.compile(r"\d(?:\.\d+)?x\s+(?:faster|slower)|\btimes\s+(?:faster|slower)\b")
HISTORY = re.compile(r"\b(?:was|were)\s+~?\d|\bpreviously\b|\bused to be\b|\(was\b|\bformerly\b")


def _texts(path: Path):
    """(line, text) of every comment and docstring line of a file."""
    src = path.read_text()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            yield tok.start[0], tok.string
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                for i, line in enumerate(first.value.value.splitlines()):
                    yield first.lineno + i, line


@pytest.mark.parametrize("path", _files(PKG), ids=lambda p: str(p.relative_to(SRC)))
def test_comments_hold_no_timing_history_or_speed_ratio(path):
    bad = [f"{path.relative_to(ROOT)}:{line}: {text.strip()}" for line, text in _texts(path)
           if TIMING.search(text) or HISTORY.search(text) or SPEED.search(text)]
    assert not bad, "figures belong to benchmarks/README.md or the commit message:\n" + "\n".join(bad)


# ----------------------------------------------------------------- d. one-letter aliases
def test_one_letter_module_alias_means_one_module():
    meaning = defaultdict(set)
    where = defaultdict(list)
    for name, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                pairs = [(a.name, a.asname) for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                src = _resolve(name, node)
                pairs = [(f"{src}.{a.name}", a.asname) for a in node.names if f"{src}.{a.name}" in MODULES]
            else:
                continue
            for mod, alias in pairs:
                if alias and len(alias) == 1:
                    meaning[alias].add(mod)
                    where[alias].append(f"{name}: {mod}")
    clashes = {k: sorted(where[k]) for k, v in meaning.items() if len(v) > 1}
    assert not clashes, f"one letter names several modules: {clashes}"


# ----------------------------------------------------------------- e. no test-only functions
# Public functions documented for users (README, wing docstrings) that production
# code need not call itself: name -> why it stays.
PUBLIC_API = {
    "aspect_ratio": "model.geometry: the per-cell aspect ratio the model wing's docstring offers users",
    "min_angle_deg": "model.geometry: the per-cell smallest corner angle, beside aspect_ratio (model docstring)",
    "nonconforming_faces": "model.topology: the conformity check users run on a mesh (model docstring)",
    "facet_keys": "model.topology: packed keys of facets, to match boundary facets across meshes (model docstring)",
    "read_sol": "io.medit: the reader of Medit .sol metric fields, listed in the io wing's docstring",
    "folded_faces": "surface.folding: faces turned against the input, the measure the quad path reports",
    "flipped_polygons": "surface.quality: flipped faces of polygons (Newell normals), beside flipped_faces",
    "coarsen_metric": "volume.metric: the paper's metric coarsening of a metric field (volume wing, README's table)",
}


def _referenced_names(roots):
    """Every identifier a file of ``roots`` uses (names, attributes, imported
    names, strings of ``__all__``, and a compiled kernel's name handed as the
    first argument of a call, as ``geometry._compiled("block_quality", ...)`` does),
    definitions themselves not counted."""
    names = set()
    for root in roots:
        for p in _files(root) if root.is_dir() else []:
            tree = ast.parse(p.read_text(), filename=str(p))
            for node in ast.walk(tree):
                if isinstance(node, ast.Name):
                    names.add(node.id)
                elif isinstance(node, ast.Attribute):
                    names.add(node.attr)
                elif isinstance(node, ast.ImportFrom):
                    names.update(a.name for a in node.names)
                elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
                      and isinstance(node.args[0].value, str) and node.args[0].value.isidentifier()):
                    names.add(node.args[0].value)
                elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                          for t in node.targets):
                    names.update(c.value for c in ast.walk(node.value)
                                 if isinstance(c, ast.Constant) and isinstance(c.value, str))
    return names


def test_every_function_serves_production_code():
    used = _referenced_names(PRODUCTION)
    unused = []
    for name, tree in TREES.items():
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("__"):
                if node.name not in used and node.name not in PUBLIC_API:
                    unused.append(f"{name}.{node.name}")
    assert not unused, ("functions no production code calls (move a test's reference form to "
                        "tests/reference/, or list documented public API in PUBLIC_API): " + ", ".join(unused))


def test_public_api_allow_list_is_current():
    defined = {node.name for tree in TREES.values() for node in tree.body
               if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))}
    assert set(PUBLIC_API) <= defined, sorted(set(PUBLIC_API) - defined)
