# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: light
#       format_version: '1.5'
#       jupytext_version: 1.14.1
# ---

# # Coarsening of the axial bands (paper Fig. 6)
#
# Once the radially segregated state has broken into axial bands
# (`demos/axial_bands.py`), the bands merge: small S-rich domains along the axis
# disappear into their neighbours, and the typical band length $L_y(t)$ grows. If the
# late dynamics were one-dimensional along the axis, it would be that of the
# one-dimensional Cahn–Hilliard equation, whose domains grow logarithmically in time.
# The paper's Fig. 6 (10 runs, R = 4, L = 2048) is consistent with that, and the paper
# warns that this proves nothing: the walls are driven by the centre, so the picture
# is not one-dimensional, and the data span one decade. The bands are not the same
# across the drum, so $L_y$ is measured at the centre and at the wall.
#
# This demo runs an ensemble of independent runs (seeds 1, 2, …) of the Fig. 4 scene
# on a longer drum, measures the mean length of S-rich domains along the axis at
# x = 0 and x = R in each, and fits a logarithmic and a power law to the ensemble
# mean:
#
# ```
# python3 demos/coarsening.py                  # R = 4, L = 512, 4 runs to t = 10000
# python3 demos/coarsening.py --paper          # R = 4, L = 2048, 10 runs to t = 20000
# python3 demos/coarsening.py --runs 2 --L 128 --t-end 3000   # quicker
# python3 demos/coarsening.py --short          # L = 64, 2 runs to t = 3000 (also: CI set)
# mpirun -n 2 python3 demos/coarsening.py --short
# ```
#
# The runs are ordinary run folders (`out/coarsening/run-XX`), so an interrupted
# ensemble continues where it stopped when started again: finished runs are kept,
# the others restart from their last checkpoint. The demo writes
# `fig6_coarsening.png/.csv` and `fits.txt` beside them.

# +
import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum import viz
from fem_drum.ensemble import (
    coarsening,
    coarsening_table,
    fit_laws,
    run_ensemble,
    run_ensemble_in_process,
)
from fem_drum.log import configure, get_logger
from fem_drum.runfolder import write_columns

log = get_logger("demos.coarsening")
# -

# ## The scene
#
# The Fig. 4 drum (R = 4, h = 0.5, a = 0.03, b = 0.9, an equal mixture with noise of
# amplitude 0.05) with a longer axis and the adaptive backward Euler steps of
# `scenes/fig4_axial.toml` (tol = 1e-3, rtol = 1e-2, $\Delta t \le 50$: the settings
# the coarsening laws below were measured with; `accuracy = "draft"` would now choose
# BDF2, which times the break-up ten times more accurately). The fields are written at
# 8 times spaced geometrically from t = 1000 (the break-up) to the end; the scene file
# goes into the output folder, and each run of the ensemble gets the next seed.

SCENE = """# written by demos/coarsening.py
[domain]
R = 4.0
L = {L}
h = 0.5
[model]
a = 0.03
b = 0.9
[initial]
seed = 1
[time]
dt = 0.05
t_end = {t_end}
adaptive = true
tol = 1e-3
rtol = 1e-2
dt_max = 50.0
[output]
times = {times}
checkpoint_wall = 120.0
"""


def output_times(t_end: float) -> list[float]:
    return sorted({float(t) for t in np.geomspace(1000.0, t_end, 8).round()})


# ## Running the ensemble
#
# Serially, `fem_drum.ensemble.run_ensemble` starts each run as its own process,
# `fem-drum run` (`--jobs` at a time). Under `mpirun` a process started from inside
# the MPI job cannot reliably become an MPI program of its own, so the runs go one
# after another through the same runner, in this process, on all ranks — with the
# same scene, seeds and restart rules.


# ## Measuring $L_y(t)$
#
# `fem_drum.ensemble.coarsening` reads each run's fields at the output times and,
# along the axial lines x = 0 and x = R, finds the S-rich domains: the intervals
# where ψ exceeds the mixture's mean (0 here), their ends the interpolated crossings,
# a domain across the periodic seam counted once. $L_y$ is their mean length, averaged
# over the runs, with the standard error of that mean.
#
# ## Fitting the growth law
#
# On the times t ≥ 2000 (after the break-up), `fit_laws` fits
# $L_y = A + B \ln t$ and $L_y = C\,t^n$ by least squares, weighted by the standard
# errors when there is more than one run, and reports the parameters with their
# standard errors and the RMS residual of each law. Fits need at least three such
# times.


def fig6(out: Path, t, positions, mean, sem, L: float, runs: int) -> list[str]:
    """Fig. 6 (L_y against log t with the fitted laws); returns the fit lines."""
    late = t >= 2000.0
    lines = []
    fig, ax = viz.radial_figure(
        f"Coarsening, R = 4, L = {L:g}, {runs} runs", xlabel="t", ylabel="L_y(t)"
    )
    ax.set_xscale("log")
    for color, (j, x0) in zip(viz.colors(2), enumerate(positions)):
        ax.errorbar(
            t,
            mean[:, j],
            yerr=sem[:, j],
            fmt="o",
            color=color,
            ms=4,
            capsize=2,
            label=f"x = {x0:g}",
        )
        if late.sum() >= 3:
            fits = fit_laws(t[late], mean[late, j], sem[late, j] if runs > 1 else None)
            tt = np.geomspace(t[late].min(), t.max(), 50)
            (A, B), (dA, dB), rms_log = fits["log"]
            (C, n), (dC, dn), rms_pow = fits["power"]
            ax.plot(tt, A + B * np.log(tt), "-", color=color, lw=1)
            ax.plot(tt, C * tt**n, ":", color=color, lw=1)
            if abs(rms_log - rms_pow) < 0.1 * min(rms_log, rms_pow):
                better = "the two are indistinguishable (RMS within 10 %)"
            else:
                better = ("logarithmic" if rms_log < rms_pow else "power") + " fits better"
            lines.append(
                f"x = {x0:g}: log  L = {A:.2f} + {B:.2f}(±{dB:.2f}) ln t, rms {rms_log:.3f}; "
                f"power L = {C:.2f} t^{n:.3f}(±{dn:.3f}), rms {rms_pow:.3f} → {better}"
            )
    ax.set_xlim(0.8 * t.min(), 1.25 * t.max())
    ax.legend(fontsize=8, title="— log law, ··· power law", title_fontsize=7)
    viz.save(fig, out / "fig6_coarsening.png")
    return lines


# ## Running the demo
#
# Defaults: L = 512, 4 runs to t = 10000, two at a time (`--jobs`); `--paper` is the
# paper's size. `--short` (or `CI` set in the environment) takes L = 64 and 2 runs to
# t = 3000, enough for a few merging bands and three fit times. Explicit `--L`,
# `--runs`, `--t-end` win over both.


def main(argv=None, comm: MPI.Comm = MPI.COMM_WORLD):
    parser = argparse.ArgumentParser(
        description="Coarsening of the axial bands (paper Fig. 6): L_y(t) at x = 0 and x = R."
    )
    parser.add_argument("--out", default="out/coarsening")
    parser.add_argument("--L", type=float, default=None, help="axial length (default 512)")
    parser.add_argument("--runs", type=int, default=None, help="ensemble size (default 4)")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time")
    parser.add_argument("--t-end", type=float, default=None, help="final time (default 10000)")
    parser.add_argument("--paper", action="store_true", help="L = 2048, 10 runs, t = 20000")
    parser.add_argument(
        "--short", action="store_true", help="L = 64, 2 runs, t = 3000 (also: CI set)"
    )
    args = parser.parse_args(argv)
    short = (args.short or bool(os.environ.get("CI"))) and not args.paper
    L, runs, t_end = (64.0, 2, 3000.0) if short else (512.0, 4, 10000.0)
    if args.paper:
        L, runs, t_end = 2048.0, 10, 20000.0
    else:
        L = args.L if args.L is not None else L
        runs = args.runs if args.runs is not None else runs
        t_end = args.t_end if args.t_end is not None else t_end
    out = Path(args.out)
    scene = out / "scene.toml"
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        scene.write_text(SCENE.format(L=L, t_end=t_end, times=output_times(t_end)))
    comm.barrier()

    start = time.perf_counter()
    if comm.size == 1:
        folders = run_ensemble(scene, out, runs, args.jobs)
    else:
        folders = run_ensemble_in_process(scene, out, runs, comm)
    if comm.rank != 0:
        return
    t, positions, mean, sem, _ = coarsening(folders)
    wall = time.perf_counter() - start
    write_columns(out / "fig6_coarsening.csv", coarsening_table(t, positions, mean, sem))
    lines = fig6(out, t, positions, mean, sem, L, runs)
    (out / "fits.txt").write_text("\n".join(lines) + "\n")
    for line in lines:
        log.info(line)
    log.info(
        f"{runs} runs, L = {L:g}, t_end = {t_end:g}: {wall:.0f} s → "
        f"{out}/fig6_coarsening.png, .csv, fits.txt"
    )


if __name__ == "__main__":
    configure()
    main([] if "ipykernel" in sys.modules else None)  # a notebook: no options
