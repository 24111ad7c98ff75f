"""Time schemes: one object per scheme, deciding how the time derivative is discretised
and where in time the flux is evaluated.

Each step solves D_t ψ v + flux(ψ_f, μ_f)·∇v = 0 together with the constitutive
equation at the new time level (μ is algebraic: no scheme carries it as history).  The
scheme gives the discrete derivative D_t ψ (:meth:`rate`, written in differences of
the unknown so that a formulation whose ψ is nonlinear in its unknown — the entropy
form's tanh w − tanh wₙ — keeps its cancellation-free difference) and (ψ_f, μ_f)
(:meth:`flux_state`):

- :class:`BackwardEuler` — D_t ψ = (ψ − ψₙ)/Δt, ψ_f = ψ, μ_f = μ (first order,
  L-stable; its local error estimate is the step controller's);
- :class:`Theta` — ψ_f = θψ + (1 − θ)ψₙ, μ_f = θμ + (1 − θ)μₙ (the θ-method of the
  DOLFINx Cahn–Hilliard demo; θ = ½ is second order but not L-stable; fixed steps);
- :class:`BDF2` — variable-coefficient BDF2, L-stable, second order, started by one
  backward Euler step: with ω = Δtₙ/Δtₙ₋₁,

      D_t ψ = [a (ψ − ψₙ) − b (ψₙ − ψₙ₋₁)]/Δtₙ,   a = (1 + 2ω)/(1 + ω),  b = ω²/(1 + ω)

  (a − b = 1: the coefficients of ψ, ψₙ, ψₙ₋₁ sum to zero, so v = 1 conserves ∫ψ
  exactly as backward Euler does).  Zero-stable for ω < 1 + √2; the controller grows a
  step by at most 2.  Where the flux is small, a step lands near the extrapolation
  ψ* = ψₙ + (b/a)(ψₙ − ψₙ₋₁), which BDF2 — unlike backward Euler, whose ψ* is ψₙ —
  can push past ±1 where ψ saturates fast; with a bounded ψ (the artanh and entropy
  forms) the step then has no admissible solution (in w: a single node thrown to
  w ≈ 60 … 80 and Newton failing at any Δt, measured at R = 64).  A step whose ψ*
  leaves (−1, 1) at some node is taken as a backward Euler step instead (``guard``;
  counted in ``fallbacks``), judged by the same BDF2 error estimate (docs/performance.md,
  "Presets": judging it by backward Euler's, or taking it as backward Euler already
  when ψ* closes half the distance to ±1, multiplied the steps of strongly driven runs).
  It carries history — the unknown at tₙ₋₁ and Δtₙ₋₁ — which the
  checkpoint carries too (:meth:`BDF2.state`, the field ``<unknown>_nm1``).

The interface the time loop uses (:class:`~fem_drum.timestepping.Simulation`):
``bind(space, mesh)`` once, before the forms are built; ``rate``/``flux_state`` in the
forms; ``prepare(dt)`` before each try; ``accepted(unknown_n, dt)`` when a step is
taken (before ψₙ's slot moves on) and ``undo()`` when an accepted step is taken back;
``reset()`` to start again (one-step start); ``state()``/``restore()`` and
``history_field()`` for checkpoints.  A scheme that owns the whole step (a PETSc TS
peer) would take the place of the loop instead, on the same forms.

A new scheme is a class here with ``name``, ``order``, ``rate`` and ``flux_state``,
chosen in :func:`make_scheme` from the scene's ``time.scheme``.
"""

from __future__ import annotations

import numpy as np


def _difference(a, b):
    return a - b


class OneStep:
    """What the one-step schemes share: no history, nothing to checkpoint."""

    order = 1
    needs_previous_mu = False
    # the scheme has a discrete energy law (backward Euler: F(ψ) non-increasing), so a
    # step that raises F beyond Newton's noise is a bad step
    energy_law = True
    history = False

    def bind(self, space, mesh) -> None:
        pass

    def rate(self, u, u_n, dt, difference=_difference):
        """(D_t ψ, lead): the discrete time derivative as UFL, and the coefficient of
        difference(u, uₙ)/Δt in it (the Jacobian's time term is lead · d/du)."""
        return difference(u, u_n) / dt, 1.0

    def prepare(self, dt: float) -> None:
        pass

    def accepted(self, unknown_n: np.ndarray, dt: float) -> None:
        pass

    def undo(self) -> None:
        pass

    def reset(self) -> None:
        pass

    def started(self) -> bool:
        """Whether the next step is the scheme's own (not its one-step start)."""
        return True

    def state(self) -> dict:
        return {}

    def restore(self, state: dict, history=None) -> None:
        pass


class BackwardEuler(OneStep):
    name = "backward_euler"

    def flux_state(self, psi, mu, psi_n, mu_n):
        """(ψ_f, μ_f): the state at which the mobility and ∇μ are evaluated."""
        return psi, mu

    def __repr__(self) -> str:
        return "BackwardEuler()"


class Theta(OneStep):
    name = "theta"
    needs_previous_mu = True

    def __init__(self, theta: float = 0.5):
        if not 0.5 <= theta <= 1:
            raise ValueError(f"θ = {theta}: must lie in [0.5, 1]")
        self.theta = float(theta)
        self.order = 2 if self.theta == 0.5 else 1

    def flux_state(self, psi, mu, psi_n, mu_n):
        th = self.theta
        return th * psi + (1 - th) * psi_n, th * mu + (1 - th) * mu_n

    def __repr__(self) -> str:
        return f"Theta({self.theta:g})"


# the largest step ratio ω for which variable-step BDF2 is zero-stable is 1 + √2
BDF2_OMEGA_MAX = 1.0 + np.sqrt(2.0)


def extrapolation_admissible(gaps_n, gaps_nm1, c: float) -> bool:
    """Whether ψ* = ψₙ + c(ψₙ − ψₙ₋₁) stays inside [−1, 1] at every node, from the gaps
    ``(ln(1 − ψ), ln(1 + ψ))`` at tₙ and tₙ₋₁ (arrays; logs, so that the test holds
    where 1 − |ψ| is far below rounding, e.g. from w): on either side
    1 ∓ ψ* = (1 + c) gₙ − c gₙ₋₁ ≥ 0, i.e. ln(1 + c) + ln gₙ ≥ ln c + ln gₙ₋₁.  For w
    growing by δ a step towards saturation (ω = 1, c = b/a = 1/3) that allows
    δ ≤ ½ ln((1 + c)/c) = ½ ln 4 ≈ 0.69 at the saturated nodes.  (Measured: demanding
    more room, ψ* closing at most 0.5 or 0.9 of the distance to ±1, takes more steps.)"""
    if c <= 0:
        return True
    lead, lag = np.log(c + 1.0), np.log(c)
    return all(bool(np.all(lead + n >= lag + m)) for n, m in zip(gaps_n, gaps_nm1))


class BDF2:
    """Variable-coefficient BDF2 with a backward Euler start (see the module docstring).

    ``a`` and ``b`` are DOLFINx constants of the forms, set by :meth:`prepare` for each
    try from Δt and the last accepted step; after :meth:`reset` (and at the start) they
    are (1, 0): backward Euler."""

    name = "bdf2"
    order = 2
    needs_previous_mu = False
    history = True

    def __init__(self):
        self.u_nm1 = None  # the unknown at tₙ₋₁ (a Function on the first subspace)
        self.a = self.b = None
        self.dt_prev: float | None = None  # Δtₙ₋₁; None: the next step is the start
        self._saved = None
        # guard(c) -> bool: whether the extrapolation with b/a = c is admissible on all
        # ranks (None: ψ is unbounded, no guard); set by the time loop
        self.guard = None
        self.fallbacks = 0  # accepted steps taken as backward Euler by the guard

    @property
    def energy_law(self) -> bool:
        """Only the backward Euler start has the energy law: BDF2 has none in general
        (a rise of F is then within the time error, not evidence of a bad step)."""
        return not self.started()

    def bind(self, space, mesh) -> None:
        from dolfinx import fem

        self.u_nm1 = fem.Function(space, name="u_nm1")
        self.a = fem.Constant(mesh, 1.0)
        self.b = fem.Constant(mesh, 0.0)

    def flux_state(self, psi, mu, psi_n, mu_n):
        return psi, mu

    def rate(self, u, u_n, dt, difference=_difference):
        new = difference(u, u_n)
        old = difference(u_n, self.u_nm1)
        return (self.a * new - self.b * old) / dt, self.a

    @staticmethod
    def coefficients(omega: float) -> tuple[float, float]:
        """(a, b) of the step ratio ω = Δtₙ/Δtₙ₋₁."""
        return (1 + 2 * omega) / (1 + omega), omega * omega / (1 + omega)

    def started(self) -> bool:
        return self.dt_prev is not None

    def prepare(self, dt: float) -> None:
        if self.started():
            omega = dt / self.dt_prev
            if omega >= BDF2_OMEGA_MAX:
                raise ValueError(
                    f"BDF2 step ratio {omega:.3g} is not zero-stable (must stay below "
                    f"{BDF2_OMEGA_MAX:.3f})"
                )
            a, b = self.coefficients(omega)
            if self.guard is not None and not self.guard(b / a):
                a, b = 1.0, 0.0  # backward Euler: its ψ* is ψₙ
        else:
            a, b = 1.0, 0.0
        self.a.value, self.b.value = a, b

    def accepted(self, unknown_n: np.ndarray, dt: float) -> None:
        """A step of ``dt`` from tₙ was accepted: ``unknown_n`` (all local entries of
        the unknown at tₙ) becomes tₙ₋₁'s."""
        self._saved = (self.u_nm1.x.array.copy(), self.dt_prev, self.fallbacks)
        if self.started() and float(self.b.value) == 0.0:  # the guard's backward Euler
            self.fallbacks += 1
        self.u_nm1.x.array[:] = unknown_n
        self.dt_prev = float(dt)

    def undo(self) -> None:
        values, self.dt_prev, self.fallbacks = self._saved
        self.u_nm1.x.array[:] = values
        self._saved = None

    def reset(self) -> None:
        self.dt_prev = None
        self._saved = None
        if self.a is not None:
            self.a.value, self.b.value = 1.0, 0.0

    def state(self) -> dict:
        """The scheme's part of a checkpoint (the unknown at tₙ₋₁ is the field
        :meth:`history_field`)."""
        return {"scheme": self.name, "dt_prev": self.dt_prev, "fallbacks": self.fallbacks}

    def history_field(self, unknown: str):
        """The unknown at tₙ₋₁, named ``<unknown>_nm1`` for the checkpoint."""
        self.u_nm1.name = f"{unknown}_nm1"
        return self.u_nm1

    def restore(self, state: dict, history=None) -> None:
        dt_prev = state.get("dt_prev")
        self.dt_prev = None if dt_prev is None else float(dt_prev)
        self.fallbacks = int(state.get("fallbacks", 0))
        self._saved = None
        if history is not None:
            self.u_nm1.x.array[:] = history.x.array

    def __repr__(self) -> str:
        return "BDF2()"


SCHEMES = ("backward_euler", "theta", "bdf2")


def make_scheme(time):
    """The scheme of a scene's ``[time]`` section (θ = 1 is backward Euler)."""
    if time.scheme == "bdf2":
        return BDF2()
    theta = time.theta if time.scheme == "theta" else 1.0
    return Theta(theta) if theta != 1.0 else BackwardEuler()
