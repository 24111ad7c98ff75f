"""What running under MPI needs beyond the solver: aborting the whole job when one rank
fails, and a clear message when DOLFINx is missing.

Nothing here runs on import: entry points (the CLI's ``main``, the test suite's
conftest) call :func:`abort_on_uncaught_exception`; the finite-element modules call
:func:`require_dolfinx` before importing DOLFINx (which also initialises SLEPc on every
rank, :func:`initialise_slepc`).
"""

from __future__ import annotations

import sys

MIN_DOLFINX = (0, 9)


def abort_on_uncaught_exception() -> None:
    """Under mpirun, an exception on one rank would leave the others waiting in a
    collective forever: print it and abort the whole job instead.  (Serial: nothing
    changes; a second call changes nothing either.)"""
    from mpi4py import MPI

    if MPI.COMM_WORLD.size == 1 or getattr(sys.excepthook, "aborts_mpi_job", False):
        return  # serial, or installed already
    previous = sys.excepthook

    def hook(kind, value, tb):
        previous(kind, value, tb)
        sys.stderr.flush()
        MPI.COMM_WORLD.Abort(1)

    hook.aborts_mpi_job = True
    sys.excepthook = hook


def require_dolfinx() -> None:
    """Raise an ImportError that says how to get DOLFINx ≥ 0.9 if this Python cannot
    import it (or has an older one)."""
    try:
        import dolfinx
    except ImportError as exc:
        raise ImportError(
            "fem-drum needs DOLFINx >= 0.9 (FEniCSx), which this Python "
            f"({sys.executable}) cannot import: {exc}.\n"
            "Run fem-drum inside its environment, e.g. `scripts/fenicsx-env python3 ...`, "
            "or install the Debian 13 packages listed in env/debian-packages.txt."
        ) from exc
    parts = []
    for token in dolfinx.__version__.split(".")[:2]:
        digits = "".join(ch for ch in token if ch.isdigit())
        parts.append(int(digits or 0))
    if tuple(parts) < MIN_DOLFINX:
        raise ImportError(
            f"fem-drum needs DOLFINx >= {'.'.join(map(str, MIN_DOLFINX))}, "
            f"found {dolfinx.__version__} at {dolfinx.__file__}."
        )
    initialise_slepc()


def initialise_slepc() -> None:
    """Import slepc4py (initialising SLEPc) now, on every rank that imports fem-drum's
    finite-element modules, rather than at the first eigen solve.

    Under mpirun, a process that imported slepc4py runs a collective garbage clean-up on
    PETSC_COMM_WORLD inside PetscFinalize at exit (an MPI_Allreduce, seen with gdb); a
    process that did not skips it.  So when only some ranks import it (an eigen solve on
    rank 0 alone, on COMM_SELF) the job never exits: rank 0 waits in that Allreduce,
    the others in MPI_Finalize (PETSc 3.22, Open MPI 5;
    tests/test_environment.py::test_exit_after_one_rank_used_slepc).  Without
    slepc4py (no eigen solves), nothing happens."""
    try:
        import slepc4py.SLEPc  # noqa: F401
    except ImportError:
        pass
