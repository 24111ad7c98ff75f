"""Post-processing: fields on the structured (x, y) lattice, axial profiles, bands."""

from __future__ import annotations

import numpy as np


def to_grid(coords: np.ndarray, values: np.ndarray, R: float, L: float, shape=None):
    """Arrange gathered dof values (see Simulation.gather) on the (x, y) lattice.

    Returns (x (nx,), y (ny,), ψ (nx, ny)) with y ∈ [0, L]; dofs of a structured mesh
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


def band_count(profile: np.ndarray) -> int:
    """Number of S-rich (ψ > 0) intervals along a periodic axial profile whose last
    point repeats the first; 0 when the line is all S-rich or all G-rich."""
    s = profile[:-1] > 0
    if s.all() or not s.any():
        return 0
    return int(np.count_nonzero(s & ~np.roll(s, 1)))
