"""Linear stability of the radially segregated state: steady state, dispersion
relation σ(k) of axial modes, and the phase diagram.

- :mod:`~fem_drum.stability.steady`: the steady radial state ψ_s (Newton on (27)–(28)
  bordered by the mass constraint, continuation in the drive, dμ_s/d(mean));
- :mod:`~fem_drum.stability.spectrum`: the axial modes about it (SLEPc eigen solves,
  the bounds that place the shift, the regime of a point) — :class:`RadialStability`;
- :mod:`~fem_drum.stability.diagrams`: sweeps (phase diagrams, critical drives) and the
  modes of a periodic drum;
- :mod:`~fem_drum.stability.summary`: the text table of `fem-drum stability` (:func:`report`).

The names below are those the single module ``fem_drum.stability`` had.
"""

from fem_drum.stability.diagrams import (
    PhaseDiagram,
    critical_drives,
    periodic_modes,
    phase_diagram,
    stack,
)
from fem_drum.stability.spectrum import (
    EPS_PREFIX,
    LAMBDA_TOL,
    REGIMES,
    Dispersion,
    RadialStability,
    axial_wavenumber,
)
from fem_drum.stability.steady import (
    DIRECT,
    BorderedAssembler,
    SteadySolver,
    SteadyState,
    SteadyStateError,
    radial_domain,
)
from fem_drum.stability.summary import report

__all__ = [
    "DIRECT",
    "EPS_PREFIX",
    "LAMBDA_TOL",
    "REGIMES",
    "BorderedAssembler",
    "Dispersion",
    "PhaseDiagram",
    "RadialStability",
    "SteadySolver",
    "SteadyState",
    "SteadyStateError",
    "axial_wavenumber",
    "critical_drives",
    "periodic_modes",
    "phase_diagram",
    "radial_domain",
    "report",
    "stack",
]
