"""The entropy-variable formulation (unknown w = artanh ψ): evaluation without
overflow or cancellation at |w| up to 60, its Jacobian, conservation of ∫ tanh w, the
energy law, agreement with the ψ form, the saturating scenes the ψ form refuses, the
degenerate rows, and the unknown in the run folder."""

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_drum.formulations import FORMULATIONS, entropy
from fem_drum.reference import static as st
from fem_drum.scene import Domain, Initial, Model, Output, Scene, SceneError, Time
from fem_drum.scene.sections import FORMULATION_NAMES
from fem_drum.timestepping import Simulation

R, B = 4.0, 0.9
EPS = np.finfo(float).eps


def scene(a=0.03, R=R, h=0.1, initial=None, **time):
    time = {"dt": 0.01, "t_end": 10.0, **time}
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=B, formulation="entropy"),
        initial=initial or Initial(mean=0.0, amplitude=0.05, seed=7),
        time=Time(**time),
    )


def smooth_initial(x):
    return 0.05 * np.cos(1.5 * np.pi * (x[0] + R) / R) + 0.03 * np.sin(np.pi * x[0] / R)


def assemble(expr, sim) -> float:
    form = fem.form(expr * sim.disc.dx)
    return sim.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)


def set_w(sim, f):
    """The unknown w ← the interpolant of f (μ unchanged), and wₙ ← w."""
    w = fem.Function(sim.disc.psi_space)
    w.interpolate(f)
    sim.disc.set_state(w.x.array, sim.mu.x.array)
    sim.psi_n.x.array[:] = w.x.array


# ------------------------------------------------------------------- registration
def test_the_scene_knows_every_registered_formulation():
    # "auto" is no formulation of its own: it picks one (tests/test_formulation_choice.py)
    assert FORMULATION_NAMES == ("auto", *FORMULATIONS)
    assert Model(formulation="entropy").formulation == "entropy"
    with pytest.raises(SceneError, match='"entropy"'):
        Model(formulation="w")
    assert Model().formulation == "auto"  # issue 15, item 3: the default chooses


def test_maps_between_w_and_psi():
    form = FORMULATIONS["entropy"](None)
    w = np.array([-60.0, -19.0, -1.0, 0.0, 0.5, 19.0, 60.0])
    np.testing.assert_array_equal(form.psi_of(w), np.tanh(w))
    inside = np.abs(w) < 15
    np.testing.assert_allclose(form.unknown_of(np.tanh(w[inside])), w[inside], rtol=1e-13, atol=0)
    # log10(1 − |ψ|) from w: the closed form of 2e^{−2|w|}/(1 + e^{−2|w|}) ...
    exact = np.log10(2.0) - 2 * np.abs(w) / math.log(10) - np.log10(1 + np.exp(-2 * np.abs(w)))
    np.testing.assert_allclose(form.log10_gap(w), exact, rtol=4 * EPS, atol=4 * EPS)
    # ... which matches the direct formula where that does not round to log10(0)
    np.testing.assert_allclose(
        form.log10_gap(w[inside]), np.log10(1 - np.abs(np.tanh(w[inside]))), rtol=1e-12
    )
    assert form.log10_gap(np.array([60.0]))[0] == pytest.approx(-120 / math.log(10) + math.log10(2))
    assert FORMULATIONS["artanh"](None).psi_of(w) is w  # the ψ forms: the identity


# ------------------------------------------------ evaluation at saturated states
@pytest.mark.mpi
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturated_terms_evaluate_without_overflow_or_cancellation(comm, sign):
    """At |w| = 60 (1 − |ψ| = 1.8e-52): sech² w, the exact cell mean of a P1 w that
    changes by 60 across a cell, tanh w − tanh wₙ for |wₙ| = 59 and ln cosh w, each
    against its closed form to a few ulps of the integrand times the number of cells."""
    sim = Simulation(scene(R=2.0, h=0.5, t_end=1.0), comm)
    n_cells = 8
    tol = 64 * EPS  # quadrature sums of positive terms: relative rounding ≲ n·eps
    w60 = fem.Constant(sim.mesh, sign * 60.0)
    w59 = fem.Constant(sim.mesh, sign * 59.0)
    length = 4.0
    exact = 4 * math.exp(-120) / (1 + math.exp(-120)) ** 2
    assert assemble(entropy.sech2(w60), sim) == pytest.approx(length * exact, rel=tol)
    assert assemble(entropy.sech(w60), sim) == pytest.approx(
        length * 2 * math.exp(-60) / (1 + math.exp(-120)), rel=tol
    )
    # tanh 60 − tanh 59 = 2(e^{−118} − e^{−120})/((1 + e^{−120})(1 + e^{−118})) in closed form
    diff = 2 * (math.exp(-118) - math.exp(-120)) / ((1 + math.exp(-120)) * (1 + math.exp(-118)))
    assert assemble(entropy.tanh_difference(w60, w59), sim) == pytest.approx(
        sign * length * diff, rel=tol
    )
    assert float(np.tanh(60.0) - np.tanh(59.0)) == 0.0  # what the naive difference gives
    # its derivative in w is sech² w; UFL's derivative of the sinh product,
    # [cosh(w − wₙ) − sinh(w − wₙ) tanh w] sech w sech wₙ, cancels for w − wₙ ≳ 18
    w40, w20 = fem.Constant(sim.mesh, sign * 40.0), fem.Constant(sim.mesh, sign * 20.0)
    var = ufl.variable(w40)
    naive = ufl.diff(entropy.tanh_difference(var, w20), var)
    exact40 = length * 4 * math.exp(-80) / (1 + math.exp(-80)) ** 2
    assert abs(assemble(naive, sim) / exact40 - 1) > 1e-3  # lost to cancellation
    assert assemble(entropy.sech2(w40), sim) == pytest.approx(exact40, rel=tol)
    assert assemble(entropy.lncosh(w60), sim) == pytest.approx(length * (60 - math.log(2)), rel=tol)
    # a P1 w rising by 60 across every cell (h = 0.5, slope 120): the exact cell mean
    # of sech² w is (tanh w₁ − tanh w₀)/(w₁ − w₀)
    set_w(sim, lambda x: sign * 120.0 * (x[0] + 2.0) - sign * 30.0)
    w, _ = ufl.split(sim.u)
    mean = entropy.cell_mean_sech2(w, entropy.cell_midpoints(sim.mesh))
    ends = sign * (120.0 * np.arange(n_cells + 1) * 0.5 - 30.0)
    # the first cell's ends are −30 and +30 (tanh exact); the others lie beyond ±30,
    # where tanh differences cancel: their closed form is the sech product
    cell = [
        (2 * math.tanh(30.0) / 60.0)
        if k == 0
        else math.sinh(60.0) / 60.0 / (math.cosh(ends[k]) * math.cosh(ends[k + 1]))
        for k in range(n_cells)
    ]
    assert assemble(mean, sim) == pytest.approx(0.5 * sum(cell), rel=tol)
    # the forms of a step from such a state are finite
    sim.dt.value = 0.1
    b = sim.solver.assembler.residual()
    A = sim.solver.assembler.jacobian()
    assert np.all(np.isfinite(b.getArray()))
    assert np.isfinite(A.norm())
    sim.close()


def check_jacobian_by_central_differences(sim, comm, eps=1e-5, directions=3):
    """J·v against (F(u + εv) − F(u − εv))/2ε in random directions v (zero on the
    slaves of a periodic constraint, which follow their masters), rows scaled as Newton
    scales them: the bound of test_jacobian_matches_central_differences_of_the_residual."""
    asm = sim.solver.assembler
    mpc = sim.disc.mpc
    d = sim.solver.row_scale().getArray().copy()
    A = asm.jacobian()
    u0 = sim.u.x.array.copy()
    rng = np.random.default_rng(1)
    n_owned = sim.W.dofmap.index_map.size_local * sim.W.dofmap.index_map_bs
    slaves = np.asarray(mpc.slaves) if mpc is not None else np.empty(0, dtype=int)
    slaves = slaves[slaves < n_owned]
    for _ in range(directions):
        direction = asm.du.duplicate()
        arr = rng.uniform(-1, 1, n_owned)
        arr[slaves] = 0.0
        direction.setArray(arr)
        Jv = A.createVecLeft()
        A.mult(direction, Jv)
        values = []
        for s in (1, -1):
            sim.u.x.array[:] = u0
            sim.u.x.petsc_vec.axpy(s * eps, direction)
            sim.u.x.scatter_forward()
            if mpc is not None:
                mpc.backsubstitution(sim.u)
            values.append(asm.residual().getArray().copy())
        fd = (values[0] - values[1]) / (2 * eps)
        jv = Jv.getArray()
        scale = comm.allreduce(float(np.max(np.abs(d * jv))), op=MPI.MAX)
        err = comm.allreduce(float(np.max(np.abs(d * (jv - fd)))), op=MPI.MAX)
        assert err < 1e-7 * scale, (err, scale)
        sim.u.x.array[:] = u0


def test_jacobian_matches_central_differences_of_the_residual(comm):
    """J·v against (F(u + εv) − F(u − εv))/2ε at a state with a saturated core
    (|w| up to 43, jumps of 8 across a cell) and |wₙ| half a unit below |w|, rows scaled
    as Newton scales them.  Central differences are exact to O(ε² F‴) + O(eps ‖F‖/ε):
    ~1e-9 relative at ε = 1e-5 here (measured 7e-9); a wrong derivative (of the cell
    mean, the drive, the sinh product) is O(1) off.  (With |w − wₙ| ≫ 1 in the core the
    residual's rounding, eps·|tanh w − tanh wₙ|, exceeds ε·sech² w and no difference
    quotient resolves the derivative: the time term's is checked in closed form in
    test_saturated_terms_evaluate_without_overflow_or_cancellation.)"""
    sim = Simulation(scene(R=2.0, h=0.1, t_end=1.0), comm)
    set_w(sim, lambda x: 40.0 * np.tanh(2.0 * x[0]) + 3 * np.sin(5 * x[0]))
    sim.psi_n.x.array[:] -= np.sign(sim.psi_n.x.array) * 0.5
    mu = fem.Function(sim.disc.mu_space)
    mu.interpolate(lambda x: np.cos(3 * x[0]))
    sim.disc.set_state(sim.unknown.x.array, mu.x.array)
    sim.dt.value = 0.05
    check_jacobian_by_central_differences(sim, comm)
    sim.close()


@pytest.mark.parametrize("diagonal", ["right", "left", "crossed"])
def test_edge_means_split_the_p1_stiffness(comm, diagonal):
    """P1 triangles: the flux with each edge's exact mean of sech² w is the P1
    stiffness form split into edges — for constant w = c it is sech² c ∫ ∇a·∇b, and
    the gradient ∇ψ is ∇I_h(tanh w) — to rounding (every integrand is constant on a
    cell, so the quadrature is exact)."""
    from dolfinx import mesh as dmesh

    msh = dmesh.create_rectangle(
        comm, [[-1.0, 0.0], [1.0, 1.5]], [7, 4], diagonal=getattr(dmesh.DiagonalType, diagonal)
    )
    V = fem.functionspace(msh, ("Lagrange", 1))
    dx = ufl.Measure("dx", msh, metadata={"quadrature_degree": 4})
    form = entropy.EntropyFormulation(None)

    def P1(f):
        g = fem.Function(V)
        g.interpolate(f)
        return g

    def integral(expr):
        return comm.allreduce(fem.assemble_scalar(fem.form(expr * dx)), op=MPI.SUM)

    a = P1(lambda x: np.sin(3 * x[0]) + x[1] ** 2)
    b = P1(lambda x: np.cos(x[0] * x[1]))
    assert form.exact_mean(a) == "edge"
    stiffness = integral(ufl.inner(ufl.grad(a), ufl.grad(b)))
    for c in (0.0, 3.0, -25.0):
        w = P1(lambda x, c=c: c + 0 * x[0])
        got = integral(form.flux(w, a, b))
        assert got == pytest.approx(
            stiffness * 4 * math.exp(-2 * abs(c)) / (1 + math.exp(-2 * abs(c))) ** 2, rel=1e-13
        )
    # ∇ψ of a w with |w| ≤ 15 (where the nodal tanh differences have not cancelled)
    w = P1(lambda x: 12.0 * np.sin(2 * x[0]) - 3.0 * x[1])
    t = fem.Function(V)
    t.x.array[:] = np.tanh(w.x.array)
    got = integral(ufl.inner(form.gradient_psi(w), ufl.grad(b)))
    ref = integral(ufl.inner(ufl.grad(t), ufl.grad(b)))
    scale = integral(abs(ufl.grad(t)[0] * ufl.grad(b)[0]) + abs(ufl.grad(t)[1] * ufl.grad(b)[1]))
    assert abs(got - ref) < 1e-13 * scale


def test_edge_means_reduce_to_the_cell_means_of_1d(comm):
    """A y-independent saturated state (|w| up to 300, jumps of 60 across a cell) on
    the default right-diagonal triangles: the flux ∫ sech² w |∇μ|² and the gradient
    energy ½∫|∇ψ|² are L times those of the 1D exact cell mean (the diagonal edges
    have ω = ½ cot 90° = 0 and the y-edges no difference), to rounding."""
    from dolfinx import mesh as dmesh

    R_, L, n = 2.0, 0.75, 16

    def w_of(x):
        return 300.0 * np.tanh(3.0 * x[0]) + 10 * np.sin(4 * x[0])

    def mu_of(x):
        return np.cos(2.0 * x[0])

    values = []
    for msh in (
        dmesh.create_interval(comm, n, [-R_, R_]),
        dmesh.create_rectangle(comm, [[-R_, 0.0], [R_, L]], [n, 3]),
    ):
        V = fem.functionspace(msh, ("Lagrange", 1))
        w, mu = fem.Function(V), fem.Function(V)
        w.interpolate(w_of)
        mu.interpolate(mu_of)
        form = entropy.EntropyFormulation(None)
        dx = ufl.Measure("dx", msh, metadata={"quadrature_degree": 4})
        grad_psi = form.gradient_psi(w)
        exprs = (form.flux(w, mu, mu), 0.5 * ufl.inner(grad_psi, grad_psi))
        values.append(
            [comm.allreduce(fem.assemble_scalar(fem.form(e * dx)), op=MPI.SUM) for e in exprs]
        )
    (flux1, grad1), (flux2, grad2) = values
    assert flux1 > 0 and grad1 > 0
    assert flux2 == pytest.approx(L * flux1, rel=1e-12)
    assert grad2 == pytest.approx(L * grad1, rel=1e-12)


@pytest.mark.mpi
@pytest.mark.parametrize("lumped", [False, True], ids=["consistent", "lumped"])
def test_2d_jacobian_matches_central_differences_of_the_residual(comm, monkeypatch, lumped):
    """The 2D Jacobian (edge means, periodic constraint) against central differences of
    the residual, at a saturated state varying along y (|w| up to 40), rows scaled as
    Newton scales them; the bound as in the 1D test (slaves follow their masters).
    Both mass matrices: the scene's own (consistent: it does not saturate) and the
    lumped one of saturating scenes."""
    import fem_drum.scene.formulation as rule

    monkeypatch.setattr(rule, "saturates", lambda scene: lumped)
    sc = Scene(
        domain=Domain(R=2.0, L=1.0, h=0.1),
        model=Model(a=0.03, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
        time=Time(dt=0.01, t_end=1.0),
    )
    sim = Simulation(sc, comm)
    set_w(
        sim, lambda x: 40.0 * np.tanh(2.0 * x[0]) + 3 * np.sin(5 * x[0]) * np.cos(2 * np.pi * x[1])
    )
    sim.disc.mpc.backsubstitution(sim.u)
    sim.psi_n.x.array[:] = sim.u.x.array[sim.disc.psi_map]
    sim.psi_n.x.array[:] -= np.sign(sim.psi_n.x.array) * 0.5
    sim.dt.value = 0.05
    assert sim.formulation.lumps(ufl.split(sim.u)[0]) == lumped
    check_jacobian_by_central_differences(sim, comm)
    sim.close()


def test_2d_mass_is_lumped_where_the_scene_saturates():
    """On triangles the entropy form lumps its mass only where "auto" would pick it
    (the sharp-interface estimate below the ψ form's limit): R = 16, a = 0.03
    (1 − ψ ≈ 1e-9) is lumped, R = 2 (weak segregation) keeps the consistent mass, and
    1D never lumps."""
    from fem_drum.scene.formulation import saturates

    for R, L, expected in ((16.0, 2.0, True), (2.0, 2.0, False), (16.0, None, False)):
        sc = Scene(
            domain=Domain(R=R, L=L, h=0.5),
            model=Model(a=0.03, b=B, formulation="entropy"),
            initial=Initial(mean=0.0, amplitude=0.0),
            time=Time(dt=0.01, t_end=1.0),
        )
        sim = Simulation(sc, MPI.COMM_SELF)
        assert sim.formulation.lumped == saturates(sc) == (R == 16.0)
        assert sim.formulation.lumps(ufl.split(sim.u)[0]) == expected
        sim.close()


# ------------------------------------------------------ conservation and energy
@pytest.mark.mpi
def test_mass_energy_from_noise(comm):
    """The paper's noisy start, a = 0.03 and a = 0.1: ∫ tanh w (the residual's
    quadrature) conserved to 1e-12 of |Ω|; F non-increasing step by step to what Newton
    resolves (|Ω| max|μ| stol, as for the ψ form), and decreasing overall."""
    for a in (0.03, 0.1):
        sim = Simulation(scene(a=a, dt=0.02, t_end=6.0), comm)
        sim.advance(6.0)
        hist = sim.history()
        assert np.max(np.abs(hist["mass"] - hist["mass"][0])) < 1e-12
        mu_max = comm.allreduce(np.max(np.abs(sim.mu.x.array)), op=MPI.MAX)
        slack = sim.volume * mu_max * sim.solver.stol
        assert np.all(np.diff(hist["energy"]) <= slack)
        assert hist["energy"][-1] < hist["energy"][0]
        assert np.all(np.isfinite(hist["log10_gap"]))
        # the recorded ψ range is ψ of the extreme w
        x, w = sim.gather("w")
        assert hist["psi_max"][-1] == np.tanh(w.max())
        assert hist["log10_gap"][-1] == pytest.approx(np.min(sim.formulation.log10_gap(w)))
        sim.close()


@pytest.mark.mpi
def test_steady_state_agrees_with_the_psi_form_and_the_bvp(comm):
    """The paper's scene (a = 0.03, R = 4, b = 0.9) relaxed to its steady state: the
    entropy form converges to the static BVP profile at second order, as the ψ form
    does, and the two differ by less than their own discretisation errors."""
    bvp = st.solve_static(0.03, B, R, c=0.03)
    errors, diffs = [], []
    for h in (0.2, 0.1, 0.05):
        profiles = {}
        for form in ("entropy", "artanh"):
            sc = Scene(
                domain=Domain(R=R, h=h),
                model=Model(a=0.03, b=B, formulation=form),
                initial=Initial(function=smooth_initial),
                time=Time(dt=0.01, t_end=10.0),
            )
            sim = Simulation(sc, comm)
            sim.relax(tol=1e-12)
            profiles[form] = sim.profile()
            sim.close()
        x, psi = profiles["entropy"]
        errors.append(np.max(np.abs(psi - bvp(x))))
        error_psi_form = np.max(np.abs(profiles["artanh"][1] - bvp(x)))
        diffs.append(np.max(np.abs(psi - profiles["artanh"][1])))
        assert diffs[-1] < max(errors[-1], error_psi_form)
    orders = np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))
    assert np.all(np.abs(orders - 2) < 0.25), (errors, orders)
    assert errors[-1] < 1e-3
    diff_orders = np.log2(np.asarray(diffs[:-1]) / np.asarray(diffs[1:]))
    print("\nmax|ψ_w − ψ_BVP|", errors, "max|ψ_w − ψ_ψ|", diffs, diff_orders)
    assert np.all(diff_orders > 1.7), diffs


def test_transient_agrees_with_the_psi_form(comm):
    """The same transient (smooth start, fixed Δt) in both forms: the difference is a
    discretisation difference, O(h²): it falls by about 4 when h halves."""
    diffs = []
    for h in (0.2, 0.1):
        end = {}
        for form in ("entropy", "artanh"):
            sc = Scene(
                domain=Domain(R=R, h=h),
                model=Model(a=0.03, b=B, formulation=form),
                initial=Initial(function=smooth_initial),
                time=Time(dt=0.01, t_end=4.0),
            )
            sim = Simulation(sc, comm)
            sim.advance(4.0)
            end[form] = sim.profile()[1]
            sim.close()
        diffs.append(np.max(np.abs(end["entropy"] - end["artanh"])))
    assert 3.0 < diffs[0] / diffs[1] < 5.5, diffs


# ------------------------------------------------ the scenes the ψ form refuses
@pytest.mark.mpi
def test_a05_runs_where_the_psi_form_refuses(comm):
    """a = 0.5, R = 4, h = 0.1, adaptive, noise: the ψ form stops near t = 0.3 (ψ
    reached ±1 in double precision); the entropy form runs on, with 1 − |ψ| below 3e-8
    in the saturated domains by t = 20 and ∫ψ conserved."""
    sim = Simulation(scene(a=0.5, t_end=20.0, adaptive=True), comm)
    sim.advance(20.0)
    hist = sim.history()
    assert np.max(np.abs(hist["mass"] - hist["mass"][0])) < 1e-12
    assert hist["log10_gap"][-1] < -7.5
    assert hist["energy"][-1] < hist["energy"][0]
    sim.close()


def test_saturation_beyond_double_precision_in_psi(comm):
    """a = 0.03, R = 32: within t = 0.5 the core reaches w ≈ 40, 1 − ψ ~ 1e-35, which ψ
    rounds to 1 exactly; w, the gap column and ∫ψ stay exact."""
    sim = Simulation(scene(R=32.0, t_end=0.5, adaptive=True), comm)
    sim.advance(0.5)
    hist = sim.history()
    assert hist["log10_gap"][-1] < -30
    assert hist["psi_max"][-1] == 1.0  # ψ rounded to 1, as it must be
    assert np.max(np.abs(hist["mass"] - hist["mass"][0])) < 1e-12
    x, w = sim.gather("w")
    assert 35 < w.max() < 45 and np.all(np.isfinite(w))
    sim.close()


# ------------------------------------------------------------------ the solver
def test_row_scaling_lets_a_non_pivoting_lu_factor_the_saturated_system(comm):
    """In a core at w = 40 every entry of the conservation rows carries sech² w ~ 1e-34:
    PETSc's LU (no pivoting, absolute zero-pivot threshold) fails on the unscaled
    system and solves the row-scaled one as accurately as MUMPS (which pivots)."""
    from fem_drum.solver import create_ksp

    sim = Simulation(scene(R=2.0, h=0.1, t_end=1.0), comm)
    set_w(sim, lambda x: 40.0 * np.tanh(3.0 * x[0]))
    sim.dt.value = 0.1
    asm = sim.solver.assembler
    d = sim.solver.row_scale()
    b = asm.residual().copy()
    A = asm.jacobian().copy()
    solutions = {}
    for lu, scaled in (("petsc", False), ("petsc", True), ("mumps", False), ("mumps", True)):
        M, rhs = A.copy(), b.copy()
        if scaled:
            M.diagonalScale(L=d)
            rhs.pointwiseMult(rhs, d)
        ksp = create_ksp(comm, M, {"pc_factor_mat_solver_type": lu})
        x = rhs.duplicate()
        ksp.solve(rhs, x)
        if ksp.getConvergedReason() > 0:
            solutions[(lu, scaled)] = x.getArray().copy()
        for obj in (ksp, M, rhs, x):
            obj.destroy()
    assert ("petsc", False) not in solutions  # a zero pivot
    ref = solutions[("mumps", False)]
    # cond(DJ) ~ 1e7 here: LU's forward error ≲ cond · eps ~ 1e-9
    for key in (("petsc", True), ("mumps", True)):
        assert np.max(np.abs(solutions[key] - ref)) < 1e-9 * np.max(np.abs(ref)), key
    sim.close()


def test_newton_caps_the_increment_of_w(comm):
    """No ±1 bound for w: instead no Newton iteration changes w by more than the cap
    (the first step from noise at R = 32, where the drive a q reaches 31, has
    iterations that would move w by 7)."""
    sim = Simulation(scene(R=32.0, t_end=1.0), comm)
    asm = sim.solver.assembler
    changes = []
    update = asm.update

    def recording(alpha, adjust=None):
        before = sim.u.x.array[sim.disc.psi_owned].copy()
        update(alpha, adjust)
        changes.append(np.max(np.abs(sim.u.x.array[sim.disc.psi_owned] - before)))

    asm.update = recording
    sim.try_step(0.01)
    assert sim.solver.bounded.size == 0 and sim.solver.cap == entropy.W_INCREMENT_CAP
    assert max(changes) == pytest.approx(entropy.W_INCREMENT_CAP, rel=1e-12)  # reached ...
    assert max(changes) <= entropy.W_INCREMENT_CAP * (1 + 1e-12)  # ... never exceeded
    sim.close()


@pytest.mark.mpi
def test_periodic_2d_conserves_and_keeps_slaves(comm):
    """2D with the periodic constraint (the MPC assembly of the row scaling): ∫ψ
    conserved, y-periodic slaves equal to their masters."""
    sc = Scene(
        domain=Domain(R=4.0, L=2.0, h=0.5),
        model=Model(a=0.1, b=B, formulation="entropy"),
        initial=Initial(seed=2),
        time=Time(dt=0.05, t_end=1.0, adaptive=True),
    )
    sim = Simulation(sc, comm)
    sim.advance(1.0)
    hist = sim.history()
    assert np.max(np.abs(hist["mass"] - hist["mass"][0])) < 1e-12
    x, w = sim.gather("w")
    top = np.isclose(x[:, 1], 2.0)
    bottom = np.isclose(x[:, 1], 0.0)
    if top.any():
        np.testing.assert_allclose(w[top], w[bottom], rtol=0, atol=1e-12)
    sim.close()


# ---------------------------------------------------------------- the run folder
def test_run_folder_has_w_and_the_gap_and_restarts(tmp_path):
    """The fields hold ψ (exactly ±1 where it rounds there), μ and w; the time series
    has the log10_gap column; a restart from the checkpoint (which holds w) gives the
    uninterrupted run."""
    from fem_drum.runfolder import read_fields, read_timeseries, runner

    def make(t_end):
        return Scene(
            domain=Domain(R=8.0, h=0.1),
            model=Model(a=0.5, b=B, formulation="entropy"),
            initial=Initial(seed=1),
            time=Time(dt=0.01, t_end=t_end, adaptive=True),
            output=Output(times=tuple(t for t in (0.0, 2.0, 4.0) if t <= t_end)),
        )

    ref, out = tmp_path / "ref", tmp_path / "out"
    assert runner.run(make(4.0), ref, MPI.COMM_SELF).status == "finished"
    times, points, fields = read_fields(ref)
    assert list(fields) == ["psi", "mu", "w"] and times == [0.0, 2.0, 4.0]
    w, psi = fields["w"][-1], fields["psi"][-1]
    np.testing.assert_array_equal(psi, np.tanh(w))
    assert np.any(np.abs(psi) == 1.0) and np.max(np.abs(w)) > 19  # rounded where it must
    series = read_timeseries(ref)
    assert "log10_gap" in series and series["log10_gap"][-1] < -16
    np.testing.assert_allclose(
        series["log10_gap"][-1], np.min(entropy.log10_gap_of_w(w)), rtol=1e-12
    )
    runner.run(make(2.0), out, MPI.COMM_SELF)
    runner.run(make(4.0), out, MPI.COMM_SELF, restart=True)
    assert np.array_equal(read_timeseries(out)["t"], series["t"])
    np.testing.assert_allclose(read_fields(out)[2]["w"][-1], w, rtol=0, atol=1e-9)
