"""Restart: a run killed at any moment and continued with ``--restart`` is the
uninterrupted run; what a restart may change; damaged checkpoints and field series are
refused (exit 2) with the run folder left as it was.

The kill/restart trials run ``python3 -m fem_drum run`` in subprocesses, kill them with
SIGKILL once their time series has reached a (seeded) random number of rows, and
compare the continued folder with an uninterrupted run of the same scene: every
time-series column but the wall time, and ψ, μ at every output time — bit for bit on
the same rank count, within 1e-14 when the rank count changes.  One fast trial runs in
the default suite; the loop over kill moments, step modes and rank counts is ``slow``.

2D on two ranks: MUMPS assembles the contribution blocks of a parallel front in the
order the messages arrive, so two *uninterrupted* 2D runs on two ranks differ in the
last bits from time to time (measured: 4 distinct results in 8 identical runs of a
16 x 32 periodic rectangle, 3 in 8 on 8 x 16) — no restart can be more reproducible
than that.  The 1D systems are reproducible on two ranks (8 of 8 identical); the 2D
trials on one rank use PETSc's own LU and are bit for bit; the 2D two-rank trials solve
Newton's systems with a redundant LU instead, which leaves the t = 0 projection of μ
(MUMPS, not a scene option) as the only irreproducible step.  In-process, where the
writer and the restored simulation share that start, the restored 2D two-rank state
and its next steps are bit-identical (test_restored_state_and_next_steps_are_bit_identical).
"""

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 300  # a hang fails the test instead of blocking the suite

# the base scene (1D, R = 4, h = 0.1, dt = 0.01, t_end = 2)
BASE = """
[domain]
R = 4.0
h = 0.1

[time]
dt = 0.01
t_end = 2.0

[output]
times = [0.0, 1.0, 2.0]
checkpoint_wall = {wall}
"""

# the adaptive scene (tol 1e-7, rtol 1e-4, checkpoint_wall 0.05)
ADAPTIVE = """
[domain]
R = 4.0
h = 0.1

[time]
dt = 0.01
t_end = 2.0
adaptive = true
tol = 1e-7
rtol = 1e-4

[output]
times = [0.0, 0.01, 1.0, 2.0]
checkpoint_wall = {wall}
"""

SMALL_2D = """
[domain]
R = 4.0
L = 16.0
h = 0.5

[model]
a = 0.03
b = 0.9

[initial]
seed = 5

[time]
dt = 0.05
t_end = {t_end}
adaptive = {adaptive}
tol = 1e-4

[output]
times = [0.0, 1.0, {t_end}]
checkpoint_wall = {wall}
"""


def fem_drum(*args, ranks=None, **kw):
    cmd = [sys.executable, "-m", "fem_drum", *map(str, args)]
    if ranks and ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=TIMEOUT, **kw)


def scene_file(tmp_path, text, name="scene.toml", **fmt):
    path = tmp_path / name
    path.write_text(text.format(**fmt))
    return path


def snapshot(folder) -> dict[str, str]:
    """{relative path: sha256} of every file under folder."""
    folder = Path(folder)
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def rows(folder) -> list[dict]:
    with open(Path(folder) / "timeseries.csv", newline="") as fh:
        return [{k: v for k, v in r.items() if k != "wall"} for r in csv.DictReader(fh)]


def fields(folder) -> tuple[list[float], dict]:
    """(output times, {(name, k): values}) of a run folder's fields.h5."""
    import h5py

    from fem_drum.runfolder import read_fields

    times, _, _ = read_fields(folder)
    with h5py.File(Path(folder) / "fields.h5", "r") as h5:
        values = {
            (n, k): np.asarray(h5[f"Function/{n}/{k}"]).ravel()
            for n in ("psi", "mu")
            for k in range(len(times))
        }
    return times, values


def assert_refused(proc, folder, before, *words):
    """Exit 2, one line naming ``words``, no traceback, and the folder as it was."""
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out, out
    errors = [line for line in proc.stderr.splitlines() if line.startswith("fem-drum: error:")]
    assert len(errors) == 1, out
    for word in words:
        assert word in errors[0], errors[0]
    assert snapshot(folder) == before  # run.json, scene.toml, the series: untouched
    return errors[0]


def process_tree(pid: int) -> list[int]:
    """pid and all its descendants (from /proc), parents first."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            parent[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    tree = [pid]
    for p in tree:
        tree += [c for c, pp in parent.items() if pp == p]
    return tree


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def kill_when(scene, out, n_rows, ranks=1) -> int:
    """Start ``fem-drum run scene -o out`` and SIGKILL it once its timeseries.csv has
    ``n_rows`` lines; the number of lines it had then.  Every process of the job is
    killed at once — mpirun *and* its ranks, which live in process groups of their own
    and would otherwise go on writing into the folder (a machine or scheduler killing
    the job, not a user killing mpirun alone)."""
    cmd = [sys.executable, "-m", "fem_drum", "-q", "run", str(scene), "-o", str(out)]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    series, n, start = Path(out) / "timeseries.csv", 0, time.perf_counter()
    try:
        while proc.poll() is None and time.perf_counter() - start < TIMEOUT:
            try:
                n = series.read_bytes().count(b"\n")
            except OSError:
                n = 0
            if n >= n_rows:
                break
            time.sleep(0.001)
    finally:
        tree = process_tree(proc.pid) if proc.poll() is None else []
        for pid in tree:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
        deadline = time.perf_counter() + 60
        while any(alive(pid) for pid in tree[1:]) and time.perf_counter() < deadline:
            time.sleep(0.01)
    assert not any(alive(pid) for pid in tree[1:]), "a rank survived SIGKILL"
    assert proc.returncode == -signal.SIGKILL, f"the run ended by itself ({proc.returncode})"
    return n


def compare(ref, out, same_ranks: bool, tol: float = 1e-14, tol_series: float | None = None):
    """The continued run against the uninterrupted one: every time-series column but
    wall and ψ, μ at every output time — equal (same rank count) or within ``tol``
    (fields, relative to max(1, max|field|)) and ``tol_series`` (default ``tol``; the
    series, relative to max(1, |value|)).  Returns the worst difference."""
    tol_series = tol if tol_series is None else tol_series
    a, b = rows(ref), rows(out)
    assert len(a) == len(b), (len(a), len(b))
    ta, fa = fields(ref)
    tb, fb = fields(out)
    if same_ranks:
        assert a == b  # the CSV text: repr of every double, so bit for bit
        assert ta == tb
        for key in fa:
            np.testing.assert_array_equal(fb[key], fa[key], err_msg=str(key))
        return 0.0
    series = 0.0
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            x, y = float(ra[k]), float(rb[k])
            if k in ("newton_its", "rejected"):
                assert x == y, (k, ra["t"])
            series = max(series, abs(x - y) / max(1.0, abs(x)))
    assert series <= tol_series, series
    np.testing.assert_allclose(tb, ta, rtol=tol, atol=0)
    worst = 0.0
    for key in fa:
        scale = max(1.0, float(np.max(np.abs(fa[key]))))
        worst = max(worst, float(np.max(np.abs(fb[key] - fa[key]))) / scale)
    assert worst <= tol, worst
    return max(worst, series)


def trial(tmp_path, scene, ref, n_rows, ranks=(1, 1), tag="out", tol_series=None, exact=None):
    """Kill a run of scene at n_rows, restart it, compare with ref.  Returns None if the
    kill came before the first checkpoint (then the restart must be refused, exit 2,
    with the folder untouched), else the worst difference."""
    out = tmp_path / tag
    kill_when(scene, out, n_rows, ranks[0])
    before = snapshot(out)
    proc = fem_drum("run", "--restart", out, ranks=ranks[1])
    if proc.returncode == 2 and "no usable checkpoint" in proc.stderr:
        assert_refused(proc, out, before, "no usable checkpoint")
        return None
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    exact = ranks[0] == ranks[1] if exact is None else exact
    return compare(ref, out, same_ranks=exact, tol_series=tol_series)


# ------------------------------------------------------------------ item 2, acceptance
def test_killed_adaptive_run_restarts_bit_for_bit(tmp_path):
    """Issue 17, item 2: the adaptive scene killed at a random moment and restarted
    repeated the previous Δt and drifted (t by 6e-3, ψ by 3e-11); now it is the
    uninterrupted run bit for bit."""
    scene = scene_file(tmp_path, ADAPTIVE, wall=0.05)
    ref = tmp_path / "ref"
    assert fem_drum("run", scene, "-o", ref).returncode == 0
    total = len(rows(ref))
    n = int(np.random.default_rng(17).integers(total // 4, 3 * total // 4))
    worst = trial(tmp_path, scene, ref, n)
    assert worst == 0.0  # the t = 0.01 output (row 2) wrote a checkpoint


CASES = [
    ("fixed", 1, 1),
    ("adaptive", 1, 1),
    ("fixed", 2, 2),
    ("adaptive", 2, 2),
    ("fixed", 2, 1),
    ("fixed", 1, 2),
    ("adaptive", 2, 1),
    ("adaptive", 1, 2),
    ("fixed2d", 1, 1),
    ("adaptive2d", 1, 1),
    ("fixed2d", 2, 2),
    ("fixed2d", 2, 1),
]
# Newton's linear solves of the 2D trials on two ranks: a redundant LU (each rank
# factors the whole matrix with PETSc's own LU), reproducible where MUMPS is not
REDUNDANT_LU = (
    '\n[solver.petsc]\nksp_type = "preonly"\npc_type = "redundant"\nredundant_pc_type = "lu"\n'
)


@pytest.mark.slow
@pytest.mark.parametrize("kind,written,resumed", CASES, ids=[f"{k}-{a}to{b}" for k, a, b in CASES])
def test_kill_at_random_moments(tmp_path, kind, written, resumed):
    """Kill at 4 seeded random moments + restart = the uninterrupted run: bit for bit
    on the same rank count, within 1e-14 across rank counts.  Adaptive runs across rank
    counts: the step sizes follow an error estimate made of differences of increments,
    which amplifies the last bits of ψ (measured between two *uninterrupted* runs on 1
    and 2 ranks: t and Δt differ by 6e-13 relative, ψ at the output times by 1.4e-16) —
    there the fields are held to 1e-14 and the series to ten times the uninterrupted
    runs' own difference.  2D on two ranks: see the module docstring."""
    ranks = (written, resumed)
    wall = 0.02
    if kind == "fixed":
        scene = scene_file(tmp_path, BASE.replace("t_end = 2.0", "t_end = 6.0"), wall=wall)
        scene.write_text(scene.read_text().replace("[0.0, 1.0, 2.0]", "[0.0, 1.0, 3.0, 6.0]"))
    elif kind == "adaptive":
        scene = scene_file(tmp_path, ADAPTIVE, wall=wall)
    else:
        adaptive = "true" if kind == "adaptive2d" else "false"
        scene = scene_file(tmp_path, SMALL_2D, t_end=8.0, adaptive=adaptive, wall=wall)
        if 2 in ranks:
            scene.write_text(scene.read_text() + REDUNDANT_LU)
    refs = {}
    for n in sorted(set(ranks)):
        refs[n] = tmp_path / f"ref{n}"
        proc = fem_drum("run", scene, "-o", refs[n], ranks=n)
        assert proc.returncode == 0, proc.stderr
    ref = refs[written]
    total = len(rows(ref))
    rng = np.random.default_rng([17, sum(map(ord, kind)), *ranks])
    moments = rng.integers(2, total - 5, size=4)
    tol_series = None
    exact = written == resumed and not (kind.endswith("2d") and written > 1)  # MUMPS at t = 0
    if written != resumed and kind == "adaptive":
        a, b = (rows(refs[n]) for n in ranks)
        own = max(
            abs(float(x[k]) - float(y[k])) / max(1.0, abs(float(x[k])))
            for x, y in zip(a, b)
            for k in x
        )
        tol_series = max(1e-14, 10 * own)
        print(f"uninterrupted runs on {ranks} ranks differ by {own:.2g} (series)")
    done = 0
    for i, n in enumerate(moments):
        worst = trial(tmp_path, scene, ref, int(n), ranks, f"out{i}", tol_series, exact=exact)
        if worst is not None:
            done += 1
            print(f"{kind} {ranks}: killed at row {n} of {total}, worst difference {worst:.2g}")
    assert done >= 2  # most kills come after the first checkpoint


# ---------------------------------------------------------------------------- item 1
@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """The issue's base scene, run to t = 2 (a finished run folder to restart)."""
    tmp = tmp_path_factory.mktemp("base")
    scene = scene_file(tmp, BASE, wall=300.0)
    out = tmp / "A"
    proc = fem_drum("run", scene, "-o", out)
    assert proc.returncode == 0, proc.stderr
    return out


def copy_of(base_run, tmp_path, name="A"):
    dst = tmp_path / name
    shutil.copytree(base_run, dst)
    return dst


def test_restart_refuses_a_changed_domain(base_run, tmp_path):
    """Issue 17, item 1: ``--restart A --set domain.R=5.0 --set time.t_end=3`` ran the
    wrong physics on the old mesh and recorded R = 5; ``domain.L=32.0`` "restarted" a
    2D scene on the 1D mesh; ``domain.h`` was ignored.  Now: exit 2 naming the key,
    nothing written."""
    A = copy_of(base_run, tmp_path)
    before = snapshot(A)
    for override, key in (
        ("domain.R=5.0", "domain.R"),
        ("domain.L=32.0", "domain.L"),
        ("domain.h=0.2", "domain.h"),
    ):
        proc = fem_drum("run", "--restart", A, "--set", override, "--set", "time.t_end=3")
        assert_refused(proc, A, before, key, "--restart")


def test_restart_check_names_every_kind_of_key():
    """What may change (t_end, step sizes and tolerances, output.*, solver.*) and what
    may not (domain, model, initial, units, the scheme) — without DOLFINx."""
    from fem_drum.scene import Scene, SceneError, Units, check_restart

    old = Scene.from_dict({"time": {"t_end": 2.0, "dt": 0.01}}).to_dict()

    def new(**sections):
        data = Scene.from_dict({"time": {"t_end": 2.0, "dt": 0.01}}).to_dict()
        for section, values in sections.items():
            data.setdefault(section, {}).update(values)
        return Scene.from_dict(data).to_dict()

    allowed = check_restart(
        old,
        new(
            time={"t_end": 5.0, "dt": 0.02, "adaptive": True, "tol": 1e-5, "rtol": 1e-3},
            output={"times": [0.0, 3.0], "fields": False, "checkpoint_every": 1.0},
            solver={"stol": 1e-11, "jacobian": "every_iteration"},
        ),
    )
    assert "time.t_end" in allowed and "output.times" in allowed and "solver.stol" in allowed
    assert check_restart(old, new()) == []
    for sections, key in (
        ({"domain": {"R": 5.0}}, "domain.R"),
        ({"domain": {"degree": 2}}, "domain.degree"),
        ({"domain": {"filling": 0.4}}, "domain.filling"),
        ({"model": {"a": 0.05}}, "model.a"),
        ({"model": {"formulation": "log_free"}}, "model.formulation"),
        ({"initial": {"seed": 3}}, "initial.seed"),
        ({"time": {"scheme": "theta"}}, "time.scheme"),
    ):
        with pytest.raises(SceneError, match=key.replace(".", r"\.")):
            check_restart(old, new(**sections))
    units = Scene.from_dict({"time": {"t_end": 2.0, "dt": 0.01}}).in_units(
        Units(D=2.0, K=3.0, length="cm", time="s")
    )
    with pytest.raises(SceneError, match="units"):
        check_restart(old, units.to_dict())


def test_restart_may_extend_the_run_and_its_outputs(base_run, tmp_path):
    """t_end and the output times may change: the continued run is the run that had
    those settings from the start, bit for bit (the checkpoint at t = 2 is an output
    time of both)."""
    A = copy_of(base_run, tmp_path)
    longer = ["--set", "time.t_end=3.0", "--set", "output.times=[0.0, 1.0, 2.0, 3.0]"]
    proc = fem_drum("run", "--restart", A, *longer)
    assert proc.returncode == 0, proc.stderr
    scene = scene_file(tmp_path, BASE, name="s.toml", wall=300.0)
    ref = tmp_path / "ref"
    assert fem_drum("run", scene, "-o", ref, *longer).returncode == 0
    compare(ref, A, same_ranks=True)
    assert "t_end = 3.0" in (A / "scene.toml").read_text()  # the scene as continued
    proc = fem_drum(
        "run", "--restart", A, "--set", "time.t_end=1.5", "--set", "output.times=[0.0, 1.0]"
    )
    assert_refused(proc, A, snapshot(A), "time.t_end", "before the checkpoint")


# ------------------------------------------------------------------- items 3 and 4
def test_damaged_checkpoint_is_refused_without_a_hang(base_run, tmp_path):
    """Issue 17, item 3: ``truncate -s 100 A/checkpoint.bp/data.0`` made the restart
    hang inside adios4dolfinx; a garbled md.0 gave an ADIOS2 traceback.  Now: exit 2
    within the timeout, one line naming the file, the folder untouched."""
    for name, damage in (
        ("data.0", lambda p: os.truncate(p, 100)),
        ("md.0", lambda p: p.write_bytes(p.read_bytes()[:64] + os.urandom(p.stat().st_size - 64))),
        ("md.idx", lambda p: p.unlink()),
    ):
        A = copy_of(base_run, tmp_path, f"A_{name}")
        damage(A / "checkpoint.bp" / name)
        before = snapshot(A)
        start = time.perf_counter()
        proc = fem_drum("run", "--restart", A, "--set", "time.t_end=3")
        assert time.perf_counter() - start < 60  # refused at once, not after a hang
        assert_refused(proc, A, before, name, "nothing was changed")


def test_missing_checkpoint_never_restarts_from_zero(base_run, tmp_path):
    """Issue 17, item 4: with ``checkpoint.bp/state.json`` (or the whole checkpoint)
    removed, ``--restart`` exited 0 after running from t = 0 over the old series.  Now
    it is refused, exit 2, and the series, run.json and scene.toml are untouched."""
    for what in ("state.json", "checkpoint"):
        A = copy_of(base_run, tmp_path, f"A_{what}")
        if what == "state.json":
            (A / "checkpoint.bp" / "state.json").unlink()
        else:
            shutil.rmtree(A / "checkpoint.bp")
        before = snapshot(A)
        proc = fem_drum("run", "--restart", A)
        line = assert_refused(proc, A, before, "no usable checkpoint", "--overwrite")
        assert ("state.json" in line) == (what == "state.json"), line


# --------------------------------------------------------------------------- item 11
def test_corrupt_field_series_is_refused_on_restart_and_plot(base_run, tmp_path):
    """Issue 17, item 11: a corrupt fields.h5 gave tracebacks on --restart and on plot,
    and the failed restart first set run.json to "running" and rewrote scene.toml.
    Now both are exit 2 (the folder's input is bad; nothing is written): the restart
    before touching any file, plot before drawing any figure."""
    A = copy_of(base_run, tmp_path)
    h5 = A / "fields.h5"
    os.truncate(h5, h5.stat().st_size // 2)
    before = snapshot(A)
    proc = fem_drum("run", "--restart", A, "--set", "time.t_end=3")
    assert_refused(proc, A, before, "fields.h5")
    assert json.loads((A / "run.json").read_text())["status"] == "finished"
    proc = fem_drum("plot", A)
    assert_refused(proc, A, before, "fields.h5")
    assert not (A / "figures").exists()


# ---------------------------------------------------------------- in-process checks
def test_checkpoint_of_the_first_format_still_restarts_and_truncation_is_caught(tmp_path):
    """A checkpoint written before the manifest (mesh in partition order, no "format")
    is read as before.  Garbled metadata is refused (ADIOS2 parses it in a child
    process: its parser can crash on garbage); truncated data is refused (the size of
    the data files is checked against the metadata before ADIOS2 reads any of it)
    instead of hanging."""
    import adios4dolfinx
    from mpi4py import MPI

    from fem_drum.runfolder import checkpoint as ckpt
    from fem_drum.scene import Scene
    from fem_drum.timestepping import Simulation

    comm = MPI.COMM_SELF
    scene = Scene.from_toml(scene_file(tmp_path, ADAPTIVE, wall=300.0))
    sim = Simulation(scene, comm)
    sim.advance(0.05)
    path = tmp_path / "checkpoint.bp"
    adios4dolfinx.write_mesh(path, sim.mesh)
    for f in sim.checkpoint_fields():
        adios4dolfinx.write_function(path, f, time=0.0, name=f.name)
    state = {**sim.checkpoint_state(), "rejected": 0, "ranks": 1}
    for key in ("last_ratio", "dt", "adaptive"):  # what the first format did not store
        state.pop(key)
    (path / "state.json").write_text(json.dumps(state))
    msh, state, load = ckpt.read_checkpoint(path, comm)
    assert msh is not None and state.get("format") is None
    other = Simulation(scene, comm, mesh=msh)
    load(other)
    assert other.t == sim.t and other.controller.dt_next == sim.controller.dt_next
    np.testing.assert_array_equal(other.gather()[1], sim.gather()[1])
    md = (path / "md.0").read_bytes()
    for damaged in (md[:64] + b"\xff" * (len(md) - 64), md[: len(md) // 2]):
        (path / "md.0").write_bytes(damaged)  # read in a child process: a crash is a verdict
        with pytest.raises(ckpt.CheckpointError, match="ADIOS2 cannot read its metadata"):
            ckpt.check_checkpoint(path, comm)
    (path / "md.0").write_bytes(md)
    os.truncate(path / "data.0", 100)
    with pytest.raises(ckpt.CheckpointError, match="data files hold 100 bytes"):
        ckpt.check_checkpoint(path, comm)
    sim.close()
    other.close()


@pytest.mark.mpi
def test_restored_state_and_next_steps_are_bit_identical(comm, shared_tmp):
    """On the same rank count the restored simulation is the writer's bit for bit — the
    mesh and partition (rebuilt from the scene), u, ψₙ, μₙ, the controller — and so are
    the next adaptive steps (2D, periodic; a redundant LU, deterministic on any rank
    count, stands in for MUMPS: see the module docstring)."""
    from fem_drum.runfolder import checkpoint as ckpt
    from fem_drum.scene import Domain, Initial, Model, Scene, Solver, Time
    from fem_drum.timestepping import Simulation

    petsc = {"ksp_type": "preonly", "pc_type": "redundant", "redundant_pc_type": "lu"}
    scene = Scene(
        domain=Domain(R=4.0, L=4.0, h=0.5),
        model=Model(a=0.03, b=0.9),
        initial=Initial(seed=3),
        time=Time(dt=0.05, t_end=2.0, adaptive=True, tol=1e-4),
        solver=Solver(petsc=petsc),
    )
    sim = Simulation(scene, comm)
    sim.advance(0.7)
    ckpt.write_checkpoint(shared_tmp, sim, {"rejected": 0, "steps": 7})
    path, state, skipped = ckpt.find_usable_checkpoint(shared_tmp, comm)
    assert path == shared_tmp / "checkpoint.bp" and not skipped
    assert state["format"] == ckpt.FORMAT and state["ranks"] == comm.size
    msh, state, load = ckpt.read_checkpoint(path, comm, state=state)
    assert msh is None  # rebuilt from the scene
    other = Simulation(scene, comm)
    load(other)
    np.testing.assert_array_equal(other.u.x.array, sim.u.x.array)
    np.testing.assert_array_equal(other.psi_n.x.array, sim.psi_n.x.array)
    np.testing.assert_array_equal(other.previous_psi().x.array, sim.previous_psi().x.array)
    a, b = sim.checkpoint_state(), other.checkpoint_state()
    assert {k: v for k, v in a.items() if k != "steps"} == {
        k: v for k, v in b.items() if k != "steps"
    }
    assert (
        sim.controller.last_increment[0].tobytes() == other.controller.last_increment[0].tobytes()
    )
    for s in (sim, other):
        s.advance(1.2)
    assert [r.dt for r in sim.records[-3:]] == [r.dt for r in other.records[-3:]]
    np.testing.assert_array_equal(other.u.x.array, sim.u.x.array)
    sim.close()
    other.close()


def test_changed_fixed_step_takes_effect_at_once():
    """A fixed-step run restarted with another time.dt steps with it at once (the
    controller does not creep back from the old Δt); unchanged, it continues exactly."""
    from fem_drum.timestepping.controller import ControllerSettings, StepController

    a = StepController(ControllerSettings(dt=0.01, dt_min=1e-9))
    a.begin(1.0)
    state = json.loads(json.dumps(a.state()))
    b = StepController(ControllerSettings(dt=0.02, dt_min=1e-9))
    b.restore(state)
    b.begin(1.0)
    assert b.first_try(0.5) == (0.02, False)
    c = StepController(ControllerSettings(dt=0.01, dt_min=1e-9))
    c.restore({**state, "dt_next": 0.005})  # after rejections: doubling back, as before
    c.begin(1.0)
    assert c.first_try(0.5) == (0.005, False)


def test_checkpoint_of_another_mesh_or_space_is_refused(tmp_path):
    """Behind the scene check (for a mesh file changed on disk, or a scene.toml edited
    by hand before a checkpoint that records no scene): the mesh rebuilt from the scene
    is compared cell by cell with the stored one, the space's dofs per cell with the
    stored field's — a CheckpointError (exit 2) before any field is read."""
    from mpi4py import MPI

    from fem_drum.runfolder import checkpoint as ckpt
    from fem_drum.scene import Domain, Scene, Time
    from fem_drum.timestepping import Simulation

    comm = MPI.COMM_SELF
    sim = Simulation(Scene(domain=Domain(R=4.0, h=0.1), time=Time(dt=0.01, t_end=1.0)), comm)
    sim.advance(0.02)
    ckpt.write_checkpoint(tmp_path, sim, {"rejected": 0, "steps": 2})
    _, state, load = ckpt.read_checkpoint(tmp_path / "checkpoint.bp", comm)
    for domain, match in (
        (Domain(R=5.0, h=0.125), "another mesh"),  # the same 80 cells, moved
        (Domain(R=4.0, h=0.2), "40 cells"),
        (Domain(R=4.0, h=0.1, degree=2), "domain.degree"),
    ):
        other = Simulation(Scene(domain=domain, time=Time(dt=0.01, t_end=1.0)), comm)
        with pytest.raises(ckpt.CheckpointError, match=match):
            load(other)
        other.close()
    sim.close()


def test_restart_without_scene_toml_uses_the_checkpoint_scene(base_run, tmp_path):
    """scene.toml lost: ``--restart A`` continues with the scene the checkpoint records
    (its overrides still checked), and writes scene.toml back."""
    A = copy_of(base_run, tmp_path)
    (A / "scene.toml").unlink()
    proc = fem_drum("run", "--restart", A, "--set", "domain.R=5.0")
    assert_refused(proc, A, snapshot(A), "domain.R")
    proc = fem_drum("run", "--restart", A, "--set", "time.t_end=2.5")
    assert proc.returncode == 0, proc.stderr
    assert float(rows(A)[-1]["t"]) == 2.5 and "t_end = 2.5" in (A / "scene.toml").read_text()


def test_state_json_of_the_wrong_shape_is_refused(tmp_path):
    """Whatever state.json holds — not JSON, not an object, a time that is no number,
    a manifest of the wrong shape or naming a missing file — the check is a
    CheckpointError with the reason (rank 0 never raises while the others wait)."""
    from mpi4py import MPI

    from fem_drum.runfolder import checkpoint as ckpt
    from fem_drum.scene import Domain, Scene, Time
    from fem_drum.timestepping import Simulation

    comm = MPI.COMM_SELF
    sim = Simulation(Scene(domain=Domain(R=4.0, h=0.5), time=Time(dt=0.01, t_end=1.0)), comm)
    sim.advance(0.02)
    ckpt.write_checkpoint(tmp_path, sim, {"rejected": 0, "steps": 2})
    sim.close()
    path = tmp_path / "checkpoint.bp"
    good = json.loads((path / "state.json").read_text())
    assert ckpt.check_checkpoint(path, comm)["t"] == good["t"]
    for text, match in (
        ("{not json", "not valid JSON"),
        ("[1, 2]", "not a JSON object"),
        (json.dumps({**good, "t": "soon"}), "no finite number 't'"),
        (json.dumps({**good, "dt_next": -1.0}), "dt_next"),
        (json.dumps({**good, "steps": 2.5}), "steps"),
        (json.dumps({**good, "files": {"data.0": "abc"}}), "malformed manifest"),
        (json.dumps({**good, "files": {"../x": [1, "0"]}}), "x is missing"),
        (json.dumps({**good, "files": {}}), "lists no files"),
        (json.dumps({**good, "format": 99}), "format 99"),
        (json.dumps({**good, "fields": ["psi", "nu"]}), "nu_values"),
    ):
        (path / "state.json").write_text(text)
        with pytest.raises(ckpt.CheckpointError, match=match):
            ckpt.check_checkpoint(path, comm)


def test_checkpoint_from_the_step_callback_holds_the_next_step():
    """Issue 17, item 2's cause: the wall-clock checkpoint is written from the step
    callback, which ran before the controller chose the next Δt, so a restart repeated
    the previous one.  Now the state the callback sees is the one the run continues
    with: its dt_next is the size of the next accepted step (when not rejected)."""
    from mpi4py import MPI

    from fem_drum.scene import Domain, Scene, Time
    from fem_drum.timestepping import Simulation

    scene = Scene(
        domain=Domain(R=4.0, h=0.1),
        time=Time(dt=0.01, t_end=0.2, adaptive=True, tol=1e-7, rtol=1e-4),
    )
    sim = Simulation(scene, MPI.COMM_SELF)
    seen = []
    sim.advance(0.2, callback=lambda s, rec: seen.append(s.checkpoint_state()["dt_next"]))
    steps = [(r.dt, r.rejected) for r in sim.records[1:]]
    pairs = [(nxt, dt) for nxt, (dt, rejected) in zip(seen[:-2], steps[1:-1]) if not rejected]
    assert len(pairs) > 20 and len({dt for _, dt in pairs}) > 5  # the step really adapts
    assert all(nxt == dt for nxt, dt in pairs)
    sim.close()
