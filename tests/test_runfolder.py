"""The run folder package: file names, tables, status, and checkpoints through the
simulation's public checkpoint methods (serial, and the checkpoint under mpirun -n 2)."""

import json

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.runfolder import (
    RUN_FILES,
    OutputFolderError,
    TimeSeriesWriter,
    check_folder,
    find_checkpoint,
    read_checkpoint,
    read_timeseries,
    run_status,
    run_units,
    truncate_timeseries,
    write_checkpoint,
    write_status,
)
from fem_drum.scene import Domain, Initial, Model, Scene, Time


def gathered(f, comm):
    """(coordinates, values) of the owned degrees of freedom of f on every rank, sorted."""
    n = f.function_space.dofmap.index_map.size_local
    x = np.vstack(comm.allgather(f.function_space.tabulate_dof_coordinates()[:n, :2]))
    v = np.concatenate(comm.allgather(f.x.array[:n]))
    order = np.lexsort(np.round(x, 9).T[::-1])
    return x[order], v[order]


def test_file_names_are_those_old_run_folders_have():
    assert RUN_FILES == (
        "scene.toml",
        "run.json",
        "timeseries.csv",
        "fields.xdmf",
        "fields.h5",
        "checkpoint.bp",
        "checkpoint.old.bp",
        "checkpoint.new.bp",
    )


def test_timeseries_round_trip_and_truncation(tmp_path):
    path = tmp_path / "timeseries.csv"
    with TimeSeriesWriter(path, MPI.COMM_SELF) as series:
        for k in range(5):
            series.write({"t": 0.5 * k, "dt": 0.5, "mass": 1e-17 * k})
    with open(path, "a") as fh:
        fh.write("2.5,0.5")  # a row cut off by a kill
    truncate_timeseries(path, 1.0, MPI.COMM_SELF)
    ts = read_timeseries(tmp_path)
    assert list(ts) == ["t", "dt", "mass"]
    np.testing.assert_array_equal(ts["t"], [0.0, 0.5, 1.0])
    assert ts["mass"][2] == 2e-17  # written with repr: no digits lost
    with TimeSeriesWriter(path, MPI.COMM_SELF, append=True) as series:
        series.write({"t": 1.5, "dt": 0.5, "mass": 0.0})
    np.testing.assert_array_equal(read_timeseries(tmp_path)["t"], [0.0, 0.5, 1.0, 1.5])


def test_status_and_folder_checks(tmp_path):
    comm = MPI.COMM_SELF
    check_folder(tmp_path / "new", overwrite=False, restart=False, comm=comm)
    with pytest.raises(OutputFolderError, match="no run to continue"):
        check_folder(tmp_path, overwrite=False, restart=True, comm=comm)
    assert run_status(tmp_path) is None and run_units(tmp_path) == ("", "")
    write_status(tmp_path, comm, "running", 2.0, {"length": "cm", "time": "s"})
    assert run_status(tmp_path) == "running" and run_units(tmp_path) == (" [cm]", " [s]")
    with pytest.raises(OutputFolderError, match="already holds a run"):
        check_folder(tmp_path, overwrite=False, restart=False, comm=comm)
    check_folder(tmp_path, overwrite=True, restart=False, comm=comm)


@pytest.mark.mpi
def test_checkpoint_round_trip_through_the_public_methods(comm, shared_tmp):
    from fem_drum.timestepping import Simulation

    scene = Scene(
        domain=Domain(R=4.0, L=4.0, h=0.5),
        model=Model(a=0.03, b=0.9),
        initial=Initial(seed=3),
        time=Time(dt=0.05, t_end=1.0, adaptive=True),
    )
    sim = Simulation(scene, comm)
    sim.advance(1.0)
    write_checkpoint(shared_tmp, sim, {"rejected": 0, "steps": 7})
    path = find_checkpoint(shared_tmp)
    assert path == shared_tmp / "checkpoint.bp"
    state = json.loads((path / "state.json").read_text())
    assert list(state) == [
        "t",
        "dt_next",
        "last_err",
        "last_ratio",
        "last_step",
        "dt",
        "adaptive",
        "steps",
        "formulation",  # what "auto" resolved to: a restart keeps it (issue 15)
        "rejected",
        "ranks",
        "format",
        "fields",
        "files",
    ]
    assert state["steps"] == 7 and state["ranks"] == comm.size
    assert state["formulation"] == "artanh"
    assert state["fields"] == ["psi", "mu", "psi_prev"] and "data.0" in state["files"]
    msh, state, load = read_checkpoint(path, comm)
    other = Simulation(scene, comm, mesh=msh)
    load(other)
    before, after = sim.checkpoint_state(), other.checkpoint_state()
    for key in ("t", "dt_next", "last_err", "last_ratio", "last_step"):
        assert after[key] == before[key], key
    for field in ("psi", "mu"):
        x, a = sim.gather(field)
        y, b = other.gather(field)
        np.testing.assert_array_equal(y, x)  # the mesh rebuilt from the scene: the same
        np.testing.assert_array_equal(b, a)  # the values as written, slaves included
    assert [f.name for f in other.checkpoint_fields()] == ["psi", "mu", "psi_prev"]
    x, a = gathered(sim.checkpoint_fields()[2], comm)
    y, b = gathered(other.checkpoint_fields()[2], comm)
    np.testing.assert_array_equal(y, x)
    np.testing.assert_array_equal(b, a)  # ψ_prev itself is stored, not ψ − increment
    assert np.max(np.abs(a - sim.gather("psi")[1])) > 1e-6  # one step ago, not ψ itself
    sim.close()
    other.close()
