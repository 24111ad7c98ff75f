"""The demos run end to end in their short mode and write what they promise."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def run_demo(name, *args):
    return subprocess.run(
        [sys.executable, str(REPO / "demos" / name), *args],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )


def test_radial_demo_short(tmp_path):
    out = tmp_path / "radial"
    proc = run_demo("radial_segregation.py", "--short", "--out", str(out))
    for name in ("fig2_radial_evolution", "fig3_static_profiles"):
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}.csv").stat().st_size > 1_000
    with open(out / "agreement.csv") as fh:
        rows = {r["quantity"]: float(r["value"]) for r in csv.DictReader(fh)}
    # short mode: FD at Δx = 0.2 and FEM at h = 0.1 agree to O(h²) ~ 1e-3
    assert rows["|FEM - FD| at t = 10"] < 5e-3
    assert rows["|FEM steady - BVP| (a = 0.03)"] < 1e-4
    with open(out / "timeseries.csv") as fh:
        series = list(csv.DictReader(fh))
    mass = np.array([float(r["mass"]) for r in series])
    assert len(series) > 100 and np.ptp(mass) < 1e-12
    assert "refused" in proc.stdout


def test_axial_demo_short(tmp_path):
    out = tmp_path / "axial"
    run_demo("axial_bands.py", "--short", "--out", str(out))
    for name in ("fig4_frames", "fig5_axial_profiles"):
        assert (out / f"{name}.png").stat().st_size > 5_000
        assert (out / f"{name}.csv").stat().st_size > 1_000
    assert (out / "fig4_frames_mesh.png").stat().st_size > 5_000  # rendered by VTK
    assert (out / "fields.xdmf").exists() and (out / "fields.h5").stat().st_size > 10_000
    with open(out / "fig5_axial_profiles.csv") as fh:
        header = next(csv.reader(fh))
    assert "psi_x0_t100" in header and "psi_x4_t150" in header
    with open(out / "timeseries.csv") as fh:
        t = np.array([float(r["t"]) for r in csv.DictReader(fh)])
    assert t[0] == 0 and t[-1] == 150 and np.all(np.diff(t) > 0)


def test_phase_diagram_demo_short(tmp_path):
    out = tmp_path / "phase"
    run_demo("phase_diagram.py", "--short", "--out", str(out))
    for name in ("phase_ab", "phase_aR", "fig4_dispersion"):
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}.csv").stat().st_size > 100
    with open(out / "phase_ab.csv") as fh:
        rows = list(csv.DictReader(fh))
    regimes = {int(float(r["regime"])) for r in rows}
    assert {0, 1, 2} <= regimes  # homogeneous, radial only and banded points all occur
    text = (out / "summary.txt").read_text()
    assert "a = 0.1, b = 0.9, R = 4: radial only" in text and "λ* =" in text
