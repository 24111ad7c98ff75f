"""2D runs from the steady radial state (``initial.start = "radial_steady"``): do axial
bands grow, as σ(k) of the radial state predicts?  Issue 15, item 5 (2D).

For a scene (default R = 16, L = 256, a = 0.03, b = 0.9; the entropy form, which "auto"
picks there) it computes λ₀ and σ(k_n) at the periodic wavenumbers k_n = 2πn/L,
n = 1…8, on the run's radial mesh (``--nx`` cells across, or 2R/h) and on one
``--refine`` times finer, then runs the 2D scene on an anisotropic structured mesh
(``--nx`` across, ``--ny`` along) to ``--t-end`` on all ranks.  The start is the
y-independent steady state of the 2D mesh itself (the scene's ``initial.start =
"radial_steady"``, which relaxes the 1D state on a strip of the same cells:
``Simulation.radial_profile``) plus noise in w: band-limited (:func:`smooth_noise`, default) or
the scene's lattice noise (``--noise-modes 0``).  docs/stability.md: h_y = 2 has a
spurious axial mode at R = 16, h_y = 1 does not; h_x = 0.0625 settles σ(k).

At every output time (log-spaced to ``--every``, then every ``--every``) one row goes
to ``OUT/modes.csv``: t, steps, wall time, the axial amplitude A(t) = max over x of the
standard deviation over y of ψ(x, y), the mass drift |∫ψ − ∫ψ₀|/|Ω|, the closest
approach to ±1 (min log10(1 − |ψ|)), and the x-integrated amplitude of each axial
Fourier mode, a_n(t) = (∫ |ψ̂_n(x, t)|² dx)^½, ψ̂_n(x) the amplitude of cos(k_n y) in
ψ(x, ·).  After a transient a_n ∝ exp(σ(k_n) t) with the least stable radial mode of
k_n: ``--analyse`` fits log a_n over t ≥ ``--fit-from`` and prints the measured rates
against σ(k_n) (also from a partial run's CSV).  A checkpoint is written at every
output time (``OUT/checkpoint.bp``); ``--restart`` continues from it; every accepted
step is logged (t, Δt, Newton iterations, wall time) so that a background run shows its
progress.

    nice -n 5 python3 benchmarks/axial_from_steady.py --nx 512 --L 64 --ny 64 \\
        --noise-modes 16 --dt-max 25 --t-end 5000 --jacobian every_iteration \\
        --out out/axial_R16_L64 > out/axial_R16_L64.log 2>&1 &
    python3 benchmarks/axial_from_steady.py --out out/axial_R16_L64 --analyse \\
        --fit-from 30 --fit-to 300 --late-from 2000 --figure F.png --figure-tmax 1500
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

MODES = 8


def predicted(scene, ks, comm):
    """λ₀ and σ_max at ks on the scene's radial mesh (its cells across), and whether the
    pencil is lumped.  Lumped (the 2D run's own mass, :class:`RadialStability`'s
    default on P1 triangles where the scene saturates): σ at the discrete axial
    wavenumber k_h = 2 sin(k h_y/2)/h_y of the run's axial spacing
    (:meth:`RadialStability.run_wavenumber`), which makes it the 2D run's rate itself."""
    from fem_drum.stability import RadialStability

    st = RadialStability(scene, comm)
    st.steady_state()
    lam0 = st.lambda0()
    sig = np.array([st.sigma_max(st.run_wavenumber(k)) for k in ks])
    lumped = st.lumped
    st.destroy()
    return lam0, sig, lumped


def on_grid(sim):
    """ψ on the (x, y) lattice of a structured P1 mesh: (xs, ys, Ψ[ix, iy])."""
    x, psi = sim.gather("psi")
    xs, ys = np.unique(np.round(x[:, 0], 9)), np.unique(np.round(x[:, 1], 9))
    grid = np.full((xs.size, ys.size), np.nan)
    ix = np.searchsorted(xs, np.round(x[:, 0], 9))
    iy = np.searchsorted(ys, np.round(x[:, 1], 9))
    grid[ix, iy] = psi
    return xs, ys, grid


def diagnostics(xs, ys, grid, L):
    """A(t), its x, and a_n, n = 1…MODES (see the module docstring)."""
    if np.isclose(ys[-1] - ys[0], L):  # the periodic image y = L (if gathered) dropped
        grid = grid[:, :-1]
    sd = np.nanstd(grid, axis=1)
    i = int(np.argmax(sd))
    ny = grid.shape[1]
    hat = np.abs(np.fft.rfft(grid, axis=1))[:, 1 : MODES + 1] * (2.0 / ny)
    wx = np.gradient(xs)  # trapezoid-like weights in x
    wx[0] /= 2.0
    wx[-1] /= 2.0
    a = np.sqrt((wx[:, None] * hat**2).sum(axis=0))
    return sd[i], xs[i], a


def scene_of(args, nx=None):
    from fem_drum.scene import Domain, Initial, Model, Scene, Solver, Time

    domain = Domain(R=args.R, L=args.L, nx=nx or args.nx, ny=args.ny, h=args.h)
    time_ = Time(
        dt=args.dt,
        t_end=args.t_end,
        adaptive=True,
        scheme=args.scheme,
        tol=args.tol,
        rtol=args.rtol,
        dt_max=args.dt_max,
    )
    return Scene(
        domain=domain,
        model=Model(a=args.a, b=args.b),
        initial=Initial(
            mean=0.0,
            amplitude=args.amplitude,
            start="radial_steady",
            seed=1,
            noise_dx=args.noise_dx,
        ),
        time=time_,
        solver=Solver(jacobian=args.jacobian),
    )


def output_times(t_end, every, dense_every=None, dense_until=0.0):
    """1, 3, 10, 30, … below the first spacing; every ``dense_every`` up to
    ``dense_until`` (the fast modes' decay), then every ``every`` up to t_end."""
    first = min(dense_every or every, every, t_end)
    ts = [t for t in (1, 3, 10, 30, 100, 300, 1000) if t < first]
    if dense_every:
        ts += list(np.arange(dense_every, min(dense_until, t_end), dense_every))
    start = ts[-1] if ts else 0.0
    ts += [t for t in np.arange(every, t_end, every) if t > start]
    return [float(t) for t in ts] + [float(t_end)]


FIELDS = ["t", "steps", "dt", "wall", "A", "x_A", "mass_drift", "log10_gap"] + [
    f"a{n}" for n in range(1, MODES + 1)
]


def noisy(scene, xs, ws, smooth=None, taper=0.0):
    """w₀(x) = w_strip(x) + noise in w, as initial.start = "radial_steady" adds it: the
    scene's lattice noise, or (``smooth`` = (n_max, wavelength)) band-limited noise;
    with ``taper`` > 0 the noise times exp(−(w_s/taper)²), so that it vanishes in a
    saturated core (where its effect on ψ, sech² w_s δ, is nothing anyway: at R = 32,
    w_s(0) ≈ 39, Newton did not converge with untapered noise there)."""
    init = scene.initial
    noise = smooth_noise(scene, *smooth) if smooth else None

    def w0(x):
        base = np.interp(x[0], xs, ws)
        delta = noise(x) if noise is not None else init.evaluate(x, scene.domain) - init.mean
        if taper > 0:
            delta = delta * np.exp(-((base / taper) ** 2))
        return base + delta

    return w0


def smooth_noise(scene, n_max, wavelength):
    """Band-limited noise of position: Σ cos(mπ(x + X)/2X)·(c cos k_n y + d sin k_n y) over
    axial modes n ≤ n_max and radial cosines with wavelength ≥ ``wavelength``, seeded
    coefficients uniform in (−1, 1), scaled to the RMS of the scene's uniform noise
    (half-width amplitude: RMS amplitude/√3).

    The scene's lattice noise is bilinear between lattice points; on a mesh finer than
    its lattice its kinks relax at grid-scale rates, which the adaptive step resolves
    with Δt ≈ 1e-7 at h_x = 0.0625.  This noise has no structure below ``wavelength``."""
    init, d = scene.initial, scene.domain
    X, L = d.half_width, d.L
    m = np.arange(int(4 * X / wavelength) + 1)
    n = np.arange(n_max + 1)
    rng = np.random.default_rng(init.seed)
    c = rng.uniform(-1, 1, (m.size, n.size))
    s = rng.uniform(-1, 1, (m.size, n.size))
    s[:, 0] = 0.0
    # RMS over the domain of Σ c cos cos: each product term has mean square 1/4 (1/2 for
    # m = 0 or n = 0, 1 for both); scale the sum to amplitude/√3
    wm = np.where(m == 0, 1.0, 0.5)[:, None]
    wn = np.where(n == 0, 1.0, 0.5)[None, :]
    ms = float((wm * wn * c**2).sum() + (wm * wn * s**2)[:, 1:].sum())
    scale = init.amplitude / np.sqrt(3.0) / np.sqrt(ms)

    def noise(x):
        bx = np.cos(np.pi * np.outer((x[0] + X) / (2 * X), m))
        ky = np.outer(x[1], 2 * np.pi * n / L)
        return scale * ((bx @ c) * np.cos(ky) + (bx @ s) * np.sin(ky)).sum(axis=1)

    return noise


def run(args):
    from mpi4py import MPI

    from fem_drum.runfolder.checkpoint import (
        find_usable_checkpoint,
        read_checkpoint,
        write_checkpoint,
    )
    from fem_drum.timestepping import Simulation

    comm = MPI.COMM_WORLD
    if args.verbose:
        from fem_drum.log import configure

        configure(args.verbose)
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    scene = scene_of(args)
    nx = scene.domain.cells()[0]
    ks = 2 * np.pi * np.arange(1, MODES + 1) / args.L
    h_y = args.L / scene.domain.cells()[1]
    meta_path = out / "prediction.json"
    # every rank computes the (1D, cheap) prediction on COMM_SELF, rank 0 writes it.  Done
    # on rank 0 alone, 2-rank runs once hung at exit after their last step: only rank 0
    # had imported slepc4py (fem_drum.parallel.initialise_slepc now imports it everywhere;
    # tests/test_benchmarks.py::test_axial_from_steady_exits_on_two_ranks)
    if not (args.restart and meta_path.exists()):
        meta = {"R": args.R, "L": args.L, "a": args.a, "b": args.b, "k": ks.tolist()}
        if not args.no_spectrum:
            pairs = [("run", nx)] + ([("fine", args.refine * nx)] if args.refine > 1 else [])
            for label, n in pairs:
                lam0, sig, lumped = predicted(scene_of(args, nx=n), ks, MPI.COMM_SELF)
                meta[label] = {
                    "nx": n,
                    "h_x": 2 * args.R / n,
                    "h_y": h_y,
                    "lumped": lumped,
                    "lambda0": lam0,
                    "sigma": sig.tolist(),
                }
                rates = ", ".join(f"{s:.3e}" for s in sig)
                mass = "lumped, at k_h" if lumped else "consistent"
                if comm.rank == 0:
                    print(
                        f"σ(k_n), n = 1…{MODES}, {label} radial mesh (nx = {n}, h_x = "
                        f"{2 * args.R / n:g}; {mass}): λ₀ = {lam0:.5g}; {rates}",
                        flush=True,
                    )
        if comm.rank == 0:
            meta_path.write_text(json.dumps(meta, indent=1))
    comm.barrier()
    if args.predict_only:
        return

    start = time.perf_counter()
    sim = Simulation(scene, comm)  # starts from the strip-relaxed radial steady state
    strip = sim.radial_profile
    wall0 = 0.0
    steps0 = 0
    csv_path = out / "modes.csv"
    restarted = False
    if args.restart and (out / "checkpoint.bp").exists():
        path, state, _ = find_usable_checkpoint(out, comm)
        _, state, load = read_checkpoint(path, comm, state=state)
        load(sim)
        wall0, steps0 = float(state.get("wall", 0.0)), int(state["steps"])
        restarted = True
    ncells = scene.domain.cells()
    if comm.rank == 0:
        print(
            f"formulation {sim.formulation.name}, scheme {args.scheme}, mesh {ncells[0]} × "
            f"{ncells[1]} (h_x = {2 * args.R / ncells[0]:g}, h_y = {args.L / ncells[1]:g}), "
            f"{sim.dofs} unknowns, {comm.size} ranks"
            + (f"; restarted at t = {sim.t:g}" if restarted else ""),
            flush=True,
        )
    mass0 = None
    if restarted and comm.rank == 0:
        mass0 = float(json.loads((out / "mass0.json").read_text())["mass0"])
    elif not restarted:
        smooth = (args.noise_modes, args.noise_wavelength) if args.noise_modes else None
        sim.set_initial_unknown(
            noisy(scene, *strip, smooth, args.noise_taper), mean=scene.initial.mean
        )
        mass0 = sim.mass()
        if comm.rank == 0:
            (out / "mass0.json").write_text(json.dumps({"mass0": mass0}))
            with open(csv_path, "w", newline="") as fh:
                csv.writer(fh).writerow(FIELDS)
    volume = sim.volume

    def row():
        xs, ys, g = on_grid(sim)  # collective
        mass = sim.mass()
        gap = sim.log10_gap()
        if comm.rank != 0:
            return
        A, xA, a = diagnostics(xs, ys, g, args.L)
        rec = sim.records[-1]
        vals = [
            sim.t,
            steps0 + len(sim.records) - 1,
            rec.dt,
            wall0 + time.perf_counter() - start,
            A,
            xA,
            abs(mass - mass0) / volume,
            gap,
        ] + list(a)
        with open(csv_path, "a", newline="") as fh:
            csv.writer(fh).writerow([f"{v:.10g}" if v is not None else "" for v in vals])
        print(
            f"OUT t = {sim.t:9.2f} steps {vals[1]:6d} A = {A:.3e} (x = {xA:+.2f}) a_1..4 = "
            + " ".join(f"{v:.3e}" for v in a[:4])
            + f" mass drift {vals[6]:.1e} log10 gap {gap} wall {vals[3]:.0f} s",
            flush=True,
        )

    def progress(s, rec):
        if comm.rank == 0:
            print(
                f"step t = {rec.t:.6g} dt = {rec.dt:.3g} its {rec.newton_its} rej "
                f"{rec.rejected} wall {rec.wall:.2f} s (total {time.perf_counter() - start:.0f} s)",
                flush=True,
            )

    if not restarted:
        row()
    for t in output_times(args.t_end, args.every, args.dense_every, args.dense_until):
        if t <= sim.t + 1e-12:
            continue
        sim.advance(t, callback=progress)
        row()
        write_checkpoint(
            out,
            sim,
            extra={
                "wall": wall0 + time.perf_counter() - start,
                "steps": steps0 + len(sim.records) - 1,
            },
        )
    sim.close()


def analyse(args):
    """Measured rates of a_n (least-squares slope of log a_n, values above ``--floor``
    only) against σ(k_n) of prediction.json: early, over [fit_from, fit_to], where each
    mode decays (or grows) on its own; late, over [late_from, end], where the decaying
    harmonics are slaved to mode 1 (a_n ∝ a_1ⁿ: rate n σ(k_1))."""
    out = Path(args.out)
    data = np.genfromtxt(out / "modes.csv", delimiter=",", names=True)
    meta = json.loads((out / "prediction.json").read_text())
    t = data["t"]
    fit_to = args.fit_to if args.fit_to is not None else t[-1]
    late_from = args.late_from if args.late_from is not None else t[-1] * 2 / 3
    early = (t >= args.fit_from) & (t <= fit_to)
    late = t >= late_from
    nan = float("nan")
    s_run = meta["run"]["sigma"] if "run" in meta else [nan] * MODES
    s_fine = meta["fine"]["sigma"] if "fine" in meta else [nan] * MODES
    lines = [
        f"t = 0 … {t[-1]:g} ({int(data['steps'][-1])} steps, {data['wall'][-1]:.0f} s); "
        f"A(0) = {data['A'][0]:.3e}, A(end) = {data['A'][-1]:.3e}; max mass drift "
        f"{np.nanmax(data['mass_drift']):.1e}; closest approach to ±1: log10(1 − |ψ|) = "
        f"{np.nanmin(data['log10_gap']):.2f}",
        f"early fit t ∈ [{args.fit_from:g}, {fit_to:g}], late fit t ∈ [{late_from:g}, {t[-1]:g}]",
        "| n | k_n | σ run mesh | σ fine mesh | early | early/σ run | late | late/(n σ₁ run) |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def rate(a, sel):
        ok = sel & (a > args.floor)
        return np.polyfit(t[ok], np.log(a[ok]), 1)[0] if ok.sum() >= 2 else nan

    rows = []
    for n in range(1, MODES + 1):
        a = data[f"a{n}"]
        r0, r1 = rate(a, early), rate(a, late)
        rows.append((n, meta["k"][n - 1], s_run[n - 1], s_fine[n - 1], r0))
        lines.append(
            f"| {n} | {meta['k'][n - 1]:.4f} | {s_run[n - 1]:.3e} | {s_fine[n - 1]:.3e} | "
            f"{r0:.3e} | {r0 / s_run[n - 1]:.3f} | {r1:.3e} | {r1 / (n * s_run[0]):.3f} |"
        )
    rA = rate(data["A"], late)
    lines.append(f"A(t): late rate {rA:.3e} (σ(k_1) run mesh {s_run[0]:.3e})")
    print("\n".join(lines))
    if args.figure:
        figure(args, data, meta, rows)


def figure(args, data, meta, rows):
    """A(t); a_n(t) with a_n(t₀) exp(σ(k_n)(t − t₀)) (σ of the run's radial mesh,
    dashed) and the slope of the slaved harmonics, exp(n σ(k_1) t) (dotted, through the
    last plotted point), up to ``--figure-tmax``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = data["t"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.semilogy(t, data["A"], "k-")
    ax1.set_xlabel("t")
    ax1.set_ylabel("A(t) = max over x of std over y of ψ")
    ax1.set_title(f"R = {meta['R']:g}, L = {meta['L']:g}, a = {meta['a']:g}")
    tmax = args.figure_tmax or t[-1]
    sel = t <= tmax
    i0 = min(int(np.searchsorted(t, args.fit_from)), len(t) - 1)
    s1 = rows[0][2]
    for n, _, s_run, _, _ in rows[: args.figure_modes]:
        a = data[f"a{n}"]
        (line,) = ax2.semilogy(t[sel], a[sel], "-", label=f"n = {n}")
        tt = t[sel & (t >= t[i0])]
        ax2.semilogy(tt, a[i0] * np.exp(s_run * (tt - t[i0])), "--", color=line.get_color())
        if n > 1:  # anchored at the last plotted time
            j = int(np.flatnonzero(sel)[-1])
            ax2.semilogy(tt, a[j] * np.exp(n * s1 * (tt - t[j])), ":", color=line.get_color())
    ax2.set_ylim(max(args.floor, 1e-14), 1.0)
    ax2.set_xlabel("t")
    ax2.set_ylabel("a_n(t); dashed: exp(σ(k_n) t); dotted: exp(n σ(k_1) t)")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.figure, dpi=120)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--R", type=float, default=16.0)
    p.add_argument("--L", type=float, default=256.0)
    p.add_argument("--h", type=float, default=None, help="mesh size (without --nx/--ny)")
    p.add_argument("--nx", type=int, default=None, help="cells across (h_x = 2R/nx)")
    p.add_argument("--ny", type=int, default=None, help="cells along (h_y = L/ny)")
    p.add_argument("--a", type=float, default=0.03)
    p.add_argument("--b", type=float, default=0.9)
    p.add_argument("--t-end", type=float, default=5000.0)
    p.add_argument("--scheme", default="bdf2", choices=("backward_euler", "bdf2"))
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--tol", type=float, default=1e-3)
    p.add_argument("--rtol", type=float, default=1e-2)
    p.add_argument("--dt-max", type=float, default=None)
    p.add_argument("--amplitude", type=float, default=0.05, help="noise half-width (in w)")
    p.add_argument(
        "--jacobian", default="once_per_step", choices=("once_per_step", "every_iteration")
    )
    p.add_argument(
        "--noise-modes",
        type=int,
        default=32,
        help="band-limited noise: axial modes ≤ this (0: the scene's lattice noise)",
    )
    p.add_argument(
        "--noise-wavelength", type=float, default=1.0, help="its shortest radial wavelength"
    )
    p.add_argument("--noise-taper", type=float, default=0.0, help="noise × exp(−(w_s/this)²)")
    p.add_argument("--noise-dx", type=float, default=0.5, help="noise lattice spacing")
    p.add_argument("--every", type=float, default=100.0, help="output spacing")
    p.add_argument("--dense-every", type=float, default=None, help="early output spacing")
    p.add_argument("--dense-until", type=float, default=0.0, help="... up to this time")
    p.add_argument("--refine", type=int, default=2, help="finer radial mesh for σ(k) (1: none)")
    p.add_argument("--no-spectrum", action="store_true")
    p.add_argument("--predict-only", action="store_true", help="write OUT/prediction.json, stop")
    p.add_argument("--out", default="out/axial_from_steady")
    p.add_argument("--restart", action="store_true")
    p.add_argument("-v", "--verbose", action="count", default=0, help="fem_drum log level")
    p.add_argument("--analyse", action="store_true", help="only fit OUT/modes.csv")
    p.add_argument("--fit-from", type=float, default=100.0)
    p.add_argument("--fit-to", type=float, default=None, help="end of the early fit (default: end)")
    p.add_argument("--late-from", type=float, default=None, help="start of the late fit")
    p.add_argument("--floor", type=float, default=1e-12)
    p.add_argument("--figure", default=None)
    p.add_argument("--figure-modes", type=int, default=4)
    p.add_argument("--figure-tmax", type=float, default=None)
    args = p.parse_args(argv)
    if args.h is None and args.nx is None:
        args.h = 0.5
    if args.analyse:
        analyse(args)
    else:
        run(args)


if __name__ == "__main__":
    main()
