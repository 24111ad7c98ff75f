"""The time loop: a scene discretised, stepped by a scheme under a step controller.

:class:`Simulation` composes the pipeline — :class:`~fem_drum.physics.Physics` (the
coefficients, resolved once), :class:`~fem_drum.discretisation.Discretisation` (mesh,
spaces, periodic constraint), a :mod:`formulation <fem_drum.formulations>`, a
:mod:`time scheme <fem_drum.timestepping.schemes>`, the
:class:`~fem_drum.timestepping.controller.StepController` and the
:class:`~fem_drum.solver.NewtonSolver` — and runs it.  A step whose Newton iteration
fails, whose free energy rises beyond the solver's noise or (adaptive) whose error is
too large is rejected — the state is restored — and retried with half the step (BDF2
after a too large error: 0.9 r^(−1/3) of it), down to the scene's ``dt_min``; below
that the run stops with an error that names the time and the last failure, keeping
everything recorded so far.  The energy guard applies where both the formulation and
the scheme have a discrete energy law: backward Euler (and BDF2's backward Euler start
step) with the ψ forms.  BDF2 has none — a rise of F within its time error is no
evidence of a bad step — so there a rise is counted (``scheme_energy_rises``) and
reported once, and the step stands; its error estimate judges it, where adaptive.

A scheme with history (BDF2) keeps the unknown at tₙ₋₁ and Δtₙ₋₁; a rejected or undone
step takes that back too, :meth:`Simulation.relax` steps with backward Euler and
starts the scheme afresh from the steady state, and the checkpoint carries it.

The first component of the state is the formulation's unknown (ψ, or w = artanh ψ for
the entropy form): the state, ψₙ's slot and the checkpoints hold it; everything that
reports ψ — :attr:`Simulation.psi`, :meth:`~Simulation.gather`, the ψ range, the step
controller's increments, the output fields — maps it through
:meth:`Formulation.psi_of <fem_drum.formulations.Formulation.psi_of>` (the identity
for the ψ forms).
"""

from __future__ import annotations

import dataclasses
import time as _time
from dataclasses import asdict, dataclass

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_drum.discretisation import Discretisation
from fem_drum.formulations import make_formulation
from fem_drum.log import get_logger
from fem_drum.physics import Physics
from fem_drum.scene import Scene
from fem_drum.scene.formulation import choose_formulation
from fem_drum.solver import MPCAssembler, NewtonSolver, PlainAssembler, RowScaling
from fem_drum.solver.linear import PetscOptionError
from fem_drum.timestepping.controller import ControllerSettings, StepController
from fem_drum.timestepping.schemes import extrapolation_admissible, make_scheme

log = get_logger("simulation")


def _refuse_nonlinear_options(petsc_options: dict, scheme: str) -> None:
    """With fem-drum's own schemes Newton is fem-drum's (solver.stol, atol, max_it,
    jacobian; it keeps ψ inside (−1, 1) and caps |δw|): a ``ts_*``/``snes_*`` key of the
    scene is refused before the run, naming it; such a command-line option gets a
    warning now rather than only PETSc's unused-option report at the end."""
    from petsc4py import PETSc

    from fem_drum.solver.linear import PREFIX
    from fem_drum.timestepping.petsc_ts import split_options

    keys = list(split_options(petsc_options)[0])  # the scene's TS and SNES keys
    if keys:
        names = ", ".join(f"scene.solver.petsc.{k}" for k in keys)
        raise PetscOptionError(
            f"{names} is not allowed with time.scheme = {scheme!r}: PETSc's TS and SNES "
            'options act with time.scheme = "petsc"; fem-drum\'s own schemes run its '
            "Newton, set by solver.stol, atol, max_it and jacobian"
        )
    ours = {
        k[len(PREFIX) :]: v for k, v in PETSc.Options().getAll().items() if k.startswith(PREFIX)
    }
    given = sorted(split_options(ours)[0])  # the command line's TS and SNES options
    if given:
        log.warning(
            '%s: PETSc\'s TS and SNES options act with time.scheme = "petsc" only; '
            "time.scheme = %r runs fem-drum's Newton (solver.stol, atol, max_it, jacobian)",
            ", ".join(f"-{PREFIX}{k}" for k in given),
            scheme,
        )


# constant shifts of the unknown at most, to restore ∫ψ where it changed by more than
# Newton's tolerance (each is one Newton step on the shift)
MASS_SHIFTS = 4
# the 2D radial steady start: the strip's relaxation stops when no ψ changes by more
STRIP_TOL = 1e-11


class StepFailure(RuntimeError):
    """Newton failed even at the smallest allowed time step."""


@dataclass
class StepRecord:
    t: float
    dt: float
    mass: float
    energy: float
    psi_min: float
    psi_max: float
    newton_its: int
    rejected: int
    wall: float
    err: float = 0.0  # local error estimate of the step (adaptive stepping)
    # min over dofs of log10(1 − |ψ|), from the unknown (formulations whose unknown
    # is not ψ only: there ψ itself rounds to ±1)
    log10_gap: float | None = None

    def row(self) -> dict:
        """The record as a table row (columns that do not apply left out)."""
        return {k: v for k, v in asdict(self).items() if v is not None}


class Simulation:
    """A scene, discretised: call :meth:`advance` to integrate in time."""

    def __init__(
        self,
        scene: Scene,
        comm: MPI.Comm = MPI.COMM_WORLD,
        petsc_options: dict | None = None,
        newton: dict | None = None,
        mesh=None,
        qdeg: int | None = None,
    ):
        if scene.units is not None:
            raise ValueError(
                "Simulation works in the paper's units: pass scene.dimensionless() "
                "(Units.scales() converts results back; fem_drum.runfolder does it for run "
                "folders)"
            )
        self.scene, self.comm = scene, comm
        if petsc_options is None:
            petsc_options = dict(scene.solver.petsc)
        if scene.time.scheme != "petsc":
            _refuse_nonlinear_options(petsc_options, scene.time.scheme)
        newton = dict(scene.solver.newton() if newton is None else newton)
        self.physics = Physics.from_scene(scene.model, scene.domain)
        self.disc = disc = Discretisation(scene.domain, comm, mesh=mesh, qdeg=qdeg)
        self.mesh, self.W, self.u, self.volume = disc.mesh, disc.W, disc.u, disc.volume
        # "auto": the artanh or the entropy form, from the scene (fem_drum.scene.formulation)
        self.formulation_choice = choose_formulation(scene)
        self.formulation = form = make_formulation(self.formulation_choice.name, self.physics)
        form.configure(scene)  # the entropy form: lumped mass where the scene saturates
        self.scheme = make_scheme(scene.time)
        # the unknown's first component one step ago (ψₙ, or wₙ)
        self.psi_n = fem.Function(disc.psi_space, name=f"{form.unknown}_n")
        self.mu_n = fem.Function(disc.mu_space, name="mu_n")
        self.dt = fem.Constant(self.mesh, float(scene.time.dt))
        self.scheme.bind(disc.psi_space, self.mesh)  # a scheme with history: its slots
        if self.scheme.history and form.confined:  # BDF2's extrapolation must keep |ψ| < 1
            self.scheme.guard = self._extrapolation_admissible
        self.forms = self.formulation.forms(disc, self.psi_n, self.mu_n, self.dt, self.scheme)
        self._F = fem.form(self.forms.residual)
        self._J = fem.form(self.forms.jacobian)
        self._E = fem.form(self.forms.energy)
        self._M = fem.form(self.forms.mass)
        if disc.mpc is not None:
            assembler = MPCAssembler(self._F, self._J, self.u, disc.mpc)
        else:
            assembler = PlainAssembler(self._F, self._J, self.u)
        bounded = form.bounded_dofs(disc)
        scaling = form.row_scaling_forms(disc)
        row_scale = None
        if scaling is not None:
            row_scale = RowScaling(assembler, fem.form(scaling[0]), fem.form(scaling[1]))
        self.solver = NewtonSolver(
            assembler,
            comm,
            bounded,
            petsc_options,
            **newton,
            capped=form.capped_dofs(disc),
            cap=form.increment_cap,
            row_scale=row_scale,
            residual_test=form.residual_test,
            refresh_jacobian=form.refresh_jacobian,
        )
        self._mass_fix = None
        if form.mass_correction:
            mass, slope = form.mass_correction_forms(disc)
            self._mass_fix = (fem.form(mass), fem.form(slope))
        self.last_mass_shift = 0.0  # the last constant shift of the unknown (diagnostics)
        self.energy_rises = 0  # accepted steps that raised F (formulations without the law)
        self.scheme_energy_rises = 0  # accepted steps of a scheme without the law that did
        self._mass_solver = None  # (M, KSP) for the initial rate of order-2 schemes
        self.controller = StepController(
            ControllerSettings.from_time(scene.time), global_max=self._global_max
        )
        self.t = 0.0
        self.records: list[StepRecord] = []
        init = scene.initial  # mean + noise: shifted to the exact mean on the mesh
        # (x, w) of the radial steady state the run started from (radial_steady only)
        self.radial_profile: tuple[np.ndarray, np.ndarray] | None = None
        if init.start == "radial_steady":
            self.set_initial_unknown(self._radial_steady_start(mesh is None), mean=init.mean)
        else:
            mean = init.mean if init.function is None and init.amplitude > 0 else None
            self.set_initial(lambda x: init.evaluate(x, scene.domain), mean=mean)

    def _radial_steady_start(self, own_mesh: bool = True):
        """w₀(x) = w_s(x) + noise (``initial.start = "radial_steady"``): the steady radial
        state of the scene, found by :class:`~fem_drum.stability.SteadySolver` in the
        unknown of this run's formulation (ψ or w) on the radial interval with the same
        cells across, on each rank alone (the same 1D problem everywhere: the start
        does not depend on the partition), as a function of x that adds the noise in w.

        In 2D (on the scene's own structured mesh) that state is then relaxed on a strip
        of the same cells, two along (:meth:`_strip_relaxed`): the y-independent steady
        state of the 2D discretisation itself."""
        from fem_drum.scene.formulation import resolved
        from fem_drum.stability.steady import SteadySolver

        scene, init = self.scene, self.scene.initial
        unknown = "w" if self.formulation.unknown == "w" else "psi"
        solver = SteadySolver(resolved(scene, self.formulation.name), MPI.COMM_SELF, unknown)
        try:
            state = solver.steady_state()
            xs, us = solver.gather(state.unknown)
        finally:
            solver.destroy()
        ws = us if unknown == "w" else np.arctanh(us)
        if scene.domain.L is not None and own_mesh:
            xs, ws = self._strip_relaxed(xs, ws)
        self.radial_profile = (xs, ws)
        noisy = init.amplitude > 0

        def w0(x):
            w = np.interp(x[0], xs, ws)
            if noisy:
                w = w + (init.evaluate(x, scene.domain) - init.mean)
            return w

        return w0

    def _strip_relaxed(self, xs: np.ndarray, ws: np.ndarray):
        """(x, w) of the 1D steady state relaxed on a strip of this mesh's cells across
        and two along (no noise, on each rank alone), by growing backward Euler steps.

        The 1D state is not exactly steady on triangles: the entropy form's mobility
        is the exact cell mean of sech² w on intervals and Gauss points on triangles,
        and their quadratures of the nonlinear terms differ.  The difference relaxes at
        grid-scale rates, which an adaptive run would resolve with steps of 1e-7
        (measured at R = 16, h_x = 0.0625); relaxed on the strip it costs a few steps
        of the strip's few unknowns.  A y-independent state on the strip is one on the
        full mesh (the same cells across, the same diagonals)."""
        d = self.scene.domain
        nx, ny = d.cells()
        hy = d.L / ny
        strip = dataclasses.replace(
            self.scene,
            domain=dataclasses.replace(d, L=2 * hy, nx=nx, ny=2),
            initial=dataclasses.replace(self.scene.initial, amplitude=0.0, start="mixture"),
            model=dataclasses.replace(self.scene.model, formulation=self.formulation.name),
        )
        sim = Simulation(strip, MPI.COMM_SELF)
        try:
            sim.set_initial_unknown(lambda x: np.interp(x[0], xs, ws), mean=self.scene.initial.mean)
            change = sim.relax(tol=STRIP_TOL, dt0=1e-6, growth=4.0, max_steps=400)
            x, u = sim.gather(sim.formulation.unknown)
        finally:
            sim.close()
        log.info(
            "radial steady start: relaxed on a strip of %d × 2 cells in %d steps (last "
            "change %.1e)",
            nx,
            len(sim.records) - 1,
            change,
        )
        row = np.isclose(x[:, 1], 0.0)
        order = np.argsort(x[row, 0])
        values = u[row][order]
        if sim.formulation.unknown == "psi":
            values = np.arctanh(values)
        return x[row, 0][order], values

    def set_initial_unknown(self, w0, mean: float):
        """Start from w₀ = artanh ψ₀ given as a function of x (states as saturated as w
        holds), shifted to the exact mean: ψ forms take ψ₀ = tanh w₀ through
        :meth:`set_initial` (its interpolant shifted by a constant in ψ); the entropy
        form takes w₀ + c with the constant c that makes its ∫ tanh(w₀ + c) =
        mean·|Ω| (:meth:`_restore_mass_exactly`; the shift in ψ is then sech² w₀ c,
        nothing in a saturated core)."""
        disc, form = self.disc, self.formulation
        w = fem.Function(disc.psi_space)
        w.interpolate(w0)
        if form.unknown == "psi":
            psi = fem.Function(disc.psi_space)
            psi.x.array[:] = np.tanh(w.x.array)
            self.set_initial(psi, mean=mean)
            return
        self.u.x.array[disc.psi_map] = w.x.array  # the formulation's ∫ψ reads u
        self._restore_mass_exactly(mean * disc.volume)
        w.x.array[:] = self.u.x.array[disc.psi_map]
        self._start_from_unknown(w)

    def _global_max(self, values: np.ndarray) -> np.ndarray:
        out = np.empty_like(values)
        self.comm.Allreduce(values, out, op=MPI.MAX)
        return out

    # ------------------------------------------------------------------ state
    @property
    def psi(self) -> fem.Function:
        """ψ as a function on the collapsed P_k space (a copy of the current state;
        for an unknown other than ψ, ψ of its nodal values, rounded to ±1 where ψ is
        closer to ±1 than doubles resolve)."""
        out = self.disc.psi()
        if self.formulation.unknown != "psi":
            out.x.array[:] = self.formulation.psi_of(out.x.array)
        return out

    @property
    def unknown(self) -> fem.Function:
        """The first component of the unknown (ψ, or w), named after it (a copy)."""
        return self.disc.psi(name=self.formulation.unknown)

    def output_fields(self) -> dict[str, fem.Function]:
        """The fields a run writes, by name: ψ and μ, and the unknown if it is not ψ."""
        out = {"psi": self.psi, "mu": self.mu}
        if self.formulation.unknown != "psi":
            out[self.formulation.unknown] = self.unknown
        return out

    @property
    def mu(self) -> fem.Function:
        return self.disc.mu()

    @property
    def psi_space(self) -> fem.FunctionSpace:
        return self.disc.psi_space

    @property
    def mu_space(self) -> fem.FunctionSpace:
        return self.disc.mu_space

    @property
    def dofs(self) -> int:
        """The global number of unknowns."""
        return self.disc.dofs

    def set_initial(self, f, mean: float | None = None):
        """ψ ← interpolant of f(x) (with ``mean``: shifted so that its mean on the mesh
        is exactly ``mean``, :meth:`Discretisation.interpolate_psi`; the unknown ← its
        nodal values mapped, e.g. w = artanh ψ); μ ← the L² projection of f′(ψ) − ∇²ψ
        (consistent, which the θ-method needs at its first step and Newton likes as a
        guess)."""
        disc, form = self.disc, self.formulation
        psi0 = disc.interpolate_psi(f, mean)
        if form.unknown != "psi":
            psi0.x.array[:] = form.unknown_of(psi0.x.array)  # now the unknown
        self._start_from_unknown(psi0)

    def _start_from_unknown(self, psi0: fem.Function) -> None:
        """The state ← the unknown ``psi0`` (ψ, or w) and the consistent μ₀; history and
        records start afresh."""
        disc, form = self.disc, self.formulation
        grad = form.gradient_psi(psi0) if form.unknown != "psi" else None
        mu0 = disc.project_mu(psi0, form.mu_source(psi0, disc.x), grad_psi=grad)
        disc.set_state(psi0.x.array, mu0.x.array)
        # ψₙ is the interpolant itself (also on slaves of the periodic constraint)
        self.psi_n.x.array[:] = psi0.x.array
        self.mu_n.x.array[:] = self.u.x.array[disc.mu_map]
        self._psi_before = None  # owned ψ values before the last accepted step
        self._start_history()
        self.records = [self._record(0.0, 0, 0, 0.0)]

    def _start_history(self) -> None:
        """Start the scheme and the step controller afresh from the current state (the
        scheme's one-step start; for a second-order scheme the controller is given ψ′
        now, :meth:`rate`, which estimates the start steps)."""
        self.scheme.reset()
        self._psi_before = None
        rate = self.rate() if self.controller.settings.order == 2 else None
        self.controller.start(rate)

    def rate(self) -> np.ndarray:
        """ψ′ of the current state at its owned ψ degrees of freedom: the mass-matrix
        solve of minus the conservation rows of the residual without its time term
        (ψₙ = ψ, the scheme at its start), with the periodic constraint where there is
        one.  It needs the μ that belongs to ψ — the consistent μ₀ at the start."""
        from petsc4py import PETSc

        disc = self.disc
        kept = self.psi_n.x.array.copy()  # ψₙ's slot as it was (at t = 0: the interpolant)
        self._sync_previous()  # the time term vanishes: ψₙ = ψ, backward Euler's form
        self.scheme.reset()
        asm = self.solver.assembler
        if self._mass_solver is None:
            p, m = ufl.TrialFunctions(disc.W)
            q, z = ufl.TestFunctions(disc.W)
            mass = fem.form((p * q + m * z) * disc.dx)
            if disc.mpc is not None:
                import dolfinx_mpc

                A = dolfinx_mpc.assemble_matrix(mass, disc.mpc, bcs=[])
            else:
                from dolfinx.fem import petsc as fpetsc

                A = fpetsc.assemble_matrix(mass)
                A.assemble()
            ksp = PETSc.KSP().create(self.comm)
            ksp.setOperators(A)
            ksp.setType("preonly")
            ksp.getPC().setType("lu")
            ksp.getPC().setFactorSolverType("mumps" if self.comm.size > 1 else "petsc")
            self._mass_solver = (A, ksp)
        A, ksp = self._mass_solver
        rows = asm.residual().copy()
        rows.getArray()[disc.mu_owned] = 0.0  # the μ rows: ψ′ only
        sol = rows.duplicate()
        ksp.solve(rows, sol)
        out = fem.Function(disc.W)
        n = sol.getLocalSize()
        out.x.array[:n] = -sol.getArray(readonly=True)
        out.x.scatter_forward()
        if disc.mpc is not None:
            disc.mpc.backsubstitution(out)
        for vec in (rows, sol):
            vec.destroy()
        self.psi_n.x.array[:] = kept
        return out.x.array[disc.psi_owned].copy()

    def _sync_previous(self):
        """ψₙ, μₙ ← the current state."""
        self.psi_n.x.array[:] = self.u.x.array[self.disc.psi_map]
        self.mu_n.x.array[:] = self.u.x.array[self.disc.mu_map]

    # ------------------------------------------------------------- diagnostics
    def mass(self) -> float:
        """Domain-normalised ∫ψ / |Ω|."""
        return self.comm.allreduce(fem.assemble_scalar(self._M), op=MPI.SUM) / self.volume

    def energy(self) -> float:
        # a list where the formulation integrates parts by different rules
        parts = self._E if isinstance(self._E, list) else [self._E]
        return self.comm.allreduce(sum(fem.assemble_scalar(e) for e in parts), op=MPI.SUM)

    def psi_range(self) -> tuple[float, float]:
        lo, hi = self.disc.psi_range()
        if self.formulation.unknown != "psi":  # ψ is monotone in the unknown
            lo, hi = (float(self.formulation.psi_of(v)) for v in (lo, hi))
        return lo, hi

    def log10_gap(self) -> float:
        """min over the degrees of freedom of log10(1 − |ψ|), from the unknown (all
        ranks): the closest approach to ±1, also where ψ itself rounds to ±1."""
        values = self.u.x.array[self.disc.psi_owned]
        gap = float(np.min(self.formulation.log10_gap(values), initial=np.inf))
        return self.comm.allreduce(gap, op=MPI.MIN)

    def _record(self, dt, its, rejected, wall, energy=None) -> StepRecord:
        lo, hi = self.psi_range()
        energy = self.energy() if energy is None else energy
        rec = StepRecord(self.t, dt, self.mass(), energy, lo, hi, its, rejected, wall)
        if self.formulation.unknown != "psi":
            rec.log10_gap = self.log10_gap()
        return rec

    def closest_approach(self) -> str:
        """Where the current state is closest to ψ = ±1 (for failure messages)."""
        coords, values = self.gather(self.formulation.unknown)
        gaps = self.formulation.log10_gap(values)
        k = int(np.argmin(gaps))
        where = ", ".join(f"{n} = {c:.4g}" for n, c in zip("xy", coords[k]))
        return f"closest to ±1: 1 − |ψ| = {10 ** gaps[k]:.2g} at {where}"

    def energy_slack(self) -> float:
        """Energy changes below |Ω| (1 + max|μ|) stol are below what Newton resolves."""
        return self.volume * (1.0 + self.disc.max_abs("mu")) * self.solver.stol

    # ------------------------------------------------------------------ steps
    def try_step(self, dt: float) -> tuple[bool, int, str]:
        """One step of size dt; on failure the state is restored."""
        saved = self.u.x.array.copy()
        self._saved = saved
        self.dt.value = dt
        self.scheme.prepare(dt)
        mass_before = self._global(self._mass_fix[0])[0] if self._mass_fix else 0.0
        result = self.solver.solve()
        if not result.converged and self.solver.reuse_jacobian:
            # chord Newton can stall where full Newton still converges: try that first
            self.u.x.array[:] = saved
            self.solver.reuse_jacobian = False
            try:
                result = self.solver.solve()
            finally:
                self.solver.reuse_jacobian = True
        if not result.converged:
            self.u.x.array[:] = saved
            return False, result.iterations, result.reason
        if self._mass_fix:
            self._restore_mass(mass_before)
        self.scheme.accepted(self.psi_n.x.array, dt)  # ψₙ's slot still holds tₙ
        self._sync_previous()
        self.t += dt
        return True, result.iterations, result.reason

    def _extrapolation_admissible(self, c: float) -> bool:
        """BDF2's guard: whether ψ* = ψₙ + c(ψₙ − ψₙ₋₁) stays inside [−1, 1] at every
        owned node, on all ranks."""
        owned = self.disc.psi_owned_V
        gaps = (
            self.formulation.log_gaps(f.x.array[owned]) for f in (self.psi_n, self.scheme.u_nm1)
        )
        ok = extrapolation_admissible(*gaps, c)
        return bool(self.comm.allreduce(ok, op=MPI.LAND))

    def _global(self, *forms) -> np.ndarray:
        """The scalar forms, assembled and summed over the ranks in one reduction."""
        local = np.array([fem.assemble_scalar(f) for f in forms], dtype=np.float64)
        out = np.empty_like(local)
        self.comm.Allreduce(local, out, op=MPI.SUM)
        return out

    def _restore_mass(self, target: float) -> None:
        """Shift the unknown by the constant c that restores ∫ψ = target: one Newton
        step on ∫ψ(u₀ + c) = target (c is of the size of Newton's tolerance, so its
        quadratic remainder is far below rounding)."""
        mass, slope = self._global(*self._mass_fix)
        c = (target - mass) / slope if slope > 0 else 0.0
        self.last_mass_shift = c
        if c != 0.0 and np.isfinite(c):
            self.u.x.array[self.disc.psi_map] += c  # owned, ghosts and slaves alike

    def _restore_mass_exactly(self, target: float) -> None:
        """:meth:`_restore_mass` repeated until the shift is at rounding, for changes of
        ∫ψ larger than Newton's tolerance (a PETSc TS step's time error, a start
        shifted to its mean)."""
        for _ in range(MASS_SHIFTS):
            self._restore_mass(target)
            if not abs(self.last_mass_shift) > 1e-15:
                break

    def _energy_rose(self, rise: float, step: float) -> None:
        """A formulation without an exact discrete energy law let F rise: not a
        time-step error (it persists as Δt → 0), so the step stands; say so once."""
        self.energy_rises += 1
        if self.energy_rises == 1:
            log.warning(
                "t = %.6g: the free energy rose by %.2g in a step of %.3g; the %s form's "
                "discrete energy law holds only up to the spatial discretisation error: "
                "refine h where the interfaces are steep (reported once)",
                self.t,
                rise,
                step,
                self.formulation.name,
            )

    def _scheme_energy_rose(self, rise: float, step: float) -> None:
        """A scheme without a discrete energy law (BDF2) let F rise: within its time
        error (the error control, where on, judges the step), so the step stands."""
        self.scheme_energy_rises += 1
        if self.scheme_energy_rises == 1:
            log.info(
                "t = %.6g: the free energy rose by %.2g in a step of %.3g; %s has no "
                "discrete energy law, the step stands (reported once)",
                self.t,
                rise,
                step,
                self.scheme.name,
            )

    def _undo(self, previous_t: float):
        """Return to the state before the last accepted try_step."""
        self.scheme.undo()
        self.u.x.array[:] = self._saved
        self._sync_previous()
        self.t = previous_t

    def advance(self, t_target: float, dt: float | None = None, callback=None):
        """Step from the current time to exactly ``t_target``.

        Fixed steps (``dt`` or the scene's) unless the scene's time stepping is
        adaptive; the step sizes are the controller's.  ``callback(sim, record)`` is
        called after every accepted step.
        """
        ctl = self.controller
        ctl.begin(t_target, dt)
        dt_min = ctl.settings.dt_min
        while ctl.running(self.t):
            step, clipped = ctl.first_try(self.t)
            rejected, reason = 0, ""
            start = _time.perf_counter()
            previous = self._owned_psi()
            while True:
                # the energy law as a guard where the scheme has one (BDF2: only its
                # backward Euler start), asked before the step moves the scheme on
                scheme_law = self.scheme.energy_law
                ok, its, reason = self.try_step(step)
                error_ratio = None
                if ok:  # F may not rise beyond the solver's noise
                    energy = self.energy()
                    rise = energy - self.records[-1].energy
                    if rise > self.energy_slack():
                        if not self.formulation.energy_law:
                            self._energy_rose(rise, step)
                        elif scheme_law:
                            self._undo(previous_t=self.t - step)
                            ok, reason = False, f"free energy rose by {rise:.2g}"
                        else:
                            self._scheme_energy_rose(rise, step)
                if ok and ctl.adaptive:
                    ratio = ctl.error_ratio(self._increment(previous), step)
                    if ctl.reject(ratio, step):
                        self._undo(previous_t=self.t - step)
                        ok, reason = False, f"local error {ctl.last_err:.2g} above tolerance"
                        error_ratio = ratio
                if ok:
                    break
                log.debug("t = %.6g: step %.3g rejected (%s)", self.t, step, reason)
                rejected += 1
                retry = ctl.retry(step, error_ratio)
                if retry is None:
                    raise StepFailure(
                        f"time step rejected at t = {self.t:.6g}: {reason} "
                        f"even with dt = {step:.3g} (time.dt_min = {dt_min:.3g}); "
                        f"{len(self.records)} records kept; {self.closest_approach()}"
                    )
                step = retry
            increment = self._increment(previous)
            record = self._record(step, its, rejected, _time.perf_counter() - start, energy)
            record.err = ctl.step_error()
            self.records.append(record)
            self._psi_before = previous
            # the next step is chosen before the callback sees the state, so that a
            # checkpoint written from the callback holds the Δt the run continues with
            ctl.accepted(increment, step, its, rejected, clipped)
            if callback is not None:
                callback(self, record)
        if ctl.landed(self.t):  # land exactly on the requested time
            self.t = float(t_target)
            self.records[-1].t = self.t
        return self.records[-1]

    def _owned_psi(self) -> np.ndarray:
        """The owned ψ values (a copy): the step controller measures increments of ψ,
        the quantity its tolerance is stated in, whatever the unknown."""
        values = self.disc.owned_psi()
        if self.formulation.unknown != "psi":
            values = self.formulation.psi_of(values)
        return values

    def _increment(self, previous: np.ndarray) -> np.ndarray:
        return self._owned_psi() - previous

    def relax(
        self,
        tol: float = 1e-12,
        dt0: float = 0.1,
        growth: float = 2.0,
        dt_max: float = 1e8,
        max_steps: int = 200,
    ):
        """March to the steady state with growing backward Euler steps.

        Stops when max |ψⁿ⁺¹ − ψⁿ| < tol.  Backward Euler with a very large step is
        Newton's method for the stationary problem with the mass constraint built in.
        """
        step, change = dt0, np.inf
        for _ in range(max_steps):
            before = self._owned_psi()
            self.scheme.reset()  # backward Euler steps, whatever the scheme
            ok, its, reason = self.try_step(step)
            if not ok:
                step *= 0.25
                if step < self.controller.settings.dt_min:
                    raise StepFailure(f"relaxation failed at t = {self.t:.6g}: {reason}")
                continue
            self.records.append(self._record(step, its, 0, 0.0))
            change = np.max(np.abs(self._increment(before)), initial=0.0)
            change = self.comm.allreduce(float(change), op=MPI.MAX)
            if change < tol:
                if self.scheme.history:  # what follows starts from this state
                    self._start_history()
                return change
            step = min(step * growth, dt_max)
        raise StepFailure(f"no steady state within {max_steps} steps (last change {change:.3g})")

    # ------------------------------------------------------------ checkpoints
    def checkpoint_state(self) -> dict:
        """Everything besides the fields that the future of the run depends on: t, the
        step controller's state (:meth:`StepController.state`), the scheme's
        (:meth:`BDF2.state <fem_drum.timestepping.schemes.BDF2.state>`, schemes with
        history only), the step count and the formulation the state is in (what
        ``"auto"`` resolved to: a restart keeps it)."""
        return {
            "t": self.t,
            **self.controller.state(),
            **self.scheme.state(),
            "steps": len(self.records) - 1,
            "formulation": self.formulation.name,
        }

    def checkpoint_fields(self) -> list[fem.Function]:
        """The unknown (ψ, or w), μ and ψ one accepted step ago (ψ itself before the
        first step), named ``psi`` (or ``w``), ``mu``, ``psi_prev`` as
        :meth:`checkpoint_spaces` reads them back; for a scheme with history (BDF2)
        also the unknown at tₙ₋₁ (``psi_nm1`` or ``w_nm1``) and the step controller's
        older increment of ψ or initial rate (``psi_older``, zero where it has none)."""
        fields = [self.unknown, self.mu, self.previous_psi()]
        if self.scheme.history:
            older = fem.Function(self.disc.psi_space, name="psi_older")
            values = self.controller.older_values()
            if values is not None:
                older.x.array[self.disc.psi_owned_V] = values
                older.x.scatter_forward()
            fields += [self.scheme.history_field(self.formulation.unknown), older]
        return fields

    def checkpoint_spaces(self) -> dict[str, fem.FunctionSpace]:
        """The space each checkpointed field is read into, by name."""
        V = self.disc.psi_space
        spaces = {self.formulation.unknown: V, "mu": self.disc.mu_space, "psi_prev": V}
        if self.scheme.history:
            spaces[f"{self.formulation.unknown}_nm1"] = V
            spaces["psi_older"] = V
        return spaces

    def previous_psi(self) -> fem.Function:
        """ψ one accepted step ago (ψ itself before the first step): the very values
        the last step started from, so that the restored increment ψ − ψ_prev is the
        step's own, bit for bit."""
        out = self.psi
        if self.controller.last_increment is not None and self._psi_before is not None:
            out.x.array[self.disc.psi_owned_V] = self._psi_before
            out.x.scatter_forward()
        out.name = "psi_prev"
        return out

    def restore(self, fields: dict[str, fem.Function], state: dict):
        """Continue from a checkpoint: the fields of :meth:`checkpoint_fields` (by name,
        on the spaces of :meth:`checkpoint_spaces`) and :meth:`checkpoint_state`."""
        self.disc.set_state(fields[self.formulation.unknown].x.array, fields["mu"].x.array)
        self._sync_previous()
        self.t = float(state["t"])
        increment = None
        self._psi_before = None
        if state.get("last_step"):
            self._psi_before = fields["psi_prev"].x.array[self.disc.psi_owned_V].copy()
            increment = self._increment(self._psi_before)
        older = None
        if self.scheme.history:
            self.scheme.restore(state, fields[f"{self.formulation.unknown}_nm1"])
            if state.get("older_step") is not None:
                older = fields["psi_older"].x.array[self.disc.psi_owned_V].copy()
        self.controller.restore(state, increment, older)
        self.records = [self._record(0.0, 0, 0, 0.0)]

    # ---------------------------------------------------------------- results
    def profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, ψ) of every ψ degree of freedom, gathered on all ranks, sorted by x:
        :meth:`gather` for 1D scenes."""
        coords, values = self.gather()
        return coords[:, 0], values

    def gather(self, field: str = "psi") -> tuple[np.ndarray, np.ndarray]:
        """Coordinates (n, gdim) and values of every owned ψ (``"psi"``), μ (``"mu"``)
        or unknown (its name, e.g. ``"w"``) degree of freedom, gathered on all ranks
        and sorted by (x, y) — independent of the partition."""
        unknown = self.formulation.unknown
        if field not in ("psi", "mu", unknown):
            raise ValueError(f"field {field!r}: 'psi', 'mu' or {unknown!r}")
        coords, values = self.disc.gather("mu" if field == "mu" else "psi")
        if field == "psi" and unknown != "psi":
            values = self.formulation.psi_of(values)
        return coords, values

    def history(self) -> dict[str, np.ndarray]:
        keys = list(self.records[0].row())
        return {k: np.array([getattr(r, k) for r in self.records]) for k in keys}

    def close(self):
        self.solver.destroy()
        if self._mass_solver is not None:
            for obj in self._mass_solver:
                obj.destroy()
            self._mass_solver = None

    def __new__(cls, *args, **kwargs):
        """With ``time.scheme = "petsc"``: a
        :class:`~fem_drum.timestepping.petsc_ts.TSSimulation`."""
        scene = args[0] if args else kwargs.get("scene")
        if cls is Simulation and getattr(scene.time, "scheme", None) == "petsc":
            from fem_drum.timestepping.petsc_ts import TSSimulation

            cls = TSSimulation
        return super().__new__(cls)
