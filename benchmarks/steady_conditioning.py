"""Conditioning of the steady solve in w (issue 15, deliverable 1): the Newton history
and the 1-norm condition estimate of the bordered Jacobian at a mild and at saturated
steady states.

For each case (b = 0.9, c = a, mean 0, 1D P1) the steady state is found from the flat
start (:class:`fem_drum.stability.SteadySolver`, continuation where needed); then one
more Newton solve from the converged state's w shifted by 0.5 (μ_s kept) records
‖δ‖∞ and ‖F‖₂ per iteration.  At the converged state the bordered matrix
[J −b; −cᵀ 0] is assembled and cond₁ = ‖A‖₁‖A⁻¹‖₁ estimated (SciPy's ``onenormest``
on SuperLU solves), with the constraint row c as the solver builds it (derivative of
the exact cell means of tanh w) and, for comparison, with the Gauss-point row
∫ sech² w φ_j of the former constraint.  Serial.

    scripts/fenicsx-env python3 benchmarks/steady_conditioning.py
"""

from __future__ import annotations

import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI

from fem_drum.formulations.entropy import sech2
from fem_drum.scene import Domain, Initial, Model, Scene
from fem_drum.stability import SteadySolver
from fem_drum.stability import steady as steady_module

CASES = [  # (label, a, R, h)
    ("mild", 0.03, 4.0, 0.1),
    ("saturated", 0.5, 4.0, 0.1),
    ("R = 32", 0.03, 32.0, 0.025),
    ("R = 32, a = 0.3", 0.3, 32.0, 0.0125),
]


def scene(a, R, h):
    return Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=a, b=0.9, formulation="entropy"),
        initial=Initial(mean=0.0, amplitude=0.0),
    )


def scipy_matrix(A) -> sp.csc_matrix:
    ai, aj, av = A.getValuesCSR()
    return sp.csr_matrix((av, aj, ai), shape=A.getSize()).tocsc()


def cond1(M: sp.csc_matrix) -> float:
    """‖M‖₁ · est‖M⁻¹‖₁ (inf if SuperLU finds M singular)."""
    try:
        lu = spl.splu(M)
    except RuntimeError:
        return float("inf")
    n = M.shape[0]
    inv = spl.LinearOperator(
        (n, n), matvec=lu.solve, rmatvec=lambda v: lu.solve(v, trans="T"), dtype=float
    )
    return float(spl.norm(M, 1) * spl.onenormest(inv))


def with_row(M: sp.csc_matrix, row: np.ndarray) -> sp.csc_matrix:
    """M with its last row's first n entries replaced by −row."""
    M = M.tolil()
    n = row.size
    M[n, :n] = -row
    return M.tocsc()


def main():
    comm = MPI.COMM_SELF
    history = []
    update = steady_module.BorderedAssembler.update

    def recording(self, alpha, adjust=None):
        b = self.b.getArray(readonly=True)
        history.append((float(np.max(np.abs(self.du.getArray(readonly=True)))), np.linalg.norm(b)))
        return update(self, alpha, adjust)

    steady_module.BorderedAssembler.update = recording
    for label, a, R, h in CASES:
        t0 = time.perf_counter()
        p = SteadySolver(scene(a, R, h), comm)
        # the exact-cell-mean constraint (the fallback where the Gauss one fails), as
        # measured for docs/stability.md
        p.constraint = "exact"
        p._mass, p._dmass = p._constraints["exact"]
        state = p.steady_state()
        w_s = p.u.x.array.copy()
        history.clear()
        p.steady_state(guess_unknown=w_s + 0.5)
        its = list(history)
        asm = p._newton.assembler
        A = scipy_matrix(asm.jacobian())
        z = ufl.TestFunction(p.V)
        gauss = fpetsc.assemble_vector(fem.form(sech2(p.u) * z * p.dx)).getArray().copy()
        exact = asm.constraint_row()
        c_new = cond1(A)
        c_gauss = cond1(with_row(A, gauss))
        w = p.u.x.array
        w0 = np.interp(0.0, *p.gather_unknown())
        seconds = time.perf_counter() - t0
        print(
            f"\n{label}: a = {a}, R = {R}, h = {h}: w_s(0) = {w0:.4g},"
            f" max |w| = {np.max(np.abs(w)):.4g}, μ_s = {state.mu:.6g}"
            f" ({state.iterations} iterations from the flat start, {seconds:.1f} s)"
        )
        print(f"  Newton from w_s + 0.5: {len(its)} iterations")
        for k, (d, r) in enumerate(its, 1):
            print(f"    {k:2d}  ‖δ‖∞ = {d:.3e}   ‖F‖₂ = {r:.3e}")
        print(
            f"  cond₁ of the bordered Jacobian: {c_new:.3e} (constraint row: exact cell "
            f"means, max {np.max(np.abs(exact)):.3e}, at the nodes of the cells where w "
            f"changes sign up to {interface_entry(p, exact):.3e});"
        )
        print(
            f"  with the Gauss-point row ∫ sech² w φ_j instead: {c_gauss:.3e} (its max "
            f"{np.max(np.abs(gauss)):.3e}, {np.count_nonzero(gauss)} nonzero entries)"
        )
        p.destroy()
        sys.stdout.flush()
    steady_module.BorderedAssembler.update = update


def interface_entry(p, row):
    """The largest |row| entry at the nodes of the cells where w changes sign."""
    x = p.V.tabulate_dof_coordinates()[:, 0]
    order = np.argsort(x)
    w = p.u.x.array[order]
    cells = np.flatnonzero(np.sign(w[:-1]) != np.sign(w[1:]))
    nodes = np.unique(np.concatenate([cells, cells + 1]))
    return float(np.max(np.abs(row[order][nodes]))) if nodes.size else float("nan")


if __name__ == "__main__":
    main()
