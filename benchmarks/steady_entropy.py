"""The steady states of issue 15's coverage list, in the entropy variable, against the
FD reference in w (fem_drum/reference/static_w.py), with the regime of their axial
spectrum: the table of docs/stability.md ("Steady states and axial modes across the
(a, R) plane").

    scripts/fenicsx-env python3 benchmarks/steady_entropy.py

Per case: the mesh (uniform, halved from h0 until λ₀ changes by < 5 %:
:func:`fem_drum.stability.diagrams.resolved_point`), w_s(0), log10(1 − ψ_s(0)),
μ_s from the FEM and the FD solve on the same nodes, max |ψ_FEM − ψ_FD| over them, the
interface position (zero of ψ, x > 0) of both, the regime, and the time.  The ψ form's
answer for the same scene (steady state found or refused) is listed too.
"""

from __future__ import annotations

import math
import time

import numpy as np
from mpi4py import MPI

from fem_drum.reference import static_w as fdw
from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import SteadySolver, SteadyStateError
from fem_drum.stability.diagrams import resolved_point

# (a, R, b, h0): issue 15 item 5's list
CASES = [
    (0.2, 4.0, 0.9, 0.1),
    (0.5, 4.0, 0.9, 0.1),
    (1.0, 4.0, 0.9, 0.1),
    (0.03, 16.0, 0.9, 0.1),
    (0.03, 32.0, 0.9, 0.1),
    (0.03, 64.0, 0.9, 0.1),
    (0.5, 4.0, 0.5, 0.1),
    (0.5, 4.0, 1.5, 0.1),
    (0.5, 4.0, 3.0, 0.1),
]


def interface(x, w):
    i = np.flatnonzero((np.sign(w[:-1]) != np.sign(w[1:])) & (x[1:] > 0))[0]
    return x[i] - w[i] * (x[i + 1] - x[i]) / (w[i + 1] - w[i])


def scene(a, R, b, h, formulation="entropy"):
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=b, formulation=formulation),
        initial=Initial(mean=0.0, amplitude=0.0),
    )


def psi_form(a, R, b, h, comm) -> str:
    p = SteadySolver(scene(a, R, b, h, "artanh"), comm)
    try:
        p.steady_state()
        _, psi = p.gather()
        out = f"found, 1 − max ψ = {1 - psi.max():.2g}"
    except SteadyStateError as exc:
        out = "refused (" + str(exc).split("(")[1].split(":")[0] + ")"
    p.destroy()
    return out


def main(comm=MPI.COMM_WORLD):
    rows = []
    for a, R, b, h0 in CASES:
        start = time.perf_counter()
        r = resolved_point(scene(a, R, b, h0), a, b, h0, comm, tol=0.05, max_cells=1 << 16)
        d = r.dispersion
        x, w = d.x, d.unknown_s
        seconds = time.perf_counter() - start
        fd = fdw.solve_static_w(a, b, R, round(2 * R / r.h), c=a, guess=w)
        gap0 = math.log10(2.0) - 2 * abs(r.w_centre) / math.log(10.0)
        rows.append(
            f"| {a:g} | {R:g} | {b:g} | {r.h:g}{'' if r.converged else ' (limit)'} | "
            f"{r.w_centre:.4f} | {gap0:.2f} | {r.mu:.6f} | {fd.mu:.6f} | "
            f"{np.max(np.abs(np.tanh(w) - fd.psi)):.1e} | {interface(x, w):.5f} / "
            f"{interface(fd.x, fd.w):.5f} | {d.regime} (λ₀ = {d.lambda0:+.3g}) | "
            f"{seconds:.1f} | {psi_form(a, R, b, 0.1, comm)} |"
        )
        if comm.rank == 0:
            print(rows[-1], flush=True)
    if comm.rank == 0:
        print(
            "| a | R | b | h | w_s(0) | log10(1 − ψ_s(0)) | μ_s FEM | μ_s FD | max|Δψ| | "
            "x_I FEM / FD | regime | s | ψ form (h = 0.1) |"
        )
        print("|" + "---|" * 13)
        print("\n".join(rows))


if __name__ == "__main__":
    main()
