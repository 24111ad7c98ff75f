"""The saturated steady state with its contacts placed: a contact-fitted discretisation.

Why.  Where a core saturates (|w_s| in the hundreds or thousands: a = 1, R = 16 … 64),
w_s = artanh ψ_s rises from O(1) to the core's value W(x) = ±μ_s + s(±1, x) within a
layer about e^{−W} wide at a contact point x_c; on the free side 1 − |ψ_s| ≈ A (x −
x_c)² with A ≈ W(x_c)/2.  The P1 steady state in w carries that jump inside one cell,
so its contact can only sit near a node: where x_c falls in its cell moves μ_s by
~1e-2 and λ₀ (walls) by 0.07 at R = 16, a = 1 on 40 960 cells, and by more than λ₀ at
R = 64 (docs/stability.md, "Node placement", "λ₀ with walls").  Here the contacts are
unknowns and the mesh follows them.

What.  To within e^{−W} the core is ψ = ±1 exactly, and the state is an obstacle-type
free-boundary problem for ψ alone: on each free region (between two contacts, or a
contact and a drum wall) P1 in ψ on a uniform mesh of the region,

    ∫ ψ′v′ + ∫ (artanh ψ − s(ψ, x) − μ_s) v = 0   for every node v of the region,

ψ = ±1 (the core's sign) at each contact, natural at the drum walls.  The equation of a
contact node (its test function restricted to the free side: the reaction, ψ′(x_c)) is
the equation that places x_c, so that ψ is C¹ there as the w-state is; the mass
constraint ∫_free ψ + Σ_cores ±|core| = mean |Ω| gives μ_s.  In the cell next to a
contact 1 − |ψ| is the parabola through the contact and the free node (as the state
is), so that artanh ψ's logarithm gets its weight there.  Newton on (ψ at the free
nodes, x_c, μ_s), with the derivatives in x_c by complex step (the region's nodes move
with its contacts) and a fraction-to-the-boundary step in ψ.  NumPy/SciPy on arrays
that every rank holds: every rank computes the same.

Validity.  The core's w is W(x) = μ_s + s(±1, x) with the core's sign; it must stay far
above 1 across every core (``W_MIN``): the neglected 1 − |ψ| there is 2e^{−2W}, and the
contact's layer ~e^{−W} wide.  :attr:`ContactState.core_margin` reports min W.

λ₀ of this state (:meth:`ContactState.lambda0`) is the walls' discretisation
(:mod:`fem_drum.stability.walls`) on the fitted nodes, g = √(1 − ψ²) at each node and 0
at the contacts, where they are: no line fit and no dependence on node placement.
Its axial rates (:meth:`ContactState.sigma`) are the free regions' (the cores carry no
current; each region keeps its mass, :meth:`ContactState.long_wave_slopes`).  Measured
in docs/stability.md, "Contacts placed" and "Axial rates of the fitted state".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fem_drum.stability.walls import (
    FreeRegion,
    _cell_points,
    _p1_mass,
    _region_matrices,
    _smallest,
    _unknowns,
    free_regions,
)

# Gauss points per cell (artanh ψ has a log singularity at a contact, integrable)
GAUSS_POINTS = 6
# the cores' w must stay above this (1 − |ψ| ≤ 2e^{−2W} = 8e-18 there)
W_MIN = 20.0
# a Newton step moves no contact by more than this many of its region's cells
CONTACT_STEP = 2.0
# a step keeps 1 − |ψ| ≥ this fraction of its value at each free node
TO_THE_BOUNDARY = 0.1
# free regions up to this many nodes get their axial rates (ContactState.sigma) densely,
# larger ones by shift-invert
SIGMA_DENSE_MAX = 1500
# the complex step
_EPS = 1e-30


class ContactSolveError(RuntimeError):
    """Newton on the contact-fitted state did not converge."""


@dataclass
class ContactState:
    """A steady state with placed contacts: the free regions' nodes and ψ, the
    contacts (x_c and the sign of the core beyond each), μ_s."""

    regions: list[tuple[np.ndarray, np.ndarray]]
    # each region's (left, right): the index of the contact at that end, None at a wall
    layout: list
    contacts: np.ndarray
    signs: np.ndarray
    mu: float
    iterations: int = 0
    core_margin: float = float("nan")
    history: list = field(default_factory=list)

    @property
    def walls(self) -> list[tuple[bool, bool]]:
        """Whether each region's (left, right) end is a contact."""
        return [(left is not None, right is not None) for left, right in self.layout]

    @property
    def cells(self) -> int:
        return sum(x.size - 1 for x, _ in self.regions)

    def free_regions(self) -> list[FreeRegion]:
        out = []
        for (x, psi), (left, right) in zip(self.regions, self.walls):
            g = np.sqrt(np.clip((1.0 - psi) * (1.0 + psi), 0.0, None))
            if left:
                g[0] = 0.0
            if right:
                g[-1] = 0.0
            sign = np.where(psi >= 0, 1.0, -1.0)
            out.append(FreeRegion(x.copy(), g, sign, left, right))
        return out

    def lambda0(self, s_prime) -> float:
        """λ₀ with the cores as walls at the placed contacts (``s_prime(x, ψ)`` =
        ∂s/∂ψ, NumPy)."""
        values = []
        for region in self.free_regions():
            A, M, floor = _region_matrices(region, s_prime)
            values.append(_smallest(A, M, floor))
        return min(values)

    def long_wave_slopes(self, s_prime) -> list[float]:
        """lim σ/k² as k → 0 on each free region: −∫ M / ∫ H⁻¹1 (walls at the contacts).
        The cores carry no current, so each region keeps its own mass: ν tends to a
        constant on it, φ to H⁻¹ of it (the whole drum's −⟨M⟩ dμ_s/d(mean) does not
        apply)."""
        out = []
        for region in self.free_regions():
            A, M0, _ = _region_matrices(region, s_prime)
            one = np.ones(A.shape[0])
            u = spla.spsolve(A.tocsc(), M0 @ one)
            _, wts, gq = _cell_points(region)
            mobility = float((gq * gq * wts).sum())  # ∫ M
            out.append(-mobility / float(one @ (M0 @ u)))
        return out

    def sigma(self, k: float, s_prime, dense_max: int | None = None) -> float:
        """σ_max(k) of the axial mode e^{iky} about this state, k > 0, on each free region
        (the cores have no mobility, the contacts are walls for δψ):

            σ ∫ φ v = −∫ M ν′v′ − k² ∫ M ν v      for every v in V,
            ∫ ν z = ∫ φ′z′ + ∫ (f″ + k²) φ z       for every z in V₀,

        M = g_h² = 1 − ψ_s², φ in V₀ (P1, 0 at the contacts), ν in V (P1, free at the
        contacts too: there M = 0 stops the flux, and ν is not 0; ν = 0 at a contact
        made a spurious mode with σ ∝ h).  With B = the V × V mobility matrix (positive
        definite for k > 0) and the V × V₀ mass matrix N, ν = −σ B⁻¹ N φ, so that
        A_k φ = −σ C φ, C = Nᵀ B⁻¹ N: symmetric; solved as C φ = ρ A_k φ (ρ = −1/σ)
        where A_k = H + k² is definite (λ₀ + k² > 0), else A_k φ = τ C φ; the largest σ
        over the regions.  Dense up to ``dense_max`` nodes per region; larger regions by
        shift-invert on the mixed pencil (SuperLU, ARPACK) about a shift just above 0,
        which needs λ₀ + k² > 0 there (then every σ < 0 and the nearest is the
        rightmost; ValueError otherwise)."""
        if not k > 0:
            raise ValueError(f"k = {k}: the fitted rates need k > 0 (k = 0 keeps the mass)")
        dense_max = SIGMA_DENSE_MAX if dense_max is None else dense_max
        best = -np.inf
        for region in self.free_regions():
            A, M0, floor = _region_matrices(region, s_prime)
            A = A + k * k * M0
            B, N = _mobility_and_mass(region, k)
            if region.x.size > dense_max:
                best = max(best, _rightmost_sparse(A, M0, B, N, floor + k * k))
                continue
            A, B, N = A.toarray(), B.toarray(), N.toarray()
            C = N.T @ sla.solve(B, N, assume_a="pos")
            C = 0.5 * (C + C.T)
            try:  # A_k definite: ρ = −1/σ, the slowest mode is the largest ρ
                rho = sla.eigh(C, A, eigvals_only=True)
                sig = -1.0 / rho[rho > 0]
            except np.linalg.LinAlgError:  # A_k indefinite: growing modes
                tau = sla.eigh(A, C, eigvals_only=True)
                sig = -tau
            best = max(best, float(np.max(sig)))
        return best


def _rightmost_sparse(A, M0, B, N, floor) -> float:
    """The rightmost σ of the mixed pencil (the V rows σ N φ + B ν = 0, the V₀ rows
    A φ − Nᵀ ν = 0) for λ_min(A, M0) > 0: shift-invert just above 0."""
    if not _smallest(A, M0, floor) > 0:
        raise ValueError("the fitted rates of a large region need λ₀ + k² > 0 there")
    n, n0 = B.shape[0], A.shape[0]
    L = sp.bmat([[None, -B], [A, -N.T]], format="csc")
    Rm = sp.bmat(
        [[N, sp.csr_matrix((n, n))], [sp.csr_matrix((n0, n0)), sp.csr_matrix((n0, n))]],
        format="csc",
    )
    shift = 1e-8
    lu = spla.splu(L - shift * Rm)
    op = spla.LinearOperator((n + n0, n + n0), matvec=lambda v: lu.solve(Rm @ v), dtype=float)
    theta = spla.eigs(op, k=4, which="LM", return_eigenvectors=False, tol=1e-12)
    theta = theta[np.abs(theta) > 0]
    return float(np.max((shift + 1.0 / theta).real))


def _mobility_and_mass(region: FreeRegion, k: float):
    """B = ∫ M φᵢ′φⱼ′ + k² ∫ M φᵢφⱼ on all the region's nodes (M = g_h²), and the mass
    matrix with its columns at the nodes that are not walls (sparse)."""
    t, wts, gq = _cell_points(region)
    h = np.diff(region.x)
    Mq = gq * gq
    mean = (Mq * wts).sum(1)  # ∫ M over each cell
    N0, N1 = 1 - t, t
    diag = np.zeros(region.x.size)
    diag[:-1] += mean / h**2 + k * k * (Mq * N0 * N0 * wts).sum(1)
    diag[1:] += mean / h**2 + k * k * (Mq * N1 * N1 * wts).sum(1)
    off = -mean / h**2 + k * k * (Mq * N0 * N1 * wts).sum(1)
    B = sp.diags([off, diag, off], [-1, 0, 1], format="csr")
    return B, _p1_mass(region.x).tocsc()[:, _unknowns(region)]


class ContactSolver:
    """Newton on the contact-fitted steady state (module docstring).

    ``drive(ψ, x)``: s(ψ, x) of the scene, NumPy (real or complex); ``interval`` the
    radial interval (−X, X); ``mean`` ⟨ψ_s⟩.
    """

    def __init__(self, drive, interval: tuple[float, float], mean: float = 0.0):
        self.drive = drive
        self.lo, self.hi = map(float, interval)
        self.mean = float(mean)
        t, wq = np.polynomial.legendre.leggauss(GAUSS_POINTS)
        self._t = 0.5 * (t + 1.0)
        self._wq = 0.5 * wq

    # ------------------------------------------------------------ the discrete system
    def _points(self, k, psi):
        """1 − ψ, 1 + ψ and ψ at the Gauss points of region ``k``'s cells, with their
        derivatives in the cell's left and right nodal ψ.  P1, except in a cell next
        to a contact: there 1 ∓ ψ (the side that vanishes) is the parabola through the
        contact and the free node, as the state is (1 − |ψ_s| ≈ A (x − x_c)²), so that
        artanh ψ's logarithm is integrated with the right weight there.  Measured at
        R = 16, a = 1: with P1 in that cell too the contacts move by 4.3e-7, 2.3e-7,
        1.2e-7 over the halvings from 1450 to 11 598 cells (first order), with the
        parabola by 3e-8 or less; λ₀ changes by 3.9e-4 between those two meshes with
        P1, 6.6e-5 with the parabola (both first order: the state's error near the
        contacts, as λ₀ of one fine state on its subsampled nodes converges at
        second order)."""
        t = self._t[None, :]
        n = psi.size - 1
        L, Rn = psi[:-1, None], psi[1:, None]
        one = np.ones((n, 1))
        up = (1.0 - L) * (1 - t) + (1.0 - Rn) * t
        um = (1.0 + L) * (1 - t) + (1.0 + Rn) * t
        pq = L * (1 - t) + Rn * t
        dL = (1 - t) * one  # ∂ψ_q/∂ψ_L, ∂ψ_q/∂ψ_R
        dR = t * one
        left, right = self._layout[k]
        for c, cell, free, tau in ((left, 0, 1, t), (right, n - 1, n - 1, 1 - t)):
            if c is None:
                continue
            sign = self._signs[c]
            gap = (1.0 - sign * psi[free]) * tau[0] ** 2  # 1 − |ψ| at the points
            if sign > 0:
                up[cell], um[cell], pq[cell] = gap, 2.0 - gap, 1.0 - gap
            else:
                um[cell], up[cell], pq[cell] = gap, 2.0 - gap, gap - 1.0
            on_free = tau[0] ** 2  # ∂ψ_q/∂ψ_free; the contact's ψ is not an unknown
            if cell == 0:
                dL[0], dR[0] = 0.0, on_free
            else:
                dL[cell], dR[cell] = on_free, 0.0
        return up, um, pq, dL, dR

    def _region_residual(self, k, xl, xr, psi, mu):
        """The rows of region ``k``'s nodes: ∫ ψ_h′φ_j′ + ∫ (artanh ψ_h − s − μ) φ_j.
        ``xl``, ``xr`` may be complex (the complex step in a contact)."""
        n = psi.size - 1
        h = (xr - xl) / n
        t, wq = self._t, self._wq
        xq = (xl + h * np.arange(n))[:, None] + h * t[None, :]
        up, um, pq, _, _ = self._points(k, psi)
        f = 0.5 * (np.log(um) - np.log(up)) - self.drive(pq, xq) - mu
        fw = f * wq[None, :] * h
        r = np.zeros(n + 1, dtype=np.result_type(h, float))
        r[:-1] += (fw * (1 - t)).sum(1)
        r[1:] += (fw * t).sum(1)
        slope = np.diff(psi) / h
        r[:-1] -= slope
        r[1:] += slope
        return r

    def _region_tangent(self, k, xl, xr, psi):
        """∂(rows)/∂ψ of region ``k``: (diagonal, upper, lower)."""
        n = psi.size - 1
        h = (xr - xl) / n
        t, wq = self._t, self._wq
        xq = (xl + h * np.arange(n))[:, None] + h * t[None, :]
        up, um, pq, dL, dR = self._points(k, psi)
        ds = self.drive(pq + 1j * _EPS, xq).imag / _EPS
        df = (1.0 / (up * um) - ds) * wq[None, :] * h
        N0, N1 = 1 - t, t
        diag = np.zeros(n + 1)
        diag[:-1] += (df * dL * N0).sum(1) + 1 / h
        diag[1:] += (df * dR * N1).sum(1) + 1 / h
        upper = (df * dR * N0).sum(1) - 1 / h  # row j, column j + 1
        lower = (df * dL * N1).sum(1) - 1 / h  # row j + 1, column j
        return diag, upper, lower

    def _ends(self, k, xc):
        left, right = self._layout[k]
        xl = self.lo if left is None else xc[left]
        xr = self.hi if right is None else xc[right]
        return xl, xr

    def _mass(self, xc, psis):
        total = 0.0
        for k, psi in enumerate(psis):
            xl, xr = self._ends(k, xc)
            h = (xr - xl) / (psi.size - 1)
            total = total + h * (psi.sum() - 0.5 * (psi[0] + psi[-1]))
        for sign, (a, b) in self._cores(xc):
            total = total + sign * (b - a)
        return total - self.mean * (self.hi - self.lo)

    def _cores(self, xc):
        """(sign, (start, end)) of each core, from the regions' ends."""
        out = []
        ends = [self._ends(k, xc) for k in range(len(self._layout))]
        prev = self.lo
        prev_sign = None
        for k, (xl, xr) in enumerate(ends):
            left, right = self._layout[k]
            if left is not None:
                out.append((self._signs[left], (prev, xl)))
            prev = xr
            prev_sign = self._signs[right] if right is not None else None
        if prev_sign is not None:
            out.append((prev_sign, (prev, self.hi)))
        return out

    # ------------------------------------------------------------------- solving
    def _numbering(self, psis):
        """Each region's node → its unknown's index (−1 at a contact), and the count."""
        offset, out = 0, []
        for k, psi in enumerate(psis):
            left, right = self._layout[k]
            free = np.ones(psi.size, dtype=bool)
            free[0] = left is None
            free[-1] = right is None
            col = np.full(psi.size, -1)
            col[free] = offset + np.arange(free.sum())
            offset += int(free.sum())
            out.append(col)
        return out, offset

    def _system(self, xc, psis, mu, numbering, n_free):
        """The residual and the Jacobian in (free ψ, x_c, μ_s)."""
        nc = xc.size
        n = n_free + nc + 1
        rows, cols, vals, rhs = [], [], [], []

        def add(r, c, v):
            rows.append(np.broadcast_to(r, np.shape(v)))
            cols.append(np.broadcast_to(c, np.shape(v)))
            vals.append(v)

        row0 = 0
        for k, psi in enumerate(psis):
            xl, xr = self._ends(k, xc)
            m = psi.size
            ii, col = np.arange(m), numbering[k]
            rhs.append(self._region_residual(k, xl, xr, psi, mu))
            diag, upper, lower = self._region_tangent(k, xl, xr, psi)
            for rr, cc, vv in ((ii, ii, diag), (ii[:-1], ii[1:], upper), (ii[1:], ii[:-1], lower)):
                ok = col[cc] >= 0
                add(row0 + rr[ok], col[cc][ok], vv[ok])
            h = (xr - xl) / (m - 1)
            phi = np.full(m, h)  # ∫ φ_j: the μ column and the mass row
            phi[0] = phi[-1] = 0.5 * h
            add(row0 + ii, n - 1, -phi)
            ok = col >= 0
            add(n - 1, col[ok], phi[ok])
            for c in self._layout[k]:  # the region's nodes move with its contacts
                if c is not None:
                    xcc = xc.astype(complex)
                    xcc[c] += 1j * _EPS
                    dr = self._region_residual(k, *self._ends(k, xcc), psi, mu).imag / _EPS
                    add(row0 + ii, n_free + c, dr)
            row0 += m
        rhs.append(np.array([self._mass(xc, psis)]))
        for c in range(nc):
            xcc = xc.astype(complex)
            xcc[c] += 1j * _EPS
            add(n - 1, n_free + c, np.array([self._mass(xcc, psis).imag / _EPS]))
        J = sp.csc_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )
        return np.concatenate(rhs), J

    def _step_length(self, xc, psis, delta, numbering, n_free):
        """The largest α ≤ 1 that keeps ψ inside (−1, 1) at the free nodes (keeping
        :data:`TO_THE_BOUNDARY` of the room) and moves no contact by more than
        :data:`CONTACT_STEP` of its region's cells."""
        alpha = 1.0
        for k, psi in enumerate(psis):
            col = numbering[k]
            ok = col >= 0
            d, p = delta[col[ok]], psi[ok]
            room = np.where(d > 0, 1.0 - p, 1.0 + p) * (1.0 - TO_THE_BOUNDARY)
            big = np.abs(d) > room
            if big.any():
                alpha = min(alpha, float(np.min(room[big] / np.abs(d[big]))))
            xl, xr = self._ends(k, xc)
            h = (xr - xl) / (psi.size - 1)
            for c in self._layout[k]:
                move = abs(delta[n_free + c]) if c is not None else 0.0
                if move > CONTACT_STEP * h:
                    alpha = min(alpha, CONTACT_STEP * h / move)
        return alpha

    def solve(self, layout, signs, xc, psis, mu, tol=1e-12, max_it=60) -> ContactState:
        """Newton from contacts ``xc`` (sorted), the regions' nodal ψ ``psis`` (a list,
        the contacts' entries ±1) and ``mu``; ``layout``: for each region (left, right)
        = the index of its contact at that end, or None for a drum wall.  Converged when
        a full step moves ψ by less than ``tol`` and the contacts by less than ``tol``
        times max(1, X)."""
        self._layout, self._signs = list(layout), np.asarray(signs, dtype=float)
        xc = np.asarray(xc, dtype=float).copy()
        psis = [np.asarray(p, dtype=float).copy() for p in psis]
        nc = xc.size
        numbering, n_free = self._numbering(psis)
        history = []
        for it in range(1, max_it + 1):
            F, J = self._system(xc, psis, mu, numbering, n_free)
            delta = -spla.spsolve(J, F)
            if not np.all(np.isfinite(delta)):
                raise ContactSolveError(f"contact-fitted Newton: a singular system at step {it}")
            alpha = self._step_length(xc, psis, delta, numbering, n_free)
            if alpha < 1e-12:  # a free node at ±1 to rounding, pushed on
                raise ContactSolveError(
                    f"contact-fitted Newton blocked at step {it}: a free node reached ±1 "
                    "to rounding (the state saturates where the fitted mesh has no contact)"
                )
            for k, psi in enumerate(psis):
                ok = numbering[k] >= 0
                psi[ok] += alpha * delta[numbering[k][ok]]
            dxc = delta[n_free : n_free + nc]
            xc += alpha * dxc
            mu += alpha * delta[-1]
            d_psi = float(np.max(np.abs(delta[:n_free]))) if n_free else 0.0
            d_xc = float(np.max(np.abs(dxc))) if nc else 0.0
            history.append((it, alpha, d_psi, d_xc, float(mu)))
            if alpha == 1.0 and d_psi < tol and d_xc < tol * max(1.0, self.hi):
                break
        else:
            raise ContactSolveError(
                f"contact-fitted Newton did not converge in {max_it} iterations "
                f"(last step: α = {history[-1][1]:.3g}, |δψ| = {history[-1][2]:.3g}, "
                f"|δx_c| = {history[-1][3]:.3g})"
            )
        regions = [(np.linspace(*self._ends(k, xc), psi.size), psi) for k, psi in enumerate(psis)]
        margin = self.core_margin(xc, mu)
        return ContactState(
            regions, self._layout, xc, self._signs.copy(), float(mu), it, margin, history
        )

    def core_margin(self, xc, mu) -> float:
        """min over the cores of their w, W(x) = sign (μ_s + s(sign, x))."""
        out = np.inf
        for sign, (a, b) in self._cores(xc):
            xs = np.linspace(a, b, 201)
            W = sign * (mu + self.drive(np.full_like(xs, sign), xs))
            out = min(out, float(W.min()))
        return out

    # ------------------------------------------------------------------ starting
    def from_w(self, x, w, mu: float | None, h: float, **kw) -> ContactState:
        """The contact-fitted state on cells of about ``h`` from a steady state in w
        (nodal ``x``, ``w``; μ_s ``mu``, or None: from the cores, w = μ_s + s(±1, x)),
        whose contacts (:func:`~fem_drum.stability.walls.free_regions`) are the start."""
        x, w = np.asarray(x, dtype=float), np.asarray(w, dtype=float)
        regions = free_regions(x, w)
        if mu is None:
            core = np.abs(w) > W_MIN
            if not core.any():
                raise ValueError("no saturated core: the state has no contacts to place")
            sign = np.sign(w[core])
            mu = float(np.median(w[core] - self.drive(sign, x[core])))
        if not regions:
            raise ValueError("no free region: the whole radius is saturated")
        layout, signs, xc, psis = [], [], [], []
        for region in regions:
            left = right = None
            if region.wall_left:
                left = len(xc)
                xc.append(region.x[0])
                signs.append(region.sign[0])
            if region.wall_right:
                right = len(xc)
                xc.append(region.x[-1])
                signs.append(region.sign[-1])
            layout.append((left, right))
            psi_nodes = region.sign * np.sqrt(np.clip(1.0 - region.g**2, 0.0, 1.0))
            xl = region.x[0] if region.wall_left else self.lo
            xr = region.x[-1] if region.wall_right else self.hi
            m = max(8, int(round((xr - xl) / h)))
            xs = np.linspace(xl, xr, m + 1)
            psi = np.interp(xs, region.x, psi_nodes)
            if region.wall_left:
                psi[0] = signs[left]
            if region.wall_right:
                psi[-1] = signs[right]
            psis.append(psi)
        for s in signs:
            if s == 0:
                raise ValueError("a contact without a core sign")
        state = self.solve(layout, signs, np.array(xc), psis, mu, **kw)
        self._check(state)
        return state

    def refined(self, state: ContactState, h: float | None = None, cells=None, **kw):
        """The same state (a :class:`ContactState` of this solver) on cells of about
        ``h``, or with ``cells`` cells in each region, from ``state``."""
        if (h is None) == (cells is None):
            raise ValueError("refined: give h or cells")
        if cells is None:
            cells = [max(8, int(round((xs[-1] - xs[0]) / h))) for xs, _ in state.regions]
        psis = [
            np.interp(np.linspace(xs[0], xs[-1], m + 1), xs, psi)
            for (xs, psi), m in zip(state.regions, cells)
        ]
        out = self.solve(state.layout, state.signs, state.contacts, psis, state.mu, **kw)
        self._check(out)
        return out

    def _check(self, state: ContactState):
        if not state.core_margin >= W_MIN:
            raise ContactSolveError(
                f"a core's w falls to {state.core_margin:.3g} < {W_MIN:g}: the state does "
                "not saturate there, and the cores are not ψ = ±1 to rounding"
            )


# λ₀ on the fitted mesh is resolved when two halvings agree to this, relative to
# max(1, |λ₀|) (it converges at first order in h: R = 16, a = 1 changes by 1.3e-4 from
# 5798 to 11 598 cells across its free regions, measured)
CONTACT_TOL = 1e-3
# the first fitted mesh: this many cells across the narrowest free region
CELLS_ACROSS = 32
# and no more cells than this in all (the halvings stop, unresolved)
MAX_CELLS = 1 << 20


@dataclass
class ContactLambda0:
    """λ₀ of a saturated state on contact-fitted meshes halved until it settles."""

    state: ContactState  # on the last mesh
    lambda0: list  # on each mesh
    cells: list
    converged: bool

    @property
    def value(self) -> float:
        return self.lambda0[-1]


def resolved_lambda0(
    solver: ContactSolver,
    x,
    w,
    mu,
    s_prime,
    tol: float = CONTACT_TOL,
    cells_across: int = CELLS_ACROSS,
    max_cells: int = MAX_CELLS,
) -> ContactLambda0:
    """λ₀ (walls at the placed contacts) of the state in w (``x``, ``w``, μ_s ``mu``)
    on contact-fitted meshes: ``cells_across`` cells across the narrowest free region,
    then halved until two meshes agree to ``tol``·max(1, |λ₀|) with one sign, or
    ``max_cells`` would be passed (``converged = False``)."""
    widths = [r.x[-1] - r.x[0] for r in free_regions(np.asarray(x), np.asarray(w))]
    if not widths:
        raise ValueError("no free region: the whole radius is saturated")
    h = min(widths) / cells_across
    state = solver.from_w(x, w, mu, h)
    lams, cells = [state.lambda0(s_prime)], [state.cells]
    while True:
        if len(lams) > 1:
            a, b = lams[-2:]
            if abs(a - b) < tol * max(1.0, abs(b)) and (a < 0) == (b < 0):
                return ContactLambda0(state, lams, cells, True)
        if 2 * state.cells > max_cells:
            return ContactLambda0(state, lams, cells, False)
        h /= 2
        state = solver.refined(state, h)
        lams.append(state.lambda0(s_prime))
        cells.append(state.cells)
