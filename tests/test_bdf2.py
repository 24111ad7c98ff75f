"""Issue 16: the second-order scheme (``time.scheme = "bdf2"``: variable-step BDF2 with
a backward Euler start, its own error estimate and a PI controller) and μ₀ under the
periodic constraint.

The 1D problem is the issue's (a = 0.03, b = 0.9, R = 4) on h = 0.2 from a smooth
start; errors are against a run on the same mesh with a much smaller step, so they are
time errors only.
"""

import numpy as np
import pytest

R, A, B = 4.0, 0.03, 0.9
# Newton's systems by a redundant LU: deterministic on any rank count (MUMPS is not,
# see tests/test_restart.py)
REDUNDANT_LU = {"ksp_type": "preonly", "pc_type": "redundant", "redundant_pc_type": "lu"}


def smooth(x):
    return 0.05 * np.cos(1.5 * np.pi * (x[0] + R) / R) + 0.03 * np.sin(np.pi * x[0] / R)


def scene_1d(formulation="artanh", h=0.2, t_end=1.0, petsc=None, initial=None, **time):
    from fem_drum.scene import Domain, Initial, Model, Scene, Solver, Time

    time.setdefault("scheme", "bdf2")
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=A, b=B, formulation=formulation),
        initial=initial or Initial(function=smooth),
        time=Time(t_end=t_end, **time),
        # Newton converged far below the time errors measured here
        solver=Solver(stol=1e-13, atol=1e-14, petsc=petsc or {}),
    )


def final_profile(scene, comm, t_end=1.0):
    from fem_drum.timestepping import Simulation

    sim = Simulation(scene, comm)
    sim.advance(t_end)
    _, psi = sim.profile()
    history = sim.history()
    # a smooth problem far from ±1: BDF2's guard never takes a step as backward Euler
    assert getattr(sim.scheme, "fallbacks", 0) == 0
    sim.close()
    return psi, history


# on two ranks the artanh case only (1D steps on two ranks cost mostly MPI latency)
@pytest.mark.parametrize("formulation", [pytest.param("artanh", marks=pytest.mark.mpi), "entropy"])
def test_fixed_step_order_is_two(comm, formulation):
    """Fixed steps Δt = 0.1 … 0.0125 to t = 1: each halving divides the error by ≥ 2^1.9
    (the reference, Δt = 0.1/64, is (1/8)² = 1/64 as wrong as the finest run: it
    moves the observed order by < 0.03).  The entropy form (w = artanh ψ, the
    difference tanh w − tanh wₙ) converges alike."""
    ref, _ = final_profile(scene_1d(formulation, dt=0.1 / 64), comm)
    errors = []
    for k in range(4):
        psi, history = final_profile(scene_1d(formulation, dt=0.1 / 2**k), comm)
        assert len(history["t"]) - 1 == 10 * 2**k
        errors.append(np.max(np.abs(psi - ref)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders >= 1.9), (errors, orders)


@pytest.mark.mpi
@pytest.mark.parametrize("formulation", ["artanh", "log_free", "entropy"])
def test_mass_is_conserved_to_rounding(comm, formulation):
    """a + b·(−1) = … the coefficients of ψ, ψₙ, ψₙ₋₁ sum to zero: ∫ψ stays at its
    initial value to 1e-12, fixed and adaptive (entropy: through the constant shift of
    w after each step, ∫ tanh w being nonlinear in w)."""
    from fem_drum.scene import Initial
    from fem_drum.timestepping import Simulation

    noise = Initial(mean=0.2, amplitude=0.3, seed=5)
    for time in ({"dt": 0.02}, {"dt": 1e-3, "adaptive": True, "tol": 1e-5, "rtol": 0.0}):
        sim = Simulation(scene_1d(formulation, initial=noise, **time), comm)
        sim.advance(1.0)
        mass = sim.history()["mass"]
        assert np.max(np.abs(mass - mass[0])) < 1e-12, (formulation, time)
        sim.close()


def test_adaptive_run_meets_its_tolerance(comm):
    """Adaptive BDF2 (rtol = 0) to t = 1 for tol = 1e-5, 1e-6, 1e-7: every accepted
    step's estimate is below the rejection bound 2·tol; the error at t = 1 is below the
    sum of those bounds (N·2·tol: the local errors of a dissipative problem do not grow);
    and it falls with tol as local-error control of an order-2 method predicts, as
    tol^(2/3) (Δt ∝ tol^(1/3), N ∝ tol^(−1/3)): the observed exponent lies within ±0.2
    of 2/3.  Backward Euler at the same tolerance is further off."""
    # the reference's error, ≈ 2.4e-4 (1e-3/0.1)² = 2.4e-8, is 1.5 % of the smallest
    ref, _ = final_profile(scene_1d(dt=1e-3), comm)
    tols = [1e-5, 1e-6, 1e-7]
    errors = []
    for tol in tols:
        psi, history = final_profile(scene_1d(dt=1e-4, adaptive=True, tol=tol, rtol=0.0), comm)
        steps = len(history["t"]) - 1
        assert np.max(history["err"]) <= 2 * tol
        error = np.max(np.abs(psi - ref))
        assert error <= steps * 2 * tol
        errors.append(error)
    exponents = np.log10(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(exponents - 2 / 3) <= 0.2), (errors, exponents)
    psi_be, _ = final_profile(
        scene_1d(dt=1e-4, adaptive=True, tol=1e-5, rtol=0.0, scheme="backward_euler"), comm
    )
    assert np.max(np.abs(psi_be - ref)) > errors[0]


def test_controller_estimates_the_local_error_of_bdf2():
    """The controller alone, on y′ = λy (exact increments of eᵗ): the Milne estimate of
    a variable-step BDF2 step equals BDF2's local error C Δt³ y‴ to leading order,
    within the O(Δt) relative size of the next term (1.7 % at these steps, asserted
    5 %), for step ratios 0.5, 1 and 2."""
    from fem_drum.timestepping.controller import ControllerSettings, StepController
    from fem_drum.timestepping.schemes import BDF2

    for omega in (0.5, 1.0, 2.0):
        h1 = 0.01
        h0, h2 = omega * h1, 0.01
        ctl = StepController(
            ControllerSettings(dt=h2, dt_min=1e-9, adaptive=True, tol=1.0, order=2)
        )
        t = np.array([0.0, h2, h2 + h1])  # t_{n-2}, t_{n-1}, t_n
        y = np.exp(t)
        ctl.start(None)
        ctl.last_increment = (np.array([y[1] - y[0]]), h2)
        ctl.accepted(np.array([y[2] - y[1]]), h1, 1, 0, False)
        # one BDF2 step of y' = y from t_n with step h0: a y1 − (a + b) y_n + b y_{n−1} = h0 y1
        a, b = BDF2.coefficients(h0 / h1)
        y1 = ((a + b) * y[2] - b * y[1]) / (a - h0)
        exact_local = np.exp(t[2] + h0) - y1  # the exact solution through y_n
        ctl.error_ratio(np.array([y1 - y[2]]), h0)
        c = (1 + omega) ** 2 / (6 * omega * (1 + 2 * omega))
        assert ctl.last_err == pytest.approx(abs(exact_local), rel=0.05), omega
        assert ctl.last_err == pytest.approx(c * h0**3 * np.exp(t[2]), rel=0.05), omega


def test_controller_keeps_bdf2_zero_stable_and_avoids_slivers():
    """No step is more than twice the last (ω < 1 + √2), and a target just beyond one
    step is reached in two equal steps, not a step and a sliver."""
    from fem_drum.timestepping.controller import ControllerSettings, StepController

    ctl = StepController(ControllerSettings(dt=1.0, dt_min=1e-9, adaptive=True, order=2))
    ctl.begin(100.0)
    ctl.last_increment = (np.zeros(1), 0.01)
    step, clipped = ctl.first_try(0.0)
    assert step == pytest.approx(0.02) and clipped
    ctl.last_increment = (np.zeros(1), 1.0)
    ctl.begin(1.5)
    step, _ = ctl.first_try(0.0)
    assert step == pytest.approx(0.75)


def _formulations():
    from fem_drum.formulations import make_formulation
    from fem_drum.physics import Physics
    from fem_drum.scene import Domain, Model

    physics = Physics.from_scene(Model(a=A, b=B), Domain(R=R, h=0.2))
    return make_formulation("artanh", physics), make_formulation("entropy", physics)


def test_guard_refuses_an_extrapolation_past_the_bound():
    """BDF2's ψ* = ψₙ + c(ψₙ − ψₙ₋₁) (c = b/a = ω²/(1 + 2ω) = 1/3 at ω = 1) at the
    node of the R = 64 failure (w from 1.1 to 3.9 in a step, docs/performance.md) lies
    beyond 1, so that step has no admissible solution where the flux is small: the
    guard refuses it, in ψ and in w alike; it accepts the same node moving away from
    the bound, and any step with c = 0 (backward Euler)."""
    from fem_drum.timestepping.schemes import BDF2, extrapolation_admissible

    artanh, entropy = _formulations()
    a, b = BDF2.coefficients(1.0)
    c = b / a
    assert c == pytest.approx(1 / 3)
    w_old, w_new = np.array([1.1]), np.array([3.9])
    assert np.tanh(w_new) + c * (np.tanh(w_new) - np.tanh(w_old)) > 1
    for form in (artanh, entropy):

        def gaps(w, form=form):
            return form.log_gaps(form.unknown_of(np.tanh(w)) if form is artanh else w)

        assert not extrapolation_admissible(gaps(w_new), gaps(w_old), c)
        assert not extrapolation_admissible(gaps(-w_new), gaps(-w_old), c)
        assert extrapolation_admissible(gaps(w_old), gaps(w_new), c)
        assert extrapolation_admissible(gaps(w_new), gaps(w_old), 0.0)


@pytest.mark.parametrize("w", [5.0, 150.0, -150.0])
def test_guard_threshold_in_w(w):
    """For a node moving towards saturation by δ in w (g = 1 − |ψ| ≈ 2e^{−2|w|}), the
    extrapolation stays inside iff (1 + c) gₙ ≥ c gₙ₋₁, i.e.
    δ ≤ ½ ln((1 + c)/c) (ω = 1: ½ ln 4): the entropy form's logarithmic gaps decide
    it on either side of that δ at |w| = 150, where 1 − |ψ| ≈ 1e-130 rounds to 0 in ψ
    (the exact ratio e^{2δ} of the gaps holds there to 1e-13; at |w| = 5 the term
    e^{−2|w|} of g moves the threshold by 5e-5)."""
    from fem_drum.timestepping.schemes import extrapolation_admissible

    _, entropy = _formulations()
    c = 1 / 3
    threshold = 0.5 * np.log((1 + c) / c)
    assert threshold == pytest.approx(0.5 * np.log(4.0))
    sign = np.sign(w)
    for delta, ok in ((threshold - 1e-3, True), (threshold + 1e-3, False)):
        old, new = np.array([w - sign * delta]), np.array([w])
        verdict = extrapolation_admissible(entropy.log_gaps(new), entropy.log_gaps(old), c)
        assert verdict is ok, (w, delta)


def test_log_gaps_of_w_agree_with_those_of_psi():
    """ln(1 ∓ ψ) from w (no rounding) and from ψ = tanh w agree where ψ is representable."""
    artanh, entropy = _formulations()
    w = np.linspace(-8.0, 8.0, 33)  # 1 − |ψ| ≥ 2e-7: ψ carries it to 1e-9 relative
    for from_w, from_psi in zip(entropy.log_gaps(w), artanh.log_gaps(np.tanh(w))):
        assert np.allclose(from_w, from_psi, rtol=1e-8, atol=1e-12)
    assert np.all(np.isfinite(entropy.log_gaps(np.array([-800.0, 800.0]))))


def test_scene_accepts_bdf2_and_refuses_bad_combinations():
    from fem_drum.scene import SceneError, Time

    assert Time(scheme="bdf2", adaptive=True).scheme == "bdf2"
    with pytest.raises(SceneError, match="time.scheme"):
        Time(scheme="bdf3")
    with pytest.raises(SceneError, match="time.accuracy"):
        Time(scheme="theta", accuracy="draft")
    with pytest.raises(SceneError, match="time.adaptive"):
        Time(scheme="theta", adaptive=True)


@pytest.mark.mpi
@pytest.mark.parametrize(
    "formulation,dim,stop",
    [("artanh", 1, 0), ("artanh", 1, 1), ("entropy", 1, 9), ("artanh", 2, 6)],
)
def test_restart_is_bit_for_bit(comm, shared_tmp, formulation, dim, stop):
    """A checkpoint written after ``stop`` adaptive BDF2 steps (0: before the first, the
    controller holding the initial rate; 1: after the backward Euler start; later:
    history ψₙ₋₁ or wₙ₋₁, Δtₙ₋₁, two increments, the PI memory) continues exactly as the
    uninterrupted run: the same steps and the same state, bit for bit."""
    from fem_drum.runfolder import checkpoint as ckpt
    from fem_drum.scene import Domain, Initial, Model, Scene, Solver, Time
    from fem_drum.timestepping import Simulation

    t_end = 0.5
    if dim == 1:
        scene = scene_1d(
            formulation, t_end=t_end, petsc=REDUNDANT_LU, dt=1e-3, adaptive=True, tol=1e-6
        )
    else:
        scene = Scene(
            domain=Domain(R=4.0, L=4.0, h=0.5),
            model=Model(a=0.03, b=0.9),
            initial=Initial(seed=3),
            time=Time(dt=0.01, t_end=t_end, scheme="bdf2", adaptive=True, tol=1e-4),
            solver=Solver(petsc=REDUNDANT_LU),
        )
    folder = shared_tmp / f"ck-{formulation}-{dim}-{stop}"

    def write_at(sim, record):
        if len(sim.records) - 1 == stop:
            ckpt.write_checkpoint(folder, sim, {"rejected": 0})

    sim = Simulation(scene, comm)
    if stop == 0:
        ckpt.write_checkpoint(folder, sim, {"rejected": 0})
    sim.advance(t_end, callback=write_at)
    path, state, _ = ckpt.find_usable_checkpoint(folder, comm)
    assert state["steps"] == stop and state["scheme"] == "bdf2"
    _, state, load = ckpt.read_checkpoint(path, comm, state=state)
    other = Simulation(scene, comm)
    load(other)
    other.advance(t_end)
    assert [r.dt for r in other.records[1:]] == [r.dt for r in sim.records[stop + 1 :]]
    np.testing.assert_array_equal(other.u.x.array, sim.u.x.array)
    sim.close()
    other.close()


# ---------------------------------------------------------------------- μ₀ (Deliver 5)
def periodic_start(x, shift=0.0, L=4.0):
    """A smooth start of period L in y with ∂ψ/∂y ≠ 0 at the seam y = 0."""
    y = x[1] + shift
    return 0.3 * np.sin(2 * np.pi * y / L + 0.4) * np.cos(np.pi * x[0] / 8) + 0.1 * np.cos(
        4 * np.pi * y / L
    )


@pytest.mark.mpi
def test_mu0_has_no_jump_at_the_seam(comm):
    """μ₀ of a start shifted by L/2 in y is μ₀ shifted by L/2 (the structured mesh is
    invariant under that shift, the periodic problem too): so the seam y = 0 is an
    ordinary line of the mesh, to the rounding of the projection's LU.  (Projected
    without the constraint, μ₀ differed there by the missing ∫ ∂ψ₀/∂y w over the seam:
    ≈ 1 here.)"""
    from fem_drum.scene import Domain, Initial, Model, Scene
    from fem_drum.timestepping import Simulation

    L = 4.0
    mus = []
    for shift in (0.0, L / 2):
        scene = Scene(
            domain=Domain(R=4.0, L=L, h=0.5),
            model=Model(a=0.03, b=0.9),
            initial=Initial(function=lambda x, s=shift: periodic_start(x, s, L)),
        )
        sim = Simulation(scene, comm)
        coords, mu = sim.gather("mu")
        sim.close()
        mus.append({(round(c[0], 6), round(c[1] % L, 6)): m for c, m in zip(coords, mu)})
    base, shifted = mus
    diff = [abs(m - base[(x, round((y + L / 2) % L, 6))]) for (x, y), m in shifted.items()]
    scale = max(abs(m) for m in base.values())
    assert scale > 0.1
    assert max(diff) < 1e-10 * scale


@pytest.mark.mpi
def test_bdf2_start_does_not_see_the_seam(comm):
    """The adaptive BDF2 start — a backward Euler step estimated against ψ′(t₀), which
    the consistent μ₀ gives — is the same for the start shifted by L/2: the first step
    sizes and error estimates agree to rounding, so the seam plays no part in them.
    (With μ₀ projected without the constraint, the seam's wrong ψ′(t₀) made the start
    step 40× smaller and the steps regrow from there, doubling each step.)"""
    from fem_drum.scene import Domain, Initial, Model, Scene, Time
    from fem_drum.timestepping import Simulation

    L = 4.0
    runs = []
    for shift in (0.0, L / 2):
        scene = Scene(
            domain=Domain(R=4.0, L=L, h=0.5),
            model=Model(a=0.03, b=0.9),
            initial=Initial(function=lambda x, s=shift: periodic_start(x, s, L)),
            time=Time(dt=1e-3, t_end=1.0, scheme="bdf2", adaptive=True, tol=1e-5, rtol=0.0),
        )
        sim = Simulation(scene, comm)
        sim.advance(1e-4)
        history = sim.history()
        runs.append((history["dt"][1:6], history["err"][1:6], history["rejected"][1:6]))
        sim.close()
    (dt0, err0, rej0), (dt1, err1, rej1) = runs
    np.testing.assert_allclose(dt1, dt0, rtol=1e-8)
    np.testing.assert_allclose(err1, err0, rtol=1e-6)
    assert list(rej0) == list(rej1)
