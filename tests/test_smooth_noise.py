"""``initial.noise = "smooth"``: a seeded random Fourier series (no wavelength shorter
than ``initial.noise_dx``) through tanh — a function of position only, with nothing
below its wavelength, for starts on meshes finer than the noise (the radial steady
state of issue 15's 2D runs, where the lattice noise's kinks force tiny steps)."""

import numpy as np
import pytest

from fem_drum.scene import Domain, Initial, Model, Scene, SceneError, Time
from fem_drum.scene.noise import SMOOTH_MAX_MODES, smooth_modes, smooth_noise, smooth_series


def grid(R, L, nx, ny):
    x, y = np.meshgrid(np.linspace(-R, R, nx), np.linspace(0.0, L, ny), indexing="ij")
    return np.stack([x.ravel(), y.ravel()])


def test_series_is_band_limited_and_has_the_uniform_mean_square():
    """g's cosine transform on a lattice vanishes (to rounding) beyond the last mode
    m = 4R/λ, and its mean square over the drum is 1/3 up to the trapezoid rule's error
    for a band-limited series sampled far above its band (rounding here)."""
    R, lam, n = 4.0, 2.0, 513
    x = np.linspace(-R, R, n)[None, :]
    g = smooth_series(x, lam, R, seed=7)
    nm, _ = smooth_modes(lam, R)
    # the DCT-I of the samples at x_j = −R + 2Rj/(n−1): cos(mπ j/(n−1))
    j = np.arange(n)
    w = np.ones(n)
    w[[0, -1]] = 0.5
    modes = np.arange(n)
    coef = (np.cos(np.pi * np.outer(modes, j) / (n - 1)) * w) @ g * (2.0 / (n - 1))
    assert np.max(np.abs(coef[nm:])) < 1e-12 * np.max(np.abs(coef))
    assert np.max(np.abs(coef[:nm])) > 0.1  # the band itself is there
    ms = np.sum(w * g * g) / (n - 1)
    assert abs(ms - 1.0 / 3.0) < 1e-12


def test_values_lie_within_one_and_are_the_same_on_any_points():
    """|tanh g| < 1; the field is a function of position (any point set, any order,
    any chunking of the evaluation gives the same values: the MPI layout does not
    matter); periodic in y; even about the walls (zero slope there)."""
    R, L, lam = 3.0, 8.0, 1.0
    X = grid(R, L, 61, 81)
    u = smooth_noise(X, lam, R, seed=3, L=L)
    assert np.all(np.abs(u) < 1.0)
    perm = np.random.default_rng(0).permutation(X.shape[1])
    assert np.array_equal(smooth_noise(X[:, perm], lam, R, 3, L), u[perm])
    lo = X.copy()
    lo[1] = 0.0
    hi = X.copy()
    hi[1] = L
    np.testing.assert_allclose(
        smooth_noise(hi, lam, R, 3, L), smooth_noise(lo, lam, R, 3, L), atol=1e-12
    )
    d = 0.05
    inside = np.stack([np.full(9, -R + d), np.linspace(0, L, 9)])
    outside = np.stack([np.full(9, -R - d), np.linspace(0, L, 9)])
    np.testing.assert_allclose(
        smooth_noise(inside, lam, R, 3, L), smooth_noise(outside, lam, R, 3, L), atol=1e-12
    )
    assert not np.allclose(smooth_noise(X, lam, R, 4, L), u)  # the seed matters


def test_no_kinks_where_the_lattice_noise_has_them():
    """On nodes finer than the noise the smooth noise's second differences Δ²ψ₀/h²
    converge (their error is O(h²): (2πh/λ)²/12 ≈ 5e-4 relative at h = λ/80), while the
    lattice noise's grow as 1/h at its kinks (a slope jump s gives Δ²/h² = s/h at a
    node on the kink): halving h leaves the first within 1 % and doubles the second."""
    dom = Domain(R=4.0, h=0.1)
    lam = 2.0

    def curvature(init, h):
        x = np.arange(-4.0, 4.0 + h / 2, h)[None, :]
        return np.max(np.abs(np.diff(init.evaluate(x, dom), 2))) / h**2

    smooth = Initial(amplitude=0.05, seed=2, noise="smooth", noise_dx=lam)
    lattice = Initial(amplitude=0.05, seed=2, noise="lattice", noise_dx=lam / 2)
    h = lam / 80
    assert abs(curvature(smooth, h / 2) / curvature(smooth, h) - 1) < 0.01
    assert curvature(lattice, h / 2) / curvature(lattice, h) == pytest.approx(2.0, rel=1e-6)


@pytest.mark.mpi
def test_a_run_starts_from_it_at_the_exact_mean(comm):
    """mean + amplitude · tanh g, shifted to the exact mean on the mesh, on any number
    of ranks: ∫ψ₀/|Ω| = mean to rounding, and ψ₀ − mean within ±amplitude (+ the
    shift, of the size of the noise's mean over the drum)."""
    from fem_drum.timestepping import Simulation

    sc = Scene(
        domain=Domain(R=4.0, L=8.0, h=0.25),
        model=Model(a=0.03, b=0.9),
        initial=Initial(mean=0.1, amplitude=0.05, seed=2, noise="smooth", noise_dx=1.0),
        time=Time(dt=0.01, t_end=0.01),
    )
    sim = Simulation(sc, comm)
    assert abs(sim.mass() - 0.1) < 1e-14
    lo, hi = sim.psi_range()
    assert -0.06 < lo - 0.1 and hi - 0.1 < 0.06 and hi - lo > 0.02


def test_bad_keys_are_named():
    with pytest.raises(SceneError, match="initial.noise"):
        Initial(noise="gaussian")
    big = {"domain": {"R": 64.0, "L": 4096.0, "h": 1.0}, "initial": {"noise": "smooth"}}
    with pytest.raises(SceneError, match=rf"initial.noise_dx.*{SMOOTH_MAX_MODES}"):
        Scene.from_dict(big)
    big["initial"]["noise_dx"] = 8.0  # 33 × 513 modes
    assert Scene.from_dict(big).initial.noise == "smooth"
