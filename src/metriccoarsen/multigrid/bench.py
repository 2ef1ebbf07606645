"""``solve-bench``: V-cycle convergence with our hierarchy against PyAMG.

For one mesh, the Poisson problem ``-lap u = 1`` with ``u = 0`` on every
boundary point (P1/Q1 elements, :mod:`.operators`) is solved to a residual
reduction of ``tol`` (1e-8) with stand-alone V-cycles by four methods:

* ``metriccoarsen``: Galerkin V-cycle on ``mc.coarsen(mesh, levels=N)``
  (metric-based, anisotropic semi-coarsening);
* ``isotropic``: the same with ``mc.coarsen(mesh, levels=N, isotropic=True)``;
* ``pyamg_sa`` / ``pyamg_rs``: PyAMG smoothed aggregation / Ruge-Stueben.

All methods use the same smoother (one forward Gauss-Seidel sweep before, one
backward sweep after the coarse correction) and a direct solve on the coarsest
level, so iteration counts compare the coarse spaces. ``setup_s`` for ours
counts analysis + coarsening + prolongations + Galerkin products +
factorisation; the fine-operator assembly is shared and not counted for anyone.
``factor`` is the geometric mean of the residual reduction per cycle. Each
entry also has ``pcg_iterations`` (the cycle as a CG preconditioner),
``levels`` (unknowns per level) and ``operator_complexity``.
"""

from __future__ import annotations

import time

import numpy as np

from ..model.errors import MetricCoarsenError, ParameterError
from .cycle import convergence_factor, hierarchy_prolongations, multigrid_solver
from .operators import diffusion_problem

METHODS = ("metriccoarsen", "isotropic", "pyamg_sa", "pyamg_rs")


class EngineUnavailableError(MetricCoarsenError):
    """The coarsening engine (``metriccoarsen.coarsen``) cannot be imported or run."""


def _coarsen(mesh, levels, **opts):
    try:
        import metriccoarsen as mc

        fn = mc.coarsen
        return fn(mesh, levels=levels, **opts)
    except (ImportError, AttributeError, NotImplementedError) as e:
        raise EngineUnavailableError(
            f"solve-bench needs the coarsening engine metriccoarsen.coarsen, which is not available "
            f"in this build ({type(e).__name__}: {e})"
        ) from e


def geometric_entry(problem, meshes, parents=None, hints=None, *, tol=1e-8, maxiter=200, setup_extra=0.0,
                    walls="all", smoother="gauss_seidel") -> dict:
    """Bench entry of our V-cycle on a given mesh hierarchy (finest first).
    smoother : see :func:`.cycle.multigrid_solver`."""
    t0 = time.perf_counter()
    Ps = hierarchy_prolongations(meshes, parents, hints=hints, walls=walls)
    mg = multigrid_solver(problem.A, Ps, smoother=smoother)
    setup = time.perf_counter() - t0 + setup_extra
    t0 = time.perf_counter()
    r = mg.solve(problem.b, tol=tol, maxiter=maxiter)
    solve = time.perf_counter() - t0
    c = mg.cg(problem.b, tol=tol, maxiter=maxiter)
    return {
        "iterations": int(r.iterations),
        "factor": float(r.factor),
        "setup_s": float(setup),
        "solve_s": float(solve),
        "converged": bool(r.converged),
        "pcg_iterations": int(c.iterations),
        "levels": [int(n) for n in mg.sizes],
        "operator_complexity": float(mg.operator_complexity),
        "smoother": smoother,
        "line_points": [int(n) for n in mg.line_points],
    }


def pyamg_entry(A, b, kind: str, *, tol=1e-8, maxiter=200) -> dict:
    """Bench entry of PyAMG (``kind`` ``'sa'`` or ``'rs'``) with our smoother."""
    try:
        import pyamg
    except ImportError as e:  # pragma: no cover - pyamg is a dev dependency
        raise MetricCoarsenError(f"pyamg is not installed: {e}") from e
    smooth = dict(presmoother=("gauss_seidel", {"sweep": "forward"}),
                  postsmoother=("gauss_seidel", {"sweep": "backward"}), coarse_solver="splu")
    t0 = time.perf_counter()
    build = pyamg.smoothed_aggregation_solver if kind == "sa" else pyamg.ruge_stuben_solver
    ml = build(A.tocsr(), **smooth)
    setup = time.perf_counter() - t0
    res: list = []
    t0 = time.perf_counter()
    ml.solve(b, x0=np.zeros_like(b), tol=tol, maxiter=maxiter, residuals=res, accel=None)
    solve = time.perf_counter() - t0
    resc: list = []
    ml.solve(b, x0=np.zeros_like(b), tol=tol, maxiter=maxiter, residuals=resc, accel="cg")
    return {
        "iterations": len(res) - 1,
        "factor": convergence_factor(res),
        "setup_s": float(setup),
        "solve_s": float(solve),
        "converged": bool(res[-1] <= tol * res[0]),
        "pcg_iterations": len(resc) - 1,
        "levels": [int(lv.A.shape[0]) for lv in ml.levels],
        "operator_complexity": float(ml.operator_complexity()),
    }


#: coarsening options for a multigrid hierarchy (both of our methods): a tighter
#: H-shock gradation (1.5 instead of off) keeps the boundary-layer / far-field and
#: trailing-edge transitions smooth on the coarse levels; measured on the default
#: airfoil with point Gauss-Seidel: V-cycle factor 0.50 -> 0.36 (RAE2822 0.36 -> 0.35)
MULTIGRID_COARSEN_OPTIONS = {"hshock": 1.5}


def solve_bench(mesh, *, levels: int = 4, tol: float = 1e-8, maxiter: int = 200, methods=METHODS,
                walls="all", coarsen_options=None, smoother="gauss_seidel") -> dict:
    """Run the benchmark on one mesh; returns ``{method: entry}`` (see module doc).

    levels : coarsening levels for our hierarchies (mc.coarsen ``levels``).
    coarsen_options : keyword options for ``mc.coarsen`` (default
        :data:`MULTIGRID_COARSEN_OPTIONS`, the same for both of our methods).
    smoother : smoother of our two methods (``"gauss_seidel"``, the one PyAMG
        runs with, or ``"line_gauss_seidel"``, see :mod:`.cycle`).
    Raises :class:`EngineUnavailableError` for our methods when the engine is missing.
    """
    if int(levels) != levels or levels < 1:
        raise ParameterError(f"levels must be an integer >= 1, got {levels!r}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ParameterError(f"unknown solve-bench method(s) {bad}; known: {list(METHODS)}")
    problem = diffusion_problem(mesh, source=1.0, walls=walls)
    if len(problem.fixed) == 0:
        raise ParameterError("solve-bench: the mesh has no boundary point for the Dirichlet condition")
    out = {}
    opts = dict(MULTIGRID_COARSEN_OPTIONS if coarsen_options is None else coarsen_options)
    for m in methods:
        if m in ("metriccoarsen", "isotropic"):
            t0 = time.perf_counter()
            res = _coarsen(mesh, int(levels), **({"isotropic": True} if m == "isotropic" else {}), **opts)
            t_coarsen = time.perf_counter() - t0
            meshes = [mesh, *res.meshes]
            out[m] = geometric_entry(problem, meshes, list(res.point_parent), list(res.fine_to_coarse), tol=tol,
                                     maxiter=maxiter, setup_extra=t_coarsen, walls=walls,
                                     smoother=smoother)
            out[m]["coarsen_s"] = float(t_coarsen)
        else:
            out[m] = pyamg_entry(problem.A, problem.b, "sa" if m == "pyamg_sa" else "rs", tol=tol, maxiter=maxiter)
    return out
