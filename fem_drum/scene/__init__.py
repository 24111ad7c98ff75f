"""Scenes: what a user asks fem-drum to simulate.

A :class:`Scene` groups the drum (:class:`Domain`, with its free surface
:class:`FreeSurface`: the radial interval and q(x)), the model's parameters
(:class:`Model`), the initial mixture (:class:`Initial`), the time stepping
(:class:`Time`), what to write (:class:`Output`) and, optionally, physical units
(:class:`Units`).  Every value is checked when the scene is made, before any work
starts; a bad value raises :class:`SceneError` naming the field, the value and the
allowed range.

This package is pure Python + NumPy (no DOLFINx, no MPI), so the reference solvers can
use the same free surface and initial fields as the finite-element solver.  One role
per module:

    errors.py    SceneError and the type and range checks
    geometry.py  FreeSurface, filling_of_depth, depth_of_filling
    noise.py     the lattice noise of the initial mixture
    presets.py   the accuracy presets of [time]
    sections.py  Domain, Model, Initial, Time, Solver, Output
    size.py      cells, unknowns and memory of a scene; the size guard's test
    units.py     Units, eq. (20) both ways, rotation-rate rescaling
    toml_io.py   TOML reading and writing, --set overrides
    scene.py     Scene: the sections together
    restart.py   what a restart may change (check_restart)
    formulation.py  model.formulation = "auto": the saturation estimate and the choice
"""

from fem_drum.scene.errors import SceneError
from fem_drum.scene.geometry import FreeSurface, depth_of_filling, filling_of_depth
from fem_drum.scene.noise import lattice_noise, lattice_uniform
from fem_drum.scene.presets import ACCURACY_PRESETS
from fem_drum.scene.restart import check_restart
from fem_drum.scene.scene import OPTIONAL, SECTIONS, Scene
from fem_drum.scene.sections import Domain, Initial, Model, Output, Solver, Time
from fem_drum.scene.size import SizeError, SizeEstimate
from fem_drum.scene.toml_io import apply_override
from fem_drum.scene.units import Units

__all__ = [
    "ACCURACY_PRESETS",
    "OPTIONAL",
    "SECTIONS",
    "Domain",
    "FreeSurface",
    "Initial",
    "Model",
    "Output",
    "Scene",
    "SceneError",
    "SizeError",
    "SizeEstimate",
    "Solver",
    "Time",
    "Units",
    "apply_override",
    "check_restart",
    "depth_of_filling",
    "filling_of_depth",
    "lattice_noise",
    "lattice_uniform",
]
