"""``model.formulation = "auto"`` (the default): the ψ (artanh) form for the paper's
scenes and every scene it ran before, the entropy form where the drive saturates the
state; the choice recorded in the run folder and kept by a restart."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_drum.scene import Domain, Initial, Model, Scene, SceneError, Time
from fem_drum.scene.formulation import (
    choose_formulation,
    estimate_saturation,
    psi_form_limit,
)

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import extremes  # noqa: E402


def scene(a=0.03, R=4.0, b=0.9, h=0.1, formulation="auto", L=None, **kw):
    return Scene(
        domain=Domain(R=R, L=L, h=h),
        model=Model(a=a, b=b, formulation=formulation),
        initial=kw.pop("initial", Initial(seed=1)),
        time=Time(**{"dt": 0.01, "t_end": 1.0, **kw}),
    )


def test_auto_is_the_default():
    assert Model().formulation == "auto"
    assert choose_formulation(scene(formulation="entropy")).name == "entropy"
    assert choose_formulation(scene(formulation="log_free")).reason == "as the scene sets"


@pytest.mark.parametrize("path", sorted((REPO / "scenes").glob("*.toml")), ids=lambda p: p.stem)
def test_the_papers_scenes_keep_the_psi_form(path):
    choice = choose_formulation(Scene.from_toml(path))
    assert choice.name == "artanh", choice.reason


# stress cases that held in the ψ form but are solved in the entropy form since the 2D
# limit (PSI_FORM_2D_SHIFT): 2D-b3's estimate, −2.83 at h = 0.25, is that at which the
# 2D ψ form stopped for a = 0.03, R = 8.5 (docs/data/formulation_rule_2d.csv)
MOVED_TO_ENTROPY = {"2D-b3"}


def test_every_case_the_psi_form_held_keeps_it():
    """The stress suite's cases that held in the ψ form (before "auto") are still
    solved in it, so their numbers do not change; the three that pin "artanh" are
    those "auto" would now solve in the entropy form (or the ψ form's mesh limit), and
    ``MOVED_TO_ENTROPY`` those the 2D limit moved."""
    for case in extremes.CASES:
        try:
            sc = case.scene()
        except SceneError:
            continue
        if case.model.get("formulation"):
            continue
        expected = "entropy" if case.name in MOVED_TO_ENTROPY else "artanh"
        assert choose_formulation(sc).name == expected, case.name


@pytest.mark.parametrize("a, R", [(0.5, 4.0), (1.0, 4.0), (0.03, 16.0), (0.03, 32.0), (0.03, 64.0)])
def test_saturating_drives_take_the_entropy_form(a, R):
    choice = choose_formulation(scene(a=a, R=R))
    assert choice.name == "entropy" and "auto" in choice.reason
    assert estimate_saturation(scene(a=a, R=R)).log10_gap < psi_form_limit(0.1)


def test_the_estimate_follows_mean_and_units():
    """The mixture's mean moves the interface (more "+" phase: a lower C); a scene in
    physical units gets the same estimate as its dimensionless form."""
    from fem_drum.scene import Units

    e0 = estimate_saturation(scene(a=0.2))
    e1 = estimate_saturation(scene(a=0.2, initial=Initial(mean=0.5, amplitude=0.05)))
    assert e1.C < e0.C
    dimless = scene(a=0.2)
    physical = dimless.in_units(Units(D=2.0, K=3.0, length="cm", time="s"))
    assert estimate_saturation(physical).W == pytest.approx(estimate_saturation(dimless).W)


@pytest.mark.parametrize(
    "table, cases, stops",
    [
        ("formulation_rule.csv", 50, 10),
        ("formulation_rule_2d.csv", 40, 15),
        ("formulation_rule_2d_L32.csv", 10, 4),
        ("formulation_rule_2d_h1.csv", 26, 7),
        ("formulation_rule_2d_b.csv", 30, 17),
    ],
    ids=["1d", "2d", "2d-L32", "2d-h1", "2d-b"],
)
def test_the_rule_agrees_with_its_measurement(table, cases, stops):
    """docs/data/formulation_rule.csv and the 2D tables formulation_rule_2d*.csv
    (benchmarks/formulation_rule.py, with ``--L 8`` and ``--L 32``): wherever the ψ form
    stopped, "auto" takes the entropy form; the estimate in the table is the rule's
    (the table was made with this code)."""
    import csv

    with open(REPO / "docs" / "data" / table) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= cases
    stopped = 0
    for r in rows:
        # the 2D table's drums (its L column) get the same radial estimate, own h
        L = float(r["L"]) if r.get("L") else None
        sc = scene(a=float(r["a"]), R=float(r["R"]), b=float(r["b"]), h=float(r["h"]), L=L)
        choice = choose_formulation(sc)
        assert choice.name == r["auto_picks"]
        assert estimate_saturation(sc).log10_gap == pytest.approx(
            float(r["estimate_log10_gap"]), abs=0.006
        )
        if r["psi_form"] != "ran":
            stopped += 1
            assert choice.name == "entropy", r
        assert r["entropy_status"] == "ran", r
    assert stopped >= stops


def test_the_estimate_against_the_steady_state(comm):
    """The sharp-interface estimate against the relaxed entropy-form steady state of
    a = 0.5, R = 4 (h = 0.05): w at the centre and at the walls and μ.  The rule needs
    the closest approach to about a decade: |Δw| ≤ ln(10)/2 (1 − |ψ| ∝ e^{−2|w|})."""
    from fem_drum.timestepping import Simulation

    sc = scene(a=0.5, h=0.05, initial=Initial(amplitude=0.0), formulation="entropy")
    est = estimate_saturation(sc)
    sim = Simulation(sc, comm)
    sim.relax(tol=1e-10, max_steps=400)
    x, w = sim.gather("w")
    _, mu = sim.gather("mu")
    sim.close()
    tol = np.log(10.0) / 2
    assert abs(w[np.argmin(np.abs(x[:, 0]))] - est.w_max) < tol
    assert abs(w[0] - est.w_min) < tol and abs(w[-1] - est.w_min) < tol
    assert abs(-np.mean(mu) - est.C) < tol


def _fem_drum(*args):
    return subprocess.run(
        [sys.executable, "-m", "fem_drum", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=300,
    )


def test_run_folder_says_which_and_why_and_restart_keeps_it(tmp_path):
    """`fem-drum run`: one line names the formulation and why; run.json and the
    checkpoint record it.  A restart with "auto" continues in the recorded form even
    where the rule would pick the other (here: a run set to "entropy" explicitly); an
    explicit different formulation is refused naming model.formulation."""
    text = (
        "[domain]\nR = 4.0\nh = 0.2\n[model]\na = 0.03\nb = 0.9\n{form}"
        "[initial]\nseed = 1\n[time]\ndt = 0.01\nt_end = {t_end}\n"
        "[output]\nfields = false\n"
    )
    auto = tmp_path / "auto.toml"
    auto.write_text(text.format(form="", t_end=0.2))
    out = tmp_path / "A"
    proc = _fem_drum("run", auto, "-o", out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "formulation artanh (auto: sharp-interface estimate" in proc.stdout + proc.stderr
    status = json.loads((out / "run.json").read_text())
    assert status["formulation"] == "artanh" and "auto" in status["formulation_reason"]
    state = json.loads((out / "checkpoint.bp" / "state.json").read_text())
    assert state["formulation"] == "artanh"

    ent = tmp_path / "entropy.toml"
    ent.write_text(text.format(form='formulation = "entropy"\n', t_end=0.1))
    B = tmp_path / "B"
    assert _fem_drum("run", ent, "-o", B).returncode == 0
    auto_longer = tmp_path / "auto2.toml"
    auto_longer.write_text(text.format(form="", t_end=0.2))
    proc = _fem_drum("run", auto_longer, "--restart", B)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "formulation entropy (auto: kept from the checkpoint)" in proc.stdout + proc.stderr
    assert json.loads((B / "run.json").read_text())["formulation"] == "entropy"
    assert json.loads((B / "checkpoint.bp" / "state.json").read_text())["formulation"] == "entropy"
    proc = _fem_drum(
        "run",
        auto_longer,
        "--restart",
        B,
        "--set",
        'model.formulation="artanh"',
        "--set",
        "time.t_end=0.3",
    )
    assert proc.returncode == 2 and "model.formulation" in proc.stdout + proc.stderr


def test_a_checkpoint_from_before_auto_restarts_with_auto(tmp_path):
    """A run folder written before "auto" existed records formulation = "artanh"
    (then the default) and no resolved formulation in state.json: a restart from a
    scene that says nothing (now "auto", which resolves to artanh there) is allowed."""
    text = (
        "[domain]\nR = 4.0\nh = 0.2\n[model]\na = 0.03\nb = 0.9\n{form}"
        "[initial]\nseed = 1\n[time]\ndt = 0.01\nt_end = {t_end}\n[output]\nfields = false\n"
    )
    old = tmp_path / "old.toml"
    old.write_text(text.format(form='formulation = "artanh"\n', t_end=0.1))
    A = tmp_path / "A"
    assert _fem_drum("run", old, "-o", A).returncode == 0
    path = A / "checkpoint.bp" / "state.json"
    state = json.loads(path.read_text())
    del state["formulation"]  # as the first formats wrote it
    path.write_text(json.dumps(state, indent=1))
    new = tmp_path / "new.toml"
    new.write_text(text.format(form="", t_end=0.2))
    proc = _fem_drum("run", new, "--restart", A)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_show_prints_the_choice(tmp_path):
    proc = _fem_drum("show", REPO / "scenes" / "fig2_radial.toml")
    assert proc.returncode == 0, proc.stderr
    assert "formulation artanh (auto:" in proc.stdout


def test_simulation_records_the_choice():
    from fem_drum.timestepping import Simulation

    sim = Simulation(scene(a=0.5, h=0.2), MPI.COMM_WORLD)
    assert sim.formulation.name == "entropy" and sim.formulation_choice.requested == "auto"
    assert sim.checkpoint_state()["formulation"] == "entropy"
    sim.close()
