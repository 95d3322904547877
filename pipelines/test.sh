#!/usr/bin/env bash
# Set up and run the whole test suite, as CI does (.ci/run calls this on a clean clone).
# Two virtual environments, because trajdata (the `eth` extra) pins protobuf==3.19.4 and onnx/onnxruntime
# (the `deploy` extra) need a newer one: .venv runs everything except the ONNX tests, .venv-deploy runs those.
set -euo pipefail
cd "$(dirname "$0")/.."
for venv in .venv .venv-deploy; do
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/pip" install -q --upgrade pip
done
.venv/bin/pip install -q -e '.[dev,eth]'
.venv-deploy/bin/pip install -q -e '.[dev,deploy]'
.venv/bin/python -m pytest -q -m "not deploy"
.venv-deploy/bin/python -m pytest -q -m deploy tests/deploy
