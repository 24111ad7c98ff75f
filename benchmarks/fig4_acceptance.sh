#!/bin/bash
# Issue 16's Fig. 4 acceptance, side by side in one go: the Fig. 4 scene to t = 20000
# with the old draft (the scene as is), settings chosen from benchmarks/frontier_2d.py
# (break-up error at t = 1200 <= 1e-2 and at the draft level) and the old default
# settings, then each run's break-up error at t = 1200 against that benchmark's
# reference (out/frontier_fig4_ref.npy, written by its fig4 part).  Wall times:
# fem-drum's own "... s wall" line (the run loop with field output and checkpoints;
# setup excluded).
#
#   benchmarks/fig4_acceptance.sh [RANKS] [NAME ...]   # default: 2 ranks; the four runs of
#                                                      # docs/performance.md (NAMEs below)
set -euo pipefail
N=${1:-2}
shift || true
RUN=(scripts/fenicsx-env mpirun -n "$N" python3 -m fem_drum run scenes/fig4_axial.toml --overwrite)
declare -A SETS=(
  [old_draft]=""
  [bdf2_draft]="--set time.scheme=bdf2"
  [bdf2_draft_loose]="--set time.scheme=bdf2 --set time.tol=1e-2 --set time.rtol=1e-1"
  [bdf2_draft_100]="--set time.scheme=bdf2 --set time.dt_max=100"
  [arkimex_50]="--set time.scheme=petsc --set time.tol=1e-2 --set time.dt_max=50 -fem_drum_ts_type arkimex"
  [arkimex4_200]="--set time.scheme=petsc --set time.tol=1e-2 --set time.dt_max=200 -fem_drum_ts_type arkimex -fem_drum_ts_arkimex_type 4"
  [arkimex4_400]="--set time.scheme=petsc --set time.tol=1e-2 --set time.dt_max=400 -fem_drum_ts_type arkimex -fem_drum_ts_arkimex_type 4"
  [arkimex4_1000]="--set time.scheme=petsc --set time.tol=1e-2 --set time.dt_max=1000 -fem_drum_ts_type arkimex -fem_drum_ts_arkimex_type 4"
  [arkimex4_1000_tol3e-2]="--set time.scheme=petsc --set time.tol=3e-2 --set time.dt_max=1000 -fem_drum_ts_type arkimex -fem_drum_ts_arkimex_type 4"
  [arkimex4_100]="--set time.scheme=petsc --set time.tol=1e-2 --set time.dt_max=100 -fem_drum_ts_type arkimex -fem_drum_ts_arkimex_type 4"
  [old_default]="--set time.tol=1e-9 --set time.rtol=1e-2"
)
NAMES=("$@")
[ ${#NAMES[@]} -gt 0 ] || NAMES=(old_default old_draft arkimex4_1000 bdf2_draft_100)
for name in "${NAMES[@]}"; do
  # shellcheck disable=SC2086
  "${RUN[@]}" -o "out/acc_$name" ${SETS[$name]} 2>&1 | grep -E "finished:|failed|interrupted" | sed "s/^/$name: /"
done
for name in "${NAMES[@]}"; do
  scripts/fenicsx-env python3 benchmarks/breakup_error.py "out/acc_$name"
done
