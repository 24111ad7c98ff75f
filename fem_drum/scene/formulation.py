"""``model.formulation = "auto"``: which form of the equations a scene is solved in.

The ψ (artanh) form is the faster one (measured: the entropy form costs 1.27–1.56× per
step, docs/stability.md), but its unknown cannot carry a state closer to ±1 than double
precision resolves, and Newton in ψ stops ("ψ reached ±1 to double precision") well
before that when the drive saturates the mixture.  The entropy form (w = artanh ψ)
carries any saturation.  "auto" decides from the scene alone, before anything is
discretised, with a sharp-interface estimate of the steady state's closest approach
to ±1 (NumPy, microseconds):

- In strong segregation the profile is ψ ≈ ±1 in domains separated by thin
  interfaces; where ψ ≈ ±1, ∇²ψ ≈ 0 and the static equation ψ″ − artanh ψ + s(ψ, x)
  = C gives w = artanh ψ ≈ s(±1, x) − C.
- Which phase a point takes: the one its drive prefers, p(x) = ½∫₋₁¹ s dψ
  = a q + g x + d q/3 above or below C; C is the level at which the "+" region
  {p > C} holds the mixture's mean, |{p > C}|/|surface| = (1 + mean)/2 (the interface
  sits where the two phases' drives balance, w ≈ s(0, x) − C ≈ 0 there).
- The estimate: W = max(max_{p>C} (s(1, x) − C), max_{p<C} (C − s(−1, x))), and
  1 − |ψ| ≈ 1 − tanh W = 2e^{−2W}/(1 + e^{−2W}).

Checked against the static problem solved in w (issue 15's FD solve): a = 0.5, R = 4
gives C = 6, W = 10.9 (1 − ψ(0) ≈ 7e-10; the FD solve 1e-9) and −6.9 at the wall
(2e-6; 1e-6); a = 0.03, R = 16: 1.5e-9 (2e-9); R = 32: W = 39.3 (w(0) ≈ 39).  In weak
segregation (|ψ| well below 1) it over-states the saturation, which errs on the safe
side.  The initial state does not enter (the stress suite's initial values within 1e-3
of ±1 hold in the ψ form: benchmarks/extremes.py, amp0.999).

The rule: the ψ form when the estimate's log10(1 − |ψ|) is at least

    T(h) = −3 + 2 log10(max(h/p, 0.25) / 0.25)      (h the mesh size, p the degree),

raised by 0.6 decades on 2D drums, the entropy form otherwise.  Measured
(benchmarks/formulation_rule.py, 1D, from noise to t = 2·10⁴; the table in
docs/stability.md, "Choosing the formulation"): the ψ form stopped ("ψ reached ±1 to
double precision") for estimates at or below −6.6 (h = 0.05), −4.8 (h = 0.1), −4.0
(h = 0.2; none at h = 0.25 down to −4.0), −3.1 (h = 0.5) and −2.2 (h = 1 and 2) — a
mesh that under-resolves the saturated interfaces overshoots towards ±1 in ψ, hence
the coarse-mesh term — and T stays at least 0.4 decades above each of those.  Below −3
the entropy form took fewer steps and was about as fast or faster; above it the ψ form
was up to 2× faster.  2D drums stop earlier (the same cases periodic over L = 8 and 32,
h = 0.25 and 0.5; docs/data/formulation_rule_2d.csv, _2d_L32.csv): the ψ form stopped
at estimates up to −2.83 at h = 0.25 (a = 0.03, R = 8.5, at t ≈ 30, where the 1D limit
−3 would have taken it) and −2.57 at h = 0.5; T + 0.6 (−2.4 and −1.8) lies 0.43 and
0.77 decades above them.  The choice is made once, recorded in
the run folder (run.json, the checkpoint) and kept by a restart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# the ψ form where the estimated steady-state log10(1 − |ψ|) is at least this (measured)
PSI_FORM_MIN_LOG10_GAP = -3.0
# ... on meshes up to this node spacing; on coarser ones the limit rises by
PSI_FORM_FINE_SPACING = 0.25
# ... this many decades per decade of node spacing
PSI_FORM_COARSE_SLOPE = 2.0
# ... and on 2D drums higher by this many decades (measured: the 2D ψ form stops earlier)
PSI_FORM_2D_SHIFT = 0.6
# points of the radial interval the estimate is evaluated at
_POINTS = 4001


@dataclass(frozen=True)
class SaturationEstimate:
    """The sharp-interface estimate of a scene's steady state (dimensionless)."""

    C: float  # the static constant (−μ of the steady state)
    w_max: float  # w ≈ s(1, x) − C, largest over the "+" phase (≤ 0: no "+" phase)
    w_min: float  # w ≈ s(−1, x) − C, smallest over the "−" phase

    @property
    def W(self) -> float:
        return max(self.w_max, -self.w_min, 0.0)

    @property
    def log10_gap(self) -> float:
        """log10 of the estimated closest approach 1 − |ψ|."""
        return _log10_gap_of(self.W)


@dataclass(frozen=True)
class FormulationChoice:
    """The formulation a scene is solved in and why (one line)."""

    name: str
    requested: str
    reason: str
    estimate: SaturationEstimate | None = None

    def line(self) -> str:
        return f"formulation {self.name} ({self.reason})"


def _log10_gap_of(w: float) -> float:
    a = abs(w)
    return math.log10(2.0) - 2 * a / math.log(10.0) - math.log10(1 + math.exp(-2 * a))


def _scene_mean(scene) -> float:
    """The mixture's mean: initial.mean, or the mean of initial.function over a grid."""
    init, d = scene.initial, scene.domain
    if init.function is None:
        return float(init.mean)
    lo, hi = d.surface.interval
    x = np.linspace(lo, hi, 401)
    if d.L is None:
        pts = np.zeros((3, x.size))
        pts[0] = x
    else:
        y = np.linspace(0.0, d.L, 101, endpoint=False)
        X, Y = np.meshgrid(x, y, indexing="ij")
        pts = np.zeros((3, X.size))
        pts[0], pts[1] = X.ravel(), Y.ravel()
    return float(np.mean(init.evaluate(pts, d)))


def estimate_saturation(scene) -> SaturationEstimate:
    """The sharp-interface estimate of the steady state's saturation (module docstring);
    ``scene`` in any units (it is made dimensionless first)."""
    scene = scene.dimensionless()
    m, d = scene.model, scene.domain
    surface = d.surface
    lo, hi = surface.interval
    x = np.linspace(lo, hi, _POINTS)
    q = surface.q(x)
    a, b, c, dd, e, g = m.a, m.b, m.c_value, m.d, m.e, m.asymmetry

    def s(psi):
        return a * q + g * x + (b + c * q) * psi + dd * q * psi**2 + e * q * psi**3

    p = a * q + g * x + dd * q / 3.0  # ½∫₋₁¹ s dψ: which phase x prefers
    mean = _scene_mean(scene)
    plus = (1.0 + mean) / 2.0  # the "+" phase's share of the surface
    order = np.sort(p)[::-1]  # the points by preference for "+", most first
    k = int(round(plus * x.size))  # the k most "+"-preferring points are "+"
    if k <= 0:
        C = float(order[0])
    elif k >= x.size:
        C = float(order[-1])
    else:
        C = 0.5 * float(order[k - 1] + order[k])
    is_plus = p > C
    if k > 0 and not np.any(is_plus):  # a flat p (no drive): the points are tied
        is_plus = np.zeros(x.size, dtype=bool)
        is_plus[:k] = True
    w_plus = s(1.0) - C
    w_minus = s(-1.0) - C
    w_max = float(np.max(w_plus[is_plus])) if np.any(is_plus) else 0.0
    w_min = float(np.min(w_minus[~is_plus])) if np.any(~is_plus) else 0.0
    return SaturationEstimate(C, w_max, w_min)


def psi_form_limit(h: float, degree: int = 1, dim: int = 1) -> float:
    """T(h): the least estimated log10(1 − |ψ|) the ψ form is used for (``dim`` 2: the
    2D drums' limit, ``PSI_FORM_2D_SHIFT`` decades higher)."""
    spacing = max(h / degree, PSI_FORM_FINE_SPACING)
    shift = PSI_FORM_2D_SHIFT if dim == 2 else 0.0
    return (
        PSI_FORM_MIN_LOG10_GAP
        + PSI_FORM_COARSE_SLOPE * math.log10(spacing / PSI_FORM_FINE_SPACING)
        + shift
    )


def choose_formulation(scene) -> FormulationChoice:
    """The formulation ``scene`` is solved in: its ``model.formulation``, or for "auto"
    the rule of the module docstring."""
    requested = scene.model.formulation
    if requested != "auto":
        return FormulationChoice(requested, requested, "as the scene sets")
    saturated, est, limit = _saturation(scene)
    gap = est.log10_gap
    where = (
        f"sharp-interface estimate of the steady state: μ ≈ {-est.C + 0.0:.3g}, "
        f"w ∈ [{est.w_min:.3g}, {est.w_max:.3g}], 1 − |ψ| ≈ 1e{gap:.1f}"
    )
    if saturated:
        return FormulationChoice(
            "entropy", requested, f"auto: {where}, below the ψ form's 1e{limit:.1f}", est
        )
    return FormulationChoice(
        "artanh", requested, f"auto: {where}, within the ψ form's 1e{limit:.1f}", est
    )


def saturates(scene) -> bool:
    """Whether the scene's steady state is estimated closer to ±1 than the ψ form
    carries on its mesh: the test by which "auto" chooses the entropy form (the
    entropy form lumps its mass on triangles only then, see
    :meth:`~fem_drum.formulations.entropy.EntropyFormulation.lumps`)."""
    return _saturation(scene)[0]


def time_stepper_lumps(scene) -> bool:
    """Whether the entropy form's time stepper lumps the mass on this scene: on P1
    triangles where the scene saturates (:meth:`EntropyFormulation.configure
    <fem_drum.formulations.entropy.EntropyFormulation.configure>`, :meth:`lumps
    <fem_drum.formulations.entropy.EntropyFormulation.lumps>`).  The steady radial
    state and its pencil follow it (:class:`~fem_drum.stability.SteadySolver`)."""
    d = scene.domain
    return d.dim == 2 and d.degree == 1 and d.cell == "triangle" and saturates(scene)


def _saturation(scene) -> tuple[bool, SaturationEstimate, float]:
    """(whether the estimate lies below the ψ form's limit, the estimate, the limit)."""
    scene = scene.dimensionless()
    est = estimate_saturation(scene)
    limit = psi_form_limit(scene.domain.h, scene.domain.degree, scene.domain.dim)
    return est.log10_gap < limit, est, limit


def resolved(scene, name: str):
    """``scene`` with ``model.formulation`` set to ``name`` (a concrete formulation)."""
    import dataclasses

    if scene.model.formulation == name:
        return scene
    return dataclasses.replace(scene, model=dataclasses.replace(scene.model, formulation=name))
