#!/usr/bin/env bash
# The GPU check (run it on a machine with a CUDA GPU): the paper config's inference FPS and
# training step on the card, and the smoke profile end to end with train/eval.device: cuda.
# Prints the card's name beside every number (benchmarks/bench_gpu.py).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export PATH="$PWD/.venv/bin:$PATH" MLFLOW_DISABLE_TELEMETRY=true
python -m benchmarks.bench_gpu "$@"
