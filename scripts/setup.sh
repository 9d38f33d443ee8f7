#!/usr/bin/env bash
# Quick start 1: install, then run the whole pipeline on the synthetic default. The runner is
# `dvc repro` with independent stages two at a time (one per core, 1 thread each: more trained
# steps per hour than one 2-thread stage, and the same results); extra arguments go to it
# (e.g. --dry). Plain `dvc repro` runs the same DAG one stage at a time.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
[ -d .git ] || git init -q
python -m dualcross.runner -j "${DUALCROSS_JOBS:-$(nproc)}" "$@"
