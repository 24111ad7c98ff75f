"""Checkpoints (adios4dolfinx): the state a run continues from, on any number of ranks.

A checkpoint folder holds the mesh and the fields the simulation names in
``checkpoint_fields()`` (ψ, μ and ψ one step ago: ``psi``, ``mu``, ``psi_prev``; BDF2
adds its history ``psi_nm1`` or ``w_nm1`` and the controller's ``psi_older``), both
in the mesh's *input* order (the order in which the scene's mesh builder made the
cells, independent of the partition), and ``state.json``: the simulation's
``checkpoint_state()`` (t, the step controller's state, the step count), the run's
counters and scene, the rank count, and a manifest — size and SHA-256 of every other
file of the checkpoint.  Everything goes through those public methods and
``restore(fields, state)``: this module does not know how the simulation stores its
state.

Restarting rebuilds the mesh from the scene, exactly as the interrupted run built it
(same cells, same partition on the same rank count, hence the same arithmetic), checks
it against the stored one and reads the fields into it: the continued run is the
uninterrupted one bit for bit on the same rank count.

A checkpoint is checked before any collective read (:func:`check_checkpoint`): rank 0
parses state.json, compares every file with the manifest and reads the ADIOS2 metadata
in a guarded way, then broadcasts its verdict, so a truncated or garbled checkpoint is a
:class:`CheckpointError` on every rank — never a hang inside ADIOS2 nor a traceback.
Checkpoints written before the manifest (no ``format`` in state.json) are still read:
their mesh comes from the file, their data sizes are checked for plausibility only.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from mpi4py import MPI

from fem_drum.scene import SceneError

if TYPE_CHECKING:
    from fem_drum.timestepping import Simulation

CHECKPOINT = "checkpoint.bp"
CHECKPOINT_OLD = "checkpoint.old.bp"
CHECKPOINT_NEW = "checkpoint.new.bp"
STATE = "state.json"
FORMAT = 2  # 2: mesh and fields in input order, with a manifest; absent: the first format
ENGINE = "BP4"
_ITEMSIZE = {"double": 8, "float": 4, "int64_t": 8, "int32_t": 4, "uint32_t": 4, "uint64_t": 8}


class CheckpointError(SceneError):
    """A checkpoint is missing, incomplete, corrupt or not of this scene (exit 2: the
    run folder is left as it was)."""


# ---------------------------------------------------------------------------- writing
def write_checkpoint(folder, sim: Simulation, extra: dict | None = None):
    """Write the simulation's checkpoint fields and state with adios4dolfinx.

    The new checkpoint is written beside the current one and swapped in only when
    complete (its ``state.json``, with the manifest, is written last), so a run killed
    at any moment leaves at least one complete checkpoint once the first has been
    written.  ``extra``: more entries for state.json (the runner's counters, the scene).
    """
    import adios4dolfinx

    comm = sim.comm
    folder = Path(folder)
    new, cur, old = folder / CHECKPOINT_NEW, folder / CHECKPOINT, folder / CHECKPOINT_OLD
    if comm.rank == 0 and new.exists():
        shutil.rmtree(new)
    comm.barrier()
    adios4dolfinx.write_mesh_input_order(new, sim.mesh, engine=ENGINE)
    fields = sim.checkpoint_fields()
    for f in fields:
        adios4dolfinx.write_function_on_input_mesh(new, f, engine=ENGINE, time=0.0, name=f.name)
    comm.barrier()
    if comm.rank == 0:
        extra = dict(extra or {})
        scene = extra.pop("scene", None)
        state = {
            **sim.checkpoint_state(),
            **extra,
            "ranks": comm.size,
            "format": FORMAT,
            "fields": [f.name for f in fields],
            "files": _manifest(new),
        }
        if scene is not None:
            state["scene"] = scene
        tmp = new / (STATE + ".part")
        tmp.write_text(json.dumps(state, indent=1))
        tmp.replace(new / STATE)
        if cur.exists():
            if old.exists():
                shutil.rmtree(old)
            cur.replace(old)
        new.replace(cur)
        if old.exists():
            shutil.rmtree(old)
    comm.barrier()


def _digest(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _manifest(path: Path) -> dict[str, list]:
    """{file name: [size, sha256]} of every file of a checkpoint folder but state.json."""
    return {
        p.name: [p.stat().st_size, _digest(p)]
        for p in sorted(path.iterdir())
        if p.is_file() and not p.name.startswith(STATE)
    }


# ---------------------------------------------------------------------------- finding
def checkpoint_candidates(folder) -> list[tuple[float, Path]]:
    """(t, path) of the checkpoint folders whose state.json records a time, newest first
    (the caller's rank only)."""
    found = []
    for name in (CHECKPOINT, CHECKPOINT_OLD, CHECKPOINT_NEW):
        path = Path(folder) / name
        try:
            t = json.loads((path / STATE).read_text())["t"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t):
            found.append((float(t), path))
    return sorted(found, key=lambda item: -item[0])


def find_checkpoint(folder) -> Path | None:
    """The most recent checkpoint in folder with a state.json (None if there is none);
    :func:`check_checkpoint` says whether it is usable."""
    found = checkpoint_candidates(folder)
    return found[0][1] if found else None


def find_usable_checkpoint(folder, comm: MPI.Comm = MPI.COMM_WORLD) -> tuple[Path, dict, list]:
    """(path, state, problems) of the most recent usable checkpoint in folder — the
    same on every rank; ``problems`` names the newer ones that were not usable.

    Raises :class:`CheckpointError` (on every rank) when there is none: with what was
    found, so that the caller can refuse the restart before anything is written."""
    verdict = None
    if comm.rank == 0:
        problems, chosen = [], None
        for _, path in checkpoint_candidates(folder):
            state, error = _verify(path)
            if error is None:
                chosen = (str(path), state)
                break
            problems.append(error)
        if chosen is None:
            problems = problems or [_why_none(Path(folder))]
        verdict = (chosen, problems)
    chosen, problems = comm.bcast(verdict, root=0)
    if chosen is None:
        raise CheckpointError(f"no usable checkpoint in {folder}: " + "; ".join(problems))
    return Path(chosen[0]), chosen[1], problems


def _why_none(folder: Path) -> str:
    cur = folder / CHECKPOINT
    if not cur.exists():
        return f"{cur.name} is missing"
    if not (cur / STATE).exists():
        return f"{cur.name}/{STATE} is missing (the checkpoint is incomplete)"
    return f"{cur.name}/{STATE} cannot be read or records no time"


# --------------------------------------------------------------------------- checking
def check_checkpoint(path, comm: MPI.Comm = MPI.COMM_WORLD) -> dict:
    """The state of the checkpoint at ``path`` once rank 0 has checked it (state.json,
    the files against the manifest, the ADIOS2 metadata); the same on every rank.
    Raises :class:`CheckpointError` on every rank if it is not usable."""
    verdict = _verify(Path(path)) if comm.rank == 0 else None
    state, error = comm.bcast(verdict, root=0)
    if error is not None:
        raise CheckpointError(error)
    return state


def _verify(path: Path) -> tuple[dict | None, str | None]:
    """(state, None) if the checkpoint at path is usable, else (None, reason) — never
    raises: it runs on rank 0 while the other ranks wait for its verdict."""
    try:
        return _verify_unguarded(path)
    except Exception as exc:  # e.g. a manifest of the wrong shape, an unreadable file
        return None, f"checkpoint {path} cannot be checked ({type(exc).__name__}: {exc})"


def _verify_unguarded(path: Path) -> tuple[dict | None, str | None]:
    where = f"checkpoint {path}"
    try:
        state = json.loads((path / STATE).read_text())
    except OSError as exc:
        return None, f"{where}: {STATE} cannot be read ({exc.strerror or exc})"
    except ValueError as exc:
        return None, f"{where}: {STATE} is not valid JSON ({exc})"
    error = _check_state(state)
    if error:
        return None, f"{where}: {STATE} {error}"
    files = state.get("files")
    if state.get("format") is not None:
        if state["format"] != FORMAT:
            return None, f"{where}: format {state['format']!r} is not one this version reads"
        if not isinstance(files, dict) or not files:
            return None, f"{where}: {STATE} lists no files"
        for name, entry in files.items():
            if not (
                isinstance(entry, list)
                and len(entry) == 2
                and isinstance(entry[0], int)
                and isinstance(entry[1], str)
            ):
                return None, f"{where}: {STATE} has a malformed manifest entry for {name!r}"
            p = path / name
            if not p.is_file():
                return None, f"{where}: {name} is missing"
            size = p.stat().st_size
            if size != entry[0]:
                return None, f"{where}: {name} has {size} bytes, {entry[0]} were written"
            if _digest(p) != entry[1]:
                return (
                    None,
                    f"{where}: {name} is corrupt (its checksum differs from the written one)",
                )
    else:  # the first format: no manifest, the files must at least be there
        for name in ("md.0", "md.idx", "data.0"):
            if not (path / name).is_file() or (path / name).stat().st_size == 0:
                return None, f"{where}: {name} is missing or empty"
    meta, error = _read_metadata(path, isolated=state.get("format") is None)
    if error:
        return None, f"{where}: {error}"
    names = state.get("fields") or sorted(
        k[: -len("_values")] for k in meta if k.endswith("_values")
    )
    needed = ["Points", "Topology"] + [
        f"{n}_{part}" for n in names for part in ("values", "dofmap", "XDofmap")
    ]
    missing = [k for k in needed if k not in meta]
    if missing:
        return None, f"{where}: the ADIOS2 data lack {', '.join(missing)}"
    payload = sum(math.prod(shape) * _ITEMSIZE.get(kind, 8) for kind, shape in meta.values())
    data = sum(p.stat().st_size for p in path.glob("data.*"))
    if data < payload:  # a truncated data file: reading it would hang inside ADIOS2
        return None, f"{where}: the data files hold {data} bytes, the metadata need {payload}"
    state = {**state, "fields": names, "shapes": {k: v[1] for k, v in meta.items()}}
    return state, None


def _check_state(state) -> str | None:
    """What is wrong with a state.json's contents (None: nothing)."""
    if not isinstance(state, dict):
        return "is not a JSON object"

    def number(key, positive=False, optional=False):
        v = state.get(key)
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"has no finite number {key!r} ({v!r})"
        if positive and v <= 0:
            return f"records {key} = {v!r} (must be > 0)"
        return None

    for key, positive, optional in (
        ("t", False, False),
        ("dt_next", True, False),
        ("last_err", False, False),
        ("last_step", True, True),
        ("dt_prev", True, True),  # BDF2's Δtₙ₋₁
        ("older_step", False, True),  # BDF2's older increment's step (0: the initial rate)
    ):
        error = number(key, positive, optional)
        if error:
            return error
    if state["t"] < 0:
        return f"records t = {state['t']!r} (must be >= 0)"
    if (state.get("older_step") or 0) < 0:
        return f"records older_step = {state['older_step']!r} (must be >= 0)"
    for key in ("steps", "ranks"):
        v = state.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "ranks" else 0):
            return f"has no valid {key!r} ({v!r})"
    return None


def _read_metadata(path: Path, isolated: bool = False) -> tuple[dict, str | None]:
    """({variable: (type, shape)}, None) from the checkpoint's ADIOS2 metadata, read on
    this rank alone (no data is read); ({}, reason) if ADIOS2 cannot read it.

    ``isolated``: read it in a child process (serial ADIOS2), for metadata no manifest
    vouches for — garbled metadata can crash ADIOS2's parser (measured: SIGSEGV for one
    in four randomly garbled md.0), which must not take the run down with it."""
    if isolated:
        return _read_metadata_isolated(path)
    try:
        from adios4dolfinx.adios2_helpers import adios2

        adios = adios2.ADIOS(MPI.COMM_SELF)
        io = adios.DeclareIO("fem_drum_checkpoint_check")
        io.SetEngine(ENGINE)
        engine = io.Open(str(path), adios2.Mode.ReadRandomAccess)
        try:
            table = {k: [v["Type"], v["Shape"]] for k, v in io.AvailableVariables().items()}
        finally:
            engine.Close()
            adios.RemoveIO("fem_drum_checkpoint_check")
    except Exception as exc:  # ADIOS2 raises plain RuntimeErrors/ValueErrors on bad files
        return {}, f"ADIOS2 cannot read its metadata ({_last_line(str(exc), exc)})"
    return _shapes(table), None


_METADATA_SCRIPT = """
import json, sys
import adios2  # without mpi4py: the serial build
b = adios2.bindings
adios = b.ADIOS()  # kept: the IO refers to it
io = adios.DeclareIO("m")
io.SetEngine(sys.argv[2])
engine = io.Open(sys.argv[1], b.Mode.ReadRandomAccess)
table = {k: [v["Type"], v["Shape"]] for k, v in io.AvailableVariables().items()}
engine.Close()
print(json.dumps(table))
"""


def _read_metadata_isolated(path: Path) -> tuple[dict, str | None]:
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PRTE_"))}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _METADATA_SCRIPT, str(path), ENGINE],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return {}, "ADIOS2 did not finish reading its metadata within 120 s"
    if proc.returncode != 0:
        how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
        return {}, f"ADIOS2 cannot read its metadata ({how}: {_last_line(proc.stderr)})"
    try:
        return _shapes(json.loads(proc.stdout)), None
    except (ValueError, TypeError, AttributeError) as exc:
        return {}, f"ADIOS2 cannot read its metadata ({exc})"


def _shapes(table: dict) -> dict:
    """{variable: (type, shape tuple)} of ADIOS2's {variable: [type, "n, m"]}."""
    return {
        name: (kind, tuple(int(x) for x in shape.replace(" ", "").split(",") if x))
        for name, (kind, shape) in table.items()
    }


def _last_line(text: str, exc: BaseException | None = None) -> str:
    lines = re.sub(r"\x1b\[[0-9;]*m", "", text).strip().splitlines()  # without colours
    return lines[-1] if lines else (type(exc).__name__ if exc else "no message")


# ---------------------------------------------------------------------------- reading
def read_checkpoint(
    path, comm: MPI.Comm = MPI.COMM_WORLD, state: dict | None = None
) -> tuple[object, dict, Callable[[Simulation], None]]:
    """(mesh, state, reader) of a checkpoint, checked first (:func:`check_checkpoint`,
    unless its ``state`` is passed, already checked).

    ``mesh`` is None for checkpoints in input order: build the simulation from its
    scene (the same mesh as the run that wrote it); for the first format it is the
    mesh read from the file.  ``reader(sim)`` checks that sim's mesh is the stored one,
    reads the fields into the spaces of ``sim.checkpoint_spaces()`` and hands them to
    ``sim.restore``; it raises :class:`CheckpointError` on every rank if they do not fit.
    """
    import adios4dolfinx

    path = Path(path)
    if state is None:
        state = check_checkpoint(path, comm)
    msh = None
    if state.get("format") is None:
        msh = adios4dolfinx.read_mesh(path, comm, engine=ENGINE)

    def reader(sim: Simulation) -> None:
        from dolfinx import fem

        spaces = sim.checkpoint_spaces()
        missing = [n for n in spaces if n not in state["fields"]]
        if missing:
            raise CheckpointError(f"checkpoint {path} lacks the field(s) {', '.join(missing)}")
        if state.get("format") is not None:
            _check_mesh(path, sim.mesh, state)
        for name, space in spaces.items():
            _check_dofmap(path, name, space, state)
        fields = {}
        for name, space in spaces.items():
            f = fem.Function(space, name=name)
            adios4dolfinx.read_function(path, f, engine=ENGINE, time=0.0, name=name)
            fields[name] = f
        sim.restore(fields, state)

    return msh, state, reader


def _agree(comm: MPI.Comm, error: str | None) -> None:
    """Raise ``error`` (the first rank's that has one) on every rank, if any rank has one."""
    errors = comm.allgather(error)
    first = next((e for e in errors if e), None)
    if first:
        raise CheckpointError(first)


def _check_mesh(path: Path, msh, state: dict) -> None:
    """The mesh built from the scene must be the stored one: the same number of cells
    and, cell by cell (in input order), the same vertices' centroid."""
    shapes = state["shapes"]
    tdim = msh.topology.dim
    cmap = msh.topology.index_map(tdim)
    n_cells = cmap.size_global
    stored_cells = shapes["Topology"][0]
    gdim = msh.geometry.dim
    error = None
    if stored_cells != n_cells or shapes["Points"][1] != gdim:
        error = (
            f"checkpoint {path} holds a mesh of {stored_cells} cells in {shapes['Points'][1]}D, "
            f"the scene makes {n_cells} cells in {gdim}D: the checkpoint is of another drum "
            "(domain.* cannot change on restart)"
        )
    _agree(msh.comm, error)
    try:
        points, topology = _read_arrays(path, ("Points", "Topology"))
        n_owned = cmap.size_local
        original = np.asarray(msh.topology.original_cell_index[:n_owned], dtype=np.int64)
        x = msh.geometry.x[:, :gdim]
        mine = x[msh.geometry.dofmap[:n_owned]].mean(axis=1)
        stored = points[topology[original]].mean(axis=1)
        scale = max(1.0, float(np.max(np.abs(points), initial=0.0)))
        worst = float(np.max(np.abs(mine - stored), initial=0.0))
        if worst > 1e-10 * scale:
            error = (
                f"checkpoint {path} holds another mesh than the scene makes (cells moved by "
                f"up to {worst:.3g}): the checkpoint is of another drum "
                "(domain.* cannot change on restart)"
            )
    except Exception as exc:  # a read that fails on one rank must not leave the others waiting
        error = f"checkpoint {path}: its mesh cannot be read ({exc})"
    _agree(msh.comm, error)


def _check_dofmap(path: Path, name: str, space, state: dict) -> None:
    """The stored field must have as many degrees of freedom per cell as ``space``."""
    n_cells = space.mesh.topology.index_map(space.mesh.topology.dim).size_global
    per_cell = space.dofmap.dof_layout.num_dofs * space.dofmap.bs
    stored = state["shapes"].get(f"{name}_dofmap", (0,))[0]
    if stored != n_cells * per_cell:
        raise CheckpointError(
            f"checkpoint {path}: {name} has {stored} cell dofs, the scene's space needs "
            f"{n_cells * per_cell} (domain.degree cannot change on restart)"
        )


def _read_arrays(path: Path, names) -> list[np.ndarray]:
    """Whole ADIOS2 variables of the checkpoint's first step, read on this rank alone."""
    from adios4dolfinx.adios2_helpers import adios2, adios_to_numpy_dtype

    dtypes = {**adios_to_numpy_dtype, "int64_t": np.int64, "int32_t": np.int32}
    adios = adios2.ADIOS(MPI.COMM_SELF)
    io = adios.DeclareIO("fem_drum_checkpoint_mesh")
    io.SetEngine(ENGINE)
    engine = io.Open(str(path), adios2.Mode.Read)
    out = []
    try:
        engine.BeginStep()
        for name in names:
            var = io.InquireVariable(name)
            shape = var.Shape()
            var.SetSelection([[0] * len(shape), list(shape)])
            arr = np.empty(shape, dtype=dtypes[var.Type()])
            engine.Get(var, arr, adios2.Mode.Sync)
            out.append(arr)
        engine.EndStep()
    finally:
        engine.Close()
        adios.RemoveIO("fem_drum_checkpoint_mesh")
    return out
