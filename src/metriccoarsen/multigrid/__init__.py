"""Geometric multigrid on the coarse mesh hierarchy.

* :mod:`.shape` reference elements, shape functions, quadrature (all six cell types);
* :mod:`.prolongation` point location and shape-function prolongation;
* :mod:`.operators` P1/Q1 finite-element diffusion operator, Dirichlet elimination;
* :mod:`.cycle` Galerkin V-cycle, as a solver and as a CG preconditioner;
* :mod:`.bench` the ``solve-bench`` comparison with PyAMG;
* :mod:`.grids` structured quad grids for the benchmark (semi- vs full coarsening).
"""

from .cycle import MultigridSolver, SolveResult, convergence_factor, hierarchy_operators, multigrid_solver
from .operators import DiffusionProblem, diffusion_problem, dirichlet_mask, load_vector, stiffness_matrix
from .prolongation import interpolation_matrix, locate

# the function prolongation() lives in the module of the same name (the package
# attribute stays the module): from metriccoarsen.multigrid.prolongation import prolongation

__all__ = [
    "locate",
    "interpolation_matrix",
    "stiffness_matrix",
    "load_vector",
    "dirichlet_mask",
    "diffusion_problem",
    "DiffusionProblem",
    "multigrid_solver",
    "MultigridSolver",
    "SolveResult",
    "convergence_factor",
    "hierarchy_operators",
]
