"""The accuracy presets keep their promises (issue 16, Deliver 4).

Each ``time.accuracy`` preset promises a max time error on two benchmark problems
(:data:`fem_drum.scene.presets.PROMISES`).  The 1D promise is checked here in the
default suite; the 2D break-up promise (the Fig. 4 scene with L = 32 to t = 1200,
minutes) is marked slow (``make test-presets``).

The references are Richardson extrapolations of fixed-step BDF2 on the same mesh, so
only time errors are measured.  Each reference's own error is estimated from a third,
coarser run (the same extrapolation one level down, an over-estimate for an order-2
method) and must lie far below the smallest promise it checks.
"""

from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.scene import ACCURACY_PRESETS, Scene, SceneError
from fem_drum.scene.presets import PROMISES
from fem_drum.timestepping import Simulation

pytestmark = pytest.mark.mpi

RADIAL = {  # the 1D benchmark of docs/performance.md, "Presets"
    "domain": {"R": 4.0, "h": 0.1},
    "model": {"a": 0.03, "b": 0.9},
    "initial": {"mean": 0.0},
    "solver": {"stol": 1e-12, "atol": 1e-13},  # Newton well below the smallest promise
}
BREAKUP = {  # the Fig. 4 scene on L = 32, inside the band break-up at t = 1200
    "domain": {"R": 4.0, "L": 32.0, "h": 0.5},
    "model": {"a": 0.03, "b": 0.9},
    "initial": {"seed": 1, "amplitude": 0.05},
}


def final_psi(comm, base: dict, t_end: float, **time):
    scene = Scene.from_dict({**base, "time": {"t_end": t_end, **time}})
    sim = Simulation(scene, comm)
    sim.advance(t_end)
    psi = sim.gather()[1]
    steps = len(sim.records) - 1
    sim.close()
    return psi, steps


def richardson(comm, base, t_end, dt):
    """BDF2 at dt and dt/2 extrapolated, and an estimate of its error (the same from
    2dt and dt)."""
    coarse, mid, fine = (
        final_psi(comm, base, t_end, scheme="bdf2", dt=step)[0] for step in (2 * dt, dt, dt / 2)
    )
    ref = fine + (fine - mid) / 3.0
    return ref, float(np.max(np.abs(ref - (mid + (mid - coarse) / 3.0))))


@pytest.fixture(scope="module")
def radial_reference():
    return richardson(MPI.COMM_WORLD, RADIAL, 10.0, 0.01)


@pytest.fixture(scope="module")
def breakup_reference():
    return richardson(MPI.COMM_WORLD, BREAKUP, 1200.0, 0.5)


@pytest.mark.parametrize("name", sorted(ACCURACY_PRESETS))
def test_each_preset_keeps_its_1d_promise(comm, radial_reference, name):
    ref, ref_error = radial_reference
    promise = PROMISES[name][0]
    assert ref_error < 1e-2 * promise, ref_error
    psi, steps = final_psi(comm, RADIAL, 10.0, accuracy=name)
    error = float(np.max(np.abs(psi - ref)))
    assert error <= promise, (name, error, steps)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(ACCURACY_PRESETS))
def test_each_preset_keeps_its_breakup_promise(comm, breakup_reference, name):
    ref, ref_error = breakup_reference
    promise = PROMISES[name][1]
    assert ref_error < 0.1 * promise, ref_error
    psi, steps = final_psi(comm, BREAKUP, 1200.0, dt=0.05, accuracy=name)
    error = float(np.max(np.abs(psi - ref)))
    assert error <= promise, (name, error, steps)


def test_presets_choose_the_scheme_and_explicit_values_win():
    scene = Scene.from_dict({"time": {"accuracy": "default"}})
    assert scene.time.scheme == ACCURACY_PRESETS["default"]["scheme"]
    assert scene.time.adaptive and scene.time.tol == ACCURACY_PRESETS["default"]["tol"]
    # an explicit scheme wins like any explicit value (the promise then no longer holds)
    scene = Scene.from_dict({"time": {"accuracy": "draft", "scheme": "backward_euler"}})
    assert scene.time.scheme == "backward_euler"
    assert scene.time.dt_max == ACCURACY_PRESETS["draft"]["dt_max"]
    for scheme in ("theta", "petsc"):
        with pytest.raises(SceneError, match="time.accuracy"):
            Scene.from_dict({"time": {"accuracy": "draft", "scheme": scheme}})


def test_python_time_with_accuracy_takes_the_preset():
    """Time(accuracy=...) from Python: fields left at their defaults take the preset's
    values (they stayed at the defaults before, so the name did nothing); explicit ones
    win; a Time built from it by dataclasses.replace keeps them."""
    import dataclasses

    from fem_drum.scene import Time

    time = Time(accuracy="reference", t_end=5.0)
    preset = ACCURACY_PRESETS["reference"]
    assert {k: getattr(time, k) for k in preset} == preset
    time = Time(accuracy="default", tol=3e-5)
    assert time.tol == 3e-5 and time.scheme == "bdf2"
    assert dataclasses.replace(time, t_end=7.0).tol == 3e-5
    assert Scene.from_dict(Scene(time=time).to_dict()).time == time


def test_a_restart_of_a_backward_euler_preset_run_says_how_to_continue():
    """A run folder written when the presets chose backward Euler: restarting it with the
    same scene (the preset now chooses BDF2) is refused, and the message says how to
    continue it."""
    from fem_drum.scene.restart import check_restart

    old = Scene.from_dict({"time": {"accuracy": "draft", "scheme": "backward_euler"}}).to_dict()
    new = Scene.from_dict({"time": {"accuracy": "draft"}}).to_dict()
    with pytest.raises(SceneError, match="set time.scheme = 'backward_euler' to continue"):
        check_restart(old, new)
