"""Scenes: what a user asks fem-drum to simulate.

A :class:`Scene` groups the drum (:class:`Domain`), the model's parameters
(:class:`Model`), the initial mixture (:class:`Initial`), the time stepping
(:class:`Time`) and what to write (:class:`Output`).  Every value is checked when the
scene is made, before any work starts; a bad value raises :class:`SceneError` naming
the field, the value and the allowed range.

This module is pure Python + NumPy (no DOLFINx), so the reference solvers can use the
same initial fields as the finite-element solver.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


class SceneError(ValueError):
    """A scene value is outside its allowed range."""


def _fail(name: str, value, allowed: str):
    raise SceneError(f"scene.{name} = {value!r} is not allowed: {allowed}")


def _finite(name: str, value, allowed: str = "must be a finite number"):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(name, value, allowed)


def _positive(name: str, value):
    _finite(name, value, "must be a finite number > 0")
    if value <= 0:
        _fail(name, value, "must be > 0")


@dataclass(frozen=True)
class Domain:
    """The drum: radial half-width ``R``; axial length ``L`` (``None``: the 1D radial
    problem on [−R, R]); mesh size ``h``; Lagrange degree of ψ and μ."""

    R: float = 4.0
    L: float | None = None
    h: float = 0.1
    degree: int = 1
    cell: str = "triangle"  # 2D only: "triangle" or "quadrilateral"
    mesh_file: str | None = None  # 2D only: a meshio-readable periodic rectangle

    def __post_init__(self):
        _positive("domain.R", self.R)
        if self.L is not None:
            _positive("domain.L", self.L)
        _positive("domain.h", self.h)
        if self.h > self.R:
            _fail("domain.h", self.h, f"must be at most R = {self.R} (at least 2 cells across)")
        if self.degree not in (1, 2):
            _fail("domain.degree", self.degree, "must be 1 (P1) or 2 (P2)")
        if self.cell not in ("triangle", "quadrilateral"):
            _fail("domain.cell", self.cell, 'must be "triangle" or "quadrilateral"')
        if self.mesh_file is not None and self.L is None:
            _fail("domain.mesh_file", self.mesh_file, "needs an axial length L (2D scenes only)")

    @property
    def dim(self) -> int:
        return 1 if self.L is None else 2

    def cells(self) -> tuple[int, ...]:
        """Number of cells per direction for a structured mesh of size ≈ h."""
        nx = max(2, round(2 * self.R / self.h))
        if self.L is None:
            return (nx,)
        return (nx, max(2, round(self.L / self.h)))


@dataclass(frozen=True)
class Model:
    """Parameters of eq. (16) in dimensionless units (D = K = 1).

    μ = artanh ψ − [a q + (b + c q) ψ + d q ψ² + e q ψ³] − ∇²ψ,  q = R² − x².
    ``c`` defaults to ``a`` (the paper's simplified model, eq. 21); ``d`` and ``e`` are
    the general-model terms, absent unless non-zero.  ``formulation`` selects the
    artanh (chemical-potential) form or the equivalent log-free form of eq. (13).
    """

    a: float = 0.03
    b: float = 0.9
    c: float | None = None
    d: float = 0.0
    e: float = 0.0
    formulation: str = "artanh"

    def __post_init__(self):
        _finite("model.a", self.a)
        if self.a < 0:
            _fail("model.a", self.a, "must be >= 0 (a is proportional to the rotation rate)")
        _finite("model.b", self.b)
        if self.c is not None:
            _finite("model.c", self.c)
        _finite("model.d", self.d)
        _finite("model.e", self.e)
        if self.formulation not in ("artanh", "log_free"):
            _fail("model.formulation", self.formulation, 'must be "artanh" or "log_free"')

    @property
    def c_value(self) -> float:
        return self.a if self.c is None else self.c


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
        u = lattice_noise(x, dx, domain.R, self.seed, domain.L)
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
    """Lattice values at spacing dx anchored at (−R, 0), multilinearly interpolated.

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


@dataclass(frozen=True)
class Time:
    """Time stepping: backward Euler from t = 0 to ``t_end`` with step ``dt``.

    A step whose Newton iteration fails is rejected and retried with dt/2, down to
    ``dt_min``.  With ``adaptive`` the step follows an estimate of the backward Euler
    local error, max|ψⁿ⁺¹ − ψⁿ − (Δtₙ/Δtₙ₋₁)(ψⁿ − ψⁿ⁻¹)|/2, kept near ``tol``
    (steps whose estimate exceeds 4·tol are redone smaller), between ``dt_min`` and
    ``dt_max``.
    """

    dt: float = 0.01
    t_end: float = 10.0
    scheme: str = "backward_euler"
    adaptive: bool = False
    dt_min: float = 1e-9
    dt_max: float | None = None
    tol: float = 1e-3

    def __post_init__(self):
        _positive("time.dt", self.dt)
        _positive("time.tol", self.tol)
        _positive("time.t_end", self.t_end)
        _positive("time.dt_min", self.dt_min)
        if self.dt_min > self.dt:
            _fail("time.dt_min", self.dt_min, f"must not exceed dt = {self.dt}")
        if self.dt_max is not None:
            _positive("time.dt_max", self.dt_max)
            if self.dt_max < self.dt:
                _fail("time.dt_max", self.dt_max, f"must be at least dt = {self.dt}")
        if self.scheme != "backward_euler":
            _fail("time.scheme", self.scheme, 'must be "backward_euler"')


@dataclass(frozen=True)
class Output:
    """Where and when to write: ``folder``, output ``times`` (simulation times)."""

    folder: str = "out"
    times: tuple[float, ...] = ()
    fields: bool = True

    def __post_init__(self):
        if not isinstance(self.folder, str) or not self.folder:
            _fail("output.folder", self.folder, "must be a non-empty path")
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

    def __post_init__(self):
        for name, cls in (
            ("domain", Domain),
            ("model", Model),
            ("initial", Initial),
            ("time", Time),
            ("output", Output),
        ):
            if not isinstance(getattr(self, name), cls):
                _fail(name, getattr(self, name), f"must be a {cls.__name__}")
        for t in self.output.times:
            if t > self.time.t_end:
                _fail("output.times", t, f"must not exceed time.t_end = {self.time.t_end}")

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        """Build from nested dicts (as read from TOML); unknown keys are errors."""
        parts = {}
        sections = {"domain": Domain, "model": Model, "initial": Initial, "time": Time,
                    "output": Output}
        for key in data:
            if key not in sections:
                raise SceneError(f"unknown scene section [{key}]; known: {', '.join(sections)}")
        for key, sub in sections.items():
            values = dict(data.get(key, {}))
            known = {f.name for f in dataclasses.fields(sub)} - {"function"}
            unknown = set(values) - known
            if unknown:
                raise SceneError(
                    f"unknown key(s) {sorted(unknown)} in [{key}]; known: {sorted(known)}"
                )
            if "times" in values:
                values["times"] = tuple(values["times"])
            parts[key] = sub(**values)
        return cls(**parts)

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            section = getattr(self, f.name)
            values = {}
            for g in dataclasses.fields(section):
                v = getattr(section, g.name)
                if v is None or g.name == "function":
                    continue
                values[g.name] = list(v) if isinstance(v, tuple) else v
            out[f.name] = values
        return out
