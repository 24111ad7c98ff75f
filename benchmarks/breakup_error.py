"""The break-up error of a finished ``fem-drum run`` of the Fig. 4 scene: max |ψ − ψ_ref|
at t = 1200 over the nodes, ψ_ref the Richardson BDF2 reference that
``benchmarks/frontier_2d.py`` saved (``out/frontier_fig4_ref.npy``: x, y, ψ_ref).

    scripts/fenicsx-env python3 benchmarks/breakup_error.py OUT [OUT ...] [--ref FILE]

The run folder's fields at t = 1200 (an output time of scenes/fig4_axial.toml) are
matched to the reference's nodes by their coordinates, rounded to 1e-3 (the file's
geometry is not stored to full precision)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fem_drum.runfolder.fields import read_fields


def breakup_error(folder: Path, ref: np.ndarray, t: float = 1200.0) -> float:
    times, points, fields = read_fields(folder)
    hits = [k for k, tk in enumerate(times) if abs(tk - t) <= 1e-9 * max(1.0, t)]
    if not hits:
        raise SystemExit(f"{folder}: no field at t = {t:g} (times {times})")
    psi = fields["psi"][hits[0]]
    key = {(round(x, 3), round(y, 3)): i for i, (x, y) in enumerate(points[:, :2])}
    idx = [key.get((round(x, 3), round(y, 3))) for x, y in ref[:, :2]]
    if any(i is None for i in idx):
        raise SystemExit(f"{folder}: its mesh is not the reference's")
    return float(np.max(np.abs(psi[idx] - ref[:, 2])))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", type=Path, nargs="+")
    parser.add_argument("--ref", type=Path, default=Path("out/frontier_fig4_ref.npy"))
    parser.add_argument("--t", type=float, default=1200.0)
    args = parser.parse_args(argv)
    ref = np.load(args.ref)
    for folder in args.folders:
        error = breakup_error(folder, ref, args.t)
        print(f"{folder}: break-up error at t = {args.t:g}: {error:.3e}")


if __name__ == "__main__":
    main()
