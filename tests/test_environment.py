"""The FEniCSx environment works: JIT, mixed spaces, periodic MPC, XDMF, MPI."""

import subprocess
import sys

import numpy as np
import pytest
import ufl
from dolfinx import fem, io, mesh
from dolfinx.fem.petsc import assemble_vector
from mpi4py import MPI

import fem_drum


def test_version_and_cli():
    out = subprocess.run(
        [sys.executable, "-m", "fem_drum", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"fem-drum {fem_drum.__version__}"


def test_import_error_names_dolfinx():
    code = (
        "import sys; sys.modules['dolfinx'] = None\n"
        "import fem_drum.parallel\n"
        "try:\n    fem_drum.parallel.require_dolfinx()\nexcept ImportError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "DOLFINx >= 0.9" in out.stdout
    # and the finite-element modules say it themselves when imported without DOLFINx
    code = "import sys; sys.modules['dolfinx'] = None\nimport fem_drum.discretisation\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode != 0 and "fem-drum needs DOLFINx >= 0.9" in proc.stderr


@pytest.mark.mpi
def test_form_jit_compiles_and_integrates(comm):
    msh = mesh.create_unit_square(comm, 8, 8)
    V = fem.functionspace(msh, ("Lagrange", 2))
    u = fem.Function(V)
    u.interpolate(lambda x: x[0] ** 2 + x[1])
    form = fem.form(u * ufl.dx(metadata={"quadrature_degree": 4}))
    value = comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)
    assert value == pytest.approx(1.0 / 3.0 + 0.5, rel=1e-12)


@pytest.mark.mpi
def test_mixed_p1_p1_space(comm):
    import basix.ufl

    msh = mesh.create_interval(comm, 16, [-4.0, 4.0])
    p1 = basix.ufl.element("Lagrange", msh.basix_cell(), 1)
    W = fem.functionspace(msh, basix.ufl.mixed_element([p1, p1]))
    V0, map0 = W.sub(0).collapse()
    V1, map1 = W.sub(1).collapse()
    n_global = W.dofmap.index_map.size_global * W.dofmap.index_map_bs
    assert n_global == 2 * 17
    assert V0.dofmap.index_map.size_global == 17 == V1.dofmap.index_map.size_global
    assert set(map0).isdisjoint(map1)


@pytest.mark.mpi
def test_periodic_constraint_ties_y0_to_yL(comm):
    import dolfinx_mpc

    L = 3.0
    msh = mesh.create_rectangle(comm, [[-1.0, 0.0], [1.0, L]], [4, 6])
    V = fem.functionspace(msh, ("Lagrange", 1))

    def top(x):
        return np.isclose(x[1], L)

    def to_bottom(x):
        y = x.copy()
        y[1] -= L
        return y

    mpc = dolfinx_mpc.MultiPointConstraint(V)
    mpc.create_periodic_constraint_geometrical(V, top, to_bottom, [])
    mpc.finalize()
    # Solve a Helmholtz problem with a y-asymmetric source: periodicity is not implied
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    x = ufl.SpatialCoordinate(msh)
    a = (ufl.inner(ufl.grad(u), ufl.grad(v)) + u * v) * ufl.dx
    rhs = (1 + x[1] + x[0] ** 2) * v * ufl.dx
    problem = dolfinx_mpc.LinearProblem(
        a, rhs, mpc, bcs=[], petsc_options={"ksp_type": "preonly", "pc_type": "lu"}
    )
    uh = problem.solve()
    uh.x.scatter_forward()
    # compare values at y = 0 and y = L for the same x, gathered over ranks
    coords = V.tabulate_dof_coordinates()
    n_owned = V.dofmap.index_map.size_local
    pts = coords[:n_owned]
    vals = uh.x.array[:n_owned]
    gathered = comm.allgather((pts, vals))
    pts = np.vstack([g[0] for g in gathered])
    vals = np.concatenate([g[1] for g in gathered])
    bottom = {round(p[0], 8): val for p, val in zip(pts, vals) if abs(p[1]) < 1e-10}
    top_vals = {round(p[0], 8): val for p, val in zip(pts, vals) if abs(p[1] - L) < 1e-10}
    assert len(bottom) == 5 and bottom.keys() == top_vals.keys()
    diff = max(abs(bottom[k] - top_vals[k]) for k in bottom)
    assert diff < 1e-12
    spread = max(bottom.values()) - min(bottom.values())
    assert spread > 1e-3  # the field is not trivially constant


@pytest.mark.mpi
def test_xdmf_written_and_read_back(comm, shared_tmp):
    meshio = pytest.importorskip("meshio")
    msh = mesh.create_rectangle(comm, [[-1.0, 0.0], [1.0, 2.0]], [3, 5])
    V = fem.functionspace(msh, ("Lagrange", 1))
    u = fem.Function(V, name="psi")
    u.interpolate(lambda x: np.sin(x[0]) + x[1])
    path = shared_tmp / "f.xdmf"
    with io.XDMFFile(comm, path, "w") as xdmf:
        xdmf.write_mesh(msh)
        xdmf.write_function(u, 0.0)
    comm.barrier()
    if comm.rank == 0:
        with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
            points, _cells = reader.read_points_cells()
            _t, point_data, _ = reader.read_data(0)
        vals = point_data["psi"].ravel()
        assert points.shape[0] == 4 * 6
        np.testing.assert_allclose(vals, np.sin(points[:, 0]) + points[:, 1], atol=1e-12)


@pytest.mark.mpi
def test_collective_assembly_matches_serial(comm):
    """Assemble on comm (n ranks) and on COMM_SELF; global sums agree."""

    def assembled(c):
        msh = mesh.create_rectangle(c, [[-4.0, 0.0], [4.0, 8.0]], [16, 16])
        V = fem.functionspace(msh, ("Lagrange", 1))
        v = ufl.TestFunction(V)
        x = ufl.SpatialCoordinate(msh)
        b = assemble_vector(fem.form(ufl.exp(-(x[0] ** 2)) * ufl.cos(x[1]) * v * ufl.dx))
        from petsc4py import PETSc

        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return b.sum(), b.norm()

    s_par, n_par = assembled(comm)
    s_ser, n_ser = assembled(MPI.COMM_SELF)
    assert s_par == pytest.approx(s_ser, rel=1e-13)
    assert n_par == pytest.approx(n_ser, rel=1e-13)


def test_exit_after_one_rank_used_slepc(tmp_path):
    """A 2-rank job in which only rank 0 uses SLEPc (an eigen solve on COMM_SELF) exits:
    fem-drum initialises SLEPc on every rank at import (fem_drum.parallel.initialise_slepc);
    imported by rank 0 alone, slepc4py left rank 0 in a collective clean-up inside
    PetscFinalize that rank 1 skips, and the job never ended."""
    script = tmp_path / "one_rank_slepc.py"
    script.write_text(
        "from mpi4py import MPI\n"
        "import fem_drum.discretisation  # noqa: F401\n"
        "if MPI.COMM_WORLD.rank == 0:\n"
        "    from slepc4py import SLEPc\n"
        "    eps = SLEPc.EPS().create(MPI.COMM_SELF)\n"
        "    eps.destroy()\n"
        "print(MPI.COMM_WORLD.rank, 'finished', flush=True)\n"
    )
    try:
        proc = subprocess.run(
            ["mpirun", "-n", "2", sys.executable, str(script)],
            capture_output=True,
            text=True,
            timeout=60,
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"the 2-rank job did not exit within 60 s: {exc.stdout!r}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(proc.stdout.split()) == sorted("0 finished 1 finished".split())
