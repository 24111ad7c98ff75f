"""Sweeps over the parameters: phase diagrams in (a, b), the critical drives where
axial bands appear or disappear, and the axial modes a periodic drum can hold."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from fem_drum.log import get_logger
from fem_drum.scene import Scene
from fem_drum.stability.spectrum import LAMBDA_TOL, REGIMES, RadialStability
from fem_drum.stability.steady import SteadyStateError

_log = get_logger("stability.diagrams")


# ------------------------------------------------------------------ phase diagram
@dataclass
class PhaseDiagram:
    """Regimes and growth data over a grid of (a, b) at one drum (arrays (nb, na))."""

    a: np.ndarray
    b: np.ndarray
    R: float
    regime: np.ndarray  # indices into REGIMES
    sigma_star: np.ndarray  # σ_max over k (nan when nothing grows)
    wavelength: np.ndarray  # λ* = 2π/k*
    k_cut: np.ndarray
    lambda0: np.ndarray
    mu_slope: np.ndarray
    condition: np.ndarray  # max −f″(ψ_s): > 0 is the paper's necessary condition
    radial_rate: np.ndarray
    psi_centre: np.ndarray  # ψ_s at x = 0 (strength of the radial segregation)

    def columns(self) -> dict:
        """Flat columns (one row per (a, b) point) for CSV output."""
        A, Bg = np.meshgrid(self.a, self.b)
        cols = {"a": A.ravel(), "b": Bg.ravel()}
        for name in ("regime", *_DIAGRAM_FIELDS):
            cols[name] = getattr(self, name).ravel().astype(float)
        return cols


# the per-point quantities of a phase diagram besides its regime
_DIAGRAM_FIELDS = (
    "sigma_star",
    "wavelength",
    "k_cut",
    "lambda0",
    "mu_slope",
    "condition",
    "radial_rate",
    "psi_centre",
)


def stack(diagrams: list[PhaseDiagram]) -> PhaseDiagram:
    """Rows of several diagrams on the same a grid (e.g. one per R) as one diagram."""
    fields = {f.name for f in dataclasses.fields(PhaseDiagram)} - {"a", "b", "R"}
    rows = {n: np.vstack([getattr(d, n) for d in diagrams]) for n in fields}
    b = np.concatenate([d.b for d in diagrams])
    return PhaseDiagram(a=diagrams[0].a, b=b, R=float("nan"), **rows)


def phase_diagram(
    scene: Scene,
    a_values,
    b_values,
    comm: MPI.Comm = MPI.COMM_WORLD,
    points: int = 16,
    progress=None,
    unknown: str | None = None,
) -> PhaseDiagram:
    """Classify every (a, b) of the grid at the scene's drum (R, mesh, c/d/e, mean).

    For each b the steady state is continued in a (ascending), each point starting
    Newton from its neighbour; a point where none is found is marked "no steady state
    found" — with the ψ unknown, saturated states (1 − |ψ_s| below what double
    precision resolves); ``unknown = "w"`` (or the scene's ``model.formulation =
    "entropy"``) solves in w = artanh ψ, which carries them.
    ``points`` wavenumbers sample the unstable band before k* is refined;
    ``progress(i, n)`` is called after each b row.
    """
    a_values = np.sort(np.asarray(a_values, dtype=float))
    b_values = np.asarray(b_values, dtype=float)
    prob = RadialStability(scene, comm, unknown=unknown)
    shape = (b_values.size, a_values.size)
    out = {n: np.full(shape, np.nan) for n in _DIAGRAM_FIELDS}
    regime = np.zeros(shape, dtype=int)
    for i, b in enumerate(b_values):
        guess = None
        for j, a in enumerate(a_values):
            prob.set_parameters(a=a, b=b)
            try:
                state = prob.steady_state(guess_unknown=guess)
            except SteadyStateError:
                regime[i, j] = REGIMES.index("no steady state found")
                guess = None
                continue
            prob.stabilise()
            guess = state.unknown.x.array.copy()
            d = prob.dispersion(points=points)
            regime[i, j] = REGIMES.index(d.regime)
            out["sigma_star"][i, j] = d.sigma_star if d.k_cut > 0 else np.nan
            out["wavelength"][i, j] = d.wavelength
            for name in ("k_cut", "lambda0", "mu_slope", "condition", "radial_rate"):
                out[name][i, j] = getattr(d, name)
            out["psi_centre"][i, j] = float(np.interp(0.0, d.x, d.psi_s))
        if progress is not None:
            progress(i + 1, b_values.size)
    prob.destroy()
    return PhaseDiagram(a=a_values, b=b_values, R=prob.domain.R, regime=regime, **out)


def critical_drives(
    scene: Scene, b: float, a_values, comm: MPI.Comm = MPI.COMM_WORLD, unknown: str | None = None
):
    """The drives a_c at contrast b where axial bands appear or disappear: the roots of
    λ₀(a) = λ_min(f″(ψ_s) − ∂²ₓ) along the radially stable branch, bracketed by sign
    changes on ``a_values`` (up to the first a without a steady state), refined to
    1e-7 by Brent's method (each evaluation a Newton solve from the nearest state)."""
    from scipy.optimize import brentq

    prob = RadialStability(scene, comm, unknown=unknown)
    a_values = np.sort(np.asarray(a_values, dtype=float))
    lam, states, guess = [], [], None
    for a in a_values:
        prob.set_parameters(a=a, b=b)
        try:
            prob.steady_state(guess_unknown=guess)
        except SteadyStateError:
            break
        prob.stabilise()
        guess = prob.u.x.array.copy()
        states.append(guess)
        lam.append(prob.lambda0())
    lam = np.array(lam)
    roots = []
    for j in np.flatnonzero(np.sign(lam[:-1]) != np.sign(lam[1:])):

        def f(a, j=j):
            prob.set_parameters(a=a, b=b)
            prob.steady_state(guess_unknown=states[j])
            prob.stabilise()
            return prob.lambda0()

        roots.append(brentq(f, a_values[j], a_values[j + 1], xtol=1e-7))
    prob.destroy()
    return roots


# ------------------------------------------------------------------ periodic drums
def periodic_modes(problem: RadialStability, L: float, k_cut: float) -> dict:
    """The axial modes k_n = 2πn/L a periodic drum of length L can hold, from n = 1 up
    to just past the band edge k_c, with their growth rates.  Where the pencil is lumped
    (the 2D run's mass, :class:`RadialStability`) and L is the scene's, σ is taken at
    the run's discrete wavenumber k_h = 2 sin(k h_y/2)/h_y (``"k_h"``), the 2D run's own
    rate of cos(k_n y)."""
    n_max = max(1, int(math.floor(k_cut * L / (2 * math.pi))) + 1)
    n = np.arange(1, n_max + 1)
    k = 2 * math.pi * n / L
    own = problem.scene.domain.L is not None and math.isclose(L, problem.scene.domain.L)
    k_h = np.array([problem.run_wavenumber(kk) for kk in k]) if own else k
    sigma = np.array([problem.sigma_max(kk) for kk in k_h])
    return {"n": n, "k": k, "k_h": k_h, "sigma": sigma}


# ------------------------------------------------------------- resolved radial meshes
@dataclass
class ResolvedPoint:
    """One (a, R) point on the coarsest uniform radial mesh that resolves its spectrum:
    h halved until λ₀ (and so k_c) changes by less than ``tol`` and the regime stays."""

    a: float
    R: float
    h: float
    converged: bool
    lambda0: list  # λ₀ on each mesh tried (h0, h0/2, …)
    dispersion: object  # the Dispersion on the last mesh
    mu: float
    w_centre: float  # w_s(0) (ψ_s(0) = tanh of it)
    # λ₀ on the last mesh's cell count + 1, + 2, + 3 (``placements``; empty if not tried)
    lambda0_placed: list = dataclasses.field(default_factory=list)
    # how λ₀ was computed on the last mesh ("pencil", "walls" or "contacts"), and the
    # pencil's and the walls' there
    method: str = "pencil"
    lambda0_pencil: float = float("nan")
    lambda0_walls: float = float("nan")
    # "contacts": the cells of the contact-fitted mesh λ₀ settled on (0 otherwise) and
    # μ_s of the fitted state there
    contact_cells: int = 0
    contact_mu: float = float("nan")

    @property
    def spread(self) -> float:
        """max − min of λ₀ over the node placements tried on the last mesh (0 if none)."""
        values = [self.lambda0[-1], *self.lambda0_placed]
        return max(values) - min(values)


def _solved_on(scene: Scene, a: float, b: float, dom, comm, guess, method: str):
    """A :class:`RadialStability` on the radial domain ``dom`` with its steady state at
    (a, b) in w, Newton from ``guess`` ((x, w) of a state on a nearby mesh, or None for
    the solver's own start): (problem, state).  The caller destroys the problem."""
    prob = RadialStability(
        dataclasses.replace(scene, domain=dom), comm, unknown="w", lambda0_method=method
    )
    try:
        prob.set_parameters(a=a, b=b)
        xs = prob.V.tabulate_dof_coordinates()[:, 0]
        state = prob.steady_state(guess_unknown=None if guess is None else np.interp(xs, *guess))
    except BaseException:
        prob.destroy()
        raise
    return prob, state


def _lambda0_on(
    scene: Scene, a: float, b: float, cells: int, comm, guess, method: str = "pencil"
) -> float:
    """λ₀ (by ``method``, :attr:`RadialStability.lambda0_method`) of the steady state on
    a uniform radial mesh of ``cells`` cells, Newton from ``guess`` ((x, w) of the state
    on a nearby mesh)."""
    dom = dataclasses.replace(scene.domain, h=None, nx=cells)
    prob, _ = _solved_on(scene, a, b, dom, comm, guess, method)
    try:
        return prob.lambda0()
    finally:
        prob.destroy()


def resolved_point(
    scene: Scene,
    a: float,
    b: float,
    h0: float,
    comm: MPI.Comm = MPI.COMM_WORLD,
    tol: float = 1e-3,
    max_cells: int = 1 << 16,
    points: int = 12,
    guess=None,
    placements: int = 3,
    method: str = "auto",
    walls_rates: bool = True,
) -> ResolvedPoint:
    """The steady state in w and its axial spectrum at (a, b) on the scene's drum, the
    uniform radial mesh halved from h0 until λ₀ changes by less than ``tol``·max(1, |λ₀|)
    between two meshes, with the same sign (at a saturated core's edge w_s jumps
    within a cell and the P1 pencil has spurious modes there, localised at the jump,
    until h is small enough: at a = 0.03, R = 32 h ≤ 0.00625, docs/stability.md), or
    ``max_cells`` is reached (``converged = False``).  ``guess``: (x, w) of a nearby state.

    Halving keeps every node of the coarser mesh, so it cannot see how λ₀ depends on
    where the core's rise of w falls among the nodes; that error can be far larger
    (R = 32, a = 0.03: λ₀ = −0.29 on 2560 cells, +0.34 … +0.39 on 2561 … 2563).  So
    once two halvings agree, λ₀ is also computed on ``placements`` meshes of one,
    two, … more cells (nearly the same h, the nodes near x = ±R/2 moved by fractions
    of a cell), and the point is resolved only if all of them agree to ``tol`` with
    the same sign (``lambda0_placed``, ``spread``); else halving goes on.
    ``placements = 0``: the halving test alone.  Where λ₀ comes from the contact-
    fitted state (below) the placements are not tried: its nodes follow the contacts,
    and the element state on h and h/2 is only Newton's start there (R = 8, a = 1:
    the same λ₀ to 3e-6 from 1280, 1281 and 2560 cells, where the walls on those
    element states give +1.03, +1.07, +1.41).

    ``method``: how λ₀ is computed (:attr:`RadialStability.lambda0_method`); "auto"
    places the contacts where every core saturates far enough (w ≥
    :data:`~fem_drum.stability.contact.W_MIN`: λ₀ on contact-fitted meshes, which must
    settle too, ``contact_cells``; docs/stability.md "Contacts placed"), takes the
    saturated cores as walls where a core does not (with ~100 nodes or more across an
    interface its λ₀ spreads far less over placements, "λ₀ with walls"), the pencil
    elsewhere.  ``walls_rates=False``: where λ₀ came from the walls or the contacts and
    is positive, the last mesh's dispersion solves no eigenproblem of the pencil (σ and
    the radial rate NaN; the regime "radial only" follows from λ₀ > 0,
    :meth:`RadialStability.dispersion`): those rates are the w pencil's, whose
    saturated spectra are the ones that do not converge (R = 32, a = 0.3 on 163 840
    cells)."""
    R = scene.domain.R
    h, lams = h0, []
    while True:
        cells = round(2 * scene.domain.surface.half_width / h)
        dom = dataclasses.replace(scene.domain, h=h, nx=None)
        prob, state = _solved_on(scene, a, b, dom, comm, guess, method)
        guess = prob.gather_unknown()
        lams.append(prob.lambda0())  # the resolution test; the full spectrum at the end
        _log.info(
            f"a = {a:g}, R = {R:g}, h = {h:g}: λ₀ = {lams[-1]:+.6g}, "
            f"{state.iterations} Newton iterations"
        )

        def agree(values):
            return max(values) - min(values) < tol * max(1.0, abs(lams[-1])) and (
                len({v < 0 for v in values}) == 1
            )

        done = len(lams) > 1 and agree(lams[-2:])
        placed = []
        # the fitted state sees the element nodes only as Newton's start (two starts
        # above): no placements needed where λ₀ comes from it
        if done and placements and prob.lambda0_used() != "contacts":
            placed = [
                _lambda0_on(scene, a, b, cells + j, comm, guess, method)
                for j in range(1, placements + 1)
            ]
            _log.info(f"a = {a:g}, R = {R:g}: λ₀ on {cells} + 1 … {placements} cells: {placed}")
            done = agree([lams[-1], *placed])
        fitted = None
        if prob.lambda0_used() == "contacts":
            # λ₀ on the fitted meshes must have settled too
            fitted = prob.contacts()
            done = done and fitted.converged
        if done or 2 * cells > max_cells:
            used = prob.lambda0_used()
            rates = walls_rates or used == "pencil" or not lams[-1] > LAMBDA_TOL
            d = prob.dispersion(points=points, rates=rates)
            # the other method's λ₀ on this mesh (the walls' only where a core saturates)
            pencil = lams[-1] if used == "pencil" else prob.lambda0_pencil()
            if used == "walls":
                walls = lams[-1]
            else:
                walls = prob.lambda0_walls() if prob.saturated() else float("nan")
            prob.destroy()
            return ResolvedPoint(
                a=a,
                R=R,
                h=h,
                converged=done,
                lambda0=list(lams),
                dispersion=d,
                mu=state.mu,
                w_centre=float(np.interp(0.0, *guess)),
                lambda0_placed=placed,
                method=used,
                lambda0_pencil=pencil,
                lambda0_walls=walls,
                contact_cells=fitted.cells[-1] if fitted else 0,
                contact_mu=fitted.state.mu if fitted else float("nan"),
            )
        prob.destroy()
        h /= 2
