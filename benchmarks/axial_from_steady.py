"""2D runs from the steady radial state (``initial.start = "radial_steady"``): do axial
bands grow, as σ(k) of the radial state predicts?  Issue 15, item 5 (2D).

For a scene (default R = 16, L = 256, h = 0.5, a = 0.03, b = 0.9; the entropy form,
which "auto" picks there) it computes σ(k) at the periodic wavenumbers k_n = 2πn/L on
the run's radial mesh and on a four times finer one, then runs the 2D scene from ψ_s
plus noise 0.05 (in w) to t_end on all ranks, and reports at log-spaced times the
axial amplitude A(t) = max over x of the standard deviation over y of ψ(x, y) and the
growth rate of each Fourier mode of ψ(x*, y) on the axial line of largest A.

    mpirun -n 2 python3 benchmarks/axial_from_steady.py [--R 16 --L 256 --h 0.5 --t-end 5000]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.stability import RadialStability
from fem_drum.timestepping import Simulation


def predicted(scene, ks, comm=MPI.COMM_SELF):
    """λ₀ and σ_max at ks on the scene's radial mesh."""
    st = RadialStability(scene, comm)
    st.steady_state()
    lam0 = st.lambda0()
    sig = np.array([st.sigma_max(k) for k in ks])
    st.destroy()
    return lam0, sig


def on_grid(sim):
    """ψ on the (x, y) lattice of a structured P1 mesh: (xs, ys, Ψ[ix, iy])."""
    x, psi = sim.gather("psi")
    xs, ys = np.unique(np.round(x[:, 0], 9)), np.unique(np.round(x[:, 1], 9))
    grid = np.full((xs.size, ys.size), np.nan)
    ix = np.searchsorted(xs, np.round(x[:, 0], 9))
    iy = np.searchsorted(ys, np.round(x[:, 1], 9))
    grid[ix, iy] = psi
    return xs, ys, grid


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--R", type=float, default=16.0)
    p.add_argument("--L", type=float, default=256.0)
    p.add_argument("--h", type=float, default=0.5)
    p.add_argument("--a", type=float, default=0.03)
    p.add_argument("--b", type=float, default=0.9)
    p.add_argument("--t-end", type=float, default=5000.0)
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    scene = Scene(
        domain=Domain(R=args.R, L=args.L, h=args.h),
        model=Model(a=args.a, b=args.b),
        initial=Initial(mean=0.0, amplitude=0.05, start="radial_steady", seed=1),
        time=Time(dt=0.01, t_end=args.t_end, adaptive=True),
    )
    n = np.arange(1, 9)
    ks = 2 * np.pi * n / args.L
    radial = dataclasses.replace(scene, domain=Domain(R=args.R, h=args.h))
    fine = dataclasses.replace(scene, domain=Domain(R=args.R, h=args.h / 4))
    if comm.rank == 0:
        for label, sc in (("run mesh", radial), ("h/4", fine)):
            lam0, sig = predicted(sc, ks)
            rates = ", ".join(f"{s:.2e}" for s in sig)
            print(f"σ(k_n), n = 1…8, {label} (h = {sc.domain.h:g}): λ₀ = {lam0:.4g}; {rates}")
    comm.barrier()
    start = time.perf_counter()
    sim = Simulation(scene, comm)
    if comm.rank == 0:
        print(f"formulation {sim.formulation.name}, {sim.dofs} unknowns, {comm.size} ranks")
    amps, spectra = [], []
    for t in [0.0, 10, 100, 300, 1000, 2000, args.t_end]:
        if t > 0:
            sim.advance(t)
        xs, ys, g = on_grid(sim)
        sd = np.nanstd(g, axis=1)
        i = int(np.argmax(sd))
        line = g[i] - np.nanmean(g[i])
        modes = np.abs(np.fft.rfft(line[:-1] if np.isclose(ys[-1] - ys[0], args.L) else line))
        amps.append(sd[i])
        spectra.append(modes[1:9])
        if comm.rank == 0:
            rec = sim.records[-1]
            print(
                f"t = {sim.t:8.1f}  steps {len(sim.records) - 1:5d}  A = {sd[i]:.3e} at x = "
                f"{xs[i]:+.2f}  |ψ̂_n|, n = 1…4: "
                + " ".join(f"{m:.2e}" for m in modes[1:5])
                + f"  mass {rec.mass:+.1e}  log10 gap {rec.log10_gap}  wall "
                f"{time.perf_counter() - start:.0f} s"
            )
    sim.close()
    if comm.rank == 0:
        times = [0.0, 10, 100, 300, 1000, 2000, args.t_end]
        for k in range(1, len(times) - 1):
            t0, t1 = times[k], times[k + 1]
            r = np.log(np.asarray(spectra[k + 1]) / np.asarray(spectra[k])) / (t1 - t0)
            print(
                f"growth rates t = {t0:g} → {t1:g}, modes n = 1…4: "
                + ", ".join(f"{v:+.2e}" for v in r[:4])
            )


if __name__ == "__main__":
    main()
