"""End to end: the smoke profile through DVC, every stage from `world` to `report`, in a
temporary copy of the repository."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.conftest import REPO

SHIFTS = ["day2night", "nuscenes2lyft"]
METHODS = ["lss", "dualcross", "oracle"]


def _copy_repo(dst: Path):
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if (REPO / f).is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / f, dst / f)


def _run(cmd, cwd, env):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=1500)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
    return out.stdout + out.stderr


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("repo")
    _copy_repo(root)
    raw = yaml.safe_load((root / "params.yaml").read_text())
    raw.update(profile="smoke", shifts=SHIFTS, methods=METHODS)
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
           "MLFLOW_TRACKING_URI": f"sqlite:///{root / 'mlflow.db'}", "MLFLOW_DISABLE_TELEMETRY": "true",
           "DVC_NO_ANALYTICS": "1"}
    env.pop("DVC_ROOT", None)
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "smoke"]):
        _run(cmd, root, env)
    log = _run([sys.executable, "-m", "dvc", "repro"], root, env)
    return root, env, log


def test_every_stage_ran(pipeline):
    root, env, log = pipeline
    for stage in ("world", "split", "depth_gt", "teacher@day2night-lidar_teacher", "student@day2night-dualcross",
                  "evaluate@nuscenes2lyft-oracle", "report"):
        assert f"Running stage '{stage}'" in log


def test_results_have_every_shift_and_method(pipeline):
    root, _, _ = pipeline
    records = json.loads((root / "reports" / "results.json").read_text())
    fields = {"table", "shift", "method", "class", "split", "metric", "value", "seed", "profile", "dataset"}
    assert records and all(set(r) == fields for r in records)
    for shift in SHIFTS:
        for method in METHODS:
            assert any(r["shift"] == shift and r["method"] == method and r["split"] == "target_val"
                       and r["metric"] == "iou" for r in records), (shift, method)
    assert {r["profile"] for r in records} == {"smoke"}
    tables = (root / "reports" / "tables.md").read_text()
    assert "not run" in tables and "17.0" in tables          # paper numbers beside ours


def test_mlflow_has_the_runs(pipeline):
    root, env, _ = pipeline
    from dualcross.tracking import search_runs
    runs = search_runs("dualcross", uri=env["MLFLOW_TRACKING_URI"])
    students = [r for r in runs if r["tags"].get("method") == "dualcross" and r["tags"].get("dvc_stage", "").startswith("student")]
    assert students and all("lambda_T" in r["params"] for r in students)
    evals = [r for r in runs if r["tags"].get("dvc_stage", "").startswith("evaluate")]
    assert evals and any(any(k.startswith("target_val") and "iou" in k for k in r["metrics"]) for r in evals)


def test_second_repro_is_a_noop(pipeline):
    root, env, _ = pipeline
    log = _run([sys.executable, "-m", "dvc", "repro"], root, env)
    assert "Running stage" not in log
