"""fem-drum: segregation of rough and smooth granular mixtures in a rotating drum.

A finite-element solver, on FEniCSx 0.9, for the Puri–Hayakawa phenomenological
model: the order parameter ψ ∈ (−1, 1) (ψ > 0 rich in the rough material S, ψ < 0 in
the smooth material G) obeys a Cahn–Hilliard equation with degenerate mobility
(1 − ψ²), the artanh (entropic) potential and a radially varying drive a(R² − x²).

The finite-element modules need DOLFINx ≥ 0.9; importing fem_drum without it fails
with a message that says how to get it.  ``fem_drum.reference`` (finite differences,
static profile) needs only NumPy and SciPy.
"""

from fem_drum._version import __version__

_MIN_DOLFINX = (0, 9)


def _check_dolfinx():
    try:
        import dolfinx
    except ImportError as exc:
        raise ImportError(
            "fem-drum needs DOLFINx >= 0.9 (FEniCSx), which this Python "
            f"({__import__('sys').executable}) cannot import: {exc}.\n"
            "Run fem-drum inside its environment, e.g. `scripts/fenicsx-env python3 ...`, "
            "or install the Debian 13 packages listed in env/debian-packages.txt."
        ) from exc
    parts = []
    for token in dolfinx.__version__.split(".")[:2]:
        digits = "".join(ch for ch in token if ch.isdigit())
        parts.append(int(digits or 0))
    if tuple(parts) < _MIN_DOLFINX:
        raise ImportError(
            f"fem-drum needs DOLFINx >= {'.'.join(map(str, _MIN_DOLFINX))}, "
            f"found {dolfinx.__version__} at {dolfinx.__file__}."
        )


_check_dolfinx()


def _abort_on_uncaught_exception():
    """Under mpirun, an exception on one rank would leave the others waiting in a
    collective forever: print it and abort the whole job instead."""
    import sys

    from mpi4py import MPI

    if MPI.COMM_WORLD.size == 1:
        return
    previous = sys.excepthook

    def hook(kind, value, tb):
        previous(kind, value, tb)
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)

    sys.excepthook = hook


_abort_on_uncaught_exception()

__all__ = ["__version__"]
