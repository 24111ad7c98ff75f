"""Newton in an unbounded unknown w = artanh ψ stops at the rounding floor
(``stall_tol``): a node whose w the residual does not determine beyond rounding (a
saturated core's edge) is converged when ψ no longer moves, and only then.  Nodes that
stay saturated through a step do not count towards the cap on |δw| (``cap_exempt``);
a node that enters or leaves saturation still does."""

from types import SimpleNamespace

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.solver.newton import NewtonSolver

DIRECT = {"ksp_type": "preonly", "pc_type": "lu"}


class NoisyDiagonal:
    """F_i(u) = d_i (u_i − target_i) + noise_i: a diagonal system whose residual carries
    uniform rounding noise of size ``noise`` (serial, one rank)."""

    def __init__(self, d, target, noise, seed=1):
        self.d, self.target, self.noise = np.asarray(d, float), np.asarray(target, float), noise
        self.rng = np.random.default_rng(seed)
        n = self.d.size
        self.A = PETSc.Mat().createAIJ((n, n), nnz=1, comm=MPI.COMM_SELF)
        for i, di in enumerate(self.d):
            self.A.setValue(i, i, di)
        self.A.assemble()
        self.b, self.du = self.A.createVecLeft(), self.A.createVecRight()
        # the start: the target, off by 0.1 in every entry (one capped step away)
        self.u = SimpleNamespace(x=SimpleNamespace(array=self.target - 0.1))

    def residual(self):
        u = self.u.x.array
        r = self.d * (u - self.target) + self.noise * self.rng.uniform(-1, 1, u.size)
        self.b.setArray(r)
        return self.b

    def jacobian(self):
        return self.A

    def update(self, alpha, adjust=None):
        self.u.x.array[:] -= alpha * self.du.getArray(readonly=True)
        if adjust is not None:
            adjust(self.u.x.array)


def newton(asm, stall_tol, cap_exempt=None):
    return NewtonSolver(
        asm,
        MPI.COMM_SELF,
        np.empty(0, np.int64),
        DIRECT,
        stol=1e-11,
        atol=0.0,
        max_it=60,
        jacobian="every_iteration",
        capped=np.arange(asm.d.size),
        cap=2.0,
        residual_test=False,
        relative_stol=True,
        stall_tol=stall_tol,
        cap_exempt=cap_exempt,
    )


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="a serial system of two unknowns")
def test_a_core_edge_node_at_the_rounding_floor_is_converged():
    # u1 = 200 is a core (sech² 200 ~ e^{−400}): its row is 1e-7 strong, so rounding
    # noise 1e-13 in F moves it by ~1e-6 per iteration, above stol·200 = 2e-9
    asm = NoisyDiagonal([1.0, 1e-7], [0.5, 200.0], 1e-13)
    plain = newton(asm, None).solve()
    assert not plain.converged and plain.iterations == 60
    asm.u.x.array[:] = asm.target - 0.1
    result = newton(asm, 1e-7).solve()
    assert result.converged and "stalled" in result.reason
    # the first full step lands within the noise; then stall_window steps of wander
    assert result.iterations < 60
    assert abs(asm.u.x.array[1] - 200.0) < 1e-4 and abs(asm.u.x.array[0] - 0.5) < 1e-12


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="a serial system of two unknowns")
def test_a_wandering_free_node_is_not_converged():
    # the same noise on a free node (u0 = 0.5, sech² ≈ 0.79) moves ψ by ~1e-5: not rounding
    asm = NoisyDiagonal([1e-8, 1.0], [0.5, 200.0], 1e-13)
    result = newton(asm, 1e-7).solve()
    assert not result.converged


def test_stall_tol_needs_a_capped_unknown():
    asm = NoisyDiagonal([1.0], [0.5], 0.0) if MPI.COMM_WORLD.size == 1 else None
    if asm is None:
        pytest.skip("a serial system")
    with pytest.raises(ValueError, match="stall_tol"):
        NewtonSolver(asm, MPI.COMM_SELF, np.empty(0, np.int64), DIRECT, stall_tol=1e-7)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="a serial system of two unknowns")
def test_a_step_within_a_saturated_core_is_not_capped():
    # u1 from -300 to -3000: saturated before and after, its row linear (as a core's);
    # capped at 2 the whole step is scaled by 2/2700 and 60 iterations do not get there
    asm = NoisyDiagonal([1.0, 1.0], [0.5, -3000.0], 0.0)
    asm.u.x.array[:] = [0.4, -300.0]
    assert not newton(asm, None).solve().converged
    asm.u.x.array[:] = [0.4, -300.0]
    result = newton(asm, None, cap_exempt=20.0).solve()
    # one full (exact) step, then the increment test
    assert result.converged and result.iterations == 2
    np.testing.assert_allclose(asm.u.x.array, asm.target, rtol=1e-15)


@pytest.mark.skipif(MPI.COMM_WORLD.size > 1, reason="a serial system of two unknowns")
def test_a_node_leaving_saturation_stays_capped():
    # u1 from -300 to -5 leaves the core: the cap applies, 2 per iteration
    asm = NoisyDiagonal([1.0, 1.0], [0.5, -5.0], 0.0)
    asm.u.x.array[:] = [0.4, -300.0]
    result = newton(asm, None, cap_exempt=20.0).solve()
    assert not result.converged
    assert asm.u.x.array[1] == pytest.approx(-300.0 + 2.0 * 60, rel=1e-12)


def test_cap_exempt_needs_a_cap():
    asm = NoisyDiagonal([1.0], [0.5], 0.0) if MPI.COMM_WORLD.size == 1 else None
    if asm is None:
        pytest.skip("a serial system")
    with pytest.raises(ValueError, match="cap_exempt"):
        NewtonSolver(asm, MPI.COMM_SELF, np.empty(0, np.int64), DIRECT, cap_exempt=20.0)
