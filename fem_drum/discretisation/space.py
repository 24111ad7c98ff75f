"""The discrete spaces of a scene: mesh, mixed P_k × P_k space, periodic constraint.

:class:`Discretisation` knows where the degrees of freedom are — which entries of the
mixed vector u = (ψ, μ) are ψ and μ, which of them this rank owns, which are slaves of
the periodic constraint — and computes the diagnostics that only need that: ψ's range,
the gathered field (independent of the partition), the domain's volume.  It knows
nothing of the equations (those are :mod:`fem_drum.formulations`) or of time.
"""

from __future__ import annotations

import basix.ufl
import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fem_drum.discretisation.mesh import build_mesh
from fem_drum.scene import Domain


def quadrature_degree(degree: int) -> int:
    """Quadrature degree used for every integral: 2k + 2 for P_k.

    Exact for the mass terms and the polynomial drive with c ≠ 0 at k = 1 (degree 4:
    q ψ v), and accurate for the transcendental artanh/log terms; fixed explicitly so
    that FFCx never estimates a huge degree from the nonlinear expressions.
    """
    return 2 * degree + 2


class Discretisation:
    """Mesh, spaces and degree-of-freedom bookkeeping of a domain.

    ``u`` is the mixed unknown (ψ, μ) on ``W`` (the MPC's space for periodic 2D
    domains); ``psi_space`` and ``mu_space`` are the collapsed subspaces.
    """

    def __init__(
        self,
        domain: Domain,
        comm: MPI.Comm = MPI.COMM_WORLD,
        mesh=None,
        qdeg: int | None = None,
    ):
        self.domain, self.comm = domain, comm
        self.mesh = build_mesh(domain, comm) if mesh is None else mesh
        el = basix.ufl.element("Lagrange", self.mesh.basix_cell(), domain.degree)
        W = fem.functionspace(self.mesh, basix.ufl.mixed_element([el, el]))
        self.mpc = None
        if domain.dim == 2:  # periodic in y: Newton on the constrained space
            from fem_drum.discretisation.periodic import periodic_constraint

            self.mpc = periodic_constraint(W, domain.L)
            W = self.mpc.function_space
        self.W = W
        self.psi_space, self.psi_map = self.W.sub(0).collapse()
        self.mu_space, self.mu_map = self.W.sub(1).collapse()
        self.u = fem.Function(self.W, name="u")
        degree = self.W.sub(0).element.basix_element.degree
        self.dx = ufl.Measure(
            "dx",
            domain=self.mesh,
            metadata={"quadrature_degree": qdeg or quadrature_degree(degree)},
        )
        self.x = ufl.SpatialCoordinate(self.mesh)[0]
        self.volume = comm.allreduce(
            fem.assemble_scalar(fem.form(fem.Constant(self.mesh, 1.0) * self.dx)),
            op=MPI.SUM,
        )
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        psi_map = np.asarray(self.psi_map)
        # owned ψ entries: indices into u's array, and into the collapsed ψ space
        self.psi_owned = psi_map[psi_map < n_owned]
        self.psi_owned_V = np.flatnonzero(psi_map < n_owned)
        mu_map = np.asarray(self.mu_map)
        self.mu_owned = mu_map[mu_map < n_owned]
        self.mu_owned_V = np.flatnonzero(mu_map < n_owned)

    @property
    def dofs(self) -> int:
        """The global number of unknowns of the mixed space."""
        return self.W.dofmap.index_map.size_global * self.W.dofmap.index_map_bs

    def free_psi_dofs(self) -> np.ndarray:
        """Owned ψ entries of u that Newton updates itself (slaves follow their masters)."""
        free = self.psi_owned
        if self.mpc is not None:
            free = free[~np.isin(free, self.mpc.slaves)]
        return free

    # ------------------------------------------------------------------ state
    def psi(self, name: str = "psi") -> fem.Function:
        """ψ as a function on the collapsed space (a copy of the current state)."""
        out = fem.Function(self.psi_space, name=name)
        out.x.array[:] = self.u.x.array[self.psi_map]
        return out

    def mu(self, name: str = "mu") -> fem.Function:
        out = fem.Function(self.mu_space, name=name)
        out.x.array[:] = self.u.x.array[self.mu_map]
        return out

    def set_state(self, psi_values: np.ndarray, mu_values: np.ndarray) -> None:
        """u ← (ψ, μ) from arrays on the collapsed spaces; ghosts and slaves refreshed."""
        self.u.x.array[self.psi_map] = psi_values
        self.u.x.array[self.mu_map] = mu_values
        self.u.x.scatter_forward()
        if self.mpc is not None:
            self.mpc.backsubstitution(self.u)

    def interpolate_psi(self, f, mean: float | None = None) -> fem.Function:
        """ψ₀ = the interpolant of f(x) on the ψ space, refused unless strictly inside
        (−1, 1) on every rank.

        With ``mean`` (the scene's composition, for mean + noise), ψ₀ is shifted by
        the constant ∫ψ₀ dx/|Ω| − mean, so that ∫ψ₀ dx = mean·|Ω| to rounding: ∫ψ dx
        (the test function v = 1, with this discretisation's quadrature, exact for
        P_k) is what the scheme conserves, constants lie in P_k, and the interpolated
        noise alone has a mean of order amplitude/√cells.  The shift is the same
        number on every rank (one global sum)."""
        psi0 = fem.Function(self.psi_space)
        psi0.interpolate(f)
        if mean is not None:
            integral = self.comm.allreduce(
                fem.assemble_scalar(fem.form(psi0 * self.dx)), op=MPI.SUM
            )
            psi0.x.array[:] -= integral / self.volume - mean
        inside = bool(np.all(np.abs(psi0.x.array) < 1))  # ghosts too: one answer per rank
        if not self.comm.allreduce(inside, op=MPI.LAND):
            if mean is not None:
                from fem_drum.scene import SceneError

                raise SceneError(
                    f"scene.initial.amplitude is not allowed: ψ₀ = mean + noise, shifted to "
                    f"the mean {mean} on the mesh, leaves (-1, 1); lower the amplitude"
                )
            raise ValueError("initial ψ must lie strictly inside (-1, 1)")
        return psi0

    def project_mu(self, psi0: fem.Function, local, grad_psi=None) -> fem.Function:
        """μ₀, the L² projection of ``local`` − ∇²ψ₀ (``local`` a UFL expression,
        the formulation's f′(ψ₀) or its log-free counterpart), by a direct solve.
        ``grad_psi``: ∇ψ₀ as UFL where ``psi0`` holds another unknown (default ∇psi0).

        On a periodic domain the projection is made on the constrained space (the same
        periodic constraint as the state's): ∫ ∇ψ₀·∇w is then the weak −∇²ψ₀ across
        the seam y = 0 ≡ L too, where the unconstrained projection had the natural
        boundary term of a wall instead (μ₀ jumped by about 1 at the seam)."""
        from dolfinx.fem.petsc import LinearProblem

        grad = ufl.grad(psi0) if grad_psi is None else grad_psi
        dx = self.dx
        lu = "mumps" if self.comm.size > 1 else "petsc"
        options = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": lu}
        if self.mpc is not None:
            return self._project_mu_periodic(local, grad, options)
        m, w = ufl.TrialFunction(self.mu_space), ufl.TestFunction(self.mu_space)
        rhs = (local * w + ufl.inner(grad, ufl.grad(w))) * dx
        problem = LinearProblem(m * w * dx, rhs, bcs=[], petsc_options=options)
        mu0 = problem.solve()
        problem.solver.destroy()
        return mu0

    def _project_mu_periodic(self, local, grad, options) -> fem.Function:
        """The projection on the mixed space under its periodic constraint (the first
        component, projected from zero, is discarded)."""
        import dolfinx_mpc

        p, m = ufl.TrialFunctions(self.W)
        q, w = ufl.TestFunctions(self.W)
        dx = self.dx
        lhs = (p * q + m * w) * dx
        rhs = (local * w + ufl.inner(grad, ufl.grad(w))) * dx
        problem = dolfinx_mpc.LinearProblem(lhs, rhs, self.mpc, bcs=[], petsc_options=options)
        solution = problem.solve()
        problem.solver.destroy()
        mu0 = fem.Function(self.mu_space)
        mu0.x.array[:] = solution.x.array[self.mu_map]
        return mu0

    def owned_psi(self) -> np.ndarray:
        """A copy of the owned ψ values."""
        return self.u.x.array[self.psi_owned].copy()

    # ------------------------------------------------------------- diagnostics
    def psi_range(self) -> tuple[float, float]:
        vals = self.u.x.array[self.psi_owned]
        lo = self.comm.allreduce(float(vals.min(initial=np.inf)), op=MPI.MIN)
        hi = self.comm.allreduce(float(vals.max(initial=-np.inf)), op=MPI.MAX)
        return lo, hi

    def max_abs(self, field: str = "mu") -> float:
        """max |μ| (or |ψ|) over all ranks."""
        arr = self.u.x.array[self.mu_map if field == "mu" else self.psi_map]
        return self.comm.allreduce(float(np.max(np.abs(arr), initial=0.0)), op=MPI.MAX)

    def gather(self, field: str = "psi") -> tuple[np.ndarray, np.ndarray]:
        """Coordinates (n, gdim) and values of every owned ψ (or μ) degree of freedom,
        gathered on all ranks and sorted by (x, y) — independent of the partition."""
        gdim = self.mesh.geometry.dim
        if field == "psi":
            owned_V, owned_W, space = self.psi_owned_V, self.psi_owned, self.psi_space
        else:
            owned_V, owned_W, space = self.mu_owned_V, self.mu_owned, self.mu_space
        coords = space.tabulate_dof_coordinates()[owned_V, :gdim]
        vals = self.u.x.array[owned_W]
        coords = np.vstack(self.comm.allgather(coords))
        vals = np.concatenate(self.comm.allgather(vals))
        keys = np.round(coords / (1e-9 + self.domain.h * 1e-6)).astype(np.int64)
        order = np.lexsort(keys.T[::-1])
        return coords[order], vals[order]
