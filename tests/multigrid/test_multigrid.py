"""Multigrid on the coarse hierarchy (issue 8): prolongation, FE operator, V-cycle.

Coarse/fine pairs are built here: structured quad/hex grids and their 2x
coarser grids, gmsh triangle/tet meshes at two resolutions, and hybrid
(tri+quad, hex+wedge+pyramid+tet) pairs built with numpy.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from metriccoarsen.model import topology
from metriccoarsen.multigrid import cycle as Cy
from metriccoarsen.multigrid import grids as G
from metriccoarsen.multigrid import operators as O
from metriccoarsen.multigrid import shape as S
from metriccoarsen.multigrid.prolongation import mesh_coords, prolongation

import builders
from helpers import assert_cli_error, run_cli
from conftest import shared_mesh


# ----------------------------------------------------------------- helpers
def gmsh_box(h, dim, *, disc=False):
    """Unit square/cube (or unit disc) meshed by gmsh with size h: triangles or tets."""
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("m")
        if disc:
            gmsh.model.occ.addDisk(0, 0, 0, 1, 1)
        elif dim == 2:
            gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        else:
            gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.model.mesh.generate(dim)
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        _, nt = gmsh.model.mesh.getElementsByType(2 if dim == 2 else 4)
    finally:
        gmsh.finalize()
    idx = np.zeros(int(tags.max()) + 1, np.int64)
    idx[tags.astype(np.int64)] = np.arange(len(tags))
    pts = xyz.reshape(-1, 3)[:, :dim]
    conn = idx[nt.astype(np.int64)].reshape(-1, dim + 1)
    used = np.unique(conn)
    ren = np.full(len(pts), -1)
    ren[used] = np.arange(len(used))
    t = "triangle" if dim == 2 else "tetra"
    return G._with_boundary(pts[used], [(t, builders.orient(pts[used], t, ren[conn]))])


def grid_parent(fine_shape, coarse_shape):
    """point_parent of a structured coarse grid inside a fine grid (every other node)."""
    step = [f // c for f, c in zip(fine_shape, coarse_shape)]
    fi = np.arange(int(np.prod([n + 1 for n in fine_shape]))).reshape([n + 1 for n in fine_shape], order="F")
    sl = tuple(slice(None, None, s) for s in step)
    return fi[sl].ravel(order="F")


def _linear(x):
    return 0.3 + x @ (np.array([1.7, -2.2, 0.9])[: x.shape[1]])


PAIRS = {
    "quad": lambda: (G.quad_grid(8, 6, stretch=(1.0, 1.2)), G.quad_grid(4, 3, stretch=(1.0, 1.44))),
    "hexahedron": lambda: (builders.hex_grid(6, 4, 4, stretch=(1.1, 1.0, 1.0)),
                           builders.hex_grid(3, 2, 2, stretch=(1.21, 1.0, 1.0))),
    "triangle": lambda: (gmsh_box(0.06, 2), gmsh_box(0.15, 2)),
    "tetra": lambda: (gmsh_box(0.12, 3), gmsh_box(0.3, 3)),
    "tri+quad": lambda: (builders.tri_quad_grid(12), builders.tri_quad_grid(6)),
    "wedge+hex": lambda: (builders.extruded_hex_wedge(10, 6, stretch=1.3),
                          builders.extruded_hex_wedge(5, 3, stretch=1.69)),
    "hex+wedge+pyramid+tet": lambda: (builders.hybrid_3d(12), builders.hybrid_3d(6)),
}


# ----------------------------------------------------------- shape functions
@pytest.mark.parametrize("t", ["triangle", "quad", "tetra", "pyramid", "wedge", "hexahedron"])
def test_shape_functions_partition_of_unity_and_gradients(t):
    rng = np.random.default_rng(1)
    d = 2 if t in ("triangle", "quad") else 3
    xi = S.clip_reference(t, rng.random((50, d)) * 0.9)
    N, dN = S.shape(t, xi)
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dN.sum(axis=1), 0.0, atol=1e-14)
    eps = 1e-6
    for j in range(d):
        e = np.zeros(d)
        e[j] = eps
        fd = (S.shape(t, xi + e)[0] - S.shape(t, xi - e)[0]) / (2 * eps)
        np.testing.assert_allclose(dN[:, :, j], fd, atol=1e-8)
    # quadrature weights sum to the reference measure
    _, w = S.quadrature(t)
    vol = {"triangle": 0.5, "quad": 1.0, "tetra": 1 / 6, "pyramid": 1.0, "wedge": 0.5, "hexahedron": 1.0}[t]
    assert w.sum() == pytest.approx(vol)


# ---------------------------------------------------------------- prolongation
@pytest.mark.parametrize("kind", list(PAIRS))
def test_prolongation_reproduces_linear_functions(kind):
    fine, coarse = PAIRS[kind]()
    P = prolongation(fine, coarse)
    assert P.shape == (fine.n_points, coarse.n_points)
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-13)
    assert P.data.min() >= -1e-12 and P.data.max() <= 1 + 1e-12
    xf, xc = mesh_coords(fine), mesh_coords(coarse)
    err = np.abs(P @ _linear(xc) - _linear(xf)).max()
    assert err < 1e-10, err
    # every cell type of the pair was used as a host cell
    types = {b.type for b in coarse.cells}
    assert types == {"quad": {"quad"}, "hexahedron": {"hexahedron"}, "triangle": {"triangle"}, "tetra": {"tetra"},
                     "tri+quad": {"triangle", "quad"}, "wedge+hex": {"wedge", "hexahedron"},
                     "hex+wedge+pyramid+tet": {"tetra", "pyramid", "wedge", "hexahedron"}}[kind]


def test_prolongation_hosts_every_cell_type_of_the_hybrid_pair():
    fine, coarse = builders.hybrid_3d(12), builders.hybrid_3d(6)
    from metriccoarsen.multigrid.prolongation import cell_table, locate

    loc = locate(coarse, mesh_coords(fine))
    tab = cell_table(coarse)
    used = {tab.types[i] for i in np.unique(tab.gid_type[loc.cell])}
    assert used == {"tetra", "pyramid", "wedge", "hexahedron"}
    assert loc.outside.max() < 1e-9  # every fine point inside the coarse box


@pytest.mark.parametrize("dim", [2, 3])
def test_prolongation_identity_rows_for_surviving_points(dim):
    if dim == 2:
        fs, cs = (8, 6), (4, 3)
        fine, coarse = G.quad_grid(*fs), G.quad_grid(*cs)
    else:
        fs, cs = (4, 4, 2), (2, 2, 1)
        fine, coarse = builders.hex_grid(*fs), builders.hex_grid(*cs)
    parent = grid_parent(fs, cs)
    np.testing.assert_allclose(fine.points[parent], coarse.points)
    P = prolongation(fine, coarse, point_parent=parent)
    rows = P[parent].toarray()
    np.testing.assert_array_equal(rows, np.eye(coarse.n_points))
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-13)
    # a fine edge midpoint interpolates from exactly its two coarse neighbours
    nnz = np.diff(P.indptr)
    assert set(np.unique(nnz).tolist()) == ({1, 2, 4} if dim == 2 else {1, 2, 4, 8})
    # the same with a location hint (fine_to_coarse: nearest coarse point)
    from scipy.spatial import cKDTree

    f2c = cKDTree(mesh_coords(coarse)).query(mesh_coords(fine))[1]
    P2 = prolongation(fine, coarse, point_parent=parent, fine_to_coarse=f2c)
    assert abs(P2 - P).max() < 1e-14


def test_prolongation_points_outside_curved_coarse_wall():
    fine, coarse = gmsh_box(0.08, 2, disc=True), gmsh_box(0.3, 2, disc=True)
    P = prolongation(fine, coarse)
    np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-13)
    assert P.data.min() >= -1e-12
    xf, xc = mesh_coords(fine), mesh_coords(coarse)
    r = np.linalg.norm(xf, axis=1)
    err = np.abs(P @ _linear(xc) - _linear(xf))
    inner = r < 0.8  # away from the curved wall: exact
    assert err[inner].max() < 1e-10
    # outside the coarse polygon: clipped onto it, so the error is bounded by the wall gap
    gap = 1 - np.cos(np.pi / (2 * np.pi / 0.3))
    assert err.max() < 4 * np.linalg.norm([1.7, -2.2]) * gap


def test_prolongation_rejects_bad_parent():
    fine, coarse = G.quad_grid(4, 4), G.quad_grid(2, 2)
    with pytest.raises(ValueError, match="point_parent"):
        prolongation(fine, coarse, point_parent=np.arange(5))
    with pytest.raises(ValueError, match=r"point_parent\[0\] = -1"):
        prolongation(fine, coarse, point_parent=np.full(9, -1))


# ------------------------------------------------------------------- operator
OP_MESHES = {
    "quad": lambda: G.quad_grid(6, 5, stretch=(1.2, 1.0)),
    "triangle": lambda: gmsh_box(0.2, 2),
    "tri+quad": lambda: builders.tri_quad_grid(6),
    "hexahedron": lambda: builders.hex_grid(3, 4, 3, stretch=(1.3, 1.0, 1.0)),
    "tetra": lambda: gmsh_box(0.4, 3),
    "wedge+hex": lambda: builders.extruded_hex_wedge(4, 3, stretch=1.5),
    "hex+wedge+pyramid+tet": lambda: builders.hybrid_3d(3),
}


@pytest.mark.parametrize("kind", list(OP_MESHES))
def test_fe_operator_symmetric_positive_definite_and_exact_for_linear(kind):
    m = OP_MESHES[kind]()
    A = O.stiffness_matrix(m)
    assert abs(A - A.T).max() == 0.0
    np.testing.assert_allclose(A @ np.ones(m.n_points), 0.0, atol=1e-12)  # constants in the kernel
    p = O.diffusion_problem(m, source=0.0, boundary_value=_linear)
    assert len(p.fixed) == int(topology.boundary_points(m).sum())
    assert abs(p.A - p.A.T).max() == 0.0
    lam_min = np.linalg.eigvalsh(p.A.toarray()).min()
    assert lam_min > 1e-8
    u = p.expand(spla.spsolve(p.A.tocsc(), p.b))
    np.testing.assert_allclose(u, _linear(mesh_coords(m)), atol=1e-11)  # patch test
    # total load = measure of the domain
    assert O.load_vector(m, 1.0).sum() == pytest.approx(1.0)


def _solve_error(m, dim, smooth=False):
    coef = np.arange(1, dim + 1, dtype=float)
    if smooth:  # u = exp(x + y/2 (+ z/3)), -lap u = -(sum 1/k^2) u (not in the Q1 space)

        def exact(x):
            return np.exp(x @ (1 / coef))

        source = lambda x: -(1 / coef**2).sum() * exact(x)  # noqa: E731
    else:  # a quadratic with constant source

        def exact(x):
            return (x**2 * coef).sum(axis=1) + x[:, 0] * x[:, 1]

        source = -2 * coef.sum()
    p = O.diffusion_problem(m, source=source, boundary_value=exact)
    u = p.expand(spla.spsolve(p.A.tocsc(), p.b))
    h = np.linalg.norm(np.diff(m.points[topology.edges(m)], axis=1), axis=-1).mean()
    return np.abs(u - exact(mesh_coords(m))).max(), h


@pytest.mark.parametrize("kind", ["triangle", "tetra", "tri+quad", "hex+wedge+pyramid+tet"])
def test_fe_operator_converges_at_second_order(kind):
    build = {
        "triangle": [lambda: gmsh_box(0.2, 2), lambda: gmsh_box(0.1, 2), lambda: gmsh_box(0.05, 2)],
        "tetra": [lambda: gmsh_box(0.4, 3), lambda: gmsh_box(0.2, 3), lambda: gmsh_box(0.1, 3)],
        "tri+quad": [lambda n=n: builders.tri_quad_grid(n) for n in (6, 12, 24)],
        "hex+wedge+pyramid+tet": [lambda n=n: builders.hybrid_3d(n) for n in (3, 6, 12)],
    }[kind]
    # structured tensor regions are exact for quadratics (nodal superconvergence), so
    # the structured hybrids use a smooth non-polynomial solution
    res = [_solve_error(b(), 2 if kind in ("triangle", "tri+quad") else 3, smooth=kind == "tri+quad") for b in build]
    e = np.array([r[0] for r in res])
    h = np.array([r[1] for r in res])
    rate = np.polyfit(np.log(h), np.log(np.maximum(e, 1e-300)), 1)[0]
    print(kind, "errors", e, "h", h, "rate", rate)
    assert e[-1] < e[0] / 8, e
    assert rate > 1.6, (rate, e)


def test_walls_by_zone_and_errors():
    m = G.quad_grid(4, 4)
    assert O.dirichlet_mask(m, walls=["wall"]).sum() == 16
    assert O.dirichlet_mask(m, walls=None).sum() == 0
    with pytest.raises(ValueError, match="unknown boundary zone"):
        O.dirichlet_mask(m, walls=["farfield"])
    with pytest.raises(ValueError, match="conductivity"):
        O.stiffness_matrix(m, conductivity=np.ones(3))


def test_anisotropic_conductivity_matches_stretched_coordinates():
    # -div(K grad u) with K = diag(1, 1/s^2) on [0,1]^2 equals Poisson on [0,1]x[0,s]
    s = 0.1
    a = O.stiffness_matrix(G.quad_grid(5, 4), conductivity=np.diag([1.0, 1 / s**2]))
    b = O.stiffness_matrix(G.quad_grid(5, 4, lengths=(1.0, s)))
    assert abs(a * s - b).max() < 1e-12


# -------------------------------------------------------------------- V-cycle
def test_vcycle_poisson_quad_hierarchy_factor_below_0_3():
    ms = [G.quad_grid(2**k, 2**k) for k in range(6, 1, -1)]
    prob, Ps = Cy.hierarchy_operators(ms)
    mg = Cy.multigrid_solver(prob.A, Ps)
    r = mg.solve(prob.b, tol=1e-8)
    assert r.converged and r.factor < 0.3, r.factor
    assert r.residuals[-1] <= 1e-8 * r.residuals[0]
    xref = spla.spsolve(prob.A.tocsc(), prob.b)
    assert np.abs(r.x - xref).max() < 1e-6 * np.abs(xref).max()
    # Galerkin coarse operators of bilinear P on Q1 = rediscretisation on the coarse grid
    pc = O.diffusion_problem(ms[1])
    assert abs(mg.levels[1].A - pc.A).max() < 1e-12
    # as a CG preconditioner: few iterations
    c = mg.cg(prob.b, tol=1e-8)
    assert c.converged and c.iterations <= 10
    jac = Cy.multigrid_solver(prob.A, Ps, smoother="jacobi").solve(prob.b)
    assert jac.converged and jac.factor < 0.3


def test_vcycle_poisson_hex_and_hybrid_hierarchy():
    ms = [builders.hex_grid(2**k, 2**k, 2**k) for k in (4, 3, 2)]
    prob, Ps = Cy.hierarchy_operators(ms, parents=[grid_parent((16,) * 3, (8,) * 3), grid_parent((8,) * 3, (4,) * 3)])
    r = Cy.multigrid_solver(prob.A, Ps).solve(prob.b)
    assert r.converged and r.factor < 0.3, r.factor
    # non-nested unstructured hierarchy (hybrid, interpolated between independent meshes)
    hs = [builders.hybrid_3d(n) for n in (12, 6, 3)]
    prob, Ps = Cy.hierarchy_operators(hs)
    r = Cy.multigrid_solver(prob.A, Ps).solve(prob.b)
    assert r.converged and r.factor < 0.5, r.factor  # measured 0.43: the hierarchy is not nested


def _stretched(kind, n=64, levels=5, aspect=100.0):
    L = (1.0, 1.0 / aspect)
    if kind == "full":
        return [G.quad_grid(n // 2**k, n // 2**k, lengths=L) for k in range(levels)]
    return [G.quad_grid(n, n // 2**k, lengths=L) for k in range(levels)]


def test_semicoarsening_beats_full_coarsening_on_stretched_grid():
    factors = {}
    for kind in ("full", "semi"):
        prob, Ps = Cy.hierarchy_operators(_stretched(kind))
        mg = Cy.multigrid_solver(prob.A, Ps)
        factors[kind] = mg.solve(prob.b, maxiter=60).factor
        factors[kind + "_cg"] = mg.cg(prob.b).iterations
    print("stretched 64x64, aspect 100:", factors)
    assert factors["semi"] < 0.35
    assert factors["full"] > 0.8
    assert factors["semi_cg"] < factors["full_cg"] / 4
    # the same in 3D: a thin slab coarsened only across its thickness
    f3 = {}
    for kind, ms in (("full", [builders.hex_grid(16 // 2**k, 16 // 2**k, 16 // 2**k, lengths=(1, 1, 0.01))
                               for k in range(3)]),
                     ("semi", [builders.hex_grid(16, 16, 16 // 2**k, lengths=(1, 1, 0.01)) for k in range(4)])):
        prob, Ps = Cy.hierarchy_operators(ms)
        f3[kind] = Cy.multigrid_solver(prob.A, Ps).solve(prob.b, maxiter=40).factor
    assert f3["semi"] < 0.5 < 0.8 < f3["full"], f3


def test_convergence_factor_is_geometric_mean():
    assert Cy.convergence_factor([1.0, 0.1, 0.01, 0.001]) == pytest.approx(0.1)
    assert Cy.convergence_factor([1.0]) == 0.0


def test_solver_rejects_bad_options():
    A = O.diffusion_problem(G.quad_grid(4, 4)).A
    with pytest.raises(ValueError, match="smoother"):
        Cy.multigrid_solver(A, [], smoother="sor")
    with pytest.raises(ValueError, match="lines"):
        Cy.multigrid_solver(A, [], lines="some")
    with pytest.raises(ValueError, match="rows"):
        Cy.multigrid_solver(A, [np.ones((3, 1))])


# ------------------------------------------------- with the coarsening engine
def _engine():
    import metriccoarsen as mc

    try:
        from metriccoarsen.volume.hierarchy import coarsen  # noqa: F401
        from metriccoarsen.volume import collapse
    except ImportError as e:
        pytest.skip(f"coarsening engine not available: {e}")
    return mc


def _engine_factors(mesh, levels=4, smoother="line_gauss_seidel"):
    from metriccoarsen.multigrid.bench import solve_bench

    out = solve_bench(mesh, levels=levels, methods=("metriccoarsen", "isotropic"), smoother=smoother)
    return out["metriccoarsen"], out["isotropic"]


def _report(name, ours, iso):
    print(f"{name}: V-cycle factor {ours['factor']:.3f} (ours) vs {iso['factor']:.3f} (isotropic only), "
          f"PCG {ours['pcg_iterations']} vs {iso['pcg_iterations']}, operator complexity "
          f"{ours['operator_complexity']:.2f} vs {iso['operator_complexity']:.2f}, line-smoothed unknowns "
          f"{ours['line_points']} vs {iso['line_points']}; levels {ours['levels']} vs {iso['levels']}")


def _assert_isotropic_worse(ours, iso, *, factor_margin=None, line_ratio=None):
    # same smoother for both: the isotropic hierarchy converges slower per cycle, or as
    # fast only with line solves on many more unknowns (its coarsening leaves the
    # boundary-layer couplings in place and the smoother has to remove them)
    if factor_margin is not None:
        assert iso["factor"] > ours["factor"] + factor_margin, (iso["factor"], ours["factor"])
    if line_ratio is not None:
        assert iso["line_points"][0] > line_ratio * ours["line_points"][0], (iso["line_points"], ours["line_points"])
        assert iso["factor"] > ours["factor"] - 0.05


def test_vcycle_default_airfoil_hierarchy_factor_below_0_5():
    mc = _engine()
    from metriccoarsen.volume.default_mesh import naca0012

    mesh = naca0012()
    res = mc.coarsen(mesh, levels=3)
    # the contract's maps line up with the meshes, and the prolongation honours them
    fine = mesh
    for coarse, pp, f2c in zip(res.meshes, res.point_parent, res.fine_to_coarse):
        assert pp.shape == (coarse.n_points,) and f2c.shape == (fine.n_points,)
        P = prolongation(fine, coarse, point_parent=pp, fine_to_coarse=f2c)
        np.testing.assert_allclose(np.asarray(P.sum(axis=1)).ravel(), 1.0, atol=1e-12)
        assert (P[pp] != sp_eye(coarse.n_points)).nnz == 0
        fine = coarse
    # plain point Gauss-Seidel, the same for both hierarchies: what the coarsening itself buys
    ours, iso = _engine_factors(mesh, smoother="gauss_seidel")
    _report("default airfoil (point GS)", ours, iso)
    _report("default airfoil (line GS)", *_engine_factors(mesh))
    assert ours["converged"] and ours["factor"] < 0.5
    assert ours["pcg_iterations"] < iso["pcg_iterations"]
    # measured 0.349 vs 0.848
    _assert_isotropic_worse(ours, iso, factor_margin=0.1)


def test_vcycle_rae2822_hierarchy_factor_below_0_5():
    _engine()
    import metriccoarsen as mc

    mesh = mc.read(shared_mesh("su2_testcases/rae2822__mesh_RAE2822_turb.su2"))
    ours, iso = _engine_factors(mesh, smoother="gauss_seidel")
    _report("RAE2822 (point GS)", ours, iso)
    _report("RAE2822 (line GS)", *_engine_factors(mesh))
    assert ours["converged"] and ours["factor"] < 0.5
    assert ours["pcg_iterations"] <= iso["pcg_iterations"]
    # per cycle the two are close (measured 0.353 vs 0.325), but the isotropic
    # hierarchy barely coarsens the stretched region (coarsest level 2885 vs 220
    # unknowns, operator complexity 2.84 vs 2.14), so each of its cycles costs
    # more: per unit of work (a fine-level matrix-vector product) it reduces
    # the residual less, 0.673 vs 0.615 per work unit
    per_work = {k: v["factor"] ** (1.0 / v["operator_complexity"]) for k, v in (("ours", ours), ("iso", iso))}
    print(f"RAE2822 residual reduction per work unit: ours {per_work['ours']:.3f}, isotropic {per_work['iso']:.3f}")
    assert np.log(per_work["ours"]) < 1.05 * np.log(per_work["iso"])


def test_line_smoother_solves_anisotropic_grid_with_full_coarsening():
    # full coarsening of an aspect-100 grid: point smoothing stalls (> 0.8, see
    # test_semicoarsening_beats_full_coarsening_on_stretched_grid); lines across the
    # thin direction restore grid-independent convergence
    prob, Ps = Cy.hierarchy_operators(_stretched("full"))
    mg = Cy.multigrid_solver(prob.A, Ps, smoother="line_gauss_seidel", lines="all")
    r = mg.solve(prob.b, maxiter=60)
    assert r.converged and r.factor < 0.35, r.factor
    assert mg.line_points[0] == prob.A.shape[0]  # every unknown on a line
    # the default keeps only lines with two neighbouring F unknowns: here every
    # other column (the others alternate C-F), which is not enough for full coarsening
    part = Cy.multigrid_solver(prob.A, Ps, smoother="line_gauss_seidel")
    assert 0 < part.line_points[0] < prob.A.shape[0]
    # semi-coarsening removes the strong couplings: no F-F line is left, point smoothing
    prob, Ps = Cy.hierarchy_operators(_stretched("semi"))
    mg = Cy.multigrid_solver(prob.A, Ps, smoother="line_gauss_seidel")
    assert mg.line_points == [0] * (len(mg.levels) - 1)
    assert mg.solve(prob.b, maxiter=60).factor < 0.35
    # the cycle stays symmetric: PCG converges
    c = Cy.multigrid_solver(prob.A, Ps, smoother="line_gauss_seidel", lines="all").cg(prob.b)
    assert c.converged and c.iterations <= 10


def test_strong_lines_labels_and_line_smoother_is_exact_on_lines():
    import scipy.sparse as sp

    # 1D tridiagonal chains (strong) weakly coupled: every chain is one line
    n, m = 6, 4
    T = sp.diags([-1.0, 2.0 + 1e-3, -1.0], [-1, 0, 1], shape=(n, n))
    W = sp.diags([-1e-3, 2e-3, -1e-3], [-1, 0, 1], shape=(m, m))
    A = (sp.kron(sp.identity(m), T) + sp.kron(W, sp.identity(n))).tocsr()
    lab = Cy.strong_lines(A, theta=0.3)
    assert len(np.unique(lab)) == m and (lab >= 0).all()
    np.testing.assert_array_equal(lab.reshape(m, n), np.repeat(lab.reshape(m, n)[:, :1], n, axis=1))
    # C points every other node along the chains: no F-F link, no line kept
    C = np.tile(np.arange(n) % 2 == 0, m)
    assert (Cy.strong_lines(A, theta=0.3, coarse=C) == -1).all()
    # one sweep of the block smoother = exact solve of each chain given the others
    ls = Cy.LineSmoother(A, lab)
    b = np.random.default_rng(3).standard_normal(n * m)
    x = ls.apply(b, True)
    Ad = sp.kron(sp.identity(m), T) + sp.kron(sp.diags([2e-3], [0], shape=(m, m)), sp.identity(n))
    Al = sp.kron(sp.diags([-1e-3], [-1], shape=(m, m)), sp.identity(n))
    np.testing.assert_allclose((Ad + Al) @ x, b, atol=1e-10)
    np.testing.assert_allclose(ls.apply(b, False), spla.spsolve((Ad + Al.T).tocsc(), b), atol=1e-10)


def sp_eye(n):
    import scipy.sparse as sp

    return sp.identity(n, format="csr")


# ------------------------------------------------------------------------ CLI
def test_cli_solve_bench_json(tmp_path):
    _engine()
    import metriccoarsen as mc

    path = tmp_path / "grid.su2"
    mc.write(builders.tri_quad_grid(24), path)
    r = run_cli("solve-bench", path, "--levels", "2", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert list(d) == ["metriccoarsen", "isotropic", "pyamg_sa", "pyamg_rs"]
    for name, e in d.items():
        assert {"iterations", "factor", "setup_s", "solve_s"} <= set(e), name
        assert e["iterations"] >= 1 and 0 <= e["factor"] < 1 and e["setup_s"] >= 0 and e["solve_s"] >= 0
        assert e["levels"][0] == 23 * 23  # interior points of the 25 x 25 grid
    assert d["metriccoarsen"]["converged"]


def test_cli_solve_bench_bad_input(tmp_path):
    assert_cli_error("solve-bench", tmp_path / "missing.su2", contains="missing.su2")
    path = tmp_path / "g.su2"
    import metriccoarsen as mc

    mc.write(G.quad_grid(4, 4), path)
    assert_cli_error("solve-bench", path, "--levels", "0", contains="levels")


def test_bench_engine_missing_is_a_clear_error(monkeypatch):
    import metriccoarsen as mc
    from metriccoarsen.multigrid import bench

    def broken(mesh, **kw):
        raise ImportError("No module named 'metriccoarsen.volume.collapse'")

    monkeypatch.setattr(mc, "coarsen", broken)
    with pytest.raises(bench.EngineUnavailableError, match="needs the coarsening engine"):
        bench.solve_bench(G.quad_grid(4, 4), levels=1, methods=("metriccoarsen",))
    out = bench.solve_bench(G.quad_grid(16, 16), levels=1, methods=("pyamg_sa",))
    assert out["pyamg_sa"]["converged"] and out["pyamg_sa"]["factor"] < 0.5
