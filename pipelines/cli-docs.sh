#!/usr/bin/env bash
# Regenerate docs/cli.md from the Typer app, so the CLI reference always matches the code.
# tests/test_cli_docs.py fails when docs/cli.md is stale.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/cli.md}
typer imlectl.cli utils docs --name imlectl --title "imlectl command-line reference" --output "$out" >/dev/null
sed -i "s/&#x27;/'/g; s/&quot;/\"/g; s/&lt;/</g; s/&gt;/>/g; s/&amp;/\&/g" "$out"
