"""λ₀ with the saturated cores as walls: a second discretisation of
λ₀ = λ_min(f″(ψ_s) − ∂²ₓ), written in δψ, for states whose cores saturate.

Why.  Where a core saturates, the steady profile touches ±1 at a contact point x_c
(1 − |ψ_s| ≈ A (x − x_c)² on the free side, ≈ 2e^{−2W} beyond, W = |w_s| of the core),
so g = sech w_s = √(1 − ψ_s²) falls *linearly* to 0 at x_c, and w_s = artanh ψ_s jumps
from O(1) to W within one cell.  The pencil in w (:class:`RadialStability`, φ = sech² w_s
η) then carries η ~ 1/(x − x_c), which no P1 function represents, and its λ₀ depends on
where x_c falls among the nodes by more than λ₀ itself (docs/stability.md, "Node
placement").  In δψ the same operator is regular: the core is a wall (f″ = cosh² w_s ≥
1e8 there), δψ vanishes linearly at x_c, and on the free side f″ = 1/g² − s′ with
δψ²/g² bounded.

What.  On each *free region* (the nodes where g ≥ ``g_min``), P1 on the nodes of the
radial mesh, with

- a Dirichlet wall at each contact x_c, placed inside its cell by the straight line
  fitted to g at the nodes 1 … 6 cells before it (weighted least squares, iterated: the
  values in the last cell before the jump carry the steady state's own error there);
- the nodes within one cell of x_c given g of that line, and g_h the P1 interpolant of
  g, exactly 0 at x_c, so that φᵢφⱼ/g_h² is bounded in the cell next to the wall;
- the walls of the drum (x = ±X) natural (∂ₓδψ = 0) where a free region reaches them.

∫ δψ′v′ + ∫ (1/g_h² − s′(ψ_h, x)) δψ v = λ ∫ δψ v, ψ_h = ±√(1 − g_h²) with the sign of
w_s, by 4 Gauss points per cell, and λ₀ the smallest eigenvalue over the regions.
Without a saturated core (one region, no contact) this is the ψ-form H with the
nodes' sech w_s interpolated, another O(h²) discretisation of the same operator.

Measured (docs/stability.md, "λ₀ with walls"): the Pöschl–Teller well (closed form)
converges at order 2 and its placement spread at order 3; where nothing saturates it
agrees with the w pencil to the latter's O(h²) error.  On saturated drums, once a free
region has ~100 nodes or more, λ₀ spreads over node placements by 0.02–0.09 where the
w pencil's spreads by 0.06–1.7 on the same meshes.  It does not remove the steady
state's own dependence on placement (whether a contact falls in the first or the second
half of its cell), which λ₀ amplifies: across an interface ~1/√s′ wide λ₀ is a
difference of terms of order s′ ≈ b + c q.
Everything here is NumPy on the gathered nodal values: every rank computes the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

# nodes with sech w_s below this are core (f″ ≥ 1e8 there): the wall's side
G_MIN = 1e-4
# the contact's line is fitted to g at the nodes this many cells before it (hat weights)
FIT_WINDOW = (1.0, 6.0)
# fitting passes (each re-centres the window on the new contact)
FIT_PASSES = 3
# nodes closer than this fraction of a cell to a contact are dropped (no sliver cells)
SLIVER = 1e-3
# Gauss points per cell
GAUSS_POINTS = 4
# a free region with fewer unknowns than this does not resolve its interface
MIN_UNKNOWNS = 4
# regions up to this many nodes are solved densely
DENSE_MAX = 400


def sech(w: np.ndarray) -> np.ndarray:
    """sech w = 2e^{−|w|}/(1 + e^{−2|w|}), without overflow for any w."""
    e = np.exp(-np.abs(np.asarray(w, dtype=float)))
    return 2.0 * e / (1.0 + e * e)


@dataclass
class FreeRegion:
    """One interval of the radius where ψ_s is not saturated: its nodes ``x`` (a
    contact, where it has one, as first or last node), g = sech w_s there (0 at a
    contact), the sign of ψ_s at each node, and which ends are walls (contacts)."""

    x: np.ndarray
    g: np.ndarray
    sign: np.ndarray
    wall_left: bool
    wall_right: bool

    @property
    def contacts(self) -> list[float]:
        out = []
        if self.wall_left:
            out.append(float(self.x[0]))
        if self.wall_right:
            out.append(float(self.x[-1]))
        return out


def _contact(x, g, end: int, side: int):
    """The contact beyond node ``end`` (side +1: towards larger x, −1: smaller): the
    root of the line fitted to g at distances FIT_WINDOW cells before it, hat-weighted
    over the window; (x_c, line coefficients), or None where too few nodes."""
    h = abs(x[end + side] - x[end])
    lo, hi = FIT_WINDOW
    x_c, line = x[end] + side * 0.5 * h, None
    for _ in range(FIT_PASSES):
        d = side * (x_c - x)  # distance from the contact into the free side
        weight = np.clip(np.minimum(d - lo * h, hi * h - d), 0.0, None)
        fit = weight > 0
        if np.count_nonzero(fit) < 2:
            break
        coeffs = np.polyfit(x[fit], g[fit], 1, w=np.sqrt(weight[fit]))
        if coeffs[0] * side >= 0:  # g must fall towards the core
            break
        line = coeffs
        x_c = -coeffs[1] / coeffs[0]
    if line is None:
        return None
    # within two cells of the last free node (the line may place it past the first core
    # node: there the steady state saturates a little early, measured at R = 32, a = 0.1)
    x_c = float(np.clip(x_c, x[end] - 2 * h, x[end] + 2 * h))
    return x_c, line, h


def has_core(x: np.ndarray, w: np.ndarray, g_min: float = G_MIN) -> bool:
    """Whether the state (x, w_s) has a saturated node (sech w_s < ``g_min``)."""
    return bool(np.any(sech(w) < g_min))


def free_regions(x: np.ndarray, w: np.ndarray, g_min: float = G_MIN) -> list[FreeRegion]:
    """The free regions of the state (x, w_s) (sorted nodes), with their contacts."""
    x = np.asarray(x, dtype=float)
    w = np.asarray(w, dtype=float)
    g = sech(w)
    free = g >= g_min
    n = x.size
    regions = []
    i = 0
    while i < n:
        if not free[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and free[j + 1]:
            j += 1
        xs, gs, sg = x[i : j + 1].copy(), g[i : j + 1].copy(), np.sign(w[i : j + 1])
        keep = np.ones(xs.size, dtype=bool)
        left = right = None
        if j < n - 1:
            right = _contact(x, g, j, +1)
        if i > 0:
            left = _contact(x, g, i, -1)
        for found, side in ((right, +1), (left, -1)):
            if found is None:
                continue
            x_c, line, h = found
            near = side * (xs - x_c) > -FIT_WINDOW[0] * h
            gs[near] = np.polyval(line, xs[near])
            keep &= side * (xs - x_c) < -SLIVER * h
        xs, gs, sg = xs[keep], gs[keep], sg[keep]
        if right is not None:
            xs, gs, sg = np.append(xs, right[0]), np.append(gs, 0.0), np.append(sg, sg[-1:])
        if left is not None:
            xs, gs, sg = np.insert(xs, 0, left[0]), np.insert(gs, 0, 0.0), np.insert(sg, 0, sg[:1])
        if xs.size >= 2:
            regions.append(FreeRegion(xs, gs, sg, left is not None, right is not None))
        i = j + 1
    return regions


def _cell_points(region: FreeRegion):
    """The region's cells at :data:`GAUSS_POINTS` Gauss points: (t on [0, 1], the
    weights times the cell length, g_h there), each (cells, points)."""
    t, wq = np.polynomial.legendre.leggauss(GAUSS_POINTS)
    t = 0.5 * (t + 1.0)
    h = np.diff(region.x)
    gq = region.g[:-1, None] * (1 - t) + region.g[1:, None] * t
    return t, 0.5 * h[:, None] * wq[None, :], gq


def _unknowns(region: FreeRegion) -> np.ndarray:
    """The region's nodes that are not walls."""
    keep = np.ones(region.x.size, dtype=bool)
    keep[0] = not region.wall_left
    keep[-1] = not region.wall_right
    return keep


def _p1_mass(x: np.ndarray):
    """The P1 mass matrix on the nodes ``x`` (all of them), CSR."""
    h = np.diff(x)
    mdiag = np.zeros(x.size)
    mdiag[:-1] += h / 3
    mdiag[1:] += h / 3
    return sp.diags([h / 6, mdiag, h / 6], [-1, 0, 1], format="csr")


def _region_matrices(region: FreeRegion, s_prime):
    """(A, M) of the region (walls removed): A = stiffness + ∫ (1/g_h² − s′) φᵢφⱼ."""
    x = region.x
    m = x.size
    t, wts, gq = _cell_points(region)
    h = np.diff(x)  # (m − 1,)
    xq = x[:-1, None] + h[:, None] * t
    sign = np.where(region.sign[:-1, None] != 0, region.sign[:-1, None], 1.0)
    psi = sign * np.sqrt(np.clip(1.0 - gq * gq, 0.0, 1.0))
    V = 1.0 / (gq * gq) - s_prime(xq, psi)
    N0, N1 = 1 - t, t
    diag = np.zeros(m)
    off = np.zeros(m - 1)
    diag[:-1] += 1 / h + (V * N0 * N0 * wts).sum(1)
    diag[1:] += 1 / h + (V * N1 * N1 * wts).sum(1)
    off += -1 / h + (V * N0 * N1 * wts).sum(1)
    keep = _unknowns(region)
    A = sp.diags([off, diag, off], [-1, 0, 1], format="csr")[keep][:, keep]
    M = _p1_mass(x)[keep][:, keep]
    return A, M, float(V.min())


def _smallest(A, M, floor: float) -> float:
    n = A.shape[0]
    if n <= DENSE_MAX:
        return float(
            sla.eigh(A.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 0])[0]
        )
    # λ ≥ min V (Rayleigh quotient), so the eigenvalue nearest a shift below it is the smallest
    value = spla.eigsh(
        A.tocsc(), k=1, M=M.tocsc(), sigma=floor - 1.0, which="LM", return_eigenvectors=False
    )
    return float(value[0])


def wall_lambda0(x, w, s_prime, g_min: float = G_MIN) -> float:
    """λ₀ of the state (x, w_s) with its saturated cores as walls (module docstring).
    ``s_prime(x, ψ)``: ∂s/∂ψ of the drive (NumPy).  NaN where a free region between
    walls has fewer than :data:`MIN_UNKNOWNS` nodes (its interface is not resolved)."""
    regions = free_regions(x, w, g_min)
    if not regions:
        raise ValueError("no free region: the whole radius is saturated")
    values = []
    for region in regions:
        A, M, floor = _region_matrices(region, s_prime)
        if A.shape[0] < MIN_UNKNOWNS:
            return float("nan")
        values.append(_smallest(A, M, floor))
    return min(values)
