#!/usr/bin/env bash
# A newcomer's first run, on the embedded default (Maze2D umaze generated locally, no download):
# set up a virtual environment, generate D4RL's 1M-step umaze dataset, train the umaze preset for a short
# budget, evaluate on 20 episodes and write a report. About 15 minutes on 2 CPU cores: 500 steps of the paper's
# code's recipe (64 fresh windows a step; 102 +- 6 on 100 episodes at that budget, docs/benchmarks.md).
# Usage: bash pipelines/quickstart.sh [WORKDIR]   (env: STEPS=N training steps, default 500)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs/quickstart}
steps=${STEPS:-500}

if [ ! -x .venv/bin/imlectl ]; then
  python3 -m venv .venv
  .venv/bin/pip install --quiet --upgrade pip
  .venv/bin/pip install --quiet -e .
fi
. .venv/bin/activate

imlectl data generate maze2d --maze umaze --seed 0 --out "$work/umaze-raw"
imlectl data prepare d4rl --in "$work/umaze-raw" --horizon 128 --out "$work/umaze-h128"
# precision auto: bf16 autocast where the CPU has bfloat16 kernels (about 2x faster with AMX), else fp32
# (bf16 on an AVX2-only CPU is many times slower; docs/benchmarks.md); --resume continues a killed run.
imlectl train --preset maze2d-umaze --data "$work/umaze-h128" --out "$work/umaze-run" --steps "$steps" \
  --seed 0 --set train.precision=auto --resume
imlectl eval --planner imle --task maze2d-umaze --checkpoint "$work/umaze-run" --episodes 20 --seed 0 \
  --out "$work/umaze-eval"
imlectl report --in "$work/umaze-eval" --in "$work/umaze-run" --out "$work/report"
echo "quickstart: open $work/report/report.md"
