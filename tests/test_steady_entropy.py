"""Steady radial states and axial modes in the entropy variable w = artanh ψ
(:class:`fem_drum.stability.SteadySolver` with ``unknown = "w"``): agreement with the ψ
form where both apply, the discrete problem the entropy time stepper relaxes to, the
saturated states the ψ form refuses against the independent FD reference in w
(:mod:`fem_drum.reference.static_w`), the pencil's spectrum against dense and FD
eigen-solves, and convergence under refinement."""

import math

import numpy as np
import pytest
import scipy.linalg as sl
from mpi4py import MPI

from fem_drum.reference import static_w as fdw
from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import (
    REGIMES,
    RadialStability,
    SteadySolver,
    SteadyStateError,
    phase_diagram,
)
from fem_drum.timestepping import Simulation

B = 0.9


def scene(a=0.03, R=4.0, h=0.1, b=B, formulation="entropy", mean=0.0):
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=b, formulation=formulation),
        initial=Initial(mean=mean, amplitude=0.0),
    )


def orders(errors):
    errors = np.asarray(errors, dtype=float)
    return np.log2(errors[:-1] / errors[1:])


def interface(x, w):
    """The zero of w (of ψ) on x > 0, by linear interpolation (P1: exact)."""
    i = np.flatnonzero((np.sign(w[:-1]) != np.sign(w[1:])) & (x[1:] > 0))[0]
    return x[i] - w[i] * (x[i + 1] - x[i]) / (w[i + 1] - w[i])


def test_the_unknown_follows_the_formulation():
    comm = MPI.COMM_SELF
    assert SteadySolver(scene(h=0.5), comm).unknown == "w"
    assert SteadySolver(scene(h=0.5, formulation="artanh"), comm).unknown == "psi"
    assert SteadySolver(scene(h=0.5, formulation="artanh"), comm, unknown="w").unknown == "w"
    with pytest.raises(ValueError, match="'psi' or 'w'"):
        SteadySolver(scene(h=0.5), comm, unknown="phi")


@pytest.mark.mpi
def test_mild_case_agrees_with_the_psi_form_to_the_discretisation_error(comm):
    """a = 0.03, R = 4: the w and ψ discretisations are different (P1 in w with the
    exact cell mean of sech² w vs P1 in ψ), so ψ_s, μ_s, σ(k), λ₀ and dμ_s/dmean agree
    to O(h²): their differences fall at order 2 from h = 0.1 to 0.05."""
    diffs = []
    for h in (0.1, 0.05):
        pw = RadialStability(scene(h=h), comm)
        pp = RadialStability(scene(h=h, formulation="artanh"), comm)
        sw, sp = pw.steady_state(), pp.steady_state()
        assert pw.last_result.converged and sw.iterations < 20
        _, psi_w = pw.gather()
        _, psi_p = pp.gather()
        row = [
            np.max(np.abs(psi_w - psi_p)),
            abs(sw.mu - sp.mu),
            abs(pw.sigma_max(0.25) - pp.sigma_max(0.25)),
            abs(pw.lambda0() - pp.lambda0()),
            abs(pw.mu_slope() - pp.mu_slope()),
        ]
        diffs.append(row)
        assert pw.dispersion(ks=()).regime == pp.dispersion(ks=()).regime
        pw.destroy()
        pp.destroy()
    rates = orders(np.array(diffs))[0]
    if comm.rank == 0:
        print(f"\nw vs ψ form, h = 0.1, 0.05: {diffs}, orders {rates}")
    assert np.all(rates > 2 - 0.3), (diffs, rates)
    assert diffs[-1][0] < 1e-5


@pytest.mark.mpi
@pytest.mark.parametrize("a", [0.03, 0.5])
def test_the_entropy_stepper_relaxes_to_the_newton_state(comm, a):
    """The steady problem is the entropy time stepper's: relaxed from w_s + 0.2 cos(πx/R)
    (a = 0.5: 1 − ψ_s(0) = 1e-9), the stepper ends on the Newton state at its own mean
    (measured as the Newton constraint measures it) to the solvers' tolerances (relax
    stops on the change of ψ, which in a saturated core is sech² w times that of w)."""
    R = 4.0
    p = SteadySolver(scene(a=a, h=0.1), comm)
    p.steady_state()
    x, w = p.gather_unknown()
    sim = Simulation(scene(a=a, h=0.1), comm, mesh=p.mesh)
    sim.set_initial(lambda X: np.tanh(np.interp(X[0], x, w) + 0.2 * np.cos(np.pi * X[0] / R)))
    sim.relax(tol=1e-12, max_steps=400)
    _, relaxed = sim.gather("w")
    # ⟨ψ⟩ of the relaxed state as the steady constraint in use integrates tanh w (the
    # stepper's Gauss rule here; the exact cell means where that fails, which differ by
    # the rule's error): the same state of the one-parameter family of steady states
    mean = p.mean_of(np.interp(p.V.tabulate_dof_coordinates()[:, 0], x, relaxed))
    sim.close()
    state = p.steady_state(mean=mean, guess_unknown=p.u.x.array.copy())
    _, w2 = p.gather_unknown()
    gap = np.max(np.abs(relaxed - w2))
    gap_psi = np.max(np.abs(np.tanh(relaxed) - np.tanh(w2)))
    if comm.rank == 0:
        print(f"\na = {a}: relaxed vs Newton max |Δw| = {gap:.2e}, |Δψ| {gap_psi:.2e}")
    assert state.iterations <= 10
    # relax stops at max |Δψ| < 1e-12 per step: in w that is 1e-12 / sech² w
    assert gap_psi < 1e-10
    assert gap < 1e-10 / np.min(fdw.sech2(w2))
    p.destroy()


# the cases of issue 15 item 5 (b = 0.9 unless given): (a, R, b, h)
SLOW = pytest.mark.slow
SATURATED = [
    (0.2, 4.0, B, 0.1),
    (0.5, 4.0, B, 0.1),
    (1.0, 4.0, B, 0.05),
    pytest.param(0.03, 16.0, B, 0.1, marks=SLOW),  # 8 s
    (0.5, 4.0, 0.5, 0.1),
    (0.5, 4.0, 1.5, 0.1),
    pytest.param(0.5, 4.0, 3.0, 0.1, marks=SLOW),  # 16 s: continuation in a, then b
]


@pytest.mark.mpi
@pytest.mark.parametrize("a, R, b, h", SATURATED)
def test_saturated_steady_states_against_the_fd_reference(comm, a, R, b, h):
    """Each steady state is found (Newton in w, continuation where needed), classified
    (never "no steady state found"), and agrees with the FD solution in w on the same
    nodes to the discretisation error: at h/2, |FEM − FD| in ψ (max over the nodes),
    μ_s and the interface position is at most the sum of the two methods' own changes
    from h to h/2 (each second order, so each change is about 3× its error at h/2;
    the convergence is irregular where w jumps inside a cell at a core's edge)."""
    fem_runs, fd_runs = [], []
    for hh in (h, h / 2):
        p = RadialStability(scene(a=a, R=R, h=hh, b=b), comm)
        state = p.steady_state()
        x, w = p.gather_unknown()
        fd = fdw.solve_static_w(a, b, R, round(2 * R / hh), c=a)
        assert np.allclose(fd.x, x, atol=1e-12)
        fem_runs.append((np.tanh(w), state.mu, interface(x, w)))
        fd_runs.append((fd.psi, fd.mu, interface(fd.x, fd.w)))
        if hh == h:
            d = p.dispersion(ks=(), points=8)
            assert d.regime != "no steady state found" and d.regime in REGIMES
        p.destroy()

    def gaps(u, v, coarse_nodes=False):
        psi_u = u[0][::2] if coarse_nodes else u[0]
        return np.array([np.max(np.abs(psi_u - v[0])), abs(u[1] - v[1]), abs(u[2] - v[2])])

    diff = [gaps(f, r) for f, r in zip(fem_runs, fd_runs)]
    fem_change = gaps(fem_runs[1], fem_runs[0], coarse_nodes=True)
    fd_change = gaps(fd_runs[1], fd_runs[0], coarse_nodes=True)
    if comm.rank == 0:
        print(
            f"\na = {a}, R = {R}, b = {b}: |FEM − FD| (ψ, μ, x_I) at h {diff[0]}, h/2 "
            f"{diff[1]}; changes h → h/2: FEM {fem_change}, FD {fd_change}"
        )
    assert np.all(diff[1] <= fem_change + fd_change), (diff, fem_change, fd_change)


def test_the_psi_form_refuses_what_the_w_form_finds():
    """a = 0.5, R = 4: the ψ form's continuation stops short of the drive and says to use
    the entropy variable; the w form finds the state (1 − ψ_s(0) ≈ 1e-9)."""
    comm = MPI.COMM_SELF
    p = SteadySolver(scene(a=0.5, h=0.1, formulation="artanh"), comm)
    with pytest.raises(SteadyStateError, match='model.formulation = "entropy"'):
        p.steady_state()
    p.destroy()
    p = SteadySolver(scene(a=0.5, h=0.1), comm)
    p.steady_state()
    x, w = p.gather_unknown()
    gap = 2 * math.exp(-2 * np.interp(0.0, x, w))
    assert 1e-10 < gap < 1e-8
    p.destroy()


def test_rightmost_rates_in_w_are_the_rightmost_of_the_dense_pencil():
    """a = 0.5, R = 4 (saturated core): the shift-and-invert rates of the scaled pencil
    are its rightmost finite eigenvalues (dense QZ, serial) and lie below the shift;
    λ₀ is the smallest eigenvalue of H_w η = λ S η."""
    p = RadialStability(scene(a=0.5, h=0.1), MPI.COMM_SELF)
    p.steady_state()
    lam0 = p.lambda0()
    vals = sl.eig(p.Hmat[:, :], p.Mmat[:, :], right=False)
    vals = vals[np.isfinite(vals)]
    assert np.max(np.abs(vals.imag)) < 1e-8 * np.max(np.abs(vals.real))
    assert abs(lam0 - vals.real.min()) < 1e-8 * max(1.0, abs(lam0))
    for k in (0.0, 0.1, 0.3, 1.0):
        top = p.rates(k, nev=2)
        w = sl.eig(p.Amat[:, :], p.Bmat[:, :], right=False)
        w = np.sort(w[np.isfinite(w)].real)[::-1]
        assert top[0] <= p._upper_bound(k) * 1.05 + 1e-6 * (1 + k * k)
        assert np.allclose(top, w[:2], rtol=1e-8, atol=1e-11), (k, top, w[:3])
    p.destroy()


@pytest.mark.mpi
def test_saturated_growth_rates_against_an_fd_eigen_solve(comm):
    """a = 0.03, R = 16 (w_s(0) = 10.4): σ(k) of the FEM pencil in w and of the FD
    linearisation in w (reference/static_w.py, SciPy) converge to each other: their
    difference falls from h = 0.05 to 0.025 at order ≥ 1 (measured 1.5: the core edges,
    where w jumps by about 5 in a cell, are not resolved at these meshes), and is below
    2 % of |σ| at h = 0.025.  (The FD Newton starts from the FEM state, a guess only.)"""
    ks = (0.05, 0.1, 0.3)
    diffs, last = [], None
    for h in (0.05, 0.025):
        p = RadialStability(scene(a=0.03, R=16.0, h=h), comm)
        p.steady_state()
        prob = fdw.StaticSolverW(0.03, B, 16.0, round(32 / h), c=0.03)
        fd = prob.solve(guess=p.gather_unknown()[1])  # a guess only: FD's own equations
        fem_rates = np.array([p.sigma_max(k) for k in ks])
        fd_rates = np.array([fdw.axial_growth_rates(prob, fd, k)[0] for k in ks])
        diffs.append(np.abs(fem_rates - fd_rates))
        last = fem_rates
        p.destroy()
    rates = orders(np.array(diffs))
    if comm.rank == 0:
        print(f"\nR = 16: σ(k) FEM {last}, |FEM − FD| {diffs}, orders {rates}")
    assert np.all(last < 0)  # radial only: every axial mode decays
    assert np.all(rates > 1.0), rates
    assert np.all(diffs[-1] < 0.02 * np.abs(last))


def _interpolated(p, x, w):
    """Dof values on p's mesh of the piecewise-linear (x, w) (a guess, any partition)."""
    xs = p.V.tabulate_dof_coordinates()[:, 0]
    return np.interp(xs, x, w)


def convergence(comm, a, R, h0, levels=4, ref_factor=32):
    """max |ψ_h − ψ_ref| at the nodes of h and |x_I,h − x_I,ref| (zero of ψ, x > 0) for
    h = h0, h0/2, …, against h0/ref_factor."""
    guess, states = None, {}
    for j in [*range(levels), int(math.log2(ref_factor))]:
        h = h0 / 2**j
        p = SteadySolver(scene(a=a, R=R, h=h), comm)
        p.steady_state(guess_unknown=None if guess is None else _interpolated(p, *guess))
        states[j] = p.gather_unknown()
        guess = states[j]
        p.destroy()
    x_ref, w_ref = states[int(math.log2(ref_factor))]
    psi_ref, xi_ref = np.tanh(w_ref), interface(x_ref, w_ref)
    errors, positions = [], []
    for j in range(levels):
        x, w = states[j]
        step = ref_factor // 2**j
        assert np.allclose(x_ref[::step], x, atol=1e-12)
        errors.append(np.max(np.abs(np.tanh(w) - psi_ref[::step])))
        positions.append(abs(interface(x, w) - xi_ref))
    return np.array(errors), np.array(positions)


def fitted_order(errors):
    """The least-squares slope of log₂ error against −log₂ h (h halving per level)."""
    return float(-np.polyfit(np.arange(len(errors)), np.log2(errors), 1)[0])


@pytest.mark.mpi
def test_steady_state_in_w_converges_at_order_2():
    """a = 0.5, R = 4 (1 − ψ_s(0) = 1.2e-9), P1, h = 0.0125 … 0.0015625 against
    h = 0.000390625: max |ψ − ψ_ref| at the nodes and the interface position (the zero
    of ψ) converge at order 2: fitted order ≥ 1.7.  (Coarser meshes are pre-asymptotic:
    at a saturated core's edge w jumps by about 5 within a layer of width
    √(1 − ψ²) ~ 3e-4, and where that layer falls among the nodes makes the error of the
    interface position irregular from one level to the next; fitted over the levels it
    is second order.)"""
    comm = MPI.COMM_WORLD
    errors, positions = convergence(comm, 0.5, 4.0, 0.0125)
    if comm.rank == 0:
        print(f"\na = 0.5, R = 4: ψ errors {errors}, orders {orders(errors)}")
        print(f"interface errors {positions}, orders {orders(positions)}")
        print(f"fitted orders {fitted_order(errors):.3f}, {fitted_order(positions):.3f}")
    assert fitted_order(errors) > 2 - 0.3
    assert fitted_order(positions) > 2 - 0.3


@pytest.mark.mpi
def test_saturated_steady_state_converges_at_order_2():
    """a = 0.03, R = 16 (w_s(0) = 10.4), h = 0.1 … 0.0125 against h = 0.003125: fitted
    orders ≥ 1.7 as above."""
    comm = MPI.COMM_WORLD
    errors, positions = convergence(comm, 0.03, 16.0, 0.1)
    if comm.rank == 0:
        print(f"\na = 0.03, R = 16: ψ errors {errors}, orders {orders(errors)}")
        print(f"interface errors {positions}, orders {orders(positions)}")
        print(f"fitted orders {fitted_order(errors):.3f}, {fitted_order(positions):.3f}")
    assert fitted_order(errors) > 2 - 0.3
    assert fitted_order(positions) > 2 - 0.3


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.parametrize("R, h", [(32.0, 0.025), (64.0, 0.0125)])
def test_wide_drums_against_the_fd_reference_slow(comm, R, h):
    """a = 0.03, R = 32 (w_s(0) = 39: 1 − ψ ~ 1e-34) and 64 (w_s(0) = 154): the FEM state
    in w and the FD state agree in ψ and μ_s to the discretisation error, with the
    bound derived from the two meshes h and h/2.  Each method's error at h/2 is its
    Richardson estimate |q_{h/2} − q_h|/(2^p − 1); with p ≥ 1 (the lowest order either
    shows on these states: at the core's edge w jumps within a cell, where the
    convergence in w drops to order 1 — ψ and μ_s themselves converge at 2) that is at
    most the change |q_{h/2} − q_h| itself, so |FEM − FD| at h/2 ≤ the sum of the two
    changes.  (Measured at R = 32, h = 0.025 → 0.0125: |FEM − FD| in ψ 7.5e-4 → 4.0e-4,
    observed order 0.89 — the max sits at the jump of w —, in μ_s 4.7e-3 → 4.9e-4, order
    3.3; bounds 1.24e-3 and 5.2e-3, where the former test allowed 1e-2 and 1 %.)"""
    diffs, changes, runs = [], [], {}
    for hh in (h, h / 2):
        p = RadialStability(scene(a=0.03, R=R, h=hh), comm)
        guess = runs.get("fem")
        xs = p.V.tabulate_dof_coordinates()[:, 0]
        state = p.steady_state(guess_unknown=None if guess is None else np.interp(xs, *guess))
        x, w = p.gather_unknown()
        tol = 1e-11 * max(1.0, float(np.max(np.abs(w))))  # the FEM solve's increment test
        fd = fdw.StaticSolverW(0.03, B, R, round(2 * R / hh), c=0.03).solve(guess=w, tol=tol)
        assert np.allclose(fd.x, x, atol=1e-12)
        if "fem" in runs:  # each method's change from h to h/2, on the nodes of h
            changes.append(
                [
                    np.max(np.abs(np.tanh(w[::2]) - np.tanh(runs["fem"][1]))),
                    abs(state.mu - runs["fem_mu"]),
                    np.max(np.abs(fd.psi[::2] - runs["fd"].psi)),
                    abs(fd.mu - runs["fd"].mu),
                ]
            )
        runs.update(fem=(x, w), fem_mu=state.mu, fd=fd)
        diffs.append([np.max(np.abs(np.tanh(w) - fd.psi)), abs(state.mu - fd.mu)])
        if comm.rank == 0:
            print(
                f"\nR = {R}, h = {hh}: w(0) {np.interp(0, x, w):.4f} vs FD "
                f"{np.interp(0, fd.x, fd.w):.4f}; μ {state.mu:.6f} vs {fd.mu:.6f}, "
                f"max |Δψ| {diffs[-1][0]:.2e}"
            )
        if hh == h:
            assert p.dispersion(ks=(), points=8).regime != "no steady state found"
        p.destroy()
    (c_psi, c_mu, f_psi, f_mu), (d_psi, d_mu) = changes[0], diffs[1]
    observed = orders(np.array(diffs))
    if comm.rank == 0:
        print(
            f"changes h → h/2: FEM ψ {c_psi:.2e}, μ {c_mu:.2e}; FD ψ {f_psi:.2e}, "
            f"μ {f_mu:.2e}; |FEM − FD| at h/2: ψ {d_psi:.2e}, μ {d_mu:.2e}; "
            f"observed orders of |FEM − FD| {observed}"
        )
    assert d_psi <= c_psi + f_psi
    assert d_mu <= c_mu + f_mu


def test_aR_phase_diagram_in_w_has_no_missing_cells():
    """A coarse (a, R) sweep in w: every cell classified (the ψ form marks R = 16 and
    a = 0.5 "no steady state found")."""
    comm = MPI.COMM_SELF
    missing = REGIMES.index("no steady state found")
    for R, h in ((4.0, 0.1), (16.0, 0.1)):
        pd = phase_diagram(scene(R=R, h=h), [0.03, 0.5], [B], comm, points=6)
        assert np.all(pd.regime != missing), (R, pd.regime)
        assert np.all(np.isfinite(pd.lambda0))


@pytest.mark.mpi
def test_the_transient_from_a_homogeneous_start_lands_on_the_steady_state(comm):
    """Issue 15, item 5 (iii): a = 0.5, R = 4 from ψ₀ = 0 (no noise), adaptive with the
    default tolerances: the two saturated domains that form first merge near
    t ≈ 9·10³ (docs/stability.md, "Strong segregation: coverage") and by t = 10⁶ the
    run is on the steady state Newton finds in w for the same discrete problem
    ("auto" picks w for both): max |Δψ| = 1.5e-8, |Δw| = 3.2e-7 measured, against
    ≈ 1e-3 between two discretisations (the FD reference) — so the bound 1e-6 in ψ
    tells the two apart.  What is left decays at the rate of the saturated core's
    mobility, 1 − ψ_s(0)² ≈ 2.4e-9: |Δw| 3.24e-7 → 3.14e-7 → 2.37e-7 at t = 10⁶, 10⁷,
    10⁸ (measured), so the gap must shrink from 10⁶ to 10⁸, slowly — physics, not a
    stalled solver."""
    from fem_drum.scene import Time

    sc = Scene(
        domain=Domain(R=4.0, h=0.1),
        model=Model(a=0.5, b=B),
        initial=Initial(mean=0.0, amplitude=0.0),
        time=Time(dt=0.01, t_end=1e8, adaptive=True),
    )
    p = SteadySolver(sc, comm)
    assert p.unknown == "w"
    state = p.steady_state()
    x_s, w_s = p.gather_unknown()
    sim = Simulation(sc, comm)
    assert sim.formulation.name == "entropy"  # "auto" picks w here
    gaps = []
    xs = p.V.tabulate_dof_coordinates()[:, 0]
    start = p.u.x.array.copy()
    for t in (1e6, 1e8):
        sim.advance(t)
        x, w_t = sim.gather("w")
        x = np.asarray(x).reshape(w_t.size, -1)[:, 0]
        np.testing.assert_allclose(x, x_s, atol=1e-12)
        mu_t = sim.gather("mu")[1]
        # Newton at the run's ⟨ψ⟩ as its constraint in use measures it (the stepper's
        # Gauss rule here; the exact cell means, where that fails, differ by 1.6e-6 in ψ
        # at this mesh): the same member of the family of steady states
        state = p.steady_state(mean=p.mean_of(np.interp(xs, x, w_t)), guess_unknown=start)
        _, w_s = p.gather_unknown()
        gaps.append(np.max(np.abs(w_t - w_s)))
        if comm.rank == 0:
            print(
                f"\nt = {t:g} vs Newton: max |Δw| = {gaps[-1]:.2e}, "
                f"|Δψ| = {np.max(np.abs(np.tanh(w_t) - np.tanh(w_s))):.2e}, "
                f"|Δμ| = {np.max(np.abs(mu_t - state.mu)):.2e}"
            )
        assert np.max(np.abs(np.tanh(w_t) - np.tanh(w_s))) < 1e-6
        assert np.max(np.abs(mu_t - state.mu)) < 1e-6
    sim.close()
    assert gaps[1] < gaps[0]
    core = 1 - np.tanh(np.max(w_s)) ** 2
    assert gaps[1] > gaps[0] * np.exp(-10 * core * (1e8 - 1e6))  # no faster than that
    p.destroy()


def _one_cell(values, h=0.0125):
    """A one-cell interval [0, h] with P1 w = ``values`` (left, right), its test function
    and the cells' midpoints."""
    import ufl
    from dolfinx import fem, mesh

    from fem_drum.formulations.entropy import cell_midpoints

    msh = mesh.create_interval(MPI.COMM_SELF, 1, [0.0, h])
    V = fem.functionspace(msh, ("Lagrange", 1))
    w = fem.Function(V)
    x = V.tabulate_dof_coordinates()[:, 0]
    w.x.array[:] = np.where(x < h / 2, values[0], values[1])
    return w, ufl.TestFunction(V), cell_midpoints(msh), x


@pytest.mark.parametrize(
    "w0, w1", [(-0.3, 0.4), (2.0, 2.004), (-150.0, 170.0), (-1000.0, 2000.0), (30.0, 31.0)]
)
def test_the_exact_cell_mean_of_tanh(w0, w1):
    """cell_mean_tanh is (ln cosh w₁ − ln cosh w₀)/(w₁ − w₀) to rounding (Taylor branch
    below |Δ| = 1e-2: remainder < 1e-14) and its derivatives in the nodal values are
    those of the exact mean, nonzero where the cell holds the zero of w however steep w
    is — where the Gauss rule's row ∫ sech² w φ_j underflows to 0 (no Gauss point with
    |w| < 370: w = −1000 … 2000).  Entries below 1e-16 h, rounding beside the row's
    O(h) entries, are compared absolutely (e^{−2|w|} in a saturated cell)."""
    import ufl
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem_drum.formulations.entropy import cell_mean_tanh, sech2

    h = 0.0125
    w, z, mid, x = _one_cell((w0, w1), h)
    dx = ufl.Measure("dx", metadata={"quadrature_degree": 4})
    mean = cell_mean_tanh(w, mid)
    value = fem.assemble_scalar(fem.form(mean * dx)) / h

    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 60
    v0, v1 = mp.mpf(w0), mp.mpf(w1)
    exact = float((mp.log(mp.cosh(v1)) - mp.log(mp.cosh(v0))) / (v1 - v0))
    assert abs(value - exact) < 1e-14 * max(1.0, abs(exact)) + 1e-14
    # d/dw₁ of the exact mean, times h (the cell's integral of the derivative)
    d1 = float(h * mp.diff(lambda t: (mp.log(mp.cosh(t)) - mp.log(mp.cosh(v0))) / (t - v0), v1))
    row = fpetsc.assemble_vector(fem.form(ufl.derivative(mean * dx, w, z))).getArray()
    right = row[np.argmax(x)]
    assert abs(right - d1) <= 1e-10 * abs(d1) + 1e-16 * h, (right, d1)
    if w0 < 0 < w1:
        assert right > 0
        gauss = fpetsc.assemble_vector(fem.form(sech2(w) * z * dx)).getArray()
        if min(-w0, w1) >= 1000:
            assert np.all(gauss == 0.0)  # the former constraint row


def test_tanh_has_a_finite_derivative_for_any_w():
    """UFL's derivative of tanh is nan beyond |w| ≈ 355; entropy.tanh's is the exact
    sech² (0 in double there) and UFL's own below |w| = 300."""
    import ufl
    from dolfinx import fem
    from dolfinx.fem import petsc as fpetsc

    from fem_drum.formulations import entropy

    dx = ufl.Measure("dx", metadata={"quadrature_degree": 2})
    for value in (0.0, 0.7, -20.0, 299.0, 400.0, -1000.0):
        w, z, _, _ = _one_cell((value, value))
        ours = fpetsc.assemble_vector(fem.form(ufl.derivative(entropy.tanh(w) * dx, w, z)))
        ufls = fpetsc.assemble_vector(fem.form(ufl.derivative(ufl.tanh(w) * dx, w, z)))
        got, ref = ours.getArray(), ufls.getArray()
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, 0.0125 / 2 * fdw.sech2(value), rtol=1e-13, atol=0)
        if abs(value) < 300:
            assert np.array_equal(got, ref)
        val = fem.assemble_scalar(fem.form(entropy.tanh(w) * dx)) / 0.0125
        assert val == math.tanh(value)


def test_resolution_needs_every_node_placement_to_agree():
    """``resolved_point``: halving h keeps the coarser mesh's nodes, so two halvings can
    agree on a λ₀ that a mesh of one more cell does not have.  R = 32, a = 0.03: on
    1280 and 2560 cells λ₀ = −0.60 and −0.29 (within tol = 0.5, both "bands"), but on
    2561 … 2563 cells it is positive (+0.34 … +0.39; docs/stability.md).  With the
    placements the point is not resolved on 2560 cells, where the halving test alone
    stops (``placements = 0``).  A mild drum (R = 4), whose interface spans many
    cells, passes both.  (The w pencil's λ₀: the walls', the default for saturated
    states, spread less, tests/test_walls.py.)"""
    from fem_drum.stability.diagrams import resolved_point

    comm = MPI.COMM_SELF
    sc = scene(a=0.03, R=32.0, h=0.05)
    placed = resolved_point(
        sc, 0.03, B, 0.05, comm, tol=0.5, max_cells=2560, points=4, method="pencil"
    )
    coarse, fine = placed.lambda0
    assert placed.h == 0.025 and fine < 0 and coarse < 0 and abs(fine - coarse) < 0.5
    # the halving test alone would stop here, resolved; the placements say no
    assert not placed.converged and len(placed.lambda0_placed) == 3
    assert max(placed.lambda0_placed) > 0 > fine  # the sign flips
    assert placed.spread > 0.5
    mild = resolved_point(scene(a=0.03, R=4.0), 0.03, B, 0.1, comm, tol=0.05, points=4)
    assert mild.converged and len(mild.lambda0_placed) == 3 and mild.spread < 0.05


@pytest.mark.mpi
def test_the_bordered_factorisation_has_the_workspace_it_needs(comm):
    """MUMPS under QAMD ordering underestimated its workspace for the bordered Newton
    matrix of the flat start at R = 16, a = c = 1/512 on 5120 and 10 240 cells
    (INFOG(1) = −9, short by 246 entries: the KSP failed, and with it the continuation
    from zero drive at R = 16, a = 1).  ``DIRECT`` gives MUMPS 100 % more workspace
    than it estimates (ICNTL(14)): the first Newton iteration's solve succeeds."""
    p = SteadySolver(scene(a=1.0, R=16.0, h=0.00625), comm, unknown="w")  # 5120 cells
    try:
        assert p.V.dofmap.index_map.size_global == 5121
        p._reset(0.0)
        p._scale_drive(p.parameters(), 1.0 / 512)
        result = p._newton_solve(0.0, 1e-11, 1)
        assert "linear solver failed" not in result.reason, result.reason
        assert np.all(np.isfinite(p.u.x.array))
    finally:
        p.destroy()
