"""Assembly of the Newton system J δ = F with DOLFINx, or with dolfinx_mpc where the
axis is periodic.  An assembler owns J, F and δ and applies the update u ← u − α δ.

F and J may each be a list of forms, summed after assembly: one form per quadrature
rule.  (DOLFINx/FFCx 0.9 assemble a bilinear form whose integrals carry different
quadrature degrees wrongly — measured: entries off by 1e295 — while the sum of the
separately assembled forms is right.)"""

from __future__ import annotations

from dolfinx import fem, la
from dolfinx.fem import petsc as fpetsc
from mpi4py import MPI
from petsc4py import PETSc


def _forms(form) -> list:
    return list(form) if isinstance(form, (list, tuple)) else [form]


class PlainAssembler:
    """Assembles F and J with DOLFINx (no constraints)."""

    def __init__(self, residual, jacobian, u: fem.Function):
        self.F_forms, self.J_forms, self.u = _forms(residual), _forms(jacobian), u
        self.A = fpetsc.create_matrix(self.J_forms[0])
        self.b = fpetsc.create_vector(self.F_forms[0])
        W = u.function_space
        self.du = la.create_petsc_vector(W.dofmap.index_map, W.dofmap.index_map_bs)

    def residual(self) -> PETSc.Vec:
        with self.b.localForm() as local:
            local.set(0.0)
        for form in self.F_forms:  # DOLFINx adds into b
            fpetsc.assemble_vector(self.b, form)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return self.b

    def jacobian(self) -> PETSc.Mat:
        self.A.zeroEntries()
        for form in self.J_forms:  # DOLFINx adds into A (the same sparsity: cell forms)
            fpetsc.assemble_matrix(self.A, form)
        self.A.assemble()
        return self.A

    def update(self, alpha: float, adjust=None):
        """u ← u − α δ on owned dofs, ``adjust(u.x.array)`` if given, then refresh ghosts."""
        self.u.x.petsc_vec.axpy(-alpha, self.du)
        if adjust is not None:
            adjust(self.u.x.array)
        self.u.x.scatter_forward()

    def vector(self, form: fem.Form) -> PETSc.Vec:
        """A linear form on the mixed space, assembled in the layout of F."""
        vec = self.b.duplicate()
        with vec.localForm() as local:
            local.set(0.0)
        fpetsc.assemble_vector(vec, form)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return vec

    def destroy(self):
        for obj in (self.A, self.b, self.du):
            obj.destroy()


class MPCAssembler(PlainAssembler):
    """Assembles F and J with a dolfinx_mpc MultiPointConstraint (periodic axis).

    Slave rows of J are identity and slave entries of F zero, so δ vanishes on slaves;
    after each update the slaves are back-substituted from their masters.  dolfinx_mpc
    zeroes its target, so each further form of a list is assembled into a matrix and
    vector of its own (its slave diagonal 0) and added.
    """

    def __init__(self, residual, jacobian, u: fem.Function, mpc):
        import dolfinx_mpc

        self._mpc_mod = dolfinx_mpc
        self.F_forms, self.J_forms, self.u, self.mpc = _forms(residual), _forms(jacobian), u, mpc
        self.A = dolfinx_mpc.assemble_matrix(self.J_forms[0], mpc, bcs=[])
        self._A_more = [
            dolfinx_mpc.assemble_matrix(f, mpc, bcs=[], diagval=0.0) for f in self.J_forms[1:]
        ]
        # cell forms on the same spaces get the same sparsity from dolfinx_mpc, which
        # allows PETSc's fast MatAXPY; the nonzero counts are checked on every rank
        same = all(_nonzeros(m) == _nonzeros(self.A) for m in self._A_more)
        same = mpc.function_space.mesh.comm.allreduce(same, op=MPI.LAND)
        self._structure = PETSc.Mat.Structure.SAME_NONZERO_PATTERN
        if not same:
            self._structure = PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN
        V = mpc.function_space
        self.b = la.create_petsc_vector(V.dofmap.index_map, V.dofmap.index_map_bs)
        self._b_more = [self.b.duplicate() for _ in self.F_forms[1:]]
        self.du = la.create_petsc_vector(V.dofmap.index_map, V.dofmap.index_map_bs)

    def residual(self) -> PETSc.Vec:
        self._mpc_mod.assemble_vector(self.F_forms[0], self.mpc, self.b)
        for form, vec in zip(self.F_forms[1:], self._b_more):
            self._mpc_mod.assemble_vector(form, self.mpc, vec)
            with self.b.localForm() as local, vec.localForm() as more:
                local.axpy(1.0, more)  # ghost entries too, before the reverse update
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return self.b

    def jacobian(self) -> PETSc.Mat:
        self._mpc_mod.assemble_matrix(self.J_forms[0], self.mpc, bcs=[], A=self.A)
        for form, mat in zip(self.J_forms[1:], self._A_more):
            self._mpc_mod.assemble_matrix(form, self.mpc, bcs=[], diagval=0.0, A=mat)
            self.A.axpy(1.0, mat, structure=self._structure)
        return self.A

    def vector(self, form: fem.Form) -> PETSc.Vec:
        vec = self.b.duplicate()
        self._mpc_mod.assemble_vector(form, self.mpc, vec)
        vec.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return vec

    def update(self, alpha: float, adjust=None):
        super().update(alpha, adjust)
        self.mpc.backsubstitution(self.u)

    def destroy(self):
        super().destroy()
        for obj in self._A_more + self._b_more:
            obj.destroy()


def _nonzeros(A: PETSc.Mat) -> tuple[float, float]:
    info = A.getInfo(PETSc.Mat.InfoType.LOCAL)
    return info["nz_allocated"], info["nz_used"]


class RowScaling:
    """Left scaling D of Newton's system, D J δ = D F (the same δ): dᵢ = refᵢ/weightᵢ
    where the assembled weight is positive, else 1.  Rows whose entries all carry a
    state-dependent factor (sech² w in the entropy form) are brought back to the size
    of the others, so a non-pivoting LU with an absolute zero-pivot threshold (PETSc's)
    does not take them for zero."""

    def __init__(self, assembler, weight: fem.Form, reference: fem.Form):
        import numpy as np

        self._np = np
        self.assembler, self.weight = assembler, weight
        ref = assembler.vector(reference)
        self._ref = ref.getArray().copy()
        ref.destroy()
        self.d = assembler.b.duplicate()

    def __call__(self) -> PETSc.Vec:
        """The scaling at the current state (assembled now)."""
        np = self._np
        weight = self.assembler.vector(self.weight)
        wt = weight.getArray(readonly=True)
        d = np.ones_like(self._ref)
        ok = (wt > 0) & (self._ref > 0)
        d[ok] = self._ref[ok] / wt[ok]
        weight.destroy()
        self.d.setArray(d)
        return self.d

    def destroy(self):
        self.d.destroy()
