"""Geometric multigrid V-cycle on a hierarchy of prolongations.

Given the fine operator ``A_0`` and prolongations ``P_l`` (n_l, n_{l+1}), the
coarse operators are Galerkin products ``A_{l+1} = P_l^T A_l P_l``; the coarsest
is factorised once (``scipy.sparse.linalg.splu``). One V-cycle:

    pre-smooth on A_l -> restrict the residual (P^T) -> recurse -> prolong (P)
    and correct -> post-smooth

Smoothers: weighted Jacobi (``omega``), Gauss-Seidel through sparse
triangular solves (forward sweeps before, backward sweeps after, so the cycle
is symmetric and can precondition CG), or line (block) Gauss-Seidel
(``"line_gauss_seidel"``): the same sweeps, but the unknowns of each strong
line are solved together. Lines are found algebraically on every level
(:func:`strong_lines`): each unknown links to its (at most two) strongest
negative couplings ``-a_ij >= theta * a_ii``; connected components are lines.
By default (``lines="unremoved"``) only lines along which the coarsening left
two neighbouring fine-only (F) unknowns are kept: where the hierarchy coarsens
along the strong coupling (C-F-C-F) point smoothing is enough, and the line
solves are spent where the coarse level does not remove the coupling (the
trailing-edge fan and wake root of the airfoil meshes, issue 8).

The convergence factor of a run is the geometric mean of the residual
reduction per cycle, ``(|r_n| / |r_0|)^(1/n)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from scipy.sparse import csgraph

from ..model.errors import ParameterError

SMOOTHERS = ("gauss_seidel", "jacobi", "line_gauss_seidel")


def coarse_mask(P) -> np.ndarray:
    """(n_fine,) bool: the rows of ``P`` that are identity rows (one entry equal
    to 1), i.e. the fine unknowns that survive into the coarse level (C points)."""
    P = sp.csr_matrix(P)
    nnz = np.diff(P.indptr)
    one = nnz == 1
    v = np.zeros(P.shape[0])
    v[one] = P.data[P.indptr[:-1][one]]
    return one & (np.abs(v - 1.0) < 1e-12)


def strong_lines(A, *, theta: float = 0.3, coarse=None) -> np.ndarray:
    """Line labels of the unknowns of ``A`` (n, n): (n,) int64, -1 for unknowns
    on no line (smoothed pointwise), else the id of their line.

    Each unknown i links to its at most two strongest couplings with
    ``-a_ij >= theta * a_ii``; the symmetric link graph's connected components
    of two or more unknowns are the lines. With ``coarse`` ((n,) bool C-point
    mask), only lines holding a link between two F unknowns are kept.
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    C = A.tocoo()
    d = A.diagonal()
    off = (C.row != C.col) & (C.data < 0)
    r, c = C.row[off].astype(np.int64), C.col[off].astype(np.int64)
    s = -C.data[off] / d[r]
    k = s >= theta
    r, c, s = r[k], c[k], s[k]
    o = np.lexsort((-s, r))
    r, c = r[o], c[o]
    rank = np.arange(len(r)) - np.searchsorted(r, r, side="left")
    k = rank < 2
    r, c = r[k], c[k]
    S = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n)).tocsr()
    S = ((S + S.T) > 0).tocsr()
    _, lab = csgraph.connected_components(S, directed=False)
    lab = lab.astype(np.int64)
    size = np.bincount(lab)
    keep = size[lab] > 1
    if coarse is not None:
        F = ~np.asarray(coarse, dtype=bool)
        Sc = S.tocoo()
        ff = F[Sc.row] & F[Sc.col]
        hit = np.zeros(len(size), bool)
        hit[lab[Sc.row[ff]]] = True
        keep &= hit[lab]
    out = np.full(n, -1, np.int64)
    _, out[keep] = np.unique(lab[keep], return_inverse=True)
    return out


class LineSmoother:
    """Forward / backward block Gauss-Seidel with the lines of ``labels``
    ((n,) int64, -1 = pointwise) as blocks.

    The unknowns are permuted so that each line is contiguous (in reverse
    Cuthill-McKee order along the line); the forward sweep matrix is then the
    block lower triangle of ``A`` (the lower triangle plus the full line
    blocks), factorised once by ``splu`` without reordering or pivoting, which
    keeps the fill inside the lines. The backward sweep uses the block upper
    triangle, so a forward pre- and backward post-sweep make a symmetric cycle.
    """

    def __init__(self, A, labels):
        A = sp.csr_matrix(A)
        n = A.shape[0]
        lab = np.asarray(labels, dtype=np.int64)
        self.n_line_points = int((lab >= 0).sum())
        self.n_lines = int(lab.max() + 1) if n and lab.max() >= 0 else 0
        key = np.where(lab >= 0, lab, self.n_lines + np.arange(n))
        Ac = A.tocoo()
        same = (key[Ac.row] == key[Ac.col]) & (lab[Ac.row] >= 0)
        L = sp.csr_matrix((np.ones(int(same.sum())), (Ac.row[same], Ac.col[same])), shape=(n, n))
        rcm = np.asarray(csgraph.reverse_cuthill_mckee(L, symmetric_mode=True), dtype=np.int64)
        pos = np.empty(n, np.int64)
        pos[rcm] = np.arange(n)
        perm = np.lexsort((pos, key))
        self.perm = perm
        ip = np.empty(n, np.int64)
        ip[perm] = np.arange(n)
        ri, ci = ip[Ac.row], ip[Ac.col]
        lo = (ri >= ci) | same
        up = (ri <= ci) | same
        opts = dict(permc_spec="NATURAL", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        self._fwd = spla.splu(sp.csc_matrix((Ac.data[lo], (ri[lo], ci[lo])), shape=(n, n)), **opts)
        self._bwd = spla.splu(sp.csc_matrix((Ac.data[up], (ri[up], ci[up])), shape=(n, n)), **opts)

    def apply(self, r, forward: bool) -> np.ndarray:
        """(n,) correction ``M^-1 r`` of one forward (or backward) sweep."""
        y = np.empty_like(r)
        y[self.perm] = (self._fwd if forward else self._bwd).solve(r[self.perm])
        return y


@dataclass
class SolveResult:
    """x : (n,) solution; residuals : list of |b - A x| (index 0 = initial);
    iterations : cycles (or CG iterations) run; factor : mean reduction per
    iteration; converged : reached the tolerance."""

    x: np.ndarray
    residuals: list
    iterations: int
    factor: float
    converged: bool


def convergence_factor(residuals) -> float:
    """Geometric mean of the residual reduction per iteration."""
    r = np.asarray(residuals, dtype=np.float64)
    if len(r) < 2 or r[0] == 0:
        return 0.0
    last = max(r[-1], 1e-300)
    return float((last / r[0]) ** (1.0 / (len(r) - 1)))


@dataclass
class _Level:
    A: sp.csr_matrix
    P: sp.csr_matrix | None = None  # to this level from the next coarser
    R: sp.csr_matrix | None = None
    dinv: np.ndarray | None = None
    lower: sp.csr_matrix | None = None
    upper: sp.csr_matrix | None = None
    lines: LineSmoother | None = None


@dataclass
class MultigridSolver:
    """A V-cycle solver; build with :func:`multigrid_solver`.

    levels : finest first; ``levels[l].P`` prolongs from level l+1 to l.
    """

    levels: list
    smoother: str = "gauss_seidel"
    omega: float = 2.0 / 3.0
    presmooth: int = 1
    postsmooth: int = 1
    coarse: object = field(default=None, repr=False)

    # --------------------------------------------------------------- smoothing
    def _smooth(self, lvl: _Level, x, b, sweeps, forward: bool):
        for _ in range(sweeps):
            r = b - lvl.A @ x
            if self.smoother == "jacobi":
                x = x + self.omega * lvl.dinv * r
            elif lvl.lines is not None:
                x = x + lvl.lines.apply(r, forward)
            else:
                T = lvl.lower if forward else lvl.upper
                x = x + spla.spsolve_triangular(T, r, lower=forward)
        return x

    def _cycle(self, l: int, b, x):
        lvl = self.levels[l]
        if l == len(self.levels) - 1:
            return self.coarse.solve(b)
        x = self._smooth(lvl, x, b, self.presmooth, True)
        r = b - lvl.A @ x
        e = self._cycle(l + 1, lvl.R @ r, np.zeros(lvl.P.shape[1]))
        x = x + lvl.P @ e
        return self._smooth(lvl, x, b, self.postsmooth, False)

    def vcycle(self, b, x=None) -> np.ndarray:
        """One V-cycle from ``x`` (zeros if None) for ``A_0 x = b``."""
        b = np.asarray(b, dtype=np.float64)
        x = np.zeros_like(b) if x is None else np.asarray(x, dtype=np.float64).copy()
        return self._cycle(0, b, x)

    # ------------------------------------------------------------------ solves
    def solve(self, b, *, x0=None, tol: float = 1e-8, maxiter: int = 200) -> SolveResult:
        """Stand-alone V-cycles until ``|r| <= tol * |r_0|``."""
        A = self.levels[0].A
        b = np.asarray(b, dtype=np.float64)
        x = np.zeros_like(b) if x0 is None else np.asarray(x0, dtype=np.float64).copy()
        res = [float(np.linalg.norm(b - A @ x))]
        it = 0
        while res[-1] > tol * res[0] and it < maxiter:
            x = self._cycle(0, b, x)
            it += 1
            res.append(float(np.linalg.norm(b - A @ x)))
            if not np.isfinite(res[-1]) or res[-1] > 1e6 * res[0]:
                break
        return SolveResult(x, res, it, convergence_factor(res), bool(res[-1] <= tol * res[0]))

    def aspreconditioner(self) -> spla.LinearOperator:
        """One V-cycle from zero as a LinearOperator (symmetric for CG)."""
        n = self.levels[0].A.shape[0]
        return spla.LinearOperator((n, n), matvec=lambda r: self.vcycle(np.ravel(r)), dtype=np.float64)

    def cg(self, b, *, tol: float = 1e-8, maxiter: int = 200) -> SolveResult:
        """scipy CG preconditioned by one V-cycle, to ``|r| <= tol * |b|``."""
        A = self.levels[0].A
        b = np.asarray(b, dtype=np.float64)
        res = [float(np.linalg.norm(b))]

        def cb(xk):
            res.append(float(np.linalg.norm(b - A @ xk)))

        x, info = spla.cg(A, b, rtol=tol, atol=0.0, maxiter=maxiter, M=self.aspreconditioner(), callback=cb)
        return SolveResult(x, res, len(res) - 1, convergence_factor(res), info == 0)

    @property
    def operator_complexity(self) -> float:
        """sum of nnz over levels / nnz of the finest."""
        return float(sum(l.A.nnz for l in self.levels) / self.levels[0].A.nnz)

    @property
    def line_points(self) -> list:
        """Unknowns smoothed by line solves, per level (0 for point smoothing)."""
        return [0 if l.lines is None else l.lines.n_line_points for l in self.levels[:-1]]

    @property
    def sizes(self) -> list:
        return [l.A.shape[0] for l in self.levels]


def multigrid_solver(A, prolongations, *, smoother: str = "gauss_seidel", omega: float | None = None,
                     presmooth: int = 1, postsmooth: int = 1, theta: float = 0.3,
                     lines: str = "unremoved") -> MultigridSolver:
    """Build the Galerkin hierarchy.

    Parameters
    ----------
    A : (n_0, n_0) sparse symmetric positive definite matrix.
    prolongations : list of sparse (n_l, n_{l+1}) matrices, finest first.
    smoother : ``"gauss_seidel"`` (forward before, backward after), ``"jacobi"``
        or ``"line_gauss_seidel"`` (block Gauss-Seidel on strong lines, see the module doc).
    omega : Jacobi weight (default 2/3).
    theta : strength threshold of the line smoother's couplings.
    lines : ``"unremoved"`` (lines holding two neighbouring F unknowns of the
        level's coarsening) or ``"all"`` (every strong line).
    """
    if smoother not in SMOOTHERS:
        raise ParameterError(f"smoother must be one of {list(SMOOTHERS)}, got {smoother!r}")
    if lines not in ("unremoved", "all"):
        raise ParameterError(f"lines must be 'unremoved' or 'all', got {lines!r}")
    if presmooth < 0 or postsmooth < 0:
        raise ParameterError(f"presmooth/postsmooth must be >= 0, got {presmooth}, {postsmooth}")
    A = sp.csr_matrix(A, dtype=np.float64)
    levels = []
    for l, P in enumerate(list(prolongations)):
        P = sp.csr_matrix(P, dtype=np.float64)
        if P.shape[0] != A.shape[0]:
            raise ParameterError(f"prolongation {l} has {P.shape[0]} rows for a level of {A.shape[0]} unknowns")
        # coarse unknowns that no fine unknown sees (empty column) would give a
        # singular coarse operator: drop them
        seen = np.asarray(abs(P).sum(axis=0)).ravel() > 0
        if not seen.all():
            P = P[:, np.flatnonzero(seen)].tocsr()
        lvl = _Level(A=A, P=P, R=P.T.tocsr())
        levels.append(lvl)
        Ac = (lvl.R @ A @ P).tocsr()
        Ac = ((Ac + Ac.T) * 0.5).tocsr()
        Ac.eliminate_zeros()
        A = Ac
    levels.append(_Level(A=A))
    for lvl in levels[:-1]:
        d = lvl.A.diagonal()
        if (d <= 0).any():
            raise ParameterError(f"operator has {int((d <= 0).sum())} non-positive diagonal entries")
        lvl.dinv = 1.0 / d
        lvl.lower = sp.tril(lvl.A, format="csr")
        lvl.upper = sp.triu(lvl.A, format="csr")
        if smoother == "line_gauss_seidel":
            lab = strong_lines(lvl.A, theta=theta, coarse=coarse_mask(lvl.P) if lines == "unremoved" else None)
            if (lab >= 0).any():
                lvl.lines = LineSmoother(lvl.A, lab)
    coarse = spla.splu(levels[-1].A.tocsc())
    return MultigridSolver(levels, smoother, 2.0 / 3.0 if omega is None else float(omega), presmooth, postsmooth, coarse)


def hierarchy_prolongations(meshes, parents=None, *, hints=None, walls="all") -> list:
    """Free-point prolongations of a mesh hierarchy.

    Parameters
    ----------
    meshes : list of HybridMesh, finest first (the fine mesh, then each coarser level).
    parents : optional list (len(meshes) - 1) of (n_{l+1},) point_parent arrays
        (coarse point -> index in the finer mesh), or None entries.
    hints : optional list of (n_l,) fine_to_coarse arrays (location hints), or None entries.
    walls : Dirichlet rule, see :func:`.operators.dirichlet_mask`.

    Returns the list of (n_free_l, n_free_{l+1}) CSR prolongations. Dirichlet
    points of a coarse level: those of its parent points when ``parents`` is
    given, else the ``walls`` rule applied to the coarse mesh (``"all"`` when
    ``walls`` is a mask of the fine mesh).
    """
    from .operators import dirichlet_mask, reduced_prolongation
    from .prolongation import prolongation

    meshes = list(meshes)
    if len(meshes) < 1:
        raise ParameterError("hierarchy: need at least the fine mesh")
    n = len(meshes) - 1
    parents = list(parents) if parents is not None else [None] * n
    hints = list(hints) if hints is not None else [None] * n
    if len(parents) != n or len(hints) != n:
        raise ParameterError(f"hierarchy: {len(meshes)} meshes need {n} parents/hints, got {len(parents)}/{len(hints)}")
    mask = dirichlet_mask(meshes[0], walls=walls)
    coarse_walls = "all" if isinstance(walls, np.ndarray) else walls
    Ps = []
    for l in range(n):
        fine, coarse = meshes[l], meshes[l + 1]
        P = prolongation(fine, coarse, point_parent=parents[l], fine_to_coarse=hints[l])
        if parents[l] is not None:
            cmask = mask[np.asarray(parents[l], dtype=np.int64)]
        else:
            cmask = dirichlet_mask(coarse, walls=coarse_walls)
        Ps.append(reduced_prolongation(P, np.flatnonzero(~mask), np.flatnonzero(~cmask)))
        mask = cmask
    return Ps


def hierarchy_operators(meshes, parents=None, *, hints=None, source=1.0, conductivity=None, walls="all",
                        boundary_value=0.0):
    """Fine problem and free-point prolongations of a mesh hierarchy.

    Returns (problem, prolongations): the fine :class:`~.operators.DiffusionProblem`
    (``source``, ``conductivity``, ``walls``, ``boundary_value``: see
    :func:`.operators.diffusion_problem`) and :func:`hierarchy_prolongations`.
    """
    from .operators import diffusion_problem

    meshes = list(meshes)
    if not meshes:
        raise ParameterError("hierarchy: need at least the fine mesh")
    prob = diffusion_problem(meshes[0], source=source, conductivity=conductivity, walls=walls,
                             boundary_value=boundary_value)
    return prob, hierarchy_prolongations(meshes, parents, hints=hints, walls=walls)
