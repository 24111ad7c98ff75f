"""time.scheme = "petsc": PETSc TS on the formulation's semi-discrete forms.

Accuracy against a fine backward Euler reference within what TS's error control
promises, mass, the options database (command line and scene), refusals, the
(−1, 1) domain, checkpoints, the command line, and 2D periodic on two ranks."""

import ctypes
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fem_drum.runfolder.checkpoint import CheckpointError
from fem_drum.scene import Domain, Initial, Model, Scene, SceneError, Solver, Time
from fem_drum.solver.linear import PetscOptionError
from fem_drum.timestepping import Simulation, StepFailure
from fem_drum.timestepping.petsc_ts import TSSimulation

REPO = Path(__file__).resolve().parents[1]
R = 4.0
T = 1.0


def smooth_initial(x):
    """A smooth start with a non-zero mean (so that a relative mass error means something)."""
    return 0.1 + 0.05 * np.cos(1.5 * np.pi * (x[0] + R) / R) + 0.03 * np.sin(np.pi * x[0] / R)


def radial(comm=MPI.COMM_WORLD, h=0.1, **time):
    scene = Scene(
        domain=Domain(R=R, h=h),
        model=Model(a=0.03, b=0.9),
        initial=Initial(function=smooth_initial),
        time=Time(t_end=T, **time),
    )
    return Simulation(scene, comm)


@pytest.fixture
def options():
    """Set PETSc options as the command line would; removed afterwards."""
    opts, keys = PETSc.Options(), []

    def put(key, value=""):
        opts[key] = value
        keys.append(key)

    yield put
    for key in keys:
        if opts.hasName(key):
            opts.delValue(key)


@pytest.fixture(scope="module")
def reference():
    """ψ(T) of backward Euler, Richardson-extrapolated from Δt = 1e-3 and 5e-4 (error
    O(Δt²)), and a bound on its own error: the difference to the extrapolation from
    2e-3 and 1e-3 (whose error is four times as large)."""
    runs = {}
    for dt in (2e-3, 1e-3, 5e-4):
        sim = radial(MPI.COMM_SELF, dt=dt)
        sim.advance(T)
        runs[dt] = sim.profile()[1]
        sim.close()
    fine = 2 * runs[5e-4] - runs[1e-3]
    coarse = 2 * runs[1e-3] - runs[2e-3]
    return fine, float(np.max(np.abs(fine - coarse)))


def ts_run(options, ts_type, tol, times=(0.5, T)):
    options("fem_drum_ts_type", ts_type)
    sim = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=tol, dt=0.01)
    for t in times:
        sim.advance(t)
    return sim


@pytest.mark.parametrize("ts_type", ["bdf", "arkimex", "theta"])
def test_ts_agrees_with_the_reference_and_conserves_mass(options, reference, ts_type):
    """Each accepted step's local error (max norm over ψ) is below time.tol, and the
    problem is dissipative, so the error at T is at most (steps)·tol — plus the
    reference's own error.  100× smaller tol must shrink the error: the global error of
    an order-p method under per-step control scales like tol^(p/(p+1)), ≥ tol^(1/2)
    for p ≥ 1, i.e. ≥ 10× here (asked: ≥ 5×).  ∫ψ: the conservation rows sum to ∫ψ̇,
    linear in U̇, and every TS scheme's U̇ is a linear combination of states whose
    masses are equal, so ∫ψ is kept to rounding (1e-12 relative)."""
    psi_ref, ref_err = reference
    errors = {}
    for tol in (1e-4, 1e-6):
        sim = ts_run(options, ts_type, tol)
        assert sim.ts_type == ts_type and sim.t == T
        steps = len(sim.records) - 1
        err = float(np.max(np.abs(sim.profile()[1] - psi_ref)))
        assert err <= steps * tol + ref_err, (tol, steps, err)
        errors[tol] = err
        m0 = sim.records[0].mass
        drift = max(abs(r.mass - m0) for r in sim.records)
        assert drift <= 1e-12 * abs(m0), drift
        sim.close()
    assert errors[1e-6] < errors[1e-4] / 5, errors


def test_entropy_form(options):
    """The unknown w = artanh ψ: ψ̇ = sech² w ẇ in the DAE; ∫ tanh w restored after each
    step (to 1e-12 relative); against backward Euler of the same form (Richardson,
    Δt = 2e-3 and 1e-3) within steps·tol plus that reference's error (bounded by the
    difference of the two BE runs)."""
    model = Model(a=0.03, b=0.9, formulation="entropy")

    def sim_of(**time):
        scene = Scene(
            domain=Domain(R=R, h=0.1),
            model=model,
            initial=Initial(function=smooth_initial),
            time=Time(t_end=T, **time),
        )
        return Simulation(scene, MPI.COMM_SELF)

    runs = []
    for dt in (2e-3, 1e-3):
        be = sim_of(dt=dt)
        be.advance(T)
        runs.append(be.profile()[1])
        be.close()
    ref, ref_err = 2 * runs[1] - runs[0], float(np.max(np.abs(runs[1] - runs[0])))
    tol = 1e-5
    sim = sim_of(scheme="petsc", adaptive=True, tol=tol, dt=0.01)
    sim.advance(T)
    m0 = sim.records[0].mass
    assert max(abs(r.mass - m0) for r in sim.records) <= 1e-12 * abs(m0)
    steps = len(sim.records) - 1
    assert np.max(np.abs(sim.profile()[1] - ref)) <= steps * tol + ref_err
    sim.close()


def test_output_times_hit_exactly(options):
    sim = ts_run(options, "bdf", 1e-4, times=(0.1, 0.3, 1 / 3, T))
    ts = [r.t for r in sim.records]
    for t in (0.1, 0.3, 1 / 3, T):
        assert t in ts
    assert np.all(np.diff(ts) > 0)
    sim.close()


def test_defaults_and_command_line_type(options, caplog):
    """bdf with basic adaptivity by default; -fem_drum_ts_type takes effect and the log
    says so; time.adaptive = false means fixed steps (adapt none)."""
    sim = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=1e-4)
    assert (sim.ts_type, sim.adapt_type) == ("bdf", "basic")
    assert sim.ts.getSNES().getType() == "newtonls"
    assert sim.ts.getSNES().getKSP().getPC().getType() == "lu"
    assert _lag_jacobian(sim) == sim.scene.solver.max_it + 1  # chord Newton by default
    sim.close()
    every = Scene(
        domain=Domain(R=R, h=0.5),
        time=Time(scheme="petsc"),
        solver=Solver(jacobian="every_iteration"),
    )
    sim = Simulation(every, MPI.COMM_SELF)
    assert _lag_jacobian(sim) == 1
    sim.close()
    fixed = radial(MPI.COMM_SELF, scheme="petsc", dt=0.05)
    assert fixed.adapt_type == "none"
    fixed.advance(0.5)
    assert np.allclose([r.dt for r in fixed.records[1:]], 0.05)
    fixed.close()
    options("fem_drum_ts_type", "arkimex")
    options("fem_drum_ts_adapt_type", "dsp")
    logger = logging.getLogger("fem_drum")
    logger.addHandler(caplog.handler)
    try:
        with caplog.at_level("INFO", logger="fem_drum"):
            sim = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=1e-4)
    finally:
        logger.removeHandler(caplog.handler)
    assert (sim.ts_type, sim.adapt_type) == ("arkimex", "dsp")
    assert "ts_type arkimex, ts_adapt_type dsp" in caplog.text
    sim.close()


def _lag_jacobian(sim) -> int:
    """SNESGetLagJacobian (not wrapped by petsc4py 3.22; PetscInt is 32-bit here)."""
    lag = ctypes.c_int32(0)
    fn = ctypes.CDLL(sim._lib._name).SNESGetLagJacobian
    fn.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32)]
    fn(ctypes.c_void_p(sim.ts.getSNES().handle), ctypes.byref(lag))
    return lag.value


def test_scene_options_and_refusals(options):
    """[solver.petsc] may carry ts_*/snes_* keys; unknown types and keys nobody reads
    are refused, naming them; so are time.accuracy with the petsc scheme and a
    fixed-step advance()."""
    scene = Scene(
        domain=Domain(R=R, h=0.5),
        time=Time(scheme="petsc", adaptive=True, t_end=0.1),
        solver=Solver(petsc={"ts_type": "theta", "snes_linesearch_type": "basic"}),
    )
    sim = Simulation(scene, MPI.COMM_SELF)
    assert sim.ts_type == "theta"
    with pytest.raises(ValueError, match="fixed steps are -fem_drum_ts_adapt_type none"):
        sim.advance(0.1, dt=0.01)
    sim.close()
    for petsc, match in (
        ({"ts_type": "nonsense"}, r"scene.solver.petsc.ts_type = 'nonsense' is not allowed"),
        ({"ts_adapt_typo": "basic"}, r"scene.solver.petsc.ts_adapt_typo is not allowed"),
    ):
        bad = Scene(
            domain=Domain(R=R, h=0.5), time=Time(scheme="petsc"), solver=Solver(petsc=petsc)
        )
        with pytest.raises(PetscOptionError, match=match):
            Simulation(bad, MPI.COMM_SELF)
    with pytest.raises(SceneError, match="time.accuracy"):
        Time(scheme="petsc", accuracy="draft")
    with pytest.raises(SceneError, match="time.scheme"):
        Time(scheme="petsc2")
    options("fem_drum_ts_type", "nonsense")
    with pytest.raises(PetscOptionError, match=r"-fem_drum_ts_type = 'nonsense' is not allowed"):
        radial(MPI.COMM_SELF, scheme="petsc")


def test_ts_and_snes_options_with_fem_drums_own_schemes(options, caplog):
    """With backward Euler or BDF2 fem-drum's Newton runs: a scene's snes_*/ts_* key is
    refused before the run, naming it and the scheme it needs; a command-line one gets a
    warning at the start (PETSc's end-of-run report would come only after the run)."""
    for scheme in ("backward_euler", "bdf2"):
        bad = Scene(
            domain=Domain(R=R, h=0.5),
            time=Time(scheme=scheme),
            solver=Solver(petsc={"snes_type": "newtonls", "ksp_type": "preonly"}),
        )
        with pytest.raises(PetscOptionError, match=r"scene.solver.petsc.snes_type is not allowed"):
            Simulation(bad, MPI.COMM_SELF)
    options("fem_drum_snes_linesearch_type", "bt")
    logger = logging.getLogger("fem_drum")
    logger.addHandler(caplog.handler)
    try:
        with caplog.at_level("WARNING", logger="fem_drum"):
            radial(MPI.COMM_SELF, scheme="bdf2").close()
    finally:
        logger.removeHandler(caplog.handler)
    assert "-fem_drum_snes_linesearch_type: PETSc's TS and SNES options act" in caplog.text


def test_states_outside_the_bounds_are_a_domain_error(options):
    """An IFunction at ψ outside (−1, 1) flags SNES's function domain error; a run whose
    first large steps overshoot (a = 0.1: ψ → 0.99) is retried smaller and ends inside."""
    sim = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=1e-2)
    X = sim.X.copy()
    X.array[sim.disc.free_psi_dofs()[:1]] = 1.5
    F = X.duplicate()
    sim._ifunction(sim.ts, 0.0, X, X.duplicate(), F)
    lib = ctypes.CDLL(sim._lib._name)
    flag = ctypes.c_int(0)
    lib.SNESGetFunctionDomainError.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int)]
    lib.SNESGetFunctionDomainError(ctypes.c_void_p(sim.ts.getSNES().handle), ctypes.byref(flag))
    assert flag.value == 1 and sim.domain_errors == 1
    sim.close()
    strong = Scene(
        domain=Domain(R=R, h=0.1),
        model=Model(a=0.1, b=0.9),
        initial=Initial(amplitude=0.0),
        time=Time(scheme="petsc", adaptive=True, dt=1.0, tol=1e-2, t_end=50.0, dt_max=50.0),
    )
    sim = Simulation(strong, MPI.COMM_SELF)
    sim.advance(50.0)
    lo, hi = sim.psi_range()
    assert sim.domain_errors > 0 and sum(r.rejected for r in sim.records) > 0
    assert -1 < lo and hi < 1 and hi > 0.98
    sim.close()


def test_a_failed_step_stops_at_the_last_good_state(options):
    """One SNES iteration per solve: a step of Δt = 1 from ψ₀ = 0 at a = 0.1 fails
    until TS has cut Δt below time.dt_min = 0.01 (measured: to 1.5e-5): StepFailure
    naming PETSc TS and dt_min; state and t those before the step."""
    strong = Scene(
        domain=Domain(R=R, h=0.1),
        model=Model(a=0.1, b=0.9),
        initial=Initial(amplitude=0.0),
        time=Time(scheme="petsc", dt=1.0, dt_min=0.01, t_end=5.0),
        solver=Solver(max_it=1),
    )
    sim = Simulation(strong, MPI.COMM_SELF)
    with pytest.raises(StepFailure, match=r"PETSc TS \(bdf\) failed at t = 0:.*time.dt_min"):
        sim.advance(5.0)
    assert sim.t == 0.0 and len(sim.records) == 1
    assert np.all(sim.profile()[1] == 0.0)
    sim.close()


def test_relax_then_advance(options):
    """relax() (backward Euler's Newton) leaves a state TS continues from: at a steady
    state TS steps change nothing beyond the tolerance."""
    sim = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=1e-6, dt=0.1)
    sim.relax(tol=1e-12)
    steady = sim.profile()[1]
    sim.advance(sim.t + 10.0)
    assert np.max(np.abs(sim.profile()[1] - steady)) < 1e-6
    sim.close()


def test_checkpoint_round_trip(options):
    """State and t restored; TS's history restarts, so the continued run agrees with
    the uninterrupted one to the error control's bound (steps·tol), not bit for bit;
    a checkpoint of another TS type is refused."""
    tol = 1e-5
    whole = ts_run(options, "bdf", tol, times=(0.5, T))
    first = ts_run(options, "bdf", tol, times=(0.5,))
    state = first.checkpoint_state()
    fields = {f.name: f for f in first.checkpoint_fields()}
    second = radial(MPI.COMM_SELF, scheme="petsc", adaptive=True, tol=tol, dt=0.01)
    second.restore(fields, state)
    assert second.t == 0.5 and np.array_equal(second.profile()[1], first.profile()[1])
    second.advance(T)
    steps = len(whole.records) - 1
    diff = np.max(np.abs(second.profile()[1] - whole.profile()[1]))
    assert diff <= steps * tol
    with pytest.raises(CheckpointError, match="-fem_drum_ts_type theta"):
        second.restore(fields, {**state, "ts_type": "theta"})
    with pytest.raises(CheckpointError, match="not written by"):
        second.restore(fields, {k: v for k, v in state.items() if k != "ts_type"})
    for sim in (whole, first, second):
        sim.close()


def test_command_line_run(tmp_path):
    """fem-drum run with -fem_drum_ts_type / -fem_drum_ts_monitor: the log names the
    type, the monitor prints, the run folder is complete."""
    scene = tmp_path / "s.toml"
    scene.write_text(
        "[domain]\nR = 4.0\nh = 0.5\n[model]\na = 0.03\nb = 0.9\n[initial]\nseed = 1\n"
        '[time]\nscheme = "petsc"\nadaptive = true\ntol = 1e-4\ndt = 0.01\nt_end = 1.0\n'
        "[output]\ntimes = [0.0, 0.25, 1.0]\n"
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fem_drum", "run", str(scene), "-o", str(out)]
    cmd += ["-fem_drum_ts_type", "arkimex", "-fem_drum_ts_monitor"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "ts_type arkimex" in text and "TS dt" in text
    assert "finished: t = 1" in text
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert rows[-1].startswith("1.0,")
    for name in ("fields.xdmf", "fields.h5", "checkpoint.bp", "run.json"):
        assert (out / name).exists()


def test_command_line_restart(tmp_path):
    """fem-drum run --restart continues a TS run from its checkpoint's state and t (the
    time series goes on from there); another -fem_drum_ts_type is refused (exit 2)."""
    scene = tmp_path / "s.toml"
    text = (
        "[domain]\nR = 4.0\nh = 0.5\n[model]\na = 0.03\nb = 0.9\n[initial]\nseed = 1\n"
        '[time]\nscheme = "petsc"\nadaptive = true\ntol = 1e-4\ndt = 0.01\nt_end = {t}\n'
    )
    scene.write_text(text.format(t=0.5))
    out = tmp_path / "out"
    base = [sys.executable, "-m", "fem_drum", "run", str(scene)]
    proc = subprocess.run([*base, "-o", str(out)], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = (out / "timeseries.csv").read_text().splitlines()
    scene.write_text(text.format(t=1.0))
    again = [*base, "--restart", str(out), "--set", "time.t_end=1.0"]
    proc = subprocess.run(
        [*again, "-fem_drum_ts_type", "theta"], capture_output=True, text=True, cwd=REPO
    )
    assert proc.returncode == 2
    assert "written with -fem_drum_ts_type bdf" in proc.stdout + proc.stderr
    proc = subprocess.run(again, capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "restarting from" in proc.stdout + proc.stderr
    after = (out / "timeseries.csv").read_text().splitlines()
    assert after[: len(rows)] == rows and len(after) > len(rows)
    times = [float(r.split(",")[0]) for r in after[1:]]
    assert np.all(np.diff(times) > 0) and times[-1] == 1.0


@pytest.mark.mpi
def test_periodic_2d_agrees_with_serial(comm):
    """The dolfinx_mpc path: the same run on all ranks and on one rank."""
    scene = Scene(
        domain=Domain(R=R, L=4.0, h=0.5),
        model=Model(a=0.03, b=0.9),
        initial=Initial(seed=1),
        time=Time(scheme="petsc", adaptive=True, tol=1e-4, dt=0.1, t_end=2.0),
    )
    runs = []
    for c in (comm, MPI.COMM_SELF):
        sim = Simulation(scene, c)
        assert isinstance(sim, TSSimulation)
        sim.advance(2.0)
        m0 = sim.records[0].mass
        assert max(abs(r.mass - m0) for r in sim.records) < 1e-12
        runs.append((len(sim.records), sim.gather()[1]))
        sim.close()
    (n_par, psi_par), (n_ser, psi_ser) = runs
    assert n_par == n_ser
    # the same steps on a different partition: LU on other orderings, to Newton's tolerance
    assert np.max(np.abs(psi_par - psi_ser)) < 1e-8


def test_frontier_benchmark_tiny():
    """benchmarks/frontier_ts.py on a tiny size: every row, TS errors within steps·tol
    of its reference (plus the reference's own error estimate)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "frontier_ts", REPO / "benchmarks" / "frontier_ts.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    tol = 1e-4
    rows, ref_err = bench.frontier(
        h=0.5, T=1.0, tols=(tol,), be_dts=(0.1,), be_tols=(1e-4,), ref_dt=0.01, repeat=1
    )
    assert [r["method"] for r in rows] == [
        "BE fixed",
        "BE adaptive",
        "TS bdf",
        "TS arkimex",
        "TS theta",
    ]
    for r in rows[2:]:
        assert 0 < r["error"] <= r["steps"] * tol + ref_err, r
    assert bench.table(rows).count("\n") == len(rows) + 1
