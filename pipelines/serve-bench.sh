#!/usr/bin/env bash
# Served planning against in-process planning (docs/benchmarks.md, "Planning as a service"): `imlectl serve` on
# 127.0.0.1 with a navigation checkpoint, the replay load generator sending REQUESTS plan requests at RATE Hz
# over the first SCENES evaluation scenes, then `eval --closed-loop` on the same scenes at the same rate, in
# process. Both print their rate, latency p50 / p99 and misses; WORKDIR gets replay.json and the evaluation.
# A CHECKPOINT ending in .onnx is an exported navigation plan (`imlectl export onnx`): the server and the closed
# loop then run planner imle-onnx from DEPLOY_VENV (the deploy extra's environment; the server imports no
# torch), its K the file's, and PLANNER, CANDIDATES and FAST do not apply.
# Usage: bash pipelines/serve-bench.sh CHECKPOINT WINDOWS [WORKDIR]
#   (env: PLANNER=imle-mppi, CANDIDATES=8, RATE=50, REQUESTS=10000, THREADS=1 (the server's and the closed
#    loop's torch or ONNX Runtime threads), PORT=5599, FAST=1 (0: the eager channels-first network, nothing
#    compiled, instead of the compiled time-major one), DEPLOY_VENV=.venv-deploy)
set -euo pipefail
cd "$(dirname "$0")/.."
checkpoint=${1:?usage: serve-bench.sh CHECKPOINT WINDOWS [WORKDIR]}
windows=${2:?usage: serve-bench.sh CHECKPOINT WINDOWS [WORKDIR]}
work=${3:-runs/serve-bench}
planner=${PLANNER:-imle-mppi}
candidates=${CANDIDATES:-8}
rate=${RATE:-50}
requests=${REQUESTS:-10000}
threads=${THREADS:-1}
address="tcp://127.0.0.1:${PORT:-5599}"
[ -n "${VIRTUAL_ENV:-}" ] || . .venv/bin/activate
if [ "${FAST:-1}" = 1 ]; then speed=(--layout time-major --graph compiled); else speed=(--graph eager); fi
planning=imlectl  # the server's and the closed loop's command, and how they pick the planner
choice=(--planner "$planner" --candidates "$candidates")
if [[ "$checkpoint" == *.onnx ]]; then
  planning=${DEPLOY_VENV:-.venv-deploy}/bin/imlectl
  choice=(--planner imle-onnx)
  speed=()
fi
mkdir -p "$work"
# the scenes the requests span: each scene is H dt seconds of requests at RATE (H 20, dt 0.4 s: 8 s)
scenes=$(python -c "import math; print(max(1, math.ceil($requests / round(8.0 * $rate))))")

"$planning" serve "${choice[@]}" --checkpoint "$checkpoint" --rate "$rate" --bind "$address" \
  --threads "$threads" "${speed[@]}" &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
imlectl serve --replay "$windows" --connect "$address" --rate "$rate" --requests "$requests" --scenes "$scenes" \
  --out "$work/replay.json"
kill -TERM "$server"
wait "$server"
trap - EXIT
"$planning" eval --task ucy "${choice[@]}" --checkpoint "$checkpoint" --data "$windows" --closed-loop \
  --rate "$rate" --scenes "$scenes" --radius 0.5 --seed 0 --threads "$threads" "${speed[@]}" --out "$work/closed-loop"
echo "serve-bench: $work/replay.json and $work/closed-loop"
