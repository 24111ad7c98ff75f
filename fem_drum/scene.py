"""Scenes: what a user asks fem-drum to simulate.

A :class:`Scene` groups the drum (:class:`Domain`, with its free surface
:class:`FreeSurface`: the radial interval and q(x)), the model's parameters
(:class:`Model`), the initial mixture (:class:`Initial`), the time stepping
(:class:`Time`), what to write (:class:`Output`) and, optionally, physical units
(:class:`Units`).  Every value is checked when the scene is made, before any work
starts; a bad value raises :class:`SceneError` naming the field, the value and the
allowed range.

This module is pure Python + NumPy (no DOLFINx), so the reference solvers can use the
same free surface and initial fields as the finite-element solver.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class SceneError(ValueError):
    """A scene value is outside its allowed range."""


def _fail(name: str, value, allowed: str):
    raise SceneError(f"scene.{name} = {value!r} is not allowed: {allowed}")


def _finite(name: str, value, allowed: str = "must be a finite number"):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(name, value, allowed)


def _whole(name: str, value, length: float, label: str, h: float | None = None):
    """length / h must be a whole number (structured meshes)."""
    h = value if h is None else h
    n = length / h
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        _fail(
            name,
            value,
            f"{label} = {length:g} must be a whole multiple of h = {h:g} "
            f"(or give the cell counts nx/ny)",
        )


def _positive(name: str, value):
    _finite(name, value, "must be a finite number > 0")
    if value <= 0:
        _fail(name, value, "must be > 0")


def filling_of_depth(R: float, depth: float) -> float:
    """Filled fraction of the drum's cross-section when the free surface lies at signed
    distance ``depth`` from the axis (> 0: above it): the circular-segment area
    [R² arccos(−d/R) + d √(R² − d²)] / (π R²)."""
    return (math.acos(-depth / R) + depth * math.sqrt(R * R - depth * depth) / (R * R)) / math.pi


def depth_of_filling(R: float, filling: float) -> float:
    """The signed surface depth d with :func:`filling_of_depth` (R, d) = ``filling``
    (bisection to round-off; the filling grows monotonically with d)."""
    if filling == 0.5:
        return 0.0
    lo, hi = -R, R
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if filling_of_depth(R, mid) < filling:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class FreeSurface:
    """The flowing surface layer of a drum of radius ``R`` whose free surface lies at
    signed distance ``depth`` from the axis (0: half full; > 0: above the axis, more
    than half full; < 0: less than half full).

    This is the one place for the radial interval and q(x) — the mesh, the forms, the
    reference solvers and the analysis all take them from here: the surface is the
    chord x ∈ [−X, X], X = √(R² − d²), and q(x) = R² − d² − x² (de Gennes' current,
    paper eq. A.6, vanishes at both ends of the chord).  Only d² enters: fillings f and
    1 − f have the same surface problem.
    """

    R: float
    depth: float = 0.0

    @property
    def half_width(self) -> float:
        """X = √(R² − d²), half the length of the free surface."""
        return self.R if self.depth == 0 else math.sqrt(self.R**2 - self.depth**2)

    @property
    def interval(self) -> tuple[float, float]:
        """The radial interval (−X, X)."""
        return (-self.half_width, self.half_width)

    @property
    def filling(self) -> float:
        return filling_of_depth(self.R, self.depth)

    def q(self, x):
        """q = R² − d² − x² at the radial coordinate x (UFL or NumPy)."""
        if self.depth == 0:
            return self.R**2 - x**2
        return (self.R**2 - self.depth**2) - x**2

    def q_text(self) -> str:
        """q as printed in equations, e.g. "16 − x²"."""
        return f"{self.R**2 - self.depth**2:g} − x²"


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
        _positive("domain.R", self.R)
        if self.depth is not None and self.filling is not None:
            _fail("domain.filling", self.filling, "give depth or filling, not both")
        if self.depth is not None:
            _finite("domain.depth", self.depth)
            if not abs(self.depth) < self.R:
                _fail(
                    "domain.depth",
                    self.depth,
                    f"must lie in (-R, R) = ({-self.R:g}, {self.R:g}): "
                    "at |depth| >= R the drum has no free surface",
                )
        if self.filling is not None:
            _finite("domain.filling", self.filling)
            if not 0 < self.filling < 1:
                _fail(
                    "domain.filling",
                    self.filling,
                    "must lie in (0, 1): an empty or full drum has no free surface",
                )
        X = self.half_width
        if self.L is not None:
            _positive("domain.L", self.L)
        for name in ("nx", "ny"):
            n = getattr(self, name)
            if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 2):
                _fail(f"domain.{name}", n, "must be an integer >= 2")
        if self.ny is not None and self.L is None:
            _fail("domain.ny", self.ny, "needs an axial length L (2D scenes only)")
        if self.h is None:
            h = 2 * X / self.nx if self.nx else 0.1
            object.__setattr__(self, "h", h)
        _positive("domain.h", self.h)
        if self.h > X:
            where = f"R = {self.R}" if X == self.R else f"the half chord √(R² − d²) = {X:g}"
            _fail("domain.h", self.h, f"must be at most {where} (at least 2 cells across)")
        if self.mesh_file is None:
            if self.nx is None and X == self.R:
                _whole("domain.h", self.h, 2 * self.R, "2R")
            if self.L is not None and self.ny is None:
                _whole("domain.L", self.L, self.L, "L", h=self.h)
        if (
            isinstance(self.degree, bool)
            or self.degree not in (1, 2)
            or not isinstance(self.degree, int)
        ):
            _fail("domain.degree", self.degree, "must be 1 (P1) or 2 (P2)")
        if self.cell not in ("triangle", "quadrilateral"):
            _fail("domain.cell", self.cell, 'must be "triangle" or "quadrilateral"')
        if self.mesh_file is not None and self.L is None:
            _fail("domain.mesh_file", self.mesh_file, "needs an axial length L (2D scenes only)")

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
    assembled.  ``formulation`` selects the artanh (chemical-potential) form or the
    equivalent log-free form of eq. (13).  ``a < 0`` is allowed as a formal reversed
    drive (G-rich centre).
    """

    a: float = 0.03
    b: float = 0.9
    c: float | None = None
    d: float = 0.0
    e: float = 0.0
    formulation: str = "artanh"
    asymmetry: float = 0.0

    def __post_init__(self):
        _finite("model.a", self.a)
        _finite("model.b", self.b)
        if self.c is not None:
            _finite("model.c", self.c)
        _finite("model.d", self.d)
        _finite("model.e", self.e)
        _finite("model.asymmetry", self.asymmetry)
        if self.formulation not in ("artanh", "log_free"):
            _fail("model.formulation", self.formulation, 'must be "artanh" or "log_free"')

    @property
    def c_value(self) -> float:
        return self.a if self.c is None else self.c


@dataclass(frozen=True)
class Units:
    """Physical units: with this section every length of the scene (R, L, h, depth,
    noise_dx) is in ``length`` units, every time (dt, t_end, output times, …) in
    ``time`` units, and the model's coefficients are those of the dimensional eq. (16)
    (mobility M0 included, eq. 14): ``D`` [length²/time] in front of artanh ψ, ``K``
    [length⁴/time] in front of ∇²ψ, a, c, d, e [1/time], b [length²/time],
    asymmetry [length/time].  The rescaling (20) — lengths by (K/D)^½, times by
    K/D², a, c, d, e by D²/K, b by D, g by D^{3/2}/K^{1/2} — gives the paper's units
    (:meth:`Scene.dimensionless`) and back (:meth:`Scene.in_units`); run folders are
    written in these units.
    """

    D: float | None = None
    K: float | None = None
    length: str = "m"
    time: str = "s"

    def __post_init__(self):
        for name in ("D", "K"):
            if getattr(self, name) is None:
                _fail(f"units.{name}", None, "a [units] section needs both D and K")
        _positive("units.D", self.D)
        _positive("units.K", self.K)
        for name in ("length", "time"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                _fail(f"units.{name}", value, 'must be a unit name such as "cm" or "s"')

    @property
    def length_scale(self) -> float:
        """ℓ = (K/D)^½: one dimensionless length in ``length`` units."""
        return math.sqrt(self.K / self.D)

    @property
    def time_scale(self) -> float:
        """τ = K/D²: one dimensionless time in ``time`` units."""
        return self.K / self.D**2

    def energy_scale(self, gdim: int) -> float:
        """The free energy of eq. (16) in units of the dimensionless one: D ℓ^gdim."""
        return self.D * self.length_scale**gdim

    def scales(self) -> dict[str, float]:
        """What one dimensionless unit of each kind of quantity is in these units."""
        return {
            "length": self.length_scale,
            "time": self.time_scale,
            "rate": self.D**2 / self.K,  # a, c, d, e
            "b": self.D,
            "asymmetry": self.D**1.5 / math.sqrt(self.K),
            "mu": self.D,
        }

    def describe(self) -> dict:
        """For run.json: the unit names and the scales of eq. (20)."""
        return {
            "length": self.length,
            "time": self.time,
            "D": self.D,
            "K": self.K,
            "length_scale": self.length_scale,
            "time_scale": self.time_scale,
        }


@dataclass(frozen=True)
class Initial:
    """The initial mixture: ``mean`` plus uniform noise of half-width ``amplitude``.

    The noise is a function of position, not of the mesh or of the MPI layout: values
    drawn from a seeded counter-based hash on a lattice of spacing ``noise_dx``
    (default: the mesh size), interpolated (multi)linearly.  A user ``function``
    ``f(x) -> ψ₀`` (x of shape (3, n), as DOLFINx passes it) replaces mean + noise.
    """

    mean: float = 0.0
    amplitude: float = 0.05
    seed: int = 0
    noise_dx: float | None = None
    function: Callable | None = field(default=None, compare=False)

    def __post_init__(self):
        _finite("initial.mean", self.mean)
        _finite("initial.amplitude", self.amplitude)
        if not -1 < self.mean < 1:
            _fail("initial.mean", self.mean, "must lie in (-1, 1)")
        if self.amplitude < 0:
            _fail("initial.amplitude", self.amplitude, "must be >= 0")
        if abs(self.mean) + self.amplitude >= 1:
            _fail(
                "initial.amplitude",
                self.amplitude,
                f"|mean| + amplitude must be < 1 so that ψ₀ stays in (-1, 1) (mean = {self.mean})",
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            _fail("initial.seed", self.seed, "must be a non-negative integer")
        if self.noise_dx is not None:
            _positive("initial.noise_dx", self.noise_dx)
        if self.function is not None and not callable(self.function):
            _fail("initial.function", self.function, "must be callable f(x) -> values")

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
        dx = self.noise_dx or domain.h
        u = lattice_noise(x, dx, domain.half_width, self.seed, domain.L)
        return self.mean + self.amplitude * (2.0 * u - 1.0)


_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    z = (z + np.uint64(0x9E3779B97F4A7C15)) & _M64
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _M64
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _M64
    return z ^ (z >> np.uint64(31))


def lattice_uniform(indices: list[np.ndarray], seed: int) -> np.ndarray:
    """Uniform [0, 1) values, one per integer lattice point, from a seeded hash."""
    with np.errstate(over="ignore"):
        z = _splitmix64(np.full(np.shape(indices[0]), seed, dtype=np.uint64))
        for idx in indices:
            z = _splitmix64(z ^ np.asarray(idx, dtype=np.int64).astype(np.uint64))
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53


def lattice_noise(
    x: np.ndarray, dx: float, R: float, seed: int, L: float | None = None
) -> np.ndarray:
    """Lattice values at spacing dx anchored at (−R, 0), multilinearly interpolated
    (R: the radial half-width of the surface).

    At lattice points the value is exactly uniform on [0, 1); between them it is the
    (bi)linear interpolant, so any mesh or rank layout samples the same field.  With an
    axial length ``L`` the lattice is periodic in y (spacing L / round(L / dx)).
    """
    x = np.asarray(x, dtype=float)
    gdim = 1 if L is None else 2
    s = [(x[0] + R) / dx]
    if gdim == 2:
        ny = max(1, round(L / dx))
        s.append(x[1] / (L / ny))
    base = [np.floor(si + 1e-9).astype(np.int64) for si in s]
    frac = [np.clip(si - bi, 0.0, 1.0) for si, bi in zip(s, base)]
    out = np.zeros(x.shape[1])
    for corner in np.ndindex(*(2,) * gdim):
        weight = np.ones(x.shape[1])
        idx = []
        for k, ck in enumerate(corner):
            weight *= frac[k] if ck else 1.0 - frac[k]
            idx.append(base[k] + ck if k == 0 else (base[k] + ck) % ny)
        out += weight * lattice_uniform(idx, seed)
    return out


# Speed/accuracy presets for [time], chosen from the measured frontier
# (docs/performance.md; Fig. 4 scene, L = 32, error of ψ at t = 1200 in the break-up):
# "draft" 0.19 (89 steps), "default" 1.0e-2 (1217 steps), "reference" 3.0e-3 (3892).
ACCURACY_PRESETS = {
    "draft": {"adaptive": True, "tol": 1e-3, "rtol": 1e-2, "dt_max": 50.0},
    "default": {"adaptive": True, "tol": 1e-9, "rtol": 1e-2, "dt_max": 50.0},
    "reference": {"adaptive": True, "tol": 1e-9, "rtol": 3e-3, "dt_max": 5.0},
}


@dataclass(frozen=True)
class Time:
    """Time stepping: backward Euler from t = 0 to ``t_end`` with step ``dt``.

    A step whose Newton iteration fails is rejected and retried with dt/2, down to
    ``dt_min``.  With ``adaptive`` the step follows an estimate of the backward Euler
    local error, e = max|ψⁿ⁺¹ − ψⁿ − (Δtₙ/Δtₙ₋₁)(ψⁿ − ψⁿ⁻¹)|/2, kept near
    ``tol + rtol · max|ψⁿ⁺¹ − ψⁿ|`` (steps above twice that are redone smaller:
    the relative part keeps slow growth and coarsening rates right), between ``dt_min`` and
    ``dt_max``.

    ``accuracy`` names a preset of (adaptive, tol, rtol, dt_max) measured on the
    speed/accuracy frontier (docs/performance.md): ``"draft"``, ``"default"``,
    ``"reference"``; values given explicitly in the same section win.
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

    def __post_init__(self):
        if self.accuracy is not None and self.accuracy not in ACCURACY_PRESETS:
            _fail("time.accuracy", self.accuracy, f"must be one of {sorted(ACCURACY_PRESETS)}")
        _positive("time.dt", self.dt)
        _positive("time.tol", self.tol)
        _finite("time.rtol", self.rtol, "must be a finite number >= 0")
        if self.rtol < 0:
            _fail("time.rtol", self.rtol, "must be >= 0")
        _positive("time.t_end", self.t_end)
        _positive("time.dt_min", self.dt_min)
        if self.dt_min > self.dt:
            _fail("time.dt_min", self.dt_min, f"must not exceed dt = {self.dt}")
        if self.dt_max is not None:
            _positive("time.dt_max", self.dt_max)
            if self.dt_max < self.dt:
                _fail("time.dt_max", self.dt_max, f"must be at least dt = {self.dt}")
        if self.scheme not in ("backward_euler", "theta"):
            _fail("time.scheme", self.scheme, 'must be "backward_euler" or "theta"')
        _finite("time.theta", self.theta)
        if not 0.5 <= self.theta <= 1:
            _fail("time.theta", self.theta, "must lie in [0.5, 1]")
        if self.scheme == "theta" and self.adaptive:
            _fail(
                "time.adaptive",
                self.adaptive,
                'the error control is for "backward_euler"; the θ-method takes fixed steps',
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
            _fail("solver.petsc", self.petsc, "must be a table of PETSc options")
        for key, value in self.petsc.items():
            if not isinstance(value, (str, int, float, bool)):
                _fail(f"solver.petsc.{key}", value, "must be a string, number or boolean")
        _positive("solver.stol", self.stol)
        _positive("solver.atol", self.atol)
        if isinstance(self.max_it, bool) or not isinstance(self.max_it, int) or self.max_it < 1:
            _fail("solver.max_it", self.max_it, "must be an integer >= 1")
        if self.jacobian not in ("every_iteration", "once_per_step"):
            _fail("solver.jacobian", self.jacobian, 'must be "every_iteration" or "once_per_step"')
        _finite("solver.tau", self.tau)
        if not 0 < self.tau < 1:
            _fail("solver.tau", self.tau, "must lie in (0, 1)")

    def newton(self) -> dict:
        return {
            "stol": self.stol,
            "atol": self.atol,
            "max_it": self.max_it,
            "tau": self.tau,
            "jacobian": self.jacobian,
        }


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
        if not isinstance(self.folder, str) or not self.folder:
            _fail("output.folder", self.folder, "must be a non-empty path")
        for name in ("fields", "timeseries"):
            if not isinstance(getattr(self, name), bool):
                _fail(f"output.{name}", getattr(self, name), "must be true or false")
        _positive("output.checkpoint_wall", self.checkpoint_wall)
        if self.checkpoint_every is not None:
            _positive("output.checkpoint_every", self.checkpoint_every)
        times = tuple(self.times)
        for t in times:
            _finite("output.times", t, "must be finite numbers >= 0")
            if t < 0:
                _fail("output.times", t, "must be >= 0")
        object.__setattr__(self, "times", tuple(sorted(float(t) for t in times)))


@dataclass(frozen=True)
class Scene:
    domain: Domain = field(default_factory=Domain)
    model: Model = field(default_factory=Model)
    initial: Initial = field(default_factory=Initial)
    time: Time = field(default_factory=Time)
    output: Output = field(default_factory=Output)
    solver: Solver = field(default_factory=Solver)
    units: Units | None = None  # None: the paper's dimensionless units

    def __post_init__(self):
        for name, cls in SECTIONS.items():
            value = getattr(self, name)
            if not isinstance(value, cls) and not (name in OPTIONAL and value is None):
                _fail(name, value, f"must be a {cls.__name__}")
        for t in self.output.times:
            if t > self.time.t_end:
                _fail("output.times", t, f"must not exceed time.t_end = {self.time.t_end}")

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        """Build from nested dicts (as read from TOML); unknown keys are errors."""
        parts = {}
        sections = SECTIONS
        if not isinstance(data, dict):
            raise SceneError("a scene is a table of sections")
        for key in data:
            if key not in sections:
                raise SceneError(f"unknown scene section [{key}]; known: {', '.join(sections)}")
        for key, sub in sections.items():
            if key in OPTIONAL and key not in data:
                parts[key] = None
                continue
            if not isinstance(data.get(key, {}), dict):
                raise SceneError(f"scene section [{key}] must be a table")
            values = dict(data.get(key, {}))
            if key == "time" and values.get("accuracy") in ACCURACY_PRESETS:
                preset = dict(ACCURACY_PRESETS[values["accuracy"]])
                if isinstance(parts.get("units"), Units):  # the preset's dt_max is dimensionless
                    preset["dt_max"] *= parts["units"].time_scale
                values = {**preset, **values}
            known = {f.name for f in dataclasses.fields(sub)} - {"function"}
            unknown = set(values) - known
            if unknown:
                hint = ""
                if key == "model" and unknown & {"D", "K"}:
                    hint = " (D and K belong in a [units] section)"
                raise SceneError(
                    f"unknown key(s) {sorted(unknown)} in [{key}]; known: {sorted(known)}{hint}"
                )
            if "times" in values:
                if not isinstance(values["times"], (list, tuple)):
                    raise SceneError(f"scene.{key}.times must be a list of times")
                values["times"] = tuple(values["times"])
            try:
                parts[key] = sub(**values)
            except TypeError as exc:
                raise SceneError(f"scene section [{key}]: {exc}") from None
        return cls(**parts)

    def to_dict(self) -> dict:
        """Nested dicts of the set values (None and callables are left out)."""
        out = {}
        for name in SECTIONS:  # [units] first
            section = getattr(self, name)
            if section is None:
                continue
            values = {}
            for g in dataclasses.fields(section):
                v = getattr(section, g.name)
                if v is None or g.name == "function":
                    continue
                values[g.name] = list(v) if isinstance(v, tuple) else v
            out[name] = values
        return out

    @classmethod
    def from_toml(cls, path, overrides: Sequence[str] = ()) -> Scene:
        """Read a scene file; ``overrides`` are ``section.key=value`` strings (TOML values)."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise SceneError(f"scene file {path} cannot be read: {exc.strerror}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"scene file {path} is not valid TOML: {exc}") from None
        for item in overrides:
            apply_override(data, item)
        return cls.from_dict(data)

    def to_toml(self) -> str:
        lines = []
        for section, values in self.to_dict().items():
            tables = {k: v for k, v in values.items() if isinstance(v, dict) and v}
            values = {k: v for k, v in values.items() if not isinstance(v, dict) or v}
            lines.append(f"[{section}]")
            for k, v in values.items():
                if k not in tables:
                    lines.append(f"{k} = {_toml_value(v)}")
            for k, table in tables.items():
                lines.append(f"[{section}.{k}]")
                lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in table.items())
            lines.append("")
        return "\n".join(lines)

    def dimensionless(self) -> Scene:
        """The scene in the paper's units (D = K = 1): the identity without a
        ``[units]`` section, else the rescaling (20) (see :class:`Units`)."""
        if self.units is None:
            return self
        return _rescale(self, self.units, -1)

    def in_units(self, units: Units) -> Scene:
        """The inverse of :meth:`dimensionless`: this dimensionless scene expressed in
        ``units`` (lengths × (K/D)^½, times × K/D², …)."""
        if self.units is not None:
            raise SceneError("in_units() takes a dimensionless scene (this one has [units])")
        return dataclasses.replace(_rescale(self, units, +1), units=units)

    def at_rotation_rate(self, factor: float) -> Scene:
        """The same drum and mixture turning ``factor`` times as fast.

        The paper's scalings: the mobility M0 and D grow like ω (eqs. 14, 18), and so
        does K (= M0 × an ω-independent constant, which is what makes a ∝ ω after
        eq. 21 come out), so the dimensional a, c, d, e (and the asymmetry g, from the
        same expansion of the slope in ω) grow like ω², b, D, K like ω; in the paper's
        units a, c, d, e, g grow like ω and b is independent of ω (after eq. 21), while
        the time unit K/D² shrinks like 1/ω.  Lengths are unchanged, and so is the physical duration
        of the run: dimensional times are kept, dimensionless ones grow like ω.
        """
        _finite("rotation factor", factor)
        if factor <= 0:
            _fail("rotation factor", factor, "must be > 0 (a ratio of rotation rates)")
        m, r = self.model, float(factor)
        drive = r * r if self.units is not None else r
        model = dataclasses.replace(
            m,
            a=m.a * drive,
            c=None if m.c is None else m.c * drive,
            d=m.d * drive,
            e=m.e * drive,
            asymmetry=m.asymmetry * drive,
        )
        if self.units is not None:
            u = self.units
            units = dataclasses.replace(u, D=u.D * r, K=u.K * r)
            return dataclasses.replace(
                self, model=dataclasses.replace(model, b=m.b * r), units=units
            )
        return dataclasses.replace(_scale_times(self, r), model=model)


def _scale_times(scene: Scene, k: float) -> Scene:
    """Every time of the scene multiplied by k."""
    tm, out = scene.time, scene.output
    time = dataclasses.replace(
        tm,
        dt=tm.dt * k,
        t_end=tm.t_end * k,
        dt_min=tm.dt_min * k,
        dt_max=None if tm.dt_max is None else tm.dt_max * k,
    )
    output = dataclasses.replace(
        out,
        times=tuple(t * k for t in out.times),
        checkpoint_every=None if out.checkpoint_every is None else out.checkpoint_every * k,
    )
    return dataclasses.replace(scene, time=time, output=output)


def _rescale(scene: Scene, units: Units, sign: int) -> Scene:
    """Eq. (20): sign = −1 from ``units`` to the paper's units, +1 back."""
    sc = {k: v**sign for k, v in units.scales().items()}
    ell, rate = sc["length"], sc["rate"]

    def length(v):
        return None if v is None else v * ell

    dom = scene.domain
    domain = dataclasses.replace(
        dom, R=dom.R * ell, L=length(dom.L), h=dom.h * ell, depth=length(dom.depth)
    )
    m = scene.model
    model = dataclasses.replace(
        m,
        a=m.a * rate,
        b=m.b * sc["b"],
        c=None if m.c is None else m.c * rate,
        d=m.d * rate,
        e=m.e * rate,
        asymmetry=m.asymmetry * sc["asymmetry"],
    )
    initial = scene.initial
    if initial.noise_dx is not None:
        initial = dataclasses.replace(initial, noise_dx=initial.noise_dx * ell)
    if initial.function is not None:  # the user's ψ₀ takes coordinates in its own units
        f, back = initial.function, 1.0 / ell

        def function(x):
            return f(np.asarray(x, dtype=float) * back)

        initial = dataclasses.replace(initial, function=function)
    out = dataclasses.replace(scene, domain=domain, model=model, initial=initial, units=None)
    return _scale_times(out, sc["time"])


SECTIONS = {  # [units] first: the other sections are read in its units
    "units": Units,
    "domain": Domain,
    "model": Model,
    "initial": Initial,
    "time": Time,
    "output": Output,
    "solver": Solver,
}
OPTIONAL = {"units"}  # sections that may be absent (None)


def apply_override(data: dict, item: str):
    """Set ``section.key=value`` (value parsed as TOML, else taken as a string)."""
    if "=" not in item or "." not in item.split("=", 1)[0]:
        raise SceneError(f"--set {item!r}: expected section.key=value")
    dotted, raw = item.split("=", 1)
    *path, key = dotted.strip().split(".")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    node = data
    for part in path:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise SceneError(f"--set {item!r}: {part} is not a section")
    node[key] = value


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")
