#!/usr/bin/env bash
# Create .venv and install dualcross with its pinned dependencies (idempotent: a stamp file
# skips the work when nothing changed). The devkits go in with --no-deps: nuscenes-devkit pins
# numpy<2 and lyft-dataset-sdk pulls the GUI build of OpenCV.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
stamp=.venv/.dualcross-install
want=$(cat scripts/install.sh scripts/constraints.txt pyproject.toml | sha1sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "install: creating the environment in .venv (about 3 minutes the first time)"
  .venv/bin/pip install -q --disable-pip-version-check -c scripts/constraints.txt torch==2.14.1 torchvision==0.29.1
  .venv/bin/pip install -q --disable-pip-version-check -c scripts/constraints.txt -e '.[test]'
  .venv/bin/pip install -q --disable-pip-version-check -c scripts/constraints.txt --no-deps nuscenes-devkit==1.2.0 lyft-dataset-sdk==0.0.8
  echo "$want" > "$stamp"
fi
