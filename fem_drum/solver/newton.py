"""Newton's method on PETSc objects, with iterates kept inside (−1, 1).

Each iteration solves J δ = F with a PETSc KSP (:mod:`fem_drum.solver.linear`) and
updates u ← u − α δ, where α ≤ 1 is the largest step that keeps every bounded degree
of freedom a fixed fraction (τ) of its distance away from ±1 ("fraction to the
boundary"), or — where the full step would cross ±1 — takes the ψ part of the step in
w = artanh ψ.  ψ therefore never reaches ±1, where artanh and the free energy are
singular.  The iteration stops when ‖δ‖∞ < stol with a full step, or ‖F‖₂ < atol, or
(``stall_tol``) when full steps below that looser bound stop reducing ‖F‖; it
fails (and says why) on a non-finite residual, a linear solver failure, a vanishing
step length or too many iterations.  Which degrees of freedom are bounded is the
formulation's choice (:meth:`fem_drum.formulations.Formulation.bounded_dofs`).

A formulation whose unknown is unbounded (w = artanh ψ) instead caps the increment of
its ``capped`` degrees of freedom at ``cap`` per iteration, may ask for the rows of
the system to be scaled (``row_scale``: a callable returning the left scaling D at
the current state, applied to J and F whenever J is assembled) and may switch the
residual test off (``residual_test=False``: convergence on the increments only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from fem_drum.solver.linear import create_ksp

# largest change of w = artanh ψ per Newton iteration in the entropy-variable update
W_CAP = 4.0


@dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual: float
    reason: str = ""


class NewtonSolver:
    """Damped Newton for the mixed (ψ, μ) system.

    ``bounded`` are the owned local indices (into the function's array) of the ψ
    degrees of freedom that must stay in (−1, 1); pass an empty array to switch the
    bound off (the log-free formulation does not need it).
    """

    def __init__(
        self,
        assembler,
        comm: MPI.Comm,
        bounded: np.ndarray,
        petsc_options: dict | None = None,
        stol: float = 1e-10,
        atol: float = 1e-12,
        max_it: int = 25,
        tau: float = 0.99,
        jacobian: str = "once_per_step",
        bound_update: str = "entropy",
        *,
        capped: np.ndarray | None = None,
        cap: float | None = None,
        row_scale=None,
        residual_test: bool = True,
        refresh_jacobian: float | None = None,
        relative_stol: bool = False,
        stall_tol: float | None = None,
        stall_window: int = 5,
        cap_exempt: float | None = None,
    ):
        self.assembler, self.comm = assembler, comm
        self.bounded = np.asarray(bounded, dtype=np.int64)
        self.use_bounds = comm.allreduce(self.bounded.size, op=MPI.SUM) > 0
        self.capped = np.asarray(capped if capped is not None else [], dtype=np.int64)
        self.cap = cap
        self.use_cap = cap is not None and comm.allreduce(self.capped.size, op=MPI.SUM) > 0
        self.row_scale, self._scaling = row_scale, None
        self.residual_test = residual_test
        # chord Newton only: re-assemble J after a capped iteration or a slow one (‖δ‖
        # shrunk by less than the factor refresh_jacobian), where the factors are stale
        self.refresh_jacobian = refresh_jacobian
        self.stol, self.atol, self.max_it, self.tau = stol, atol, max_it, tau
        # the increment test relative to max(1, max |u| over the capped entries): an
        # unbounded unknown of size |u| is known to rounding ε|u| only (the steady w of
        # a = 1, R = 32 reaches 1280, where increments stall at 1e-10 with the residual
        # at rounding, measured)
        self.relative_stol = relative_stol
        # convergence at the rounding floor, for capped (w = artanh ψ) unknowns only
        # (``stall_tol``, relative as stol is; None: off): ``stall_window`` full Newton
        # steps in a row, each with ‖δw‖∞ below stall_tol and the step in ψ,
        # max sech² w |δw|, below stall_tol (absolute), over which ‖F‖ did not fall by
        # 10×.  Where a node sits at a saturated core's edge (sech² w ~ e^{−388}) its w
        # can wander by 1e-7 … 3e-6 per iteration with ‖F‖ at rounding (1e-12) for
        # hundreds of iterations, never meeting stol, and ψ with it by ≤ 1.1e-10 at the
        # interface (R = 32, a = 0.3 on 81 920 cells, measured)
        if stall_tol is not None and stall_window < 2:
            raise ValueError(f"stall_window = {stall_window} must be at least 2")
        if stall_tol is not None and cap is None:
            raise ValueError("stall_tol applies to capped (w) unknowns: give capped and cap")
        self.stall_tol, self.stall_window = stall_tol, int(stall_window)
        # capped entries that stay saturated, |u| > cap_exempt before and after the step
        # with one sign, do not count towards the cap (None: all count)
        if cap_exempt is not None and cap is None:
            raise ValueError("cap_exempt applies to capped (w) unknowns: give capped and cap")
        self.cap_exempt = cap_exempt
        if jacobian not in ("every_iteration", "once_per_step"):
            raise ValueError(f"jacobian = {jacobian!r}: 'every_iteration' or 'once_per_step'")
        # "once_per_step": chord Newton — J assembled and factorised at the first
        # iteration of a step only, later iterations reuse the factors
        self.reuse_jacobian = jacobian == "once_per_step"
        if bound_update not in ("entropy", "fraction_to_boundary"):
            raise ValueError(
                f"bound_update = {bound_update!r}: 'entropy' or 'fraction_to_boundary'"
            )
        self.bound_update = bound_update
        self.ksp = create_ksp(comm, assembler.A, petsc_options)

    def step_length(self, psi: np.ndarray, delta: np.ndarray) -> float:
        """Largest α ≤ 1 keeping ψ − α δ within τ of the way to ±1 (all ranks)."""
        alpha = 1.0
        if psi.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                lim = np.where(
                    delta > 0, (psi + 1.0) / delta, np.where(delta < 0, (psi - 1.0) / delta, np.inf)
                )
            smallest = float(lim.min())
            alpha = min(1.0, self.tau * smallest) if np.isfinite(smallest) else 1.0
        return self.comm.allreduce(alpha, op=MPI.MIN)

    def solve(self) -> NewtonResult:
        asm = self.assembler
        u_arr = asm.u.x.array
        rnorm = np.inf
        stale, last_dnorm = False, np.inf
        recent = []  # (full step below stall_tol, ‖F‖) of the last iterations
        for it in range(1, self.max_it + 1):
            b = asm.residual()
            assemble_j = it == 1 or not self.reuse_jacobian or stale
            if self.row_scale is not None:
                if assemble_j:
                    self._scaling = self.row_scale()
                b.pointwiseMult(b, self._scaling)
            rnorm = b.norm()
            if not np.isfinite(rnorm):
                return NewtonResult(False, it, rnorm, "non-finite residual")
            if self.residual_test and rnorm < self.atol:
                return NewtonResult(True, it - 1, rnorm, "residual below atol")
            if assemble_j:
                A = asm.jacobian()
                if self.row_scale is not None:
                    A.diagonalScale(L=self._scaling)
            self.ksp.solve(b, asm.du)
            if self.ksp.getConvergedReason() < 0:
                reason = self.ksp.getConvergedReason()
                return NewtonResult(False, it, rnorm, f"linear solver failed (KSP reason {reason})")
            delta = asm.du.array_r
            local = [np.max(np.abs(delta), initial=0.0)]
            if self.use_cap:  # the capped entries' maximum in the same reduction
                local.append(np.max(np.abs(self._counted(u_arr, delta)), initial=0.0))
            if self.stall_tol is not None:  # the step in ψ = tanh w: sech² w |δw|
                w = u_arr[self.capped]
                e = np.exp(-2.0 * np.abs(w))
                sech2 = 4.0 * e / (1.0 + e) ** 2
                local.append(np.max(sech2 * np.abs(delta[self.capped]), initial=0.0))
            if self.relative_stol:
                local.append(np.max(np.abs(u_arr[self.capped]), initial=0.0))
            maxima = np.empty(len(local))
            self.comm.Allreduce(np.array(local, dtype=np.float64), maxima, op=MPI.MAX)
            dnorm = float(maxima[0])
            if not np.isfinite(dnorm):
                return NewtonResult(False, it, rnorm, "non-finite Newton update")
            # ψ dofs are the same local indices in the owned part of u and δ
            alpha, adjust = 1.0, None
            capped = self.use_cap and self._cap_increment(asm.du, float(maxima[1]))
            if capped:
                adjust = _unchanged  # a capped step is not a full Newton step
            if self.refresh_jacobian is not None:
                stale = capped or dnorm > self.refresh_jacobian * last_dnorm
                last_dnorm = dnorm
            if self.use_bounds:
                alpha = self.step_length(u_arr[self.bounded], delta[self.bounded])
                if alpha < 1.0 and self.bound_update == "entropy":
                    alpha, adjust = 1.0, self._entropy_update(u_arr, delta)
            if alpha < 1e-10:
                return NewtonResult(False, it, rnorm, "step length vanished at the ±1 bound")
            asm.update(alpha, adjust)
            if self.use_bounds:
                reason = self._saturated(u_arr)
                if reason:
                    return NewtonResult(False, it, rnorm, reason)
            scale = max(1.0, float(maxima[-1])) if self.relative_stol else 1.0
            stol = self.stol * scale
            if alpha == 1.0 and adjust is None and dnorm < stol:
                return NewtonResult(True, it, rnorm, "update below stol")
            if self.stall_tol is not None:
                psi_step = float(maxima[2 if self.use_cap else 1])
                small = dnorm < self.stall_tol * scale and psi_step < self.stall_tol
                recent = [*recent, (alpha == 1.0 and adjust is None and small, rnorm)]
                recent = recent[-self.stall_window :]
                if (
                    len(recent) == self.stall_window
                    and all(small for small, _ in recent)
                    and recent[-1][1] > 0.1 * recent[0][1]
                ):
                    return NewtonResult(
                        True,
                        it,
                        rnorm,
                        f"update stalled below stall_tol at the rounding floor (‖δ‖∞ = "
                        f"{dnorm:.2g}, ‖F‖ = {rnorm:.2g} over {self.stall_window} iterations)",
                    )
        return NewtonResult(
            False, self.max_it, rnorm, f"no convergence in {self.max_it} iterations"
        )

    cap_mode = "scale"

    def _counted(self, u_arr: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The capped entries of δ that count towards the cap: all, or (``cap_exempt``)
        those of entries not saturated on both ends of the step u → u − δ."""
        part = delta[self.capped]
        if self.cap_exempt is None:
            return part
        before = u_arr[self.capped]
        after = before - part
        deep = (np.abs(before) > self.cap_exempt) & (np.abs(after) > self.cap_exempt)
        return part[~(deep & (np.sign(before) == np.sign(after)))]

    def _cap_increment(self, du, biggest: float) -> bool:
        """Cap the capped entries of δ at ``cap``: the whole δ scaled so that its
        largest capped entry (``biggest``, over all ranks) is ``cap`` ("scale", a damped
        Newton step) or those entries clipped ("clip"); whether it was capped."""
        delta = du.array  # writable view of the owned entries
        part = delta[self.capped]
        if not biggest > self.cap:
            return False
        if self.cap_mode == "scale":
            du.scale(self.cap / biggest)
        else:
            delta[self.capped] = np.clip(part, -self.cap, self.cap)
        return True

    def _entropy_update(self, u_arr: np.ndarray, delta: np.ndarray):
        """The ψ part of the Newton step taken in w = artanh ψ instead of ψ.

        δw = δψ / (1 − ψ²) is the same step to first order; ψ ← tanh(artanh ψ − δw)
        cannot leave (−1, 1), and each degree of freedom moves by its own amount, where
        the fraction-to-the-boundary rule would shorten the whole step for the one
        closest to ±1.  |δw| is capped at W_CAP per iteration (a factor e^(2 W_CAP) in
        the distance to ±1).  Used only for iterations whose full ψ step would cross
        the bound; near convergence the steps are the plain linear ones, so the mass
        equation is met as exactly as with a plain Newton step.
        """
        psi = u_arr[self.bounded].copy()
        dw = np.clip(delta[self.bounded] / ((1.0 - psi) * (1.0 + psi)), -W_CAP, W_CAP)
        new = np.tanh(np.arctanh(psi) - dw)

        def adjust(arr):
            arr[self.bounded] = new

        return adjust

    def _saturated(self, u_arr: np.ndarray) -> str:
        """A reason when some ψ has reached ±1 in double precision (all ranks)."""
        psi = u_arr[self.bounded]
        hit = int(np.count_nonzero(np.abs(psi) >= 1.0))
        hit = self.comm.allreduce(hit, op=MPI.SUM)
        if not hit:
            return ""
        return (
            f"ψ reached ±1 to double precision at {hit} degree(s) of freedom (artanh is "
            "infinite there): a strong drive (a·R², c·R² or b) saturates the state beyond "
            'what ψ carries — set model.formulation = "entropy" (unknown w = artanh ψ) — '
            "or the mesh under-resolves the interfaces and overshoots (refine h)"
        )

    def destroy(self):
        self.ksp.destroy()
        self.assembler.destroy()
        if self.row_scale is not None and hasattr(self.row_scale, "destroy"):
            self.row_scale.destroy()


def _unchanged(arr: np.ndarray) -> None:
    """An update adjustment that changes nothing (marks a step as not a full one)."""
