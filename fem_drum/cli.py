"""Command line: ``fem-drum`` or ``python3 -m fem_drum``."""

import argparse
import sys

from fem_drum import __version__


def _dist_version(name, module) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return getattr(module, "__version__", None) or version(name)
    except PackageNotFoundError:
        return "unknown"


def _info() -> int:
    import basix
    import dolfinx
    import dolfinx_mpc
    import ffcx
    import ufl
    from mpi4py import MPI
    from petsc4py import PETSc

    comm = MPI.COMM_WORLD
    if comm.rank == 0:
        rows = [
            ("fem-drum", __version__),
            ("python", sys.version.split()[0]),
            ("dolfinx", dolfinx.__version__),
            ("dolfinx_mpc", _dist_version("dolfinx_mpc", dolfinx_mpc)),
            ("basix", basix.__version__),
            ("ffcx", ffcx.__version__),
            ("ufl", ufl.__version__),
            ("petsc", ".".join(map(str, PETSc.Sys.getVersion()))),
            ("mpi", MPI.Get_library_version().splitlines()[0].strip()),
            ("ranks", str(comm.size)),
        ]
        for name, value in rows:
            print(f"{name:12s} {value}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fem-drum",
        description="Segregation of granular mixtures in a rotating drum (Puri-Hayakawa model).",
    )
    parser.add_argument("--version", action="version", version=f"fem-drum {__version__}")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("info", help="print the versions of the FEniCSx stack in use")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "info":
        return _info()
    parser.print_help()
    return 0
