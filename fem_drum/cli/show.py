"""``fem-drum show``: the resolved scene, its equation, domain, size and schedule."""

from __future__ import annotations

from fem_drum.cli.common import EXIT_OK, add_command, load_scene, scene_arguments


def add_parser(subparsers) -> None:
    parser = add_command(subparsers, "show", help="print the resolved scene, its equation and size")
    scene_arguments(parser)
    parser.set_defaults(func=run, petsc=True)


def run(args) -> int:
    from mpi4py import MPI

    from fem_drum.discretisation import build_mesh
    from fem_drum.physics import Physics
    from fem_drum.scene.formulation import choose_formulation

    scene = load_scene(args.scene, args.set)
    work = scene.dimensionless()
    physics = Physics.from_scene(work.model, work.domain)
    msh = build_mesh(work.domain, MPI.COMM_WORLD)
    import basix.ufl
    from dolfinx import fem

    el = basix.ufl.element("Lagrange", msh.basix_cell(), work.domain.degree)
    V = fem.functionspace(msh, el)
    n = V.dofmap.index_map.size_global
    cells = msh.topology.index_map(msh.topology.dim).size_global
    if MPI.COMM_WORLD.rank == 0:
        print(scene.to_toml())
        if scene.units is not None:
            u = scene.units
            print("# in the paper's units (eq. 20):\n" + work.to_toml())
            print(
                f"units: length {u.length}, time {u.time}; one dimensionless length = "
                f"{u.length_scale:.6g} {u.length}, one dimensionless time = "
                f"{u.time_scale:.6g} {u.time}; run folders are written in {u.length}, {u.time}; "
                "the lines below are in the paper's units"
            )
        print(f"equation: {physics.equation()}")
        print(f"active terms: {', '.join(physics.terms())}")
        d = work.domain
        lo, hi = physics.interval
        where = f"[{lo:g}, {hi:g}]" + ("" if d.L is None else f" x [0, {d.L:g}) periodic in y")
        if d.surface.depth != 0:
            where += (
                f" (free surface at depth {d.surface.depth:g} from the axis, "
                f"filling {d.surface.filling:.4g})"
            )
        kind = d.mesh_file or ("interval" if d.dim == 1 else f"{d.cell} {d.cells()}")
        print(f"domain: {where}; mesh: {kind}, {cells} cells, h = {d.h:g}")
        choice = choose_formulation(work)
        first = "w = artanh ψ" if choice.name == "entropy" else "ψ"
        print(choice.line())
        print(
            f"unknowns: {2 * n} (P{d.degree} x P{d.degree}: {first} and μ, {n} each"
            + (", before the periodic identification)" if d.dim == 2 else ")")
        )
        t = work.time
        print(
            f"time: backward Euler to t = {t.t_end:g}, dt = {t.dt:g}"
            + (f", adaptive (tol = {t.tol:g}, dt_max = {t.dt_max})" if t.adaptive else "")
        )
        out = work.output
        print(
            f"output: {out.folder}; fields at {list(out.times) or 'no times'}; "
            f"time series {'on' if out.timeseries else 'off'}"
        )
    return EXIT_OK
