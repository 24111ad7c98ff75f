"""Axial modes about the steady radial state: the dispersion relation σ(k).

δψ = φ(x) e^{iky + σt} about ψ_s: since ∇μ_s = 0 the perturbation of the mobility
drops out, and the linearised mixed problem is

    σ φ = (M_s ν′)′ − k² M_s ν,   ν = f″(ψ_s) φ − φ″ + k² φ,   M_s = 1 − ψ_s²,

with the natural conditions φ′ = ν′ = 0 at the walls (40)–(41): for each k a
generalised eigenproblem A z = σ B z in z = (φ, ν), solved with SLEPc by shift-and-
invert.  f″ is UFL's derivative of the model's own f′, so every term of the scene
(c, d, e, …) is in it.

Structure used (and tested): with A_k = H + k², H = f″(ψ_s) − ∂²ₓ (Neumann), and the
mobility operator B_k = −∂ₓM_s∂ₓ + k²M_s ≥ 0, σ φ = −B_k A_k φ is similar to a
symmetric operator, so σ is real; for k > 0 the number of growing modes equals the
number of negative eigenvalues of A_k.  Hence
  - axial modes grow iff λ₀ = λ_min(H) < 0, for 0 < k < k_c = √(−λ₀);
  - σ ≤ M_max s(F − s) with F = max(−f″), s ≥ k²: a rigorous shift above the spectrum,
    so that the eigenvalue nearest the shift is the rightmost one;
  - as k → 0, σ_max(k)/k² → −⟨M_s⟩ dμ_s/d(mean) (the long-wave mode only moves mass
    along the axis); with a radially stable ψ_s, axial bands form iff dμ_s/d(mean) < 0.
The paper's necessary condition b + a q − 1/(1 − ψ_s²) > 0 somewhere is F > 0.

In the entropy variable (the steady state in w_s, :class:`SteadySolver` with
``unknown = "w"``) f″(ψ_s) = cosh² w_s − s′ reaches 1e34 in a saturated core and
M_s = sech² w_s 1e-34, so the perturbation is written in w as well, φ = sech² w_s η:
the linearisation of the entropy formulation's time step about w_s,

    σ ∫ S η v = −∫ M̄ ν′v′ − k² ∫ M̄ ν v,
    ∫ ν z = ∫ (1 − s′ S) η z + ∫ (Sη)′ z′ + k² ∫ S η z,      S = sech² w_s,

(M̄ the formulation's mobility: the exact cell mean of S for 1D P1; (Sη)′ UFL's
derivative of the formulation's ∇ψ), every coefficient O(1) or O(S).  The v rows, all
of whose entries carry S, are scaled by ∫φᵢ/∫ S φᵢ (in A and B alike: the same
pencil), so that no pivot is of size 1e-34.  λ₀ is that of H_w η = λ S η, the same
operator (H(Sη) = H_w η).  Mass-conserving k = 0 modes have ∫ S η = 0.  The
eigenfunctions returned are η, directions of w.

Where the scene's 2D time stepper lumps the mass (P1 triangles, a saturating scene:
:func:`fem_drum.scene.formulation.time_stepper_lumps`; ``lumped`` to choose), the steady
state and the pencil lump theirs too: the terms without x-derivatives on the vertex rule,
the axial mobility S at the nodes.  On the structured mesh of right triangles the 2D
lumped operator about a y-independent state is then the 1D pencil in x times the
three-point difference in y, exactly, so the pencil at k_h = 2 sin(k h_y/2)/h_y
(:func:`axial_wavenumber`) gives the 2D run's own rate of the mode cos(k y) — measured:
backward Euler steps of the 2D run decay at the pencil's rate to 3e-8 relative
(tests/test_stability.py).  With the consistent mass no such identity holds (the 2D mass
matrix is not a product); the pencil is then an approximation of the same order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import basix
import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.formulations.entropy import sech2
from fem_drum.log import get_logger
from fem_drum.scene import Scene
from fem_drum.stability.contact import (
    ContactLambda0,
    ContactSolveError,
    ContactSolver,
    resolved_lambda0,
)
from fem_drum.stability.steady import SteadySolver
from fem_drum.stability.walls import has_core, wall_lambda0

REGIMES = (
    "homogeneous",
    "radial only",
    "radial + axial bands",
    "axial bands only",
    "radially unstable",
    "no steady state found",  # e.g. saturation: 1 − |ψ_s| below double precision
)
_log = get_logger("stability.spectrum")
EPS_PREFIX = "fem_drum_eps_"
# entropy variable: sech² w_s and the mobility no smaller than this in the pencil (below
# it, i.e. |w_s| > 320, they would underflow to 0 and leave zero rows)
MOBILITY_FLOOR = 1e-280
# how λ₀ is computed (RadialStability.lambda0_method)
LAMBDA0_METHODS = ("pencil", "walls", "contacts", "auto")
# λ₀ within this of 0 counts as 0 (marginal: b = 1 at a = 0), rates likewise
LAMBDA_TOL = 1e-9


# the tolerance of the rough first solve when the bound is too far above the spectrum
ROUGH_TOL = 1e-6
# where even that fails: loose solves that lower the shift by 10× per stage
CASCADE_TOL = 1e-3
CASCADE_STAGES = 8


def axial_wavenumber(k: float, h_y: float) -> float:
    """The wavenumber of the 1D pencil that gives the 2D lumped P1 run's rate of the
    axial mode cos(k y) on axial spacing ``h_y``: k_h = 2 sin(k h_y/2)/h_y, whose k_h²
    is the three-point difference's eigenvalue (k² (1 − (k h_y)²/12 + …))."""
    return 2.0 * math.sin(0.5 * k * h_y) / h_y


class EigenSolveError(RuntimeError):
    """SLEPc converged fewer eigenvalues than asked for."""


@dataclass
class Dispersion:
    """σ_max(k) of axial modes about ψ_s, and the most unstable mode."""

    k: np.ndarray
    sigma: np.ndarray
    k_star: float  # nan when no mode grows
    sigma_star: float
    k_cut: float  # σ_max > 0 for 0 < k < k_cut (0 when stable)
    lambda0: float  # λ_min(f″(ψ_s) − ∂²ₓ)
    mu_slope: float  # dμ_s / d(mean)
    condition: float  # max over x of −f″(ψ_s): the paper's b + a q − 1/(1 − ψ_s²)
    radial_rate: float  # rightmost mass-conserving k = 0 rate (< 0: ψ_s radially stable)
    x: np.ndarray = field(repr=False)
    psi_s: np.ndarray = field(repr=False)
    phi: np.ndarray = field(repr=False)  # eigenfunction at k* (max |φ| = 1), else at k[0]
    regime: str = ""
    # the unknown of the steady state (w_s in the entropy variable, else ψ_s); φ is then
    # the eigenfunction in that unknown (η = δw)
    unknown_s: np.ndarray | None = field(default=None, repr=False)
    unknown: str = "psi"

    @property
    def wavelength(self) -> float:
        """λ* = 2π/k* of the fastest-growing axial mode (nan when none grows)."""
        return 2 * math.pi / self.k_star if self.k_star > 0 else float("nan")

    mean_mobility: float = float("nan")  # ⟨M_s⟩ = ⟨1 − ψ_s²⟩

    @property
    def long_wave_slope(self) -> float:
        """lim σ(k)/k² for k → 0, predicted from mass conservation: −⟨M_s⟩ dμ_s/dmean."""
        return -self.mean_mobility * self.mu_slope


class RadialStability(SteadySolver):
    """The steady radial state of a scene (:class:`SteadySolver`) and the growth rates
    of its axial modes: the eigenproblems, their bounds and the classification.

    ``eps_tol`` is the SLEPc tolerance of every eigen solve; options under the prefix
    ``EPS_PREFIX`` override the solver's settings.  ``lumped``: the mass of the steady
    state and of the pencil (:class:`SteadySolver`; the module docstring).
    """

    def __init__(
        self,
        scene: Scene,
        comm: MPI.Comm = MPI.COMM_WORLD,
        eps_tol: float = 1e-11,
        unknown: str | None = None,
        lumped: bool | None = None,
        lambda0_method: str = "pencil",
    ):
        super().__init__(scene, comm, unknown, lumped=lumped)
        self.eps_tol = eps_tol
        self.lambda0_method = lambda0_method
        self._scale = None  # left scaling of the pencil's v rows (entropy variable)
        if self.entropy:
            self._eigen_forms_w()
        else:
            self._eigen_forms()

    # -------------------------------------------------------------- eigenproblems
    def _eigen_forms(self):
        el = basix.ufl.element("Lagrange", self.mesh.basix_cell(), self.domain.degree)
        self.W = fem.functionspace(self.mesh, basix.ufl.mixed_element([el, el]))
        self._phi_space, self._phi_map = self.W.sub(0).collapse()
        self.k2 = fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        phi, nu = ufl.TrialFunctions(self.W)
        v, w = ufl.TestFunctions(self.W)
        s = ufl.variable(self.psi)
        self.fpp = ufl.diff(self.physics.fprime(s, self.x), s)
        M = self.physics.mobility(self.psi)
        self.M = M
        dx, k2, g = self.dx, self.k2, ufl.grad
        a = (
            -M * ufl.inner(g(nu), g(v))
            - k2 * M * nu * v
            + nu * w
            - self.fpp * phi * w
            - ufl.inner(g(phi), g(w))
            - k2 * phi * w
        ) * dx
        self._A = fem.form(a)
        self._B = fem.form(phi * v * dx)
        self.Amat = fpetsc.create_matrix(self._A)
        self.Bmat = fpetsc.assemble_matrix(self._B)
        self.Bmat.assemble()
        # H = f″(ψ_s) − ∂²ₓ on the ψ space (symmetric), and its mass matrix
        u, z = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        self._H = fem.form((self.fpp * u * z + ufl.inner(g(u), g(z))) * dx)
        self.Hmat = fpetsc.create_matrix(self._H)
        self.Mmat = fpetsc.assemble_matrix(fem.form(u * z * dx))
        self.Mmat.assemble()
        self._mob_integral = fem.form(M * dx)
        self._probe = fem.Function(self._phi_space)
        self._probe_forms = (fem.form(self._probe * dx), fem.form(abs(self._probe) * dx))
        X, _ = basix.make_quadrature(basix.CellType.interval, self.qdeg)
        self._fpp_expr = fem.Expression(self.fpp, X)
        self._M_expr = fem.Expression(M, X)

    def _eigen_forms_w(self):
        """The pencil in (η, ν), η = δw (see the module docstring)."""
        el = basix.ufl.element("Lagrange", self.mesh.basix_cell(), self.domain.degree)
        self.W = fem.functionspace(self.mesh, basix.ufl.mixed_element([el, el]))
        self._phi_space, self._phi_map = self.W.sub(0).collapse()
        self.k2 = fem.Constant(self.mesh, PETSc.ScalarType(0.0))
        form, w_s, x = self.formulation, self.u, self.x
        eta, nu = ufl.TrialFunctions(self.W)
        v, z = ufl.TestFunctions(self.W)
        # where sech² w_s underflows (|w_s| > 354: a q ≳ 350, e.g. a = 1 at R = 32) it is
        # floored at MOBILITY_FLOOR: those rows, scaled, stay σ η = … of size O(1),
        # and the rates they add are of the size of the floor
        S = ufl.max_value(sech2(w_s), MOBILITY_FLOOR)
        M = ufl.max_value(form.mobility(w_s), MOBILITY_FLOOR)
        self.M = M
        dx, dxm, k2, g = self.dx, self.dxm, self.k2, ufl.grad
        # the linearised local part (1 − s′ S) η and ∇ψ's derivative (Sη)′, from UFL
        dlocal = ufl.derivative(form.mu_source(w_s, x), w_s, eta)
        dgrad = ufl.derivative(form.gradient_psi(w_s), w_s, eta)
        # lumped (the 2D run's mass, ``self.lumped``): the terms without x-derivatives on
        # the vertex rule, the axial flux's mobility S at the nodes as on the 2D mesh's
        # axial edges
        M_axial = S if self.lumped else M
        # one form per quadrature rule (DOLFINx 0.9: fem_drum.solver.assembly)
        a = [
            (-M * ufl.inner(g(nu), g(v)) - ufl.inner(dgrad, g(z))) * dx,
            (-k2 * M_axial * nu * v + nu * z - dlocal * z - k2 * S * eta * z) * dxm,
        ]
        self._A = [fem.form(f) for f in self._per_rule(a)]
        self._B = fem.form(S * eta * v * dxm)
        self.Amat = fpetsc.create_matrix(self._A[0])
        self.Bmat = fpetsc.create_matrix(self._B)
        # the v-row scaling ∫φᵢ / ∫ S φᵢ on W (1 on the ν rows' partner z rows)
        self._row_forms = (fem.form(S * v * dxm), fem.form(v * dxm))
        # H_w η = λ S η on the w space
        u, zz = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        h = [
            ufl.inner(ufl.derivative(form.gradient_psi(w_s), w_s, u), g(zz)) * dx,
            ufl.derivative(form.mu_source(w_s, x), w_s, u) * zz * dxm,
        ]
        self._H = [fem.form(f) for f in self._per_rule(h)]
        self.Hmat = fpetsc.create_matrix(self._H[0])
        self._HB = fem.form(S * u * zz * dxm)
        self.Mmat = fpetsc.create_matrix(self._HB)
        self._mob_integral = fem.form(M * dx)
        self._probe = fem.Function(self._phi_space)
        self._probe_forms = (
            fem.form(S * self._probe * dxm),
            fem.form(abs(S * self._probe) * dxm),
        )
        # f″(ψ_s) = cosh² w_s − s′ = (1 − s′ S)/S (finite for |w| < 350)
        psi = ufl.variable(ufl.tanh(w_s))
        ds = ufl.diff(self.physics.drive(psi, x), psi)
        self.fpp = (1 - ds * S) / S
        X, _ = basix.make_quadrature(basix.CellType.interval, self.qdeg)
        self._fpp_expr = fem.Expression(self.fpp, X)
        self._M_expr = fem.Expression(M, X)

    def _assemble_pencil(self, A, B, a_forms, b_form, scale_rows: bool):
        """A, B ← the forms at the current state (``a_forms`` a list, summed); in the
        entropy variable the v rows of both scaled by ∫φᵢ/∫ S φᵢ (``scale_rows``)."""
        A.zeroEntries()
        for form in a_forms:  # DOLFINx adds into the matrix (the same cell sparsity)
            fpetsc.assemble_matrix(A, form)
        A.assemble()
        if b_form is not None:
            B.zeroEntries()
            fpetsc.assemble_matrix(B, b_form)
            B.assemble()
        if scale_rows:
            d = self._row_scaling()
            A.diagonalScale(L=d)
            B.diagonalScale(L=d)

    def _row_scaling(self) -> PETSc.Vec:
        weight, ref = (fpetsc.assemble_vector(f) for f in self._row_forms)
        for vec in (weight, ref):
            vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        wt, rf = weight.getArray(readonly=True), ref.getArray(readonly=True)
        d = np.ones_like(rf)
        ok = (wt > 0) & (rf > 0)
        d[ok] = rf[ok] / wt[ok]
        if self._scale is None:
            self._scale = weight.duplicate()
        self._scale.getArray()[:] = d
        weight.destroy()
        ref.destroy()
        return self._scale

    def _extreme(self, expr, op) -> float:
        cells = np.arange(self.mesh.topology.index_map(1).size_local, dtype=np.int32)
        vals = expr.eval(self.mesh, cells)
        local = float(op(vals)) if vals.size else (-np.inf if op is np.max else np.inf)
        return self.comm.allreduce(local, op=MPI.MAX if op is np.max else MPI.MIN)

    def condition(self) -> float:
        """max over the quadrature points of −f″(ψ_s): positive somewhere is the
        paper's necessary condition for axial instability."""
        self._require_state()
        return -self._extreme(self._fpp_expr, np.min)

    @property
    def lambda0_method(self) -> str:
        """How :meth:`lambda0` (and so k_c and the regime) is computed: "pencil" (the
        eigenproblem in the state's own unknown, the default), "walls" (the saturated
        cores as walls, :meth:`lambda0_walls`), "contacts" (walls at contacts placed by
        a contact-fitted steady state, :meth:`lambda0_contacts`) or "auto" (contacts
        where the state's cores saturate far enough for them, walls where it has a
        core that does not, :meth:`saturated`, else the pencil)."""
        return self._lambda0_method

    @lambda0_method.setter
    def lambda0_method(self, method: str) -> None:
        if method not in LAMBDA0_METHODS:
            raise ValueError(f"lambda0_method = {method!r}: one of {', '.join(LAMBDA0_METHODS)}")
        self._lambda0_method = method

    def saturated(self) -> bool:
        """Whether the steady state has a saturated core (a node with sech w_s below
        :data:`~fem_drum.stability.walls.G_MIN`: f″ ≥ 1e8 there)."""
        self._require_state()
        return has_core(*self.gather_unknown())

    def lambda0(self) -> float:
        """λ_min of H = f″(ψ_s) − ∂²ₓ with ∂ₓ = 0 at the walls, by :attr:`lambda0_method`."""
        used = self.lambda0_used()
        if used == "contacts":
            return self.lambda0_contacts()
        return self.lambda0_walls() if used == "walls" else self.lambda0_pencil()

    def lambda0_used(self) -> str:
        """The method :meth:`lambda0` takes for the current state: "auto" resolved
        (contacts where :meth:`contacts` succeeds, walls where the state saturates
        otherwise, else the pencil)."""
        if self._lambda0_method != "auto":
            return self._lambda0_method
        # once per state: σ_max asks for every k, and saturated() gathers the state
        cached = getattr(self, "_used", None)
        if cached is not None and cached[0] is self.state:
            return cached[1]
        used = "contacts"
        if not self.saturated():
            used = "pencil"
        else:
            try:
                self.contacts()
            except (ContactSolveError, ValueError) as exc:
                _log.info(f"λ₀ by walls: no contact-fitted state ({exc})")
                used = "walls"
        self._used = (self.state, used)
        return used

    def numpy_drive(self):
        """s(ψ, x) and ∂s/∂ψ at the current parameters, NumPy (real or complex)."""
        p, phys = self.parameters(), self.physics
        fixed = dataclasses.replace(phys, live=frozenset(), **p)

        def s_prime(xq, psi):
            return fixed.drive(psi + 1j * 1e-30, xq).imag / 1e-30

        return fixed, s_prime

    def contacts(self) -> ContactLambda0:
        """The state's contact-fitted counterpart (:mod:`fem_drum.stability.contact`:
        the cores ψ = ±1, the contacts unknowns, P1 in ψ on the free regions) and its
        λ₀ (walls at those contacts) on fitted meshes halved until λ₀ settles; cached
        for the current state.  Raises :class:`~fem_drum.stability.contact.
        ContactSolveError` (or ValueError) where the state has no core or a core whose
        w falls below :data:`~fem_drum.stability.contact.W_MIN`.  NumPy on the
        gathered nodal values: every rank computes the same."""
        self._require_state()
        cached = getattr(self, "_contacts", None)
        if cached is not None and cached[0] is self.state:
            if isinstance(cached[1], Exception):
                raise cached[1]
            return cached[1]
        fixed, s_prime = self.numpy_drive()
        x, w = self.gather_unknown()
        if not self.entropy:
            w = np.arctanh(np.clip(w, -1.0 + 1e-16, 1.0 - 1e-16))
        solver = ContactSolver(fixed.drive, self.physics.interval, self.state.mean)
        try:
            out = resolved_lambda0(solver, x, w, self.state.mu, s_prime)
        except (ContactSolveError, ValueError) as exc:
            self._contacts = (self.state, exc)
            raise
        self._contacts = (self.state, out)
        return out

    def lambda0_contacts(self) -> float:
        """λ₀ with walls at the contacts of the contact-fitted state (:meth:`contacts`):
        no dependence on where the contacts fall among this mesh's nodes."""
        return self.contacts().value

    def lambda0_pencil(self) -> float:
        """λ₀ of the pencil in the state's unknown (symmetric in ψ; H_w η = λ S η in w;
        the shift below min f″ ≤ λ_min makes the nearest eigenvalue the smallest)."""
        self._require_state()
        if self.entropy:  # H_w η = λ S η: not symmetric in this form
            self._assemble_pencil(self.Hmat, self.Mmat, self._H, self._HB, False)
            shift = -self.condition() - 1.0
            values, _ = self._eig(self.Hmat, self.Mmat, shift, nev=1, space=self.V)
            return float(values.min())
        self.Hmat.zeroEntries()
        fpetsc.assemble_matrix(self.Hmat, self._H)
        self.Hmat.assemble()
        shift = -self.condition() - 1.0
        values, _ = self._eig(self.Hmat, self.Mmat, shift, nev=1, hermitian=True)
        return float(values.min())

    def lambda0_walls(self) -> float:
        """λ₀ with the saturated cores as walls (:func:`~fem_drum.stability.walls.
        wall_lambda0`): the same operator discretised in δψ on the free regions, with a
        Dirichlet wall at each core's contact placed inside its cell; its error depends
        far less on where the contacts fall among the nodes than :meth:`lambda0`'s
        (docs/stability.md, "λ₀ with walls").  NumPy on the gathered nodal values."""
        self._require_state()
        x, u = self.gather_unknown()
        if not self.entropy:
            u = np.arctanh(np.clip(u, -1.0 + 1e-16, 1.0 - 1e-16))
        _, s_prime = self.numpy_drive()
        return wall_lambda0(x, u, s_prime)

    def _upper_bound(self, k: float) -> float:
        """A rigorous upper bound of σ at wavenumber k: M_max max_{s≥k²} s(F − s)."""
        F = self.condition()
        if F <= k * k:
            return 0.0  # f″ + k² ≥ 0: A_k ≥ 0, nothing grows
        s = max(F / 2, k * k)
        return self._extreme(self._M_expr, np.max) * s * (F - s)

    def rates(self, k: float, nev: int = 1, vectors: bool = False):
        """The ``nev`` rightmost growth rates σ at axial wavenumber k (descending),
        and (``vectors``) the φ parts of their eigenvectors as functions on V."""
        self._require_state()
        self.k2.value = k * k
        if self.entropy:
            self._assemble_pencil(self.Amat, self.Bmat, self._A, self._B, True)
        else:
            self.Amat.zeroEntries()
            fpetsc.assemble_matrix(self.Amat, self._A)
            self.Amat.assemble()
        bound = self._upper_bound(k)
        shift = 1.05 * bound + 1e-6 * (1.0 + k * k)
        try:
            values, vecs = self._eig(self.Amat, self.Bmat, shift, nev=nev, vectors=vectors)
        except EigenSolveError:
            values, vecs = self._rates_below(shift, k, nev, vectors)
        if not vectors:
            return values
        funcs = []
        for vec in vecs:
            f = fem.Function(self._phi_space)
            f.x.array[:] = vec[self._phi_map]
            f.x.scatter_forward()
            funcs.append(f)
        return values, funcs

    def _rates_below(self, shift, k, nev, vectors):
        """The rightmost rates when the bound ``shift`` lies far above the spectrum
        (strong segregation: F ~ 100), where the rightmost θ = 1/(σ − shift) are
        relatively too close to converge: a loose solve at the shift finds the
        rightmost σ to ≈ tol·(shift − σ), then a shift just above it (100 tol times the
        gap: all eigenvalues lie below it) resolves it.  Where even the loose solve at
        ROUGH_TOL fails (shift 1.4e4 at a = 0.3, R = 32, where σ ~ 1), the shift is
        lowered in stages of the looser CASCADE_TOL, each leaving a tenth of the gap,
        until the full solve converges; its answer must lie below the shift."""
        margin0 = 1e-6 * (1.0 + k * k)
        target, tol = shift, ROUGH_TOL
        for _ in range(CASCADE_STAGES):
            try:
                rough, _ = self._eig(self.Amat, self.Bmat, target, nev=1, tol=tol)
            except EigenSolveError:
                if tol >= CASCADE_TOL:
                    raise
                tol = CASCADE_TOL
                continue
            target = rough[0] + 100 * tol * (target - rough[0]) + margin0
            try:
                values, vecs = self._eig(self.Amat, self.Bmat, target, nev=nev, vectors=vectors)
            except EigenSolveError:
                tol = CASCADE_TOL
                continue
            if values[0] >= target:
                raise EigenSolveError(
                    f"the rightmost rate {values[0]:g} lies above the lowered shift "
                    f"{target:g} (k = {k:g})"
                )
            return values, vecs
        raise EigenSolveError(
            f"no rightmost rate below the shift {shift:g} in {CASCADE_STAGES} stages (k = {k:g})"
        )

    def run_wavenumber(self, k: float) -> float:
        """The wavenumber at which σ is the scene's 2D run's own rate of cos(k y): k_h of
        the run's axial spacing where the pencil is lumped (the module docstring), else
        k itself."""
        d = self.scene.domain
        if self.lumped and d.L is not None:
            return axial_wavenumber(k, d.L / d.cells()[1])
        return k

    def sigma_max(self, k: float) -> float:
        """The rightmost growth rate at k > 0: of the contact-fitted state's free regions
        where λ₀ comes from it (:meth:`contacts`,
        :meth:`~fem_drum.stability.contact.ContactState.sigma`), else of the pencil.
        In a saturated core the w pencil also has modes of η alone, δψ = sech² w_s η of
        relative size e^{−2W}, which decay at about −k² − (a radial rate) and can be its
        rightmost (R = 8, a = 1, k = 1: −1.1737 at x = ±8, where δψ/η ≤ 3e-11; the
        interface mode −1.513 on 5120 cells, fitted −1.5005; docs/stability.md)."""
        if self.lambda0_used() == "contacts":
            try:
                return self.contacts().state.sigma(k, self.numpy_drive()[1])
            except ValueError as exc:  # a large region with growing modes
                _log.warning(f"σ({k:g}) from the w pencil: {exc}")
        return float(self.rates(k)[0])

    def radial_rate(self) -> float:
        """The rightmost k = 0 rate of mass-conserving perturbations (∫φ = 0): < 0
        when ψ_s is radially stable.  (The σ = 0 mode that changes the mass, ν = const,
        is left out.)  nan if none of the rightmost rates found has one."""
        return self._radial_mode()[0]

    def _radial_mode(self):
        """(rate, φ) of the rightmost mass-conserving k = 0 mode.  A saturated core
        splits the drum into regions that exchange mass only through mobilities of
        e^{−2|w_s|}: each region then has a rate 0 to rounding (R = 64, a = 0.03:
        −5.1e-13 and −6.2e-13; R = 16: 8.9e-15 and −3.4e-10), and the solver returns two
        mixtures of the mass mode (σ = 0) and the exchange mode, which has ∫φ = 0 like
        every mode with σ ≠ 0.  For two rates that agree to LAMBDA_TOL the mode is the
        combination of their vectors with ∫φ = 0, and its rate that of the vector less
        mixed with the mass mode."""
        for nev in (3, 6):
            values, funcs = self.rates(0.0, nev=nev, vectors=True)
            masses = [self._mass_of(f) for f in funcs]
            best = (float("nan"), None)
            for s, f, (total, size) in zip(values, funcs, masses):
                if abs(total) < 1e-6 * size and not s <= best[0]:
                    best = (float(s), f)
            ratio = [abs(total) / size if size > 0 else np.inf for total, size in masses]
            for i in range(len(values)):
                for j in range(i + 1, len(values)):
                    # the exchange mode's rate: the vector less mixed with the mass mode
                    s = values[i] if ratio[i] <= ratio[j] else values[j]
                    gap = abs(values[i] - values[j])
                    if gap > LAMBDA_TOL * max(1.0, abs(s)) or s <= best[0]:
                        continue
                    mi, mj = masses[i][0], masses[j][0]
                    f = fem.Function(self._phi_space)
                    f.x.array[:] = mj * funcs[i].x.array - mi * funcs[j].x.array
                    total, size = self._mass_of(f)
                    if size > 0 and abs(total) < 1e-6 * size:
                        best = (float(s), f)
            if not np.isnan(best[0]):
                return best
        return best

    def _mass_of(self, f):
        """(∫φ, ∫|φ|) of the ψ part φ of a mode given as a function on the φ space."""
        self._probe.x.array[:] = f.x.array
        return tuple(
            self.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM) for form in self._probe_forms
        )

    def stabilise(self, amplitude: float = 0.05, tol: float = 1e-10) -> bool:
        """If ψ_s is radially unstable, follow the dynamics off it: start the time
        stepper from ψ_s + amplitude·φ (φ its unstable mode, max |φ| = 1), relax to a
        steady state and polish it with Newton.  Returns whether it moved."""
        rate, phi = self._radial_mode()
        if not rate > LAMBDA_TOL:
            return False
        self.relax_from(phi, amplitude, tol)
        return True

    def _eig(self, A, B, shift, nev=1, hermitian=False, vectors=False, space=None, tol=None):
        from slepc4py import SLEPc

        eps = SLEPc.EPS().create(self.comm)
        eps.setOperators(A, B)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP if hermitian else SLEPc.EPS.ProblemType.GNHEP)
        eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
        eps.setDimensions(nev=nev, ncv=max(20, 2 * nev + 10))
        eps.setTolerances(self.eps_tol if tol is None else tol, 500)
        eps.setTarget(shift)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(shift)
        st.setMatStructure(PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        ksp = st.getKSP()
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        eps.setOptionsPrefix(EPS_PREFIX)
        eps.setFromOptions()
        eps.solve()
        n = eps.getConverged()
        if n < nev:
            eps.destroy()
            raise EigenSolveError(
                f"SLEPc found {n} of {nev} eigenvalues near the shift {shift:g} "
                f"(a = {self.parameters()['a']:g}, b = {self.parameters()['b']:g})"
            )
        vec = fem.Function(space if space is not None else self.V if hermitian else self.W)
        vi = vec.x.petsc_vec.duplicate()
        pairs = []
        for i in range(n):
            lam = eps.getEigenpair(i, vec.x.petsc_vec, vi)
            values = None
            if vectors:
                vec.x.scatter_forward()
                values = vec.x.array.copy()
            pairs.append((lam, values))
        eps.destroy()
        vi.destroy()
        pairs.sort(key=lambda p: abs(p[0].real - shift))  # nearest the shift first
        # only the pairs returned must be real: shift-and-invert also converges some far
        # from the shift, e.g. of size 1/sech² w_s (1e19) in a saturated core, whose
        # imaginary parts are rounding of that size
        for lam, _ in pairs[:nev]:
            if abs(lam.imag) > 1e-8 * max(1.0, abs(lam.real)):
                raise RuntimeError(f"complex growth rate {lam} (the spectrum should be real)")
        values = np.array([p[0].real for p in pairs[:nev]])
        return values, [p[1] for p in pairs[:nev]]

    # ------------------------------------------------------------------ results
    def dispersion(self, ks=None, points: int = 24, rates: bool = True) -> Dispersion:
        """σ_max at the wavenumbers ``ks`` (default: ``points`` values up to 1.5 k_c, or
        up to 1 when nothing grows; ``ks=()`` for none), and the most unstable k*:
        the best of ``points`` samples of (0, k_c), refined by bounded Brent
        maximisation between its neighbours; with its eigenfunction.

        ``rates=False`` (only where λ₀ > 0): no eigen solve of the pencil; σ, the
        radial rate and φ are NaN and the regime follows from λ₀ alone.  σ(k) is an
        eigenvalue of −K_k (H + k²), K_k = −∂ₓ M_s ∂ₓ + k² M_s ≥ 0 (M_s ≥ 0 the
        mobility), so where H + k² ≥ λ₀ + k² > 0 it is similar to the eigenvalues of
        −(H + k²)^{1/2} K_k (H + k²)^{1/2} ≤ 0: nothing grows at any k, k = 0 included
        (for saturated cores whose pencil rates do not converge: λ₀ by walls)."""
        self._require_state()
        lam0 = self.lambda0()
        if not rates and not lam0 > LAMBDA_TOL:
            raise ValueError(
                f"rates=False needs λ₀ > 0 (the regime then follows from it); λ₀ = {lam0:.6g}"
            )
        k_cut = math.sqrt(-lam0) if lam0 < -LAMBDA_TOL else 0.0
        if ks is None:
            top = 1.5 * k_cut if k_cut > 0 else 1.0
            ks = np.linspace(top / points, top, points)
        ks = np.asarray(ks, dtype=float)
        nan = float("nan")
        sig = np.array([self.sigma_max(k) if rates else nan for k in ks])
        k_star, s_star = nan, nan
        if k_cut > 0:
            from scipy.optimize import minimize_scalar

            grid = k_cut * np.arange(1, points + 1) / (points + 1)
            values = [self.sigma_max(k) for k in grid]
            i = int(np.argmax(values))
            lo = grid[i - 1] if i > 0 else 0.5 * grid[0]
            hi = grid[i + 1] if i + 1 < points else 0.5 * (grid[-1] + k_cut)
            res = minimize_scalar(
                lambda k: -self.sigma_max(k),
                bounds=(lo, hi),
                method="bounded",
                options={"xatol": 1e-7 * k_cut},
            )
            k_star, s_star = (float(res.x), -float(res.fun))
            if s_star < values[i]:
                k_star, s_star = float(grid[i]), float(values[i])
        x, psi_vals = self.gather()
        phi_vals = np.full(x.size, nan)
        if rates:  # x then from φ's own space
            k_phi = k_star if k_cut > 0 else (float(ks[0]) if ks.size else 0.1)
            _, (phi,) = self.rates(k_phi, vectors=True)
            x, phi_vals = self.gather(phi)
            phi_vals = phi_vals / phi_vals[np.argmax(np.abs(phi_vals))]
        _, unknown_vals = self.gather_unknown()
        mob = self.comm.allreduce(fem.assemble_scalar(self._mob_integral), op=MPI.SUM)
        out = Dispersion(
            k=ks,
            sigma=sig,
            k_star=k_star,
            sigma_star=s_star,
            k_cut=k_cut,
            lambda0=lam0,
            mu_slope=self.mu_slope(),
            condition=self.condition(),
            radial_rate=self.radial_rate() if rates else nan,
            x=x,
            psi_s=psi_vals,
            phi=phi_vals,
            mean_mobility=mob / self.volume,
            unknown_s=unknown_vals,
            unknown=self.unknown,
        )
        out.regime = self.classify(out, psi_vals)
        return out

    def classify(self, d: Dispersion, psi_vals: np.ndarray) -> str:
        uniform = np.ptp(psi_vals) < 1e-9
        if d.radial_rate > LAMBDA_TOL:
            return "radially unstable"
        grows = d.k_cut > 0
        if uniform:
            return "axial bands only" if grows else "homogeneous"
        return "radial + axial bands" if grows else "radial only"

    def destroy(self):
        super().destroy()
        for m in (self.Amat, self.Bmat, self.Hmat, self.Mmat):
            m.destroy()
        if self._scale is not None:
            self._scale.destroy()
