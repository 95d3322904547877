#!/usr/bin/env bash
# Training-recipe A/B at equal wall-clock (docs/benchmarks.md "Training recipe A/B"): the paper's code's cIMLE
# recipe (the preset's defaults) against imlectl's earlier recipe (selection of 64 windows reused for 10
# steps, jitter 0.1, warm-up 500, clip 1.0, EMA every step, unsplit Maze2D windows), trained side by side with one
# thread each for CHUNKS chunks of CHUNK seconds; after each chunk both runs are copied (RUN-after-Ns) and every
# copy is evaluated on EPISODES episodes. A chunk ends with SIGTERM, on which `imlectl train` saves a checkpoint
# at its next step; --resume continues, and a rerun skips the chunks already copied. Plain fp32 training (no
# torch.compile: its minutes of compilation would be paid again at every chunk).
# Usage: bash pipelines/recipe-ab.sh [WORKDIR]
#   (env: TASK=maze2d-umaze|medium|large, CHUNK=1200, CHUNKS=3, EPISODES=100, SET="key=value ..." for both)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs/recipe-ab}
task=${TASK:-maze2d-umaze}
chunk=${CHUNK:-1200}
chunks=${CHUNKS:-3}
episodes=${EPISODES:-100}
sets=()
for setting in ${SET:-}; do sets+=(--set "$setting"); done
[ -n "${VIRTUAL_ENV:-}" ] || . .venv/bin/activate

case $task in
  maze2d-*)
    maze=${task#maze2d-}
    horizon=$(python -c "from imlectl.config import resolve_preset; print(resolve_preset('$task').task.horizon)")
    [ -d "$work/raw" ] || imlectl data generate maze2d --maze "$maze" --seed 0 --out "$work/raw"
    [ -d "$work/windows-authors" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --out "$work/windows-authors"
    [ -d "$work/windows-before" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --no-split-at-goal-exit --out "$work/windows-before"
    before_train=(--set imle.latent_noise=0.1)
    ;;
  *) echo "recipe-ab: TASK must be maze2d-umaze, maze2d-medium or maze2d-large, got $task" >&2 && exit 2 ;;
esac
before_train+=(--set imle.inner_steps=10 --set imle.select_size=64 --set train.accumulate=1
  --set train.warmup_steps=500 --set train.grad_clip=1.0 --set train.ema_every=1 --set train.ema_start=0)
common=(--preset "$task" --seed 0 --threads 1 --resume --set train.checkpoint_every=500 "${sets[@]}")

for ((i = 1; i <= chunks; i++)); do
  [ -d "$work/run-before-after-$((i * chunk))s" ] && continue
  timeout -k 300 "$chunk" imlectl train "${common[@]}" --data "$work/windows-authors" --out "$work/run-authors" \
    >>"$work/train-authors.log" 2>&1 &
  timeout -k 300 "$chunk" imlectl train "${common[@]}" "${before_train[@]}" --data "$work/windows-before" \
    --out "$work/run-before" >>"$work/train-before.log" 2>&1 &
  wait  # (timeout exits 124 when it stops a chunk; wait without arguments returns 0)
  for arm in authors before; do
    [ -d "$work/run-$arm" ] || { echo "recipe-ab: $arm wrote no checkpoint in $((i * chunk)) s" >&2 && exit 1; }
    rm -rf "$work/run-$arm-after-$((i * chunk))s"
    cp -r "$work/run-$arm" "$work/run-$arm-after-$((i * chunk))s"
  done
done

evals=()
for ((i = 1; i <= chunks; i++)); do
  for arm in authors before; do
    run="$work/run-$arm-after-$((i * chunk))s"
    [ -d "$run-eval" ] || imlectl eval --planner imle --task "$task" --checkpoint "$run" --episodes "$episodes" \
      --seed 0 --threads 2 --out "$run-eval"
    evals+=(--in "$run-eval")
  done
done
imlectl report "${evals[@]}" --out "$work/report"
echo "recipe-ab: $work/report/report.md"
