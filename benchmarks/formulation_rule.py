"""Measure ``model.formulation = "auto"``'s rule (fem_drum.scene.formulation) on a grid.

For each 1D case (a, R, b, h) from noise 0.05 (seed 1), adaptive: what the rule picks
(and its estimate of the steady state's closest approach to ±1), whether the ψ
(artanh) form runs to t_end, where it stops if not, and both forms' steps, wall time
and cost per step (entropy / ψ).  One process, one case at a time.  ``--L``: the same
cases as 2D drums of axial length L (periodic, the scene's h along too), the rule's
threshold checked where the 2D scenes live (``GRID_2D`` by default).

    python3 benchmarks/formulation_rule.py                    # the grid, markdown + CSV
    python3 benchmarks/formulation_rule.py --t-end 2000 --csv out.csv
    python3 benchmarks/formulation_rule.py --case 0.2 4 0.9 0.2
    python3 benchmarks/formulation_rule.py --L 8 --t-end 200 --csv out2d.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.scene.formulation import choose_formulation, estimate_saturation
from fem_drum.timestepping import Simulation, StepFailure

# (a, R, b, h): the drive at R = 4; the drum at a = 0.03; b at two drives; the mesh
GRID = (
    [
        (a, 4.0, 0.9, h)
        for h in (0.05, 0.1, 0.2)
        for a in (0.03, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.7, 1.0)
    ]
    + [
        (0.03, R, 0.9, h)
        for h in (0.1, 0.2)
        for R in (5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 24.0, 32.0)
    ]
    + [(a, 4.0, b, 0.1) for a in (0.1, 0.2, 0.3, 0.5) for b in (0.5, 1.5, 3.0)]
    + [(0.0, 4.0, 3.0, 0.1), (0.0, 4.0, 3.0, 0.2), (0.0, 4.0, 5.0, 0.1), (0.0, 4.0, 8.0, 0.1)]
    # coarse meshes (the 2D scenes' h = 0.25 and 0.5, and beyond)
    + [(a, 4.0, 0.9, h) for h in (0.25, 0.5) for a in (0.03, 0.05, 0.1, 0.15, 0.2)]
    + [(0.0, 4.0, 3.0, h) for h in (0.25, 0.5)]
    + [(0.03, R, 0.9, h) for h in (0.25, 0.5) for R in (8.0, 10.0)]
    + [(a, 4.0, 0.9, 0.5) for a in (0.11, 0.12, 0.13, 0.14)]
    + [(0.03, 9.0, 0.9, 0.5)]
    + [(a, 4.0, 0.9, 1.0) for a in (0.05, 0.08, 0.1, 0.12)]
    + [(0.03, 8.0, 0.9, 1.0)]
    + [(a, 4.0, 0.9, 2.0) for a in (0.03, 0.1, 0.15)]
)

# 2D (``--L``): the 1D cases around the threshold on the 2D scenes' meshes
GRID_2D = (
    [
        (a, 4.0, 0.9, h)
        for h in (0.25, 0.5)
        for a in (0.1, 0.11, 0.12, 0.13, 0.14, 0.15, 0.2, 0.25, 0.3, 0.5)
    ]
    + [
        (0.03, R, 0.9, h)
        for h in (0.25, 0.5)
        for R in (6.0, 7.0, 7.5, 7.75, 8.0, 8.5, 8.75, 9.0, 10.0, 12.0)
    ]
    + [(0.0, 4.0, b, 0.25) for b in (3.0, 5.0, 8.0)]
)


def scene(a, R, b, h, formulation, t_end, L=None):
    return Scene(
        domain=Domain(R=R, L=L, h=h),
        model=Model(a=a, b=b, formulation=formulation),
        initial=Initial(mean=0.0, amplitude=0.05, seed=1),
        time=Time(dt=0.01, t_end=t_end, adaptive=True, dt_max=1e3),
    )


def run(sc):
    """(status, t reached, steps, wall time of the stepping, closest log10(1 − |ψ|))."""
    sim = Simulation(sc, MPI.COMM_SELF)  # the forms' JIT compilation is not timed
    start = time.perf_counter()
    status = "ran"
    try:
        sim.advance(sc.time.t_end)
    except StepFailure:
        status = "stopped"
    wall = time.perf_counter() - start
    h = sim.history()
    if "log10_gap" in h:
        gap = float(np.min(h["log10_gap"]))
    else:
        closest = min(1 - h["psi_max"].max(), 1 + h["psi_min"].min())
        gap = math.log10(closest) if closest > 0 else -math.inf
    out = (status, float(sim.t), len(h["t"]) - 1, wall, gap)
    sim.close()
    return out


def measure(a, R, b, h, t_end, L=None):
    sc = scene(a, R, b, h, "auto", t_end, L)
    pick = choose_formulation(sc).name
    est = estimate_saturation(sc).log10_gap
    psi = run(scene(a, R, b, h, "artanh", t_end, L))
    ent = run(scene(a, R, b, h, "entropy", t_end, L))
    ratio = (ent[3] / max(ent[2], 1)) / (psi[3] / max(psi[2], 1)) if psi[0] == "ran" else math.nan
    row = {} if L is None else {"L": L}
    return row | {
        "a": a,
        "R": R,
        "b": b,
        "h": h,
        "estimate_log10_gap": round(est, 2),
        "auto_picks": pick,
        "psi_form": psi[0] if psi[0] == "ran" else f"stopped at t = {psi[1]:.3g}",
        "psi_steps": psi[2],
        "psi_wall": round(psi[3], 2),
        "psi_log10_gap": round(psi[4], 2),
        "entropy_status": ent[0],
        "entropy_steps": ent[2],
        "entropy_wall": round(ent[3], 2),
        "entropy_log10_gap": round(ent[4], 2),
        "cost_per_step_ratio": round(ratio, 2),
        "wall_ratio": round(ent[3] / psi[3], 2) if psi[0] == "ran" else math.nan,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-end", type=float, default=2e4)
    p.add_argument("--csv", default=None)
    p.add_argument("--case", nargs=4, type=float, action="append", metavar=("a", "R", "b", "h"))
    p.add_argument("--L", type=float, default=None, help="2D drums of this axial length")
    args = p.parse_args(argv)
    cases = [tuple(c) for c in args.case] if args.case else (GRID if args.L is None else GRID_2D)
    rows = []
    writer = None
    fh = open(args.csv, "w", newline="") if args.csv else None
    for c in cases:
        row = measure(*c, args.t_end, args.L)
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), file=sys.stderr, flush=True)
        if fh is not None:
            if writer is None:
                writer = csv.DictWriter(fh, fieldnames=list(row))
                writer.writeheader()
            writer.writerow(row)
            fh.flush()
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r[k]) for k in keys) + " |")


if __name__ == "__main__":
    main()
