"""The entropy-variable form: the unknown is w = artanh ψ, so that states as close to
±1 as the physics asks stay representable (1 − |ψ| = 2e^{−2|w|}/(1 + e^{−2|w|}) is
1e-34 at w = 39, an ordinary number in w).  With ψ = tanh w, 1 − ψ² = sech² w and
f′ = w − s(tanh w, x):

    ∫ (tanh w − tanh wₙ)/Δt v + ∫ sech² w ∇μ·∇v = 0
    ∫ μ z − ∫ (w − s(tanh w, x)) z − ∫ sech² w ∇w·∇z = 0      (∇ψ = sech² w ∇w)

on the same mixed P_k × P_k space as the ψ forms.  How each piece is evaluated:

- tanh w − tanh wₙ = sinh(w − wₙ) sech w sech wₙ, which does not cancel when both are
  near ±1 (tanh rounds to ±1 for |w| > 19); its derivative is written as sech² w
  (UFL's derivative of the product would cancel for |w − wₙ| ≳ 18).
- sech w = 2e^{−|w|}/(1 + e^{−2|w|}): no overflow for any w (the derivatives UFL forms
  from it are products and quotients of those exponentials, finite everywhere).
- The mobility and ∇ψ, 1D P1: w is linear on a cell, so the cell mean of sech² w is
  exact, (tanh w₁ − tanh w₀)/(w₁ − w₀) = sinhc(w₁ − w₀) sech w₀ sech w₁ (w₀, w₁ the
  end values, from w, ∇w and the cell's vertex; sinhc by its Taylor series for
  small arguments): Gauss points miss the peak of sech² w where w changes by ≫ 1
  across a cell.  Since ∇μ, ∇v, ∇w, ∇z are constant on P1 cells, the flux and the
  gradient term are then integrated exactly (∫ sech² w ∇w·∇z = ∫ ∇I_h(tanh w)·∇z).
- P1 triangles: the same means along the edges.  The P1 stiffness form is a sum over
  the cell's edges, ∫ ∇μ·∇v = Σ_e ω_e (μ_i − μ_j)(v_i − v_j) (ω_e = ½ cot of the
  opposite angle), and each edge carries the exact mean of sech² w along it
  (:func:`edge_flux`); ∇ψ is ∇I_h(tanh w), its differences tanh w_k − tanh w₀ as the
  edge means times w_k − w₀ (:func:`edge_gradient_tanh`).  With Gauss points, a
  y-edge between two saturated nodes took the mobility of the cell's third vertex,
  larger by a factor e^{2Δw}: on anisotropic meshes single saturated nodes swung by
  hundreds in w and the step fell to 1e-9 (R = 32, docs/stability.md).  In 1D this is
  the cell mean exactly.  Elsewhere (P2, quadrilaterals) sech² w at the Gauss points.
- P1 triangles, also: the terms without derivatives — the time term, μ z, (w − s) z —
  and ∫ tanh w by the vertex rule (mass lumping; :meth:`EntropyFormulation.lumps`).
  With the consistent mass the μ equation makes the nodal w zigzag next to a core's
  jump (M⁻¹ of the load concentrated there), and Newton then let fronts of
  w ≈ 45 … 59 run through the core (or, with only the time term lumped, drove the
  last core node's w up without bound): the R = 32 strip on h_x = 0.025 crawled at
  Δt ≈ 4e-7.  1D keeps the consistent mass (it does not crawl).
- ∫ψ = ∫ tanh w with the residual's quadrature rule: v = 1 sums the conservation rows
  to (that quadrature of tanh w − tanh wₙ)/Δt, so this ∫ψ is conserved to Newton's
  tolerance — not better, ∫ tanh w being nonlinear in w (chord Newton: a defect of
  about the last increment times the step's change of w).  After each converged step
  w is shifted by the constant c = (Mₙ − M)/∫ sech² w (of the size of Newton's
  tolerance) that restores it to rounding (:meth:`mass_correction_forms`).  The nodal
  ψ written to output files has a different (P1 interpolant) integral.
- The free energy's mixing part ½[(1+ψ)ln(1+ψ) + (1−ψ)ln(1−ψ)] = w tanh w − ln cosh w,
  ln cosh w = |w| + ln(1 + e^{−2|w|}) − ln 2.  The discrete energy law is not exact in
  this form (ψ_t = sech² w w_t is not a test function of the μ equation), only up to
  the discretisation error.

Newton: no ±1 bound; the increment of w is capped at :data:`W_INCREMENT_CAP` per
iteration (a factor e^{2·cap} in 1 − |ψ|), convergence is judged on the increments,
and the conservation rows, which scale like sech² w, are scaled by the lumped
∫ sech² w φᵢ (:meth:`EntropyFormulation.row_scaling_forms`) so that PETSc's
non-pivoting LU sees no tiny pivots.
"""

from __future__ import annotations

import math

import numpy as np
import ufl

from fem_drum.formulations.base import Formulation, MixedForms
from fem_drum.log import get_logger

log = get_logger("entropy")

# largest change of w per Newton iteration (measured: docs/stability.md)
W_INCREMENT_CAP = 2.0
# above this |w₁ − w₀| (in a cell) sinh overflows: the cell mean of sech² is the plain
# difference quotient of tanh (exp overflows at 709.78)
SINH_OVERFLOW = 700.0
# below this |Δ|, sinh Δ / Δ is its Taylor series 1 + Δ²/6 + Δ⁴/120 (error < 2e-16)
SINHC_TAYLOR = 1e-2
# from this |y| on, tanh y by exponentials (UFL's derivative of tanh is nan beyond 355)
TANH_EXP = 300.0


def sech(y):
    """sech y = 2e^{−|y|}/(1 + e^{−2|y|}), finite for every y (UFL)."""
    e = ufl.exp(-abs(y))
    return 2 * e / (1 + e * e)


def sech2(y):
    """sech² y without overflow (UFL)."""
    e = ufl.exp(-2 * abs(y))
    return 4 * e / (1 + e) ** 2


def tanh(y):
    """tanh y whose UFL derivative is finite for every y: UFL differentiates tanh as
    (2 cosh y/(cosh 2y + 1))², inf/inf = nan for |y| ≳ 355 (w reaches 1000 at a = 1,
    R = 32); beyond TANH_EXP it is ±(1 − e^{−2|y|})/(1 + e^{−2|y|}) (±1 in double,
    derivative 4e^{−2|y|}/(1 + e^{−2|y|})² = 0), below it UFL's own (bit for bit)."""
    e = ufl.exp(-2 * abs(y))
    return ufl.conditional(ufl.lt(abs(y), TANH_EXP), ufl.tanh(y), ufl.sign(y) * (1 - e) / (1 + e))


def sinhc(d):
    """sinh Δ / Δ, finite and accurate (with its derivative) at Δ = 0 (UFL)."""
    d2 = d * d
    return ufl.conditional(
        ufl.lt(abs(d), SINHC_TAYLOR), 1 + d2 / 6 + d2 * d2 / 120, ufl.sinh(d) / d
    )


def lncosh(y):
    """ln cosh y = |y| + ln(1 + e^{−2|y|}) − ln 2 (UFL)."""
    return abs(y) + ufl.ln(1 + ufl.exp(-2 * abs(y))) - math.log(2.0)


def tanh_difference(w, w_n):
    """tanh w − tanh wₙ = sinh(w − wₙ) sech w sech wₙ (UFL)."""
    return ufl.sinh(w - w_n) * sech(w) * sech(w_n)


def cell_mean_sech2(w, midpoints):
    """The exact mean of sech² w over each interval cell for P1 w (UFL, 1D);
    ``midpoints``: the cells' midpoints (a DG0 function)."""
    domain = ufl.domain.extract_unique_domain(w)
    half = 0.5 * ufl.Jacobian(domain)[0, 0]  # (x₁ − x₀)/2 of the cell
    x = ufl.SpatialCoordinate(domain)[0]
    grad = w.dx(0)
    wm = w + (midpoints - x) * grad  # w at the cell's midpoint
    d = half * grad  # (w₁ − w₀)/2
    # |w₁ − w₀| ≥ SINH_OVERFLOW: sinh overflows (inf · 0 = nan); the plain difference
    # quotient has no cancellation there (one of tanh w₀, tanh w₁ is ±1 to rounding and
    # the other either the opposite — the quotient 2/|Δ| — or the same: the true mean
    # below e^{−2|w|}, far below double precision, and 0)
    plain = (tanh(wm + d) - tanh(wm - d)) / (2 * d)
    small = ufl.lt(abs(2 * d), SINH_OVERFLOW)
    # the sinh branch's argument held at 0 where it is not taken: the generated code
    # evaluates both branches of the Jacobian, and inf · 0 there made it nan
    # (|w₁ − w₀| ≥ 700, measured) although the branch is discarded
    d_safe = ufl.conditional(small, d, 0.0)
    return ufl.conditional(small, sinhc(2 * d_safe) * sech(wm - d) * sech(wm + d), plain)


def cell_vertices(msh):
    """The vertices of each triangle as three DG0 vector functions (FFCx 0.9 has no
    CellVertices in integrals), on owned and ghost cells alike."""
    from dolfinx import fem

    gdim = msh.geometry.dim
    V = fem.functionspace(msh, ("DG", 0, (gdim,)))
    dofs = V.dofmap.list[:, 0]
    nodes = msh.geometry.dofmap  # (cells, 3) for affine triangles
    out = []
    for k in range(3):
        f = fem.Function(V, name=f"cell_vertex_{k}")
        f.x.array.reshape(-1, gdim)[dofs] = msh.geometry.x[nodes[:, k], :gdim]
        out.append(f)
    return out


def _cross(p, q):
    return p[0] * q[1] - p[1] * q[0]


class EdgeMeans:
    """The exact means of sech² w along the three edges of each P1 triangle (UFL).

    w at the vertices X_k is w + ∇w·(X_k − x) (exact for P1), each edge's difference
    Δ_ij = w_j − w_i is ∇w·(X_j − X_i) (no cancellation), and the mean is
    sinhc(Δ_ij) sech w_i sech w_j, in a form that cannot overflow (:meth:`mean`).
    |w_k| and its factor are taken once per vertex, so that the generated kernels share
    them between the edges."""

    EDGES = ((0, 1, 2), (1, 2, 0), (2, 0, 1))  # (i, j, the opposite vertex k)

    def __init__(self, w, vertices):
        x = ufl.SpatialCoordinate(ufl.domain.extract_unique_domain(w))
        self.X = X = vertices
        self.grad = grad = ufl.grad(w)
        w0 = w + ufl.dot(grad, X[0] - x)
        self.w = (w0, w0 + ufl.dot(grad, X[1] - X[0]), w0 + ufl.dot(grad, X[2] - X[0]))
        # per vertex: |w_k| and 2/(1 + e^{−2|w_k|}) (sech w_k = that × e^{−|w_k|})
        self.abs = tuple(abs(wk) for wk in self.w)
        self.factor = tuple(2 / (1 + ufl.exp(-2 * a)) for a in self.abs)
        e1, e2 = X[1] - X[0], X[2] - X[0]
        self.det = _cross(e1, e2)  # 2|T|, signed
        self.grad_lambda = (
            ufl.as_vector((e2[1], -e2[0])) / self.det,
            ufl.as_vector((-e1[1], e1[0])) / self.det,
        )

    def difference(self, i, j):
        """w_j − w_i from ∇w."""
        return ufl.dot(self.grad, self.X[j] - self.X[i])

    def mean(self, i, j):
        """sinhc(Δ) sech w_i sech w_j with Δ = |w_j − w_i| and S = |w_i| + |w_j| ≥ Δ:
        sech w_i sech w_j = e^{−S}·4/((1 + e^{−2|w_i|})(1 + e^{−2|w_j|})) and
        sinh(Δ) e^{−S} = (e^{Δ−S} − e^{−Δ−S})/2, both exponents ≤ 0, so nothing
        overflows for any w; for Δ < SINHC_TAYLOR, sinhc by its series (the
        difference of exponentials would cancel)."""
        d = abs(self.difference(i, j))
        S = self.abs[i] + self.abs[j]
        d_safe = ufl.conditional(ufl.lt(d, SINHC_TAYLOR), SINHC_TAYLOR, d)
        d2 = d * d
        series = (1 + d2 / 6 + d2 * d2 / 120) * ufl.exp(-S)
        quotient = (ufl.exp(d_safe - S) - ufl.exp(-d_safe - S)) / (2 * d_safe)
        core = ufl.conditional(ufl.lt(d, SINHC_TAYLOR), series, quotient)
        return self.factor[i] * self.factor[j] * core


def edge_gradient_tanh(w, vertices):
    """∇I_h(tanh w) on P1 triangles: Σ_{k=1,2} (tanh w_k − tanh w₀) ∇λ_k, each
    difference as the edge mean of sech² times w_k − w₀ (no cancellation where tanh
    rounds to ±1): the 2D form of ∫ sech² w ∇w·∇z with the mobility's exact mean."""
    e = EdgeMeans(w, vertices)
    return sum(e.mean(0, k) * e.difference(0, k) * e.grad_lambda[k - 1] for k in (1, 2))


def edge_flux(w, mu, v, vertices):
    """Σ over the cell's edges e = (i, j) of ω_e M_e (μ_i − μ_j)(v_i − v_j), divided by
    |T| (its integral over the cell is the sum): the P1 stiffness form ∫ ∇μ·∇v split
    into its edges (ω_e = ½ cot of the angle opposite e), each with the exact mean M_e
    of sech² w along it.  A y-edge between two saturated nodes carries their own
    mobility, not that of the cell's third vertex (Gauss points mix all three, which
    let single saturated nodes swing; docs/stability.md)."""
    e = EdgeMeans(w, vertices)
    X, area2 = e.X, abs(e.det)
    total = 0
    for i, j, k in EdgeMeans.EDGES:
        omega = ufl.dot(X[i] - X[k], X[j] - X[k]) / (2 * area2)
        t = X[i] - X[j]
        dmu, dv = ufl.dot(ufl.grad(mu), t), ufl.dot(ufl.grad(v), t)
        total += omega * e.mean(i, j) * dmu * dv
    return total * 2 / area2


def cell_mean_tanh(w, midpoints):
    """The exact mean of tanh w over each interval cell for P1 w (UFL, 1D):
    (ln cosh w₁ − ln cosh w₀)/(w₁ − w₀), written as
    (|w₁| − |w₀| + ln(1 + e^{−2|w₁|}) − ln(1 + e^{−2|w₀|}))/(w₁ − w₀), which neither
    overflows nor cancels (for w₀, w₁ of one sign |w₁| − |w₀| is ±(w₁ − w₀) exactly), and
    by its Taylor series tanh w_m + Δ² tanh″ w_m/6 + Δ⁴ tanh⁗ w_m/120 about the
    midpoint for a half-difference |Δ| < 1e-2 (remainder Δ⁶ tanh⁽⁶⁾/5040 < 1e-14).
    Unlike a Gauss rule it never rounds to a constant ±1 in a cell that contains a zero
    of w, however steep w is there: its derivatives in w₀, w₁ (the constraint row of
    the steady solve) stay nonzero."""
    domain = ufl.domain.extract_unique_domain(w)
    half = 0.5 * ufl.Jacobian(domain)[0, 0]
    x = ufl.SpatialCoordinate(domain)[0]
    grad = w.dx(0)
    wm = w + (midpoints - x) * grad
    d = half * grad
    w0, w1 = wm - d, wm + d

    def log1p_exp(y):  # ln(1 + e^{−2|y|})
        return ufl.ln(1 + ufl.exp(-2 * abs(y)))

    # w₁ − w₀ as the same floating-point difference as |w₁| − |w₀| (not 2Δ): for one
    # sign their ratio is ±1 exactly whatever |w_m|
    quotient = (abs(w1) - abs(w0) + log1p_exp(w1) - log1p_exp(w0)) / (w1 - w0)
    t = tanh(wm)
    s2 = sech2(wm)
    d2 = d * d
    # tanh″ = −2 t sech², tanh⁗ = 8 t sech² (2 − 3 t²)
    taylor = t - d2 * t * s2 / 3 + d2 * d2 * t * s2 * (2 - 3 * t * t) / 15
    return ufl.conditional(ufl.lt(abs(d), SINHC_TAYLOR), taylor, quotient)


def cell_midpoints(msh):
    """The cells' midpoints as a DG0 function (FFCx 0.9 handles neither UFL's
    CellOrigin nor CellCoordinate in integrals)."""
    from dolfinx import fem

    mid = fem.Function(fem.functionspace(msh, ("DG", 0)), name="cell_midpoint")
    mid.interpolate(lambda x: x[0])  # DG0 interpolation evaluates at the midpoint
    return mid


def log10_gap_of_w(w: np.ndarray) -> np.ndarray:
    """log10(1 − |tanh w|) = log10 2 − 2|w|/ln 10 − log10(1 + e^{−2|w|}), from w."""
    a = np.abs(np.asarray(w, dtype=float))
    return math.log10(2.0) - 2 * a / math.log(10.0) - np.log10(1 + np.exp(-2 * a))


class EntropyFormulation(Formulation):
    name = "entropy"
    unknown = "w"
    bounded = False
    increment_cap = W_INCREMENT_CAP
    residual_test = False
    mass_correction = True
    # ψ_t = sech² w w_t is not a test function of the μ equation: F is non-increasing
    # only up to the discretisation error (measured: it rises in under-resolved R = 32
    # runs however small Δt), so a rise does not reject a step
    energy_law = False
    # measured (docs/stability.md): 0.5 lets chord iterations stay slow enough to stop
    # the adaptive step from growing; 0.1 costs what chord Newton costs in mild cases
    refresh_jacobian = 0.1

    def __init__(
        self,
        physics,
        cell_mean: bool | None = None,
        row_scaling: bool = True,
        lumped: bool | None = None,
    ):
        super().__init__(physics)
        # None: the exact mean of the mobility where it applies (P1 on intervals: the
        # cell mean; P1 on triangles: the edge means), else Gauss points
        self.cell_mean = cell_mean
        # None or True: the terms without derivatives on the vertex rule where the edge
        # means apply (P1 triangles); False: the residual's Gauss rule (:meth:`lumps`)
        self.lumped = lumped
        self.row_scaling = row_scaling  # False only to measure what it is for
        self._midpoints = None
        self._vertices = None

    def exact_mean(self, w) -> str | None:
        """Where the mobility is its exact mean: "cell" (P1 intervals), "edge" (P1
        triangles) or None (Gauss points: P2, quadrilaterals, or ``cell_mean=False``)."""
        domain = ufl.domain.extract_unique_domain(w)
        kind = None
        if _degree(w) == 1:
            cell = domain.ufl_cell().cellname()
            kind = {"interval": "cell", "triangle": "edge"}.get(cell)
        if self.cell_mean is None:
            return kind
        if self.cell_mean and kind is None:
            raise ValueError("the exact mean of sech² w needs P1 on intervals or triangles")
        return kind if self.cell_mean else None

    def configure(self, scene) -> None:
        """Lump the mass where the scene saturates, unless ``lumped`` was given."""
        if self.lumped is None:
            from fem_drum.scene.formulation import saturates

            self.lumped = saturates(scene)

    def lumps(self, w) -> bool:
        """Whether the terms without derivatives — (tanh w − tanh wₙ)/Δt v, μ z and
        (w − s) z — and ∫ tanh w are integrated by the vertex rule (mass lumping): on
        P1 triangles (with the edge means; elsewhere never) unless ``lumped`` is False.
        :meth:`configure` sets it from the scene: lumped where the scene saturates
        (:func:`fem_drum.scene.formulation.saturates`, the test by which "auto" picks
        this form), the consistent mass elsewhere, which is the more accurate one on
        coarse meshes (docs/stability.md, "The R = 32 start").

        With the consistent mass the nodal values of μ − w + s are ≈
        M⁻¹(K ψ), and M⁻¹ of the stiffness load concentrated at a saturated core's jump
        of w alternates in sign from node to node (ratio ≈ −0.27 in 1D): at R = 32,
        h_x = 0.025 the last core node before the jump sits at w = 29.2 between 23.3
        and 4.4.  Its conservation row, whose consistent-mass time term is dominated by
        its less saturated neighbours, barely determines it: Newton let fronts of
        w ≈ 45 … 59 run through the core (with the time term alone lumped it drove that
        node's w up without bound, or cycled), and the step fell to 4e-7.  Lumped, each
        node's time term and μ are its own (Barrett, Blowey and Garcke's scheme for
        degenerate Cahn–Hilliard); measured in docs/stability.md, "The R = 32 start"."""
        if self.exact_mean(w) != "edge":
            return False
        return self.lumped is None or bool(self.lumped)

    def _use_cell_mean(self, w) -> bool:
        """Whether the 1D exact cell mean applies (the steady solve's constraint)."""
        return self.exact_mean(w) == "cell"

    def _cell_data(self, w, kind):
        msh = next(iter(ufl.algorithms.extract_coefficients(w))).function_space.mesh
        if kind == "cell":
            if self._midpoints is None or self._midpoints.function_space.mesh is not msh:
                self._midpoints = cell_midpoints(msh)
            return self._midpoints
        if self._vertices is None or self._vertices[0].function_space.mesh is not msh:
            self._vertices = cell_vertices(msh)
        return self._vertices

    # --------------------------------------------------------- the unknown and ψ
    def psi_of(self, u0):
        if isinstance(u0, (np.ndarray, float, int, np.floating)):
            return np.tanh(u0)
        return ufl.tanh(u0)

    def unknown_of(self, psi: np.ndarray) -> np.ndarray:
        return np.arctanh(psi)

    def log10_gap(self, u0: np.ndarray) -> np.ndarray:
        return log10_gap_of_w(u0)

    def log_gaps(self, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ln(1 ∓ tanh w) = ln 2 − ln(1 + e^{±2w}), from w (no rounding to ln 0)."""
        w = np.asarray(u0, dtype=float)
        return math.log(2.0) - np.logaddexp(0.0, 2 * w), math.log(2.0) - np.logaddexp(0.0, -2 * w)

    # ------------------------------------------------------------ the equations
    def mobility(self, w):
        """1 − ψ² = sech² w (its cell mean for 1D P1; at the Gauss points elsewhere:
        the flux on triangles uses the edge means, :meth:`flux`)."""
        if self.exact_mean(w) != "cell":
            return sech2(w)
        return cell_mean_sech2(w, self._cell_data(w, "cell"))

    def flux(self, w, mu, v):
        """The flux term sech² w ∇μ·∇v with the mobility as its exact mean: over the
        cell (1D P1), along each edge (P1 triangles, :func:`edge_flux`), else at the
        Gauss points."""
        if self.exact_mean(w) == "edge":
            return edge_flux(w, mu, v, self._cell_data(w, "edge"))
        return self.mobility(w) * ufl.inner(ufl.grad(mu), ufl.grad(v))

    def psi_cell_mean(self, w):
        """ψ = tanh w as the steady solve integrates it for its constraint ∫ψ: the
        exact cell mean of tanh w for 1D P1 (:func:`cell_mean_tanh`; where the mobility
        is the exact cell mean too), else tanh w at the Gauss points.  (The time
        stepper's ∫ψ stays the Gauss rule of its residual.)"""
        if not self._use_cell_mean(w):
            return ufl.tanh(w)
        return cell_mean_tanh(w, self._cell_data(w, "cell"))

    def gradient_psi(self, u0):
        """∇ψ = sech² w ∇w: ∇I_h(tanh w) for P1 on intervals and triangles (the exact
        mean of sech² w times ∇w, edge by edge on triangles), else at the Gauss points."""
        if self.exact_mean(u0) == "edge":
            return edge_gradient_tanh(u0, self._cell_data(u0, "edge"))
        return self.mobility(u0) * ufl.grad(u0)

    def constitutive(self, w, mu, z, x):
        return mu * z - self.mu_source(w, x) * z - ufl.inner(self.gradient_psi(w), ufl.grad(z))

    def mu_source(self, w, x):
        return w - self.physics.drive(tanh(w), x)

    def energy(self, w, x, dx):
        """F = ∫ f(ψ) + ½|∇ψ|²; on P1 triangles the gradient part (constant on each
        cell) is a second form with the one-point rule: a list of forms to be summed."""
        psi = ufl.tanh(w)
        grad_psi = self.gradient_psi(w)
        f = self.physics.potential(psi, x, entropic=w * psi - lncosh(w))
        gradient = 0.5 * ufl.inner(grad_psi, grad_psi)
        if self.exact_mean(w) != "edge":
            return (f + gradient) * dx
        return [f * self._zeroth_order_rule(w, dx), gradient * _centroid(dx.ufl_domain())]

    def forms(self, disc, w_n, mu_n, dt, scheme) -> MixedForms:
        u, dx, x = disc.u, disc.dx, disc.x
        w, mu = ufl.split(u)
        if disc.mesh.topology.dim == 2 and self.exact_mean(w) is None:
            log.warning(
                "entropy form on %s cells of degree %d: the mobility is taken at the Gauss "
                "points (the edge means need P1 triangles); saturated drums can crawl "
                "there (docs/stability.md, 'The R = 32 start')",
                ufl.domain.extract_unique_domain(w).ufl_cell().cellname(),
                _degree(w),
            )
        v, z = ufl.TestFunctions(disc.W)
        du = ufl.TrialFunction(disc.W)
        dw, _ = ufl.split(du)
        w_flux, mu_flux = scheme.flux_state(w, mu, w_n, mu_n)
        pointwise, edges = self._split_terms(w_flux, mu_flux, w, mu, v, z, x)
        gradients = [] if edges is None else [edges * _centroid(disc.mesh)]
        rate, lead = scheme.rate(w, w_n, dt, difference=tanh_difference)
        # d/dw (tanh w − tanh wₙ) = sech² w, written so (see the module docstring); the
        # scheme's older differences do not depend on w
        dtanh = sech2(w) * dw if isinstance(lead, float) and lead == 1.0 else lead * sech2(w) * dw
        dxm = self._zeroth_order_rule(w, dx)
        F = [rate * v * dxm + pointwise * dxm] + gradients
        J = [ufl.derivative(pointwise * dxm, u, du) + dtanh / dt * v * dxm]
        J += [ufl.derivative(g, u, du) for g in gradients]
        return MixedForms(
            residual=F if gradients else F[0],
            jacobian=J if gradients else J[0],
            energy=self.energy(w, x, dx),
            mass=ufl.tanh(w) * dxm,
            dx=dx,
        )

    def _split_terms(self, w_flux, mu_flux, w, mu, v, z, x):
        """The flux and constitutive integrands as (pointwise, edge terms or None).  On
        P1 triangles the edge terms (flux, ∇ψ·∇z) are constant on each cell: they go
        into a form of their own with the one-point rule, exact there and six times
        cheaper than the residual's degree-4 rule (one form may not mix rules in
        DOLFINx 0.9: :mod:`fem_drum.solver.assembly`)."""
        if self.exact_mean(w) != "edge":  # all of them, in their long-standing order
            return self.flux(w_flux, mu_flux, v) + self.constitutive(w, mu, z, x), None
        pointwise = mu * z - self.mu_source(w, x) * z
        edges = self.flux(w_flux, mu_flux, v) - ufl.inner(self.gradient_psi(w), ufl.grad(z))
        return pointwise, edges

    def semi_discrete_forms(self, disc, udot, shift):
        """The DAE in w: ψ̇ = sech² w ẇ in the conservation rows (see the base class);
        the same flux and constitutive terms as :meth:`forms`, at the current state
        (lists of forms on P1 triangles, as there)."""
        u, x = disc.u, disc.x
        w, mu = ufl.split(u)
        w_dot, _ = ufl.split(udot)
        v, z = ufl.TestFunctions(disc.W)
        pointwise, edges = self._split_terms(w, mu, w, mu, v, z, x)
        du = ufl.TrialFunction(disc.W)
        F = (sech2(w) * w_dot * v + pointwise) * self._zeroth_order_rule(w, disc.dx)
        J = ufl.derivative(F, u, du) + shift * ufl.derivative(F, udot, du)
        if edges is None:
            return F, J
        G = edges * _centroid(disc.mesh)  # no ẇ in it
        return [F, G], [J, ufl.derivative(G, u, du)]

    def mass_correction_forms(self, disc):
        """∫ tanh w and ∫ sech² w: w ← w + (Mₙ − M)/∫ sech² w after a converged step."""
        w, _ = ufl.split(disc.u)
        dxm = self._zeroth_order_rule(w, disc.dx)
        return ufl.tanh(w) * dxm, sech2(w) * dxm

    def _zeroth_order_rule(self, w, dx) -> ufl.Measure:
        """The measure of the terms without derivatives: the vertex rule on the domain
        of ``dx`` where lumped, else ``dx`` (the residual's Gauss rule)."""
        return vertex_rule(dx.ufl_domain()) if self.lumps(w) else dx

    # ------------------------------------------------------------ admissibility
    def row_scaling_forms(self, disc):
        """Rows of the conservation law scaled by ∫φᵢ / ∫ sech² w φᵢ (lumped): their
        entries all carry a factor sech² w, down to 1e-30 and below in saturated cores,
        where PETSc's LU would take the pivots for zero (it has an absolute threshold)."""
        if not self.row_scaling:
            return None
        w, _ = ufl.split(disc.u)
        v, _ = ufl.TestFunctions(disc.W)
        dxm = self._zeroth_order_rule(w, disc.dx)
        return sech2(w) * v * dxm, v * dxm


def _centroid(domain) -> ufl.Measure:
    """The one-point rule: exact for the terms that are constant on a P1 cell."""
    return ufl.Measure("dx", domain=domain, metadata={"quadrature_degree": 1})


def vertex_rule(domain) -> ufl.Measure:
    """The vertex rule (mass lumping on P1): each integrand at the cell's vertices."""
    return ufl.Measure(
        "dx", domain=domain, metadata={"quadrature_rule": "vertex", "quadrature_degree": 1}
    )


def _degree(w) -> int:
    """The polynomial degree of the space of w (a component of a mixed function)."""
    for op in ufl.algorithms.extract_coefficients(w):
        return op.ufl_element().embedded_superdegree
    raise ValueError("no coefficient in the expression")
