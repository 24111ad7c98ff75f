"""Steady states and axial modes across the (a, R) plane, in the entropy variable.

For every (a, R) of the grid (b = 0.9, c = a, mean 0) the steady radial state is found
by Newton in w = artanh ψ (:class:`fem_drum.stability.SteadySolver`, continuation where
needed) and its axial spectrum computed (:class:`fem_drum.stability.RadialStability`),
on the coarsest uniform radial mesh that resolves it
(:func:`fem_drum.stability.diagrams.resolved_point`: h halved from 0.1 until λ₀ changes
by less than ``--tol`` relative with the same regime, at most ``--max-cells`` cells).
Then the band wavelength λ*(R) along two lines: a = 0.03 and a R² = 0.48 (the Fig. 4
drive at the drum's centre), with the fitted exponent of λ* ∝ R^p.

    scripts/fenicsx-env python3 benchmarks/phase_aR.py --out out/phase_aR
    scripts/fenicsx-env python3 benchmarks/phase_aR.py --short        # a coarse grid
    scripts/fenicsx-env python3 benchmarks/phase_aR.py --cells 32:0.3 32:1 --merge

Writes into ``--out``: phase_aR.csv, phase_aR.md (the table of docs/stability.md, and
the grid of regimes phase_aR_grid.md), wavelength.csv, wavelength.md,
phase_diagram_aR.png and wavelength_R.png (also copied to docs/figures/ with
``--figures``).  ``--cells R:a …`` computes only those cells (each R's cells in
ascending a, each from the last state), without the λ* lines; ``--lines`` only the
lines, the grid taken from the stored table; ``--merge`` puts the
computed rows (and lines) into the stored tables ``--data`` (default
docs/data/phase_aR.csv and docs/data/wavelength.csv), replacing the rows of the same
(R, a), and writes the tables and figures of the merged data.
"""

from __future__ import annotations

import argparse
import functools
import shutil
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum.log import configure, get_logger
from fem_drum.runfolder import prepare_folder, write_columns
from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import REGIMES, SteadyStateError
from fem_drum.stability.diagrams import resolved_point
from fem_drum.stability.spectrum import EigenSolveError

log = get_logger("benchmarks.phase_aR")
REPO = Path(__file__).resolve().parents[1]
B = 0.9


def base_scene(R: float, a: float, h: float) -> Scene:
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )


def sweep(
    R_values,
    a_values,
    comm,
    tol,
    max_cells,
    points,
    h0=None,
    guess=None,
    placements=3,
    method="auto",
    walls_rates=True,
):
    """One resolved point per (R, a), a ascending per R, each starting from its
    neighbour's state (the first R's first from ``guess``, (x, w), if given; each further
    R's from scratch).  ``h0``: the first mesh (default :func:`start_mesh`).  Where
    neither Newton from the guess nor the walk in a finds the state, the walk (or,
    with nothing to walk from, Newton with continuation) is tried again on h/2, h/4, …
    while the mesh has at most ``max_cells`` cells (R = 64, a = 0.3: found on
    h = 0.003125, not on 0.0125).  ``method``: how λ₀ is computed (``resolved_point``:
    "auto" places the contacts of cores that saturate far enough, takes the other
    saturated cores as walls, the pencil elsewhere)."""
    rows = []
    for i, R in enumerate(R_values):
        guess, a_prev = (guess if i == 0 else None), None

        def finer(h, R=R):  # the next mesh to try, None beyond max_cells
            return h / 2 if 2 * round(2 * R / h) <= max_cells else None

        for a in a_values:
            start = time.perf_counter()
            h_start = h0 or start_mesh(R, a)

            def point(first_guess, h, R=R, a=a):
                return resolved_point(
                    base_scene(R, a, 0.1),
                    a,
                    B,
                    h,
                    comm,
                    tol=tol,
                    max_cells=max_cells,
                    points=points,
                    guess=first_guess,
                    placements=placements,
                    method=method,
                    walls_rates=walls_rates,
                )

            try:
                r = point(guess, h_start)
            except SteadyStateError as exc:
                log.info(f"R = {R:g}, a = {a:g}: {exc}; walking a up from the last state")
                r, outcome = None, "no steady state found"
                can_walk = a_prev is not None and guess is not None
                # without a state to walk from, h_start was just tried
                h = h_start if can_walk else finer(h_start)
                while r is None and h is not None:
                    try:
                        r = point(walk(R, a_prev, a, h, guess, comm) if can_walk else None, h)
                    except SteadyStateError as exc2:
                        log.info(f"R = {R:g}, a = {a:g}, h = {h:g}: {exc2}")
                        h = finer(h)
                    except EigenSolveError as exc2:
                        log.info(f"R = {R:g}, a = {a:g}: {exc2}")
                        outcome = SPECTRUM_FAILED
                        break
                if r is None:
                    rows.append(missing(R, a, time.perf_counter() - start, outcome))
                    if outcome != SPECTRUM_FAILED:
                        guess = None
                    continue
            except (EigenSolveError, RuntimeError) as exc:
                # RuntimeError: a complex rate from a loose staged eigen solve (R = 32, a = 1)
                log.info(f"R = {R:g}, a = {a:g}: {exc}")
                rows.append(missing(R, a, time.perf_counter() - start, SPECTRUM_FAILED))
                continue
            d = r.dispersion
            guess, a_prev = (d.x, d.unknown_s), a
            rows.append(
                {
                    "R": R,
                    "a": a,
                    "regime": REGIMES.index(d.regime),
                    "regime_name": d.regime,
                    "resolved": int(r.converged),
                    "h": r.h,
                    "cells": round(2 * R / r.h),
                    "lambda0": d.lambda0,
                    "lambda0_coarser": r.lambda0[-2] if len(r.lambda0) > 1 else np.nan,
                    "lambda0_spread": r.spread if r.lambda0_placed else np.nan,
                    "walls": float(r.method == "walls"),
                    "contacts": float(r.method == "contacts"),
                    "contact_cells": r.contact_cells or np.nan,
                    "mu_contacts": r.contact_mu,
                    "lambda0_pencil": r.lambda0_pencil,
                    "lambda0_walls": r.lambda0_walls,
                    "k_cut": d.k_cut,
                    "k_star": d.k_star,
                    "wavelength": d.wavelength,
                    "sigma_star": d.sigma_star if d.k_cut > 0 else np.nan,
                    "radial_rate": d.radial_rate,
                    "mu": r.mu,
                    "w_centre": r.w_centre,
                    "max_jump_w": float(np.max(np.abs(np.diff(d.unknown_s)))),
                    "seconds": time.perf_counter() - start,
                }
            )
            row = rows[-1]
            log.info(
                f"R = {R:g}, a = {a:g}: {row['regime_name']}, h = {row['h']:g}"
                f"{'' if row['resolved'] else ' (not resolved)'}, λ₀ = {row['lambda0']:.4g}, "
                f"λ* = {row['wavelength']:.4g}, w(0) = {row['w_centre']:.4g}, "
                f"{row['seconds']:.1f} s"
            )
    return rows


def start_mesh(R: float, a: float) -> float:
    """The first mesh tried: 0.1 (R/20 for small drums), halved until it is below half
    the interface width 1/√(b + c q) at q = 3R²/4 (the interface of mean 0 lies near
    x = R/2): Newton from a coarser mesh's state fails for a R² ≳ 190."""
    h = min(0.1, R / 20)
    while h > 0.5 / np.sqrt(B + 0.75 * a * R * R):
        h /= 2
    return h


def walk(R, a_from, a_to, h, guess, comm, steps=8):
    """The steady state at a_to reached from the one at a_from (``guess``: its (x, w))
    in ``steps`` geometric steps of a on a uniform mesh h: (x, w)."""
    if a_from is None or guess is None:
        raise SteadyStateError(f"no state to walk from to a = {a_to:g}")
    from fem_drum.stability import SteadySolver

    p = SteadySolver(base_scene(R, a_from, h), comm)
    xs = p.V.tabulate_dof_coordinates()[:, 0]
    values = np.interp(xs, *guess)
    for j in range(1, steps + 1):
        p.set_parameters(a=a_from * (a_to / a_from) ** (j / steps))
        p.steady_state(guess_unknown=values)
        values = p.u.x.array.copy()
    out = p.gather_unknown()
    p.destroy()
    return out


SPECTRUM_FAILED = "steady state found, spectrum not converged"


def missing(R, a, seconds, name="no steady state found"):
    """A row for a point without a steady state (none is expected: reported if so) or
    whose eigen solve did not converge."""
    nan = float("nan")
    row = dict.fromkeys(
        ["h", "cells", "lambda0", "lambda0_coarser", "lambda0_spread", "k_cut", "k_star"], nan
    )
    row.update(dict.fromkeys(["walls", "contacts", "contact_cells", "mu_contacts"], nan))
    row.update(dict.fromkeys(["lambda0_pencil", "lambda0_walls"], nan))
    more = ["wavelength", "sigma_star", "radial_rate", "mu", "w_centre", "max_jump_w"]
    row.update(dict.fromkeys(more, nan))
    index = REGIMES.index(name) if name in REGIMES else -1
    row.update(R=R, a=a, regime=index, regime_name=name, resolved=0)
    row["seconds"] = seconds
    return row


def fit_exponent(R, lam):
    """p of λ* ∝ R^p (least squares in log–log over the points with bands)."""
    ok = np.isfinite(lam)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(R[ok]), np.log(lam[ok]), 1)[0])


def markdown(rows, keys, fmt):
    head = "| " + " | ".join(keys) + " |\n|" + "---|" * len(keys) + "\n"
    return head + "".join(
        "| " + " | ".join(fmt.get(k, "{}").format(r.get(k, float("nan"))) for k in keys) + " |\n"
        for r in rows
    )


def parse_cells(tokens):
    """``R:a`` tokens as {R: [a, …]} (a ascending)."""
    cells = {}
    for tok in tokens:
        try:
            R, a = (float(v) for v in tok.split(":"))
        except ValueError:
            raise SystemExit(f"--cells: {tok!r} is not R:a (e.g. 32:0.3)") from None
        cells.setdefault(R, []).append(a)
    return {R: sorted(a) for R, a in cells.items()}


def read_rows(path: Path) -> list[dict]:
    """The rows of a stored table (numbers as floats, regime_name from the index)."""
    import csv

    if not path.exists():
        return []
    rows = []
    with open(path, newline="") as fh:
        for rec in csv.DictReader(fh):
            row = {
                k: (float(v) if v not in ("", None) else float("nan"))
                for k, v in rec.items()
                if k != "line"  # the λ* line's label (wavelength.csv), kept as text below
            }
            if "regime" in row:
                k = int(row["regime"])
                row["regime_name"] = REGIMES[k] if k >= 0 else SPECTRUM_FAILED
            if "line" in rec:
                row["line"] = rec["line"]
            rows.append(row)
    return rows


def merged(stored: list[dict], new: list[dict], key=("R", "a")) -> list[dict]:
    """``stored`` with the rows of the same key replaced by (and others added from)
    ``new``, sorted by the key."""

    def k(r):
        return tuple(r[n] if isinstance(r[n], str) else round(float(r[n]), 12) for n in key)

    table = {k(r): r for r in stored}
    table.update({k(r): r for r in new})
    return [table[t] for t in sorted(table)]


def regime_grid(rows) -> str:
    """The (R, a) grid of regimes: λ₀ (radial only) or λ* (bands), the mesh where it is
    finer than 0.1 and "limit" where the mesh limit was reached."""
    R_values = sorted({r["R"] for r in rows})
    a_values = sorted({r["a"] for r in rows})
    at = {(r["R"], r["a"]): r for r in rows}
    head = "| R \\ a | " + " | ".join(f"{a:g}" for a in a_values) + " |\n"
    head += "|---|" + "---|" * len(a_values) + "\n"
    lines = []
    for R in R_values:
        cells = []
        for a in a_values:
            r = at.get((R, a))
            if r is None:
                cells.append("not run")
                continue
            name = r["regime_name"]
            if "bands" in name:
                text = f"**{name}**, λ* = {r['wavelength']:.3g}"
            elif name in REGIMES[:5]:
                text = f"{name} ({r['lambda0']:+.3g}"
            else:
                cells.append(f"**{name}**")
                continue
            extra = [] if r["h"] >= 0.1 else [f"h = {r['h']:g}"]
            if r.get("walls", 0) == 1:
                extra.append("walls")
            if r.get("contacts", 0) == 1:
                extra.append("contacts")
            if not r["resolved"]:
                extra.append("limit")
            if "bands" in name:
                text += f" ({'; '.join(extra)})" if extra else ""
            else:
                text += ("; " + "; ".join(extra) if extra else "") + ")"
            cells.append(text)
        lines.append(f"| {R:g} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def figures(rows, lines, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    R = np.array([r["R"] for r in rows])
    a = np.array([r["a"] for r in rows])
    reg = np.array([int(r["regime"]) for r in rows])
    fig, ax = plt.subplots(figsize=(8.6, 4.6))
    colours = {-1: "C8", 0: "C7", 1: "C0", 2: "C3", 3: "C1", 4: "C4", 5: "k"}
    for k in np.unique(reg):
        sel = reg == k
        label = REGIMES[k] if k >= 0 else SPECTRUM_FAILED
        ax.scatter(a[sel], R[sel], s=160, marker="s", color=colours[int(k)], label=label)
    bad = np.array([not r["resolved"] for r in rows])
    if bad.any():
        ax.scatter(a[bad], R[bad], s=30, marker="x", color="k", label="mesh limit reached")
    ax.set_xscale("log")
    ax.set_yscale("log", base=2)
    ax.set_xlabel("drive a (c = a)")
    ax.set_ylabel("drum radius R")
    ax.set_title("b = 0.9, mean 0: steady state in w = artanh ψ, axial spectrum")
    # the legend right of the axes: inside, it hid the top-right cells
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ax.margins(0.12)
    fig.tight_layout()
    fig.savefig(out / "phase_diagram_aR.png", dpi=120)
    plt.close(fig)
    if not lines:  # no λ* lines computed or stored: leave any wavelength figure alone
        return
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    for label, line in lines.items():
        Rs = np.array([p["R"] for p in line])
        lam = np.array([p["wavelength"] for p in line])
        p = fit_exponent(Rs, lam)
        ax.plot(Rs, lam, "o-", label=f"{label}: λ* ∝ R^{p:.2f}")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("drum radius R")
    ax.set_ylabel("λ* = 2π/k*")
    ax.legend(fontsize=8)
    ax.set_title("band wavelength of the fastest axial mode (b = 0.9)")
    fig.tight_layout()
    fig.savefig(out / "wavelength_R.png", dpi=120)
    plt.close(fig)


def main(argv=None, comm: MPI.Comm = MPI.COMM_WORLD):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/phase_aR")
    parser.add_argument("--short", action="store_true", help="a coarse grid")
    parser.add_argument("--tol", type=float, default=0.05, help="relative change of λ₀")
    parser.add_argument("--max-cells", type=int, default=1 << 14)
    parser.add_argument("--points", type=int, default=12, help="wavenumbers sampled")
    parser.add_argument(
        "--placements",
        type=int,
        default=3,
        help="meshes of 1, 2, … more cells on which λ₀ must agree too (0: halving alone)",
    )
    parser.add_argument(
        "--lambda0",
        choices=("auto", "pencil", "walls", "contacts"),
        default="auto",
        help="how λ₀ is computed: auto = contacts placed where the cores saturate far "
        "enough, walls at other saturated cores, the pencil elsewhere",
    )
    parser.add_argument("--figures", action="store_true", help="copy figures to docs/figures")
    parser.add_argument("--R", type=float, nargs="+", help="drum radii (default 2 … 64)")
    parser.add_argument("--cells", nargs="+", metavar="R:a", help="only these cells, no lines")
    parser.add_argument(
        "--lines", action="store_true", help="only the λ* lines (the grid: the stored --data one)"
    )
    parser.add_argument("--merge", action="store_true", help="merge into the --data tables")
    parser.add_argument("--data", default=str(REPO / "docs/data"), help="stored tables")
    parser.add_argument("--h0", type=float, default=None, help="the first mesh of --cells")
    parser.add_argument(
        "--bound-rates",
        action="store_true",
        help="where λ₀ by walls is positive, no rates of the w pencil: radial only "
        "from λ₀ > 0 (radial_rate NaN)",
    )
    parser.add_argument(
        "--guess", default=None, help="CSV (x, w) of a state to start the first --cells R from"
    )
    parser.add_argument(
        "--computed",
        default=None,
        help="take the cells from this phase_aR_computed.csv instead of computing them",
    )
    args = parser.parse_args(argv)
    if args.lines and (args.cells or args.computed):
        raise SystemExit("--lines computes the λ* lines alone: not with --cells or --computed")
    if args.placements < 0:
        raise SystemExit(f"--placements = {args.placements}: must be ≥ 0")
    out = prepare_folder(args.out, comm)
    start = time.perf_counter()
    if args.short:
        R_values, a_values = [2.0, 8.0, 32.0], [0.01, 0.1, 1.0]
        line_R = [2.0, 4.0, 8.0]
    else:
        R_values = [2.0, 4.0, 8.0, 16.0, 32.0, 64.0]
        a_values = [0.01, 0.03, 0.1, 0.3, 1.0]
        line_R = [2.0, 2.8, 4.0, 5.6, 8.0, 11.2, 16.0, 32.0]
    if args.R:
        R_values = args.R
        line_R = [R for R in line_R if R <= max(args.R)]
    run = functools.partial(  # a sweep with this run's options
        sweep,
        comm=comm,
        tol=args.tol,
        max_cells=args.max_cells,
        points=args.points,
        placements=args.placements,
        method=args.lambda0,
        walls_rates=not args.bound_rates,
    )
    if args.computed:
        rows = read_rows(Path(args.computed))
    elif args.lines:
        rows = read_rows(Path(args.data) / "phase_aR.csv")
    elif args.cells:
        rows = []
        guess = None
        if args.guess:
            xw = np.loadtxt(args.guess, delimiter=",", ndmin=2)
            guess = (xw[:, 0], xw[:, 1])
        for R, a_list in parse_cells(args.cells).items():  # the guess: the first R's
            rows += run([R], a_list, h0=args.h0, guess=guess)
            guess = None
    else:
        rows = run(R_values, a_values)
    # the computed rows first, before anything that could fail
    keys0 = [k for k in rows[0] if k != "regime_name"]
    write_columns(out / "phase_aR_computed.csv", {k: [r[k] for r in rows] for k in keys0}, comm)
    lines = {}
    if not (args.cells or args.computed):  # the full sweep, or --lines
        for label, a_of in (("a = 0.03", lambda R: 0.03), ("a R² = 0.48", lambda R: 0.48 / R**2)):
            line = []
            for R in line_R:
                line += run([R], [a_of(R)])
            lines[label] = line
    wl = [dict(r, line=label) for label, line in lines.items() for r in line]
    new_lines = bool(wl)  # lines computed by this run (else the stored ones stay as they are)
    data = Path(args.data)
    if args.merge:
        rows = merged(read_rows(data / "phase_aR.csv"), rows)
        wl = merged(read_rows(data / "wavelength.csv"), wl, key=("line", "R"))
        order = [r["line"] for r in wl]
        lines = {label: [r for r in wl if r["line"] == label] for label in dict.fromkeys(order)}
    # every column any row has (a stored table rebuilt from a log lacks some: nan there)
    table_keys = [k for k in dict.fromkeys(k for r in rows for k in r) if k != "regime_name"]
    cols = {k: [r.get(k, float("nan")) for r in rows] for k in table_keys}
    write_columns(out / "phase_aR.csv", cols, comm)
    wl_keys = ("line", "R", "a", "regime", "resolved", "wavelength", "k_star", "sigma_star", "h")
    wl_cols = {k: [r[k] for r in wl] for k in wl_keys}
    write_columns(out / "wavelength.csv", wl_cols, comm)
    if args.merge:
        write_columns(data / "phase_aR.csv", cols, comm)
        if new_lines:  # only lines this run computed: the stored table is left alone
            write_columns(data / "wavelength.csv", wl_cols, comm)
    if comm.rank == 0:
        keys = ["R", "a", "regime_name", "h", "resolved", "lambda0", "lambda0_coarser"]
        keys += ["lambda0_spread", "walls", "contacts", "contact_cells"]
        keys += ["lambda0_pencil", "lambda0_walls"]
        keys += ["wavelength", "sigma_star", "mu", "mu_contacts", "w_centre", "max_jump_w"]
        keys += ["seconds"]
        fmt = {
            "h": "{:.4g}",
            "resolved": "{:.0f}",
            "lambda0": "{:+.4g}",
            "lambda0_coarser": "{:+.4g}",
            "lambda0_spread": "{:.3g}",
            "walls": "{:.0f}",
            "contacts": "{:.0f}",
            "contact_cells": "{:.0f}",
            "lambda0_pencil": "{:+.4g}",
            "lambda0_walls": "{:+.4g}",
            "wavelength": "{:.4g}",
            "sigma_star": "{:.3g}",
            "mu": "{:.6g}",
            "mu_contacts": "{:.10g}",
            "w_centre": "{:.4g}",
            "max_jump_w": "{:.3g}",
            "seconds": "{:.1f}",
        }
        text = markdown(rows, keys, fmt)
        (out / "phase_aR.md").write_text(text)
        (out / "phase_aR_grid.md").write_text(regime_grid(rows))
        wtext = ""
        for label, line in lines.items():
            for r in line:
                k = int(r["regime"])
                r.setdefault("regime_name", REGIMES[k] if k >= 0 else SPECTRUM_FAILED)
            Rs = np.array([p["R"] for p in line])
            lam = np.array([p["wavelength"] for p in line])
            wtext += f"\n{label}: fitted exponent λ* ∝ R^{fit_exponent(Rs, lam):.3f}\n\n"
            wtext += markdown(
                line,
                ["R", "a", "regime_name", "h", "wavelength", "k_star", "sigma_star"],
                {
                    "a": "{:.4g}",
                    "h": "{:.4g}",
                    "wavelength": "{:.4g}",
                    "k_star": "{:.4g}",
                    "sigma_star": "{:.3g}",
                },
            )
        (out / "wavelength.md").write_text(wtext)
        figures(rows, lines, out)
        if args.figures:
            shutil.copy(out / "phase_diagram_aR.png", REPO / "docs/figures/phase_diagram_aR.png")
            if lines:
                shutil.copy(out / "wavelength_R.png", REPO / "docs/figures/wavelength_R.png")
        print(text)
        print(regime_grid(rows))
        print(wtext)
        print(f"wall time {time.perf_counter() - start:.0f} s on {comm.size} rank(s)")


if __name__ == "__main__":
    configure()
    main()
