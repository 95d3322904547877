#!/usr/bin/env bash
# Training-recipe A/B at equal wall-clock (docs/benchmarks.md "Training recipe A/B"): the paper's code's cIMLE
# recipe (the preset's defaults) against imlectl's earlier recipe (a selection reused for 10 steps, jitter 0.1,
# warm-up 500 then constant, clip 1.0, EMA every step; Maze2D windows unsplit; locomotion windows with the limits
# normaliser, unpadded, without the termination penalty, and a value function trained on them), trained side by
# side with one thread each for CHUNKS chunks of CHUNK seconds; after each chunk both runs are copied
# (RUN-after-Ns) and every copy is evaluated on EPISODES episodes. A chunk ends with SIGTERM, on which
# `imlectl train` saves a checkpoint at its next step; --resume continues, and a rerun skips the chunks already
# copied. Plain fp32 training (no torch.compile: its minutes of compilation would be paid again at every chunk).
# Usage: bash pipelines/recipe-ab.sh [WORKDIR]
#   (env: TASK=maze2d-umaze|maze2d-medium|maze2d-large|hopper|walker2d|halfcheetah, CHUNK=1200, CHUNKS=3,
#    EPISODES=100 (Maze2D) or 10 (locomotion), DATA_STEPS=1000000 and VALUE_STEPS=5000 (locomotion),
#    SET="key=value ..." for both arms)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs/recipe-ab}
task=${TASK:-maze2d-umaze}
chunk=${CHUNK:-1200}
chunks=${CHUNKS:-3}
sets=()
for setting in ${SET:-}; do sets+=(--set "$setting"); done
[ -n "${VIRTUAL_ENV:-}" ] || . .venv/bin/activate

case $task in
  maze2d-*)
    maze=${task#maze2d-}
    preset=$task
    horizon=$(python -c "from imlectl.config import resolve_preset; print(resolve_preset('$preset').task.horizon)")
    [ -d "$work/raw" ] || imlectl data generate maze2d --maze "$maze" --seed 0 --out "$work/raw"
    [ -d "$work/windows-authors" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --out "$work/windows-authors"
    [ -d "$work/windows-before" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --no-split-at-goal-exit --out "$work/windows-before"
    before_train=(--set imle.latent_noise=0.1 --set imle.select_size=64)
    episodes=${EPISODES:-100}
    ;;
  hopper | walker2d | halfcheetah)
    preset=loco-$task
    horizon=$(python -c "from imlectl.config import resolve_preset; print(resolve_preset('$preset').task.horizon)")
    [ -d "$work/raw" ] || imlectl data generate loco --env "$task" --policy medium --steps "${DATA_STEPS:-1000000}" \
      --seed 0 --out "$work/raw"
    [ -d "$work/windows-authors" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --out "$work/windows-authors"
    [ -d "$work/windows-before" ] || imlectl data prepare d4rl --in "$work/raw" --horizon "$horizon" \
      --normalizer limits --no-padding --termination-penalty 0 --out "$work/windows-before"
    for arm in authors before; do
      [ -d "$work/weights-$arm" ] || imlectl weights --in "$work/windows-$arm" --scheme exp --out "$work/weights-$arm"
      # the value ranks the arm's candidates in its own normalised units, so each arm has its own, same budget
      imlectl train --model value --preset "diffuser-$preset" --data "$work/windows-$arm" --out "$work/value-$arm" \
        --steps "${VALUE_STEPS:-5000}" --seed 0 --threads 1 --resume >>"$work/value-$arm.log" 2>&1 &
    done
    wait
    before_train=(--set imle.latent_noise=0.1 --set train.lr_schedule=constant)
    episodes=${EPISODES:-10}
    ;;
  *)
    echo "recipe-ab: TASK must be maze2d-umaze, maze2d-medium, maze2d-large, hopper, walker2d or halfcheetah, got $task" >&2
    exit 2
    ;;
esac
before_train+=(--set imle.inner_steps=10 --set train.accumulate=1 --set train.warmup_steps=500
  --set train.grad_clip=1.0 --set train.ema_every=1 --set train.ema_start=0)
common=(--preset "$preset" --seed 0 --threads 1 --resume --set train.checkpoint_every=500 "${sets[@]}")

weights_authors=() weights_before=() eval_task=(--task "$task")
if [ -d "$work/weights-authors" ]; then
  weights_authors=(--weights "$work/weights-authors") weights_before=(--weights "$work/weights-before")
fi
for ((i = 1; i <= chunks; i++)); do
  [ -d "$work/run-before-after-$((i * chunk))s" ] && continue
  timeout -k 300 "$chunk" imlectl train "${common[@]}" --data "$work/windows-authors" --out "$work/run-authors" \
    "${weights_authors[@]}" >>"$work/train-authors.log" 2>&1 &
  timeout -k 300 "$chunk" imlectl train "${common[@]}" "${before_train[@]}" --data "$work/windows-before" \
    --out "$work/run-before" "${weights_before[@]}" >>"$work/train-before.log" 2>&1 &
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
    value=()
    [ ! -d "$work/value-$arm" ] || value=(--value "$work/value-$arm")
    [ -d "$run-eval" ] || imlectl eval --planner imle "${eval_task[@]}" --checkpoint "$run" "${value[@]}" \
      --episodes "$episodes" --seed 0 --threads 2 --out "$run-eval"
    evals+=(--in "$run-eval")
  done
done
imlectl report "${evals[@]}" --out "$work/report"
echo "recipe-ab: $work/report/report.md"
