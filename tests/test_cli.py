"""The fem-drum command line: scenes, bad input, checkpoints and restart.

Most tests start their own processes (some under mpirun), so they run in the
serial suite only; the parser tests (marked mpi) run in-process on every rank."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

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
adaptive = true
tol = 1e-3
dt_max = 5.0

[output]
times = {times}
checkpoint_wall = 0.2
"""


def fem_drum(*args, ranks=None, check=False, **kw):
    cmd = [sys.executable, "-m", "fem_drum", *map(str, args)]
    if ranks:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    kw.setdefault("cwd", REPO)
    return subprocess.run(cmd, capture_output=True, text=True, check=check, **kw)


def write_scene(path, text):
    path.write_text(text)
    return path


def read_series(folder):
    with open(Path(folder) / "timeseries.csv") as fh:
        return [dict(r) for r in csv.DictReader(fh)]


def final_field(folder):
    """(sorted coordinates, ψ) of the checkpoint in folder, read on one rank."""
    import adios4dolfinx
    from dolfinx import fem
    from mpi4py import MPI

    path = Path(folder) / "checkpoint.bp"
    msh = adios4dolfinx.read_mesh(path, MPI.COMM_SELF)
    V = fem.functionspace(msh, ("Lagrange", 1))
    f = fem.Function(V)
    adios4dolfinx.read_function(path, f, time=0.0, name="psi")
    x = V.tabulate_dof_coordinates()[:, :2]
    order = np.lexsort((np.round(x[:, 1], 9), np.round(x[:, 0], 9)))
    return x[order], f.x.array[order]


def test_show_lists_only_active_terms(tmp_path):
    scene = write_scene(
        tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[model]\na = 0.03\nb = 0.9\n"
    )
    out = fem_drum("show", scene, check=True).stdout
    assert "μ = artanh ψ − 0.03 q − (0.9 + 0.03 q) ψ − ∇²ψ" in out
    assert "active terms: artanh, gradient, a, b, c" in out
    assert "unknowns: 34" in out and "interval" in out
    out = fem_drum("show", scene, "--set", "model.a=0.0", check=True).stdout
    assert "μ = artanh ψ − 0.9 ψ − ∇²ψ" in out and "q =" not in out
    assert "active terms: artanh, gradient, b\n" in out
    out = fem_drum(
        "show", scene, "--set", "model.d=0.2", "--set", "model.e=-0.1", check=True
    ).stdout
    assert "0.2 q ψ²" in out and "-0.1 q ψ³" in out
    dimensional = write_scene(
        tmp_path / "d.toml",
        "[units]\nD = 2.0\nK = 8.0\nlength = 'cm'\n"
        "[domain]\nR = 8.0\nh = 1.0\n[model]\na = 0.0075\nb = 1.8\n",
    )
    out = fem_drum("show", dimensional, check=True).stdout
    # eq. (20): lengths / (K/D)^½ = / 2, a·K/D² = × 2, b / D
    assert "R = 4.0" in out and "μ = artanh ψ − 0.015 q − (0.9 + 0.015 q) ψ − ∇²ψ" in out
    assert "one dimensionless length = 2 cm, one dimensionless time = 2 s" in out


def test_show_with_filling_and_asymmetry_and_rotate(tmp_path):
    scene = write_scene(
        tmp_path / "s.toml",
        "[domain]\nR = 4.0\nh = 0.5\nfilling = 0.25\n[model]\na = 0.03\nb = 0.9\n"
        "asymmetry = 0.005\n[initial]\nmean = 0.2\n",
    )
    out = fem_drum("show", scene, check=True).stdout
    # filling 1/4: d/R = −cos(θ/2) with θ − sin θ = π/2, i.e. d = −1.6159,
    # q = R² − d² − x² = 13.3889 − x² on |x| < 3.65908
    assert "μ = artanh ψ − 0.03 q − 0.005 x − (0.9 + 0.03 q) ψ − ∇²ψ,  q = 13.3889 − x²" in out
    assert "active terms: artanh, gradient, a, b, c, g" in out
    assert "x ∈ [-3.65908, 3.65908]" in out and "filling 0.25" in out
    fast = tmp_path / "fast.toml"
    fem_drum("rotate", scene, "--factor", "2", "-o", fast, check=True)
    out = fem_drum("show", fast, check=True).stdout
    assert "μ = artanh ψ − 0.06 q − 0.01 x − (0.9 + 0.06 q) ψ − ∇²ψ" in out
    proc = fem_drum("rotate", scene, "--factor", "-1")
    assert proc.returncode == 2 and "rotation factor" in proc.stderr


BAD = [
    ("[model]\nalpha = 1.0\n", "alpha"),
    ('[domain]\nR = "four"\n', "domain.R"),
    ("[domain]\nR = -1.0\n", "domain.R"),
    ("[initial]\nmean = 1.0\n", "initial.mean"),
    ("[initial]\nmean = 0.5\namplitude = 0.5\n", "initial.amplitude"),
    ("[domain]\nR = 4.0\nL = 10.3\nh = 0.5\n", "domain.L"),
    ("[time]\ndt = 0.0\n", "time.dt"),
    ("[model]\nb = nan\n", "model.b"),
    ("[time]\nt_end = inf\n", "time.t_end"),
    ('[domain]\nR = 4.0\nL = 8.0\nh = 0.5\nmesh_file = "no/such.msh"\n', "no/such.msh"),
    ("[model\na = 1\n", "not valid TOML"),
    ("[domain]\nR = 4.0\ndepth = 4.0\n", "domain.depth"),
    ("[domain]\nfilling = 1.0\n", "domain.filling"),
    ("[model]\nD = 1.0\nK = 1.0\n", "[units]"),
    ("[units]\nD = 1.0\n", "units.K"),
]


@pytest.mark.parametrize("text, needle", BAD, ids=[b[1] for b in BAD])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, text, needle):
    scene = write_scene(tmp_path / "bad.toml", text)
    out = tmp_path / "out"
    proc = fem_drum("run", scene, "-o", out)
    assert proc.returncode == 2, proc.stderr
    message = proc.stderr.strip().splitlines()
    assert len(message) == 1 and needle in message[0], proc.stderr
    assert not out.exists()


def test_missing_scene_file_exits_2(tmp_path):
    proc = fem_drum("run", tmp_path / "nowhere.toml", "-o", tmp_path / "out")
    assert proc.returncode == 2 and "nowhere.toml" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_folder_with_another_run_is_refused(tmp_path):
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[time]\nt_end = 0.1\n")
    out = tmp_path / "out"
    assert fem_drum("run", scene, "-o", out).returncode == 0
    before = (out / "timeseries.csv").read_text()
    proc = fem_drum("run", scene, "-o", out)
    assert proc.returncode == 2 and "already holds a run" in proc.stderr
    assert (out / "timeseries.csv").read_text() == before  # untouched
    assert fem_drum("run", scene, "-o", out, "--overwrite").returncode == 0


def test_solver_failure_exits_1_and_keeps_the_last_state(tmp_path):
    # a Newton budget of one iteration cannot converge; dt_min stops the halving early
    scene = write_scene(
        tmp_path / "s.toml",
        "[domain]\nR = 4.0\nh = 0.5\n[time]\ndt = 0.5\n"
        "t_end = 1.0\ndt_min = 0.2\n[solver]\nmax_it = 1\n",
    )
    out = tmp_path / "out"
    proc = fem_drum("run", scene, "-o", out)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "solver failure" in proc.stdout
    assert (out / "checkpoint.bp" / "state.json").exists()


def test_petsc_options_reach_the_solver(tmp_path):
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[time]\nt_end = 0.05\n")
    proc = fem_drum("run", scene, "-o", tmp_path / "o", "-fem_drum_ksp_view")
    assert proc.returncode == 0 and "type: preonly" in proc.stdout and "type: lu" in proc.stdout
    proc = fem_drum(
        "run",
        scene,
        "-o",
        tmp_path / "p",
        "-fem_drum_ksp_type",
        "gmres",
        "-fem_drum_pc_type",
        "ilu",
        "-fem_drum_ksp_rtol",
        "1e-12",
        "-fem_drum_ksp_view",
    )
    assert proc.returncode == 0 and "type: gmres" in proc.stdout


def test_reference_static_cli(tmp_path):
    out = tmp_path / "static.csv"
    fem_drum("reference", "static", "--a", "0.03", "-o", out, check=True)
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 401 and abs(float(rows[200]["bvp"]) - 0.4132) < 1e-3


def test_kill_and_restart_gives_the_uninterrupted_result(tmp_path):
    scene = write_scene(tmp_path / "s.toml", SMALL_2D.format(t_end=120.0, times=[0.0, 20.0, 60.0]))
    ref = tmp_path / "ref"
    fem_drum("run", scene, "-o", ref, check=True)
    rng = np.random.default_rng(int.from_bytes(os.urandom(4), "little"))
    wall = sum(float(row["wall"]) for row in read_series(ref))  # stepping time
    delay = rng.uniform(0.0, max(0.5, 0.8 * wall))
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "fem_drum", "run", str(scene), "-o", str(out)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # the random moment is counted from the first complete checkpoint (t = 0, an output
    # time) on: start-up time varies with load, and a run killed before its first
    # checkpoint is refused a restart (tests/test_restart.py covers that case)
    while not (out / "checkpoint.bp" / "state.json").exists() and proc.poll() is None:
        time.sleep(0.02)
    started = time.perf_counter()
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    print(f"killed after {time.perf_counter() - started:.2f} s")
    fem_drum("run", "--restart", out, check=True)
    t_ref = [float(r["t"]) for r in read_series(ref)]
    t_out = [float(r["t"]) for r in read_series(out)]
    assert t_out == t_ref  # the same steps: no gap, no repeat
    x_ref, psi_ref = final_field(ref)
    x_out, psi_out = final_field(out)
    np.testing.assert_allclose(x_out, x_ref, atol=1e-12)
    assert np.max(np.abs(psi_out - psi_ref)) < 1e-10
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
    assert times == [0.0, 20.0, 60.0]


def test_restart_on_another_rank_count(tmp_path):
    scene = write_scene(tmp_path / "s.toml", SMALL_2D.format(t_end=40.0, times=[0.0, 20.0]))
    ref = tmp_path / "ref"
    longer = ["--set", "time.t_end=80.0", "--set", "output.times=[0.0, 20.0, 40.0]"]
    fem_drum("run", scene, "-o", ref, *longer, check=True)  # 40 is a stop here too
    out = tmp_path / "out"
    fem_drum("run", scene, "-o", out, ranks=2, check=True)  # written on 2 ranks
    fem_drum("run", "--restart", out, *longer, check=True)  # resumed on 1
    t_ref = [float(r["t"]) for r in read_series(ref)]
    t_out = [float(r["t"]) for r in read_series(out)]
    assert len(t_out) == len(t_ref) and np.allclose(t_out, t_ref, rtol=1e-9)
    x_ref, psi_ref = final_field(ref)
    x_out, psi_out = final_field(out)
    np.testing.assert_allclose(x_out, x_ref, atol=1e-12)
    assert np.max(np.abs(psi_out - psi_ref)) < 1e-8


def test_adaptive_agrees_with_fixed_within_its_tolerance():
    """The adaptive run's global error (against a fine fixed-step run) is bounded by
    the sum of its local error estimates plus the fine run's own error."""
    from fem_drum.scene import Domain, Initial, Model, Scene, Time
    from fem_drum.timestepping import Simulation

    def f(x):
        return 0.05 * np.cos(1.5 * np.pi * (x[0] + 4.0) / 4.0)

    def run(**time_kw):
        sc = Scene(
            domain=Domain(R=4.0, h=0.1),
            model=Model(a=0.03, b=0.9),
            initial=Initial(function=f),
            time=Time(t_end=4.0, **time_kw),
        )
        sim = Simulation(sc)
        sim.advance(4.0)
        return sim

    fine = run(dt=1e-4)
    coarse_fixed = run(dt=2e-4)
    fine_err = np.max(np.abs(fine.profile()[1] - coarse_fixed.profile()[1]))  # ≈ BE error at 1e-4
    for tol in (1e-3, 1e-4):
        adaptive = run(dt=1e-3, adaptive=True, tol=tol, dt_max=0.5)
        err = np.max(np.abs(adaptive.profile()[1] - fine.profile()[1]))
        budget = sum(r.err for r in adaptive.records)
        steps = len(adaptive.records) - 1
        print(f"tol {tol:g}: {steps} steps, error {err:.2e}, budget {budget:.2e}")
        assert err <= budget + 2 * fine_err
        assert steps < 4.0 / 1e-3  # fewer steps than a fixed step of its smallest size


def test_an_exception_on_one_rank_aborts_the_whole_mpi_job():
    code = (
        "import fem_drum.parallel\nfem_drum.parallel.abort_on_uncaught_exception()\n"
        "from mpi4py import MPI\n"
        "if MPI.COMM_WORLD.rank == 0:\n    raise RuntimeError('rank 0 fails')\n"
        "MPI.COMM_WORLD.barrier()\n"
    )
    start = time.perf_counter()
    proc = subprocess.run(
        ["mpirun", "-n", "2", sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0 and "rank 0 fails" in proc.stderr
    assert time.perf_counter() - start < 60  # no rank is left waiting in the barrier


def test_plot_renders_a_2d_run(tmp_path):
    scene = write_scene(tmp_path / "s.toml", SMALL_2D.format(t_end=30.0, times=[0.0, 20.0]))
    out = tmp_path / "run"
    fem_drum("run", scene, "-o", out, check=True)
    proc = fem_drum("plot", out, check=True)
    for name in ("timeseries", "frames", "axial_profiles", "kymograph"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 5_000, proc.stdout
    assert "rendering unavailable" not in proc.stderr  # frames come from pyvista here
    assert fem_drum("plot", tmp_path / "empty").returncode == 2


def test_ensemble_runs_seeds_and_keeps_finished_runs(tmp_path):
    scene = write_scene(tmp_path / "s.toml", SMALL_2D.format(t_end=30.0, times=[20.0, 30.0]))
    out = tmp_path / "ens"
    proc = fem_drum("ensemble", scene, "--runs", 2, "--jobs", 2, "-o", out, check=True)
    assert "run-01: started (seed 6)" in proc.stdout  # seeds 5, 6
    with open(out / "coarsening.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["t"]) for r in rows] == [20.0, 30.0] and "Ly_x4" in rows[0]
    a, b = (final_field(out / f"run-{i:02d}")[1] for i in (0, 1))
    assert np.max(np.abs(a - b)) > 1e-3  # different seeds, different fields
    again = fem_drum("ensemble", scene, "--runs", 2, "-o", out, check=True)
    assert again.stdout.count("finished, kept") == 2


def test_fit_laws_recovers_a_logarithm():
    from fem_drum.ensemble import fit_laws

    t = np.geomspace(1e3, 2e4, 8)
    fits = fit_laws(t, 3.0 + 2.0 * np.log(t))
    (A, B), _, rms = fits["log"]
    assert abs(A - 3.0) < 1e-6 and abs(B - 2.0) < 1e-6 and rms < 1e-6
    assert fits["power"][2] > rms


def test_stability_table_plot_and_rank_independence(tmp_path):
    """`fem-drum stability` on the Fig. 4 scene: table, CSVs and plot; σ changes sign
    at the printed band edge; two ranks give the same numbers."""
    scene = REPO / "scenes" / "fig4_axial.toml"
    results = {}
    for ranks in (None, 2):
        out = tmp_path / f"stab{ranks or 1}"
        proc = fem_drum("stability", scene, "-o", out, "--points", 8, ranks=ranks, check=True)
        assert "radial + axial bands" in proc.stdout and "fastest periodic mode" in proc.stdout
        assert (out / "dispersion.png").stat().st_size > 10_000
        with open(out / "dispersion.csv") as fh:
            rows = [(float(r["k"]), float(r["sigma"])) for r in csv.DictReader(fh)]
        results[ranks] = np.array(rows)
        kc = float(proc.stdout.split("band edge k_c = ")[1].split()[0])
        k, s = results[ranks].T
        assert len(k) == 8 and np.all(s[k < kc] > 0) and np.all(s[k > kc] < 0)
    assert np.allclose(results[None], results[2], rtol=1e-8, atol=1e-12)


def test_stability_places_the_contacts_of_a_saturated_drum(tmp_path):
    """R = 8, a = 1 (cores with w up to 80): λ₀ from the contact-fitted state, its nodes in
    contacts.csv with ψ = ±1 at the contacts, the same on two ranks; the regime from it."""
    scene = write_scene(
        tmp_path / "s.toml",
        "[domain]\nR = 8.0\nh = 0.025\n[model]\na = 1.0\nb = 0.9\n"
        "[initial]\nmean = 0.0\namplitude = 0.0\n",
    )
    found = {}
    for ranks in (None, 2):
        out = tmp_path / f"stab{ranks or 1}"
        proc = fem_drum("stability", scene, "-o", out, "--points", 4, ranks=ranks, check=True)
        assert "contacts placed: x_c = " in proc.stdout and "radial only" in proc.stdout
        assert "(each free region: no current through the cores)" in proc.stdout
        with open(out / "dispersion.csv") as fh:  # the fitted state's rates, λ₀ > 0
            assert all(float(r["sigma"]) < 0 for r in csv.DictReader(fh))
        lam = float(proc.stdout.split("λ_min(f″ − ∂²ₓ)")[1].split()[0])
        with open(out / "contacts.csv") as fh:
            rows = [(int(r["region"]), float(r["x"]), float(r["psi"])) for r in csv.DictReader(fh)]
        ends = [psi for i, (k, _, psi) in enumerate(rows) if i == 0 or rows[i - 1][0] != k]
        assert all(abs(p) == 1.0 for p in ends)
        found[ranks] = (lam, rows)
    # the same discrete state: serial and parallel element states differ by rounding,
    # the fitted Newton stops below 1e-12 in ψ and x_c (its tolerance)
    (lam1, rows1), (lam2, rows2) = found[None], found[2]
    assert lam1 == lam2 and len(rows1) == len(rows2) and lam1 > 0
    assert np.allclose(np.array(rows1), np.array(rows2), rtol=0, atol=1e-11)


@pytest.mark.parametrize("extra", [["--set", "model.a=nan"], ["--points", "2"]])
def test_stability_bad_input_exits_2(tmp_path, extra):
    out = tmp_path / "stab"
    proc = fem_drum("stability", REPO / "scenes" / "fig4_axial.toml", "-o", out, *extra)
    assert proc.returncode == 2 and "error" in proc.stderr and not out.exists()


# --- the parser: PETSc arguments, abbreviations, verbosity, dispatch -----------------


@pytest.mark.mpi
@pytest.mark.parametrize(
    "argv, own, petsc",
    [
        (["run", "s.toml", "-options_left"], ["run", "s.toml"], ["-options_left"]),
        (
            ["run", "s.toml", "-o", "out", "-log_view"],
            ["run", "s.toml", "-o", "out"],
            ["-log_view"],
        ),
        (
            ["run", "s.toml", "-fem_drum_ksp_type", "gmres", "-fem_drum_ksp_rtol", "1e-12"],
            ["run", "s.toml"],
            ["-fem_drum_ksp_type", "gmres", "-fem_drum_ksp_rtol", "1e-12"],
        ),
        (  # a flag before an own option; a negative number is a value
            ["run", "s.toml", "-fem_drum_ksp_view", "--overwrite", "-snes_x", "-1.5", "-q"],
            ["run", "s.toml", "--overwrite", "-q"],
            ["-fem_drum_ksp_view", "-snes_x", "-1.5"],
        ),
        (  # own short options and negative numbers stay; so does everything after --
            ["-v", "rotate", "s.toml", "--factor", "-1", "-h", "-o", "-", "--", "-log_view"],
            ["-v", "rotate", "s.toml", "--factor", "-1", "-h", "-o", "-", "--", "-log_view"],
            [],
        ),
        (["run", "-o/tmp/x", "-x"], ["run", "-o/tmp/x"], ["-x"]),  # -o/tmp/x is -o /tmp/x
        (
            ["run", "-log_view", ":log.txt", "--set", "a.b=-1"],
            ["run", "--set", "a.b=-1"],
            ["-log_view", ":log.txt"],
        ),
    ],
)
def test_petsc_arguments_are_split_off_before_argparse(argv, own, petsc):
    from fem_drum.cli.petsc_args import OWN_SHORT_OPTIONS, split_petsc_args

    assert OWN_SHORT_OPTIONS == {"-h", "-o", "-q", "-v"}
    assert split_petsc_args(argv) == (own, petsc)


COMMAND_LINES = {
    "info": ["info"],
    "run": ["run", "s.toml"],
    "show": ["show", "s.toml"],
    "rotate": ["rotate", "s.toml", "--factor", "2"],
    "ensemble": ["ensemble", "s.toml", "-o", "out"],
    "stability": ["stability", "s.toml"],
    "plot": ["plot", "out"],
    "reference static": ["reference", "static", "--a", "0.03"],
    "reference fd": ["reference", "fd", "s.toml", "-o", "fd.csv"],
}


@pytest.mark.mpi
@pytest.mark.parametrize("name", COMMAND_LINES)
def test_every_command_takes_quiet_and_verbose_and_dispatches_to_its_module(name):
    import importlib

    from fem_drum.cli import build_parser

    line = COMMAND_LINES[name]
    parser = build_parser()
    module = importlib.import_module(f"fem_drum.cli.{line[0]}")
    args = parser.parse_args(line)
    assert args.verbosity == 0 and args.func is module.run
    for flags, level in ((["-q"], -1), (["--quiet"], -1), (["-v"], 1), (["--verbose"], 1)):
        assert parser.parse_args(flags + line).verbosity == level  # before the command
        assert parser.parse_args(line + flags).verbosity == level  # after it
    assert parser.parse_args(["-q", *line, "-v"]).verbosity == 1  # the last one counts


@pytest.mark.mpi
@pytest.mark.parametrize(
    "argv",
    [
        ["run", "s.toml", "--overw"],  # no abbreviation of --overwrite
        ["rotate", "s.toml", "--fact", "2"],
        ["stability", "s.toml", "--point", "8"],
        ["--verb", "info"],
        ["reference", "static", "--a", "0.03", "--asym", "0.1"],
        ["run", "s.toml", "--no-such-option"],  # no longer handed to PETSc silently
        ["run", "a.toml", "b.toml"],
    ],
)
def test_abbreviated_or_unknown_options_exit_2(argv, capsys):
    from fem_drum.cli import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.mpi
def test_petsc_options_on_a_command_without_petsc_exit_2(capsys):
    from fem_drum.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["rotate", "s.toml", "--factor", "2", "-log_view"])
    assert exc.value.code == 2
    assert "unrecognised arguments: -log_view" in capsys.readouterr().err


def test_options_left_goes_to_petsc_not_to_minus_o(tmp_path):
    """Once argparse took -options_left as -o ptions_left and wrote the run there."""
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[time]\nt_end = 0.05\n")
    work = tmp_path / "cwd"
    work.mkdir()
    path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": path}
    proc = fem_drum(
        "run",
        scene,
        "-o",
        tmp_path / "o",
        "-options_left",
        "-fem_drum_no_such_option",
        "7",
        cwd=work,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert list(work.iterdir()) == []  # no ./ptions_left
    assert (tmp_path / "o" / "timeseries.csv").exists()
    assert "Option left: name:-fem_drum_no_such_option value: 7" in proc.stdout


def test_log_view_prints_petsc_log_without_error(tmp_path):
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[time]\nt_end = 0.05\n")
    proc = fem_drum("run", scene, "-o", tmp_path / "o", "-log_view")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PETSC ERROR" not in proc.stdout + proc.stderr
    assert "Event                Count" in proc.stdout and "KSPSolve" in proc.stdout


def test_log_view_and_unused_options_from_petsc_options(tmp_path):
    """PETSC_OPTIONS is PETSc's own channel: -log_view there prints the log, and an
    option nobody read is reported at the end of the run (PETSc's default
    -options_left), without -options_left being asked for."""
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n[time]\nt_end = 0.05\n")
    env = {**os.environ, "PETSC_OPTIONS": "-log_view -fem_drum_ksp_typo gmres"}
    proc = fem_drum("run", scene, "-o", tmp_path / "o", env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PETSC ERROR" not in proc.stdout + proc.stderr
    assert "KSPSolve" in proc.stdout
    assert "Option left: name:-fem_drum_ksp_typo value: gmres source: environment" in proc.stdout


def test_quiet_silences_status_lines_but_not_tables(tmp_path):
    scene = write_scene(tmp_path / "s.toml", "[domain]\nR = 4.0\nh = 0.5\n")
    new = tmp_path / "fast.toml"
    proc = fem_drum("rotate", scene, "--factor", "2", "-o", new, check=True)
    assert "written to" in proc.stdout
    line = ["rotate", scene, "--factor", "2", "-o", new]
    for argv in (["-q", *line], [*line, "--quiet"]):
        proc = fem_drum(*argv, check=True)
        assert proc.stdout == "" and proc.stderr == ""
    assert "equation:" in fem_drum("-q", "show", scene, check=True).stdout  # a table
