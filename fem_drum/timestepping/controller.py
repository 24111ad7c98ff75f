"""The step controller: Δt, the next Δt, the error norm, growth and rejection.

Pure Python and NumPy — no DOLFINx, no MPI (a global maximum is passed in as a
function), so it is unit-tested on its own.  The time loop
(:meth:`fem_drum.timestepping.Simulation.advance`) asks it for each step's size, tells
it the outcome and the step's increment of ψ, and asks for the next size:

    plan = controller.begin(t_target, dt)        # one advance() call
    while controller.running(t):
        step, clipped = controller.first_try(t)  # Δt of this step (lands on t_target)
        ... solve; on failure: step = controller.retry(step) (None: below dt_min)
        ... adaptive: controller.error_ratio(increment, step) > controller.reject_above?
        controller.accepted(increment, step, newton_its, rejected, clipped)

The error estimate is backward Euler's, from two successive increments of the owned ψ
values: e = ½ max|Δψⁿ − (Δtₙ/Δtₙ₋₁) Δψⁿ⁻¹|, measured against tol + rtol·max|Δψⁿ|
(the relative part keeps slow growth and coarsening rates right).  A step is redone
with half the size when the ratio exceeds 2; the next step grows by 0.9/√ratio within
[0.5, 2], not at all after a slow Newton solve (more than 6 iterations).

Second order (``order = 2``, the BDF2 scheme) — the estimate of variable-step BDF2's
local error by Milne's device, from the last three increments: with the third divided
difference D₃ of ψ through tₙ₊₁, tₙ, tₙ₋₁, tₙ₋₂ (the increments divided by their steps,
differenced twice) and Π = (tₙ₊₁ − tₙ)(tₙ₊₁ − tₙ₋₁)(tₙ₊₁ − tₙ₋₂),

    e = C Π |D₃| / (C + Π/(6Δtₙ³)),    C = (1 + ω)²/(6ω(1 + 2ω)),  ω = Δtₙ/Δtₙ₋₁,

C Δt³ψ‴ being BDF2's local error and Π ψ‴/6 that of the quadratic extrapolation
through the last three values (their difference is what D₃Π measures).  Where the
initial rate ψ′(t₀) is known (:meth:`StepController.start`), the backward Euler start
step is estimated by ½|Δψ⁰ − Δt₀ ψ′(t₀)| and the first BDF2 step with t₀ as a double
node (ψ′(t₀) in place of the oldest divided difference); without it those steps are not
estimated (and do not grow).  The next step follows a PI controller (Gustafsson):
Δtₙ₊₁ = Δtₙ · 0.9 rₙ^(−0.7/3) rₙ₋₁^(0.4/3) within [0.5, 2] (no growth right after a
rejection or a slow Newton solve), a step rejected for its error is retried with
0.9 r^(−1/3) of its size (between 0.1 and 0.5 of it), and no step is more than twice
the last one (BDF2 is zero-stable for ω < 1 + √2); a step that would leave a sliver
before the target is split into two equal ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# a step with error ratio above this is redone with half the size
REJECT_ABOVE = 2.0
GROWTH_MIN, GROWTH_MAX, SAFETY = 0.5, 2.0, 0.9
# after a Newton solve slower than this, the step does not grow
SLOW_NEWTON = 6
# order 2: the PI controller's exponents (Hairer & Wanner II, IV.8: 0.7/k and 0.4/k,
# k = 3 the power of Δt in the local error) and the largest ratio of successive steps
PI_ALPHA, PI_BETA = 0.7 / 3, 0.4 / 3
OMEGA_MAX = 2.0


def _identity(values: np.ndarray) -> np.ndarray:
    return values


@dataclass(frozen=True)
class ControllerSettings:
    """What the controller needs of a scene's ``[time]`` section."""

    dt: float
    dt_min: float
    dt_max: float | None = None
    adaptive: bool = False
    tol: float = 1e-3
    rtol: float = 1e-2
    order: int = 1  # the scheme's order: 1 (backward Euler's estimate) or 2 (BDF2's)

    @classmethod
    def from_time(cls, time) -> ControllerSettings:
        """From a :class:`fem_drum.scene.Time` (or anything with those attributes)."""
        return cls(
            dt=float(time.dt),
            dt_min=float(time.dt_min),
            dt_max=time.dt_max,
            adaptive=bool(time.adaptive),
            tol=float(time.tol),
            rtol=float(time.rtol),
            order=2 if getattr(time, "scheme", None) == "bdf2" else 1,
        )


class StepController:
    """Chooses the time steps of a run (see the module docstring).

    ``global_max(values)`` returns the elementwise maximum of ``values`` over all
    ranks (default: this process only).
    """

    def __init__(self, settings: ControllerSettings, global_max=_identity):
        self.settings = settings
        self.global_max = global_max
        self.dt_next = float(settings.dt)
        self.last_err = 0.0
        self.last_ratio = 0.0
        self.last_increment: tuple[np.ndarray, float] | None = None
        # order 2: the increment before the last one, the initial rate ψ′(t₀) (while
        # fewer than two increments are known), the last accepted step's error ratio
        self.older_increment: tuple[np.ndarray, float] | None = None
        self.rate0: np.ndarray | None = None
        self.prev_ratio = 0.0
        self._estimated = False
        # per advance() call
        self.adaptive = False
        self._fixed = False
        self._nominal = self._cap = self._h = float(settings.dt)
        self._target = 0.0
        self._eps = 0.0

    # ------------------------------------------------------------- one advance
    def begin(self, t_target: float, dt: float | None = None) -> None:
        """Start stepping towards ``t_target``: fixed steps of ``dt`` if given, else the
        scene's (adaptive if the scene says so), continuing from :attr:`dt_next`."""
        s = self.settings
        self._fixed = dt is not None
        self.adaptive = s.adaptive and dt is None
        self._nominal = float(dt or s.dt)
        self._cap = float(s.dt_max or np.inf) if self.adaptive else self._nominal
        self._h = self.dt_next if dt is None else self._nominal
        self._target = t_target
        self._eps = 1e-12 * max(1.0, abs(t_target))

    def running(self, t: float) -> bool:
        """Whether another step is needed to reach the target from ``t``."""
        return t < self._target - self._eps

    def landed(self, t: float) -> bool:
        """Whether ``t`` is the target up to rounding (then take the target exactly)."""
        return abs(t - self._target) <= self._eps

    def start(self, rate: np.ndarray | None = None) -> None:
        """Forget the increments (a new start: the scheme starts again too);
        ``rate``: ψ′ at the start (owned values), for order 2's start estimates."""
        self.last_increment = self.older_increment = None
        self.rate0 = rate
        self.prev_ratio = 0.0

    def first_try(self, t: float) -> tuple[float, bool]:
        """(step, clipped): the size of the next step from ``t`` and whether it was
        shortened to land on the target (no sliver of a last step is left)."""
        self._h = min(self._h, self._cap)
        h = self._h
        if self.settings.order == 2 and self.last_increment is not None:
            h = min(h, OMEGA_MAX * self.last_increment[1])
        remaining = self._target - t
        step = min(h, remaining)
        if self.settings.order == 2 and h * (1 + 1e-6) < remaining < 2 * h:
            step = 0.5 * remaining  # two equal steps rather than one and a sliver
        if remaining - step < 1e-6 * step:
            step = remaining
        return step, step < self._h

    def retry(self, step: float, ratio: float | None = None) -> float | None:
        """The size of the retry after a rejected step, None below ``dt_min``
        (``ratio``: the error ratio that rejected it, if that was the reason)."""
        if self.settings.order == 2 and ratio is not None and ratio > 0:
            step *= min(0.5, max(0.1, SAFETY * ratio ** (-1.0 / 3.0)))
        else:
            step *= 0.5
        return None if step < self.settings.dt_min else step

    def error_ratio(self, increment: np.ndarray, step: float) -> float:
        """The step's local error estimate relative to the tolerance (sets
        :attr:`last_err` and :attr:`last_ratio`)."""
        if self.settings.order == 2:
            err = self._bdf2_error(increment, step)
        elif self.last_increment is None:
            err = 0.0
        else:
            last, last_step = self.last_increment
            err = 0.5 * np.max(np.abs(increment - (step / last_step) * last), initial=0.0)
        size = np.max(np.abs(increment), initial=0.0)
        err, size = self.global_max(np.array([err, size], dtype=np.float64))
        self.last_err = float(err)
        s = self.settings
        self.last_ratio = float(err) / (s.tol + s.rtol * float(size))
        return self.last_ratio

    def _bdf2_error(self, increment: np.ndarray, step: float) -> float:
        """This rank's max of the order-2 estimate (module docstring)."""
        last, older = self.last_increment, self.older_increment
        self._estimated = older is not None or self.rate0 is not None
        if last is None:  # the backward Euler start
            if self.rate0 is None:
                return 0.0
            return 0.5 * float(np.max(np.abs(increment - step * self.rate0), initial=0.0))
        d1, h1 = last[0] / last[1], last[1]
        if older is not None:
            d2, h2 = older[0] / older[1], older[1]
        elif self.rate0 is not None:  # t₀ a double node: ψ′(t₀) is the divided difference
            d2, h2 = self.rate0, 0.0
        else:
            return 0.0
        d0 = increment / step
        d3 = ((d0 - d1) / (step + h1) - (d1 - d2) / (h1 + h2)) / (step + h1 + h2)
        omega = step / h1
        c = (1 + omega) ** 2 / (6 * omega * (1 + 2 * omega))
        pi = step * (step + h1) * (step + h1 + h2)
        factor = c * pi / (c + pi / (6 * step**3))
        return factor * float(np.max(np.abs(d3), initial=0.0))

    def reject(self, ratio: float, step: float) -> bool:
        """Whether an error ratio rejects the step (never at the smallest steps)."""
        return ratio > REJECT_ABOVE and step > 2 * self.settings.dt_min

    def accepted(
        self, increment: np.ndarray, step: float, newton_its: int, rejected: int, clipped: bool
    ) -> None:
        """Record an accepted step and choose the next one."""
        s = self.settings
        if s.order == 2:
            if self.last_increment is not None:
                self.older_increment = self.last_increment
                self.rate0 = None
        self.last_increment = (increment, step)
        h = self._h
        if self.adaptive and s.order == 2:
            ratio = self.last_ratio
            grown = max(s.dt_min, min(step * self._pi_factor(newton_its, rejected), self._cap))
            if clipped and not rejected:  # keep the proposal only as far as this error allows
                allowed = step * SAFETY * ratio ** (-1.0 / 3.0) if ratio > 0 else np.inf
                h = max(grown, min(h, allowed))
            else:
                h = grown
        elif self.adaptive:
            ratio = self.last_ratio
            factor = (
                GROWTH_MAX
                if ratio == 0
                else min(GROWTH_MAX, max(GROWTH_MIN, SAFETY / np.sqrt(ratio)))
            )
            if newton_its > SLOW_NEWTON:
                factor = min(factor, 1.0)
            grown = max(s.dt_min, min(step * factor, self._cap))
            # a step shortened to land on t_target says nothing about the next one
            h = max(grown, h) if clipped and not rejected else grown
        elif h < self._nominal and not clipped:  # after rejections, double back to dt
            h = min(step * 2, self._nominal)
        self._h = h
        if not self._fixed:
            self.dt_next = h

    def _pi_factor(self, newton_its: int, rejected: int) -> float:
        """Order 2: the PI controller's growth factor of the step just accepted."""
        ratio, previous = self.last_ratio, self.prev_ratio
        self.prev_ratio = ratio
        if not self._estimated:  # a start step no estimate covers: hold the step
            return 1.0
        if ratio == 0:
            factor = GROWTH_MAX
        elif previous > 0 and not rejected:
            factor = SAFETY * ratio ** (-PI_ALPHA) * previous**PI_BETA
        else:
            factor = SAFETY * ratio ** (-1.0 / 3.0)
        factor = min(GROWTH_MAX, max(GROWTH_MIN, factor))
        if rejected or newton_its > SLOW_NEWTON:
            factor = min(factor, 1.0)
        return factor

    def step_error(self) -> float:
        """The error estimate to record for the last accepted step (0 unless adaptive)."""
        return self.last_err if self.adaptive else 0.0

    # ------------------------------------------------------------ checkpoints
    def state(self) -> dict:
        """The controller's part of a checkpoint (JSON-serialisable): the next Δt, the
        last error estimate and ratio, the last step's size (its increment of ψ is
        stored as a field by the caller) and the settings it was chosen under."""
        last_step = self.last_increment[1] if self.last_increment is not None else None
        return {
            "dt_next": self.dt_next,
            "last_err": self.last_err,
            "last_ratio": self.last_ratio,
            "last_step": last_step,
            "dt": self.settings.dt,
            "adaptive": self.settings.adaptive,
            **(self._order2_state() if self.settings.order == 2 else {}),
        }

    def _order2_state(self) -> dict:
        """Order 2's memory: the step of the increment before the last (0: the stored
        array is the initial rate; None: neither is known) and the PI controller's
        previous ratio; the array itself is :meth:`older_values`, a field."""
        older_step = None
        if self.older_increment is not None:
            older_step = self.older_increment[1]
        elif self.rate0 is not None:
            older_step = 0.0
        return {"older_step": older_step, "prev_ratio": self.prev_ratio}

    def older_values(self) -> np.ndarray | None:
        """Order 2: the owned values the checkpoint stores beside the last increment —
        the increment before it, or the initial rate (None: neither)."""
        if self.older_increment is not None:
            return self.older_increment[0]
        return self.rate0

    def restore(
        self, state: dict, increment: np.ndarray | None = None, older: np.ndarray | None = None
    ) -> None:
        """Continue from :meth:`state`; ``increment`` is the last step's increment of the
        owned ψ values (needed when ``state["last_step"]`` is set), ``older`` order 2's
        :meth:`older_values` (needed when ``state["older_step"]`` is not None).

        With unchanged settings the run continues exactly as it would have.  A fixed-step
        run whose ``dt`` changed (or that was adaptive before) takes the new ``dt`` at
        once; an adaptive run continues from the Δt it had reached, under the new
        tolerances and bounds."""
        self.dt_next = float(state["dt_next"])
        self.last_err = float(state["last_err"])
        self.last_ratio = float(state.get("last_ratio", 0.0))
        if state.get("last_step"):
            self.last_increment = (increment, float(state["last_step"]))
        else:
            self.last_increment = None
        self.older_increment, self.rate0 = None, None
        older_step = state.get("older_step")
        if older_step is not None and older is not None:
            if older_step > 0:
                self.older_increment = (older, float(older_step))
            else:
                self.rate0 = older
        self.prev_ratio = float(state.get("prev_ratio", 0.0))
        s = self.settings
        changed = state.get("dt", s.dt) != s.dt or state.get("adaptive", s.adaptive) != s.adaptive
        if changed and not s.adaptive:
            self.dt_next = float(s.dt)
