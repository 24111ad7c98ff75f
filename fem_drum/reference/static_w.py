"""The static radial profile in the entropy variable w = artanh ψ, by finite
differences: an independent reference for saturated steady states.  NumPy/SciPy only.

The zero-current problem (27)–(28) with ψ = tanh w,

    w − s(tanh w, x) − ψ″ = μ,   ψ′(±X) = 0,   (1/2X) ∫ ψ = mean,

s(ψ, x) = a q + g x + (b + c q) ψ + d q ψ² + e q ψ³, q = R² − d² − x² on the free
surface [−X, X] (:class:`fem_drum.scene.FreeSurface`), is discretised on N uniform
cells (nodes x_i = −X + i h) by the conservative second difference of ψ on the dual
cells (volume h, h/2 at the walls, where the no-flux condition drops the outer flux):

    V_i (w_i − s(ψ_i, x_i) − μ) − (ψ_{i+1} − ψ_i)/h + (ψ_i − ψ_{i−1})/h = 0,
    Σ_i V_i ψ_i = mean · 2X.

Second order in h.  Written in w, it is evaluated without cancellation: the
differences ψ_{i+1} − ψ_i = sinh(w_{i+1} − w_i) sech w_i sech w_{i+1} and
sech² w = 4e^{−2|w|}/(1 + e^{−2|w|})² (no overflow for any w), so cores where
1 − |ψ| is far below double precision (w = 39 at a = 0.03, R = 32) are ordinary
numbers.  Newton on (w, μ) with a sparse bordered Jacobian (SciPy's SuperLU), the
increment capped at ``cap`` per iteration (whole step scaled), convergence on the
increments; where Newton fails from the guess, continuation ramps the drive (a and c
together) from 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from fem_drum.scene import FreeSurface


def sech(w):
    e = np.exp(-np.abs(w))
    return 2 * e / (1 + e * e)


def sech2(w):
    e = np.exp(-2 * np.abs(w))
    return 4 * e / (1 + e) ** 2


# above this |w_{i+1} − w_i| sinh overflows: the plain difference of tanh, which does not
# cancel there (one of the two is ±1 to rounding)
SINH_OVERFLOW = 700.0


def psi_difference(w):
    """ψ_{i+1} − ψ_i = sinh(w_{i+1} − w_i) sech w_i sech w_{i+1} (no cancellation),
    tanh w_{i+1} − tanh w_i where sinh would overflow (jumps of 760 at a = 1, R = 32)."""
    dw = np.diff(w)
    big = np.abs(dw) >= SINH_OVERFLOW
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.sinh(np.where(big, 0.0, dw)) * sech(w[:-1]) * sech(w[1:])
    return np.where(big, np.tanh(w[1:]) - np.tanh(w[:-1]), d)


@dataclass
class StaticProfileW:
    """The FD solution: nodes x, w = artanh ψ, ψ = tanh w, μ (= −C of eq. 27) and the
    Newton iterations of the last solve."""

    x: np.ndarray
    w: np.ndarray
    mu: float
    iterations: int

    @property
    def psi(self) -> np.ndarray:
        return np.tanh(self.w)

    @property
    def C(self) -> float:
        return -self.mu

    def interface(self) -> np.ndarray:
        """The zeros of ψ (of w): linear interpolation between the nodes where w
        changes sign."""
        return _zeros(self.x, self.w)


def _zeros(x, f):
    i = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
    return x[i] - f[i] * (x[i + 1] - x[i]) / (f[i + 1] - f[i])


class StaticSolverW:
    """The FD problem on ``cells`` uniform cells of the free surface of a drum of radius
    R filled to ``depth`` (0: half full)."""

    def __init__(
        self,
        a: float,
        b: float,
        R: float,
        cells: int,
        mean: float = 0.0,
        *,
        c: float,
        d: float = 0.0,
        e: float = 0.0,
        g: float = 0.0,
        depth: float = 0.0,
    ):
        if not -1 < mean < 1:
            raise ValueError(f"mean = {mean} must lie in (-1, 1)")
        if cells < 2:
            raise ValueError(f"cells = {cells}: at least 2")
        self.a, self.b, self.c, self.d, self.e, self.g = a, b, c, d, e, g
        self.mean = mean
        self.surface = FreeSurface(R, depth)
        lo, hi = self.surface.interval
        self.x = np.linspace(lo, hi, cells + 1)
        self.h = (hi - lo) / cells
        self.V = np.full(cells + 1, self.h)
        self.V[[0, -1]] = self.h / 2
        self.length = hi - lo
        self.q = self.surface.q(self.x)

    def drive(self, psi, scale=1.0):
        """(s(ψ, x), ∂s/∂ψ) at the nodes, a and c multiplied by ``scale`` (a number, or
        a pair (scale, b) that also sets the contrast b)."""
        scale, b = scale if isinstance(scale, tuple) else (scale, self.b)
        a, c = scale * self.a, scale * self.c
        q = self.q
        s = a * q + self.g * self.x + (b + c * q) * psi + self.d * q * psi**2
        s = s + self.e * q * psi**3
        ds = b + c * q + 2 * self.d * q * psi + 3 * self.e * q * psi**2
        return s, ds

    def residual(self, w, mu, scale=1.0):
        """(the node equations, the mass constraint Σ V ψ − mean·2X)."""
        psi = np.tanh(w)
        s, _ = self.drive(psi, scale)
        dpsi = psi_difference(w)  # ψ_{i+1} − ψ_i
        flux = dpsi / self.h
        F = self.V * (w - s - mu)
        F[:-1] -= flux
        F[1:] += flux
        return F, float(np.sum(self.V * psi) - self.mean * self.length)

    def jacobian(self, w, scale=1.0):
        """The bordered Jacobian in (w, μ), sparse."""
        n = w.size
        psi = np.tanh(w)
        m = sech2(w)
        _, ds = self.drive(psi, scale)
        diag = self.V * (1 - ds * m)
        # the flux (ψ_{i+1} − ψ_i)/h: ∂/∂w_{i+1} = m_{i+1}/h, ∂/∂w_i = −m_i/h
        left = m[:-1] / self.h  # enters row i with −, row i+1 with +
        right = m[1:] / self.h
        main = diag.copy()
        main[:-1] += left
        main[1:] += right
        upper = -right  # row i, column i+1
        lower = -left  # row i+1, column i
        i = np.arange(n)
        rows = np.concatenate([i, i[1:], i[:-1], i, np.full(n, n)])
        cols = np.concatenate([i, i[:-1], i[1:], np.full(n, n), i])
        vals = np.concatenate([main, lower, upper, -self.V, self.V * m])
        J = sp.coo_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))
        return J.tocsc()

    def newton(self, w, mu, scale=1.0, tol=1e-11, max_it=200, cap=2.0):
        """Newton from (w, μ): (w, μ, iterations) or None when it fails."""
        w = np.array(w, dtype=float)
        for it in range(1, max_it + 1):
            F, G = self.residual(w, mu, scale)
            rhs = np.append(F, G)
            if not np.all(np.isfinite(rhs)):
                return None
            delta = spsolve(self.jacobian(w, scale), rhs)
            if not np.all(np.isfinite(delta)):
                return None
            big = np.max(np.abs(delta[:-1]))
            capped = big > cap
            if capped:
                delta *= cap / big
            w -= delta[:-1]
            mu -= delta[-1]
            if not capped and np.max(np.abs(delta)) < tol:
                return w, mu, it
        return None

    def solve(self, guess=None, mu0=0.0, tol=1e-11, max_it=200) -> StaticProfileW:
        """Newton from ``guess`` (w at the nodes; default artanh mean), then, if it
        fails, continuation in the drive from 0 with halving steps; if that fails for
        b > 1 (a folding branch), the drive at b = 0.9 and then b from 0.9."""
        w0 = np.full(self.x.size, np.arctanh(self.mean)) if guess is None else guess
        out = self.newton(w0, mu0, 1.0, tol, max_it)
        if out is None:
            flat = np.full(self.x.size, np.arctanh(self.mean)), 0.0
            out, s = self._ramp(*flat, lambda t: t, tol, max_it)
            if out is None and self.b > 0.9:
                out, s = self._ramp(*flat, lambda t: (t, 0.9), tol, max_it)
                if out is not None:
                    out, s = self._ramp(
                        out[0], out[1], lambda t: (1.0, 0.9 + t * (self.b - 0.9)), tol, max_it
                    )
            if out is None:
                raise RuntimeError(
                    f"FD static problem in w: continuation stopped at {s:.3g} of the drive "
                    f"(a = {self.a}, b = {self.b}, R = {self.surface.R})"
                )
        w, mu, its = out
        return StaticProfileW(x=self.x.copy(), w=w, mu=float(mu), iterations=its)

    def _ramp(self, w, mu, path, tol, max_it):
        """Newton along the drive scale path(t), t from 0 to 1: ((w, μ, iterations) or
        None, the t reached)."""
        s, ds, its = 0.0, 0.25, 0
        while s < 1.0:
            trial = min(1.0, s + ds)
            step = self.newton(w, mu, path(trial), tol, max_it)
            if step is None:
                ds /= 2
                if ds < 1e-4:
                    return None, s
                continue
            w, mu, n = step
            its += n
            s, ds = trial, min(2 * ds, 0.5)
        return (w, mu, its), s


def solve_static_w(a, b, R, cells, mean=0.0, *, c, guess=None, **kw) -> StaticProfileW:
    """The FD steady state in w on ``cells`` uniform cells (see the module docstring)."""
    return StaticSolverW(a, b, R, cells, mean, c=c, **kw).solve(guess)


# ------------------------------------------------------------ axial modes (FD)
def axial_growth_rates(problem: StaticSolverW, profile: StaticProfileW, k: float, nev: int = 1):
    """The ``nev`` rightmost growth rates σ of axial modes e^{iky + σt} about an FD steady
    state, from the same finite differences, linearised in w (δψ = sech² w_s η):

        σ V S η = L ν − k² V S ν,    V ν = J η + k² V S η,

    S = sech² w_s at the nodes, L the second difference with the face mobility
    (ψ_{i+1} − ψ_i)/(w_{i+1} − w_i) (the exact mean of sech² over the cell), J the
    Jacobian of the node equations in w.  The first rows are divided by V S (all their
    entries carry S); the pencil's rightmost eigenvalues by shift-and-invert (SciPy:
    SuperLU and ARPACK) about a shift above them.  Returned descending."""
    from scipy.sparse.linalg import LinearOperator, eigs, splu

    w, h, V = profile.w, problem.h, problem.V
    n = w.size
    S = sech2(w)
    dw = np.diff(w)
    dpsi = psi_difference(w)
    with np.errstate(invalid="ignore", divide="ignore"):
        face = np.where(np.abs(dw) > 1e-12, dpsi / np.where(dw == 0, 1, dw), sech2(w[:-1]))
    # L ν: face mobility times the difference, summed into both nodes
    main = np.zeros(n)
    main[:-1] -= face / h
    main[1:] -= face / h
    L = sp.diags([face / h, main, face / h], [-1, 0, 1], shape=(n, n), format="csr")
    J = problem.jacobian(w)[:n, :n]
    Vd, VS = sp.diags(V), sp.diags(V * S)
    scale = sp.diags(1.0 / (V * S))
    Z = sp.csr_matrix((n, n))
    A = sp.bmat(
        [[Z, scale @ (L - k * k * VS)], [-(J + k * k * VS), Vd]], format="csc"
    )  # rows: σ η = …; 0 = −(J + k² V S) η + V ν
    B = sp.bmat([[sp.identity(n), Z], [Z, Z]], format="csc")
    # a shift above the spectrum: σ ≤ max S · max_{s ≥ k²} s (F − s), F = max(s′ − 1/S)
    # (the continuous problem's bound), plus a margin
    _, ds = problem.drive(np.tanh(w))
    with np.errstate(divide="ignore", over="ignore"):
        F = float(np.max(ds - 1.0 / S))
    top = max(F / 2, k * k)
    shift = 1.05 * max(0.0, S.max() * top * (F - top)) + 1e-6 * (1 + k * k)
    lu = splu((A - shift * B).tocsc())
    op = LinearOperator((2 * n, 2 * n), matvec=lambda x: lu.solve(B @ x), dtype=float)
    theta = eigs(op, k=nev + 2, which="LM", return_eigenvectors=False, tol=1e-12)
    sigma = shift + 1.0 / theta
    sigma = np.sort(sigma.real[np.isfinite(sigma)])[::-1]
    return sigma[:nev]
