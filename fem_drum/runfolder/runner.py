"""Running a scene into an output folder: outputs, checkpoints, restart, progress.

Folder contents (:mod:`.layout`): ``scene.toml`` (the scene as resolved), ``run.json``
(status), ``timeseries.csv`` (one row per accepted step; with the entropy formulation
also ``log10_gap``, min log10(1 − |ψ|) from w), ``fields.xdmf``/``.h5`` (ψ and μ at the
scene's output times — without any, the initial and the final state — and w where it is
the unknown) and
``checkpoint.bp`` (adios4dolfinx: the last state, at every output time, every
``output.checkpoint_every`` time units and every ``output.checkpoint_wall`` seconds).
``restart=True`` continues a killed, interrupted or finished run in place from its
newest usable checkpoint, on any number of ranks — the uninterrupted run bit for bit on
the same rank count.  Everything a restart needs is checked before anything is written
(the checkpoint, the scene against the one the checkpoint records,
:func:`fem_drum.scene.check_restart`, the field series); a refusal leaves the folder as
it was.

Safety: the folder is locked while the run lives (:mod:`.lock`); SIGTERM/SIGINT stop
at the next step boundary with a final checkpoint (:mod:`.signals`; run.json
"interrupted"); a write that fails (full disk, file size limit) stops the run with
run.json "failed" and the reason, everything written before intact and no ``.part``
file left (:mod:`.storage`).

A scene with a ``[units]`` section is solved in the paper's units and written back
in its own: times (t, dt) and coordinates in ``units.time``/``units.length``, the
free energy in D·length^dim, μ in units of D; ``run.json`` says which ("units").
The checkpoint keeps the dimensionless state.

The runner reports through the ``fem_drum.runner`` logger (banner, progress, summary
at INFO; a solver failure at ERROR); :func:`fem_drum.log.configure` shows them.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from mpi4py import MPI

from fem_drum import __version__
from fem_drum.log import Progress, get_logger
from fem_drum.runfolder import checkpoint as ckpt
from fem_drum.runfolder.fields import FIELDS, FieldWriter, check_fields
from fem_drum.runfolder.layout import (
    SCENE,
    OutputFolderError,
    check_folder,
    remove_run_files,
    status_info,
    write_status,
    write_status_file,
)
from fem_drum.runfolder.lock import FolderLock
from fem_drum.runfolder.signals import Interrupted, StopRequest, signal_name
from fem_drum.runfolder.storage import (
    WriteFailure,
    atomic_write,
    describe_os_error,
    ensure_space,
    remove_parts,
    remove_quietly,
    tree_size,
)
from fem_drum.runfolder.tables import TIMESERIES, TimeSeriesWriter, truncate_timeseries
from fem_drum.runfolder.units import OutputUnits
from fem_drum.scene import Scene, SceneError, apply_override, check_restart
from fem_drum.scene.formulation import FormulationChoice, choose_formulation
from fem_drum.scene.formulation import resolved as resolved_formulation

if TYPE_CHECKING:
    from fem_drum.timestepping import Simulation, StepRecord

log = get_logger("runner")

__all__ = ["OutputFolderError", "RunSummary", "WriteFailure", "run"]


@dataclass
class RunSummary:
    t: float  # in the scene's time units
    steps: int
    rejected: int
    wall: float
    ranks: int
    status: str  # "finished", "failed" or "interrupted"
    folder: str
    signal: int = 0  # the signal that interrupted the run (exit code 128 + signal)
    reason: str = ""  # why it failed, one line


def _on_rank0(comm: MPI.Comm, action: Callable[[], object]):
    """Run a writing action on rank 0; every rank raises :class:`WriteFailure` if it
    failed.  Returns the action's result on rank 0 (None elsewhere)."""
    error = result = None
    if comm.rank == 0:
        try:
            result = action()
        except WriteFailure as exc:
            error = str(exc)
        except OSError as exc:
            error = f"cannot write in {getattr(exc, 'filename', '') or 'the run folder'}: " + (
                describe_os_error(exc)
            )
    error = comm.bcast(error, root=0)
    if error:
        raise WriteFailure(error)
    return result


class _Printer:
    """The logger's interface for a caller's ``printer``: every line to it, on rank 0."""

    def __init__(self, printer: Callable[[str], object], comm: MPI.Comm):
        self.printer, self.rank = printer, comm.rank

    def info(self, msg: str) -> None:
        if self.rank == 0:
            self.printer(msg)

    error = warning = info


def _step_status(rec: StepRecord, units: OutputUnits) -> str:
    """The progress line's status: time step, Newton iterations, ψ range (and the
    closest approach to ±1 where the formulation records it)."""
    status = (
        f"dt = {rec.dt * units.time:8.3g}  newton {rec.newton_its}  "
        f"ψ ∈ [{rec.psi_min:+.3f}, {rec.psi_max:+.3f}]"
    )
    if rec.log10_gap is not None:
        status += f"  1 − |ψ| ≥ 1e{rec.log10_gap:.1f}"
    return status


def run(
    scene: Scene,
    folder,
    comm: MPI.Comm = MPI.COMM_WORLD,
    restart: bool = False,
    overwrite: bool = False,
    printer: Callable[[str], object] | None = None,
    progress_every: float = 10.0,
) -> RunSummary:
    """Run ``scene`` into ``folder`` (see the module docstring).

    The folder is locked for the whole run (:class:`~fem_drum.runfolder.lock.FolderLock`:
    another run, restart or overwrite of it is refused while this one lives).  SIGTERM
    and SIGINT stop the run at the next step boundary with a final checkpoint (status
    "interrupted", :attr:`RunSummary.signal`); a full disk stops it with status
    "failed" and the reason, keeping what was written.

    ``printer``: if given, it receives the runner's lines (rank 0) instead of the
    ``fem_drum.runner`` logger."""
    folder = Path(folder)
    say = log if printer is None else _Printer(printer, comm)
    check_folder(folder, overwrite, restart, comm)  # refuse early, before creating anything
    command = "fem-drum run" + (" --restart" if restart else " --overwrite" if overwrite else "")
    lock = FolderLock(folder, command, comm)
    with StopRequest() as stop, lock:
        check_folder(folder, overwrite, restart, comm)  # again: now nobody else can start here
        return _run(scene, folder, comm, restart, overwrite, say, progress_every, stop, lock)


def _run(
    scene: Scene,
    folder: Path,
    comm: MPI.Comm,
    restart: bool,
    overwrite: bool,
    say,
    progress_every: float,
    stop: StopRequest,
    lock: FolderLock,
) -> RunSummary:
    from fem_drum.timestepping import Simulation, StepFailure

    work = scene.dimensionless()
    units = OutputUnits(scene.units, scene.domain.dim)
    # build everything that can fail on bad input before anything is written
    if restart:
        sim, state, checkpoint = _resume(folder, scene, work, comm, say)
        say.info(
            f"restarting from {checkpoint} at t = {sim.t * units.time:g}{units.suffix} "
            f"(written on {state['ranks']} "
            f"rank(s), continuing on {comm.size})"
        )
        steps_before, rejected_before = int(state["steps"]), int(state.get("rejected", 0))
    else:
        checkpoint = None
        sim = Simulation(work, comm)
        steps_before = rejected_before = 0
    signum = stop.agree(comm)[0]
    if signum:  # a signal during the set-up: nothing has been written
        say.info(f"interrupted by {signal_name(signum)} before the run started; nothing written")
        sim.close()
        t = sim.t * units.time
        return RunSummary(t, 0, 0, 0.0, comm.size, "interrupted", str(folder), signum)

    choice = sim.formulation_choice
    chosen = {"formulation": choice.name, "formulation_reason": choice.reason}
    out = work.output
    t_end = work.time.t_end
    # without output times, the fields file still holds the initial and the final state
    field_times = out.times or (sim.t if checkpoint is None else t_end, t_end)
    series = TimeSeriesWriter(
        folder / TIMESERIES, comm, append=checkpoint is not None, defer_errors=True
    )
    saved = {"t": sim.t if checkpoint is not None else None}  # the last complete checkpoint
    marking = {"armed": False}

    def t_out(t):
        return None if t is None else t * units.time

    def mark_interrupted(signum: int) -> None:
        """At the signal itself (rank 0): run.json stops saying "running" at once, in
        case the process is killed before the next step boundary (mpirun does that)."""
        if comm.rank == 0 and marking["armed"]:
            extra = {"signal": signal_name(signum), "interrupted_at": _now()}
            info = status_info("interrupted", t_out(saved["t"]), units.describe(), comm.size)
            write_status_file(folder, {**info, **extra}, part=".signal.part")

    def force_stop(signum: int) -> None:
        mark_interrupted(signum)
        if comm.rank == 0:
            lock.release()

    stop.on_signal, stop.on_force = mark_interrupted, force_stop
    fields = None
    try:

        def start_folder():
            if overwrite and not restart:
                remove_run_files(folder)
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write(folder / SCENE, scene.to_toml())

        _on_rank0(comm, start_folder)
        write_status(folder, comm, "running", sim.t * units.time, units.describe(), **chosen)
        marking["armed"] = True
        if checkpoint is not None:
            for line in (
                _on_rank0(
                    comm,
                    lambda: _series_warnings(
                        truncate_timeseries(folder / TIMESERIES, sim.t * units.time, comm)
                    ),
                )
                or []
            ):
                say.warning(line)
        else:
            _on_rank0(comm, lambda: (folder / TIMESERIES).unlink(missing_ok=True))
        if out.fields:
            extra = tuple(n for n in sim.output_fields() if n not in ("psi", "mu"))
            scales = {"length_scale": units.length, "mu_scale": units.mu, "extra": extra}
            if checkpoint is not None and (folder / FIELDS).exists():
                fields = FieldWriter(folder / FIELDS, sim.mesh, comm, append=True, **scales)
                fields.truncate(sim.t * units.time)
            else:
                fields = FieldWriter(folder / FIELDS, sim.mesh, comm, **scales)
        if out.timeseries and checkpoint is None:
            series.write(units.row(sim.records[0]))
        if fields is not None and checkpoint is None and 0.0 in field_times:
            fields.write(0.0, **sim.output_fields())
    except WriteFailure as exc:
        series.close()
        return _write_failed(str(exc), folder, comm, say, sim, units, saved, steps_before)

    eps = 1e-12 * max(1.0, t_end)
    targets = set(t for t in out.times if t > sim.t + eps) | {t_end}
    if out.checkpoint_every:
        k0 = int(np.floor(sim.t / out.checkpoint_every + 1e-9)) + 1
        targets |= set(np.arange(k0, int(t_end / out.checkpoint_every) + 1) * out.checkpoint_every)
    targets = sorted(t for t in targets if sim.t + eps < t <= t_end + eps)
    progress = Progress(
        sim.t, t_end, progress_every, logger=say, time_scale=units.time, unit=units.suffix
    )
    counters = {"rejected": rejected_before, "steps": steps_before}
    last_ckpt = [_time.perf_counter()]

    stored_scene = scene.to_dict()

    def save():
        # ADIOS2 cannot fail cleanly on a full disk (it throws again from its destructor,
        # and under mpirun the other ranks would wait): make sure the space is there
        size = tree_size(folder / ckpt.CHECKPOINT) if comm.rank == 0 else 0
        grow = int(1.2 * size) if size else 150 * sim.dofs + (16 << 10)  # measured 145/dof
        new = folder / ckpt.CHECKPOINT_NEW
        _on_rank0(comm, lambda: ensure_space(new / "data.0", grow, "the checkpoint"))
        try:
            ckpt.write_checkpoint(
                folder,
                sim,
                {
                    "rejected": counters["rejected"],
                    "steps": counters["steps"],
                    "scene": stored_scene,
                },
            )
        except (OSError, RuntimeError) as exc:
            reason = f"cannot write the checkpoint in {folder}: {describe_os_error(exc)}"
            if comm.rank == 0:
                remove_quietly(new)  # gives the space back before ADIOS2 closes its files
            if comm.size > 1:  # one rank failed inside a collective writer: no agreement
                _abort(reason, folder, comm, units, saved, lock)
            raise WriteFailure(reason) from None
        last_ckpt[0] = _time.perf_counter()
        saved["t"] = sim.t

    def on_step(s, rec):
        counters["steps"] += 1
        counters["rejected"] += rec.rejected
        if out.timeseries:
            series.write(units.row(rec))
        progress(s.t, _step_status(rec, units))
        due = comm.rank == 0 and _time.perf_counter() - last_ckpt[0] > out.checkpoint_wall
        signum, due, failed = stop.agree(comm, due, series.error is not None)
        if failed:
            raise WriteFailure(comm.bcast(series.error, root=0))
        if due or signum:
            save()
        if signum:
            raise Interrupted(signum)

    start = _time.perf_counter()
    say.info(
        f"fem-drum {__version__}: {_describe(work, sim)} on {comm.size} rank(s), "
        f"t = {sim.t * units.time:g} → {t_end * units.time:g}{units.suffix}"
    )
    say.info(choice.line())
    status, signum, reason = "finished", 0, ""
    try:
        for target in targets:
            sim.advance(target, callback=on_step)
            if fields is not None and any(abs(target - t) <= eps for t in field_times):
                fields.write(target * units.time, **sim.output_fields())
            save()
            signum = stop.agree(comm)[0] if target != targets[-1] else 0
            if signum:  # between two stops: the checkpoint was just written
                raise Interrupted(signum)
    except StepFailure as exc:
        status = "failed"
        reason = f"solver failure: {exc}"
        try:
            save()  # the last good state
        except WriteFailure as wexc:
            say.error(str(wexc))
        say.error(reason)
        say.error(
            f"last good state saved in {folder / ckpt.CHECKPOINT} "
            f"(t = {t_out(saved['t']) or 0:g}{units.suffix}); "
            f"continue with --restart {folder} after changing the scene"
        )
    except Interrupted as exc:
        status, signum = "interrupted", exc.signum
    except WriteFailure as exc:
        series.close()
        marking["armed"] = False
        return _write_failed(str(exc), folder, comm, say, sim, units, saved, counters["steps"])
    finally:
        series.close()
    marking["armed"] = False  # from here on run.json says what happened
    wall = _time.perf_counter() - start
    extra = {"reason": reason} if reason else {}
    if status == "interrupted":
        extra = {"signal": signal_name(signum), "interrupted_at": _now()}
    extra.update(chosen)
    try:
        write_status(folder, comm, status, t_out(saved["t"]), units.describe(), **extra)
    except WriteFailure as exc:
        say.error(str(exc))
    summary = RunSummary(
        sim.t * units.time,
        counters["steps"],
        counters["rejected"],
        wall,
        comm.size,
        status,
        str(folder),
        signum,
        reason,
    )
    if sim.records:
        progress(sim.t, _step_status(sim.records[-1], units), force=True)
    if status == "interrupted":
        say.info(
            f"interrupted by {signal_name(signum)} at t = {sim.t * units.time:g}{units.suffix}: "
            f"checkpoint written, {summary.steps} accepted steps; continue with "
            f"--restart {folder}"
        )
    else:
        say.info(
            f"{status}: t = {sim.t * units.time:g}{units.suffix}, {summary.steps} accepted "
            f"steps, {summary.rejected} rejected, {wall:.1f} s wall on {comm.size} rank(s) "
            f"→ {folder}"
        )
    sim.close()
    return summary


def _now() -> str:
    return _time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _series_warnings(report) -> list[str]:
    return report.warnings() if report is not None else []


def _write_failed(reason, folder, comm, say, sim, units, saved, steps) -> RunSummary:
    """A file could not be written (full disk, size limit): clean up what the failed
    write left, mark run.json "failed" with the reason, keep everything else."""

    def cleanup():
        remove_parts(folder)
        remove_quietly(folder / ckpt.CHECKPOINT_NEW)

    _on_rank0(comm, cleanup)
    t_saved = None if saved["t"] is None else saved["t"] * units.time
    try:
        write_status(folder, comm, "failed", t_saved, units.describe(), reason=reason)
    except WriteFailure as exc:
        say.error(f"{exc} (run.json removed)")
    say.error(f"write failure: {reason}")
    if t_saved is None:
        say.error(f"no checkpoint was written in {folder}")
    else:
        say.error(
            f"the run folder keeps everything up to the checkpoint at t = {t_saved:g}"
            f"{units.suffix}; make room and continue with --restart {folder}"
        )
    sim.close()
    t = sim.t * units.time
    return RunSummary(t, steps, 0, 0.0, comm.size, "failed", str(folder), 0, reason)


def _abort(reason, folder, comm, units, saved, lock) -> None:
    """A write failed on some ranks inside a collective writer: the others may be waiting
    in it, so agreeing is impossible.  Leave the folder consistent from here (rank 0),
    say why, and end the whole MPI job (exit 1)."""
    import sys

    if comm.rank == 0:
        remove_parts(folder)
        t_saved = None if saved["t"] is None else saved["t"] * units.time
        try:
            info = status_info("failed", t_saved, units.describe(), comm.size, reason=reason)
            write_status_file(folder, info)
        except WriteFailure:
            pass
        lock.release()
    print(f"fem-drum: error: write failure: {reason}", file=sys.stderr, flush=True)
    comm.Abort(1)


def _resume(folder: Path, scene: Scene, work: Scene, comm: MPI.Comm, say):
    """(simulation, state, checkpoint path) to continue the run in folder — or a
    refusal (:class:`CheckpointError`, :class:`SceneError`: exit 2) before anything is
    written: no usable checkpoint, a scene that changes what a restart cannot
    (:func:`fem_drum.scene.check_restart`), a t_end before the checkpoint, a damaged
    field series, or a checkpoint whose mesh or fields do not fit the scene."""
    from fem_drum.timestepping import Simulation

    try:
        path, state, skipped = ckpt.find_usable_checkpoint(folder, comm)
    except ckpt.CheckpointError as exc:
        raise ckpt.CheckpointError(
            f"--restart {folder}: {exc}; nothing was changed (--overwrite starts the run "
            "again from t = 0)"
        ) from None
    for problem in skipped:
        say.info(f"skipping an unusable newer checkpoint: {problem}")
    old = state.get("scene")
    if old is None:  # a checkpoint of the first format: compare with the folder's scene
        old = _stored_scene(folder, comm)
    # the formulation the state is in: recorded in the checkpoint, else what the run's
    # scene says or resolves to ("auto" is not re-decided on a restart)
    used = state.get("formulation") or _formulation_of(old) or choose_formulation(work).name
    new = scene.to_dict()
    if old is not None:
        check_restart(
            _with_formulation(old, used), _with_formulation(new, used), where=f"--restart {folder}"
        )
    elif scene.model.formulation not in ("auto", used):
        raise SceneError(
            f"--restart {folder}: model.formulation = {scene.model.formulation!r} differs "
            f"from the run's {used!r}; a restart continues the state it was written with"
        )
    work = resolved_formulation(work, used)
    t = float(state["t"])
    t_out = t * OutputUnits(scene.units, scene.domain.dim).time  # in the scene's units
    if work.time.t_end < t * (1 - 1e-12) - 1e-12:
        raise SceneError(
            f"--restart {folder}: time.t_end = {scene.time.t_end!r} is before the "
            f"checkpoint's time t = {t_out:g}"
        )
    if old is not None:
        added = set(scene.output.times) - set(old.get("output", {}).get("times", []))
        late = sorted(x for x in added if x < t_out * (1 - 1e-12))
        if late:
            say.info(f"output.times {late} lie before the checkpoint's t = {t_out:g}: not written")
    if work.output.fields and work.output.times:
        error = check_fields(folder) if comm.rank == 0 else None
        error = comm.bcast(error, root=0)
        if error:
            raise ckpt.CheckpointError(
                f"--restart {folder}: the field series cannot be continued: {error}; "
                "nothing was changed"
            )
    msh, state, load = ckpt.read_checkpoint(path, comm, state=state)
    sim = Simulation(work, comm, mesh=msh)
    if scene.model.formulation == "auto":
        sim.formulation_choice = FormulationChoice(used, "auto", "auto: kept from the checkpoint")
    try:
        load(sim)
    except ckpt.CheckpointError:
        sim.close()
        raise
    return sim, state, path


def _formulation_of(old: dict | None) -> str | None:
    """The concrete formulation a stored scene (a dict) was run in, "auto" resolved."""
    if old is None:
        return None
    name = old.get("model", {}).get("formulation", "auto")
    if name != "auto":
        return name
    try:
        return choose_formulation(Scene.from_dict(old).dimensionless()).name
    except (SceneError, ValueError, TypeError):
        return None


def _with_formulation(data: dict, used: str) -> dict:
    """A scene dict whose "auto" (or, for a scene stored before "auto" existed, missing)
    formulation reads as the concrete one the run uses."""
    model = dict(data.get("model", {}))
    if model.get("formulation", "auto") == "auto":
        model["formulation"] = used
    return {**data, "model": model}


def _stored_scene(folder: Path, comm: MPI.Comm) -> dict | None:
    """The scene.toml of a run folder as a dict (None if it cannot be read), rank 0's."""
    data = None
    if comm.rank == 0:
        try:
            data = Scene.from_toml(folder / SCENE).to_dict()
        except (SceneError, OSError, ValueError, TypeError):
            data = None
    return comm.bcast(data, root=0)


def scene_of_run(folder, overrides=(), comm: MPI.Comm = MPI.COMM_WORLD) -> Scene:
    """The scene to continue the run in folder with: its scene.toml, or — when that is
    missing — the scene its newest usable checkpoint was written with; ``overrides``
    (``section.key=value``) applied.  Raises :class:`OutputFolderError` if neither
    exists."""
    folder = Path(folder)
    if (folder / SCENE).exists():
        return Scene.from_toml(folder / SCENE, overrides)
    try:
        _, state, _ = ckpt.find_usable_checkpoint(folder, comm)
    except ckpt.CheckpointError as exc:
        raise OutputFolderError(f"--restart {folder}: no scene.toml there, and {exc}") from None
    if "scene" not in state:
        raise OutputFolderError(
            f"--restart {folder}: no scene.toml there (give the scene file: "
            f"fem-drum run SCENE --restart {folder})"
        )
    data = state["scene"]
    for item in overrides:
        apply_override(data, item)
    return Scene.from_dict(data)


def _describe(scene: Scene, sim: Simulation) -> str:
    dofs = sim.dofs
    d = scene.domain
    lo, hi = d.surface.interval
    shape = f"[{lo:g}, {hi:g}]" + (f" x [0, {d.L:g})" if d.L is not None else "")
    return f"{shape}, P{d.degree}, {dofs} unknowns"
