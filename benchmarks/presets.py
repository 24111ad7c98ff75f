"""Where the accuracy presets come from (issue 16, Deliver 4): each preset's error on the
two benchmark problems of docs/performance.md, "Presets", beside the sweep of adaptive
settings it was chosen from and the backward Euler presets it replaced.

    scripts/fenicsx-env python3 benchmarks/presets.py [--out out/presets] [--quick]

- 1D: a = 0.03, b = 0.9, R = 4, P1 on h = 0.1, from ψ₀ = 0 to t = 10, first step 0.01;
- L32: the Fig. 4 scene on L = 32 (h = 0.5, seed 1), to t = 1200 in the band break-up,
  first step 0.05;
- Fig4: the Fig. 4 scene itself (L = 128), the same; the presets (but the reference
  one), the old draft and the Fig. 4 sweep go on to t = 20000 for the steps a whole
  run takes.

The error is the max over the nodes of |ψ − ψ_ref| at the end, ψ_ref a Richardson
extrapolation of fixed-step BDF2 on the same mesh (Δt = 0.01/0.005 in 1D, 0.5/0.25 on
L = 32, 1/0.5 for Fig. 4; its own error, estimated from one level coarser, is printed).
The runs and their references are those of tests/test_presets.py, which checks the
promises (1D, L = 32).  ``--quick``: the presets and the old draft and default on 1D
and L = 32 only.  Writes presets.csv into ``--out``.  Serial; about 25 min on the
2-core VM.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Scene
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
    "L32": (
        {
            "domain": {"R": 4.0, "L": 32.0, "h": 0.5},
            "model": {"a": 0.03, "b": 0.9},
            "initial": {"seed": 1, "amplitude": 0.05},
        },
        1200.0,
        0.05,
        0.5,
    ),
    "Fig4": (
        {
            "domain": {"R": 4.0, "L": 128.0, "h": 0.5},
            "model": {"a": 0.03, "b": 0.9},
            "initial": {"seed": 1, "amplitude": 0.05},
        },
        1200.0,
        0.05,
        1.0,
    ),
}
LONG = 20000.0  # the Fig. 4 runs go on to here: the steps a whole run takes
# the backward Euler presets before BDF2 (tol, rtol, dt_max)
OLD = {"draft": (1e-3, 1e-2, 50.0), "default": (1e-9, 1e-2, 50.0), "reference": (1e-9, 3e-3, 5.0)}
# the adaptive BDF2 settings swept (tol, rtol, dt_max): capped steps and relative control
CAPPED = [(1e-2, 1e-2, 50.0), (1e-4, 1e-2, 50.0), (1e-4, 1e-2, 20.0), (1e-3, 1e-2, 20.0)]
RELATIVE = [(1e-6, 1e-1, 200.0), (1e-6, 1e-2, 200.0), (1e-6, 2e-3, 200.0)]
SWEEP = {
    "1D": CAPPED + RELATIVE + [(1e-6, 0.0, 50.0), (1e-7, 1e-4, 50.0), (1e-7, 0.0, 50.0)],
    "L32": CAPPED + RELATIVE + [(1e-7, 0.0, 50.0), (1e-7, 0.0, 5.0)],
    "Fig4": [(1e-4, 1e-2, 20.0), (1e-3, 1e-2, 20.0), (1e-6, 1e-2, 200.0)],
}


def say(*args):
    if COMM.rank == 0:
        print(*args, flush=True)


def run(problem: str, long: bool = False, **time_kw):
    """(ψ at the problem's t_end, steps, rejected, wall) and, with ``long``, (steps,
    wall) of the same run continued to t = LONG."""
    base, t_end, _, _ = PROBLEMS[problem]
    scene = Scene.from_dict({**base, "time": {"t_end": LONG if long else t_end, **time_kw}})
    sim = Simulation(scene, COMM)
    start = time.perf_counter()
    sim.advance(t_end)
    wall = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
    psi = sim.gather()[1]
    steps, rejected = len(sim.records) - 1, sum(r.rejected for r in sim.records)
    whole = None
    if long:
        sim.advance(LONG)
        whole = (len(sim.records) - 1, COMM.allreduce(time.perf_counter() - start, op=MPI.MAX))
    sim.close()
    return psi, steps, rejected, wall, whole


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
    problems = ["1D", "L32"] if args.quick else list(PROBLEMS)
    for problem in problems:
        first = PROBLEMS[problem][2]
        ref, ref_error = reference(problem)
        say(f"{problem}: reference error estimate {ref_error:.1e}")
        fig4 = problem == "Fig4"
        cases = [(f"preset {n}", {"accuracy": n}, fig4 and n != "reference") for n in PROMISES]
        for name, (tol, rtol, dt_max) in OLD.items():
            if name == "reference" and (args.quick or fig4):
                continue
            old = {"adaptive": True, "tol": tol, "rtol": rtol, "dt_max": dt_max}
            cases.append((f"old {name} (backward Euler)", old, fig4 and name == "draft"))
        if not args.quick:
            for tol, rtol, dt_max in SWEEP[problem]:
                kw = {"scheme": "bdf2", "adaptive": True, "tol": tol, "rtol": rtol}
                label = f"BDF2 tol {tol:g} rtol {rtol:g} dt_max {dt_max:g}"
                cases.append((label, {**kw, "dt_max": dt_max}, fig4))
        for label, kw, long in cases:
            psi, steps, rejected, wall, whole = run(problem, long, dt=first, **kw)
            error = float(np.max(np.abs(psi - ref)))
            promise = ""
            if label.startswith("preset"):
                p = PROMISES[label.split()[1]][0 if problem == "1D" else 1]
                promise = f"{p:g} {'kept' if error <= p else 'BROKEN'}"
            to_end = f"; to t = {LONG:g}: {whole[0]} steps, {whole[1]:.1f} s" if whole else ""
            rows.append(
                (
                    problem,
                    label,
                    steps,
                    rejected,
                    error,
                    wall,
                    promise,
                    whole[0] if whole else "",
                    whole[1] if whole else "",
                )
            )
            say(
                f"{problem} {label:40s} steps {steps:5d} rej {rejected:3d} error {error:.2e} "
                f"wall {wall:6.2f} s {promise}{to_end}"
            )
    if COMM.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
        head = (
            "problem,setting,steps,rejected,max_error,wall_s,promise,steps_to_20000,wall_to_20000"
        )
        lines = [head] + [",".join(str(v) for v in r) for r in rows]
        (args.out / "presets.csv").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
