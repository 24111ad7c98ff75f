"""How many fixed backward Euler steps match the adaptive default's accuracy?

The Fig. 4 scene (R = 4, h = 0.5, a = 0.03, b = 0.9, seed 1) on a shorter axis
(L = 32 by default: room for one band) over t ∈ [0, T], T = 1200 inside the
band break-up, where the error measures how well the growth is timed: the error of ψ(T)
against a reference run (adaptive, tol = 1e-6) for the default tolerance and for a
series of fixed steps; the fixed step of equal error is interpolated (BE error ∝ Δt)
and converted into a step count for the full t = 20000 run.

    scripts/fenicsx-env python3 benchmarks/adaptive_vs_fixed.py [--T 1200] [--L 32]
"""

import argparse
import time

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.stepping import Simulation


def run(L, T, **time_kw):
    scene = Scene(
        domain=Domain(R=4.0, L=L, h=0.5),
        model=Model(a=0.03, b=0.9),
        initial=Initial(seed=1),
        time=Time(t_end=T, **time_kw),
    )
    sim = Simulation(scene, MPI.COMM_WORLD)
    start = time.perf_counter()
    sim.advance(T)
    wall = time.perf_counter() - start
    return sim.gather()[1], len(sim.records) - 1, wall


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--T", type=float, default=1200.0)
    parser.add_argument("--L", type=float, default=32.0)
    parser.add_argument("--fixed", type=float, nargs="*", default=[2.0, 1.0, 0.5, 0.25])
    args = parser.parse_args()
    say = print if MPI.COMM_WORLD.rank == 0 else (lambda *a, **k: None)
    ref, n_ref, w_ref = run(args.L, args.T, dt=0.01, adaptive=True, tol=1e-6, dt_max=1.0)
    say(f"reference: adaptive tol 1e-6, {n_ref} steps, {w_ref:.1f} s; psi in [{ref.min():.3f}, {ref.max():.3f}]")
    rows = []
    for tol in (1e-3, 1e-4):
        psi, n, w = run(args.L, args.T, dt=0.05, adaptive=True, tol=tol, dt_max=50.0)
        rows.append(("adaptive", tol, n, w, np.max(np.abs(psi - ref))))
    for dt in args.fixed:
        psi, n, w = run(args.L, args.T, dt=dt)
        rows.append(("fixed", dt, n, w, np.max(np.abs(psi - ref))))
    say(f"{'scheme':9s} {'tol/dt':>8s} {'steps':>7s} {'wall s':>8s} {'max error':>10s}")
    for r in rows:
        say(f"{r[0]:9s} {r[1]:8.3g} {r[2]:7d} {r[3]:8.2f} {r[4]:10.3e}")
    fixed = [(r[1], r[4]) for r in rows if r[0] == "fixed"]
    dts, errs = np.array([f[0] for f in fixed]), np.array([f[1] for f in fixed])
    slope, icpt = np.polyfit(np.log(dts), np.log(errs), 1)
    say(f"fixed-step error ~ dt^{slope:.2f}")
    for r in rows:
        if r[0] == "adaptive":
            dt_eq = np.exp((np.log(r[4]) - icpt) / slope)
            say(
                f"tol {r[1]:g}: error {r[4]:.2e} needs fixed dt = {dt_eq:.3g}: "
                f"{args.T / dt_eq:.0f} steps on [0, {args.T:g}] (adaptive: {r[2]}), "
                f"{20000 / dt_eq:.0f} steps to t = 20000"
            )


if __name__ == "__main__":
    main()
