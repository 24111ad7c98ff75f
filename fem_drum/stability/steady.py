"""The steady radial state ψ_s of a scene, found directly by Newton's method.

The zero-current problem (27)–(28): ψ_s(x) on the drum's radial interval with

    f′(ψ_s; x) − ψ_s″ = μ_s (a constant),   ψ_s′ = 0 at the walls,   ⟨ψ_s⟩ = mean,

solved on the P_k finite-element form ∫ f′(ψ) w + ψ′w′ − μ_s ∫ w = 0 bordered by the
mass constraint, with μ_s as the extra (global) unknown — the discrete problem is the
one the time stepper relaxes to.  (Eq. 27 of the paper writes the same equation with
C = −μ_s.)  Where Newton fails from the guess, the drive is ramped up from 0
(continuation); where ψ_s is radially unstable, :meth:`SteadySolver.relax_from` follows
the dynamics off it to a stable steady state.

In the entropy variable (``unknown = "w"``: the scene's ``model.formulation =
"entropy"``, or asked for) the unknown is w_s = artanh ψ_s, so that saturated states
(1 − |ψ_s| far below 1e-16: w_s = 39 at a = 0.03, R = 32) stay representable.  The
residual is the entropy formulation's steady constitutive equation with its own helpers
(:mod:`fem_drum.formulations.entropy`: sech² w without overflow, its exact cell mean for
1D P1, tanh with a finite derivative for any w),

    ∫ (w − s(tanh w, x) − μ_s) z + ∫ sech² w ∇w·∇z = 0,   ∫ tanh w = mean |Ω|,

the steady equations of the entropy time stepper, with its constraint (∫ tanh w by the
residual's Gauss rule).  Where that solve fails (Newton and continuation), for 1D P1 the
constraint integrates tanh w exactly on each cell instead
(:func:`~fem_drum.formulations.entropy.cell_mean_tanh`; ``self.constraint`` says which):
where w jumps by hundreds within a cell every Gauss point of the cell holding the zero
of w can see tanh w = ±1 to rounding, that ∫ is then a step function of the nodal
values and its row −∫ sech² w φ_j vanishes (the bordered matrix was singular at a = 1,
R = 32); the exact cell mean moves smoothly with the nodal values.  Both select members
of the same one-parameter family of steady states (one per mean), whose means differ by
the Gauss rule's error (:meth:`SteadySolver.mean_of` measures a state's mean as the
constraint in use does).  Newton caps |δw| at
:data:`~fem_drum.formulations.entropy.W_INCREMENT_CAP` per iteration (nodes that stay
beyond |w| = :data:`W_SATURATED` through a step exempt) and judges
convergence on the increments, relative to max(1, max |w|), or at the rounding floor
(:data:`STALL_TOL`, the ``stall_tol`` of :class:`~fem_drum.solver.newton.NewtonSolver`).
No row of this system degenerates: in a saturated core the w rows are w − s − μ_s = 0
(the mass matrix), and only the constraint row's entries fall to 0 there, which MUMPS
pivots over (condition estimates and Newton histories: benchmarks/steady_conditioning.py,
docs/stability.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.discretisation import build_mesh, quadrature_degree
from fem_drum.formulations.entropy import (
    W_INCREMENT_CAP,
    EntropyFormulation,
    sech2,
    vertex_rule,
)
from fem_drum.physics import Physics
from fem_drum.scene import Domain, Scene
from fem_drum.scene.formulation import choose_formulation, time_stepper_lumps
from fem_drum.solver import NewtonSolver

# MUMPS for the saddle-point systems (bordered Newton matrix, A − τB): zero diagonal
# blocks need pivoting, which PETSc's own LU does not do.  Ordering by QAMD (ICNTL(7) =
# 6), which detects quasi-dense rows: the bordered matrix has one (μ_s's column and the
# constraint row), and the automatic choice here (PORD) took 3.6 s, 17 s and > 12 min
# for its analysis on 40 960, 81 920 and 163 840 cells, QAMD 0.03, 0.16 and 0.29 s
# (a tridiagonal arrow matrix, measured).  Under QAMD, MUMPS once estimated too little
# workspace (INFOG(1) = −9, the flat start at R = 16, a = 1/512 on 5120 cells, short by
# 246 entries): ICNTL(14) = 100 lets it use 100 % more than its estimate (default 20 %)
# (tests/test_steady_entropy.py::test_the_bordered_factorisation_has_the_workspace_it_needs)
DIRECT = {
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_solver_type": "mumps",
    "mat_mumps_icntl_7": 6,
    "mat_mumps_icntl_14": 100,
}


# the contrast at which the entropy variable's fallback ramps the drive before b (< 1:
# one branch from the flat start)
B_RAMP = 0.9
# Newton in w also stops, converged, when full steps below this (in w relative, as
# stol; in ψ = tanh w absolute) no longer reduce the residual: the increments of the
# nodes at a saturated core's edge stall at the rounding floor (R = 32, a = 0.3 on
# 81 920 cells: 1e-7 … 3e-6 in w, 1e-8 relative to max |w| = 385, and ≤ 1.1e-10 in ψ,
# with ‖F‖ at 1e-12, measured)
STALL_TOL = 1e-7
# the cap on |δw| skips the nodes that stay in a saturated core through the step (|w|
# above this before and after it, one sign): tanh w is ±1 to rounding there (1 − tanh 20
# = 8.5e-18), their rows are linear (w − s(±1, x) − μ_s with the mass matrix) and
# Newton's step is exact.  The state interpolated onto a halved mesh is off by
# hundreds there (the consistent mass makes the core's w oscillate next to a contact);
# capped, those nodes held every step to 2/4000 of Newton's (R = 64, a = 1, 163 840
# cells from 81 920: no convergence in 740 iterations; 164 with this, measured)
W_SATURATED = 20.0


class SteadyStateError(RuntimeError):
    """Newton (with continuation in the drive) found no steady radial state."""


def radial_domain(domain: Domain) -> Domain:
    """The scene's radial interval as a 1D domain: same R, cells across and degree."""
    if domain.dim == 1:
        return domain
    nx = domain.cells()[0]
    return dataclasses.replace(domain, L=None, ny=None, nx=nx, mesh_file=None, cell="triangle")


@dataclass
class SteadyState:
    """ψ_s (a P_k function on the radial mesh), its chemical potential μ_s = −C and
    the Newton iterations used; ``unknown``: the function Newton solved for (ψ_s
    itself, or w_s = artanh ψ_s in the entropy variable, where ψ_s holds tanh w_s at
    the nodes, rounded to ±1 beyond double precision)."""

    psi: fem.Function
    mu: float
    mean: float
    iterations: int
    unknown: fem.Function | None = None

    def __post_init__(self):
        if self.unknown is None:
            self.unknown = self.psi


class SteadySolver:
    """The steady radial state of a scene: Newton on (27)–(28) with the bordered mass
    constraint, continuation in the drive, and dμ_s/d(mean).

    The radial interval, the Lagrange degree and the mesh come from the scene's domain
    (2D scenes: its cells across), q, f′ and the mobility from :class:`Physics` — the
    same objects the time stepper uses.  ``a``, ``b`` and ``c`` are ``fem.Constant``\\ s,
    so :meth:`set_parameters` moves through a phase diagram without recompiling.

    ``lumped`` (entropy variable, P1): integrate the terms without derivatives, w − s −
    μ_s and the constraint's ∫ tanh w, by the vertex rule, as the 2D time stepper does
    on triangles where the scene saturates; the default (None) follows that stepper
    (:func:`~fem_drum.scene.formulation.time_stepper_lumps`), so that the state is the
    run's own y-independent steady state (measured: the 2D strip's state to 4e-14 in w
    at R = 16, h = 0.5, where the consistent one differs by 1.24).
    """

    def __init__(
        self,
        scene: Scene,
        comm: MPI.Comm = MPI.COMM_WORLD,
        unknown: str | None = None,
        increment_cap: float = W_INCREMENT_CAP,
        lumped: bool | None = None,
    ):
        self.scene = scene.dimensionless()
        # the largest |δw| per Newton iteration (entropy variable): the time stepper's
        # by default; a walk in the drive on a fine mesh takes a larger one
        # (benchmarks/steady_walk.py: nodes next to a jump of w move by ~90 per step)
        self._increment_cap = float(increment_cap)
        self.comm = comm
        self.domain = radial_domain(self.scene.domain)
        self.mesh = build_mesh(self.domain, comm)
        model = self.scene.model
        self.c_follows_a = model.c is None
        base = Physics.from_scene(model, self.domain)
        self.physics, self._constants = base.with_constants(self.mesh, ("a", "b", "c"))
        self.mean = float(self.scene.initial.mean)
        deg = self.domain.degree
        self.qdeg = quadrature_degree(deg)
        self.dx = ufl.Measure("dx", domain=self.mesh, metadata={"quadrature_degree": self.qdeg})
        self.V = fem.functionspace(self.mesh, ("Lagrange", deg))
        self.x = ufl.SpatialCoordinate(self.mesh)[0]
        # the unknown: "w" = artanh ψ for the entropy formulation (or when asked), else ψ;
        # "auto" is resolved by the time stepper's rule (fem_drum.scene.formulation)
        if unknown is None:
            chosen = choose_formulation(self.scene).name
            unknown = "w" if chosen == EntropyFormulation.name else "psi"
        if unknown not in ("psi", "w"):
            raise ValueError(f"unknown = {unknown!r}: 'psi' or 'w'")
        self.unknown = unknown
        self.entropy = unknown == "w"
        self.psi = fem.Function(self.V, name="psi_s")
        # the function Newton solves for: ψ_s itself, or w_s (ψ_s then its nodal tanh)
        self.u = fem.Function(self.V, name="w_s") if self.entropy else self.psi
        self.formulation = EntropyFormulation(self.physics) if self.entropy else None
        # the mass matrix of the terms without derivatives: lumped where the scene's own
        # time stepper lumps it (2D P1 triangles, a saturating scene), so that the
        # radial state and its pencil are those of the run's discretisation
        if lumped is None:
            lumped = self.entropy and time_stepper_lumps(self.scene)
        if lumped and not (self.entropy and deg == 1):
            raise ValueError("lumped = True needs the entropy variable (unknown 'w') and P1")
        self.lumped = bool(lumped)
        self.dxm = vertex_rule(self.mesh) if self.lumped else self.dx
        self.mu = 0.0
        self.volume = comm.allreduce(
            fem.assemble_scalar(fem.form(fem.Constant(self.mesh, 1.0) * self.dx)), op=MPI.SUM
        )
        self._steady_forms()
        self._newton = None
        self.state: SteadyState | None = None

    @property
    def increment_cap(self) -> float:
        """The largest |δw| per Newton iteration (entropy variable)."""
        return self._increment_cap

    @increment_cap.setter
    def increment_cap(self, cap: float) -> None:
        self._increment_cap = float(cap)
        if self._newton is not None:
            self._newton.cap = self._increment_cap

    # ---------------------------------------------------------------- parameters
    def parameters(self) -> dict:
        return {n: float(c.value) for n, c in self._constants.items()}

    def set_parameters(self, a: float | None = None, b: float | None = None, c=None):
        """Change the drive ``a``, the contrast ``b`` and ``c`` (which follows ``a``
        unless the scene gives ``c``); the steady state must be recomputed after."""
        if a is not None:
            self._constants["a"].value = a
            if self.c_follows_a and c is None:
                self._constants["c"].value = a
        if b is not None:
            self._constants["b"].value = b
        if c is not None:
            self._constants["c"].value = c
        self.state = None

    # ------------------------------------------------------------- steady state
    def _steady_forms(self):
        if self.entropy:
            return self._steady_forms_w()
        w = ufl.TestFunction(self.V)
        psi, x, dx = self.psi, self.x, self.dx
        F = (self.physics.fprime(psi, x) * w + ufl.inner(ufl.grad(psi), ufl.grad(w))) * dx
        self._F = [fem.form(F)]
        self._J = [fem.form(ufl.derivative(F, psi, ufl.TrialFunction(self.V)))]
        self._mass = fem.form(psi * dx)
        self._ones = fpetsc.assemble_vector(fem.form(w * dx))
        self._ones.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        self._dmass = None  # the constraint row is the μ column (∫ψ is linear)

    def _per_rule(self, integrals: list) -> list:
        """The integrals [Gauss rule, zeroth-order rule] as the forms to assemble: two
        where the mass is lumped (one form per quadrature rule), else their sum."""
        return integrals if self.lumped else [sum(integrals[1:], integrals[0])]

    def _steady_forms_w(self):
        """The steady equations in w (the entropy formulation's constitutive equation
        with ∇μ = 0) and the constraint ∫ tanh w (exact cell means for 1D P1), whose
        row, its derivative, changes with the state."""
        z = ufl.TestFunction(self.V)
        w, x, dx, dxm, form = self.u, self.x, self.dx, self.dxm, self.formulation
        # one form per quadrature rule (DOLFINx 0.9: fem_drum.solver.assembly)
        Fs = self._per_rule(
            [ufl.inner(form.gradient_psi(w), ufl.grad(z)) * dx, form.mu_source(w, x) * z * dxm]
        )
        self._F = [fem.form(F) for F in Fs]
        self._J = [fem.form(ufl.derivative(F, w, ufl.TrialFunction(self.V))) for F in Fs]
        # two constraints: the time stepper's (∫ tanh w by the residual's Gauss rule, or
        # the vertex rule where lumped; the default) and the exact cell means (1D P1),
        # taken where the first fails
        self._constraints = {"gauss": (fem.form(ufl.tanh(w) * dxm), fem.form(sech2(w) * z * dxm))}
        psi = form.psi_cell_mean(w)
        if form._use_cell_mean(w):
            self._constraints["exact"] = (
                fem.form(psi * dx),
                fem.form(ufl.derivative(psi * dx, w, z)),
            )
        self.constraint = "gauss"
        self._mass, self._dmass = self._constraints["gauss"]
        self._ones = fpetsc.assemble_vector(fem.form(z * dx))
        self._ones.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def steady_state(
        self,
        mean: float | None = None,
        guess=None,
        stol: float = 1e-11,
        max_it: int | None = None,
        guess_unknown=None,
    ) -> SteadyState:
        """Newton on (27)–(28) with ⟨ψ_s⟩ = ``mean`` (default: the scene's).

        ``guess``: a function f(x) -> ψ or an array of ψ dof values (default: the
        current ψ_s if the parameters did not change, else ψ = mean);
        ``guess_unknown``: an array of dof values of the unknown instead (w in the
        entropy variable, where ψ may round to ±1).  When Newton fails, the drive
        (a, c) is ramped up from 0 with halving continuation steps.  ``max_it``
        (default 40; in w 1000 from the guess — each iteration moves w by at most the
        cap, and w_s(0) reaches 300 at a = 1, R = 16 — and 200 per continuation step)
        bounds each Newton solve.
        """
        mean = self.mean if mean is None else float(mean)
        if not -1 < mean < 1:
            raise ValueError(f"mean = {mean} must lie in (-1, 1)")
        if max_it is None:
            max_it = 1000 if self.entropy else 40
        if guess_unknown is not None:
            self._set_unknown(guess_unknown)
        elif guess is not None:
            self._set_psi(guess)
        elif self.state is None or self.state.mean != mean:
            self._reset(mean)
        start = self.u.x.array.copy(), self.mu
        try:
            result = self._solve_from(start, mean, stol, max_it)
        except SteadyStateError:
            if getattr(self, "constraint", None) != "gauss" or "exact" not in self._constraints:
                raise
            # where w jumps by hundreds within a cell the Gauss rule's ∫ tanh w is a step
            # function of the nodal values (its row vanishes): the exact cell means
            self.constraint = "exact"
            self._mass, self._dmass = self._constraints["exact"]
            result = self._solve_from(start, mean, stol, max_it)
        its = result.iterations
        self._sync_psi()
        self.state = SteadyState(self.psi, self.mu, mean, its, unknown=self.u)
        self.last_result = result
        return self.state

    def mean_of(self, values: np.ndarray) -> float:
        """⟨ψ⟩ of the unknown with the dof ``values`` (this rank's, in the layout of
        ``self.u``) as the constraint in use measures it (in w: the Gauss rule, as the
        time stepper, or the exact cell means of tanh w where that failed; the two
        differ by the rule's error, 1e-6 relative at a = 0.5, R = 4, h = 0.1)."""
        saved = self.u.x.array.copy()
        self.u.x.array[:] = values
        self.u.x.scatter_forward()
        mass = self.comm.allreduce(fem.assemble_scalar(self._mass), op=MPI.SUM)
        self.u.x.array[:] = saved
        return mass / self.volume

    def _solve_from(self, start, mean, stol, max_it):
        self.u.x.array[:], self.mu = start
        self.u.x.scatter_forward()
        result = self._newton_solve(mean, stol, max_it)
        if not result.converged:
            self.u.x.array[:], self.mu = start
            result = self._continuation(mean, stol, min(max_it, 200) if self.entropy else max_it)
        return result

    def _reset(self, mean: float):
        """The flat start: ψ = mean (w = artanh mean)."""
        if self.entropy:
            self._set_unknown(np.full(self.u.x.array.size, np.arctanh(mean)))
        else:
            self._set_psi(np.full(self.psi.x.array.size, mean))

    def _set_unknown(self, values):
        values = np.asarray(values, dtype=float)
        if not self.entropy:
            return self._set_psi(values)
        if not np.all(np.isfinite(values)):
            raise ValueError("the initial guess of w_s must be finite")
        self.u.x.array[:] = values
        self.u.x.scatter_forward()

    def _sync_psi(self):
        """ψ_s ← tanh w_s at the nodes (entropy variable; ψ_s is the unknown otherwise)."""
        if self.entropy:
            self.psi.x.array[:] = np.tanh(self.u.x.array)

    def _set_psi(self, guess):
        if callable(guess):
            self.psi.interpolate(guess)
        else:
            self.psi.x.array[:] = np.asarray(guess, dtype=float)
        if np.any(np.abs(self.psi.x.array) >= 1):
            raise ValueError("the initial guess of ψ_s must lie strictly inside (-1, 1)")
        self.psi.x.scatter_forward()
        if self.entropy:
            self.u.x.array[:] = np.arctanh(self.psi.x.array)

    def _newton_solve(self, mean, stol, max_it):
        if self._newton is None:
            asm = BorderedAssembler(self)
            n_owned = self.V.dofmap.index_map.size_local
            if self.entropy:  # no ±1 bound; |δw| capped, convergence on the increments
                self._newton = NewtonSolver(
                    asm,
                    self.comm,
                    np.empty(0, np.int64),
                    DIRECT,
                    stol=stol,
                    atol=0.0,
                    max_it=max_it,
                    jacobian="every_iteration",
                    capped=np.arange(n_owned),
                    cap=self._increment_cap,
                    residual_test=False,
                    relative_stol=True,
                    stall_tol=STALL_TOL,
                    cap_exempt=W_SATURATED,
                )
            else:
                self._newton = NewtonSolver(
                    asm,
                    self.comm,
                    np.arange(n_owned),
                    DIRECT,
                    stol=stol,
                    atol=1e-14,
                    max_it=max_it,
                    jacobian="every_iteration",
                )
        self._newton.assembler.mean = mean
        self._newton.stol, self._newton.max_it = stol, max_it
        return self._newton.solve()

    def _continuation(self, mean, stol, max_it):
        """Ramp the drive a (and c, d, e through a, c only) from 0 to its value.  In the
        entropy variable, if that fails at a contrast b > 1 (a branch that folds: b > 1
        separates phases even without drive), the drive is ramped at b = 0.9 and then b
        from 0.9 to its value."""
        target = self.parameters()
        self._reset(mean)
        s, result = self._ramp(mean, stol, max_it, lambda t: self._scale_drive(target, t))
        if (s < 1.0 or not result.converged) and self.entropy and target["b"] > B_RAMP:
            self._constants["b"].value = B_RAMP
            self._reset(mean)
            s, result = self._ramp(mean, stol, max_it, lambda t: self._scale_drive(target, t))
            if s == 1.0 and result.converged:

                def contrast(t):
                    self._constants["b"].value = B_RAMP + t * (target["b"] - B_RAMP)

                s, result = self._ramp(mean, stol, max_it, contrast, start=0.0)
            self._constants["b"].value = target["b"]
        self._constants["a"].value, self._constants["c"].value = target["a"], target["c"]
        if result is None or not result.converged or s < 1.0:
            p = self.parameters()
            hint = (
                ""
                if self.entropy
                else "; a state that saturates beyond double precision in ψ is carried by "
                'the entropy variable: model.formulation = "entropy" (unknown w = artanh ψ)'
            )
            raise SteadyStateError(
                f"no steady radial state found for a = {p['a']:g}, b = {p['b']:g}, "
                f"c = {p['c']:g}, mean = {mean:g} (continuation in the drive stopped at "
                f"{s:.3g} of it: {result.reason if result else 'no step'}){hint}"
            )
        return result

    def _scale_drive(self, target, t):
        self._constants["a"].value = t * target["a"]
        self._constants["c"].value = t * target["c"]

    def _ramp(self, mean, stol, max_it, path, start=0.0):
        """Newton along path(t), t from ``start`` to 1, each step from the secant
        prediction through the last two states (the last state after the first step):
        steps double on success (up to 0.5) and halve on failure (down to 1e-4).
        Returns (the t reached, the last Newton result).  (In a saturated core w grows
        about linearly with the drive, w ≈ s(±1, x) − C: the secant predicts it where
        Newton, capped at |δw| ≤ 2 per iteration, would need |Δw|/2 iterations — 160
        per quarter of the drive at a = 1, R = 32.)"""
        s, ds, result = start, 0.25, None
        previous = None  # (t, u, μ) of the state before the last
        while s < 1.0:
            trial = min(1.0, s + ds)
            saved = self.u.x.array.copy(), self.mu
            if previous is not None:
                f = (trial - s) / (s - previous[0])
                self.u.x.array[:] = saved[0] + f * (saved[0] - previous[1])
                self.mu = saved[1] + f * (saved[1] - previous[2])
                self.u.x.scatter_forward()
            path(trial)
            result = self._newton_solve(mean, stol, max_it)
            if result.converged:
                previous = (s, *saved)
                s, ds = trial, min(2 * ds, 0.5)
                continue
            self.u.x.array[:], self.mu = saved
            self.u.x.scatter_forward()
            ds /= 2
            if ds < 1e-4:
                break
        return s, result

    def mu_slope(self) -> float:
        """dμ_s/d(mean) at the current steady state: one solve with the bordered
        Jacobian (exact for the discrete problem, regular even where f″ − ∂²ₓ is
        singular)."""
        self._require_state()
        asm = self._newton.assembler
        asm.jacobian()
        rhs = asm.A.createVecRight()
        rhs.set(0.0)
        if asm.owns_mu:
            rhs.setValue(asm.mu_row, -self.volume)
        rhs.assemble()
        sol = asm.A.createVecRight()
        self._newton.ksp.solve(rhs, sol)
        value = sol.getArray()[-1] if asm.owns_mu else None
        value = self.comm.bcast(value, root=asm.mu_rank)
        rhs.destroy()
        sol.destroy()
        return float(value)

    def _require_state(self):
        if self.state is None:
            self.steady_state()

    # ------------------------------------------------------------- the dynamics
    def relax_from(self, direction: fem.Function, amplitude: float, tol: float) -> None:
        """Start the time stepper from ψ_s + amplitude·φ (φ = ``direction`` scaled to
        max |φ| = 1; in the entropy variable w_s + amplitude·φ, φ a direction of w),
        relax to a steady state and polish it with Newton."""
        from fem_drum.scene import Initial
        from fem_drum.timestepping import Simulation

        p = self.parameters()
        model = dataclasses.replace(
            self.scene.model, a=p["a"], b=p["b"], c=None if self.c_follows_a else p["c"]
        )
        if self.entropy:
            model = dataclasses.replace(model, formulation=EntropyFormulation.name)
        start = fem.Function(self.V)
        start.interpolate(direction)
        scale = self.comm.allreduce(float(np.max(np.abs(start.x.array), initial=0)), op=MPI.MAX)
        scene = dataclasses.replace(
            self.scene, domain=self.domain, model=model, initial=Initial(amplitude=0.0)
        )
        sim = Simulation(scene, self.comm, mesh=self.mesh)
        if self.entropy:
            start.x.array[:] = self.u.x.array + amplitude / scale * start.x.array  # w₀
            w0 = fem.Function(sim.disc.psi_space)
            w0.interpolate(start)
            # ψ₀ (inside (−1, 1)) for set_initial's consistent μ₀, then w₀ itself
            start.x.array[:] = np.clip(np.tanh(start.x.array), -1 + 1e-15, 1 - 1e-15)
            sim.set_initial(start)
            sim.disc.set_state(w0.x.array, sim.disc.mu().x.array)
            sim.psi_n.x.array[:] = w0.x.array
        else:
            values = self.psi.x.array + amplitude / scale * start.x.array
            start.x.array[:] = np.clip(values, -1 + 1e-6, 1 - 1e-6)
            sim.set_initial(start)
        sim.relax(tol=tol, dt0=0.1, max_steps=400)
        if self.entropy:
            self.u.interpolate(sim.disc.psi())  # the unknown w of the relaxed state
            guess = {"guess_unknown": self.u.x.array.copy()}
        else:
            self.psi.interpolate(sim.psi)
            guess = {"guess": self.psi.x.array.copy()}
        sim.close()
        self.steady_state(mean=self.state.mean, **guess)

    # ------------------------------------------------------------------ results
    def gather_unknown(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, values) of the unknown Newton solved for (w_s, or ψ_s), as :meth:`gather`."""
        return self.gather(self.u)

    def gather(self, f: fem.Function | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(x, values) of every dof of ψ_s (or of ``f`` on the same space), gathered on
        all ranks and sorted by x."""
        f = self.psi if f is None else f
        space = f.function_space
        n = space.dofmap.index_map.size_local
        x = space.tabulate_dof_coordinates()[:n, 0]
        vals = f.x.array[:n]
        x = np.concatenate(self.comm.allgather(x))
        vals = np.concatenate(self.comm.allgather(vals))
        order = np.argsort(x, kind="stable")
        return x[order], vals[order]

    def destroy(self):
        if self._newton is not None:
            self._newton.destroy()
        self._ones.destroy()


class BorderedAssembler:
    """The Newton system of (27)–(28) with μ_s as one extra global unknown:

            [ J    −b ] [δψ ]   [ F(ψ) − μ_s b     ]
            [ −bᵀ   0 ] [δμ ] = [ −(∫ψ − mean |Ω|) ],   b_i = ∫ w_i,

    (in the entropy variable the constraint is ∫ tanh w, its row −∫ sech² w φ_j)
        in the interface :class:`fem_drum.solver.NewtonSolver` drives (residual,
        jacobian, update; owned ψ dofs first in every local block, μ_s last on the last
        rank)."""

    def __init__(self, problem: SteadySolver):
        self.p = problem
        comm = problem.comm
        V = problem.V
        imap = V.dofmap.index_map
        self.n = imap.size_local
        self.N = imap.size_global
        self.mu_rank = comm.size - 1
        self.owns_mu = comm.rank == self.mu_rank
        self.mu_row = self.N
        self.mean = problem.mean
        self.u = problem.u
        # the residual and Jacobian as lists of forms, one per quadrature rule
        self.J = fpetsc.create_matrix(problem._J[0])
        self.Fvec = fpetsc.create_vector(problem._F[0])
        nloc = self.n + (1 if self.owns_mu else 0)
        self.start = imap.local_range[0]
        self._assemble_J()
        self.A = PETSc.Mat().createAIJ(
            ((nloc, self.N + 1), (nloc, self.N + 1)), nnz=self._nonzeros(nloc), comm=comm
        )
        self.A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
        self.A.setUp()
        self.b = PETSc.Vec().createMPI((nloc, self.N + 1), comm=comm)
        self.du = self.b.duplicate()
        self.ones = problem._ones.getArray(readonly=True)[: self.n].copy()
        self._fill()  # from the J just assembled

    def _nonzeros(self, nloc: int) -> tuple[np.ndarray, np.ndarray]:
        """(diagonal-block, off-diagonal-block) nonzeros of each local row of the
        bordered matrix: J's row and μ_s's column; on the last rank μ_s's row, one entry
        per ψ/w dof.  Preallocated exactly: the constraint row filled in by
        reallocation took O(N²) (on 1.31 million cells the first assembly had not
        finished after 26 minutes)."""
        ai, aj, _ = self.J.getValuesCSR()
        lo, hi = self.start, self.start + nloc  # this rank's columns (as its rows)
        inside = ((aj >= lo) & (aj < hi)).astype(PETSc.IntType)
        diag = np.add.reduceat(inside, ai[:-1]) if aj.size else np.zeros(self.n, PETSc.IntType)
        diag = diag + (1 if self.owns_mu else 0)  # μ_s's column N lies in the last block
        off = np.diff(ai).astype(PETSc.IntType) + 1 - diag
        if self.owns_mu:
            diag = np.append(diag, self.n)
            off = np.append(off, self.N - self.n)
        return diag.astype(PETSc.IntType), off.astype(PETSc.IntType)

    def _assemble_J(self):
        self.J.zeroEntries()
        for form in self.p._J:  # DOLFINx adds into the matrix (the same cell sparsity)
            fpetsc.assemble_matrix(self.J, form)
        self.J.assemble()

    def residual(self) -> PETSc.Vec:
        p = self.p
        with self.Fvec.localForm() as loc:
            loc.set(0.0)
        for form in p._F:  # DOLFINx adds into the vector
            fpetsc.assemble_vector(self.Fvec, form)
        self.Fvec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        mass = p.comm.allreduce(fem.assemble_scalar(p._mass), op=MPI.SUM)
        arr = self.b.getArray()
        arr[: self.n] = self.Fvec.getArray(readonly=True)[: self.n] - p.mu * self.ones
        if self.owns_mu:
            arr[self.n] = -(mass - self.mean * p.volume)
        return self.b

    def jacobian(self) -> PETSc.Mat:
        self._assemble_J()
        return self._fill()

    def _fill(self) -> PETSc.Mat:
        """The bordered matrix from the assembled J and the current constraint row."""
        A = self.A
        A.zeroEntries()
        # J's owned rows (global columns) with μ_s's column −b appended to each row, set
        # in one call; the constraint row (μ_s's, on the last rank) from every rank's
        # owned columns in another.  (One setValues per entry: 0.77 s per Jacobian on
        # 163 840 cells against 0.22 s, the same matrix, measured serially.)
        ai, aj, av = self.J.getValuesCSR()
        ends = ai[1:]
        indptr = ai + np.arange(self.n + 1, dtype=ai.dtype)
        if self.owns_mu:  # every local row in the CSR: μ_s's row empty here
            indptr = np.append(indptr, indptr[-1])
        cols = np.insert(aj, ends, self.N)
        vals = np.insert(av, ends, -self.ones)
        add = PETSc.InsertMode.ADD_VALUES
        A.setValuesCSR(indptr, cols, vals, addv=add)
        owned = np.arange(self.start, self.start + self.n, dtype=PETSc.IntType)
        A.setValues([self.N], owned, -self.constraint_row(), addv=add)
        A.assemble()
        return A

    def constraint_row(self) -> np.ndarray:
        """d(∫ψ)/du_j for the owned dofs: b (ψ) or ∫ sech² w φ_j (w)."""
        p = self.p
        if p._dmass is None:
            return self.ones
        vec = fpetsc.assemble_vector(p._dmass)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        row = vec.getArray(readonly=True)[: self.n].copy()
        vec.destroy()
        return row

    def update(self, alpha: float, adjust=None):
        d = self.du.getArray(readonly=True)
        self.u.x.array[: self.n] -= alpha * d[: self.n]
        if adjust is not None:
            adjust(self.u.x.array)
        dmu = self.p.comm.bcast(float(d[self.n]) if self.owns_mu else None, root=self.mu_rank)
        self.p.mu -= alpha * dmu
        self.u.x.scatter_forward()

    def destroy(self):
        for obj in (self.A, self.J, self.Fvec, self.b, self.du):
            obj.destroy()
