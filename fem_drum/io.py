"""Output: CSV tables and time series (rank 0 only), XDMF fields for ParaView."""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
from mpi4py import MPI


def prepare_folder(folder: str | os.PathLike, comm: MPI.Comm = MPI.COMM_WORLD) -> Path:
    """Create the output folder (rank 0) and make every rank wait for it."""
    path = Path(folder)
    error = None
    if comm.rank == 0:
        try:
            path.mkdir(parents=True, exist_ok=True)
            if not os.access(path, os.W_OK):
                error = f"output folder {path} is not writable"
        except OSError as exc:
            error = f"cannot create output folder {path}: {exc}"
    error = comm.bcast(error, root=0)
    if error:
        raise OSError(error)
    return path


def write_columns(path, columns: Mapping[str, Sequence], comm: MPI.Comm = MPI.COMM_WORLD):
    """Write equal-length columns as CSV (rank 0); shorter columns are padded empty."""
    if comm.rank != 0:
        return
    names = list(columns)
    n = max(len(columns[k]) for k in names)
    tmp = Path(str(path) + ".part")
    with open(tmp, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for i in range(n):
            writer.writerow(
                [_fmt(columns[k][i]) if i < len(columns[k]) else "" for k in names]
            )
    tmp.replace(path)  # never leave a half-written table under the final name


def _fmt(value):
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return value


class TimeSeriesWriter:
    """Appends one row per accepted step to a CSV file (rank 0), flushed each row, so
    a killed run keeps everything up to its last step."""

    def __init__(self, path, comm: MPI.Comm = MPI.COMM_WORLD, append: bool = False):
        self.comm, self.path, self._fh, self._writer, self._names = comm, Path(path), None, None, None
        self._append = append

    def write(self, record):
        if self.comm.rank != 0:
            return
        row = asdict(record) if not isinstance(record, Mapping) else dict(record)
        if self._fh is None:
            exists = self._append and self.path.exists() and self.path.stat().st_size > 0
            self._fh = open(self.path, "a" if exists else "w", newline="")
            self._writer = csv.writer(self._fh)
            self._names = list(row)
            if not exists:
                self._writer.writerow(self._names)
        self._writer.writerow([_fmt(row[k]) for k in self._names])
        self._fh.flush()

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class FieldWriter:
    """ψ and μ as separate named P1 functions in one XDMF time series.

    The file is closed after every write (and reopened in append mode for the next),
    so the XML and the HDF5 data on disk are complete up to the last write even if the
    run is killed: ParaView opens ``fields.xdmf`` at any moment.
    """

    def __init__(self, path, msh, comm: MPI.Comm = MPI.COMM_WORLD):
        from dolfinx import fem, io

        self._io = io
        self.path, self.comm = Path(path), comm
        self.space = fem.functionspace(msh, ("Lagrange", 1))
        self.psi = fem.Function(self.space, name="psi")
        self.mu = fem.Function(self.space, name="mu")
        with io.XDMFFile(comm, self.path, "w") as xdmf:
            xdmf.write_mesh(msh)
        self.times: list[float] = []

    def write(self, t: float, psi, mu):
        """Write ψ and μ (any Lagrange degree; interpolated to P1) at time t."""
        self.psi.interpolate(psi)
        self.mu.interpolate(mu)
        with self._io.XDMFFile(self.comm, self.path, "a") as xdmf:
            xdmf.write_function(self.psi, t)
            xdmf.write_function(self.mu, t)
        self.times.append(float(t))


class MeshFileError(ValueError):
    """A mesh file is missing, unreadable or does not describe the scene's drum."""


def read_mesh(path, comm: MPI.Comm = MPI.COMM_WORLD, R: float | None = None,
              L: float | None = None):
    """Read a triangle mesh of the drum with meshio (rank 0) and distribute it.

    The mesh must cover [−R, R] × [0, L] (checked when R and L are given) and, for
    the periodic axis, have matching nodes on y = 0 and y = L (as gmsh's
    ``Periodic Curve`` produces).
    """
    import basix.ufl
    import ufl
    from dolfinx import mesh as dmesh

    cells = points = None
    error = None
    if comm.rank == 0:
        try:
            import meshio

            if not Path(path).is_file():
                raise FileNotFoundError(path)
            data = meshio.read(str(path))
            tri = [c.data for c in data.cells if c.type == "triangle"]
            if not tri:
                raise MeshFileError(f"mesh file {path} holds no triangles")
            cells = np.vstack(tri).astype(np.int64)
            points = np.ascontiguousarray(data.points[:, :2], dtype=np.float64)
            error = _check_drum_mesh(path, points, R, L)
        except FileNotFoundError:
            error = f"mesh file {path} does not exist"
        except MeshFileError as exc:
            error = str(exc)
        except (Exception, SystemExit) as exc:  # meshio may even sys.exit on a bad file
            detail = str(exc) if not isinstance(exc, SystemExit) else "unknown or corrupt format"
            error = f"mesh file {path} cannot be read: {detail}"
    error = comm.bcast(error, root=0)
    if error:
        raise MeshFileError(error)
    if comm.rank != 0:
        cells = np.empty((0, 3), dtype=np.int64)
        points = np.empty((0, 2), dtype=np.float64)
    element = basix.ufl.element("Lagrange", "triangle", 1, shape=(2,))
    partitioner = dmesh.create_cell_partitioner(dmesh.GhostMode.shared_facet)
    return dmesh.create_mesh(comm, cells, points, ufl.Mesh(element), partitioner=partitioner)


def _check_drum_mesh(path, points, R, L):
    lo, hi = points.min(axis=0), points.max(axis=0)
    if R is not None and L is not None:
        expected_lo, expected_hi = np.array([-R, 0.0]), np.array([R, L])
        if not (np.allclose(lo, expected_lo, atol=1e-8 * L) and np.allclose(hi, expected_hi, atol=1e-8 * L)):
            return (f"mesh file {path} spans [{lo[0]:g}, {hi[0]:g}] x [{lo[1]:g}, {hi[1]:g}], "
                    f"but the scene's drum is [{-R:g}, {R:g}] x [0, {L:g}]")
    else:
        L = hi[1] - lo[1]
    tol = 1e-8 * max(1.0, L)
    bottom = np.sort(points[np.abs(points[:, 1] - lo[1]) < tol, 0])
    top = np.sort(points[np.abs(points[:, 1] - hi[1]) < tol, 0])
    if bottom.size != top.size or np.max(np.abs(bottom - top), initial=0.0) > tol:
        return (f"mesh file {path} is not periodic in y: the nodes on y = {lo[1]:g} and "
                f"y = {hi[1]:g} do not match (mesh it with gmsh 'Periodic Curve')")
    return None
