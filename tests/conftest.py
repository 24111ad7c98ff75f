"""Shared fixtures.  Under ``mpirun -n N pytest`` every rank runs the same tests; only
rank 0 reports, the exit code of every rank still counts."""

import gc

import pytest
from mpi4py import MPI

from fem_drum.parallel import abort_on_uncaught_exception

abort_on_uncaught_exception()  # under mpirun, a rank that fails outside a test aborts the job


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    if MPI.COMM_WORLD.rank > 0:
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            config.pluginmanager.unregister(reporter)


@pytest.fixture(autouse=True)
def _collect_garbage_together():
    """Under mpirun, Python's cyclic garbage collector runs on every rank at the
    collection points of that rank's own allocations, and some destructors of the objects
    it frees are collective (``LinearProblem.__del__`` destroys its KSP; measured on 2
    ranks, destroying a KSP with a MUMPS factor on rank 0 waits until rank 1 destroys
    its own): collected at different moments, one rank waits in such a destructor
    while the other goes on into the next test's collectives.  So the
    automatic collector is off on more than one rank and the garbage is collected on
    every rank after each test, at the same point."""
    if MPI.COMM_WORLD.size == 1:
        yield
        return
    gc.disable()
    yield
    gc.collect()
    MPI.COMM_WORLD.barrier()


@pytest.fixture
def comm():
    return MPI.COMM_WORLD


@pytest.fixture
def shared_tmp(tmp_path, comm):
    """A temporary folder that is the same on every rank (rank 0's tmp_path)."""
    return type(tmp_path)(comm.bcast(str(tmp_path), root=0))
