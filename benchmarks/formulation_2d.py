"""The two formulations on the Fig. 4 scene (2D): cost per step and agreement.

Issue 15's acceptance asks, on the paper's 2D scene, that the default is no slower
than the ψ form it replaced and that the entropy form's cost per step stays within 2×
the ψ form's on the same mesh; its Deliver 2, that the two forms agree to the
discretisation error.  This driver runs scenes/fig4_axial.toml (R = 4, L = 128,
h = 0.5, a = 0.03, b = 0.9, noise seed 1 on its lattice of spacing 0.5 for every mesh)
with fixed BDF2 steps Δt = ``--dt`` to
``--t-end`` in

- ``artanh``: the ψ form (what the scene ran before "auto" existed),
- ``entropy``: the entropy form, unknown w = artanh ψ, on the same mesh,
- ``auto``: the default, whatever it picks (the ψ form, docs/stability.md),
- ``artanh-h/2``: the ψ form on h/2, for the size of the discretisation error,

advancing them in turn, one output interval each, so that the shared machine's load
falls on all of them alike (the wall-time ratios are the measurement; the absolute
times are this machine's).  At each of ``--compare`` times it prints
max|ψ_entropy − ψ_artanh| and max|ψ_artanh(h) − ψ_artanh(h/2)| at the coarse nodes.

    scripts/fenicsx-env python3 benchmarks/formulation_2d.py --out docs/data
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

REPO = Path(__file__).resolve().parents[1]


def make(variant: str, args, comm):
    from fem_drum.scene import Scene
    from fem_drum.timestepping import Simulation

    scene = Scene.from_toml(REPO / "scenes" / "fig4_axial.toml")
    form = {"artanh-h/2": "artanh"}.get(variant, variant)
    h = scene.domain.h / (2 if variant.endswith("h/2") else 1)
    scene = dataclasses.replace(
        scene,
        domain=dataclasses.replace(scene.domain, h=h),
        model=dataclasses.replace(scene.model, formulation=form),
        # the same noise on h/2 (its lattice is the mesh size unless given)
        initial=dataclasses.replace(scene.initial, noise_dx=scene.domain.h),
        time=dataclasses.replace(scene.time, scheme="bdf2", adaptive=False, dt=args.dt),
    )
    return Simulation(scene, comm)


def on_coarse(sim, coarse_xy):
    """ψ of ``sim`` at the coarse mesh's nodes (a finer nested mesh holds them)."""
    x, psi = sim.gather("psi")
    key = {tuple(p): v for p, v in zip(np.round(x, 9), psi)}
    return np.array([key[tuple(p)] for p in np.round(coarse_xy, 9)])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=1.0)
    p.add_argument("--t-end", type=float, default=1200.0)
    p.add_argument("--every", type=float, default=50.0, help="advance each in turn by this")
    p.add_argument("--compare", type=float, nargs="*", default=[100.0, 600.0, 1200.0])
    p.add_argument("--out", default=None, help="write formulation_2d.csv here")
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD

    def say(msg):
        if comm.rank == 0:
            print(msg, flush=True)

    variants = ["artanh", "entropy", "auto", "artanh-h/2"]
    sims = {v: make(v, args, comm) for v in variants}
    say(
        "formulations: "
        + ", ".join(f"{v}: {s.formulation.name} ({s.dofs} unknowns)" for v, s in sims.items())
    )
    wall = dict.fromkeys(variants, 0.0)
    rows = []
    targets = sorted(set(np.arange(args.every, args.t_end + 1e-9, args.every)) | set(args.compare))
    for t in targets:
        for v, sim in sims.items():
            comm.barrier()
            start = time.perf_counter()
            sim.advance(float(t))
            wall[v] += time.perf_counter() - start
        if any(abs(t - c) < 1e-9 for c in args.compare):
            x, psi_a = sims["artanh"].gather("psi")
            _, psi_e = sims["entropy"].gather("psi")
            _, psi_auto = sims["auto"].gather("psi")
            fine = on_coarse(sims["artanh-h/2"], x)
            row = {
                "t": float(t),
                "entropy_vs_artanh": float(np.max(np.abs(psi_e - psi_a))),
                "auto_vs_artanh": float(np.max(np.abs(psi_auto - psi_a))),
                "h_vs_h2": float(np.max(np.abs(fine - psi_a))),
                "axial_amplitude": float(np.max(np.abs(psi_a))),
            }
            for v, sim in sims.items():
                h = sim.history()
                steps = len(h["t"]) - 1
                row[f"{v}_wall_per_step"] = wall[v] / steps
                row[f"{v}_newton_per_step"] = float(np.mean(h["newton_its"][1:]))
            rows.append(row)
            base = row["artanh_wall_per_step"]
            say(
                f"t = {t:g}: max|ψ_entropy − ψ_artanh| = {row['entropy_vs_artanh']:.2e}, "
                f"auto − artanh {row['auto_vs_artanh']:.1e}, discretisation "
                f"max|ψ(h) − ψ(h/2)| = {row['h_vs_h2']:.2e}; wall per step "
                + ", ".join(f"{v} {row[f'{v}_wall_per_step'] * 1e3:.1f} ms" for v in variants)
                + f"; entropy/artanh {row['entropy_wall_per_step'] / base:.2f}"
                f", auto/artanh {row['auto_wall_per_step'] / base:.2f}; "
                "Newton its per step "
                + ", ".join(f"{v} {row[f'{v}_newton_per_step']:.2f}" for v in variants)
            )
    if args.out and comm.rank == 0:
        path = Path(args.out) / "formulation_2d.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        say(f"wrote {path}")


if __name__ == "__main__":
    main()
