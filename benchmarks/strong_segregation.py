"""Strong segregation, 1D: the transients of issue 15's coverage cases, measured.

Cases (b = 0.9 unless given): a ∈ {0.2, 0.5, 1.0} at R = 4; R ∈ {16, 32, 64} at
a = 0.03; b ∈ {0.5, 0.9, 1.5, 3} at a = 0.5, R = 4.  Each from ψ₀ = 0 and from noise
of half-width 0.05 (seed 1, on a lattice of spacing 0.1, so the same noise on every
mesh) to t = 2·10⁴, adaptive (dt = 0.01 first, the default tolerances), with
``model.formulation = "auto"`` (the entropy form wherever the drive saturates).

Measured per run: the formulation auto chose, steps (rejected), wall time, mass drift
max|∫ψ − ∫ψ₀|/|Ω| (∫ψ the residual's quadrature of tanh w), the free energy at the
start and the end, the accepted steps that raised it beyond Newton's resolution and
the largest such rise relative to the energy's total decrease, the closest approach
to ±1 over the run (log10(1 − |ψ|), from the unknown), the number of domains at the
end (S-rich domains: maximal runs of ψ > 0 reaching 0.5; the single-core steady state
has one) and
where the interfaces (zeros of ψ) are.

The mesh each case needs (``--mesh``): from h = 0.1, halve until the end state from
ψ₀ = 0 changes by less than the tolerance: the same number of domains, interfaces
moved by at most MESH_TOL_X and ψ at the coarse nodes by at most MESH_TOL_PSI.

    python3 benchmarks/strong_segregation.py --mesh --out out/strong      # mesh study
    python3 benchmarks/strong_segregation.py --out out/strong             # the table
    python3 benchmarks/strong_segregation.py --long 1e6 --out out/strong  # a = 0.5, R = 4
    python3 benchmarks/strong_segregation.py --only a0.5 --t-end 100      # quick look

``--long T``: a = 0.5, R = 4 from ψ₀ = 0 and from noise to t = T, the end state
(ψ(0), w(0), w(±R), μ, interface position) in ``long_end_state.csv`` and the whole
profile in ``long_profile_<start>.csv`` (x, ψ, w, μ) for a comparison with the
steady-state solver: :func:`compare_with_steady`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, Time
from fem_drum.timestepping import Simulation, StepFailure


@dataclass(frozen=True)
class Case:
    name: str
    a: float
    R: float
    b: float = 0.9
    h: float = 0.1  # the mesh it needs (found by --mesh; docs/stability.md)


# fmt: off
CASES = [
    Case("a0.2", 0.2, 4.0), Case("a0.5", 0.5, 4.0), Case("a1.0", 1.0, 4.0),
    Case("R16", 0.03, 16.0, h=0.05), Case("R32", 0.03, 32.0, h=0.025),
    Case("R64", 0.03, 64.0, h=0.025),
    Case("b0.5", 0.5, 4.0, 0.5), Case("b1.5", 0.5, 4.0, 1.5), Case("b3", 0.5, 4.0, 3.0),
]
# fmt: on
BY_NAME = {c.name: c for c in CASES}  # b = 0.9 at a = 0.5, R = 4 is "a0.5"
STARTS = ("zero", "noise")
T_END = 2e4
MESH_TOL_X = 0.05  # interfaces may move by this much between h and h/2
MESH_TOL_PSI = 0.05  # and ψ at the coarse mesh's nodes by this much


def scene(case: Case, start: str, t_end: float = T_END, h: float | None = None, **time_kw):
    """The case's scene from ``start`` ("zero": ψ₀ = 0; "noise": half-width 0.05)."""
    if start not in STARTS:
        raise ValueError(f"start {start!r}: use {' or '.join(STARTS)}")
    amplitude = 0.0 if start == "zero" else 0.05
    return Scene(
        domain=Domain(R=case.R, h=h or case.h),
        model=Model(a=case.a, b=case.b, formulation="auto"),
        initial=Initial(mean=0.0, amplitude=amplitude, seed=1, noise_dx=0.1),
        time=Time(**{"dt": 0.01, "t_end": t_end, "adaptive": True, **time_kw}),
    )


def steady_energy(case: Case, h: float | None = None, comm=MPI.COMM_WORLD) -> float:
    """F of the case's steady state on the mesh h (default: the case's), as the time
    stepper evaluates it: the scene started at its radial steady state
    (``initial.start = "radial_steady"``, no noise)."""
    sc = replace(
        scene(case, "zero", h=h),
        initial=Initial(start="radial_steady", mean=0.0, amplitude=0.0),
    )
    sim = Simulation(sc, comm)
    try:
        return float(sim.energy())
    finally:
        sim.close()


def energy_resolution(case: Case, comm=MPI.COMM_WORLD) -> float:
    """What the case's mesh resolves of the free energy: |F_s(h) − F_s(h/2)| for its
    steady state F_s (second order in h, so this is ¾ of F_s(h)'s own error).  A rise
    of F in one step smaller than this is within the spatial error of F, which is all
    the entropy form's discrete energy law promises."""
    return abs(steady_energy(case, case.h, comm) - steady_energy(case, case.h / 2, comm))


def domains(values: np.ndarray, level: float = 0.5) -> int:
    """The number of S-rich domains: maximal runs of ψ > 0 that reach ψ > ``level``
    (the single-core steady state has one, flanked by the G-rich walls; the weak
    early bumps of the linear growth are not counted).  ``values``: ψ or w at the
    sorted nodes (the same signs; w's level is artanh of ψ's)."""
    v = np.asarray(values)
    pos = v > 0
    starts = np.flatnonzero(pos & ~np.concatenate(([False], pos[:-1])))
    ends = np.flatnonzero(pos & ~np.concatenate((pos[1:], [False])))
    return int(sum(np.max(v[a : b + 1]) > level for a, b in zip(starts, ends)))


def interfaces(x: np.ndarray, values: np.ndarray) -> list[float]:
    """The zeros of the piecewise-linear interpolant of ``values`` (nodal, sorted x)."""
    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        v0, v1 = values[i], values[i + 1]
        out.append(float(x[i] + (x[i + 1] - x[i]) * v0 / (v0 - v1)))
    return out


@dataclass
class Result:
    case: str
    start: str
    a: float
    R: float
    b: float
    h: float
    formulation: str
    t: float
    status: str
    steps: int
    rejected: int
    wall: float
    mass_drift: float
    energy_start: float
    energy_end: float
    energy_rises: int  # accepted steps that raised F beyond Newton's resolution
    max_rise_rel: float  # the largest such rise / (F_start − F_end)
    log10_gap: float  # min over the run of log10(1 − |ψ|)
    domains_end: int
    interfaces_end: list = field(default_factory=list)
    w_max: float = math.nan
    w_min: float = math.nan
    mu_mean: float = math.nan
    finite: bool = True


def run(
    case: Case,
    start: str,
    t_end: float = T_END,
    h: float | None = None,
    comm=MPI.COMM_WORLD,
    snapshots=(),
    on_step=None,
    **time_kw,
):
    """Run one case; returns (Result, sim-free end profile dict, snapshots list)."""
    sc = scene(case, start, t_end, h, **time_kw)
    sim = Simulation(sc, comm)  # the forms' JIT compilation is not timed
    t0 = time.perf_counter()
    unknown = sim.formulation.unknown
    status = "ran"
    shots = []
    try:
        for target in sorted(set(snapshots) | {t_end}):
            sim.advance(target, callback=on_step)
            if target in snapshots:
                x, u = sim.gather(unknown)
                shots.append((sim.t, x[:, 0].copy(), u.copy()))
    except StepFailure as exc:
        status = f"stopped: {exc}"
    wall = time.perf_counter() - t0
    hist = sim.history()
    x, u = sim.gather(unknown)
    x = x[:, 0]
    _, mu = sim.gather("mu")
    psi = np.tanh(u) if unknown == "w" else u
    w = u if unknown == "w" else np.arctanh(np.clip(u, -1 + 1e-16, 1 - 1e-16))
    energy = hist["energy"]
    rises = np.diff(energy)
    slack = sim.energy_slack()
    drop = energy[0] - energy[-1]
    big = rises[rises > slack]
    if "log10_gap" in hist:
        gap = float(np.min(hist["log10_gap"]))
    else:
        c = min(1 - hist["psi_max"].max(), 1 + hist["psi_min"].min())
        gap = math.log10(c) if c > 0 else -math.inf
    res = Result(
        case=case.name,
        start=start,
        a=case.a,
        R=case.R,
        b=case.b,
        h=sc.domain.h,
        formulation=sim.formulation.name,
        t=float(sim.t),
        status=status,
        steps=len(hist["t"]) - 1,
        rejected=int(hist["rejected"].sum()),
        wall=wall,
        mass_drift=float(np.max(np.abs(hist["mass"] - hist["mass"][0]))),
        energy_start=float(energy[0]),
        energy_end=float(energy[-1]),
        energy_rises=int(big.size),
        max_rise_rel=float(big.max() / drop) if big.size and drop > 0 else 0.0,
        log10_gap=gap,
        domains_end=domains(psi),
        interfaces_end=interfaces(x, psi),
        w_max=float(w.max()),
        w_min=float(w.min()),
        mu_mean=float(np.mean(mu)),
        finite=bool(np.all(np.isfinite(sim.u.x.array))),
    )
    profile = {"x": x, "psi": psi, "w": w, "mu": mu}
    sim.close()
    return res, profile, shots


def end_state_change(coarse, fine) -> tuple[bool, str]:
    """Whether the end state (Result, profile) changed by less than the mesh tolerance
    between h and h/2: the same number of domains, interfaces within MESH_TOL_X and ψ
    at the coarse nodes within MESH_TOL_PSI.  (Not w in the saturated regions: the step
    controller measures ψ, and there w at t = 2·10⁴ depends on its tolerance.)"""
    (rc, pc), (rf, pf) = coarse, fine
    if rc.domains_end != rf.domains_end or len(rc.interfaces_end) != len(rf.interfaces_end):
        return False, f"domains {rc.domains_end} → {rf.domains_end}"
    dx = max(
        (abs(p - q) for p, q in zip(rc.interfaces_end, rf.interfaces_end)),
        default=0.0,
    )
    dpsi = float(np.max(np.abs(np.interp(pc["x"], pf["x"], pf["psi"]) - pc["psi"])))
    ok = dx <= MESH_TOL_X and dpsi <= MESH_TOL_PSI
    return ok, f"interfaces moved ≤ {dx:.2g}, max |Δψ| = {dpsi:.2g}"


def mesh_study(case: Case, t_end=T_END, h0=0.1, h_min=0.00625, comm=MPI.COMM_WORLD, log=print):
    """Halve h from h0 until the end state from ψ₀ = 0 changes by less than the
    tolerance; returns (h, list of (h, Result, verdict))."""
    h, rows = h0, []
    prev = run(case, "zero", t_end, h, comm)[:2]
    rows.append((h, prev[0], ""))
    log(f"{case.name}: h = {h:g}: {_brief(prev[0])}")
    while h / 2 >= h_min:
        res = run(case, "zero", t_end, h / 2, comm)[:2]
        if res[0].status == "ran" == prev[0].status:
            ok, how = end_state_change(prev, res)
        else:
            ok, how = False, "a run stopped"
        rows.append((h / 2, res[0], how))
        log(f"{case.name}: h = {h / 2:g}: {_brief(res[0])}; {how}")
        if ok:
            return h, rows
        h, prev = h / 2, res
    return math.nan, rows


def _brief(r: Result) -> str:
    return (
        f"{r.status[:60]}, {r.formulation}, {r.steps} steps, {r.wall:.1f} s, "
        f"{r.domains_end} domains at {[round(v, 3) for v in r.interfaces_end]}, "
        f"w ∈ [{r.w_min:.4g}, {r.w_max:.4g}]"
    )


def compare_with_steady(profile_csv, x, psi, w=None) -> dict:
    """Differences between a stored end profile (``long_profile_*.csv``) and a steady
    state (x, ψ[, w]) from another solver, e.g. fem_drum.stability's: max |Δψ|, max |Δw|
    (interpolated onto the stored x) and the shift of the interface (zero of ψ)."""
    data = np.genfromtxt(profile_csv, delimiter=",", names=True)
    order = np.argsort(x)
    x, psi = np.asarray(x)[order], np.asarray(psi)[order]
    out = {"max_dpsi": float(np.max(np.abs(np.interp(data["x"], x, psi) - data["psi"])))}
    if w is not None:
        w = np.asarray(w)[order]
        out["max_dw"] = float(np.max(np.abs(np.interp(data["x"], x, w) - data["w"])))
    mine, theirs = interfaces(data["x"], data["psi"]), interfaces(x, psi)
    if len(mine) == len(theirs):
        out["interface_shift"] = max((abs(p - q) for p, q in zip(mine, theirs)), default=0.0)
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def table(results: list[Result]) -> str:
    head = (
        "| case | start | h | form | steps (rej.) | wall s | mass drift | F start → end | "
        "F rises (max/ΔF) | min log10(1−\\|ψ\\|) | domains | interfaces |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in results:
        mono = "none" if r.energy_rises == 0 else f"{r.energy_rises} ({r.max_rise_rel:.1g})"
        lines.append(
            f"| {r.case} | {r.start} | {r.h:g} | {r.formulation} | {r.steps} ({r.rejected}) | "
            f"{r.wall:.1f} | {r.mass_drift:.1e} | {r.energy_start:.4g} → {r.energy_end:.4g} | "
            f"{mono} | {r.log10_gap:.1f} | {r.domains_end} | "
            f"{', '.join(f'{v:.3f}' for v in r.interfaces_end)} |"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", nargs="*", help="case names")
    p.add_argument("--starts", nargs="*", default=list(STARTS))
    p.add_argument("--t-end", type=float, default=T_END)
    p.add_argument("--h", type=float, default=None, help="override every case's mesh")
    p.add_argument("--mesh", action="store_true", help="the mesh study instead")
    p.add_argument("--long", type=float, default=None, help="a = 0.5, R = 4 to this t")
    p.add_argument("--figure", default=None, help="the coarsening figure (PNG path)")
    p.add_argument("--out", default="out/strong")
    p.add_argument(
        "--scheme",
        default=None,
        help="time.scheme (default: Time's, backward Euler; the cases set no accuracy preset)",
    )
    p.add_argument(
        "--progress", type=int, default=0, help="print t, Δt and wall every N accepted steps"
    )
    args = p.parse_args(argv)
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if comm.rank == 0:
        out.mkdir(parents=True, exist_ok=True)

    def say(msg):
        if comm.rank == 0:
            print(msg, flush=True)

    cases = [BY_NAME[n] for n in args.only] if args.only else CASES
    if args.figure:
        runs = figure(Path(args.figure), args.t_end, comm, log=say)
        if comm.rank == 0:
            rows = [
                {"variant": lab, "t": t, "domains": int(n)} for lab, _, _, c in runs for t, n in c
            ]
            write_csv(out / "coarsening_domains.csv", rows)
            write_csv(out / "coarsening_runs.csv", [_flat(r) for _, r, _, _ in runs])
        return
    if args.mesh:
        rows = []
        for case in cases:
            h, study = mesh_study(case, args.t_end, comm=comm, log=say)
            say(f"{case.name}: needs h = {h:g}")
            for _h, r, how in study:
                rows.append({**_flat(r), "verdict": how, "needs_h": h})
        if comm.rank == 0:
            write_csv(out / "mesh_study.csv", rows)
        return
    if args.long is not None:
        case = BY_NAME["a0.5"]
        rows = []
        for start in args.starts:
            res, prof, _ = run(case, start, args.long, args.h, comm)
            say(_brief(res))
            x = prof["x"]
            i0 = int(np.argmin(np.abs(x)))
            rows.append(
                {
                    **_flat(res),
                    "psi0": prof["psi"][i0],
                    "w0": prof["w"][i0],
                    "w_left": prof["w"][0],
                    "w_right": prof["w"][-1],
                    "mu": float(np.mean(prof["mu"])),
                    "mu_spread": float(np.ptp(prof["mu"])),
                }
            )
            if comm.rank == 0:
                write_csv(
                    out / f"long_profile_{start}.csv",
                    [dict(zip(prof, v)) for v in zip(*prof.values())],
                )
        if comm.rank == 0:
            write_csv(out / "long_end_state.csv", rows)
        return
    time_kw = {"scheme": args.scheme} if args.scheme else {}
    on_step = None
    if args.progress:
        t_wall = time.perf_counter()

        def on_step(sim, rec):
            if len(sim.records) % args.progress == 0:
                say(
                    f"  t = {sim.t:.6g}, dt = {rec.dt:.3g}, steps {len(sim.records) - 1}, "
                    f"wall {time.perf_counter() - t_wall:.0f} s"
                )

    results = []
    for case in cases:
        for start in args.starts:
            res, _, _ = run(case, start, args.t_end, args.h, comm, on_step=on_step, **time_kw)
            say(_brief(res))
            results.append(res)
            if comm.rank == 0:  # after every run: a long sweep keeps what it has
                write_csv(out / "strong_segregation.csv", [_flat(r) for r in results])
                (out / "strong_segregation.md").write_text(table(results) + "\n")
    say(table(results))


def coarsening(
    case: Case, t_end: float, h=None, comm=MPI.COMM_WORLD, shots=80, start="zero", **time_kw
):
    """The multi-domain coarsening from ψ₀ = 0: ψ at ``shots`` log-spaced times and the
    number of domains after every accepted step."""
    counts = []

    def count(sim, rec):
        _, u = sim.gather(sim.formulation.unknown)
        level = float(np.arctanh(0.5)) if sim.formulation.unknown == "w" else 0.5
        counts.append((sim.t, domains(u, level)))

    times = tuple(float(t) for t in np.geomspace(1e-2, t_end, shots))
    res, prof, snaps = run(case, start, t_end, h, comm, snapshots=times, on_step=count, **time_kw)
    return res, prof, snaps, np.array(counts)


def figure(out: Path, t_end: float, comm=MPI.COMM_WORLD, log=print):
    """docs/figures/strong_coarsening.png: ψ(x, t) (space–time, log t), profiles at
    log-spaced times, and the number of domains against t — for the case's mesh and
    tolerances, for h/2 and for tolerances / 4 (the solver-artefact check)."""
    case = BY_NAME["a0.5"]
    base = Time()
    variants = [
        (f"h = {case.h:g}, tol = {base.tol:g}, rtol = {base.rtol:g}", {}),
        (f"h = {case.h / 2:g}", {"h": case.h / 2}),
        ("tol, rtol / 4", {"tol": base.tol / 4, "rtol": base.rtol / 4}),
        ("from noise 0.05", {"start": "noise"}),
    ]
    runs = []
    for label, kw in variants:
        res, prof, snaps, counts = coarsening(case, t_end, comm=comm, **kw)
        log(f"{label}: {_brief(res)}")
        runs.append((label, res, snaps, counts))
    if comm.rank != 0:
        return runs
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label, res, snaps, counts = runs[0]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), constrained_layout=True)
    t = np.array([s[0] for s in snaps])
    x = snaps[0][1]
    psi = np.array([np.tanh(s[2]) if res.formulation == "entropy" else s[2] for s in snaps])
    ax = axes[0]
    mesh = ax.pcolormesh(x, t, psi, cmap="RdBu_r", vmin=-1, vmax=1, shading="nearest")
    ax.set_yscale("log")
    ax.set_xlabel("x")
    ax.set_ylabel("t")
    ax.set_title(f"ψ(x, t), a = {case.a:g}, R = {case.R:g}, b = {case.b:g}, ψ₀ = 0")
    fig.colorbar(mesh, ax=ax, label="ψ")
    ax = axes[1]
    picks = np.unique(np.round(np.linspace(0, len(t) - 1, 7)).astype(int))
    for i, color in zip(picks, plt.cm.viridis(np.linspace(0, 0.9, len(picks)))):
        ax.plot(x, psi[i], color=color, label=f"t = {t[i]:.3g}")
    ax.set_xlabel("x")
    ax.set_ylabel("ψ")
    ax.legend(fontsize=8)
    ax.set_title("profiles at log-spaced times")
    ax = axes[2]
    for (lab, _, _, c), style in zip(runs, ("-", "--", ":", "-.")):
        ax.step(c[:, 0], c[:, 1], style, where="post", label=lab)
    ax.set_xscale("log")
    ax.set_xlabel("t")
    ax.set_ylabel("S-rich domains (runs of ψ > 0 reaching 0.5)")
    ax.legend(fontsize=8)
    ax.set_title("coarsening: ψ₀ = 0 (3 discretisations), noise")
    fig.savefig(out, dpi=110)
    return runs


def _flat(r: Result) -> dict:
    d = asdict(r)
    d["interfaces_end"] = json.dumps([round(v, 4) for v in r.interfaces_end])
    return d


if __name__ == "__main__":
    main()
