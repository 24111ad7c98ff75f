"""The speed/accuracy frontier of the time schemes (issue 16, Deliver 3, 1D part):
wall time against the max error at t = 10 for backward Euler (fixed and adaptive) and
BDF2 (fixed and adaptive), all in one run on one machine.

    scripts/fenicsx-env python3 benchmarks/frontier.py [--out out/frontier] [--repeat 3]
    scripts/fenicsx-env python3 benchmarks/frontier.py --tiny    # a smoke test

The problem: 1D radial, a = 0.03, b = 0.9, R = 4, P1 on h = 0.1, from ψ₀ = 0 to t = 10.
The error is the max over the nodes of |ψ(10) − ψ_ref(10)|, ψ_ref on the same mesh
(time errors only): BDF2 with fixed Δt = 1e-3 and 5e-4, Richardson-extrapolated
(ψ₅ + (ψ₅ − ψ₁₀)/3); its own error is estimated by the same extrapolation from 2e-3
and 1e-3 and printed.  The wall time is that of ``Simulation.advance`` (setup and form
compilation excluded), the minimum of ``--repeat`` runs.  Adaptive runs: rtol = 0, the
first step 1e-3, tol swept.  The acceptance of the issue, at max error ≤ 1e-5: the
fastest BDF2 run is ≥ 5× faster than the cheapest backward Euler run that reaches it.

Writes frontier.csv and frontier.md (the table) into ``--out``.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, Solver, Time
from fem_drum.timestepping import Simulation

R, A, B, T = 4.0, 0.03, 0.9, 10.0
COMM = MPI.COMM_WORLD
TARGET = 1e-5  # the accuracy level
SWEEPS = {
    ("backward_euler", False): [0.1, 0.03, 0.01, 3e-3, 1e-3, 3e-4, 1e-4],
    ("backward_euler", True): [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
    ("bdf2", False): [0.2, 0.1, 0.05, 0.02, 0.01, 5e-3],
    ("bdf2", True): [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8],
}
TINY = {
    ("backward_euler", False): [0.1, 0.03],
    ("backward_euler", True): [1e-3, 1e-4],
    ("bdf2", False): [0.2, 0.1],
    ("bdf2", True): [1e-3, 1e-4],
}


def say(*args):
    if COMM.rank == 0:
        print(*args, flush=True)


def scene(h: float, scheme: str, adaptive: bool, value: float, t_end: float) -> Scene:
    if adaptive:
        time_kw = {"dt": 1e-3, "adaptive": True, "tol": value, "rtol": 0.0}
    else:
        time_kw = {"dt": value}
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=A, b=B),
        initial=Initial(mean=0.0),
        time=Time(t_end=t_end, scheme=scheme, **time_kw),
        # Newton converged well below the smallest error measured
        solver=Solver(stol=1e-12, atol=1e-13),
    )


def run(h, scheme, adaptive, value, t_end, repeat=1):
    """(min wall time of advance, steps, rejected, ψ at t_end)."""
    best, psi, steps, rejected = np.inf, None, 0, 0
    for _ in range(repeat):
        sim = Simulation(scene(h, scheme, adaptive, value, t_end), COMM)
        COMM.barrier()
        start = time.perf_counter()
        sim.advance(t_end)
        wall = COMM.allreduce(time.perf_counter() - start, op=MPI.MAX)
        best = min(best, wall)
        _, psi = sim.profile()
        history = sim.history()
        steps, rejected = len(history["t"]) - 1, int(history["rejected"].sum())
        sim.close()
    return best, steps, rejected, psi


def reference(h, t_end, dts):
    """Richardson extrapolation of BDF2 from fixed steps dts = (Δt, Δt/2)."""
    coarse = run(h, "bdf2", False, dts[0], t_end)[3]
    fine = run(h, "bdf2", False, dts[1], t_end)[3]
    return fine + (fine - coarse) / 3.0


def machine() -> str:
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()} ({model}, {COMM.size} rank(s))"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/frontier"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--tiny", action="store_true", help="a smoke test (coarse, short)")
    args = parser.parse_args(argv)
    h, t_end = (0.4, 1.0) if args.tiny else (0.1, T)
    sweeps = TINY if args.tiny else SWEEPS
    ref_dts = (2e-2, 1e-2) if args.tiny else (1e-3, 5e-4)
    say(f"machine: {machine()}")
    start = time.perf_counter()
    ref = reference(h, t_end, ref_dts)
    check = reference(h, t_end, (2 * ref_dts[0], ref_dts[0]))
    ref_error = float(np.max(np.abs(ref - check)))
    say(
        f"reference: BDF2 Richardson {ref_dts}; its error < {ref_error:.2g} "
        f"(against Richardson from {(2 * ref_dts[0], ref_dts[0])}); "
        f"{time.perf_counter() - start:.1f} s"
    )
    rows = []
    for (scheme, adaptive), values in sweeps.items():
        for value in values:
            wall, steps, rejected, psi = run(h, scheme, adaptive, value, t_end, args.repeat)
            error = float(np.max(np.abs(psi - ref)))
            row = {
                "scheme": scheme,
                "mode": "adaptive" if adaptive else "fixed",
                "setting": value,
                "steps": steps,
                "rejected": rejected,
                "max_error": error,
                "wall_s": wall,
            }
            rows.append(row)
            say(
                f"{scheme:15s} {row['mode']:8s} {'tol' if adaptive else 'dt'} = {value:<8g} "
                f"steps {steps:6d} rejected {rejected:3d} error {error:.2e} wall {wall:.3f} s"
            )
    target = 1e-2 if args.tiny else TARGET
    summary = acceptance(rows, target)
    say(summary)
    if COMM.rank == 0:
        args.out.mkdir(parents=True, exist_ok=True)
        keys = list(rows[0])
        lines = [",".join(keys)] + [",".join(str(r[k]) for k in keys) for r in rows]
        (args.out / "frontier.csv").write_text("\n".join(lines) + "\n")
        (args.out / "frontier.md").write_text(
            markdown(rows, machine(), ref_error, summary, h, t_end, args.repeat)
        )


def acceptance(rows, target) -> str:
    """The issue's acceptance line: the fastest BDF2 run at error ≤ target against the
    cheapest backward Euler run that reaches it."""
    ok = [r for r in rows if r["max_error"] <= target]
    be = [r for r in ok if r["scheme"] == "backward_euler"]
    bdf2 = [r for r in ok if r["scheme"] == "bdf2"]
    if not be or not bdf2:
        return (
            f"at max error <= {target:g}: backward Euler runs reaching it: {len(be)}, "
            f"BDF2 runs: {len(bdf2)} (no ratio)"
        )
    a = min(be, key=lambda r: r["wall_s"])
    b = min(bdf2, key=lambda r: r["wall_s"])
    return (
        f"at max error <= {target:g}: fastest BDF2 {b['mode']} ({b['wall_s']:.3f} s, "
        f"{b['steps']} steps, error {b['max_error']:.2e}) vs cheapest backward Euler "
        f"{a['mode']} ({a['wall_s']:.3f} s, {a['steps']} steps, error {a['max_error']:.2e}): "
        f"{a['wall_s'] / b['wall_s']:.1f}x faster"
    )


def markdown(rows, where, ref_error, summary, h, t_end, repeat) -> str:
    out = [
        f"Machine: {where}; P1, h = {h}, to t = {t_end}; wall = min of {repeat} runs of "
        f"`advance`; reference error < {ref_error:.1g}.",
        "",
        "| scheme | mode | setting | steps | rejected | max error | wall (s) |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        name = "tol" if r["mode"] == "adaptive" else "Δt"
        out.append(
            f"| {r['scheme']} | {r['mode']} | {name} = {r['setting']:g} | {r['steps']} | "
            f"{r['rejected']} | {r['max_error']:.2e} | {r['wall_s']:.3f} |"
        )
    out += ["", summary, ""]
    return "\n".join(out)


if __name__ == "__main__":
    main()
