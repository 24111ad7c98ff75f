"""The first frontier point of PETSc TS: wall time against max error at t = 10, 1D.

The 1D radial problem of issue 16 (R = 4, a = 0.03, b = 0.9, ψ₀ = 0) on one mesh (h),
integrated to T by TS bdf / arkimex / theta with adaptive steps (``time.scheme =
"petsc"``, ``time.tol`` = TS's absolute tolerance on ψ) and, for comparison, by
backward Euler (fixed steps, and fem-drum's own error control with rtol = 0).  The
error is max|ψ(T) − ψ_ref(T)| over the nodes, ψ_ref the Richardson extrapolation
2ψ(Δt/2) − ψ(Δt) of two fine backward Euler runs on the same mesh: the time error only
(the spatial error of h is common to all runs and not measured here); the reference's
own error is estimated from a second extrapolation with twice the step.  Wall time:
the best of ``repeat`` advance() calls (set-up and form compilation excluded), one
process.

    scripts/fenicsx-env python3 benchmarks/frontier_ts.py [--h 0.1] [--T 10]

:func:`frontier` returns the rows; :func:`table` formats them (Markdown).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.timestepping import Simulation

COMM = MPI.COMM_SELF


def scene(h: float, T: float, **time_kw) -> Scene:
    return Scene(
        domain=Domain(R=4.0, h=h),
        model=Model(a=0.03, b=0.9),
        initial=Initial(mean=0.0, amplitude=0.0),
        time=Time(t_end=T, **time_kw),
    )


def _run(sc: Scene, T: float, repeat: int = 1):
    """(ψ(T), wall, steps, rejected): best wall time of ``repeat`` runs."""
    best = np.inf
    for _ in range(repeat):
        sim = Simulation(sc, COMM)
        start = time.perf_counter()
        sim.advance(T)
        best = min(best, time.perf_counter() - start)
        psi = sim.profile()[1]
        steps = len(sim.records) - 1
        rejected = sum(r.rejected for r in sim.records)
        sim.close()
    return psi, best, steps, rejected


def reference(h: float, T: float, dt: float = 1e-3) -> tuple[np.ndarray, float]:
    """Richardson-extrapolated backward Euler (Δt and Δt/2) and its error estimate
    (the difference to the extrapolation from 2Δt and Δt, four times as inaccurate)."""
    runs = {d: _run(scene(h, T, dt=d), T)[0] for d in (2 * dt, dt, dt / 2)}
    fine = 2 * runs[dt / 2] - runs[dt]
    coarse = 2 * runs[dt] - runs[2 * dt]
    return fine, float(np.max(np.abs(fine - coarse)))


def frontier(
    h: float = 0.1,
    T: float = 10.0,
    tols=(1e-3, 1e-4, 1e-5, 1e-6),
    ts_types=("bdf", "arkimex", "theta"),
    be_dts=(0.1, 0.01, 0.0025, 0.001),
    be_tols=(1e-4, 1e-5, 1e-6),
    ref_dt: float = 1e-3,
    repeat: int = 3,
) -> tuple[list[dict], float]:
    """Rows (method, setting, steps, rejected, wall, error) and the reference's error."""
    psi_ref, ref_err = reference(h, T, ref_dt)
    rows = []
    for dt in be_dts:
        psi, wall, steps, rej = _run(scene(h, T, dt=dt), T, repeat)
        err = float(np.max(np.abs(psi - psi_ref)))
        rows.append(dict(method="BE fixed", setting=f"dt={dt:g}", steps=steps, rejected=rej,
                         wall=wall, error=err))  # fmt: skip
    for tol in be_tols:
        sc = scene(h, T, adaptive=True, tol=tol, rtol=0.0, dt=0.01)
        psi, wall, steps, rej = _run(sc, T, repeat)
        err = float(np.max(np.abs(psi - psi_ref)))
        rows.append(dict(method="BE adaptive", setting=f"tol={tol:g}, rtol=0", steps=steps,
                         rejected=rej, wall=wall, error=err))  # fmt: skip
    opts = PETSc.Options()
    for ts_type in ts_types:
        opts["fem_drum_ts_type"] = ts_type
        try:
            for tol in tols:
                sc = scene(h, T, scheme="petsc", adaptive=True, tol=tol, dt=0.01)
                psi, wall, steps, rej = _run(sc, T, repeat)
                err = float(np.max(np.abs(psi - psi_ref)))
                rows.append(dict(method=f"TS {ts_type}", setting=f"tol={tol:g}", steps=steps,
                                 rejected=rej, wall=wall, error=err))  # fmt: skip
        finally:
            opts.delValue("fem_drum_ts_type")
    return rows, ref_err


def table(rows: list[dict]) -> str:
    lines = [
        "| method | setting | steps | rejected | wall [s] | max error |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['setting']} | {r['steps']} | {r['rejected']} | "
            f"{r['wall']:.3f} | {r['error']:.2e} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--h", type=float, default=0.1)
    parser.add_argument("--T", type=float, default=10.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rows, ref_err = frontier(args.h, args.T, repeat=args.repeat)
    if MPI.COMM_WORLD.rank == 0:
        print(f"1D, R = 4, a = 0.03, b = 0.9, psi0 = 0, h = {args.h}, T = {args.T}")
        print(f"reference: Richardson BE, its error estimate {ref_err:.1e}")
        print(table(rows))


if __name__ == "__main__":
    main()
