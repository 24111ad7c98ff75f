"""Time integration: the pure-Python step controller
(:mod:`~fem_drum.timestepping.controller`), the time schemes
(:mod:`~fem_drum.timestepping.schemes`) and the time loop that composes the pipeline
(:mod:`~fem_drum.timestepping.simulation`).  ``import fem_drum.timestepping.controller``
needs NumPy only; the rest needs DOLFINx."""


def __getattr__(name):  # Simulation & co. on demand: the controller stays light
    if name in ("Simulation", "StepFailure", "StepRecord"):
        from fem_drum.parallel import require_dolfinx

        require_dolfinx()  # the friendly message, before simulation imports dolfinx
        from fem_drum.timestepping import simulation

        return getattr(simulation, name)
    raise AttributeError(f"module 'fem_drum.timestepping' has no attribute {name!r}")


__all__ = ["Simulation", "StepFailure", "StepRecord"]
