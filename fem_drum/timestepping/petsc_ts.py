"""PETSc TS as a time scheme (``time.scheme = "petsc"``): the semi-discrete DAE

    F(t, U, U̇) = 0:   ∫ ψ̇ v + flux terms = 0   (conservation rows; ψ̇ = sech² w ẇ for
                       the entropy form, whose unknown is w)
                       constitutive rows, algebraic (no U̇)

from :meth:`Formulation.semi_discrete_forms
<fem_drum.formulations.Formulation.semi_discrete_forms>` — the same flux and
constitutive terms as the formulation's own steps — given to a PETSc TS through
``setIFunction``/``setIJacobian`` (IJacobian = σ ∂F/∂U̇ + ∂F/∂U, one UFL form with σ a
constant), assembled with dolfinx_mpc on the constrained space (periodic 2D) and with
plain DOLFINx in 1D (the assemblers of :mod:`fem_drum.solver.assembly`).

Options: the TS, its SNES and the KSP share the prefix ``fem_drum_``
(``-fem_drum_ts_type arkimex``, ``-fem_drum_ts_adapt_type none``,
``-fem_drum_ts_monitor``, ``-fem_drum_snes_monitor``, ``-fem_drum_snes_linesearch_type
basic``, …; ``ts_*`` and ``snes_*`` keys may also stand in the scene's
``[solver.petsc]``). Precedence as for the KSP: command line > scene > fem-drum's
defaults, which are ``ts_type bdf`` (PETSc's BDF is order 2 by default), ``ts_adapt_type
basic`` if ``time.adaptive`` else ``none`` (fixed Δt = ``time.dt``),
``ts_adapt_wnormtype infinity``, ``snes_type newtonls`` with Newton's tolerances
(``solver.atol``, ``stol``, ``max_it``) and, for ``solver.jacobian = "once_per_step"``
(the default), ``snes_lag_jacobian`` beyond ``max_it`` — chord Newton, J once per SNES
solve (measured 1.75× faster on the 2D L = 32 scene to t = 1200, the same steps and ψ to
3e-8) — and the LU KSP of :func:`fem_drum.solver.linear.create_ksp`. A TS or SNES type
PETSc does not know, and a ``ts_*``/``snes_*`` key of the scene PETSc never read, are
refused before the run starts.

Error control: TS's vector tolerances — absolute ``time.tol`` on every free ψ (or w)
degree of freedom, 0 on μ and on the slaves of the periodic constraint (a zero
tolerance takes the entry out of PETSc's weighted norm), relative 0 — in the max norm,
so that the local error of ψ is kept below ``time.tol`` as fem-drum's own controller
does; ``time.rtol`` (relative to the step's increment there) has no TS counterpart and
is not used.  Step limits ``time.dt_min``/``time.dt_max``.  μ is excluded because it is
algebraic: its error follows ψ's, and a μ₀ off the constrained space would otherwise
reject every step.

Admissibility: an IFunction evaluated at a state with a bounded ψ degree of freedom
outside (−1, 1) (artanh form) sets SNESSetFunctionDomainError, so the step fails and
TS retries it with a smaller Δt (``ts_adapt_scale_solve_failed``).

Steps: one ``TSStep`` at a time, clipped to land exactly on each requested time
(:meth:`TSSimulation.advance`), so the run folder (fields at the output times, one time
series row per step, mass, energy) works as for the other schemes; ``-ts_monitor`` is
called after each step. Checkpoints hold the state, t and the TS's next Δt; TS's
multistep history is not stored but started afresh on restart (``TSRestartStep``), so a
restarted run agrees with an uninterrupted one within the error control, not bit for
bit; a checkpoint written by another TS type is refused. :meth:`relax` (the steady
state) uses fem-drum's backward Euler Newton, as for the other schemes. Mass: the ψ
forms' ∫ψ is conserved to rounding (the conservation rows sum to ∫ψ̇, linear in U̇, and
every scheme's U̇ is a combination of states of equal mass); the entropy form's ∫ tanh
w, nonlinear in w, changes by the time error in a TS step, and w is shifted back by a
constant after each step (:meth:`TSSimulation._conserve`). The energy guard is not
applied to TS steps.
"""

from __future__ import annotations

import ctypes
import dataclasses
import re
import time as _time

import numpy as np
from dolfinx import fem
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.log import get_logger
from fem_drum.solver import MPCAssembler, PlainAssembler
from fem_drum.solver.linear import (
    PREFIX,
    PetscOptionError,
    _refusal,
    _type_exists,
    _type_names,
    _used,
    create_ksp,
)
from fem_drum.timestepping.simulation import Simulation, StepFailure

log = get_logger("petsc_ts")

# fem-drum's defaults for the TS and its SNES (command line and scene win)
TS_DEFAULTS = {
    "ts_type": "bdf",
    "ts_adapt_wnormtype": "infinity",
    "snes_type": "newtonls",
}
# most rejections of one step before TS gives up (each at least halves Δt)
MAX_REJECTIONS = 60
_TS_KEY = re.compile(r"(ts|snes)_.*")
_SOLVE_TIME = re.compile(r".*(view|monitor|converged_|compute_|plot_|final_residual).*")


def _libpetsc():
    """libpetsc as a ctypes library (for the calls petsc4py 3.22 does not wrap)."""
    with open("/proc/self/maps") as fh:
        paths = [ln.split()[-1] for ln in fh if re.search(r"/libpetsc[^/]*\.so", ln)]
    lib = ctypes.CDLL(paths[0])
    lib.SNESSetFunctionDomainError.argtypes = [ctypes.c_void_p]
    lib.TSGetAdapt.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
    lib.TSAdaptGetType.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_char_p)]
    return lib


def split_options(petsc_options: dict | None) -> tuple[dict, dict]:
    """(the TS's and SNES's options, the KSP's) of a scene's ``[solver.petsc]``."""
    ts, ksp = {}, {}
    for key, value in (petsc_options or {}).items():
        key = key.lstrip("-")
        (ts if _TS_KEY.fullmatch(key) else ksp)[key] = value
    return ts, ksp


class TSSimulation(Simulation):
    """A :class:`Simulation` whose :meth:`advance` steps with PETSc TS (see the module
    docstring); everything else — the state, diagnostics, outputs, :meth:`relax` — is
    the base class's."""

    def __init__(
        self,
        scene,
        comm: MPI.Comm = MPI.COMM_WORLD,
        petsc_options: dict | None = None,
        newton: dict | None = None,
        mesh=None,
        qdeg: int | None = None,
    ):
        if petsc_options is None:
            petsc_options = dict(scene.solver.petsc)
        ts_options, ksp_options = split_options(petsc_options)
        # the base class builds backward Euler's Newton solver (used by relax) and the
        # state; the TS is built beside it on the semi-discrete forms
        time = dataclasses.replace(scene.time, scheme="backward_euler")
        base = dataclasses.replace(scene, time=time)
        super().__init__(base, comm, ksp_options, newton, mesh, qdeg)
        self.scene = scene
        disc, form = self.disc, self.formulation
        self._lib = _libpetsc()
        self.udot = fem.Function(disc.W, name="udot")
        self.shift = fem.Constant(self.mesh, 0.0)
        F, J = form.semi_discrete_forms(disc, self.udot, self.shift)
        self._ts_forms = (fem.form(F), fem.form(J))
        if disc.mpc is not None:
            self._asm = MPCAssembler(*self._ts_forms, self.u, disc.mpc)
        else:
            self._asm = PlainAssembler(*self._ts_forms, self.u)
        self._bounded = form.bounded_dofs(disc)
        self._check_bounds = comm.allreduce(self._bounded.size, op=MPI.SUM) > 0
        self.X = self.u.x.petsc_vec.duplicate()
        self.u.x.petsc_vec.copy(self.X)
        self._X_saved = self.X.duplicate()  # the state before a step, for a failure
        self._dt = float(scene.time.dt)
        self.ts = self._make_ts(ts_options, ksp_options)
        self.domain_errors = 0  # IFunction calls at states outside (−1, 1)
        self._h = float(scene.time.dt)  # the TS's proposal for the next Δt (unclipped)
        self.ts_type = self.ts.getType()
        self.adapt_type = self._adapt_type()
        log.info(
            "PETSc TS: ts_type %s, ts_adapt_type %s, snes_type %s, ksp_type %s / pc_type %s; "
            "atol %.3g on %s (μ excluded), dt %.3g in [%.3g, %s]",
            self.ts_type,
            self.adapt_type,
            self.ts.getSNES().getType(),
            self.ts.getSNES().getKSP().getType(),
            self.ts.getSNES().getKSP().getPC().getType(),
            scene.time.tol,
            form.unknown,
            scene.time.dt,
            scene.time.dt_min,
            f"{scene.time.dt_max:.3g}" if scene.time.dt_max else "∞",
        )

    # ------------------------------------------------------------- the TS
    def _make_ts(self, ts_options: dict, ksp_options: dict) -> PETSc.TS:
        comm, time = self.comm, self.scene.time
        opts = PETSc.Options()
        defaults = dict(TS_DEFAULTS, ts_adapt_type="basic" if time.adaptive else "none")
        # solver.jacobian = "once_per_step" (chord Newton): J at the first iteration of
        # each SNES solve only (a lag beyond max_it; the lag does not persist across
        # solves, so every stage and step gets its own J with its own shift)
        solver = self.scene.solver
        chord = solver.jacobian == "once_per_step"
        defaults["snes_lag_jacobian"] = solver.max_it + 1 if chord else 1
        temporary = []
        for key, value in {**defaults, **ts_options}.items():
            if not opts.hasName(PREFIX + key):
                opts[PREFIX + key] = value
                temporary.append(PREFIX + key)
        try:
            self._check_type_options(opts, ts_options)
            ts = PETSc.TS().create(comm)
            ts.setOptionsPrefix(PREFIX)
            ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
            ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
            ts.setIFunction(self._ifunction, self._asm.b.duplicate())
            ts.setIJacobian(self._ijacobian, self._asm.A, self._asm.A)
            ts.setTime(self.t)
            ts.setTimeStep(float(time.dt))
            ts.setMaxTime(float(time.t_end))
            ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
            ts.setMaxSNESFailures(-1)
            ts.setMaxStepRejections(MAX_REJECTIONS)
            ts.setErrorIfStepFails(False)
            ts.setStepLimits(float(time.dt_min), float(time.dt_max or 1e300))
            self._atol, self._rtol = self._tolerances(float(time.tol))
            ts.setTolerances(rtol=self._rtol, atol=self._atol)
            snes = ts.getSNES()  # Newton's tolerances (PETSc's stol is relative)
            snes.setTolerances(atol=solver.atol, stol=solver.stol, max_it=solver.max_it)
            snes.setKSP(create_ksp(comm, self._asm.A, ksp_options))
            ts.setFromOptions()
            ts.setSolution(self.X)
            ts.setUp()
            # read before the temporary entries go: PETSc forgets a deleted key's use
            unused = [k for k in ts_options if not _SOLVE_TIME.fullmatch(k)]
            unused = comm.bcast([k for k in unused if not _used(PREFIX + k)], root=0)
        except PETSc.Error as exc:
            raise PetscOptionError(_refusal(exc, ts_options, "setting up PETSc TS")) from None
        finally:
            for key in temporary:
                if opts.hasName(key):
                    opts.delValue(key)
        if unused:
            keys = ", ".join(f"scene.solver.petsc.{k}" for k in unused)
            raise PetscOptionError(
                f"{keys} is not allowed: PETSc's TS ({ts.getType()}) and SNES "
                f"({ts.getSNES().getType()}) do not use it: a misspelt option, or one of "
                "another type"
            )
        return ts

    @staticmethod
    def _check_type_options(opts: PETSc.Options, ts_options: dict) -> None:
        """The TS and SNES types asked for must be registered in this PETSc."""
        for key, kind in (("ts_type", PETSc.TS), ("snes_type", PETSc.SNES)):
            value = opts.getString(PREFIX + key, None)
            if value is None:
                continue
            if key in ts_options and value == str(ts_options[key]):
                where = f"scene.solver.petsc.{key}"
            else:
                where = f"PETSc option -{PREFIX}{key}"
            if not _type_exists(kind, value):
                known = ", ".join(t for t in _type_names(kind) if _type_exists(kind, t))
                raise PetscOptionError(
                    f"{where} = {value!r} is not allowed: not a {kind.__name__} type of "
                    f"this PETSc; known: {known}"
                )

    def _tolerances(self, tol: float) -> tuple[PETSc.Vec, PETSc.Vec]:
        """(atol, rtol) vectors: tol on the free ψ (or w) entries, 0 elsewhere."""
        atol = self.X.duplicate()
        atol.set(0.0)
        values = atol.getArray()
        values[self.disc.free_psi_dofs()] = tol
        atol.setArray(values)
        rtol = self.X.duplicate()
        rtol.set(0.0)
        return atol, rtol

    def _adapt_type(self) -> str:
        adapt, name = ctypes.c_void_p(), ctypes.c_char_p()
        self._lib.TSGetAdapt(ctypes.c_void_p(self.ts.handle), ctypes.byref(adapt))
        self._lib.TSAdaptGetType(adapt, ctypes.byref(name))
        return name.value.decode() if name.value else "?"

    def _load(self, X: PETSc.Vec, Xdot: PETSc.Vec | None = None) -> None:
        """u ← X (and u̇ ← Ẋ): owned entries, then ghosts and slaves."""
        for vec, func in ((X, self.u), (Xdot, self.udot)):
            if vec is None:
                continue
            vec.copy(func.x.petsc_vec)
            func.x.scatter_forward()
            if self.disc.mpc is not None:
                self.disc.mpc.backsubstitution(func)

    def _admissible(self) -> bool:
        """Whether every bounded ψ degree of freedom lies in (−1, 1) (all ranks)."""
        if not self._check_bounds:
            return True
        inside = bool(np.all(np.abs(self.u.x.array[self._bounded]) < 1.0))
        return self.comm.allreduce(inside, op=MPI.LAND)

    def _ifunction(self, ts, t, X, Xdot, F):
        self._load(X, Xdot)
        if not self._admissible():
            self.domain_errors += 1
            self._lib.SNESSetFunctionDomainError(ctypes.c_void_p(ts.getSNES().handle))
            F.set(np.nan)
            return
        self._asm.residual().copy(F)

    def _ijacobian(self, ts, t, X, Xdot, shift, A, P):
        self._load(X, Xdot)
        self.shift.value = shift
        self._asm.jacobian()
        return True

    # ------------------------------------------------------------ stepping
    def advance(self, t_target: float, dt: float | None = None, callback=None):
        """TS steps from the current time to exactly ``t_target`` (each step clipped so
        the last lands on it); ``callback(sim, record)`` after every accepted step."""
        if dt is not None:
            raise ValueError(
                'advance(dt=...) with time.scheme = "petsc": fixed steps are '
                "-fem_drum_ts_adapt_type none with time.dt"
            )
        ts = self.ts
        eps = 1e-12 * max(1.0, abs(t_target))
        ts.setMaxTime(max(float(t_target), float(self.scene.time.t_end)))
        while self.t < t_target - eps:
            step = min(self._h, t_target - self.t)
            if t_target - self.t - step < 1e-6 * step:
                step = t_target - self.t
            clipped = step < self._h
            its0, rej0 = ts.getSNESIterations(), ts.getStepRejections()
            start = _time.perf_counter()
            ts.setTimeStep(step)
            t0 = self.t
            self.X.copy(self._X_saved)
            mass_before = self._global(self._mass_fix[0])[0] if self._mass_fix else 0.0
            ts.step()
            t1 = ts.getTime()
            # TS shrinks Δt after a failed solve without regard to its step limits
            dt_min = self.scene.time.dt_min
            too_small = t1 - t0 < dt_min * (1 - 1e-12) and step >= dt_min
            if ts.getConvergedReason() < 0 or too_small:
                self._X_saved.copy(self.X)  # back to the last accepted state
                self.ts.setTime(t0)
                self.ts.restartStep()
                self._load(self.X)
                self._sync_previous()
                if too_small:
                    why = f"its step {t1 - t0:.3g} fell below time.dt_min = {dt_min:.3g}"
                else:
                    why = (
                        f"{_ts_reason(ts.getConvergedReason())} (SNES: "
                        f"{_snes_reason(ts.getSNES().getConvergedReason())}) with dt = "
                        f"{ts.getTimeStep():.3g} (time.dt_min = {dt_min:.3g})"
                    )
                raise StepFailure(
                    f"PETSc TS ({self.ts_type}) failed at t = {t0:.6g}: {why}; "
                    f"{len(self.records)} records kept; {self.closest_approach()}"
                )
            if abs(t1 - t_target) <= eps:
                t1 = float(t_target)
                ts.setTime(t1)
            self._load(self.X)
            if self._mass_fix:  # ∫ tanh w back to its value before the step
                self._conserve(mass_before)
            self._sync_previous()
            self.t = t1
            # fixed steps (adapt none) return to time.dt after a step shortened by a
            # failed solve; PETSc's own choice would keep the shorter step for good
            proposal = self._dt if self.adapt_type == "none" else ts.getTimeStep()
            self._h = max(proposal, self._h) if clipped else proposal
            its = ts.getSNESIterations() - its0
            rejected = ts.getStepRejections() - rej0
            record = self._record(t1 - t0, its, rejected, _time.perf_counter() - start)
            self.records.append(record)
            ts.monitor(ts.getStepNumber(), t1, self.X)
            if callback is not None:
                callback(self, record)
        return self.records[-1]

    def _conserve(self, target: float) -> None:
        """Shift w by the constant that restores ∫ tanh w = target (entropy form): the
        TS step changes it by its time error, not by Newton's tolerance as the
        formulation's own steps do, hence :meth:`Simulation._restore_mass_exactly`."""
        self._restore_mass_exactly(target)
        self.u.x.petsc_vec.copy(self.X)

    # --------------------------------------------------------- checkpoints
    def checkpoint_state(self) -> dict:
        """t, the TS's next Δt and type, the step count (a restart restarts the TS's
        history: see the module docstring)."""
        time = self.scene.time
        return {
            "t": self.t,
            "dt_next": self._h,
            "last_err": 0.0,
            "last_ratio": 0.0,
            "last_step": None,
            "dt": time.dt,
            "adaptive": time.adaptive,
            "ts_type": self.ts_type,
            "steps": len(self.records) - 1,
        }

    def checkpoint_fields(self) -> list[fem.Function]:
        """The unknown, μ and (for the checkpoint's layout) ψ itself as ``psi_prev``: the
        TS's history is not stored."""
        prev = self.psi
        prev.name = "psi_prev"
        return [self.unknown, self.mu, prev]

    def restore(self, fields: dict[str, fem.Function], state: dict):
        from fem_drum.runfolder.checkpoint import CheckpointError

        written = state.get("ts_type")
        if written is None:
            raise CheckpointError(
                'the checkpoint was not written by time.scheme = "petsc": it cannot be '
                "continued with PETSc TS"
            )
        if written != self.ts_type:
            raise CheckpointError(
                f"the checkpoint was written with -{PREFIX}ts_type {written}, this run uses "
                f"{self.ts_type}: continue with -{PREFIX}ts_type {written}"
            )
        self.disc.set_state(fields[self.formulation.unknown].x.array, fields["mu"].x.array)
        self._sync_previous()
        self.t = float(state["t"])
        self._h = float(state["dt_next"])
        self.u.x.petsc_vec.copy(self.X)
        self.ts.setTime(self.t)
        self.ts.setTimeStep(self._h)
        self.ts.restartStep()
        self.records = [self._record(0.0, 0, 0, 0.0)]

    def set_initial(self, f, mean: float | None = None):
        super().set_initial(f, mean)
        if hasattr(self, "ts"):  # not during the base class's construction
            self.u.x.petsc_vec.copy(self.X)
            self.ts.setTime(self.t)
            self.ts.restartStep()

    def relax(self, *args, **kwargs):
        """The steady state by growing backward Euler steps (the base class's), after
        which TS continues from it with a fresh history."""
        try:
            return super().relax(*args, **kwargs)
        finally:
            self.u.x.petsc_vec.copy(self.X)
            self.ts.setTime(self.t)
            self.ts.restartStep()

    def close(self):
        self.ts.destroy()
        self._asm.destroy()
        for vec in (self.X, self._X_saved, self._atol, self._rtol):
            vec.destroy()
        super().close()


def _ts_reason(code: int) -> str:
    names = {v: k for k, v in vars(PETSc.TS.ConvergedReason).items() if isinstance(v, int)}
    return names.get(code, f"reason {code}")


def _snes_reason(code: int) -> str:
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if isinstance(v, int)}
    return names.get(code, f"reason {code}")
