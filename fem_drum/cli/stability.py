"""``fem-drum stability``: the steady radial state, σ(k) of its axial modes, the bands."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from fem_drum.cli.common import EXIT_FAILURE, EXIT_OK, add_command, load_scene, log, scene_arguments

MAX_MODES = 2000  # periodic modes listed (L / λ); beyond, the table is left out


def add_parser(subparsers) -> None:
    parser = add_command(
        subparsers,
        "stability",
        help="steady radial state, dispersion relation σ(k) of axial modes, band wavelength",
    )
    scene_arguments(parser)
    parser.add_argument(
        "-o", "--out", default="out/stability", help="folder for dispersion.csv/.png, profile.csv"
    )
    parser.add_argument("--points", type=int, default=24, help="wavenumbers sampled (default 24)")
    parser.add_argument(
        "--lambda0",
        choices=("auto", "pencil", "walls", "contacts"),
        default="auto",
        help="how λ₀ (and so k_c and the regime) is computed: auto (default) places the "
        "contacts of cores that saturate far enough, takes other saturated cores as walls, "
        "the pencil elsewhere",
    )
    parser.set_defaults(func=run, petsc=True)


def run(args) -> int:
    import numpy as np
    from mpi4py import MPI

    from fem_drum import stability
    from fem_drum.runfolder import prepare_folder, write_columns
    from fem_drum.scene import SceneError

    scene = load_scene(args.scene, args.set)
    if not 4 <= args.points <= 10_000:  # one eigenproblem each
        raise SceneError(f"--points {args.points}: 4 to 10000 wavenumbers")
    comm = MPI.COMM_WORLD
    problem = stability.RadialStability(scene, comm, lambda0_method=args.lambda0)
    try:
        problem.steady_state()
    except stability.SteadyStateError as exc:
        if comm.rank == 0:
            print(f"fem-drum: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    moved = problem.stabilise()
    d = problem.dispersion(points=args.points)
    L = problem.scene.domain.L
    if L and d.k_cut * L / (2 * math.pi) > MAX_MODES:  # one eigenproblem per mode
        log.warning(
            f"L = {L:g} holds more than {MAX_MODES} periodic modes below k_c: "
            "their table is left out"
        )
        L = None
    lines = stability.report(problem, d, L)
    modes = stability.periodic_modes(problem, L, d.k_cut) if L and d.k_cut > 0 else None
    out = prepare_folder(args.out, comm)
    write_columns(out / "dispersion.csv", {"k": d.k, "sigma": d.sigma}, comm)
    profile = {"x": d.x, "psi_s": d.psi_s, "phi": d.phi}
    if d.unknown != "psi":  # the unknown itself (ψ_s rounds to ±1 in saturated cores)
        profile = {"x": d.x, "psi_s": d.psi_s, f"{d.unknown}_s": d.unknown_s, "phi": d.phi}
    write_columns(out / "profile.csv", profile, comm)
    used = problem.lambda0_used()
    if used == "contacts":  # the contact-fitted state: its nodes, ψ, and where its cores are
        fitted = problem.contacts().state
        xs = [x for x, _ in fitted.regions]
        ps = [p for _, p in fitted.regions]
        regions = [np.full(x.size, i) for i, x in enumerate(xs)]
        cols = {
            "region": np.concatenate(regions),
            "x": np.concatenate(xs),
            "psi": np.concatenate(ps),
        }
        write_columns(out / "contacts.csv", cols, comm)
    if comm.rank == 0:
        from fem_drum import viz

        if moved:
            log.info("the Newton state was radially unstable: followed the dynamics off it")
        print("\n".join(lines))
        if used != "pencil" and d.lambda0 > 0 and np.nanmax(d.sigma, initial=-np.inf) > 0:
            log.warning(
                f"λ₀ by {used} is positive, so no axial mode grows, but the w pencil on "
                f"this mesh has σ up to {np.nanmax(d.sigma):+.3g}: its saturated rates are "
                "not resolved (docs/stability.md)"
            )
        title = f"{Path(args.scene).name}: {d.regime}"
        viz.save(viz.dispersion_figure(d, title, modes), out / "dispersion.png")
        log.info(f"wrote {out}/dispersion.csv, profile.csv, dispersion.png")
    problem.destroy()
    return EXIT_OK
