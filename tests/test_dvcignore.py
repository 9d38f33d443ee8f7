"""Python's bytecode caches are no part of a stage's dependencies: a stage that depends on a code
folder (dualcross/data, dualcross/train, ...) keeps its lock hash when Python writes
``__pycache__`` into it, as it does wherever PYTHONDONTWRITEBYTECODE is unset."""
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DVC = [sys.executable, "-m", "dvc"]


def test_bytecode_caches_are_ignored_by_dvc():
    paths = ["dualcross/data/__pycache__/cache.cpython-311.pyc", "dualcross/train/__pycache__/loop.cpython-312.pyc",
             "dualcross/world/stray.pyc"]
    out = subprocess.run(DVC + ["check-ignore", *paths], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == paths


def test_the_code_itself_is_not_ignored():
    out = subprocess.run(DVC + ["check-ignore", "dualcross/data/cache.py", "stages/depth_gt.py"], cwd=REPO,
                         capture_output=True, text=True)
    assert out.returncode == 1 and out.stdout == ""
