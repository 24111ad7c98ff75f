"""Smoke tests of the benchmark scripts on tiny sizes (the real runs: make bench)."""

import csv
import math
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_work_precision_tiny(tmp_path):
    out = tmp_path / "bench"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "work_precision.py"),
            "--tiny",
            "--out",
            str(out),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    for name in (
        "work_precision_1d.csv",
        "work_precision_2d.csv",
        "static_1d.csv",
        "scaling_n1.csv",
        "profile_step.csv",
        "work_precision.md",
        "work_precision_1d.png",
    ):
        assert (out / name).stat().st_size > 100, name
    with open(out / "work_precision_1d.csv") as fh:
        rows = list(csv.DictReader(fh))
    families = {r["family"] for r in rows}
    assert any(f.startswith("FD") for f in families) and any("theta" in f for f in families)
    assert all(0 < float(r["error"]) < 0.1 for r in rows)
    table = (out / "work_precision.md").read_text()
    assert "FD / FEM" in table


def test_frontier_tiny(tmp_path):
    """The time-scheme frontier (issue 16) on a tiny size: every scheme and mode has
    rows, the errors are errors (0 < e < 0.1), the table states the acceptance line."""
    out = tmp_path / "frontier"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "frontier.py"),
            "--tiny",
            "--repeat",
            "1",
            "--out",
            str(out),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    with open(out / "frontier.csv") as fh:
        rows = list(csv.DictReader(fh))
    kinds = {(r["scheme"], r["mode"]) for r in rows}
    assert kinds == {(s, m) for s in ("backward_euler", "bdf2") for m in ("fixed", "adaptive")}
    assert all(0 < float(r["max_error"]) < 0.1 for r in rows)
    assert "at max error <=" in (out / "frontier.md").read_text()


def test_strong_segregation_and_rule_scripts_tiny(tmp_path):
    """benchmarks/strong_segregation.py (one case, a short time) and
    benchmarks/formulation_rule.py (one scene) write their tables."""
    out = tmp_path / "strong"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "strong_segregation.py"),
            "--only",
            "a0.5",
            "--t-end",
            "5",
            "--out",
            str(out),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    with open(out / "strong_segregation.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["start"] for r in rows] == ["zero", "noise"]
    assert all(r["status"] == "ran" and r["formulation"] == "entropy" for r in rows)
    table = tmp_path / "rule.csv"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "formulation_rule.py"),
            "--case",
            "0.5",
            "4",
            "0.9",
            "0.1",
            "--t-end",
            "5",
            "--csv",
            str(table),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    with open(table) as fh:
        (row,) = list(csv.DictReader(fh))
    assert row["auto_picks"] == "entropy" and row["entropy_status"] == "ran"
    assert row["psi_form"].startswith("stopped")


def test_formulation_2d_tiny(tmp_path):
    """benchmarks/formulation_2d.py on the Fig. 4 scene for two steps: "auto" is the ψ
    form there (its ψ equals the artanh run's exactly), the entropy form agrees with it
    to well within the h → h/2 change, and the CSV has one row per comparison time."""
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "formulation_2d.py"),
            "--t-end",
            "2",
            "--every",
            "1",
            "--compare",
            "2",
            "--out",
            str(tmp_path),
        ],
        check=True,
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    with open(tmp_path / "formulation_2d.csv") as fh:
        (row,) = list(csv.DictReader(fh))
    assert float(row["auto_vs_artanh"]) == 0.0
    assert float(row["entropy_vs_artanh"]) < float(row["h_vs_h2"])


def test_steady_walk_lands_on_the_continuation_state(tmp_path):
    """benchmarks/steady_walk.py (interpolation from a coarse mesh, then steps in a
    predicted by w ∝ a, Newton with a larger increment cap) reaches the steady state
    that the steady solver's own continuation from the flat start finds: R = 4,
    a = 0.03 → 0.5 on h = 0.05, the same w_s to Newton's tolerance (stol 1e-11
    relative to max |w| ≈ 10, times the conditioning of a few units)."""
    import numpy as np
    from mpi4py import MPI

    sys.path.insert(0, str(REPO / "benchmarks"))
    import steady_walk

    out = tmp_path / "state.csv"
    argv = ["--R", "4", "--a0", "0.03", "--a", "0.5", "--h", "0.05", "--h-coarse", "0.1"]
    assert steady_walk.main(argv + ["--out", str(out)], comm=MPI.COMM_SELF) == 0
    x, w = np.loadtxt(out, delimiter=",", unpack=True)
    p = steady_walk.solver(4.0, 0.5, 0.05, MPI.COMM_SELF)
    p.steady_state()
    xs, ws = p.gather_unknown()
    p.destroy()
    assert np.allclose(x, xs)
    assert np.max(np.abs(w - ws)) < 1e-8 * np.max(np.abs(ws))


def test_phase_aR_lines_alone_keep_the_stored_grid(tmp_path):
    """``phase_aR.py --lines --short --merge``: the λ* lines (R = 2, 4, 8) are computed
    and stored, the grid is the stored one untouched; ``--lines`` with ``--cells`` is
    refused before anything is computed."""
    import shutil

    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(REPO / "docs" / "data" / "phase_aR.csv", data)
    script = [sys.executable, str(REPO / "benchmarks" / "phase_aR.py")]
    run = dict(cwd=REPO, capture_output=True, text=True)
    args = ["--lines", "--short", "--merge", "--data", str(data), "--out", str(tmp_path / "o")]
    subprocess.run(script + args, check=True, **run)
    assert (data / "phase_aR.csv").read_text() == (REPO / "docs/data/phase_aR.csv").read_text()
    with open(data / "wavelength.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["line"], float(r["R"])) for r in rows] == [
        (line, R) for line in ("a = 0.03", "a R² = 0.48") for R in (2.0, 4.0, 8.0)
    ]
    # R = 4, a = 0.03 lies on both lines: the same cell, bands with λ* ≈ 23 (README)
    at4 = [float(r["wavelength"]) for r in rows if float(r["R"]) == 4.0]
    assert at4[0] == at4[1] and 20 < at4[0] < 26
    bad = subprocess.run(script + args + ["--cells", "2:0.1"], **run)
    assert bad.returncode != 0 and "--lines" in bad.stderr


def test_phase_aR_merges_stored_cells_beside_stored_lines(tmp_path):
    """``phase_aR.py --computed F --merge``: rows taken from a file (no computing) go
    into the stored grid while the stored λ* lines (text labels) are read and left
    byte for byte as they are."""
    import shutil

    data = tmp_path / "data"
    data.mkdir()
    for name in ("phase_aR.csv", "wavelength.csv"):
        shutil.copy(REPO / "docs" / "data" / name, data)
    with open(data / "phase_aR.csv") as fh:
        stored = list(csv.DictReader(fh))
    computed = tmp_path / "computed.csv"
    with open(computed, "w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=list(stored[0]))
        out.writeheader()
        out.writerow(dict(stored[0], lambda0="0.5"))  # one cell, "recomputed"
    script = [sys.executable, str(REPO / "benchmarks" / "phase_aR.py")]
    args = ["--computed", str(computed), "--merge", "--data", str(data)]
    subprocess.run(
        script + args + ["--out", str(tmp_path / "o")], check=True, cwd=REPO, capture_output=True
    )
    assert (data / "wavelength.csv").read_bytes() == (
        REPO / "docs/data/wavelength.csv"
    ).read_bytes()
    with open(data / "phase_aR.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(stored) and float(rows[0]["lambda0"]) == 0.5
    assert [r["lambda0"] for r in rows[1:]] == [r["lambda0"] for r in stored[1:]]


def test_axial_from_steady_exits_on_two_ranks(tmp_path):
    """``mpirun -n 2 benchmarks/axial_from_steady.py`` with its σ(k) prediction: the run
    finishes and the processes exit (with the prediction on rank 0 alone they hung at
    exit, here after the last row), and the prediction is the serial run's."""
    script = [sys.executable, str(REPO / "benchmarks" / "axial_from_steady.py")]
    args = ["--R", "4", "--L", "4", "--nx", "32", "--ny", "4", "--t-end", "2", "--every", "1"]
    out = {}
    for ranks in (1, 2):
        out[ranks] = tmp_path / f"n{ranks}"
        cmd = (["mpirun", "-n", "2"] if ranks == 2 else []) + script + args
        proc = subprocess.run(
            cmd + ["--out", str(out[ranks])], cwd=REPO, capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        rows = (out[ranks] / "modes.csv").read_text().splitlines()
        assert rows[-1].split(",")[0] == "2"  # the last output time reached
    import json

    one, two = (json.loads((out[r] / "prediction.json").read_text()) for r in (1, 2))
    assert (
        one["run"]["sigma"] == two["run"]["sigma"]
        and one["run"]["lambda0"] == two["run"]["lambda0"]
    )


def test_lambda0_placements_writes_both_lambda0_per_mesh(tmp_path):
    """``lambda0_placements.py``: one row per mesh N, N + 1 with the w pencil's λ₀ and the
    walls' (a = 0.5, R = 4: the two within the pencil's placement error of each other)."""
    out = tmp_path / "p.csv"
    script = [sys.executable, str(REPO / "benchmarks" / "lambda0_placements.py")]
    args = ["--R", "4", "--a", "0.5", "--cells", "400", "--placements", "1", "--csv", str(out)]
    subprocess.run(script + args, check=True, cwd=REPO, capture_output=True)
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert [int(float(r["cells"])) for r in rows] == [400, 401]
    pencil = [float(r["lambda0_pencil"]) for r in rows]
    walls = [float(r["lambda0_walls"]) for r in rows]
    assert all(math.isfinite(v) for v in pencil + walls)
    assert abs(walls[0] - pencil[0]) < 0.05 * max(1.0, abs(pencil[0]))


def test_contacts_convergence_writes_both_states(tmp_path):
    """``contacts_convergence.py`` at R = 8, a = 1: the element states on N and N + 1
    cells, the fitted state on halved meshes (μ_s changes shrink by about 4 per halving,
    order 2) and the figure."""
    out = tmp_path / "c"
    script = [sys.executable, str(REPO / "benchmarks" / "contacts_convergence.py")]
    args = ["--R", "8", "--a", "1", "--cells", "1280", "--halvings", "3", "--out", str(out)]
    subprocess.run(script + args, check=True, cwd=REPO, capture_output=True)
    with open(out / "elements.csv") as fh:
        elements = list(csv.DictReader(fh))
    with open(out / "fitted.csv") as fh:
        fitted = list(csv.DictReader(fh))
    assert [int(float(r["cells"])) for r in elements] == [1280, 1281]
    mu = [float(r["mu"]) for r in fitted]
    changes = [abs(b - a) for a, b in zip(mu, mu[1:])]
    assert len(changes) == 3 and all(3.0 < p / q < 5.0 for p, q in zip(changes, changes[1:]))
    assert (out / "contacts_convergence.png").stat().st_size > 10_000
