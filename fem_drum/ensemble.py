"""Ensembles of independent runs and the coarsening law L_y(t) (paper Fig. 6).

``run_ensemble`` runs one scene with seeds seed, seed+1, … into OUT/run-00, run-01, …
(each an ordinary, restartable run folder; finished runs are kept, unfinished ones
continue from their checkpoint), ``jobs`` at a time as separate processes.
``coarsening`` reads every run's fields and returns the mean S-rich domain length
L_y(t) at x = 0 and x = R with its standard error; ``fit_laws`` fits
L = A + B ln t and L = C tⁿ to it.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import tempfile
import time as _time
import warnings
from pathlib import Path

import numpy as np

from fem_drum.analysis import axial_line, mean_domain_length, to_grid
from fem_drum.log import get_logger
from fem_drum.runfolder import find_checkpoint, read_fields, run_status
from fem_drum.runfolder.layout import SCENE
from fem_drum.runfolder.signals import Interrupted, StopRequest, exit_code
from fem_drum.scene import Scene

log = get_logger("ensemble")


def run_folders(out: Path, runs: int) -> list[Path]:
    return [Path(out) / f"run-{i:02d}" for i in range(runs)]


def finished(folder: Path) -> bool:
    """Whether ``folder`` holds a finished run (its run.json says so)."""
    return run_status(folder) == "finished"


class EnsembleFailure(RuntimeError):
    """A run of the ensemble failed (its folder keeps its last good state)."""


def run_ensemble(scene_path, out, runs: int, jobs: int = 1, overrides=()) -> list[Path]:
    """Run ``runs`` seeds of the scene file; returns the run folders (progress through
    the ``fem_drum.ensemble`` logger).

    The caller holds OUT's lock (:class:`~fem_drum.runfolder.lock.FolderLock`); each run
    locks its own folder.  SIGTERM/SIGINT are passed on to the runs (started in their
    own sessions, so a terminal's Ctrl-C reaches them once, through this process):
    they write their checkpoints and stop, and :class:`Interrupted` is raised — the
    same command continues them.  A failed run raises :class:`EnsembleFailure` after
    the others have ended."""
    scene = Scene.from_toml(scene_path, overrides)
    seed0 = scene.initial.seed
    folders = run_folders(out, runs)
    pending = []
    for i, folder in enumerate(folders):
        if finished(folder):
            log.info(f"{folder}: finished, kept")
            continue
        cmd = [
            sys.executable,
            "-m",
            "fem_drum",
            "run",
            str(scene_path),
            "--progress",
            "1e9",
            *sum((["--set", o] for o in overrides), []),
            "--set",
            f"initial.seed={seed0 + i}",
        ]
        if find_checkpoint(folder) is not None:
            cmd += ["--restart", str(folder)]
        elif (folder / SCENE).exists():  # stopped before its first checkpoint: start over
            cmd += ["-o", str(folder), "--overwrite"]
        else:
            cmd += ["-o", str(folder)]
        pending.append((folder, seed0 + i, cmd))
    running: list[tuple[Path, subprocess.Popen, object]] = []
    failures: list[str] = []
    interrupted = 0
    with StopRequest() as stop:
        forwarded = 0
        while (pending and not stop.signum and not failures) or running:
            while pending and len(running) < jobs and not stop.signum and not failures:
                folder, seed, cmd = pending.pop(0)
                log.info(f"{folder}: started (seed {seed})")
                err = tempfile.TemporaryFile(mode="w+")
                proc = subprocess.Popen(
                    cmd, stdout=subprocess.DEVNULL, stderr=err, text=True, start_new_session=True
                )
                running.append((folder, proc, err))
            if stop.signum and forwarded != stop.signum:
                for _, proc, _ in running:
                    if proc.poll() is None:
                        proc.send_signal(stop.signum)
                forwarded = stop.signum
            for item in list(running):
                folder, proc, err = item
                if proc.poll() is None:
                    continue
                running.remove(item)
                err.seek(0)
                lines = [line for line in err.read().splitlines() if line.strip()]
                err.close()
                if proc.returncode == 0:
                    log.info(f"{folder}: finished")
                elif proc.returncode in (exit_code(signal.SIGTERM), exit_code(signal.SIGINT)):
                    interrupted = interrupted or proc.returncode - 128
                    log.info(f"{folder}: interrupted, checkpoint kept")
                else:
                    why = lines[-1] if lines else "no message"
                    failures.append(f"{folder}: run failed (exit {proc.returncode}): {why}")
            _time.sleep(0.05)
    if failures:
        raise EnsembleFailure("; ".join(failures))
    if stop.signum or interrupted:
        raise Interrupted(stop.signum or interrupted)
    return folders


def run_ensemble_in_process(scene_path, out, runs: int, comm, overrides=()) -> list[Path]:
    """The ensemble of :func:`run_ensemble` on ``comm``, one run after another in this
    process (for ``mpirun``: a process started from inside an MPI job cannot reliably
    become an MPI program of its own); same seeds and restart rules."""
    from fem_drum.runfolder.runner import run

    seed0 = Scene.from_toml(scene_path, overrides).initial.seed
    folders = run_folders(out, runs)
    for i, folder in enumerate(folders):
        if finished(folder):
            log.info(f"{folder}: finished, kept")
            continue
        log.info(f"{folder}: started (seed {seed0 + i})")
        scene = Scene.from_toml(scene_path, [*overrides, f"initial.seed={seed0 + i}"])
        summary = run(scene, folder, comm, restart=(folder / SCENE).exists(), progress_every=1e9)
        if summary.status != "finished":
            raise RuntimeError(f"{folder}: run {summary.status} at t = {summary.t:g}")
        log.info(f"{folder}: finished")
    return folders


def coarsening(folders, positions=None, threshold: float | None = None):
    """Times and, per position x0, (mean L_y, standard error, per-run values).

    S-rich means ψ > ``threshold``; by default each run's ``initial.mean`` (its
    scene.toml), i.e. richer in S than the mixture — ψ > 0 for the paper's equal
    mixture (see :mod:`fem_drum.analysis`).
    """
    per_run = []
    for folder in folders:
        times, points, fields = read_fields(folder)
        R, L = float(points[:, 0].max()), float(points[:, 1].max())
        xs = positions or [0.0, R]
        level = threshold
        if level is None:
            level = Scene.from_toml(Path(folder) / SCENE).initial.mean
        rows = []
        for psi in fields["psi"]:
            x, y, g = to_grid(points, psi, R, L)
            rows.append([mean_domain_length(y, axial_line(x, y, g, x0), L, level) for x0 in xs])
        per_run.append(np.array(rows))
    data = np.array(per_run)  # (runs, times, positions)
    n = np.sum(np.isfinite(data), axis=0)
    with warnings.catch_warnings():  # no run with domains yet (t = 0): nan, by design
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(data, axis=0)
        sem = (
            np.nanstd(data, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1))
            if len(folders) > 1
            else np.zeros_like(mean)
        )
    return np.array(times), xs, mean, sem, data


def coarsening_table(t, positions, mean, sem) -> dict:
    """Columns t, Ly_x<x0>, sem_x<x0> of :func:`coarsening`'s result, for CSV."""
    cols = {"t": t}
    for j, x0 in enumerate(positions):
        cols[f"Ly_x{x0:g}"] = mean[:, j]
        cols[f"sem_x{x0:g}"] = sem[:, j]
    return cols


def fit_laws(t, Ly, sem=None):
    """Least-squares fits of L = A + B ln t and L = C tⁿ (weights 1/sem² if given).

    Returns {law: (parameters, standard errors, RMS residual)}.
    """
    from scipy.optimize import curve_fit

    t, Ly = np.asarray(t, float), np.asarray(Ly, float)
    ok = np.isfinite(Ly) & (t > 0)
    sigma = None
    if sem is not None and np.all(np.asarray(sem)[ok] > 0):
        sigma = np.asarray(sem)[ok]
    out = {}
    laws = {
        "log": (lambda tt, A, B: A + B * np.log(tt), (Ly[ok].mean(), 1.0)),
        "power": (lambda tt, C, n: C * tt**n, (Ly[ok].mean(), 0.1)),
    }
    for name, (f, p0) in laws.items():
        p, cov = curve_fit(
            f, t[ok], Ly[ok], p0=p0, sigma=sigma, absolute_sigma=sigma is not None, maxfev=20000
        )
        rms = float(np.sqrt(np.mean((f(t[ok], *p) - Ly[ok]) ** 2)))
        out[name] = (p, np.sqrt(np.diag(cov)), rms)
    return out
