"""λ₀ of one (a, R) on meshes of N, N + 1, …, N + p cells for each N given: the w pencil
and the saturated cores as walls side by side (docs/stability.md, "λ₀ with walls").

    scripts/fenicsx-env python3 benchmarks/lambda0_placements.py --R 32 --a 0.1 \\
        --cells 10240 20480 40960 --csv out/placements_R32_a0.1.csv

Each mesh starts Newton from the state on the mesh before it (the first from
continuation in the drive); b = 0.9, c = a, mean 0 as in benchmarks/phase_aR.py.  Writes
one row per mesh: cells, nodes across the first free region between walls, both λ₀ and
μ_s; prints the spread over each N's placements.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parent))
from phase_aR import B, base_scene  # noqa: E402

from fem_drum.log import configure, get_logger  # noqa: E402
from fem_drum.runfolder import write_columns  # noqa: E402
from fem_drum.stability import RadialStability  # noqa: E402
from fem_drum.stability.walls import free_regions  # noqa: E402

log = get_logger("benchmarks.lambda0_placements")


def main(argv=None, comm: MPI.Comm = MPI.COMM_WORLD):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--R", type=float, required=True)
    parser.add_argument("--a", type=float, required=True)
    parser.add_argument("--cells", type=int, nargs="+", required=True, help="the meshes N")
    parser.add_argument("--placements", type=int, default=3, help="p: N + 1 … N + p too")
    parser.add_argument("--csv", default=None, help="write the rows here")
    args = parser.parse_args(argv)
    if args.placements < 0 or min(args.cells) < 2:
        raise SystemExit("--placements must be ≥ 0 and every --cells ≥ 2")
    configure()
    rows, guess = [], None
    for N in args.cells:
        values = []
        for cells in range(N, N + args.placements + 1):
            start = time.perf_counter()
            sc = base_scene(args.R, args.a, 0.1)
            sc = dataclasses.replace(sc, domain=dataclasses.replace(sc.domain, h=None, nx=cells))
            p = RadialStability(sc, comm, unknown="w")
            p.set_parameters(a=args.a, b=B)
            xs = p.V.tabulate_dof_coordinates()[:, 0]
            state = p.steady_state(guess_unknown=None if guess is None else np.interp(xs, *guess))
            guess = p.gather_unknown()
            pencil, walls = p.lambda0_pencil(), p.lambda0_walls()
            walled = [r for r in free_regions(*guess) if r.wall_left and r.wall_right]
            rows.append(
                {
                    "cells": cells,
                    "nodes": walled[0].x.size if walled else float("nan"),
                    "lambda0_pencil": pencil,
                    "lambda0_walls": walls,
                    "mu": state.mu,
                    "seconds": time.perf_counter() - start,
                }
            )
            values.append((pencil, walls))
            log.info(f"{cells} cells: pencil {pencil:+.4f}, walls {walls:+.4f}")
            p.destroy()
        pen, wal = np.array(values).T
        log.info(f"N = {N}: spread pencil {np.ptp(pen):.3g}, walls {np.ptp(wal):.3g}")
    if args.csv:
        write_columns(Path(args.csv), {k: [r[k] for r in rows] for k in rows[0]}, comm)


if __name__ == "__main__":
    main()
