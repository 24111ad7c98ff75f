"""The initial noise, a function of position only, so that any mesh or MPI layout
samples the same field:

- :func:`lattice_noise` — a seeded counter-based hash on a lattice, interpolated
  (multi)linearly (``initial.noise = "lattice"``, the default);
- :func:`smooth_noise` — a seeded random Fourier series with no wavelength shorter
  than a given one (``initial.noise = "smooth"``): no kinks, so a mesh finer than the
  noise's length scale does not see grid-scale structure relax at grid-scale rates."""

from __future__ import annotations

import numpy as np

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    z = (z + np.uint64(0x9E3779B97F4A7C15)) & _M64
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
    return z ^ (z >> np.uint64(31))


def lattice_uniform(indices: list[np.ndarray], seed: int) -> np.ndarray:
    """Uniform [0, 1) values, one per integer lattice point, from a seeded hash."""
    with np.errstate(over="ignore"):
        z = _splitmix64(np.full(np.shape(indices[0]), seed, dtype=np.uint64))
        for idx in indices:
            z = _splitmix64(z ^ np.asarray(idx, dtype=np.int64).astype(np.uint64))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def lattice_noise(
    x: np.ndarray, dx: float, R: float, seed: int, L: float | None = None
) -> np.ndarray:
    """Lattice values at spacing dx anchored at (−R, 0), multilinearly interpolated
    (R: the radial half-width of the surface).

    At lattice points the value is exactly uniform on [0, 1); between them it is the
    (bi)linear interpolant, so any mesh or rank layout samples the same field.  With an
    axial length ``L`` the lattice is periodic in y (spacing L / round(L / dx)).
    """
    x = np.asarray(x, dtype=float)
    gdim = 1 if L is None else 2
    s = [(x[0] + R) / dx]
    if gdim == 2:
        ny = max(1, round(L / dx))
        s.append(x[1] / (L / ny))
    base = [np.floor(si + 1e-9).astype(np.int64) for si in s]
    frac = [np.clip(si - bi, 0.0, 1.0) for si, bi in zip(s, base)]
    out = np.zeros(x.shape[1])
    for corner in np.ndindex(*(2,) * gdim):
        weight = np.ones(x.shape[1])
        idx = []
        for k, ck in enumerate(corner):
            weight *= frac[k] if ck else 1.0 - frac[k]
            idx.append(base[k] + ck if k == 0 else (base[k] + ck) % ny)
        out += weight * lattice_uniform(idx, seed)
    return out


# the largest number of Fourier coefficients smooth_noise draws (radial × axial modes)
SMOOTH_MAX_MODES = 2**16
_CHUNK = 8192  # points evaluated at once (memory: _CHUNK × axial modes)


def smooth_modes(wavelength: float, R: float, L: float | None = None) -> tuple[int, int]:
    """(radial, axial) mode counts of :func:`smooth_noise`: cosines cos(mπ(x + R)/2R),
    m = 0 … ⌊4R/λ⌋ (wavelength 4R/m ≥ λ), and axial harmonics n = 0 … ⌊L/λ⌋."""
    m = int(np.floor(4.0 * R / wavelength + 1e-9)) + 1
    n = 1 if L is None else int(np.floor(L / wavelength + 1e-9)) + 1
    return m, n


def smooth_series(
    x: np.ndarray, wavelength: float, R: float, seed: int, L: float | None = None
) -> np.ndarray:
    """The random Fourier series g behind :func:`smooth_noise` at points ``x``:

        g(x, y) = s Σ_m Σ_n cos(mπ(x + R)/2R) (c_mn cos(2πny/L) + d_mn sin(2πny/L))

    over the modes of :func:`smooth_modes` (no wavelength shorter than ``wavelength``),
    c, d uniform in (−1, 1) from NumPy's generator seeded with ``seed`` (d_m0 = 0), s
    such that the mean square of g over the drum is 1/3, that of uniform noise on
    (−1, 1).  The radial cosines have zero slope at the walls x = ±R; g is periodic in
    y.  The coefficients depend on the seed and the modes only, not on the points."""
    x = np.asarray(x, dtype=float)
    nm, nn = smooth_modes(wavelength, R, L)
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1.0, 1.0, (nm, nn))
    d = rng.uniform(-1.0, 1.0, (nm, nn))
    d[:, 0] = 0.0
    # mean square over the drum of cos(mπ…)·cos(2πn…): 1 for m = n = 0, ½ for one of
    # them 0, ¼ otherwise (the products are orthogonal)
    wm = np.where(np.arange(nm) == 0, 1.0, 0.5)[:, None]
    wn = np.where(np.arange(nn) == 0, 1.0, 0.5)[None, :]
    scale = 1.0 / np.sqrt(3.0 * float((wm * wn * (c * c + d * d)).sum()))
    m = np.pi * np.arange(nm) / (2.0 * R)
    out = np.empty(x.shape[1])
    for lo in range(0, x.shape[1], _CHUNK):
        part = x[:, lo : lo + _CHUNK]
        bx = np.cos(np.outer(part[0] + R, m))
        if L is None:
            g = bx @ c[:, 0]
        else:
            ky = np.outer(part[1], 2.0 * np.pi * np.arange(nn) / L)
            g = ((bx @ c) * np.cos(ky) + (bx @ d) * np.sin(ky)).sum(axis=1)
        out[lo : lo + part.shape[1]] = scale * g
    return out


def smooth_noise(
    x: np.ndarray, wavelength: float, R: float, seed: int, L: float | None = None
) -> np.ndarray:
    """Smooth noise in (−1, 1): tanh g, g the band-limited series of
    :func:`smooth_series`.  tanh keeps the values inside (−1, 1) (g itself reaches
    about ±2 where several modes add up) and, being analytic, keeps them smooth; it
    adds odd harmonics (g³ has three times g's band), so the noise is smooth rather
    than strictly band-limited."""
    return np.tanh(smooth_series(x, wavelength, R, seed, L))
