"""The sections of a scene: the drum (:class:`Domain`), the model's parameters
(:class:`Model`), the initial mixture (:class:`Initial`), the time stepping
(:class:`Time`), the solver (:class:`Solver`) and what to write (:class:`Output`).
Each validates its values when made and raises :class:`SceneError` naming the field,
the value and the allowed range.  (The optional [units] section is
:class:`fem_drum.scene.units.Units`.)"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from fem_drum.scene.errors import (
    SceneError,
    boolean,
    choice,
    fail,
    finite,
    integer,
    positive,
    text,
    whole,
)
from fem_drum.scene.geometry import FreeSurface, depth_of_filling
from fem_drum.scene.noise import lattice_noise, smooth_noise
from fem_drum.scene.presets import ACCURACY_PRESETS

# the names of fem_drum.formulations.FORMULATIONS (kept here: the scene imports no UFL),
# and "auto": the choice of fem_drum.scene.formulation.choose_formulation
FORMULATION_NAMES = ("auto", "artanh", "log_free", "entropy")
# initial.start: the homogeneous mixture (mean + noise) or the steady radial state + noise
INITIAL_STARTS = ("mixture", "radial_steady")
# initial.noise: the hashed lattice, multilinear between its points, or a smooth
# random Fourier series (fem_drum.scene.noise)
INITIAL_NOISES = ("lattice", "smooth")
# the smooth noise's shortest wavelength unless initial.noise_dx says (lengths in the
# paper's units: about twice the width of an interface)
SMOOTH_WAVELENGTH = 2.0
# the largest length a scene may give: q = R² and the mesh coordinates stay finite
MAX_LENGTH = 1e150
_PETSC_KEY = re.compile(r"-?[A-Za-z][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Domain:
    """The drum: radius ``R``; axial length ``L`` (``None``: the 1D radial problem);
    mesh size ``h`` — or the cell counts ``nx`` (across) and ``ny`` (along) — ;
    Lagrange degree of ψ and μ.

    The filling is given by ``depth``, the signed distance d of the free surface from
    the axis (default 0: half full; d > 0 above the axis), or by ``filling``, the filled
    fraction of the cross-section, converted to d with the circular-segment area
    (:func:`depth_of_filling`); not both.  The surface is then x ∈ [−X, X],
    X = √(R² − d²) (:attr:`surface`).  Half full, a structured mesh needs 2R and L to
    be whole multiples of h; otherwise the chord 2X gets round(2X / h) cells.
    """

    R: float = 4.0
    L: float | None = None
    h: float | None = None
    degree: int = 1
    cell: str = "triangle"  # 2D only: "triangle" or "quadrilateral"
    mesh_file: str | None = None  # 2D only: a meshio-readable periodic rectangle
    nx: int | None = None
    ny: int | None = None
    depth: float | None = None
    filling: float | None = None

    def __post_init__(self):
        positive("domain.R", self.R)
        if self.R > MAX_LENGTH:
            fail(
                "domain.R",
                self.R,
                f"must be at most {MAX_LENGTH:g} (q = R² must be a finite number)",
            )
        if self.depth is not None and self.filling is not None:
            fail("domain.filling", self.filling, "give depth or filling, not both")
        if self.depth is not None:
            finite("domain.depth", self.depth)
            if not abs(self.depth) < self.R:
                fail(
                    "domain.depth",
                    self.depth,
                    f"must lie in (-R, R) = ({-self.R:g}, {self.R:g}): "
                    "at |depth| >= R the drum has no free surface",
                )
        if self.filling is not None:
            finite("domain.filling", self.filling)
            if not 0 < self.filling < 1:
                fail(
                    "domain.filling",
                    self.filling,
                    "must lie in (0, 1): an empty or full drum has no free surface",
                )
        X = self.half_width
        if self.L is not None:
            positive("domain.L", self.L)
            if self.L > MAX_LENGTH:
                fail("domain.L", self.L, f"must be at most {MAX_LENGTH:g}")
        for name in ("nx", "ny"):
            n = getattr(self, name)
            if n is not None:
                integer(f"domain.{name}", n, minimum=2)
        if self.ny is not None and self.L is None:
            fail("domain.ny", self.ny, "needs an axial length L (2D scenes only)")
        if self.h is None:
            h = 2 * X / self.nx if self.nx else 0.1
            object.__setattr__(self, "h", h)
        positive("domain.h", self.h)
        for label, length in (("2R" if X == self.R else "2X", 2 * X), ("L", self.L)):
            if length is not None and not length / self.h < 2**62:
                fail("domain.h", self.h, f"{label} / h cells: far more than any mesh can have")
        if self.h > X:
            where = f"R = {self.R}" if X == self.R else f"the half chord √(R² − d²) = {X:g}"
            fail("domain.h", self.h, f"must be at most {where} (at least 2 cells across)")
        if self.mesh_file is not None:
            text("domain.mesh_file", self.mesh_file, "must be the path of a mesh file")
        if self.mesh_file is None:
            if self.nx is None and X == self.R:
                whole("domain.h", self.h, 2 * self.R, "2R")
            if self.L is not None and self.ny is None:
                whole("domain.L", self.L, self.L, "L", h=self.h)
        if (
            isinstance(self.degree, bool)
            or not isinstance(self.degree, int)
            or self.degree not in (1, 2)
        ):
            fail("domain.degree", self.degree, "must be 1 (P1) or 2 (P2)")
        choice("domain.cell", self.cell, ("triangle", "quadrilateral"))
        if self.mesh_file is not None and self.L is None:
            fail("domain.mesh_file", self.mesh_file, "needs an axial length L (2D scenes only)")

    @property
    def dim(self) -> int:
        return 1 if self.L is None else 2

    @property
    def surface(self) -> FreeSurface:
        """The free surface: radial interval and q(x) (see :class:`FreeSurface`)."""
        if self.filling is not None:
            return FreeSurface(self.R, depth_of_filling(self.R, self.filling))
        return FreeSurface(self.R, float(self.depth or 0.0))

    @property
    def half_width(self) -> float:
        """X = √(R² − d²): the radial coordinate runs over [−X, X]."""
        return self.surface.half_width

    def cells(self) -> tuple[int, ...]:
        """Number of cells per direction of the structured mesh."""
        nx = self.nx or max(2, round(2 * self.half_width / self.h))
        if self.L is None:
            return (nx,)
        return (nx, self.ny or max(2, round(self.L / self.h)))


@dataclass(frozen=True)
class Model:
    """Parameters of eq. (16): the coefficients of the slope drive

        s(ψ, x) = a q + g x + (b + c q) ψ + d q ψ² + e q ψ³,   q = R² − d² − x²

    (q from :class:`FreeSurface`), in the paper's units (D = K = 1) unless the scene has
    a ``[units]`` section.  ``c`` defaults to ``a`` (the paper's simplified model, eq.
    21); ``d`` and ``e`` are the general-model terms; ``asymmetry`` is g, the small term
    linear in x that tilts the S-shaped surface profile (end of the paper's Sec. 2.3:
    g > 0 moves the S-rich core towards x > 0).  A coefficient that is zero is not
    assembled.  ``formulation`` selects the artanh (chemical-potential) form, the
    equivalent log-free form of eq. (13), or the entropy-variable form (unknown
    w = artanh ψ, for states that saturate beyond double precision in ψ); "auto" (the
    default) picks the artanh form or the entropy form from a cheap estimate of the
    steady state's saturation (:mod:`fem_drum.scene.formulation`).  ``a < 0``
    is allowed as a formal reversed drive (G-rich centre).
    """

    a: float = 0.03
    b: float = 0.9
    c: float | None = None
    d: float = 0.0
    e: float = 0.0
    formulation: str = "auto"
    asymmetry: float = 0.0

    def __post_init__(self):
        finite("model.a", self.a)
        finite("model.b", self.b)
        if self.c is not None:
            finite("model.c", self.c)
        finite("model.d", self.d)
        finite("model.e", self.e)
        finite("model.asymmetry", self.asymmetry)
        choice("model.formulation", self.formulation, FORMULATION_NAMES)

    @property
    def c_value(self) -> float:
        return self.a if self.c is None else self.c


@dataclass(frozen=True)
class Initial:
    """The initial mixture: ``mean`` plus uniform noise of half-width ``amplitude``.

    ``start = "radial_steady"``: instead of the homogeneous mixture, the steady radial
    state ψ_s(x) of the scene (:class:`fem_drum.stability.SteadySolver` on the radial
    interval, in the unknown of the scene's formulation, with ⟨ψ_s⟩ = ``mean``), the
    same at every y, plus the noise added to w = artanh ψ: ψ₀ = tanh(w_s + δ), δ the
    noise of half-width ``amplitude``, then shifted by a constant (in w) to the exact
    mean.  The perturbation of ψ is sech² w_s δ: it sits at the interfaces, where the
    axial instability grows, and vanishes in saturated cores.  In 2D the 1D state is
    first relaxed on a strip of the mesh's cells across and two along, so that it is
    the 2D discretisation's own y-independent steady state (the 1D entropy form's
    exact cell mean of sech² w differs from the triangles' Gauss points); with
    ``noise = "smooth"`` the start has no grid-scale structure at all.

    The noise is a function of position, not of the mesh or of the MPI layout:

    - ``noise = "lattice"`` (default): values drawn from a seeded counter-based hash on
      a lattice of spacing ``noise_dx`` (default: the mesh size), interpolated
      (multi)linearly;
    - ``noise = "smooth"``: ``amplitude`` · tanh g, g a seeded random Fourier series
      with no wavelength shorter than ``noise_dx`` (default :data:`SMOOTH_WAVELENGTH`)
      and the mean square of uniform noise on (−1, 1)
      (:func:`fem_drum.scene.noise.smooth_noise`): within ±``amplitude``, of mean
      square about 0.2 amplitude² against the lattice noise's amplitude²/3.
      The lattice noise has kinks at its lattice points; on a mesh finer than the
      lattice they relax at grid-scale rates, which an adaptive run resolves with tiny
      steps (Δt ≈ 1e-7 at h = 0.0625 from the radial steady state, measured); the
      smooth noise has nothing below its wavelength.

    A user ``function`` ``f(x) -> ψ₀`` (x of shape (3, n), as DOLFINx passes it)
    replaces mean + noise.
    """

    mean: float = 0.0
    amplitude: float = 0.05
    seed: int = 0
    noise_dx: float | None = None
    function: Callable | None = field(default=None, compare=False)
    start: str = "mixture"
    noise: str = "lattice"

    def __post_init__(self):
        finite("initial.mean", self.mean)
        finite("initial.amplitude", self.amplitude)
        if not -1 < self.mean < 1:
            fail("initial.mean", self.mean, "must lie in (-1, 1)")
        if self.amplitude < 0:
            fail("initial.amplitude", self.amplitude, "must be >= 0")
        if abs(self.mean) + self.amplitude >= 1:
            fail(
                "initial.amplitude",
                self.amplitude,
                f"|mean| + amplitude must be < 1 so that ψ₀ stays in (-1, 1) (mean = {self.mean})",
            )
        integer("initial.seed", self.seed, minimum=0, maximum=2**64 - 1)
        if self.noise_dx is not None:
            positive("initial.noise_dx", self.noise_dx)
        if self.function is not None and not callable(self.function):
            fail("initial.function", self.function, "must be callable f(x) -> values")
        choice("initial.start", self.start, INITIAL_STARTS)
        choice("initial.noise", self.noise, INITIAL_NOISES)
        if self.start == "radial_steady" and self.function is not None:
            fail(
                "initial.start",
                self.start,
                "a user initial.function replaces the start; give one or the other",
            )

    def evaluate(self, x: np.ndarray, domain: Domain) -> np.ndarray:
        """ψ₀ at points ``x`` (shape (3, n), or (dim, n)) of the drum ``domain``."""
        x = np.asarray(x, dtype=float)
        if self.function is not None:
            values = np.asarray(self.function(x), dtype=float)
            if values.shape != x.shape[1:]:
                raise SceneError(
                    f"scene.initial.function returned shape {values.shape}, expected {x.shape[1:]}"
                )
            if not np.all(np.abs(values) < 1):
                raise SceneError("scene.initial.function must return values in (-1, 1)")
            return values
        if self.amplitude == 0:
            return np.full(x.shape[1], float(self.mean))
        if self.noise == "smooth":
            lam = self.noise_dx or SMOOTH_WAVELENGTH
            u = smooth_noise(x, lam, domain.half_width, self.seed, domain.L)
            return self.mean + self.amplitude * u
        dx = self.noise_dx or domain.h
        u = lattice_noise(x, dx, domain.half_width, self.seed, domain.L)
        return self.mean + self.amplitude * (2.0 * u - 1.0)


@dataclass(frozen=True)
class Time:
    """Time stepping: backward Euler from t = 0 to ``t_end`` with step ``dt``.

    A step whose Newton iteration fails is rejected and retried with dt/2, down to
    ``dt_min``.  With ``adaptive`` the step follows an estimate of the backward Euler
    local error, e = max|ψⁿ⁺¹ − ψⁿ − (Δtₙ/Δtₙ₋₁)(ψⁿ − ψⁿ⁻¹)|/2, kept near
    ``tol + rtol · max|ψⁿ⁺¹ − ψⁿ|`` (steps above twice that are redone smaller:
    the relative part keeps slow growth and coarsening rates right), between ``dt_min`` and
    ``dt_max``.

    ``accuracy`` names a preset of (scheme, adaptive, tol, rtol, dt_max), each the
    fastest setting measured to keep a promised error (:mod:`fem_drum.scene.presets`,
    docs/performance.md): ``"draft"``, ``"default"``, ``"reference"``; values given
    explicitly in the same section win (and void the promise).  Presets are applied by
    :meth:`Scene.from_dict` (TOML scenes, ``--set``).

    ``scheme``: ``"backward_euler"`` (default), ``"theta"`` (fixed steps) or ``"bdf2"``
    (variable-step BDF2, second order, L-stable, started by one backward Euler step of
    ``dt``; adaptive with its own error estimate and a PI controller, the same ``tol``
    and ``rtol`` — :mod:`fem_drum.timestepping.controller`).

    ``scheme = "petsc"`` hands the semi-discrete system to PETSc TS
    (:mod:`fem_drum.timestepping.petsc_ts`): ``tol`` is TS's absolute tolerance on ψ
    (μ excluded), ``adaptive`` chooses ``ts_adapt_type`` basic or none, ``dt`` is the
    first (or fixed) step, ``dt_min``/``dt_max`` its limits; ``rtol`` and ``theta`` are
    not used and ``accuracy`` is refused (as with ``"theta"``: the presets are adaptive
    steps of fem-drum's own schemes).
    """

    dt: float = 0.01
    t_end: float = 10.0
    scheme: str = "backward_euler"
    theta: float = 0.5  # used by scheme = "theta" (0.5: Crank–Nicolson-like)
    adaptive: bool = False
    dt_min: float = 1e-9
    dt_max: float | None = None
    tol: float = 1e-3
    rtol: float = 1e-2
    accuracy: str | None = None

    def _apply_preset(self) -> None:
        """``Time(accuracy=...)`` from Python: the fields left at their built-in defaults
        take the preset's values (in dimensionless time).  :meth:`Scene.from_dict` merges
        the preset under the scene's explicit keys before it builds Time (so there an
        explicit value equal to the default wins too)."""
        for f in fields(self):
            preset = ACCURACY_PRESETS[self.accuracy]
            if f.name in preset and getattr(self, f.name) == f.default:
                object.__setattr__(self, f.name, preset[f.name])

    def __post_init__(self):
        if self.accuracy is not None:
            choice("time.accuracy", self.accuracy, sorted(ACCURACY_PRESETS))
            if self.dt_max is None:  # every preset sets dt_max: it was not applied yet
                self._apply_preset()
        boolean("time.adaptive", self.adaptive)
        positive("time.dt", self.dt)
        positive("time.tol", self.tol)
        finite("time.rtol", self.rtol, "must be a finite number >= 0")
        if self.rtol < 0:
            fail("time.rtol", self.rtol, "must be >= 0")
        positive("time.t_end", self.t_end)
        positive("time.dt_min", self.dt_min)
        if self.dt_min > self.dt:
            fail("time.dt_min", self.dt_min, f"must not exceed dt = {self.dt}")
        if self.dt_max is not None:
            positive("time.dt_max", self.dt_max)
            if self.dt_max < self.dt:
                fail("time.dt_max", self.dt_max, f"must be at least dt = {self.dt}")
        choice("time.scheme", self.scheme, ("backward_euler", "theta", "bdf2", "petsc"))
        if self.scheme == "petsc" and self.accuracy is not None:
            fail(
                "time.accuracy",
                self.accuracy,
                'the presets are measured for fem-drum\'s own schemes; with scheme = "petsc" '
                "set time.tol (PETSc TS's absolute tolerance on ψ) instead",
            )
        finite("time.theta", self.theta)
        if not 0.5 <= self.theta <= 1:
            fail("time.theta", self.theta, "must lie in [0.5, 1]")
        if self.scheme == "theta" and self.accuracy is not None:
            fail(
                "time.accuracy",
                self.accuracy,
                'the presets take adaptive steps; with scheme = "theta" (fixed steps) give '
                "time.dt instead",
            )
        if self.scheme == "theta" and self.adaptive:
            fail(
                "time.adaptive",
                self.adaptive,
                'the error control is for "backward_euler" and "bdf2"; the θ-method takes '
                "fixed steps",
            )


@dataclass(frozen=True)
class Solver:
    """Newton and PETSc settings.  ``petsc`` options get the prefix ``fem_drum_``
    (default: direct LU, PETSc's own on one rank for small systems, else MUMPS); see
    :mod:`fem_drum.solver`."""

    petsc: dict = field(default_factory=dict, compare=False)
    stol: float = 1e-10
    atol: float = 1e-12
    max_it: int = 25
    tau: float = 0.99
    jacobian: str = "once_per_step"  # chord Newton (measured 1.65x faster); or "every_iteration"

    def __post_init__(self):
        if not isinstance(self.petsc, dict):
            fail("solver.petsc", self.petsc, "must be a table of PETSc options")
        for key, value in self.petsc.items():
            if not isinstance(key, str) or not _PETSC_KEY.fullmatch(key):
                fail(
                    f"solver.petsc.{key}",
                    value,
                    "the key must be a PETSc option name (letters, digits, underscores) "
                    "without the prefix fem_drum_",
                )
            if isinstance(value, str):
                text(f"solver.petsc.{key}", value, "must be a PETSc option value")
            if isinstance(value, float) and not math.isfinite(value):
                fail(f"solver.petsc.{key}", value, "must be a finite number")
            if not isinstance(value, (str, int, float, bool)):
                fail(f"solver.petsc.{key}", value, "must be a string, number or boolean")
        positive("solver.stol", self.stol)
        positive("solver.atol", self.atol)
        integer("solver.max_it", self.max_it, minimum=1, maximum=10**6)
        choice("solver.jacobian", self.jacobian, ("every_iteration", "once_per_step"))
        finite("solver.tau", self.tau)
        if not 0 < self.tau < 1:
            fail("solver.tau", self.tau, "must lie in (0, 1)")

    def newton(self) -> dict:
        """The keyword arguments of :class:`fem_drum.solver.NewtonSolver`."""
        return {k: getattr(self, k) for k in ("stol", "atol", "max_it", "tau", "jacobian")}


@dataclass(frozen=True)
class Output:
    """What to write into ``folder``: ψ and μ fields (XDMF) at ``times``; the time
    series (one CSV row per step); checkpoints every ``checkpoint_wall`` seconds of
    wall time and at every output time (and every ``checkpoint_every`` time units)."""

    folder: str = "out"
    times: tuple[float, ...] = ()
    fields: bool = True
    timeseries: bool = True
    checkpoint_wall: float = 300.0
    checkpoint_every: float | None = None

    def __post_init__(self):
        text("output.folder", self.folder, "must be a non-empty path")
        for name in ("fields", "timeseries"):
            boolean(f"output.{name}", getattr(self, name))
        positive("output.checkpoint_wall", self.checkpoint_wall)
        if self.checkpoint_every is not None:
            positive("output.checkpoint_every", self.checkpoint_every)
        if not isinstance(self.times, (list, tuple)):
            fail("output.times", self.times, "must be a list of times")
        times = tuple(self.times)
        for t in times:
            finite("output.times", t, "must be finite numbers >= 0")
            if t < 0:
                fail("output.times", t, "must be >= 0")
        object.__setattr__(self, "times", tuple(sorted(float(t) for t in times)))
