#!/usr/bin/env bash
# Set up, lint and run the whole test suite, as CI does (.ci/run calls this on a clean clone). The fast lane
# for use after each change is `.venv/bin/python -m pytest -q -n auto -m "not slow and not deploy and not cluster"`
# (docs/architecture.md). Two virtual environments, because trajdata (the `eth` extra) pins protobuf==3.19.4 and
# onnx/onnxruntime (the `deploy` extra) and Ray (the `cluster` extra) need a newer one: .venv runs everything
# except the ONNX and Ray tests, .venv-deploy runs those.
set -euo pipefail
cd "$(dirname "$0")/.."

setup() {  # VENV EXTRAS: create the environment if needed and install the project editable with EXTRAS
  [ -x "$1/bin/python" ] || python3 -m venv "$1"
  "$1/bin/pip" install -q --upgrade pip
  "$1/bin/pip" install -q -e ".[$2]"
}

# The second environment is installed and tested beside the first's tests: its install waits on the network
# and the disk, and the first suite's last minutes leave a core idle. Its output follows once both are done.
setup .venv dev,eth
second_log=$(mktemp)
(setup .venv-deploy dev,deploy,cluster && .venv-deploy/bin/python -m pytest -q -m "deploy or cluster" tests/deploy \
  tests/sweep) >"$second_log" 2>&1 &
second=$!
status=0
.venv/bin/ruff check . && .venv/bin/ruff format --check . || status=$?
# whole modules per worker, in the collection's order, where those with slow tests come first
# (tests/conftest.py): the long ones start at once, on every core, and each module's fixtures are built once
.venv/bin/python -m pytest -q -n auto --maxprocesses 4 --dist loadfile --no-loadscope-reorder \
  -m "not deploy and not cluster" || status=$?
wait "$second" || status=$?
cat "$second_log"
rm -f "$second_log"
exit "$status"
