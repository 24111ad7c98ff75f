"""What a formulation is: the mixed residual of one way of writing the model.

A formulation turns the physics (:class:`fem_drum.physics.Physics`) into UFL forms on a
:class:`fem_drum.discretisation.Discretisation`: the residual of the conservation law
and of the constitutive equation for μ, their Jacobian, the free energy and ∫ψ.  It
also says how Newton keeps its iterates admissible (:meth:`Formulation.bounded_dofs`):
the degrees of freedom that must stay inside (−1, 1), if any.

The first component of the mixed unknown need not be ψ: :attr:`Formulation.unknown`
names it, :meth:`Formulation.psi_of` maps it to ψ (NumPy arrays and UFL) and
:meth:`Formulation.unknown_of` back (arrays).  Everything that reads ψ — diagnostics,
the step controller's increments, outputs — goes through :meth:`psi_of`; the state,
checkpoints and Newton's admissibility work on the unknown itself.  For ψ itself
(``unknown = "psi"``) these maps are the identity and nothing is recomputed.

The time scheme (:mod:`fem_drum.timestepping.schemes`) decides how the time derivative
is discretised (``scheme.rate``, in differences of the unknown) and at which time level
the flux is evaluated; the formulation decides what the flux and μ are.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from functools import reduce

import numpy as np
import ufl

from fem_drum.physics import Physics


@dataclass
class MixedForms:
    residual: ufl.Form
    jacobian: ufl.Form
    energy: ufl.Form
    mass: ufl.Form
    dx: ufl.Measure


class Formulation:
    """Base class: subclasses give :meth:`flux_terms`, :meth:`constitutive` and
    :meth:`mu_source`, and set ``name`` and ``bounded``."""

    name = ""
    # the first component of the mixed unknown: "psi" (ψ itself) or another variable
    # that psi_of maps to ψ
    unknown = "psi"
    # True: artanh ψ (or ln(1 ± ψ)) appears, and Newton's iterates must stay in (−1, 1)
    bounded = False
    # largest change of the unknown per Newton iteration (None: no cap)
    increment_cap: float | None = None
    # False: Newton's convergence is judged on the increments only (the residual of
    # the conservation rows is not a measure of the error, e.g. scaled by sech² w)
    residual_test = True
    # True: ∫ψ is nonlinear in the unknown, so Newton conserves it only to its
    # tolerance; after each converged step the unknown is shifted by the constant that
    # restores ∫ψ (mass_correction_forms)
    mass_correction = False
    # True: the discrete scheme has the energy law (F non-increasing up to Newton's
    # tolerance), and a step that raises F is rejected as a bad step
    energy_law = True
    # chord Newton re-assembles J where its factors are stale: after a capped iteration
    # or one that shrank ‖δ‖ by less than this factor (None: never)
    refresh_jacobian: float | None = None

    def __init__(self, physics: Physics):
        self.physics = physics

    def configure(self, scene) -> None:
        """Choices of the discretisation that depend on the scene, made once by the
        time stepper before the forms are built (none here)."""

    # --------------------------------------------------------- the equations
    def flux_terms(self, mobility, mu_flux, psi, v) -> list:
        """The spatial terms of the conservation law, tested with v (after ∂ψ/∂t v)."""
        raise NotImplementedError

    def constitutive(self, psi, mu, w, x):
        """The integrand of the equation for the auxiliary variable, tested with w."""
        raise NotImplementedError

    def mu_source(self, psi, x):
        """The local part of the auxiliary variable at a given ψ (μ₀ = it − ∇²ψ₀)."""
        raise NotImplementedError

    # -------------------------------------------------------------- the forms
    def forms(self, disc, psi_n, mu_n, dt, scheme) -> MixedForms:
        """Residual, Jacobian, energy and mass of one time step of ``scheme``."""
        u, dx, x = disc.u, disc.dx, disc.x
        psi, mu = ufl.split(u)
        v, w = ufl.TestFunctions(disc.W)
        psi_flux, mu_flux = scheme.flux_state(psi, mu, psi_n, mu_n)
        M = self.physics.mobility(psi_flux)
        rate, _ = scheme.rate(psi, psi_n, dt)
        terms = [rate * v, *self.flux_terms(M, mu_flux, psi, v)]
        F = reduce(operator.add, terms) * dx
        F += self.constitutive(psi, mu, w, x) * dx
        J = ufl.derivative(F, u, ufl.TrialFunction(disc.W))
        return MixedForms(
            residual=F, jacobian=J, energy=self.energy(psi, x, dx), mass=psi * dx, dx=dx
        )

    def semi_discrete_forms(self, disc, udot, shift) -> tuple[ufl.Form, ufl.Form]:
        """(F, J) of the semi-discrete DAE F(t, U, U̇) = 0 for an external integrator
        (PETSc TS, :mod:`fem_drum.timestepping.petsc_ts`): the conservation rows
        ∫ ψ̇ v + the flux terms at the current state, the constitutive rows algebraic
        (no U̇); ``udot`` a function on ``disc.W`` holding U̇, ``shift`` a constant σ,
        J = σ ∂F/∂U̇ + ∂F/∂U (PETSc's IJacobian).  The same :meth:`flux_terms` and
        :meth:`constitutive` as :meth:`forms`."""
        u, dx, x = disc.u, disc.dx, disc.x
        psi, mu = ufl.split(u)
        psi_dot, _ = ufl.split(udot)
        v, w = ufl.TestFunctions(disc.W)
        M = self.physics.mobility(psi)
        terms = [psi_dot * v, *self.flux_terms(M, mu, psi, v)]
        F = reduce(operator.add, terms) * dx + self.constitutive(psi, mu, w, x) * dx
        du = ufl.TrialFunction(disc.W)
        J = ufl.derivative(F, u, du) + shift * ufl.derivative(F, udot, du)
        return F, J

    def energy(self, psi, x, dx) -> ufl.Form:
        """The free energy F[ψ] = ∫ f(ψ) + ½|∇ψ|² (the model's Lyapunov functional)."""
        return (self.physics.potential(psi, x) + 0.5 * ufl.inner(ufl.grad(psi), ufl.grad(psi))) * dx

    def gradient_psi(self, u0):
        """∇ψ as a UFL expression of the unknown's first component."""
        return ufl.grad(u0)

    # ------------------------------------------------------ the unknown and ψ
    def psi_of(self, u0):
        """ψ from the first component of the unknown: NumPy values or UFL."""
        return u0

    def unknown_of(self, psi: np.ndarray) -> np.ndarray:
        """The first component of the unknown from ψ values (inverse of psi_of)."""
        return psi

    def log10_gap(self, u0: np.ndarray) -> np.ndarray:
        """log10(1 − |ψ|) from values of the unknown (−inf where ψ = ±1)."""
        with np.errstate(divide="ignore"):
            return np.log10(1.0 - np.abs(self.psi_of(u0)))

    def log_gaps(self, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ln(1 − ψ), ln(1 + ψ)) from values of the unknown: the distances to ±1 as
        logarithms (BDF2's guard,
        :func:`fem_drum.timestepping.schemes.extrapolation_admissible`)."""
        psi = self.psi_of(u0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log1p(-psi), np.log1p(psi)

    # ------------------------------------------------------------ admissibility
    @property
    def confined(self) -> bool:
        """Whether ψ must stay inside (−1, 1) (the logarithm of the potential, in ψ or
        through w = artanh ψ)."""
        return self.bounded or self.unknown != "psi"

    def bounded_dofs(self, disc) -> np.ndarray:
        """Owned entries of u that Newton must keep inside (−1, 1)."""
        if not self.bounded:
            return np.empty(0, np.int64)
        return disc.free_psi_dofs()

    def capped_dofs(self, disc) -> np.ndarray:
        """Owned entries of u whose Newton increment is capped at ``increment_cap``."""
        if self.increment_cap is None:
            return np.empty(0, np.int64)
        return disc.free_psi_dofs()

    def mass_correction_forms(self, disc) -> tuple[ufl.Form, ufl.Form] | None:
        """(∫ψ, ∫ dψ/du₀) as forms in the current state, for the constant shift of the
        unknown that restores ∫ψ (None: not needed, ∫ψ linear in the unknown)."""
        return None

    def row_scaling_forms(self, disc) -> tuple[ufl.Form, ufl.Form] | None:
        """(weight, reference): linear forms whose assembled vectors scale the rows of
        Newton's system by reference/weight where the weight is positive (None: no
        scaling).  For rows that degenerate with the state (see the entropy form)."""
        return None
