"""The stability map: fem-drum's FEM solver and the FD reference at the extremes.

Each case is a scene pushed to an edge (rotation, b, composition, mesh, time step,
tolerance, geometry).  :func:`run_fem` and :func:`run_fd` run it and measure what
docs/stability.md reports: the outcome (held, or refused/failed with which message),
the closest approach to ψ = ±1, the mass drift, the largest free-energy rise, Newton
iterations, rejected steps, the smallest Δt and the wall time.  tests/test_extremes.py
asserts on the same measurements.

    python3 benchmarks/extremes.py                 # all cases, markdown table on stdout
    python3 benchmarks/extremes.py --only a0.5 R32 # some cases
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field

import numpy as np
from mpi4py import MPI

from fem_drum.reference import fd
from fem_drum.reference.adapters import fd_setup
from fem_drum.scene import Domain, Initial, Model, Scene, SceneError, Solver, Time
from fem_drum.timestepping import Simulation, StepFailure


@dataclass(frozen=True)
class Case:
    """One extreme: keyword overrides of the base scene, and what it is about."""

    name: str
    about: str
    domain: dict = field(default_factory=dict)
    model: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    time: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    fd: bool = True  # also run the explicit FD reference
    slow: bool = False  # only under `make test-extremes`
    expect: str = "held"  # or "refused" (bad input) / "failed" (stopped with a reason)
    because: str = ""  # regular expression the refusal or failure message must match
    fd_expect: str = "held"

    def scene(self) -> Scene:
        domain = {"R": 4.0, "h": 0.2, **self.domain}
        model = {"a": 0.03, "b": 0.9, **self.model}
        initial = {"amplitude": 0.05, "seed": 1, **self.initial}
        tm = {"dt": 0.01, "t_end": 200.0, "adaptive": True, "dt_max": 50.0, **self.time}
        return Scene(
            domain=Domain(**domain),
            model=Model(**model),
            initial=Initial(**initial),
            time=Time(**tm),
            solver=Solver(**self.solver),
        )


# fmt: off
CASES = [
    # rotation
    Case("a0", "no radial drive, b < 1: the mixture relaxes", model={"a": 0.0}),
    Case("a1e-4", "weak drive", model={"a": 1e-4}),
    Case("a0.1", "strong drive", model={"a": 0.1}),
    # the ψ (artanh) form at and beyond its limits: these pin it ("auto" takes the
    # entropy form below an estimated 1 − |ψ| of 1e-3; fem_drum.scene.formulation)
    Case("a0.2", "saturating drive, h = 0.1", model={"a": 0.2, "formulation": "artanh"},
         domain={"h": 0.1}),
    Case("a0.2h0.05", "saturating drive, h = 0.05",
         model={"a": 0.2, "formulation": "artanh"}, domain={"h": 0.05}),
    Case("a0.2h0.2", "saturating drive, interfaces under-resolved",
         model={"a": 0.2, "formulation": "artanh"},
         expect="failed", because="reached ±1 to double precision"),
    Case("a0.5", "saturation the ψ form cannot carry", model={"a": 0.5, "formulation": "artanh"},
         expect="failed", because="reached ±1 to double precision", fd_expect="failed"),
    Case("a-0.03", "reversed drive: glass-rich centre", model={"a": -0.03}),
    # the quadratic coefficient b
    Case("b0", "no ψ² destabilisation", model={"b": 0.0}),
    Case("b1", "critical b", model={"b": 1.0}),
    Case("b1.5", "spinodal everywhere", model={"b": 1.5}),
    Case("b3", "strong phase separation", model={"b": 3.0}),
    # composition
    Case("mean+0.5", "unequal mixture", initial={"mean": 0.5}),
    Case("mean-0.5", "unequal mixture", initial={"mean": -0.5}),
    Case("mean+0.9", "dilute glass", initial={"mean": 0.9}),
    Case("mean-0.9", "dilute steel", initial={"mean": -0.9}),
    Case("mean+0.99", "1 % glass", initial={"mean": 0.99, "amplitude": 0.005}),
    Case("mean-0.99", "1 % steel", initial={"mean": -0.99, "amplitude": 0.005}),
    Case("amp0.999", "initial values within 1e-3 of ±1", initial={"amplitude": 0.999}),
    Case("pure", "a uniform initial state, no noise", initial={"amplitude": 0.0}),
    Case("pure1", "ψ ≡ 1 (a single species)", initial={"mean": 1.0, "amplitude": 0.0},
         expect="refused", because=r"initial.mean = 1.0 .* must lie in \(-1, 1\)",
         fd_expect="refused"),
    # discretisation
    Case("h0.02", "h far below the interface width", domain={"h": 0.02}, slow=True),
    Case("h2", "h far above the interface width (4 cells)", domain={"h": 2.0}),
    Case("h2P2", "P2, 4 cells", domain={"h": 2.0, "degree": 2}),
    Case("P2", "P2 at h = 0.2", domain={"degree": 2}),
    Case("dt1e-8", "fixed Δt = 1e-8",
         time={"dt": 1e-8, "t_end": 1e-6, "adaptive": False, "dt_min": 1e-12, "dt_max": None}),
    Case("dt1e4", "fixed Δt = 1e4",
         time={"dt": 1e4, "t_end": 1e5, "adaptive": False, "dt_max": None}),
    Case("tol1e-8", "adaptive, tol = 1e-8",
         time={"tol": 1e-8, "rtol": 0.0, "t_end": 20.0, "dt_min": 1e-12}, slow=True),
    Case("tol0.1", "adaptive, tol = 0.1", time={"tol": 0.1, "rtol": 0.1, "dt_max": 1e4}),
    # geometry and long times
    Case("R0.25", "a thin drum", domain={"R": 0.25, "h": 0.025}),
    Case("R32", "a wide drum (a R² = 31)", domain={"R": 32.0, "h": 0.5},
         model={"formulation": "artanh"},
         expect="failed", because="reached ±1 to double precision", fd_expect="failed"),
    Case("t1e6", "1D to t = 1e6", time={"t_end": 1e6, "dt_max": 1e5}, slow=True),
    Case("L2cells", "2D, L = 2 cells", domain={"L": 1.0, "h": 0.5}),
    Case("L4cells", "2D, L = 4 cells, bands cannot fit", domain={"L": 2.0, "h": 0.5}),
    Case("2D-b3", "2D, strong phase separation", domain={"L": 32.0, "h": 0.25},
         model={"b": 3.0}, slow=True),
    # 0.999 itself is refused in 2D since issue 17: the shift of ψ₀ to the exact mean
    # (of the size of amplitude/√(lattice points)) would push it out of (−1, 1)
    Case("2D-amp0.98", "2D, initial values within 2e-2 of ±1", domain={"L": 32.0, "h": 0.25},
         initial={"amplitude": 0.98}, slow=True),
    Case("2D-amp0.999", "2D, noise 0.999: refused, the exact mean would leave (−1, 1)",
         domain={"L": 32.0, "h": 0.25}, initial={"amplitude": 0.999}, slow=True,
         expect="refused", because="initial.amplitude is not allowed"),
    Case("2D-dt1e4", "2D, fixed Δt = 1e4", domain={"L": 32.0, "h": 0.5},
         time={"dt": 1e4, "t_end": 1e5, "adaptive": False, "dt_max": None}, slow=True),
]
# fmt: on
BY_NAME = {c.name: c for c in CASES}
FD_STEPS = 200_000


@dataclass
class Outcome:
    """What a solver did with a case."""

    status: str  # "held", "refused" (bad input, before any work), "failed" (stopped)
    message: str = ""
    closest: float = math.nan  # min over the run of 1 − |ψ|
    mass_drift: float = math.nan  # max |∫ψ − ∫ψ₀| / |Ω|
    energy_rise: float = math.nan  # max F(tⁿ⁺¹) − F(tⁿ) (≤ 0 up to solver noise)
    energy_slack: float = math.nan  # the solver-noise bound the rise is held to
    newton_max: int = 0
    rejected: int = 0
    steps: int = 0
    dt_min: float = math.nan
    wall: float = 0.0
    t: float = 0.0  # time reached
    finite: bool = True
    dts: np.ndarray | None = None  # the accepted steps
    psi: np.ndarray | None = None
    x: np.ndarray | None = None


def run_fem(case: Case, comm=MPI.COMM_WORLD) -> Outcome:
    start = time.perf_counter()
    try:
        scene = case.scene()
    except SceneError as exc:
        return Outcome("refused", str(exc))
    try:  # what only the discretised scene can tell (ψ₀ shifted to the exact mean)
        sim = Simulation(scene, comm)
    except SceneError as exc:
        return Outcome("refused", str(exc))
    status, message = "held", ""
    try:
        sim.advance(scene.time.t_end)
    except StepFailure as exc:
        status, message = "failed", str(exc)
    h = sim.history()
    x, psi = sim.gather()
    volume = sim.volume
    rise = np.diff(h["energy"])
    out = Outcome(
        status,
        message,
        closest=float(min(1 - h["psi_max"].max(), 1 + h["psi_min"].min())),
        mass_drift=float(np.max(np.abs(h["mass"] - h["mass"][0])) / volume),
        energy_rise=float(rise.max()) if rise.size else 0.0,
        energy_slack=sim.energy_slack(),
        newton_max=int(h["newton_its"].max()),
        rejected=int(h["rejected"].sum()),
        steps=len(h["t"]) - 1,
        dt_min=float(h["dt"][1:].min()) if len(h["t"]) > 1 else math.nan,
        wall=time.perf_counter() - start,
        t=float(sim.t),
        finite=bool(np.all(np.isfinite(sim.u.x.array))),
        dts=h["dt"][1:],
        psi=psi,
        x=x,
    )
    sim.close()
    return out


def run_fd(case: Case) -> Outcome:
    """The explicit FD reference on the same case (1D or 2D), at 0.9 × its stability limit
    (it has no implicit steps to offer), to the case's end time, 5 time units or
    FD_STEPS steps, whichever comes first (Δt ≲ Δx⁴/8: at Δx = 0.025 the limit is
    5e-8)."""
    start = time.perf_counter()
    try:
        scene = case.scene()
    except SceneError as exc:
        return Outcome("refused", str(exc))
    setup = fd_setup(scene)  # the scene's grid, parameters and initial state
    psi0, limit = setup.psi0, setup.stability_limit()
    if setup.y is None:
        xc = setup.x
    else:  # cell centres of an nx × ny grid, periodic in y
        X, Y = np.meshgrid(setup.x, setup.y, indexing="ij")
        xc = np.column_stack([X.ravel(), Y.ravel()])
    t_end = min(scene.time.t_end, 5.0, FD_STEPS * 0.9 * limit)
    try:
        (psi,) = setup.simulate([t_end])
        psi = psi.ravel()
    except (FloatingPointError, fd.UnstableStepError) as exc:
        return Outcome("failed", str(exc), wall=time.perf_counter() - start)
    mass_drift = abs(psi.mean() - psi0.mean())
    return Outcome(
        "held",
        closest=float(1 - np.abs(psi).max()),
        mass_drift=float(mass_drift),
        steps=math.ceil(t_end / (0.9 * limit)),
        dt_min=0.9 * limit,
        wall=time.perf_counter() - start,
        t=t_end,
        finite=bool(np.all(np.isfinite(psi))),
        psi=psi,
        x=xc,
    )


def row(case: Case, fem: Outcome, ref: Outcome | None) -> str:
    def g(v, fmt=".1e"):
        return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    what = fem.status if fem.status == "held" else f"{fem.status}: {fem.message[:90]}"
    fd_what = "–" if ref is None else (ref.status if ref.status == "held" else ref.message[:60])
    return (
        f"| {case.name} | {case.about} | {what} | {g(fem.closest)} | {g(fem.mass_drift)} | "
        f"{fem.newton_max} | {fem.rejected} | {g(fem.dt_min)} | {fem.steps} | "
        f"{g(fem.wall, '.1f')} | {fd_what} |"
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="case names")
    args = parser.parse_args(argv)
    cases = [BY_NAME[n] for n in args.only] if args.only else CASES
    comm = MPI.COMM_WORLD
    if comm.rank == 0:
        print(
            "| case | about | FEM | min 1−|ψ| | mass drift | Newton max | rejected | min Δt "
            "| steps | wall s | FD reference |"
        )
        print("|---" * 11 + "|")
    for case in cases:
        fem = run_fem(case, comm)
        ref = run_fd(case) if case.fd and comm.rank == 0 else None
        if comm.rank == 0:
            print(row(case, fem, ref), flush=True)


if __name__ == "__main__":
    main()
