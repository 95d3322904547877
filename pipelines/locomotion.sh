#!/usr/bin/env bash
# The D4RL locomotion benchmark of docs/locomotion.md (paper Table I) for one env and dataset, end to end:
# D4RL-style data from the behaviour policy, windows with returns, exponential reward weights, the cIMLE
# generator, the value function and Diffuser, then score-ranked MPC episodes of IMLE and Diffuser in MuJoCo.
# Hours on 2 CPU cores: each training runs STEPS steps (default 10000; the paper trains 100k) and is
# resumable, so a killed run continues. CI runs it on tiny sizes (tests/test_pipelines.py).
# Usage: bash pipelines/locomotion.sh [WORKDIR]
#   (env: ENV=hopper|walker2d|halfcheetah, POLICY=medium|expert|medium-expert, DATA_STEPS=1000000, STEPS,
#    EPISODES=10, DIFFUSER_EPISODES=2, MAX_STEPS=1000, THREADS=2, IMLECTL_DATA=data (the policies' folder),
#    SET="key=value ..." preset overrides for every training, e.g. a smaller network,
#    GRAPH= the IMLE networks' --graph, eager or compiled (default: the fastest here, imlectl/models/fastest.py))
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs/locomotion}
env=${ENV:-hopper}
policy=${POLICY:-medium}
data_steps=${DATA_STEPS:-1000000}
steps=${STEPS:-10000}
episodes=${EPISODES:-10}
max_steps=${MAX_STEPS:-1000}
threads=${THREADS:-2}
sets=()
for setting in ${SET:-}; do sets+=(--set "$setting"); done
graph=()
[ -z "${GRAPH:-}" ] || graph=(--graph "$GRAPH")
[ -n "${VIRTUAL_ENV:-}" ] || . .venv/bin/activate  # created by pipelines/test.sh
name="$work/$env-$policy"
horizon=32
[ "$env" != halfcheetah ] || horizon=4  # the presets' H: Diffuser's and the paper's code's halfcheetah network

[ -d "$name" ] || imlectl data generate loco --env "$env" --policy "$policy" --steps "$data_steps" --seed 0 \
  --out "$name"  # the policies in data/policies ($IMLECTL_DATA/policies when set)
[ -d "$name-w" ] || imlectl data prepare d4rl --in "$name" --horizon "$horizon" --out "$name-w"
[ -d "$name-wexp" ] || imlectl weights --in "$name-w" --scheme exp --out "$name-wexp"
imlectl train --preset "loco-$env" --data "$name-w" --weights "$name-wexp" --out "$name-imle" --steps "$steps" \
  --seed 0 --threads "$threads" --resume "${sets[@]}"
imlectl train --model value --preset "diffuser-loco-$env" --data "$name-w" --out "$name-value" --steps "$steps" \
  --seed 0 --threads "$threads" --resume "${sets[@]}"
imlectl train --model diffusion --preset "diffuser-loco-$env" --data "$name-w" --out "$name-diffuser" \
  --steps "$steps" --seed 0 --threads "$threads" --resume "${sets[@]}"
imlectl eval --task "$env" --planner imle --checkpoint "$name-imle" --value "$name-value" --episodes "$episodes" \
  --max-steps "$max_steps" --seed 0 --threads "$threads" "${graph[@]}" --out "$name-eval-imle"
# Diffuser plans 40 network passes per step (20 denoising steps, 2 value gradients each): fewer episodes
imlectl eval --task "$env" --planner diffuser --checkpoint "$name-diffuser" --value "$name-value" \
  --episodes "${DIFFUSER_EPISODES:-2}" --max-steps "$max_steps" --seed 0 --threads "$threads" \
  --out "$name-eval-diffuser"
imlectl report --in "$name-eval-imle" --in "$name-eval-diffuser" --in "$name-imle" --out "$name-report"
echo "locomotion: open $name-report/report.md"
