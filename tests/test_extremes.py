"""The stress suite: every extreme case of benchmarks/extremes.py, on the FEM solver
and on the FD reference, either holds — finite, strictly inside (−1, 1), mass
conserved, free energy non-increasing — or stops with the specific reason, keeping the
last good state.  The fast cases run in `make test`, all under `make test-extremes`."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import extremes  # noqa: E402

from fem_drum.reference.adapters import static_profile  # noqa: E402
from fem_drum.timestepping import Simulation  # noqa: E402

# ∫ψ is conserved exactly by the discrete equations (v = 1 is a test function); what
# is left is rounding, summed over the steps
MASS_TOL = 1e-12


def marks(case):
    m = [pytest.mark.extreme]
    if case.slow:
        m.append(pytest.mark.slow)
    if case.domain.get("L"):
        m.append(pytest.mark.mpi)
    return m


CASES = [pytest.param(c, id=c.name, marks=marks(c)) for c in extremes.CASES]
# the FD reference is serial NumPy: no `mpi` mark
FD_CASES = [
    pytest.param(c, id=c.name, marks=[pytest.mark.extreme] + ([pytest.mark.slow] if c.slow else []))
    for c in extremes.CASES
    if c.fd
]


@pytest.fixture(scope="module")
def outcomes():
    """FEM outcomes, computed once per case (the physics checks reuse them)."""
    cache = {}

    def get(case, comm):
        if case.name not in cache:
            cache[case.name] = extremes.run_fem(case, comm)
        return cache[case.name]

    return get


def check_held(out, label, mass_tol=MASS_TOL):
    assert out.finite, f"{label}: non-finite values"
    assert out.closest > 0, f"{label}: ψ reached ±1 (1 − |ψ| = {out.closest})"
    assert np.all(np.abs(out.psi) < 1), f"{label}: final ψ outside (−1, 1)"
    assert out.mass_drift <= mass_tol, f"{label}: mass drift {out.mass_drift:.2e}"


def mean_of(out):
    """⟨ψ⟩ of a 1D P1 field from its nodal values (the trapezoidal rule is exact)."""
    x = out.x[:, 0]
    return np.trapezoid(out.psi, x) / (x[-1] - x[0])


@pytest.mark.parametrize("case", CASES)
def test_fem_holds_or_stops_with_the_reason(case, comm, outcomes):
    out = outcomes(case, comm)
    assert out.status == case.expect, f"{case.name}: {out.status}: {out.message}"
    if case.expect == "refused":
        assert re.search(case.because, out.message), out.message
        return
    # held or failed, the state kept is a good one
    check_held(out, case.name)
    # backward Euler's energy law, enforced step by step (a rise is a rejected step)
    assert out.energy_rise <= out.energy_slack, (out.energy_rise, out.energy_slack)
    if case.expect == "failed":
        assert re.search(case.because, out.message), out.message
        assert "closest to ±1" in out.message and out.t < case.scene().time.t_end
    else:
        assert out.t == case.scene().time.t_end


@pytest.mark.parametrize("case", FD_CASES)
def test_fd_reference_holds_or_stops_with_the_reason(case):
    out = extremes.run_fd(case)
    assert out.status == case.fd_expect, f"{case.name}: {out.status}: {out.message}"
    if out.status == "held":
        # explicit steps: the flux form conserves the sum exactly up to one rounding
        # (≤ ε max|ψ|) per step
        check_held(out, case.name + " (FD)", mass_tol=max(MASS_TOL, out.steps * 2.2e-16))
    elif out.status == "failed":
        assert "ψ left (-1, 1)" in out.message
    else:
        assert re.search(case.because, out.message)


# ---------------------------------------------------------------- what the physics says


def first_mode_rate(R, b):
    """Slowest decay rate of the homogeneous state at a = 0: the first Neumann mode
    cos(π(x + R)/2R), σ = −k²(1 − b + k²)."""
    k = np.pi / (2 * R)
    return -(k**2) * (1 - b + k**2)


@pytest.mark.extreme
def test_no_drive_relaxes_at_the_slowest_mode_rate(comm, outcomes):
    case = extremes.BY_NAME["a0"]
    out = outcomes(case, comm)
    sc = case.scene()
    # backward Euler damps a mode of rate σ by 1/(1 − σ Δt) per step (less than the
    # exact e^(σ Δt)); the noise's share of the slowest mode is at most 4/π its amplitude
    sigma = first_mode_rate(sc.domain.R, sc.model.b)
    bound = 4 / np.pi * sc.initial.amplitude * np.prod(1 / (1 - sigma * out.dts))
    # it relaxes to the uniform state at the noise's own mean
    assert np.max(np.abs(out.psi - mean_of(out))) < bound


@pytest.mark.extreme
@pytest.mark.parametrize("name", ["a1e-4", "a0.1", "a-0.03"])
def test_driven_runs_reach_the_static_profile(name, comm, outcomes):
    """The end state (t = 200, many relaxation times) is the BVP's static profile at the
    run's mean, to the P1 error of the mesh: (h/ℓ)² relative with the interface scale
    ℓ ≥ 1/2 here.  a < 0 (with c = a) is the reversed drive: glass-rich centre."""
    case = extremes.BY_NAME[name]
    out = outcomes(case, comm)
    sc = case.scene()
    ref = static_profile(sc.model, sc.domain.surface, mean_of(out))
    x = out.x[:, 0]
    if sc.model.a < 0:
        assert ref(0.0) < 0 and out.psi[np.argmin(np.abs(x))] < 0
    err = np.max(np.abs(out.psi - ref(x)))
    h = sc.domain.h
    assert err <= (2 * h) ** 2 * np.max(np.abs(ref(x))), err


@pytest.mark.extreme
def test_saturation_comes_within_1e_6_of_the_bounds(comm, outcomes):
    """a = 0.5 at R = 4: before the solver stops, ψ is within 1e-6 of ±1 and still
    strictly inside."""
    out = outcomes(extremes.BY_NAME["a0.5"], comm)
    assert 0 < out.closest < 1e-6


@pytest.mark.extreme
def test_spinodal_b_separates_to_the_binodal(comm, outcomes):
    """b = 3: the walls' values approach ±ψ* with artanh ψ* = b ψ* (ψ* = 0.9949)."""
    out = outcomes(extremes.BY_NAME["b3"], comm)
    from scipy.optimize import brentq

    star = brentq(lambda p: np.arctanh(p) - 3.0 * p, 0.5, 1 - 1e-12)
    assert np.max(np.abs(out.psi)) > star - 0.05


@pytest.mark.extreme
def test_huge_fixed_step_lands_on_the_steady_state(comm, outcomes):
    """Backward Euler with Δt = 1e4 is Newton on the steady problem: ten steps end on
    the relaxed state of the same mesh, without a rejected step (taking the Newton
    steps that would cross ±1 in artanh ψ; with the fraction to the boundary alone, 8
    of these steps were rejected)."""
    case = extremes.BY_NAME["dt1e4"]
    out = outcomes(case, comm)
    assert out.rejected == 0
    sim = Simulation(case.scene(), comm)
    sim.relax(tol=1e-12)
    _, psi = sim.gather()
    sim.close()
    assert np.max(np.abs(out.psi - psi)) < 1e-8


@pytest.mark.extreme
@pytest.mark.mpi
@pytest.mark.parametrize("name", ["L2cells", "L4cells"])
def test_short_drums_stay_axially_uniform(name, comm, outcomes):
    """With L far below the band wavelength no axial mode grows: the field becomes
    y-independent (its spread along y decays from the noise amplitude)."""
    out = outcomes(extremes.BY_NAME[name], comm)
    xy, psi = out.x, out.psi
    keys = np.round(xy[:, 0], 9)
    spread = max(np.ptp(psi[keys == k]) for k in np.unique(keys))
    assert spread < 1e-6


@pytest.mark.extreme
def test_saturating_drive_converges_under_refinement(comm, outcomes):
    """a = 0.2: the closest approach to +1 (≈ 1.6e-4, where the BVP solver of the
    reference exceeds its node budget) is mesh-converged: h = 0.1 and 0.05 agree to
    the P1 error, (h/ℓ)² = 4 % relative with ℓ = 1/2."""
    coarse = outcomes(extremes.BY_NAME["a0.2"], comm)
    fine = outcomes(extremes.BY_NAME["a0.2h0.05"], comm)
    assert abs(coarse.closest - fine.closest) <= 0.04 * fine.closest


def _cli(*args):
    """`fem-drum ARGS…` in a subprocess, from the repository (CompletedProcess)."""
    import subprocess

    return subprocess.run(
        [sys.executable, "-m", "fem_drum", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parents[1],
    )


@pytest.mark.extreme
def test_saturating_run_stops_with_the_reason_and_keeps_its_state(tmp_path):
    """`fem-drum run` on the a = 0.5 case in the ψ form (set explicitly: "auto" takes
    the entropy form here): exit 1, the reason on the console, and the last good state
    (inside (−1, 1), before the failure time) in the checkpoint."""
    import json

    scene = tmp_path / "s.toml"
    scene.write_text(
        '[domain]\nR = 4.0\nh = 0.2\n[model]\na = 0.5\nb = 0.9\nformulation = "artanh"\n'
        "[initial]\nseed = 1\n"
        "[time]\ndt = 0.01\nt_end = 5.0\nadaptive = true\n"
    )
    out = tmp_path / "run"
    proc = _cli("run", scene, "-o", out)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "reached ±1 to double precision" in proc.stdout
    state = json.loads((out / "checkpoint.bp" / "state.json").read_text())
    series = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    assert 0 < state["t"] < 5.0 and state["t"] == pytest.approx(series["t"][-1])
    assert series["psi_max"].max() < 1 and series["psi_min"].min() > -1


# ------------------------------------------------- strong segregation (issue 15, item 5)
import strong_segregation as strong  # noqa: E402

# ∫ψ (the residual's quadrature of tanh w) is restored to rounding after every step
STRONG_MASS_TOL = 1e-12
# the entropy form's discrete energy law holds only up to the spatial discretisation
# error (rises measured on under-resolved meshes, e.g. R = 32 at h = 0.1: 4e-6); on the
# meshes of strong.CASES that resolve the interfaces no accepted step raised F beyond
# Newton's resolution |Ω|(1 + max|μ|)·stol (docs/stability.md, "Strong segregation:
# coverage"): the share of the total decrease such a rise may have
STRONG_ENERGY_TOL = 0.0
# R = 64's mesh (h = 0.025) does not resolve the jumps of w ≈ 300 across its
# interfaces: there a step may raise F by what the mesh resolves of F,
# strong.energy_resolution = |F_s(h) − F_s(h/2)| of the steady state
UNDER_RESOLVED = ("R64",)


def strong_params():
    for case in strong.CASES:
        for start in strong.STARTS:
            yield pytest.param(
                case,
                start,
                id=f"{case.name}-{start}",
                marks=[pytest.mark.extreme, pytest.mark.slow],
            )


def check_strong(res, t_end, rise_tol=None):
    """``rise_tol``: the largest rise of F one step may have (absolute); None: the
    resolved meshes' STRONG_ENERGY_TOL (relative to the total decrease)."""
    assert res.status == "ran", res.status
    assert res.t == t_end and res.finite
    assert res.mass_drift <= STRONG_MASS_TOL, res.mass_drift
    assert res.energy_end < res.energy_start
    if rise_tol is None:
        assert res.max_rise_rel <= STRONG_ENERGY_TOL, (res.energy_rises, res.max_rise_rel)
    else:
        largest = res.max_rise_rel * (res.energy_start - res.energy_end)
        assert largest <= rise_tol, (res.energy_rises, largest, rise_tol)


_resolution = {}


def energy_resolution(case, comm):
    """strong.energy_resolution, computed once per case and session."""
    if case.name not in _resolution:
        _resolution[case.name] = strong.energy_resolution(case, comm)
    return _resolution[case.name]


@pytest.mark.parametrize("case, start", list(strong_params()))
def test_strong_segregation_runs_to_2e4(case, start, comm):
    """Each coverage case, from ψ₀ = 0 and from noise, on its mesh: to t = 2·10⁴
    without refusal, ∫ψ conserved, F non-increasing within the discretisation
    tolerance, no NaN.  R64 takes about 40 min a start on one core."""
    rise_tol = energy_resolution(case, comm) if case.name in UNDER_RESOLVED else None
    res, _, _ = strong.run(case, start, strong.T_END, comm=comm)
    check_strong(res, strong.T_END, rise_tol)
    assert res.formulation == "entropy" or case.name == "a0.2"


@pytest.mark.extreme
def test_strong_drive_runs_where_the_psi_form_stopped(comm):
    """The fast subset: a = 0.5, R = 4 from noise, the case the ψ form stops on at
    t ≈ 0.3 (test_saturating_run_stops_with_the_reason_and_keeps_its_state), to
    t = 200 under "auto"."""
    res, _, _ = strong.run(strong.BY_NAME["a0.5"], "noise", 200.0, comm=comm)
    check_strong(res, 200.0)
    assert res.formulation == "entropy" and res.log10_gap < -8


@pytest.mark.extreme
def test_saturating_run_under_auto_exits_0_and_writes_w(tmp_path):
    """The scene of test_saturating_run_stops_with_the_reason_and_keeps_its_state
    without a formulation (the default "auto"): `fem-drum run` exits 0, says it chose
    the entropy form and why, and writes ψ, μ and w."""
    from fem_drum.runfolder import read_fields

    scene = tmp_path / "s.toml"
    scene.write_text(
        "[domain]\nR = 4.0\nh = 0.2\n[model]\na = 0.5\nb = 0.9\n[initial]\nseed = 1\n"
        "[time]\ndt = 0.01\nt_end = 5.0\nadaptive = true\n"
    )
    out = tmp_path / "run"
    proc = _cli("run", scene, "-o", out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "formulation entropy (auto:" in proc.stdout + proc.stderr
    times, _, fields = read_fields(out)
    assert list(fields) == ["psi", "mu", "w"] and times[-1] == 5.0


# the coverage cases whose transient from ψ₀ = 0 ends with one S-rich domain at
# t = 2·10⁴ (docs/stability.md, the coverage table): there it is the steady state
SINGLE_DOMAIN_AT_2E4 = ("a0.2", "a0.5", "a1.0", "b0.5")


@pytest.mark.extreme
@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in strong.CASES if c.name != "R64"], ids=lambda c: c.name)
def test_cli_runs_and_solves_each_coverage_case(case, tmp_path):
    """Issue 15's acceptance through the command line, for each 1D coverage case (R64:
    measured by hand, docs/stability.md): `fem-drum run` exits 0 from ψ₀ = 0 and from
    noise to t = 2·10⁴ and writes ψ, μ and w (ψ = tanh w); `fem-drum stability` exits 0
    and writes the steady state with w_s in profile.csv (ψ_s = tanh w_s).  Where the
    transient ends in one domain, it has landed on that steady state within the step
    controller's absolute tolerance (time.tol = 1e-3)."""
    from fem_drum.runfolder import read_fields

    ends = {}
    for start in strong.STARTS:
        scene = tmp_path / f"{start}.toml"
        scene.write_text(strong.scene(case, start).to_toml())  # the benchmark's scene
        proc = _cli("run", scene, "-o", tmp_path / start)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        times, points, fields = read_fields(tmp_path / start)
        assert list(fields) == ["psi", "mu", "w"] and times[-1] == strong.T_END
        psi, w = fields["psi"][-1], fields["w"][-1]
        assert np.all(np.isfinite(w)) and np.allclose(psi, np.tanh(w), rtol=0, atol=1e-15)
        ends[start] = points[:, 0], w
    proc = _cli("stability", tmp_path / "zero.toml", "-o", tmp_path / "stab")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    prof = np.genfromtxt(tmp_path / "stab" / "profile.csv", delimiter=",", names=True)
    assert "w_s" in prof.dtype.names and np.all(np.isfinite(prof["w_s"]))
    assert np.allclose(prof["psi_s"], np.tanh(prof["w_s"]), rtol=0, atol=1e-15)
    x, w = ends["zero"]
    order = np.argsort(x)
    x, w = x[order], w[order]
    psi_end = np.tanh(w)
    if case.name in SINGLE_DOMAIN_AT_2E4:
        assert strong.domains(psi_end) == 1
        gap = np.max(np.abs(psi_end - np.interp(x, prof["x"], prof["psi_s"])))
        assert gap <= 1e-3, gap


@pytest.mark.extreme
@pytest.mark.slow
def test_bdf2_guard_carries_r64_past_its_failure(comm):
    """R = 64 (a = 0.03, h = 0.025, ψ₀ = 0) under the default preset (BDF2), stepping
    towards t = 0.03: without the guard Newton fails at t ≈ 0.0087 at every Δt (BDF2's
    extrapolation passes ψ = ±1 at a saturating node, docs/performance.md, "Presets");
    with it the run passes t = 0.009 (where it is stopped: the spinodal stage that
    follows takes thousands of steps), some of its steps taken as backward Euler, ∫ψ
    conserved."""
    from fem_drum.timestepping import StepFailure

    class Passed(Exception):
        pass

    def stop_after(sim, record):
        if sim.t > 0.009:
            raise Passed

    for guarded in (False, True):
        sc = strong.scene(strong.BY_NAME["R64"], "zero", t_end=0.03, accuracy="default")
        assert sc.time.scheme == "bdf2"
        sim = Simulation(sc, comm)
        if not guarded:
            sim.scheme.guard = None
            with pytest.raises(StepFailure):
                sim.advance(0.03, callback=stop_after)
            assert 0.008 < sim.t < 0.009
        else:
            with pytest.raises(Passed):
                sim.advance(0.03, callback=stop_after)
            mass = sim.history()["mass"]
            assert sim.scheme.fallbacks > 0
            assert np.max(np.abs(mass - mass[0])) <= STRONG_MASS_TOL
        sim.close()


@pytest.mark.extreme
@pytest.mark.slow  # make test-extremes; make test keeps the harder 2560 × 4 strip below
@pytest.mark.mpi
def test_r32_strip_from_the_radial_state_does_not_crawl(comm):
    """Issue 15's R = 32 2D start, on a strip (1280 × 4 triangles, h_x = 0.05, h_y = 1):
    from the radial steady state plus smooth noise 0.05 in w, backward Euler, to
    t = 100.  With the mobility at the Gauss points single saturated nodes swung by
    hundreds in w and the step fell to 1e-9 by t ≈ 0.1 (docs/stability.md, "The
    R = 32 start"); with the edge means no step may fall below dt_min = 1e-6 (a crawl
    of 1e8 steps to t = 100) and ∫ψ is conserved."""
    from fem_drum.scene import Domain, Initial, Model, Scene, Time

    sc = Scene(
        domain=Domain(R=32.0, L=4.0, nx=1280, ny=4),
        model=Model(a=0.03, b=0.9, formulation="entropy"),
        initial=Initial(
            start="radial_steady", amplitude=0.05, seed=1, noise="smooth", noise_dx=1.0
        ),
        time=Time(dt=0.01, t_end=100.0, adaptive=True, dt_min=1e-6),
    )
    sim = Simulation(sc, comm)
    sim.advance(100.0)
    hist = sim.history()
    assert sim.t == 100.0
    assert np.max(np.abs(hist["mass"] - hist["mass"][0])) <= STRONG_MASS_TOL  # ∫ψ/|Ω|
    _, w = sim.gather("w")
    assert np.all(np.isfinite(w)) and np.abs(w).max() < 60  # the core's |w| ≈ 36
    sim.close()


@pytest.mark.extreme
def test_r32_strip_on_the_finer_mesh_does_not_crawl(comm):
    """The same on 2560 × 4 (h_x = 0.025), where the edge means alone crawled (219
    steps to t = 2.2e-4, Δt = 7.4e-7) while the time term and the μ equation had the
    consistent mass: its inverse made the nodal w zigzag next to the core's jump
    (24.6, 24.9, 23.3, 29.2, then 4.4 at x = 15.575 … 15.675).  Lumped (the
    triangles' default), the start is monotone across the core's edge and no step may
    fall below dt_min = 1e-6.  (40 s.)"""
    from fem_drum.scene import Domain, Initial, Model, Scene, Time

    sc = Scene(
        domain=Domain(R=32.0, L=4.0, nx=2560, ny=4),
        model=Model(a=0.03, b=0.9, formulation="entropy"),
        initial=Initial(
            start="radial_steady", amplitude=0.05, seed=1, noise="smooth", noise_dx=1.0
        ),
        time=Time(dt=1e-4, t_end=100.0, adaptive=True, dt_min=1e-6),
    )
    sim = Simulation(sc, comm)
    X, w = sim.gather("w")
    # the core's right half up to its jump: w_s falls monotonically towards the
    # interface (noise 0.05 in w, smooth over 1: a change below 0.05 per cell)
    row = np.flatnonzero(np.isclose(X[:, 1], 0.0) & (X[:, 0] > 8.0) & (X[:, 0] < 16.0))
    row = row[np.argsort(X[row, 0])]
    core = row[w[row] > 20.0]
    assert np.all(np.diff(w[core]) < 0.05)
    sim.advance(100.0)
    hist = sim.history()
    assert sim.t == 100.0
    assert np.max(np.abs(hist["mass"] - hist["mass"][0])) <= STRONG_MASS_TOL
    sim.close()
