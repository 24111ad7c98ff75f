"""Where the accuracy presets come from (issue 16, Deliver 4): each preset's error on the
two benchmark problems of docs/performance.md, "Presets", beside the sweep of adaptive
settings it was chosen from and the backward Euler presets it replaced.

    scripts/fenicsx-env python3 benchmarks/presets.py [--out out/presets] [--quick]

- 1D: a = 0.03, b = 0.9, R = 4, P1 on h = 0.1, from ψ₀ = 0 to t = 10, first step 0.01;
- 2D: the Fig. 4 scene on L = 32 (h = 0.5, seed 1), to t = 1200 in the band break-up,
  first step 0.05.

The error is the max over the nodes of |ψ − ψ_ref| at the end, ψ_ref a Richardson
extrapolation of fixed-step BDF2 on the same mesh (Δt = 0.01/0.005 in 1D, 0.5/0.25 in
2D; its own error estimated from one level coarser is printed).  The runs and their
references are those of tests/test_presets.py, which checks the promises.  ``--quick``
leaves out the 2D sweep and the old reference preset (the slowest runs).  Writes
presets.csv into ``--out``.  Serial; about 5 min on the 2-core VM.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum.scene import ACCURACY_PRESETS, Scene
from fem_drum.scene.presets import PROMISES
from fem_drum.timestepping import Simulation

COMM = MPI.COMM_WORLD
PROBLEMS = {
    "1D": (
        {
            "domain": {"R": 4.0, "h": 0.1},
            "model": {"a": 0.03, "b": 0.9},
            "initial": {"mean": 0.0},
            "solver": {"stol": 1e-12, "atol": 1e-13},
        },
        10.0,
        0.01,  # the first step
        0.01,  # the reference's Δt (and Δt/2)
    ),
    "2D": (
        {
            "domain": {"R": 4.0, "L": 32.0, "h": 0.5},
            "model": {"a": 0.03, "b": 0.9},
            "initial": {"seed": 1, "amplitude": 0.05},
        },
        1200.0,
        0.05,
        0.5,
    ),
}
# the backward Euler presets before BDF2 (tol, rtol, dt_max)
OLD = {"draft": (1e-3, 1e-2, 50.0), "default": (1e-9, 1e-2, 50.0), "reference": (1e-9, 3e-3, 5.0)}
# the adaptive BDF2 settings swept (tol, rtol, dt_max)
SWEEP = {
    "1D": [
        (1e-2, 1e-2, 50.0),
        (1e-3, 1e-2, 50.0),
        (1e-4, 1e-2, 50.0),
        (1e-4, 1e-3, 50.0),
        (1e-6, 0.0, 50.0),
        (1e-7, 1e-4, 50.0),
        (1e-7, 0.0, 50.0),
    ],
    "2D": [
        (1e-2, 1e-2, 50.0),
        (1e-4, 1e-2, 50.0),
        (1e-4, 1e-3, 50.0),
        (1e-4, 1e-2, 30.0),
        (1e-3, 1e-2, 20.0),
        (1e-7, 0.0, 50.0),
        (1e-7, 0.0, 5.0),
    ],
}


def say(*args):
    if COMM.rank == 0:
        print(*args, flush=True)


def run(problem: str, **time_kw):
    base, t_end, _, _ = PROBLEMS[problem]
    scene = Scene.from_dict({**base, "time": {"t_end": t_end, **time_kw}})
    sim = Simulation(scene, COMM)
    start = time.perf_counter()
    sim.advance(t_end)
    wall = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
    psi = sim.gather()[1]
    steps, rejected = len(sim.records) - 1, sum(r.rejected for r in sim.records)
    sim.close()
    return psi, steps, rejected, wall


def reference(problem: str):
    dt = PROBLEMS[problem][3]
    coarse, mid, fine = (run(problem, scheme="bdf2", dt=s)[0] for s in (2 * dt, dt, dt / 2))
    ref = fine + (fine - mid) / 3.0
    return ref, float(np.max(np.abs(ref - (mid + (mid - coarse) / 3.0))))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/presets"))
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    rows = []
    for problem, (_, _, first, _) in PROBLEMS.items():
        ref, ref_error = reference(problem)
        say(f"{problem}: reference error estimate {ref_error:.1e}")
        cases = [(f"preset {n}", {"accuracy": n}) for n in ACCURACY_PRESETS]
        for name, (tol, rtol, dt_max) in OLD.items():
            if args.quick and name == "reference":
                continue
            old = {"adaptive": True, "tol": tol, "rtol": rtol, "dt_max": dt_max}
            cases.append((f"old {name} (backward Euler)", old))
        if not (args.quick and problem == "2D"):
            for tol, rtol, dt_max in SWEEP[problem]:
                kw = {"scheme": "bdf2", "adaptive": True, "tol": tol, "rtol": rtol}
                cases.append(
                    (f"BDF2 tol {tol:g} rtol {rtol:g} dt_max {dt_max:g}", {**kw, "dt_max": dt_max})
                )
        for label, kw in cases:
            psi, steps, rejected, wall = run(problem, dt=first, **kw)
            error = float(np.max(np.abs(psi - ref)))
            promise = ""
            if label.startswith("preset"):
                p = PROMISES[label.split()[1]][0 if problem == "1D" else 1]
                promise = f"{p:g} {'kept' if error <= p else 'BROKEN'}"
            rows.append((problem, label, steps, rejected, error, wall, promise))
            say(
                f"{problem} {label:40s} steps {steps:5d} rej {rejected:3d} error {error:.2e} "
                f"wall {wall:6.2f} s {promise}"
            )
    if COMM.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
        lines = ["problem,setting,steps,rejected,max_error,wall_s,promise"]
        lines += [",".join(str(v) for v in r) for r in rows]
        (args.out / "presets.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
