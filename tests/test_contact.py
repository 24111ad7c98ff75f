"""The contact-fitted steady state (:mod:`fem_drum.stability.contact`): its order of
convergence, its mass, λ₀ independent of where the finite-element state's nodes fell,
the no-contact case against the w pencil, and the fall-back where a core is soft."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import RadialStability
from fem_drum.stability.contact import (
    CONTACT_TOL,
    ContactSolveError,
    ContactSolver,
    ContactState,
)

B = 0.9


def scene(R: float, a: float, cells: int) -> Scene:
    return Scene(
        domain=Domain(R=R, nx=cells),
        model=Model(a=a, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )


def solved(R, a, cells, comm=MPI.COMM_WORLD):
    """The steady state in w on ``cells`` cells and its contact-fitted λ₀ (auto)."""
    p = RadialStability(scene(R, a, cells), comm, unknown="w", lambda0_method="auto")
    try:
        state = p.steady_state()
        fitted = p.contacts() if p.lambda0_used() == "contacts" else None
        x, w = p.gather_unknown()
        return {
            "x": x,
            "w": w,
            "mu": state.mu,
            "used": p.lambda0_used(),
            "walls": p.lambda0_walls(),
            "fitted": fitted,
            "drive": p.numpy_drive(),
            "interval": p.physics.interval,
        }
    finally:
        p.destroy()


@pytest.fixture(scope="module")
def r8():
    # R = 8, a = 1: cores with w up to 49 (measured: λ₀ = +1.4333 from 1280, 1281 and
    # 2560 cells, where the walls give +1.033, +1.075, +1.409)
    return solved(8.0, 1.0, 1280)


def halvings(r, count, cells_across=32):
    fixed, s_prime = r["drive"]
    solver = ContactSolver(fixed.drive, r["interval"], 0.0)
    width = min(xs[-1] - xs[0] for xs, _ in r["fitted"].state.regions)
    h = width / cells_across
    states = [solver.from_w(r["x"], r["w"], r["mu"], h)]
    for _ in range(count):
        h /= 2
        states.append(solver.refined(states[-1], h))
    return solver, states, s_prime


def orders(values):
    d = np.abs(np.diff(values))
    return np.log2(d[:-1] / d[1:])


def test_mu_converges_at_second_order_on_fitted_meshes(r8):
    # P1 in ψ on meshes that follow the contacts: μ_s at order 2 (R = 16, a = 1:
    # differences 2.3e-5 … 1.6e-8 over 724 … 11 598 cells, ratio 4)
    _, states, _ = halvings(r8, 5)
    assert r8["used"] == "contacts"
    p = orders([s.mu for s in states])
    assert np.all(np.abs(p[-2:] - 2.0) < 0.3), p


def test_fitted_state_keeps_its_mass_and_its_cores(r8):
    solver, states, _ = halvings(r8, 1)
    st = states[-1]
    # the mass row is Newton's last equation: met to rounding of ∫ ψ over |Ω| = 16
    assert abs(solver._mass(st.contacts, [p for _, p in st.regions])) < 1e-12 * 16
    for (x, psi), (left, right) in zip(st.regions, st.walls):
        assert np.all(np.abs(psi[1:-1]) < 1)
        if left:
            assert abs(psi[0]) == 1.0 and x[0] == pytest.approx(st.contacts.min(), abs=10)
        if right:
            assert abs(psi[-1]) == 1.0
    assert st.core_margin > 20


def test_lambda0_does_not_depend_on_the_element_nodes(r8):
    # the same drum from 1281 cells: the contacts fall elsewhere in their cells; the
    # fitted λ₀ is the same to its own tolerance, where the walls' moves by far more
    other = solved(8.0, 1.0, 1281)
    a, b = r8["fitted"].value, other["fitted"].value
    assert r8["fitted"].converged and other["fitted"].converged
    assert abs(a - b) < CONTACT_TOL * max(1.0, abs(a))
    assert abs(r8["walls"] - other["walls"]) > 10 * abs(a - b)


def test_lambda0_of_one_state_converges_at_second_order_on_its_nodes(r8):
    # the eigenproblem alone (walls at the contacts, P1 in δψ): one fine fitted state,
    # λ₀ on every 2^k-th of its nodes; order 2 (R = 16, a = 1: errors 3.9e-2 … 8.9e-6)
    fixed, s_prime = r8["drive"]
    solver = ContactSolver(fixed.drive, r8["interval"], 0.0)
    r = r8["fitted"].state
    first = solver.from_w(
        r8["x"], r8["w"], r8["mu"], (r.regions[0][0][-1] - r.regions[0][0][0]) / 32
    )
    fine = solver.refined(first, cells=[1 << 12] * len(first.regions))
    ref = fine.lambda0(s_prime)
    errors = []
    for step in (64, 32, 16, 8):
        regs = [(x[::step], p[::step]) for x, p in fine.regions]
        sub = ContactState(regs, fine.layout, fine.contacts, fine.signs, fine.mu)
        errors.append(abs(sub.lambda0(s_prime) - ref))
    p = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(p - 2.0) < 0.3), p


def test_without_a_core_it_is_the_psi_problem():
    # R = 4, a = 0.03 saturates nowhere: no contact, one region, P1 in ψ; λ₀ as the
    # w pencil's to the pencil's O(h²) error (−0.1504219 on 320 cells, −0.1504154 by
    # walls; docs/stability.md "λ₀ with walls")
    p = RadialStability(scene(4.0, 0.03, 320), unknown="w", lambda0_method="contacts")
    try:
        p.steady_state()
        fitted = p.contacts()
        pencil = p.lambda0_pencil()
    finally:
        p.destroy()
    assert fitted.state.contacts.size == 0 and math.isinf(fitted.state.core_margin)
    assert fitted.converged
    assert fitted.value == pytest.approx(pencil, abs=2e-5)


def test_axial_rates_without_a_core_are_the_pencils():
    # R = 4, a = 0.03 (bands): the fitted rates (one region, natural ends, P1 on 64
    # cells) against the w pencil's on 320 cells: both O(h²), measured 4.9e-5 relative
    # at k = 0.1 and 6.6e-6 at k = 0.5
    p = RadialStability(scene(4.0, 0.03, 320), unknown="w", lambda0_method="contacts")
    try:
        p.steady_state()
        fitted = p.contacts().state
        _, s_prime = p.numpy_drive()
        pairs = [(p.sigma_max(k), fitted.sigma(k, s_prime)) for k in (0.1, 0.2735, 0.5)]
    finally:
        p.destroy()
    for pencil, fit in pairs:
        assert fit == pytest.approx(pencil, rel=2e-4)
    assert pairs[0][1] > 0 > pairs[2][1]  # the band window's edge lies between
    with pytest.raises(ValueError, match="need k > 0"):
        fitted.sigma(0.0, s_prime)


def test_axial_rates_of_a_saturated_state_settle_under_refinement(r8):
    # R = 8, a = 1: σ(k) < 0 (λ₀ > 0), converging over halvings of the fitted mesh
    # (σ(0.3) = −8.78e-2, −8.55e-2, −8.49e-2, … −8.460e-2 on 32 … 1024 cells); with ν = 0
    # at the contacts instead, a spurious mode made σ(0.3) ∝ h (−3.26, −1.55, −0.79)
    solver, states, s_prime = halvings(r8, 3, cells_across=16)
    k = 0.3
    values = [st.sigma(k, s_prime) for st in states]
    assert all(v < 0 for v in values)
    d = np.abs(np.diff(values))
    assert np.all(d[1:] < 0.6 * d[:-1]), values
    assert abs(values[-1] - values[-2]) < 0.01 * abs(values[-1])


def test_sparse_axial_rates_are_the_dense_ones(r8):
    # shift-invert on the mixed pencil (large regions) against the dense symmetric
    # problem: the same σ to the eigen solvers' tolerance (measured ≤ 1.4e-10 relative)
    _, states, s_prime = halvings(r8, 1, cells_across=16)
    for st in states:
        for k in (0.1, 1.0):
            dense, sparse = st.sigma(k, s_prime), st.sigma(k, s_prime, dense_max=0)
            assert sparse == pytest.approx(dense, rel=1e-8)


def test_long_waves_of_a_saturated_state_keep_each_regions_mass(r8):
    # the cores carry no current: as k → 0, σ/k² tends to each free region's own
    # −∫M / ∫H⁻¹1 (R = 16, a = 1: −0.90151 at k = 0.01 against −0.90147), at O(k²)
    fixed, s_prime = r8["drive"]
    st = r8["fitted"].state
    slope = max(st.long_wave_slopes(s_prime))
    assert slope < 0
    for k in (0.01, 0.02):
        assert st.sigma(k, s_prime) / k**2 == pytest.approx(slope, rel=20 * k**2)


def test_a_soft_core_falls_back_to_walls(comm):
    # R = 4, a = 1: a core, but its w falls below W_MIN = 20 towards its contacts; the
    # fitted state (ψ = ±1 there) does not apply, and auto takes the walls
    p = RadialStability(scene(4.0, 1.0, 320), comm, unknown="w", lambda0_method="auto")
    try:
        p.steady_state()
        assert p.saturated()
        with pytest.raises(ContactSolveError, match="a core's w falls to"):
            p.contacts()
        assert p.lambda0_used() == "walls"
        assert p.lambda0() == p.lambda0_walls()
    finally:
        p.destroy()


@pytest.mark.mpi
def test_the_fitted_lambda0_is_the_same_on_every_rank(comm):
    # on 2 ranks as serially: every rank the same λ₀, and the same from 1281 cells
    out = []
    for cells in (1280, 1281):
        p = RadialStability(scene(8.0, 1.0, cells), comm, unknown="w", lambda0_method="contacts")
        try:
            p.steady_state()
            out.append((p.lambda0(), p.contacts().cells[-1]))
        finally:
            p.destroy()
    values = comm.allgather(out)
    assert all(v == values[0] for v in values)
    (a, _), (b, _) = out
    assert abs(a - b) < CONTACT_TOL * max(1.0, abs(a))


def test_an_unknown_lambda0_method_is_named():
    with pytest.raises(ValueError, match="lambda0_method = 'wall'"):
        RadialStability(scene(4.0, 0.03, 40), lambda0_method="wall")
