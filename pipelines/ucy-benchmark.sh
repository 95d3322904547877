#!/usr/bin/env bash
# The UCY navigation benchmark of docs/benchmarks.md (paper Tables IV and V), end to end: ETH/UCY windows,
# exponential CBF weights, IMLE / CoBL / CFM training, every planner on the 500 UCY scenes at both safety radii
# under `eval`'s default protocol (replan: a plan per data step, 20 per scene; CoBL's take hours on 2 cores),
# the MPC (closed-loop, 2.5 Hz) protocol, and one report. Hours on 2 CPU cores: each training runs STEPS steps
# (default 10000; the paper trains 250k / 1M) and is resumable, so a killed run continues.
# CI runs it on tiny sizes (tests/test_pipelines.py).
# Usage: bash pipelines/ucy-benchmark.sh [WORKDIR]
#   (env: STEPS, THREADS=2, IMLECTL_DATA=data, TRAIN=eth,hotel, TEST=univ,zara1,zara2, AUGMENT=4,
#    SCENES=500 evaluation scenes, RADII="0.5 0.7", FAST=1 (0: the IMLE networks eager, nothing compiled),
#    SET="key=value ..." preset overrides for every training, e.g. a smaller network)
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs/ucy}
steps=${STEPS:-10000}
threads=${THREADS:-2}
scenes=${SCENES:-500}
sets=()
for setting in ${SET:-}; do sets+=(--set "$setting"); done
[ -n "${VIRTUAL_ENV:-}" ] || . .venv/bin/activate  # created by pipelines/test.sh (the eth extra)

imlectl data download eth-ucy --out "$work/eth-ucy-raw"  # from data/eth_ucy ($IMLECTL_DATA/eth_ucy)
imlectl data prepare eth-ucy --raw "$work/eth-ucy-raw" --train "${TRAIN:-eth,hotel}" \
  --test "${TEST:-univ,zara1,zara2}" --horizon 20 --dt 0.4 --augment "${AUGMENT:-4}" --smooth-prob 0.5 \
  --eval-scenes "$scenes" --seed 0 --out "$work/eth-ucy-h20"  # the data of the tables
imlectl weights --in "$work/eth-ucy-h20" --scheme exp --out "$work/eth-ucy-h20-weights-exp"
# the fast training settings (docs/benchmarks.md "Training speed": the same loss curve, 1.7x the steps/s;
# precision auto is bf16 where the CPU has bfloat16 kernels, fp32 where it has not)
imlectl train --preset nav-h20 --data "$work/eth-ucy-h20" --weights "$work/eth-ucy-h20-weights-exp" \
  --out "$work/nav-h20-run" --steps "$steps" --seed 0 --threads "$threads" --resume \
  --set train.precision=auto --set train.layout=channels-last --set train.compile=true "${sets[@]}"
imlectl train --model diffusion --preset cobl-nav-h20 --data "$work/eth-ucy-h20" --out "$work/cobl-nav-h20-run" \
  --steps "$steps" --seed 0 --threads "$threads" --resume "${sets[@]}"
imlectl train --model cfm --preset cfm-nav-h20 --data "$work/eth-ucy-h20" --out "$work/cfm-nav-h20-run" \
  --steps "$steps" --seed 0 --threads "$threads" --resume "${sets[@]}"

checkpoint() {  # the run a planner plans with (none for straight and mppi)
  case $1 in
    imle | imle-mppi) echo "--checkpoint $work/nav-h20-run" ;;
    cobl | cobl-mppi) echo "--checkpoint $work/cobl-nav-h20-run" ;;
    cfm | cfm-nav | cfm-mppi) echo "--checkpoint $work/cfm-nav-h20-run" ;;
  esac
}
# mixed (bf16 wide layers) only where the CPU has bfloat16 kernels; on an AVX2-only CPU it is slower than fp32
fast_dtype=$(python -c "from imlectl.cpu_features import has_bf16_kernels; print('mixed' if has_bf16_kernels() else 'fp32')")
speed() {  # the IMLE planners' fastest settings (docs/navigation.md "Speed settings"; same metrics as fp32)
  case $1 in
    imle | imle-mppi)
      if [ "${FAST:-1}" = 1 ]; then echo "--layout time-major --graph compiled --dtype $fast_dtype"; else
        echo "--graph eager"; fi ;;
  esac
}
evals=()
for radius in ${RADII:-0.5 0.7}; do
  for planner in straight mppi imle imle-mppi cobl cobl-mppi cfm cfm-mppi; do
    out="$work/eval-$planner-r$radius"
    # shellcheck disable=SC2046
    imlectl eval --task ucy --planner "$planner" $(checkpoint "$planner") $(speed "$planner") \
      --data "$work/eth-ucy-h20" --scenes "$scenes" --radius "$radius" --seed 0 --threads "$threads" --out "$out"
    evals+=(--in "$out")
  done
  for planner in straight mppi imle imle-mppi; do  # MPC: replan at every data step on the latest observations
    out="$work/eval-$planner-r$radius-closed"
    # shellcheck disable=SC2046
    imlectl eval --task ucy --planner "$planner" $(checkpoint "$planner") $(speed "$planner") \
      --data "$work/eth-ucy-h20" --scenes "$scenes" --radius "$radius" --closed-loop --rate 2.5 --seed 0 \
      --threads "$threads" --out "$out"
    evals+=(--in "$out")
  done
done
imlectl report "${evals[@]}" --out "$work/report"
echo "ucy-benchmark: open $work/report/report.md"
