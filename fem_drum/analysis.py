"""Post-processing: fields on the structured (x, y) lattice, axial profiles, bands.

"S-rich" means ψ above a ``threshold``: 0 by default — the point holds more S than G
— or, for an unequal mixture (mean ψ ≠ 0), the mean ψ — the point holds more S than
the mixture as a whole, which is what an axial band of S is when S is the majority
(ψ > 0 nearly everywhere) or the minority (ψ < 0 nearly everywhere).  For the
paper's equal mixture the two coincide.  :func:`fem_drum.ensemble.coarsening` uses the
mean (the scene's ``initial.mean``) unless told otherwise.
"""

from __future__ import annotations

import numpy as np


def to_grid(coords: np.ndarray, values: np.ndarray, R: float, L: float, shape=None):
    """Arrange gathered dof values (see Simulation.gather) on the (x, y) lattice.

    Returns (x (nx,), y (ny,), ψ (nx, ny)) with y ∈ [0, L]; R is the surface's radial
    half-width (√(R² − d²) for a drum filled to depth d); dofs of a structured mesh
    land exactly on lattice points.  For an unstructured mesh (or P2) pass ``shape``
    to interpolate linearly onto a lattice of that size.
    """
    xs = np.unique(np.round(coords[:, 0], 9))
    ys = np.unique(np.round(coords[:, 1], 9))
    if shape is None and xs.size * ys.size == values.size:
        ix = np.searchsorted(xs, np.round(coords[:, 0], 9))
        iy = np.searchsorted(ys, np.round(coords[:, 1], 9))
        grid = np.full((xs.size, ys.size), np.nan)
        grid[ix, iy] = values
        return xs, ys, grid
    from scipy.interpolate import griddata

    nx, ny = shape or (max(2, int(np.sqrt(values.size * 2 * R / L))), 0)
    ny = ny or max(2, int(values.size / nx))
    gx, gy = np.linspace(-R, R, nx), np.linspace(0, L, ny)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    grid = griddata(coords[:, :2], values, (X, Y), method="linear")
    return gx, gy, grid


def axial_profile(x: np.ndarray, grid: np.ndarray, x0: float) -> tuple[float, np.ndarray]:
    """ψ(x0, y) along the axis at the lattice line nearest x0; returns (x used, ψ)."""
    i = int(np.argmin(np.abs(x - x0)))
    return float(x[i]), grid[i]


def band_count(profile: np.ndarray, threshold: float = 0.0) -> int:
    """Number of S-rich (ψ > threshold) intervals along a periodic axial profile whose
    last point repeats the first; 0 when the line is all S-rich or all G-rich."""
    s = profile[:-1] > threshold
    if s.all() or not s.any():
        return 0
    return int(np.count_nonzero(s & ~np.roll(s, 1)))


def axial_line(x: np.ndarray, y: np.ndarray, grid: np.ndarray, x0: float) -> np.ndarray:
    """ψ(x0, y) along the axis, linearly interpolated between the lattice columns
    around x0 (exact on a column).  ``grid`` is (nx, ny) as from :func:`to_grid`,
    which gathers the field from every rank first."""
    if not x[0] - 1e-12 <= x0 <= x[-1] + 1e-12:
        raise ValueError(f"x0 = {x0} is outside the drum [{x[0]}, {x[-1]}]")
    i = int(np.clip(np.searchsorted(x, x0) - 1, 0, len(x) - 2))
    w = (x0 - x[i]) / (x[i + 1] - x[i])
    w = float(np.clip(w, 0.0, 1.0))
    return (1 - w) * grid[i] + w * grid[i + 1]


def domain_lengths(
    y: np.ndarray, profile: np.ndarray, L: float, threshold: float = 0.0
) -> np.ndarray:
    """Lengths of the S-rich (ψ > threshold) intervals of a periodic axial profile.

    ``y`` runs over [0, L) or [0, L] (a repeated end point is dropped); domain ends
    are the linearly interpolated crossings of ψ = threshold, and a domain crossing
    y = L ↔ 0 is one domain.  An all-S-rich line gives [L], an all-G-rich line no
    domain.
    """
    y, p = np.asarray(y, float), np.asarray(profile, float) - threshold
    if np.isclose(y[-1] - y[0], L):
        y, p = y[:-1], p[:-1]
    pos = p > 0
    if pos.all():
        return np.array([float(L)])
    if not pos.any():
        return np.array([])
    n = len(p)
    ups, downs = [], []  # zero crossings going up (domain starts) and down (ends)
    for j in range(n):
        k = (j + 1) % n
        if pos[j] != pos[k]:
            y_next = y[k] if k else L + y[0]
            t = p[j] / (p[j] - p[k])
            (ups if pos[k] else downs).append(y[j] + t * (y_next - y[j]))
    ups, downs = np.array(ups), np.array(downs)
    lengths = []
    for start in ups:
        later = downs[downs > start]
        end = later.min() if later.size else downs.min() + L
        lengths.append(end - start)
    return np.array(lengths)


def mean_domain_length(y, profile, L, threshold: float = 0.0) -> float:
    """The paper's L_y(t): the mean length of S-rich (ψ > threshold) domains along one
    axial line."""
    lengths = domain_lengths(y, profile, L, threshold)
    return float(lengths.mean()) if lengths.size else float("nan")


def structure_factor(profile: np.ndarray, L: float):
    """S(k) = |Σ (ψ − ψ̄) e^{−iky}|² / N at k = 2πm/L, m ≥ 1, for a periodic profile
    sampled uniformly on [0, L) (a repeated end point is dropped), and the length
    2π/k₁ from its first moment k₁ = Σ k S / Σ S."""
    p = np.asarray(profile, float)
    if p.size > 2 and np.isclose(p[0], p[-1]) and p.size % 2 == 1:
        p = p[:-1]
    f = np.fft.rfft(p - p.mean())
    S = np.abs(f[1:]) ** 2 / p.size
    k = 2 * np.pi * np.arange(1, f.size) / L
    k1 = float((k * S).sum() / S.sum()) if S.sum() > 0 else float("nan")
    return k, S, 2 * np.pi / k1 if k1 == k1 else float("nan")
