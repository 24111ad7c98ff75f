"""λ₀ with the saturated cores as walls (:mod:`fem_drum.stability.walls`): the closed-form
Pöschl–Teller well at every node placement, agreement with the w pencil where nothing
saturates, and the placement spread on a saturated drum against the w pencil's."""

import math

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import RadialStability
from fem_drum.stability.walls import free_regions, wall_lambda0

B = 0.9
PHASES = (0.0, 0.13, 0.37, 0.5, 0.71, 0.93)  # where the walls fall in their cells


def poschl_teller(alpha: float, L: float, n: int, phase: float):
    """Nodes of spacing L/n shifted by ``phase`` cells, and w = arsech g with
    g = A sin(πx/L) on (0, L) and a core (w = 60) outside: then 1/g² is the
    Pöschl–Teller potential α(α − 1)(π/L)²/sin²(πx/L), whose Dirichlet ground state
    sin^α(πx/L) has the eigenvalue α²π²/L² (s′ = 0)."""
    h = L / n
    x = -L + (np.arange(3 * n + 1) + phase) * h
    amp = (L / math.pi) / math.sqrt(alpha * (alpha - 1))
    inside = (x > 0) & (x < L)
    g = np.where(inside, amp * np.sin(math.pi * np.clip(x, 0, L) / L), 1.0)
    w = np.where(inside, np.log((1 + np.sqrt(1 - g * g)) / g), 60.0)
    return x, w


def no_drive(x, psi):
    return np.zeros_like(x)


def test_poschl_teller_well_at_order_2_whatever_the_placement():
    alpha, L = 2.0, 1.0
    exact = alpha**2 * math.pi**2 / L**2
    errors, spreads = [], []
    for n in (40, 80, 160):
        values = np.array([wall_lambda0(*poschl_teller(alpha, L, n, p), no_drive) for p in PHASES])
        errors.append(np.abs(values - exact).max())
        spreads.append(values.max() - values.min())
    # P1 eigenvalues converge at order 2; on a uniform mesh the leading h² term does not
    # depend on where the walls fall, so the spread over placements is of higher order
    assert np.all(np.log2(np.array(errors[:-1]) / errors[1:]) > 1.8), errors
    assert np.all(np.log2(np.array(spreads[:-1]) / spreads[1:]) > 2.5), spreads


def test_the_contact_is_placed_inside_its_cell():
    # g = A sin(πx/L) is a line through the contact up to its cubic term: the line
    # fitted over 1 … 6 cells misses x_c = 0 (and L) by at most the cubic's share there,
    # (π/L)²(6h)²/6 · 6h relative to the slope
    alpha, L = 2.0, 1.0
    for n in (40, 160):
        h = L / n
        bound = (math.pi / L) ** 2 * (6 * h) ** 3 / 6
        for p in PHASES:
            (region,) = free_regions(*poschl_teller(alpha, L, n, p))
            assert region.wall_left and region.wall_right
            assert abs(region.x[0]) < bound and abs(region.x[-1] - L) < bound


@pytest.mark.mpi
def test_without_saturation_the_walls_agree_with_the_w_pencil(comm):
    # R = 4, a = 0.03: no core saturates (one free region, natural ends); the two are
    # O(h²) discretisations of one operator, so on 80 cells they agree to within the
    # w pencil's own error there, |λ(40) − λ(80)|/3 by Richardson, times 3
    values = {}
    for nx in (40, 80):
        sc = Scene(
            domain=Domain(R=4.0, nx=nx),
            model=Model(a=0.03, b=B, formulation="entropy"),
            initial=Initial(mean=0.0, amplitude=0.0),
        )
        p = RadialStability(sc, comm, unknown="w")
        p.steady_state()
        (region,) = free_regions(*p.gather_unknown())
        assert not (region.wall_left or region.wall_right)
        values[nx] = (p.lambda0(), p.lambda0_walls())
        p.destroy()
    (fem40, _), (fem80, walls80) = values[40], values[80]
    assert abs(fem80 - walls80) < abs(fem40 - fem80)


def _lambda0_pair(R, a, cells, comm, guess=None):
    sc = Scene(
        domain=Domain(R=R, nx=cells),
        model=Model(a=a, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    p = RadialStability(sc, comm, unknown="w")
    xs = p.V.tabulate_dof_coordinates()[:, 0]
    p.steady_state(guess_unknown=None if guess is None else np.interp(xs, *guess))
    out = (p.lambda0(), p.lambda0_walls(), p.gather_unknown())
    p.destroy()
    return out


@pytest.mark.mpi
def test_the_walls_are_the_same_on_every_rank_and_serially(comm):
    # a = 0.5, R = 4: a saturated core (w_s(0) ≈ 10.6).  NumPy on the gathered state:
    # every rank gets the same number, and the serial state gives the serial number
    _, walls, (x, w) = _lambda0_pair(4.0, 0.5, 400, comm)
    assert all(v == walls for v in comm.allgather(walls))
    _, serial, (xs, ws) = _lambda0_pair(4.0, 0.5, 400, MPI.COMM_SELF)
    # the two states agree to Newton's tolerance (increments < 1e-11 max(1, max |w|))
    assert np.allclose(x, xs, rtol=0, atol=1e-12)
    assert np.abs(w - ws).max() < 1e-9 * max(1.0, np.abs(ws).max())
    s_prime = _drive(4.0, 0.5)
    assert wall_lambda0(x, w, s_prime) == walls
    assert wall_lambda0(xs, ws, s_prime) == serial


def _drive(R, a):
    return lambda x, psi: B + a * (R * R - x * x)  # s′ with c = a, half-full drum


@pytest.mark.slow
def test_saturated_drum_spreads_less_over_placements_than_the_w_pencil():
    # R = 32, a = 0.03 on 5120 … 5123 cells (docs/stability.md, "λ₀ with walls"):
    # w pencil +0.091, +0.123, +0.607, +0.195; walls +0.240 … +0.296
    fem, walls, guess = [], [], None
    for cells in range(5120, 5124):
        f, w, guess = _lambda0_pair(32.0, 0.03, cells, MPI.COMM_WORLD, guess)
        fem.append(f)
        walls.append(w)
    assert min(walls) > 0
    assert max(walls) - min(walls) < (max(fem) - min(fem)) / 5


def test_positive_walls_lambda0_settles_the_regime_without_the_pencils_rates(comm):
    # a = 0.5, R = 4 on 400 cells: a saturated core, λ₀ by walls > 0.  The rates of the
    # pencil converge here, and every one is negative, as λ₀ > 0 bounds them
    # (σ(k) ≤ 0 for all k where H + k² > 0): dispersion(rates=False) gives the same
    # regime without an eigen solve of the pencil
    sc = Scene(
        domain=Domain(R=4.0, nx=400),
        model=Model(a=0.5, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    p = RadialStability(sc, comm, unknown="w", lambda0_method="walls")
    try:
        p.steady_state()
        assert p.saturated() and p.lambda0() > 0
        full = p.dispersion(points=6)
        bound = p.dispersion(points=6, rates=False)
    finally:
        p.destroy()
    assert full.regime == bound.regime == "radial only"
    assert np.all(full.sigma < 0) and full.radial_rate <= 1e-9
    assert np.all(np.isnan(bound.sigma)) and math.isnan(bound.radial_rate)
    assert bound.lambda0 == full.lambda0 and bound.k_cut == 0.0


def test_rates_false_is_refused_where_lambda0_is_not_positive(comm):
    # R = 4, a = 0.03: bands (λ₀ < 0), so the regime needs the rates
    sc = Scene(
        domain=Domain(R=4.0, nx=80),
        model=Model(a=0.03, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    p = RadialStability(sc, comm, unknown="w")
    try:
        p.steady_state()
        with pytest.raises(ValueError, match="rates=False needs λ₀ > 0"):
            p.dispersion(points=4, rates=False)
    finally:
        p.destroy()


def test_resolved_point_settles_positive_walls_without_the_rates(comm):
    # the same saturated state as above through resolved_point: walls_rates=False keeps
    # every λ₀ and the regime, and solves no rate of the pencil
    from fem_drum.stability.diagrams import resolved_point

    sc = Scene(
        domain=Domain(R=4.0, h=0.02),
        model=Model(a=0.5, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    kw = dict(tol=0.05, max_cells=800, points=4, placements=1)
    full = resolved_point(sc, 0.5, B, 0.02, comm, **kw)
    bound = resolved_point(sc, 0.5, B, 0.02, comm, walls_rates=False, **kw)
    assert full.method == bound.method == "walls"
    assert bound.lambda0 == full.lambda0 and bound.lambda0_placed == full.lambda0_placed
    assert bound.dispersion.regime == full.dispersion.regime == "radial only"
    assert math.isnan(bound.dispersion.radial_rate) and np.all(np.isnan(bound.dispersion.sigma))
    assert np.all(full.dispersion.sigma < 0)
