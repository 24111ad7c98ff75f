"""The saturated steady state two ways, side by side: the element state in w on N and N + 1
cells (μ_s, λ₀ by walls) against the contact-fitted state on halved fitted meshes (μ_s,
contacts, λ₀), with a figure (docs/stability.md, "Contacts placed").

    scripts/fenicsx-env python3 benchmarks/contacts_convergence.py --R 16 --a 1 \\
        --cells 5120 10240 20480 40960 81920 163840 327680 --out out/contacts_R16_a1

Each element mesh starts Newton from the state on the mesh before it (the first from
continuation in the drive); b = 0.9, c = a, mean 0 as in benchmarks/phase_aR.py.  The
fitted meshes start from the finest element state with CELLS_ACROSS (32) cells across the narrowest
free region and are halved ``--halvings`` times.  Writes elements.csv, fitted.csv and
contacts_convergence.png (``--figure``: also docs/figures/contacts_R<R>_a<a>.png).
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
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
from fem_drum.stability.contact import CELLS_ACROSS, ContactSolver  # noqa: E402
from fem_drum.stability.walls import free_regions  # noqa: E402

log = get_logger("benchmarks.contacts_convergence")
REPO = Path(__file__).resolve().parent.parent


def element_states(R, a, cells_list, comm):
    rows, guess, last = [], None, None
    for N in cells_list:
        for cells in (N, N + 1):
            start = time.perf_counter()
            sc = base_scene(R, a, 0.1)
            sc = dataclasses.replace(sc, domain=dataclasses.replace(sc.domain, h=None, nx=cells))
            p = RadialStability(sc, comm, unknown="w", lambda0_method="walls")
            try:
                p.set_parameters(a=a, b=B)
                xs = p.V.tabulate_dof_coordinates()[:, 0]
                state = p.steady_state(
                    guess_unknown=None if guess is None else np.interp(xs, *guess)
                )
                x, w = p.gather_unknown()
                rows.append(
                    {
                        "cells": cells,
                        "mu": state.mu,
                        "lambda0_walls": p.lambda0_walls(),
                        "seconds": time.perf_counter() - start,
                    }
                )
                if cells == N:
                    guess = (x, w)
                last = (x, w, state.mu, p.numpy_drive(), p.physics.interval)
            finally:
                p.destroy()
            r = rows[-1]
            log.info(f"{cells} cells: μ_s = {r['mu']:.10g}, λ₀ (walls) = {r['lambda0_walls']:+.5f}")
    return rows, last


def fitted_states(last, halvings):
    x, w, mu, (fixed, s_prime), interval = last
    solver = ContactSolver(fixed.drive, interval, 0.0)
    h = min(r.x[-1] - r.x[0] for r in free_regions(x, w)) / CELLS_ACROSS
    rows, st = [], None
    for _ in range(halvings + 1):
        start = time.perf_counter()
        st = solver.from_w(x, w, mu, h) if st is None else solver.refined(st, h)
        rows.append(
            {
                "cells": st.cells,
                "mu": st.mu,
                "contact": float(np.min(np.abs(st.contacts))) if st.contacts.size else np.nan,
                "lambda0": st.lambda0(s_prime),
                "iterations": st.iterations,
                "seconds": time.perf_counter() - start,
            }
        )
        r = rows[-1]
        log.info(
            f"fitted, {r['cells']} cells: μ_s = {r['mu']:.10f}, λ₀ = {r['lambda0']:+.6f}, "
            f"inner contact at ±{r['contact']:.9f}"
        )
        h /= 2
    return rows


def figure(elements, fitted, title):
    import matplotlib.pyplot as plt

    mu_ref, lam_ref = fitted[-1]["mu"], fitted[-1]["lambda0"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ec = np.array([r["cells"] for r in elements])
    fc = np.array([r["cells"] for r in fitted])
    ax1.loglog(ec, [abs(r["mu"] - mu_ref) for r in elements], "o", label="element state in w")
    ax1.loglog(fc[:-1], [abs(r["mu"] - mu_ref) for r in fitted[:-1]], "s-", label="fitted")
    ax1.set_xlabel("cells (element: whole radius; fitted: free regions)")
    ax1.set_ylabel(f"|μ_s − μ_s(finest fitted)|, μ_s → {mu_ref:.8g}")
    ax1.legend()
    ax2.semilogx(ec, [r["lambda0_walls"] for r in elements], "o", label="walls on element state")
    ax2.semilogx(fc, [r["lambda0"] for r in fitted], "s-", label="contacts placed")
    ax2.axhline(lam_ref, color="0.6", lw=0.8)
    lo = min(lam_ref - 0.3, min(r["lambda0_walls"] for r in elements[-4:]) - 0.05)
    ax2.set_ylim(lo, lam_ref + 0.3)
    ax2.set_xlabel("cells")
    ax2.set_ylabel("λ₀")
    ax2.legend()
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def main(argv=None, comm: MPI.Comm = MPI.COMM_WORLD):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--R", type=float, required=True)
    parser.add_argument("--a", type=float, required=True)
    parser.add_argument("--cells", type=int, nargs="+", required=True, help="element meshes N")
    parser.add_argument("--halvings", type=int, default=8, help="of the fitted mesh")
    parser.add_argument("--out", default="out/contacts_convergence")
    parser.add_argument("--figure", action="store_true", help="copy it to docs/figures")
    args = parser.parse_args(argv)
    if min(args.cells) < 2 or args.halvings < 1:
        raise SystemExit("every --cells must be ≥ 2 and --halvings ≥ 1")
    configure()
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    elements, last = element_states(args.R, args.a, sorted(args.cells), comm)
    write_columns(out / "elements.csv", {k: [r[k] for r in elements] for k in elements[0]}, comm)
    fitted = fitted_states(last, args.halvings)
    write_columns(out / "fitted.csv", {k: [r[k] for r in fitted] for k in fitted[0]}, comm)
    if comm.rank == 0:
        from fem_drum import viz

        title = f"R = {args.R:g}, a = {args.a:g}, b = {B:g}: the saturated steady state"
        png = out / "contacts_convergence.png"
        viz.save(figure(elements, fitted, title), png)
        if args.figure:
            shutil.copy(png, REPO / "docs" / "figures" / f"contacts_R{args.R:g}_a{args.a:g}.png")
        log.info(f"wrote {out}/elements.csv, fitted.csv, contacts_convergence.png")


if __name__ == "__main__":
    main()
