"""The whole speed/accuracy frontier of the time schemes in one run (issue 16, Deliver 3):
1D, 2D L = 32 and the Fig. 4 scene, backward Euler, BDF2 and PETSc TS side by side.

    scripts/fenicsx-env python3 benchmarks/frontier_2d.py [--out docs/data] [--fig4-ranks 1]
    scripts/fenicsx-env python3 benchmarks/frontier_2d.py --tiny --out out/frontier_tiny

Three problems, each a worker process started by this driver, one after the other:

- ``1d``: the 1D problem of ``benchmarks/frontier.py`` with its method unchanged (P1,
  h = 0.1, ψ₀ = 0, max error at t = 10 against BDF2 Δt = 1e-3/5e-4 Richardson-
  extrapolated on the same mesh, Newton to 1e-12; adaptive runs rtol = 0, first step
  1e-3), here with PETSc TS bdf / arkimex / theta added; serial.
- ``L32``: the Fig. 4 scene's drum (R = 4, h = 0.5, a = 0.03, b = 0.9, seed 1,
  amplitude 0.05) on L = 32 to t = 1200; serial.
- ``fig4``: the Fig. 4 scene itself (L = 128) to t = 1200; ``--fig4-ranks`` ranks.

2D break-up error = max |ψ(1200) − ψ_ref(1200)| over the nodes of the same mesh, ψ_ref
the Richardson extrapolation ψ₂ + (ψ₂ − ψ₁)/3 of two fixed-step BDF2 runs (Δt, Δt/2);
a third run (2Δt) gives a second extrapolation, the observed order of the three, and
the reference's error estimate |ψ_ref − ψ_ref(2Δt, Δt)|.  The scene's solver settings
(the ones ``fem-drum run`` uses).  Wall time: of ``Simulation.advance`` (setup and form
compilation excluded), the maximum over ranks; in 1D the minimum of up to three runs
(repeats stop once 2 s are spent).  Steps and rejected steps from the run's records.
TS settings: ``-fem_drum_ts_type`` bdf / arkimex / theta (PETSc's defaults for each type
otherwise), ``time.tol`` its absolute tolerance on ψ, adapt ``basic``.

Writes ``frontier.csv`` (all rows) and ``frontier.md`` (tables) into ``--out`` and the
figure ``docs/figures/frontier.png`` (``--figure``): error against wall time, one panel per
problem, one line per method.
"""

from __future__ import annotations

import argparse
import csv
import functools
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

T_2D = 1200.0
REF_DIR = Path("out")  # the 2D references (x, y, ψ_ref) as .npy, not committed
FIELDS = ["problem", "method", "setting", "steps", "rejected", "error", "wall_s", "ranks"]

# (method, scheme, time keys); scheme "petsc:<type>" is PETSc TS of that type
PRESETS_BE = {
    "draft": {"tol": 1e-3, "rtol": 1e-2, "dt_max": 50.0},
    "default": {"tol": 1e-9, "rtol": 1e-2, "dt_max": 50.0},
    "reference": {"tol": 1e-9, "rtol": 3e-3, "dt_max": 5.0},
}


def sweep_2d(problem: str, tiny: bool) -> list[tuple[str, str, dict]]:
    """The settings run on a 2D problem."""
    if tiny:
        return [
            ("BE fixed", "backward_euler", {"dt": 4.0}),
            ("BE adaptive", "backward_euler", dict(adaptive=True, dt=0.05, **PRESETS_BE["draft"])),
            ("BDF2 fixed", "bdf2", {"dt": 8.0}),
            ("BDF2 adaptive", "bdf2", {"adaptive": True, "dt": 0.05, "tol": 1e-3, "rtol": 1e-2}),
            ("TS arkimex", "petsc:arkimex", {"adaptive": True, "dt": 0.05, "tol": 1e-3}),
        ]
    rows = []
    be_dts = [4.0, 2.0, 1.0, 0.5] if problem == "L32" else [4.0, 2.0, 1.0]
    rows += [("BE fixed", "backward_euler", {"dt": dt}) for dt in be_dts]
    for keys in PRESETS_BE.values():
        rows.append(("BE adaptive", "backward_euler", dict(adaptive=True, dt=0.05, **keys)))
    rows += [("BDF2 fixed", "bdf2", {"dt": dt}) for dt in (32.0, 16.0, 8.0, 4.0, 2.0)]
    for tol, rtol, dt_max in [
        (1e-3, 1e-2, 100.0),
        (1e-3, 1e-2, 50.0),
        (1e-3, 1e-2, 20.0),
        (1e-3, 1e-2, 10.0),
        (1e-3, 1e-2, 5.0),
        (1e-4, 1e-3, 20.0),
        (1e-6, 1e-4, 50.0),
    ]:
        keys = {"adaptive": True, "dt": 0.05, "tol": tol, "rtol": rtol, "dt_max": dt_max}
        rows.append(("BDF2 adaptive", "bdf2", keys))
    for ts_type, tols in [
        ("bdf", ((1e-3, 50.0), (1e-4, 50.0), (1e-5, 50.0))),
        ("arkimex", ((1e-2, 50.0), (1e-3, 50.0), (1e-4, 50.0), (1e-2, 100.0), (1e-2, 200.0))),
        ("theta", ((1e-3, 50.0), (1e-4, 50.0), (1e-5, 50.0))),
        ("arkimex/4", ((1e-2, 50.0), (1e-2, 100.0), (1e-2, 200.0), (1e-2, 1000.0))),
    ]:
        for tol, dt_max in tols:
            keys = {"adaptive": True, "dt": 0.05, "tol": tol, "dt_max": dt_max}
            rows.append((f"TS {ts_type.replace('/', ' ')}", f"petsc:{ts_type}", keys))
    return rows


def sweep_1d(tiny: bool) -> list[tuple[str, str, bool, float]]:
    """(method, scheme, adaptive, dt or tol) of the 1D problem (frontier.py's sweeps,
    without its two slowest backward Euler steps, with two coarser fixed steps of each
    scheme, plus PETSc TS)."""
    if tiny:
        return [
            ("BE fixed", "backward_euler", False, 0.1),
            ("BDF2 fixed", "bdf2", False, 0.2),
            ("TS bdf", "petsc:bdf", True, 1e-3),
        ]
    out = [("BE fixed", "backward_euler", False, v) for v in (1.0, 0.3, 0.1, 0.03, 0.01)]
    out += [("BE fixed", "backward_euler", False, v) for v in (3e-3, 1e-3)]
    out += [("BE adaptive", "backward_euler", True, v) for v in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
    out += [("BE adaptive", "backward_euler", True, 1e-8)]
    out += [("BDF2 fixed", "bdf2", False, v) for v in (1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01)]
    out += [("BDF2 adaptive", "bdf2", True, v) for v in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
    for ts_type in ("bdf", "arkimex", "theta", "arkimex/4"):
        name = f"TS {ts_type.replace('/', ' ')}"
        out += [(name, f"petsc:{ts_type}", True, v) for v in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
    return out


def setting_text(keys: dict) -> str:
    order = ["dt", "tol", "rtol", "dt_max"]
    if keys.get("adaptive"):
        order = ["tol", "rtol", "dt_max"]
    return ", ".join(f"{k}={keys[k]:g}" for k in order if k in keys)


class _TSType:
    """Sets -fem_drum_ts_type (and -fem_drum_ts_arkimex_type) for the runs inside:
    ``scheme`` "petsc:<type>" or "petsc:arkimex/<arkimex type>"."""

    def __init__(self, scheme: str):
        self.opts = {}
        if scheme.startswith("petsc:"):
            ts_type, _, sub = scheme.split(":", 1)[1].partition("/")
            self.opts["fem_drum_ts_type"] = ts_type
            if sub:
                self.opts[f"fem_drum_ts_{ts_type}_type"] = sub

    def __enter__(self):
        if self.opts:
            from petsc4py import PETSc

            for key, value in self.opts.items():
                PETSc.Options()[key] = value
        return "petsc" if self.opts else None

    def __exit__(self, *exc):
        if self.opts:
            from petsc4py import PETSc

            for key in self.opts:
                PETSc.Options().delValue(key)


def worker_1d(tiny: bool, csv_path: Path) -> None:
    import frontier
    import numpy as np

    from fem_drum.timestepping.simulation import StepFailure

    h, t_end = (0.4, 1.0) if tiny else (0.1, frontier.T)
    ref_dts = (2e-2, 1e-2) if tiny else (1e-3, 5e-4)
    start = time.perf_counter()
    ref = frontier.reference(h, t_end, ref_dts)
    check = frontier.reference(h, t_end, (2 * ref_dts[0], ref_dts[0]))
    ref_error = float(np.max(np.abs(ref - check)))
    frontier.say(
        f"1d reference: BDF2 Richardson {ref_dts}, its error < {ref_error:.2g}; "
        f"{time.perf_counter() - start:.1f} s"
    )
    rows = []
    for method, scheme, adaptive, value in sweep_1d(tiny):
        walls, spent, error = [], 0.0, None
        with _TSType(scheme) as ts:
            while len(walls) < 3 and spent < 2.0:
                try:
                    wall, steps, rejected, psi = frontier.run(
                        h, ts or scheme, adaptive, value, t_end
                    )
                except StepFailure as exc:  # a failed run is a point of the frontier too
                    frontier.say(f"1d    {method} {value:g}: FAILED: {exc}")
                    walls, steps, rejected, error = [np.nan], -1, -1, np.inf
                    break
                walls.append(wall)
                spent += wall
        if error is None:
            error = float(np.max(np.abs(psi - ref)))
        name = "tol" if adaptive else "dt"
        extra = ", rtol=0" if adaptive and not ts else ""
        row = dict(problem="1d", method=method, setting=f"{name}={value:g}{extra}",
                   steps=steps, rejected=rejected, error=error, wall_s=min(walls),
                   ranks=1)  # fmt: skip
        rows.append(row)
        frontier.say(_line(row))
    _write(csv_path, rows, f"# 1d reference error < {ref_error:.2g}")


def _scene_2d(L: float, scheme: str, keys: dict):
    from fem_drum.scene import Domain, Initial, Model, Scene, Time

    return Scene(
        domain=Domain(R=4.0, L=L, h=0.5),
        model=Model(a=0.03, b=0.9),
        initial=Initial(mean=0.0, amplitude=0.05, seed=1),
        time=Time(t_end=T_2D, scheme=scheme, **keys),
    )


def _run_2d(L: float, scheme: str, keys: dict, t_end: float):
    from mpi4py import MPI

    from fem_drum.timestepping import Simulation

    comm = MPI.COMM_WORLD
    with _TSType(scheme) as ts:
        sim = Simulation(_scene_2d(L, ts or scheme, keys), comm)
        comm.barrier()
        start = time.perf_counter()
        sim.advance(t_end)
        wall = comm.allreduce(time.perf_counter() - start, op=MPI.MAX)
        coords, psi = sim.gather()
        steps = len(sim.records) - 1
        rejected = sum(r.rejected for r in sim.records)
        sim.close()
    return wall, steps, rejected, psi, coords


def worker_2d(problem: str, tiny: bool, csv_path: Path) -> None:
    import numpy as np
    from mpi4py import MPI

    from fem_drum.timestepping.simulation import StepFailure

    comm = MPI.COMM_WORLD
    say = functools.partial(print, flush=True) if comm.rank == 0 else (lambda *a, **k: None)
    L = {"L32": 32.0, "fig4": 128.0}[problem]
    t_end = 100.0 if tiny else T_2D
    dt = {"L32": 0.25, "fig4": 0.5}[problem] * (16 if tiny else 1)
    start = time.perf_counter()
    ref_runs = {d: _run_2d(L, "bdf2", {"dt": d}, t_end) for d in (4 * dt, 2 * dt, dt)}
    psi = {d: r[3] for d, r in ref_runs.items()}
    ref = psi[dt] + (psi[dt] - psi[2 * dt]) / 3
    check = psi[2 * dt] + (psi[2 * dt] - psi[4 * dt]) / 3
    d1 = np.max(np.abs(psi[4 * dt] - psi[2 * dt]))
    d2 = np.max(np.abs(psi[2 * dt] - psi[dt]))
    ref_error = float(np.max(np.abs(ref - check)))
    note = (
        f"# {problem} reference: BDF2 fixed dt = {2 * dt:g}, {dt:g} Richardson; "
        f"observed order {np.log2(d1 / d2):.2f} from dt = {4 * dt:g}, {2 * dt:g}, {dt:g} "
        f"(differences {d1:.2e}, {d2:.2e}); reference error estimate {ref_error:.1e}; "
        f"{comm.size} rank(s)"
    )
    say(note[2:] + f"; {time.perf_counter() - start:.0f} s")
    if comm.rank == 0:  # (x, y, ψ_ref): for the error of runs made elsewhere (fem-drum run)
        REF_DIR.mkdir(parents=True, exist_ok=True)
        name = f"frontier_{problem}{'_tiny' if tiny else ''}_ref.npy"
        np.save(REF_DIR / name, np.c_[ref_runs[dt][4], ref])
    rows = []
    for d, r in ref_runs.items():  # the reference's own runs are fixed BDF2 points too
        rows.append(dict(problem=problem, method="BDF2 fixed", setting=f"dt={d:g}",
                         steps=r[1], rejected=r[2], error=float(np.max(np.abs(r[3] - ref))),
                         wall_s=r[0], ranks=comm.size))  # fmt: skip
        say(_line(rows[-1]) + "   (reference run)")
    for method, scheme, keys in sweep_2d(problem, tiny):
        if method == "BDF2 fixed" and keys["dt"] in ref_runs:
            continue
        try:
            wall, steps, rejected, psi_run, _ = _run_2d(L, scheme, keys, t_end)
            error = float(np.max(np.abs(psi_run - ref)))
        except StepFailure as exc:  # a failed run is a point of the frontier too
            say(f"{problem} {method} {setting_text(keys)}: FAILED: {exc}")
            wall, steps, rejected, error = np.nan, -1, -1, np.inf
        row = dict(problem=problem, method=method, setting=setting_text(keys), steps=steps,
                   rejected=rejected, error=error, wall_s=wall, ranks=comm.size)  # fmt: skip
        rows.append(row)
        say(_line(row))
    if comm.rank == 0:
        _write(csv_path, rows, note)


def _line(r: dict) -> str:
    return (
        f"{r['problem']:5s} {r['method']:14s} {r['setting']:34s} steps {r['steps']:6d} "
        f"rej {r['rejected']:3d} error {r['error']:.2e} wall {r['wall_s']:.2f} s"
    )


def _write(path: Path, rows: list[dict], note: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        fh.write(note + "\n")
        writer = csv.DictWriter(fh, FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def _read(path: Path) -> tuple[list[dict], list[str]]:
    lines = path.read_text().splitlines()
    notes = [ln for ln in lines if ln.startswith("#")]
    rows = list(csv.DictReader([ln for ln in lines if not ln.startswith("#")]))
    for r in rows:
        for k in ("steps", "rejected", "ranks"):
            r[k] = int(r[k])
        for k in ("error", "wall_s"):
            r[k] = float(r[k])
    return rows, notes


def machine() -> str:
    import platform

    model = "unknown CPU"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    return f"{platform.node()} ({model}, {os.cpu_count()} cores)"


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = {"1d": "1D, max error at t = 10", "L32": "2D L = 32, t = 1200",
              "fig4": "Fig. 4 scene (L = 128), t = 1200"}  # fmt: skip
    styles = {"BE fixed": ("C0", "o", "-"), "BE adaptive": ("C0", "s", "--"),
              "BDF2 fixed": ("C3", "o", "-"), "BDF2 adaptive": ("C3", "s", "--"),
              "TS bdf": ("C2", "^", ":"), "TS arkimex": ("C4", "v", ":"),
              "TS theta": ("C1", "D", ":"), "TS arkimex 4": ("C5", "P", ":")}  # fmt: skip
    problems = [p for p in titles if any(r["problem"] == p for r in rows)]
    fig, axes = plt.subplots(1, len(problems), figsize=(5 * len(problems), 4.2), squeeze=False)
    for ax, problem in zip(axes[0], problems):
        for method, (color, marker, ls) in styles.items():
            pts = sorted(  # along the error: a sweep's points in the order of its setting
                (
                    (r["wall_s"], r["error"])
                    for r in rows
                    if r["problem"] == problem and r["method"] == method and r["steps"] >= 0
                ),
                key=lambda p: -p[1],
            )
            if pts:
                ax.loglog(*zip(*pts), color=color, marker=marker, ls=ls, label=method)
        ranks = {r["ranks"] for r in rows if r["problem"] == problem}
        ax.set_title(titles[problem] + f" ({'/'.join(map(str, sorted(ranks)))} rank)")
        ax.set_xlabel("wall time of advance [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("max |ψ − ψ_ref|")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def markdown(rows: list[dict], notes: list[str], where: str) -> str:
    notes = [n for n in notes if not n.startswith("# machine: ")]
    out = [f"Machine: {where}.", ""] + [n[2:] + "." for n in notes] + [""]
    for problem in ("1d", "L32", "fig4"):
        sub = [r for r in rows if r["problem"] == problem]
        if not sub:
            continue
        out += [
            f"**{problem}** ({sub[0]['ranks']} rank(s))",
            "",
            "| method | setting | steps | rejected | error | wall (s) |",
            "|---|---|---:|---:|---:|---:|",
        ]
        out += [
            f"| {r['method']} | {r['setting']} | {r['steps']} | {r['rejected']} | "
            f"{r['error']:.2e} | {r['wall_s']:.3f} |"
            if r["steps"] >= 0
            else f"| {r['method']} | {r['setting']} | failed | | | |"
            for r in sub
        ]
        out.append("")
        targets = (1e-2, 1e-3, 1e-5) if problem == "1d" else (0.19, 1e-2, 1e-3)
        for target in targets:
            ok = [r for r in sub if r["error"] <= target]
            if ok:
                b = min(ok, key=lambda r: r["wall_s"])
                out.append(
                    f"- error ≤ {target:g}: fastest {b['method']} {b['setting']} "
                    f"({b['wall_s']:.3f} s, {b['steps']} steps, error {b['error']:.2e})"
                )
            else:
                out.append(f"- error ≤ {target:g}: no run reaches it")
        out.append("")
    return "\n".join(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/data"))
    parser.add_argument("--figure", type=Path, default=Path("docs/figures/frontier.png"))
    parser.add_argument("--parts", default="1d,L32,fig4")
    parser.add_argument("--fig4-ranks", type=int, default=1)
    parser.add_argument("--tiny", action="store_true", help="a smoke test (short, coarse)")
    parser.add_argument("--part", help=argparse.SUPPRESS)  # worker mode
    parser.add_argument("--csv", type=Path, help=argparse.SUPPRESS)
    parser.add_argument(
        "--replot", action="store_true", help="only the table and figure, from --out's CSV"
    )
    args = parser.parse_args(argv)
    if args.replot:
        rows, notes = _read(args.out / "frontier.csv")
        where = next((n[11:] for n in notes if n.startswith("# machine: ")), "unknown")
        (args.out / "frontier.md").write_text(markdown(rows, notes, where))
        return figure(rows, args.figure)
    if args.part == "1d":
        return worker_1d(args.tiny, args.csv)
    if args.part:
        return worker_2d(args.part, args.tiny, args.csv)

    where = machine()
    print(f"machine: {where}; load average {os.getloadavg()}", flush=True)
    parts = args.parts.split(",")
    rows, notes = [], [f"# machine: {where}"]
    for part in parts:
        csv_path = args.out / f"frontier_{part}.csv"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--part", part, "--csv",
               str(csv_path)] + (["--tiny"] if args.tiny else [])  # fmt: skip
        if part == "fig4" and args.fig4_ranks > 1:
            cmd = ["mpirun", "-n", str(args.fig4_ranks)] + cmd
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        print(
            f"part {part}: {time.perf_counter() - start:.0f} s; load average {os.getloadavg()}",
            flush=True,
        )
        part_rows, part_notes = _read(csv_path)
        rows += part_rows
        notes += part_notes
        csv_path.unlink()
    _write(args.out / "frontier.csv", rows, "\n".join(notes) if notes else "#")
    (args.out / "frontier.md").write_text(markdown(rows, notes, where))
    figure(rows, args.figure)
    print((args.out / "frontier.md").read_text())


if __name__ == "__main__":
    main()
