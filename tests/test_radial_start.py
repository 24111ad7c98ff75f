"""``initial.start = "radial_steady"``: a run that starts from the steady radial state
ψ_s(x) (:class:`fem_drum.stability.SteadySolver`, in the unknown of the run's
formulation) plus noise added in w = artanh ψ, shifted to the exact mean — the start
users of the axial instability want, also where ψ_s is saturated beyond what ψ holds."""

import tomllib

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, SceneError, Time
from fem_drum.stability import SteadySolver
from fem_drum.timestepping import Simulation


def scene(a=0.03, R=4.0, L=None, h=0.25, amplitude=0.0, formulation="auto", mean=0.0):
    return Scene(
        domain=Domain(R=R, L=L, h=h),
        model=Model(a=a, b=0.9, formulation=formulation),
        initial=Initial(mean=mean, amplitude=amplitude, start="radial_steady"),
        time=Time(dt=0.01, t_end=1.0),
    )


def unknown_of(sim):
    x, u = sim.gather(sim.formulation.unknown)
    return np.asarray(x).reshape(u.size, -1), u


@pytest.mark.mpi
@pytest.mark.parametrize("a, mean", [(0.03, 0.0), (0.03, 0.2), (0.5, 0.0)])
def test_1d_start_is_the_steady_state_and_stays(comm, a, mean):
    """In 1D the start is SteadySolver's discrete steady state of the same problem
    (P1, the same cells), so it is the state itself (to its Newton tolerance) and ten
    steps leave it where it is; a = 0.5 is saturated (1 − ψ_s(0) ≈ 1e-9: the entropy
    form, "auto")."""
    sc = scene(a=a, h=0.1, mean=mean)
    sim = Simulation(sc, comm)
    x, u0 = unknown_of(sim)
    ref = SteadySolver(sc, comm)
    state = ref.steady_state()
    xs, us = ref.gather(state.unknown)
    assert ref.unknown == ("w" if sim.formulation.unknown == "w" else "psi")
    ref.destroy()
    np.testing.assert_allclose(x[:, 0], xs, atol=1e-12)
    # the constant shift to the exact mean moves it by Newton's tolerance at most
    assert np.max(np.abs(u0 - us)) < 1e-9
    assert abs(sim.mass() - mean) < 1e-12
    sim.advance(0.1)  # ten steps of 0.01
    assert len(sim.records) == 11
    _, u10 = unknown_of(sim)
    assert np.max(np.abs(np.tanh(u10) - np.tanh(u0)) if a == 0.5 else np.abs(u10 - u0)) < 1e-8
    sim.close()


@pytest.mark.mpi
def test_2d_start_is_the_radial_profile_at_every_y_plus_noise_in_w(comm):
    """2D (R = 4, L = 8): without noise ψ₀(x, y) = ψ_s(x) at every y; with noise the
    perturbation is sech² w_s δ, |δ| ≤ amplitude, the mean exact, and the same on any
    number of ranks (the noise is a function of position, ψ_s computed per rank)."""
    plain = Simulation(scene(L=8.0, h=0.5), comm)
    x, psi = plain.gather("psi")
    plain.close()
    ref = SteadySolver(scene(L=8.0, h=0.5), MPI.COMM_SELF)
    xs, ps = ref.gather(ref.steady_state().psi)
    ref.destroy()
    np.testing.assert_allclose(psi, np.interp(x[:, 0], xs, ps), atol=1e-12)
    noisy = Simulation(scene(L=8.0, h=0.5, amplitude=0.05), comm)
    xn, psin = noisy.gather("psi")
    assert abs(noisy.mass()) < 1e-12
    noisy.close()
    np.testing.assert_allclose(xn, x, atol=1e-12)
    w_s, w_n = np.arctanh(psi), np.arctanh(psin)
    # δ plus the shift to the exact mean (in ψ for the ψ form): the noise's mean, of
    # the order of amplitude/√n for n lattice values, 1/sech² w_s larger in w
    shift = 3 * 0.05 / np.sqrt(psi.size) / np.min(1 - psi**2)
    assert np.max(np.abs(w_n - w_s)) <= 0.05 + shift
    assert np.ptp(w_n - w_s) > 0.05  # and there is noise
    if comm.size > 1:
        alone = Simulation(scene(L=8.0, h=0.5, amplitude=0.05), MPI.COMM_SELF)
        xa, psia = alone.gather("psi")
        alone.close()
        np.testing.assert_allclose(xa, xn, atol=1e-12)
        assert np.max(np.abs(psia - psin)) < 1e-12


@pytest.mark.mpi
def test_2d_saturated_start_is_representable(comm):
    """a = 0.5 (1 − ψ_s(0) ≈ 1e-9) and a = 0.03 at R = 16 in 2D: the start holds the
    saturated core in w (no ψ = ±1), and a step runs from it."""
    for a, R in ((0.5, 4.0), (0.03, 16.0)):
        sim = Simulation(scene(a=a, R=R, L=4.0, h=0.5, amplitude=0.05), comm)
        assert sim.formulation.name == "entropy"
        rec = sim.records[0]
        assert -10.5 < rec.log10_gap < -7.5  # the 1e-9 and 2e-9, to the mesh
        assert abs(sim.mass()) < 1e-12
        sim.advance(0.01)
        assert np.isfinite(sim.records[-1].energy)
        sim.close()


@pytest.mark.mpi
def test_2d_entropy_start_is_steady_on_the_2d_mesh(comm):
    """R = 16, a = 0.03 (entropy form, 1 − ψ_s(0) ≈ 1e-9), 64 × 4 cells: this
    saturating scene lumps the terms without derivatives on triangles, and so does its
    steady solve by default, so the 1D state is the strip's y-independent state to
    Newton's tolerance.  With the consistent mass (``lumped=False``) it is not steady on
    the triangles: it differs from the strip's state by 1.24 in w and 0.045 in ψ at the
    node next to the jump of w, which is why the start is still relaxed on a strip of
    the same cells (its other formulations).  Without noise the start then stays where
    it is, to Newton's tolerance (stol 1e-10 on the increments of w, per step to t = 1).
    """
    sc = scene(R=16.0, L=4.0, h=0.5)
    sim = Simulation(sc, comm)
    assert sim.formulation.name == "entropy"
    x, w0 = sim.gather("w")
    gaps = {}
    for lumped in (None, False):
        ref = SteadySolver(sc, MPI.COMM_SELF, "w", lumped=lumped)
        xs, ws = ref.gather(ref.steady_state().unknown)
        ref.destroy()
        gaps[lumped] = np.max(np.abs(w0 - np.interp(x[:, 0], xs, ws)))
    # the strip relaxes with backward Euler to its stol: each of its ≤ 16 steps within
    # Newton's tolerance (relative to max |w| ≈ 10) of the fixed point
    assert gaps[None] < 16 * 10 * 1e-10
    # why the strip where the mass is consistent: far beyond Newton's resolution
    assert gaps[False] > 1e4 * 1e-10
    sim.advance(1.0)
    _, w1 = sim.gather("w")
    steps = len(sim.records) - 1
    # a fixed point of each step: Newton's first increment (in w) is below its stol
    assert np.max(np.abs(w1 - w0)) < steps * 1e-10
    sim.close()


def test_start_is_validated():
    with pytest.raises(SceneError, match="initial.start"):
        Initial(start="steady")
    with pytest.raises(SceneError, match="initial.start"):
        Initial(start="radial_steady", function=lambda x: 0 * x[0])
    data = tomllib.loads('[domain]\nR = 4.0\nh = 0.5\n[initial]\nstart = "radial_steady"\n')
    assert Scene.from_dict(data).initial.start == "radial_steady"
