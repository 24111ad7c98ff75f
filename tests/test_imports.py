"""The light modules import without the FEniCSx stack: each is imported in a fresh
Python in which DOLFINx and its companions (and, for most, mpi4py) cannot be imported."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENICSX = ["dolfinx", "ufl", "basix", "ffcx", "petsc4py", "dolfinx_mpc"]
NO_MPI = [*FENICSX, "mpi4py"]

# a meta-path finder, first in line, that refuses the blocked top-level names
BLOCKER = """
import importlib, sys
BLOCKED = set({blocked!r})

class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ImportError(f"{{name}} is blocked in this test")
        return None

sys.meta_path.insert(0, Blocked())
importlib.import_module({module!r})
leaked = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED)
assert not leaked, leaked
print("imported")
"""


def import_blocked(module: str, blocked: list[str]) -> subprocess.CompletedProcess:
    code = BLOCKER.format(blocked=blocked, module=module)
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )


@pytest.mark.parametrize(
    "module, blocked",
    [
        ("fem_drum", NO_MPI),
        ("fem_drum.scene", NO_MPI),
        ("fem_drum.reference.fd", NO_MPI),
        ("fem_drum.reference.static", NO_MPI),
        ("fem_drum.reference.adapters", NO_MPI),
        ("fem_drum.parallel", NO_MPI),
        ("fem_drum.log", FENICSX),
    ],
)
def test_light_module_imports_without_fenicsx(module, blocked):
    proc = import_blocked(module, blocked)
    assert proc.returncode == 0 and "imported" in proc.stdout, proc.stderr


CONTROLLER = ROOT / "fem_drum" / "timestepping" / "controller.py"


def test_step_controller_imports_without_fenicsx():
    proc = import_blocked("fem_drum.timestepping.controller", NO_MPI)
    assert proc.returncode == 0 and "imported" in proc.stdout, proc.stderr


def test_the_blocker_blocks():
    """The check above can fail: with DOLFINx blocked, importing it fails."""
    proc = import_blocked("dolfinx.fem", FENICSX)
    assert proc.returncode != 0 and "blocked in this test" in proc.stderr


@pytest.mark.parametrize(
    "statement",
    ["from fem_drum.timestepping import Simulation", "from fem_drum.discretisation import *"],
)
def test_without_dolfinx_the_error_says_how_to_get_it(statement):
    """Without DOLFINx the heavy modules fail with fem-drum's message (which names
    scripts/fenicsx-env), not with a bare ImportError from deep inside."""
    code = BLOCKER.format(blocked=FENICSX, module="fem_drum").replace(
        "importlib.import_module('fem_drum')", statement
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode != 0
    assert "fem-drum needs DOLFINx >= 0.9" in proc.stderr, proc.stderr
    assert "scripts/fenicsx-env" in proc.stderr


def test_library_warnings_print_once_under_mpirun():
    """A script that never calls fem_drum.log.configure gets Python's last-resort
    handler; under mpirun a warning from fem-drum must still appear once, not once per
    rank (records marked all_ranks excepted)."""
    code = (
        "from fem_drum.log import get_logger\n"
        "get_logger('simulation').warning('once only')\n"
        "get_logger('simulation').warning('every rank', extra={'all_ranks': True})\n"
    )
    proc = subprocess.run(
        ["mpirun", "-n", "2", sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("once only") == 1, proc.stderr
    assert proc.stderr.count("every rank") == 2, proc.stderr
