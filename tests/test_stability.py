"""Linear stability of the radial state: the steady state by Newton, the dispersion
relation σ(k) against closed forms, refinement, mass conservation, the dense spectrum
and the 2D time stepper; the paper's two claims about axial bands."""

import math

import numpy as np
import pytest
from dolfinx import fem
from mpi4py import MPI

from fem_drum.analysis import to_grid
from fem_drum.reference import static as st
from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.stability import RadialStability, critical_drives, phase_diagram
from fem_drum.timestepping import Simulation

R, B = 4.0, 0.9


def problem(comm, a=0.03, b=B, h=0.1, mean=0.0, degree=1, **model):
    scene = Scene(
        domain=Domain(R=R, h=h, degree=degree),
        model=Model(a=a, b=b, **model),
        initial=Initial(mean=mean, amplitude=0.0),
    )
    return RadialStability(scene, comm)


def orders(errors):
    errors = np.asarray(errors)
    return np.log2(errors[:-1] / errors[1:])


@pytest.mark.mpi
@pytest.mark.parametrize("a, mean", [(0.03, 0.0), (0.05, 0.2)])
def test_steady_state_is_the_relaxed_state_and_converges_to_the_bvp(comm, a, mean):
    """Newton on (27)–(28) solves the discrete problem the time stepper relaxes to
    (agreement to the solvers' tolerances) and converges to the BVP at order 2."""
    bvp = st.solve_static(a, B, R, mean=mean, c=a)
    errors, mu_errors = [], []
    for h in (0.2, 0.1, 0.05):
        p = problem(comm, a=a, h=h, mean=mean)
        state = p.steady_state()
        x, psi = p.gather()
        assert abs(np.mean(psi) - mean) < 0.1 * h  # nodal mean ≈ ⟨ψ⟩ (trapezoid)
        errors.append(np.max(np.abs(psi - bvp(x))))
        mu_errors.append(abs(state.mu + bvp.C))  # μ_s = −C of eq. (27)
        if h == 0.1:
            scene = Scene(
                domain=Domain(R=R, h=h),
                model=Model(a=a, b=B),
                initial=Initial(mean=mean, amplitude=0.0),
            )
            sim = Simulation(scene, comm, mesh=p.mesh)
            sim.relax(tol=1e-12)
            xs, relaxed = sim.profile()
            assert np.max(np.abs(relaxed - np.interp(xs, x, psi))) < 1e-9
            sim.close()
        p.destroy()
    assert np.all(np.abs(orders(errors) - 2) < 0.2), errors
    assert np.all(np.abs(orders(mu_errors) - 2) < 0.3), mu_errors


@pytest.mark.mpi
@pytest.mark.parametrize("b", [0.5, 0.9])
def test_no_drive_gives_the_closed_form_below_b_1(comm, b):
    """a = 0, b < 1: ψ_s = 0 and σ_max(k) = −k²(1 − b + k²), the x-uniform mode (P1
    represents it exactly, so the agreement is to the eigensolver tolerance)."""
    p = problem(comm, a=0.0, b=b)
    p.steady_state()
    _, psi = p.gather()
    assert np.max(np.abs(psi)) < 1e-12
    for k in (0.05, 0.2, 0.5, 1.0):
        exact = -(k**2) * (1 - b + k**2)
        assert abs(p.sigma_max(k) - exact) < 1e-9 * max(1.0, abs(exact))
    d = p.dispersion(ks=())
    assert d.regime == "homogeneous" and d.k_cut == 0
    p.destroy()


@pytest.mark.mpi
@pytest.mark.parametrize("b", [1.1, 1.5])
def test_no_drive_above_b_1(comm, b):
    """a = 0, b > 1, mean 0: ψ = 0 is still a static state (f′(0) = 0 without drive);
    the x-uniform mode has the closed form −k²(1 − b + k²) and is in the spectrum, but
    the rightmost rate is the best Neumann mode cos(p_n (x + R)), p_n = nπ/2R:
    max_n −(k² + p_n²)(1 − b + k² + p_n²), up to the P1 error O((p h)²)."""
    h = 0.05
    p = problem(comm, a=0.0, b=b, h=h)
    p.steady_state()
    pn = np.arange(0, 12) * math.pi / (2 * R)
    for k in (0.1, 0.3):
        values = p.rates(k, nev=6)
        uniform = -(k**2) * (1 - b + k**2)
        assert np.min(np.abs(values - uniform)) < 1e-9
        s = k**2 + pn**2
        best = np.max(-s * (1 - b + s))
        n_best = int(np.argmax(-s * (1 - b + s)))
        assert abs(values[0] - best) < (pn[n_best] * h) ** 2 * abs(best) + 1e-12
    p.destroy()


@pytest.mark.mpi
def test_unequal_mixture_without_drive_matches_its_closed_form(comm):
    """mean m ≠ 0, a = 0: ψ_s = m and σ = −(1 − m²) k² (f″(m) + k²), f″ = 1/(1−m²) − b."""
    m = 0.3
    p = problem(comm, a=0.0, mean=m)
    state = p.steady_state()
    assert abs(state.mu - (math.atanh(m) - B * m)) < 1e-10
    for k in (0.1, 0.4):
        exact = -(1 - m * m) * k * k * (1 / (1 - m * m) - B + k * k)
        assert abs(p.sigma_max(k) - exact) < 1e-10
    p.destroy()


@pytest.mark.mpi
@pytest.mark.parametrize("degree, expected", [(1, 2.0), (2, 4.0)])
def test_growth_rate_converges_under_refinement(comm, degree, expected):
    """σ_max(k) at a = 0.03, k = 0.25 (an unstable mode): successive differences fall at
    order 2 for P1 and 4 for P2 (eigenvalues converge at twice the energy-norm rate)."""
    hs = (0.4, 0.2, 0.1, 0.05) if degree == 1 else (0.8, 0.4, 0.2, 0.1)
    values = []
    for h in hs:
        p = problem(comm, h=h, degree=degree)
        values.append(p.sigma_max(0.25))
        p.destroy()
    diffs = np.abs(np.diff(values))
    rates = orders(diffs)
    if comm.rank == 0:
        print(f"\nP{degree} σ(0.25) = {values}, orders {rates}")
    assert values[-1] > 0
    assert abs(rates[-1] - expected) < 0.3, rates


@pytest.mark.mpi
def test_long_waves_only_move_mass(comm):
    """k → 0: σ → 0 (the mode that shifts mass along the axis cannot decay or grow at
    k = 0), with σ/k² → −⟨M_s⟩ dμ_s/dmean; dμ_s/dmean from the bordered Jacobian
    equals the central difference of the steady states at mean ± δ (error O(δ²))."""
    p = problem(comm)
    p.steady_state()
    slope = p.mu_slope()
    delta = 1e-4
    mu = []
    for m in (delta, -delta):
        mu.append(p.steady_state(mean=m).mu)
    assert abs((mu[0] - mu[1]) / (2 * delta) - slope) < 1e-6
    p.steady_state(mean=0.0)
    d = p.dispersion(ks=(0.04, 0.02, 0.01))
    gaps = np.abs(d.sigma / d.k**2 - d.long_wave_slope)
    assert np.all(np.abs(orders(gaps) - 2) < 0.1), gaps  # the next term is O(k²)
    assert gaps[-1] < 1e-3 * abs(d.long_wave_slope)
    # a = 0.03: dμ_s/dmean < 0, so the long waves grow: axial bands
    assert slope < 0 and d.sigma[0] > 0
    p.destroy()


def test_rightmost_rate_is_the_rightmost_of_the_dense_spectrum():
    """The shift M_max max s(F − s) lies above every eigenvalue, so shift-and-invert
    returns the rightmost one: compared with all finite eigenvalues of the assembled
    pencil (dense, serial); λ₀ against the dense symmetric problem."""
    import scipy.linalg as sl

    p = problem(MPI.COMM_SELF, a=0.05, h=0.2)
    p.steady_state()
    lam0 = p.lambda0()  # assembles H
    assert abs(lam0 - sl.eigh(p.Hmat[:, :], p.Mmat[:, :], eigvals_only=True).min()) < 1e-9
    for k in (0.0, 0.1, 0.3, 0.8):
        top = p.rates(k, nev=2)
        w = sl.eig(p.Amat[:, :], p.Bmat[:, :], right=False)
        w = np.sort(w[np.isfinite(w)].real)[::-1]
        assert top[0] <= p._upper_bound(k) * 1.05 + 1e-6 * (1 + k * k)
        assert np.allclose(top, w[:2], rtol=1e-8, atol=1e-11), (k, top, w[:3])
    p.destroy()


@pytest.mark.mpi
def test_band_edge_and_the_sign_of_the_growth(comm):
    """σ(k_c) = 0 at k_c = √(−λ₀), modes grow below it and decay above; across the
    drive, axial growth ⇔ dμ_s/dmean < 0 (the radial state being radially stable)."""
    p = problem(comm)
    d = p.dispersion(ks=())
    kc = d.k_cut
    assert kc > 0 and abs(p.sigma_max(kc)) < 1e-9
    assert p.sigma_max(0.98 * kc) > 0 > p.sigma_max(1.02 * kc)
    assert 0 < d.k_star < kc and d.sigma_star >= p.sigma_max(0.99 * d.k_star)
    assert d.sigma_star >= p.sigma_max(1.01 * d.k_star)
    for a in (0.005, 0.02, 0.06, 0.1):
        p.set_parameters(a=a)
        p.steady_state()
        grows = p.lambda0() < 0
        assert grows == (p.mu_slope() < 0) and p.radial_rate() < 0
        assert grows == (p.sigma_max(0.05) > 0)
    p.destroy()


@pytest.mark.mpi
def test_general_model_terms_enter_the_linearisation(comm):
    """f″ comes from UFL's derivative of the model's f′: with c, d, e ≠ 0 it equals
    1/(1 − ψ²) − b − c q − 2 d q ψ − 3 e q ψ² at the steady state."""
    p = problem(comm, a=0.03, c=0.02, d=0.01, e=0.005)
    p.steady_state()
    x, psi = p.x, p.psi
    q = R**2 - x**2
    hand = 1 / (1 - psi**2) - B - 0.02 * q - 2 * 0.01 * q * psi - 3 * 0.005 * q * psi**2
    diff = fem.form((p.fpp - hand) ** 2 * p.dx)
    norm = fem.form(hand**2 * p.dx)
    err = comm.allreduce(fem.assemble_scalar(diff), op=MPI.SUM)
    ref = comm.allreduce(fem.assemble_scalar(norm), op=MPI.SUM)
    assert err <= 1e-24 * ref
    assert p.dispersion(ks=()).regime in ("radial only", "radial + axial bands")
    p.destroy()


def growth_in_2d(comm, k_index, L, nx, ny, dt, t_end, a=0.03):
    """Run the 2D solver from ψ_s + ε φ(x) cos(k y), k = 2π k_index / L, and fit the
    growth rate of that Fourier mode's projection on φ over t ≥ t_end / 4."""
    k = 2 * math.pi * k_index / L
    dom = Domain(R=R, L=L, nx=nx, ny=ny)
    p = RadialStability(Scene(domain=dom, model=Model(a=a, b=B)), comm)
    p.steady_state()
    sigma, (phi,) = p.rates(k, vectors=True)
    x1, psi_s = p.gather()
    _, shape = p.gather(phi)
    shape = shape / np.max(np.abs(shape))
    p.destroy()
    eps = 1e-4

    def initial(X):
        return np.interp(X[0], x1, psi_s) + eps * np.interp(X[0], x1, shape) * np.cos(k * X[1])

    scene = Scene(
        domain=dom,
        model=Model(a=a, b=B),
        initial=Initial(function=initial),
        time=Time(dt=dt, t_end=t_end),
    )
    sim = Simulation(scene, comm)
    times, amps = [], []
    steps = round(t_end / dt)
    for j in range(0, steps + 1, 5):
        if j:
            sim.advance(j * dt)
        coords, values = sim.gather()
        xg, _, grid = to_grid(coords, values, R, L)
        coef = 2 * np.fft.rfft(grid[:, :-1], axis=1)[:, k_index].real / (grid.shape[1] - 1)
        w = np.interp(xg, x1, shape)
        times.append(sim.t)
        amps.append(np.sum(coef * w) / np.sum(w * w))
    sim.close()
    times, amps = np.array(times), np.abs(amps)
    fit = times >= t_end / 4
    measured = np.polyfit(times[fit], np.log(amps[fit]), 1)[0]
    return float(sigma[0]), float(measured), amps


@pytest.mark.parametrize(
    "k_index, dt, t_end",
    [(1, 1.0, 300.0), (2, 0.25, 100.0)],
    ids=["unstable k=0.26", "stable k=0.52"],
)
def test_2d_solver_grows_at_the_computed_rate(comm, k_index, dt, t_end):
    """Fig. 4 parameters, L = 24: mode 1 (k = 0.26 < k_c = 0.39) grows, mode 2 decays,
    each at σ(k) within 2 %.  Budget: backward Euler changes the rate by ≈ σΔt/2
    (0.3 %, 0.4 %), P1 in y shifts k² by ≈ (k h_y)²/12 (h_y = 0.25: < 0.2 %), the
    2D triangles vs the 1D mesh O(h²); ε = 1e-4 keeps the run linear (amplitude
    ≤ 6e-4).  Serial only: the 2D solver's rank independence is tested in
    test_axial.py, and two ranks on two shared cores make this run ~10x slower."""
    sigma, measured, amps = growth_in_2d(comm, k_index, 24.0, 16, 96, dt, t_end)
    if comm.rank == 0:
        print(f"\nσ = {sigma:.6g}, measured {measured:.6g}, rel {measured / sigma - 1:+.2%}")
    assert (sigma > 0) == (k_index == 1)
    assert amps.max() < 1e-3
    assert abs(measured / sigma - 1) < 0.02


@pytest.mark.mpi
def test_lumped_pencil_is_the_2d_lumped_runs_own_rate(comm):
    """R = 16, a = 0.03 on 64 × 8 cells (L = 4): this scene saturates, so its 2D time
    stepper lumps the mass, and so do its steady state and pencil by default.  On the
    mesh of right triangles the 2D operator about the y-independent state is then the
    1D pencil times the three-point difference in y, so backward Euler steps of the 2D
    run from w_s + ε η cos(k y) decay per step by exactly 1/(1 − σ Δt) with σ the
    pencil's at k_h = 2 sin(k h_y/2)/h_y.  Budget: the mode's own nonlinear correction
    is O(ε²) = 1e-6 (the quadratic terms feed modes 0 and 2k, not k) and Newton's stol
    1e-10 on increments of w (max |w| ≈ 10) against a change of the mode of
    ε|σ|Δt/(1 + |σ|Δt) = 5e-4 per step is 2e-6: 1e-5.  Measured 3e-8.  The consistent
    pencil (110 % off here, on a mesh that does not resolve σ) and k instead of k_h
    (5 %) lie far outside it: the identity is the lumped pencil's."""
    from fem_drum.stability import axial_wavenumber, periodic_modes

    R16, L, nx, ny, dt, eps = 16.0, 4.0, 64, 8, 0.5, 1e-3
    k = 2 * math.pi / L
    k_h = axial_wavenumber(k, L / ny)
    scene = Scene(
        domain=Domain(R=R16, L=L, nx=nx, ny=ny),
        model=Model(a=0.03, b=B),
        initial=Initial(mean=0.0, amplitude=0.0, start="radial_steady"),
        time=Time(dt=dt, t_end=10 * dt, adaptive=False, scheme="backward_euler"),
    )
    rates = {}
    for lumped in (None, False):
        p = RadialStability(scene, MPI.COMM_SELF, lumped=lumped)
        assert p.lumped == (lumped is None)
        p.steady_state()
        sigma, (eta,) = p.rates(k_h, vectors=True)
        rates[lumped] = float(sigma[0])
        if lumped is None:
            rates["k"] = p.sigma_max(k)
            # `fem-drum stability`'s table of the periodic modes: the run's k_h too
            modes = periodic_modes(p, L, 0.0)
            assert modes["k_h"][0] == pytest.approx(k_h, rel=1e-14)
            assert modes["sigma"][0] == pytest.approx(rates[None], rel=1e-8)
            xs, ws = p.gather(p.u)
            _, shape = p.gather(eta)
            shape = shape / np.max(np.abs(shape))
        p.destroy()
    sim = Simulation(scene, comm)
    assert sim.formulation.name == "entropy" and sim.formulation.lumped

    def mode():
        coords, values = sim.gather("w")
        xg, _, grid = to_grid(coords, values, R16, L)
        coef = 2 * np.fft.rfft(grid[:, :-1], axis=1)[:, 1].real / (grid.shape[1] - 1)
        weight = np.interp(xg, xs, shape)
        return np.sum(coef * weight) / np.sum(weight * weight)

    sim.set_initial_unknown(
        lambda X: np.interp(X[0], xs, ws) + eps * np.interp(X[0], xs, shape) * np.cos(k * X[1]),
        mean=0.0,
    )
    amps = [mode()]
    for j in range(1, 6):
        sim.advance(j * dt)
        amps.append(mode())
    sim.close()
    amps = np.array(amps)
    measured = (1 - amps[:-1] / amps[1:]) / dt  # backward Euler: a_{n+1} = a_n/(1 − σΔt)
    sigma = rates[None]
    if comm.rank == 0:
        print(f"\nσ(k_h) = {sigma:.9g}, per step {measured}, consistent {rates[False]:.6g}")
    assert sigma < 0
    assert np.max(np.abs(measured / sigma - 1)) < 1e-5
    assert abs(rates[False] / sigma - 1) > 100 * 1e-5
    assert abs(rates["k"] / sigma - 1) > 100 * 1e-5


def test_stability_table_names_k_h_only_where_it_lists_the_periodic_modes():
    """`fem-drum stability` on a lumped pencil: the table says the mass is lumped, and
    that the periodic modes are taken at k_h only when it lists them (a periodic drum
    with bands), each row's σ the pencil's at that k_h."""
    from fem_drum.stability import axial_wavenumber
    from fem_drum.stability.summary import report

    L, ny = 8.0, 8
    scene = Scene(
        domain=Domain(R=R, L=L, nx=40, ny=ny),
        model=Model(a=0.03, b=B),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    p = RadialStability(scene, MPI.COMM_SELF, unknown="w", lumped=True)
    p.steady_state()
    d = p.dispersion(points=4)
    assert d.k_cut > 0  # bands at R = 4, a = 0.03
    with_modes, without = report(p, d, L), report(p, d, None)
    mass = [line for line in with_modes if line.startswith("mass")]
    assert len(mass) == 1 and "k_h" in mass[0]
    assert [line for line in without if line.startswith("mass")] == [mass[0].split(";")[0]]
    assert not any("k_h" in line for line in without)
    head = with_modes.index("   n          k        k_h      σ(k_h)")
    n, k, kh, sigma = with_modes[head + 1].split()
    assert float(kh) == pytest.approx(axial_wavenumber(float(k), L / ny), rel=1e-5)
    k_1 = axial_wavenumber(2 * math.pi / L, L / ny)
    assert int(n) == 1 and float(sigma) == pytest.approx(p.sigma_max(k_1), rel=1e-5)
    p.destroy()


@pytest.mark.mpi
def test_papers_claims_and_the_critical_drives(comm):
    """The paper: a = 0.03, b = 0.9, R = 4 forms axial bands; a = 0.1 stays radial only.
    The band window in a is bounded by two critical drives; they converge under
    refinement (h = 0.1 vs 0.05 at O(h²))."""
    p = problem(comm, a=0.03)
    assert p.dispersion(ks=()).regime == "radial + axial bands"
    p.set_parameters(a=0.1)
    assert p.dispersion(ks=()).regime == "radial only"
    p.destroy()
    roots = []
    for h in (0.1, 0.05):
        scene = Scene(domain=Domain(R=R, h=h), model=Model(a=0.03, b=B))
        roots.append(critical_drives(scene, B, np.linspace(0.0, 0.15, 16), comm))
    if comm.rank == 0:
        print(f"\na_c(b = 0.9, R = 4) at h = 0.1, 0.05: {roots}")
    assert len(roots[0]) == len(roots[1]) == 2
    lo, hi = roots[1]
    assert lo < 0.03 < hi < 0.1
    assert np.allclose(roots[0], roots[1], rtol=0.02)


def test_papers_necessary_condition_holds_and_is_not_sufficient():
    """Every point with growing axial modes has b + a q − 1/(1 − ψ_s²) > 0 somewhere;
    some points satisfy that and are still radial only."""
    scene = Scene(domain=Domain(R=R, h=0.2), model=Model(a=0.03, b=B))
    pd = phase_diagram(scene, np.linspace(0.01, 0.12, 6), [0.7, 0.9], MPI.COMM_SELF, points=6)
    unstable = pd.k_cut > 0
    assert unstable.any() and (~unstable).any()
    assert np.all(pd.condition[unstable] > 0)
    assert np.any(pd.condition[~unstable] > 0)
    assert np.all(np.isfinite(pd.wavelength[unstable]))
    assert np.all(np.isnan(pd.sigma_star[~unstable]))


@pytest.mark.mpi
def test_the_radial_rate_finds_the_exchange_mode_of_a_saturated_core(comm):
    """R = 16, a = 0.03: the core (w_s = 10.4) lets the two halves exchange mass only
    through a mobility of 1e-8, so the exchange mode (antisymmetric, ∫φ = 0) has a rate
    within LAMBDA_TOL of the mass mode's 0, and SLEPc returns two mixtures of them.  The
    radial rate is that mode's, about 0 — not the next one, −4.7e-2 at the walls, which
    is what was reported while only single vectors were tested for ∫φ = 0."""
    from fem_drum.stability.spectrum import LAMBDA_TOL

    scene = Scene(
        domain=Domain(R=16.0, h=0.05),
        model=Model(a=0.03, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    p = RadialStability(scene, comm)
    p.steady_state()
    rate, phi = p._radial_mode()
    total, size = p._mass_of(phi)
    assert abs(rate) < LAMBDA_TOL and abs(total) < 1e-6 * size
    x, values = p.gather(phi)
    # antisymmetric about the centre, to the eigen solve's accuracy
    odd = values + np.interp(-x, x, values)
    assert np.max(np.abs(odd)) < 1e-6 * np.max(np.abs(values))
    p.destroy()
