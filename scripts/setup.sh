#!/usr/bin/env bash
# Quick start 1: install, then run the whole pipeline on the synthetic default (dvc repro).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
[ -d .git ] || git init -q
dvc repro "$@"
