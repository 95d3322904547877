#!/usr/bin/env bash
# Set up, lint and run the whole test suite, as CI does (.ci/run calls this on a clean clone). The fast lane
# for use after each change is `.venv/bin/python -m pytest -q -n auto -m "not slow and not deploy and not cluster"`
# (docs/architecture.md). Two virtual environments, because trajdata (the `eth` extra) pins protobuf==3.19.4 and
# onnx/onnxruntime (the `deploy` extra) and Ray (the `cluster` extra) need a newer one: .venv runs everything
# except the ONNX and Ray tests, .venv-deploy runs those.
set -euo pipefail
cd "$(dirname "$0")/.."
for venv in .venv .venv-deploy; do
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/pip" install -q --upgrade pip
done
.venv/bin/pip install -q -e '.[dev,eth]'
.venv-deploy/bin/pip install -q -e '.[dev,deploy,cluster]'
.venv/bin/ruff check .
.venv/bin/ruff format --check .
# The second environment's tests (ONNX, Ray) run beside the first's, whose last minutes leave a core idle;
# their output follows once both are done.
deploy_log=$(mktemp)
.venv-deploy/bin/python -m pytest -q -m "deploy or cluster" tests/deploy tests/sweep >"$deploy_log" 2>&1 &
deploy=$!
status=0
.venv/bin/python -m pytest -q -n auto --maxprocesses 4 --dist worksteal -m "not deploy and not cluster" || status=$?
wait "$deploy" || status=$?
cat "$deploy_log"
rm -f "$deploy_log"
exit "$status"
