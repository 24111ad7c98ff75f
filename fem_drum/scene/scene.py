"""The :class:`Scene`: what a user asks fem-drum to simulate, the sections together.

Built from nested dicts (:meth:`Scene.from_dict`, unknown keys are errors) or a TOML
file (:meth:`Scene.from_toml`), written back with :meth:`Scene.to_toml`, and rescaled
to the paper's units, to physical units or to another rotation rate
(:mod:`fem_drum.scene.units`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

from fem_drum.scene import toml_io
from fem_drum.scene import units as _units
from fem_drum.scene.errors import SceneError, fail
from fem_drum.scene.noise import SMOOTH_MAX_MODES, smooth_modes
from fem_drum.scene.presets import ACCURACY_PRESETS
from fem_drum.scene.sections import (
    SMOOTH_WAVELENGTH,
    Domain,
    Initial,
    Model,
    Output,
    Solver,
    Time,
)
from fem_drum.scene.units import Units


@dataclass(frozen=True)
class Scene:
    """A whole scene: the drum, the model, the initial mixture, the time stepping, the
    output, the solver and (optional) physical units; checked together when made."""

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
                fail(name, value, f"must be a {cls.__name__}")
        for t in self.output.times:
            if t > self.time.t_end:
                fail("output.times", t, f"must not exceed time.t_end = {self.time.t_end}")
        every = self.output.checkpoint_every
        if every is not None and not self.time.t_end / every <= MAX_CHECKPOINTS:
            fail(
                "output.checkpoint_every",
                every,
                f"t_end / checkpoint_every must be at most {MAX_CHECKPOINTS:g} checkpoints",
            )
        dx, d = self.initial.noise_dx, self.domain
        for length in (2 * d.half_width, d.L):  # the noise lattice's indices stay exact
            if dx is not None and length is not None and not length / dx < 2**52:
                fail("initial.noise_dx", dx, f"must be at least {length:g} / 2^52 (the drum)")
        if self.initial.noise == "smooth" and self.initial.amplitude > 0:
            lam = dx or SMOOTH_WAVELENGTH
            nm, nn = smooth_modes(lam, d.half_width, d.L)
            if nm * nn > SMOOTH_MAX_MODES:
                fail(
                    "initial.noise_dx",
                    lam,
                    f"the smooth noise's shortest wavelength gives {nm} × {nn} modes on "
                    f"this drum, more than {SMOOTH_MAX_MODES}: give a longer one",
                )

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
            accuracy = values.get("accuracy") if key == "time" else None
            if isinstance(accuracy, str) and accuracy in ACCURACY_PRESETS:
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
        return cls.from_dict(toml_io.read_toml(path, overrides))

    def to_toml(self) -> str:
        """The scene as TOML text (what :meth:`from_toml` reads back)."""
        return toml_io.write_toml(self.to_dict())

    def dimensionless(self) -> Scene:
        """The scene in the paper's units (D = K = 1): the identity without a
        ``[units]`` section, else the rescaling (20) (see :class:`Units`)."""
        if self.units is None:
            return self
        return _units.rescale(self, self.units, -1)

    def in_units(self, units: Units) -> Scene:
        """The inverse of :meth:`dimensionless`: this dimensionless scene expressed in
        ``units`` (lengths × (K/D)^½, times × K/D², …)."""
        if self.units is not None:
            raise SceneError("in_units() takes a dimensionless scene (this one has [units])")
        return dataclasses.replace(_units.rescale(self, units, +1), units=units)

    def at_rotation_rate(self, factor: float) -> Scene:
        """The same drum and mixture turning ``factor`` times as fast: the paper's
        scalings with ω (see :func:`fem_drum.scene.units.at_rotation_rate`); the
        physical duration of the run is kept."""
        return _units.at_rotation_rate(self, factor)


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
MAX_CHECKPOINTS = 1e6  # output.checkpoint_every: checkpoints per run, at most
