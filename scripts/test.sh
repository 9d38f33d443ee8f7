#!/usr/bin/env bash
# Quick start 2: install if needed, then run the test suite (CPU only).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
python -m pytest -q "$@"
