#!/usr/bin/env bash
# Served planning against in-process planning (docs/benchmarks.md, "Planning as a service"): `imlectl serve` on
# 127.0.0.1 with a navigation checkpoint, the replay load generator sending REQUESTS plan requests at RATE Hz
# over the first SCENES evaluation scenes, then `eval --closed-loop` on the same scenes at the same rate, in
# process. Both print their rate, latency p50 / p99 and misses; WORKDIR gets replay.json and the evaluation.
# Usage: bash pipelines/serve-bench.sh CHECKPOINT WINDOWS [WORKDIR]
#   (env: PLANNER=imle-mppi, CANDIDATES=8, RATE=50, REQUESTS=10000, THREADS=1 (the server's and the closed
#    loop's torch threads), PORT=5599, FAST=1 (0: the eager channels-first network, nothing compiled, instead
#    of the compiled time-major one))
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
speed=()
if [ "${FAST:-1}" = 1 ]; then speed=(--layout time-major --graph compiled); else speed=(--graph eager); fi
mkdir -p "$work"
# the scenes the requests span: each scene is H dt seconds of requests at RATE (H 20, dt 0.4 s: 8 s)
scenes=$(python -c "import math; print(max(1, math.ceil($requests / round(8.0 * $rate))))")

imlectl serve --planner "$planner" --checkpoint "$checkpoint" --candidates "$candidates" --rate "$rate" \
  --bind "$address" --threads "$threads" "${speed[@]}" &
server=$!
trap 'kill "$server" 2>/dev/null || true' EXIT
imlectl serve --replay "$windows" --connect "$address" --rate "$rate" --requests "$requests" --scenes "$scenes" \
  --out "$work/replay.json"
kill -TERM "$server"
wait "$server"
trap - EXIT
imlectl eval --task ucy --planner "$planner" --checkpoint "$checkpoint" --data "$windows" --closed-loop \
  --rate "$rate" --candidates "$candidates" --scenes "$scenes" --radius 0.5 --seed 0 --threads "$threads" \
  "${speed[@]}" --out "$work/closed-loop"
echo "serve-bench: $work/replay.json and $work/closed-loop"
