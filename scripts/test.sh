#!/usr/bin/env bash
# Runs the whole test suite (setting up the environment first if needed).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-run
exec .venv/bin/python -m pytest "$@"
