"""A steady radial state at a strong drive, walked up in a on a fine mesh.

The (a, R) sweep (benchmarks/phase_aR.py) ramps the drive from 0 with the time
stepper's Newton, whose increment of w is capped at 2 per iteration.  On a mesh fine
enough for R = 64 and a = 1 (the interface is ~0.018 wide there, h = 0.0015625) that
is what stops it: in saturated states the nodes next to a jump of w move by ~90 in w
when a changes by 1.5 % (measured at a = 0.035, R = 64: Newton needs > 40 iterations
with the cap 2, 10 with 20, 8 with 200).  This driver

1. solves the state at ``--a0`` on the coarse mesh ``--h-coarse`` (continuation from
   the flat start, :class:`fem_drum.stability.SteadySolver`),
2. interpolates it onto ``--h`` and converges it there,
3. walks a geometrically up to ``--a``, each step predicted by the saturated cores'
   scaling w ∝ a, μ_s ∝ a (measured: μ_s/a = −3073 for a = 0.03 … 1 at R = 64), with
   Newton's increment capped at ``--cap``: the step grows 1.25× after a converged
   solve and halves after one that needs more than ``--max-it`` iterations,

and writes (x, w) of the last state to ``--out`` (CSV, the ``--guess`` of
phase_aR.py --cells), with a row per step on stdout (rank 0).

    scripts/fenicsx-env python3 benchmarks/steady_walk.py --R 64 --a 1 \\
        --h 0.0015625 --out out/steady_R64_a1.csv
    scripts/fenicsx-env python3 benchmarks/phase_aR.py --cells 64:1 --h0 0.0015625 \\
        --max-cells 81920 --guess out/steady_R64_a1.csv --out out/phase64_a1
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

B = 0.9


def solver(R, a, h, comm):
    from fem_drum.scene import Domain, Initial, Model, Scene
    from fem_drum.stability import SteadySolver

    scene = Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=B, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )
    return SteadySolver(scene, comm)


def walk(p, a_from, a_to, max_it, say, step=0.05, smallest=0.005):
    """Walk the state of ``p`` (converged at ``a_from``) up to ``a_to``: log10 steps
    from ``step``, ×1.25 on success, halved on failure down to ``smallest``.
    Returns the a reached."""
    a = a_from
    while a < a_to:
        a_new = min(a_to, a * 10**step)
        saved, mu = p.u.x.array.copy(), p.mu
        p.u.x.array[:] = saved * (a_new / a)  # saturated cores: w ∝ a, μ_s ∝ a
        p.u.x.scatter_forward()
        p.mu = mu * (a_new / a)
        p.set_parameters(a=a_new)
        result = p._newton_solve(p.mean, 1e-11, max_it)
        say(
            f"a = {a_new:.6g}: {'converged' if result.converged else 'failed'} in "
            f"{result.iterations} iterations, μ_s = {p.mu:.8g}"
        )
        if result.converged:
            a, step = a_new, min(0.5, 1.25 * step)
            continue
        p.u.x.array[:], p.mu = saved, mu
        p.u.x.scatter_forward()
        p.set_parameters(a=a)
        step /= 2
        if step < smallest:
            break
    return a


def main(argv=None, comm: MPI.Comm = MPI.COMM_WORLD):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--R", type=float, default=64.0)
    parser.add_argument("--a", type=float, default=1.0, help="the drive to reach")
    parser.add_argument("--a0", type=float, default=0.03, help="the drive to start from")
    parser.add_argument("--h", type=float, default=0.0015625)
    parser.add_argument("--h-coarse", type=float, default=0.0125)
    parser.add_argument("--cap", type=float, default=50.0, help="largest |δw| per iteration")
    parser.add_argument("--max-it", type=int, default=40)
    parser.add_argument("--out", required=True, help="CSV (x, w) of the state reached")
    args = parser.parse_args(argv)
    start = time.perf_counter()

    def say(text):
        if comm.rank == 0:
            print(f"[{time.perf_counter() - start:7.1f} s] {text}", flush=True)

    coarse = solver(args.R, args.a0, args.h_coarse, comm)
    coarse.steady_state()
    xc, wc = coarse.gather_unknown()
    say(f"a = {args.a0:g} on h = {args.h_coarse:g}: μ_s = {coarse.mu:.8g}")
    coarse.destroy()
    p = solver(args.R, args.a0, args.h, comm)
    xs = p.V.tabulate_dof_coordinates()[:, 0]
    # from the interpolated state with the time stepper's cap (with 50 it wandered
    # for minutes at R = 64), then the walk with --cap
    state = p.steady_state(guess_unknown=np.interp(xs, xc, wc))
    say(f"a = {args.a0:g} on h = {args.h:g}: μ_s = {state.mu:.8g}, {state.iterations} iterations")
    p.increment_cap = args.cap
    reached = walk(p, args.a0, args.a, args.max_it, say)
    x, w = p.gather_unknown()
    if comm.rank == 0:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(args.out, np.column_stack([x, w]), delimiter=",")
    say(
        f"{'reached' if reached >= args.a else 'stopped at'} a = {reached:.6g}: "
        f"μ_s = {p.mu:.8g}, w_s(0) = {np.interp(0.0, x, w):.6g}, max w = {w.max():.6g}; "
        f"wrote {args.out}"
    )
    p.destroy()
    return 0 if reached >= args.a else 1


if __name__ == "__main__":
    raise SystemExit(main())
