#!/usr/bin/env bash
# The whole Maze2D chain on tiny sizes (a minute or two on 2 cores): generate -> prepare -> train ->
# eval -> report, plus a check that the same seed gives byte-identical data. The test suite runs it.
# Usage: bash pipelines/smoke.sh [WORKDIR]   (env: THREADS=N torch threads, default torch's own)
set -euo pipefail
work=${1:-$(mktemp -d)}
threads=${THREADS:-0}
mkdir -p "$work"

imlectl data generate maze2d --maze umaze --steps 20000 --seed 0 --out "$work/raw"
imlectl data generate maze2d --maze umaze --steps 20000 --seed 0 --out "$work/raw-again"
cmp "$work/raw/data.hdf5" "$work/raw-again/data.hdf5"

imlectl data prepare d4rl --in "$work/raw" --horizon 128 --out "$work/windows"
imlectl train --preset maze2d-umaze --data "$work/windows" --out "$work/run" --steps 10 --seed 0 \
  --threads "$threads" --set train.checkpoint_every=5 --set train.log_every=5
# eager: compiling the network (the default where a C++ compiler is found) would outlast these 5 episodes
imlectl eval --planner imle --task maze2d-umaze --checkpoint "$work/run" --episodes 5 --seed 0 --graph eager \
  --threads "$threads" --out "$work/eval"
imlectl report --in "$work/eval" --in "$work/run" --out "$work/report"
test -s "$work/report/report.md"
echo "smoke: all stages wrote their artifacts under $work"
