"""The whole smoke chain is deterministic to the bit on whatever machine runs the tests:
``python -m dualcross.reprocheck --twice`` runs world, split, depth-GT cache, the LiDAR teacher,
LSS and DualCross and their evaluations in two fresh clones at once, and every output hash and
git-tracked file of the two must be equal. (The check against committed results needs the machine
kind that made them; this one needs none, so CI makes it on its own machine.)"""
import os
import subprocess
import sys
from pathlib import Path

import yaml

from tests.test_pipeline import _copy_repo, _run


def test_two_fresh_clones_of_the_smoke_chain_agree_to_the_bit(tmp_path):
    root = tmp_path / "repo"
    root.mkdir()
    _copy_repo(root)
    raw = yaml.safe_load((root / "params.yaml").read_text())
    raw.update(profile="smoke", shifts=["day2night"], methods=["lss", "dualcross"], seeds=[0])
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
           "MLFLOW_DISABLE_TELEMETRY": "true", "DVC_NO_ANALYTICS": "1"}
    for key in ("DVC_ROOT", "MLFLOW_TRACKING_URI"):
        env.pop(key, None)
    _run([sys.executable, "-m", "dualcross.tables", "sync"], root, env)     # the run list of these params
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "smoke"]):
        _run(cmd, root, env)

    clones = tmp_path / "check"
    done = subprocess.run([sys.executable, "-m", "dualcross.reprocheck", "--twice", "-j", "2", "--dir", str(clones),
                           "evaluate@day2night-lss-0", "evaluate@day2night-dualcross-0"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    # params, world, split, depth_gt, the teacher, two students, two evaluations
    assert "the two runs agree: 9 stage(s)" in done.stdout, done.stdout[-2000:]
    assert not (tmp_path / "check-a").exists() and not (tmp_path / "check-b").exists()
