"""End to end: the smoke profile through DVC, every stage from `params` to `report`, run by the
parallel runner (two stages at a time) in a temporary copy of the repository, with two seeds; then
plain `dvc repro` finds nothing to do, and a teammate's clone that pulls from a shared DVC remote
finds nothing to do either."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.conftest import REPO

SHIFTS = ["day2night", "nuscenes2lyft"]
METHODS = ["lss", "dualcross", "lidar_teacher_on_target"]
SEEDS = [0, 1]
AUDIT = Path(".dvc/tmp/depaudit")       # what each stage read (tests/depaudit), inside DVC's ignored tmp


def _allowed():
    """What the audit lets a stage of this pipeline read, write or leave unread, and why
    (tests/depaudit/check.py)."""
    from dualcross.train.methods import METHODS as REGISTRY
    from tests.depaudit.check import Allow
    pointers = [m for m, spec in REGISTRY.items() if spec.kind == "evaluate_only"]
    return Allow(
        reads={
            "params.yaml": "a stage loads the whole file (validated, profile resolved) but depends on its "
                           "data/params/<kind>.json, which the params stage writes from it with exactly "
                           "the values that kind reads (dualcross.stage_params; tests/test_stage_params.py)",
            "params|pipelines/*/*/dvc.yaml": "the params stage refuses generated files that are stale against "
                                             "their templates and the run list, which it depends on",
            "params|pipelines/*": "the same check lists the generated folders",
            **{f"*evaluate@*-{m}-*|data/teacher/*/checkpoint.pt":
               "an evaluate-only run's run.json (a dependency) carries the checkpoint's sha256, and its "
               "pointer stage depends on the teacher run" for m in pointers},
        },
        writes={
            "data/*/*.mlflow.json": "the MLflow run a resumed training continues (dualcross.tracking): "
                                    "tracking only, beside the run folder, which DVC removes before a re-run",
            "*.tmp": "an atomic write's temporary file (dualcross.train.run.write_json), renamed onto the output",
        },
        unread={
            "data/params/*.json": "stands for the values of params.yaml the stage reads (see reads)",
            "data/params/objective/*.json": "the same, for a student's loss weights",
            "report|runs.yaml": "the run list as a file: the report computes the same list from its params and "
                                "dualcross/tables.py; this dependency re-runs it when `tables sync` rewrites it",
            **{f"*student@*-{m}-*|*": "an evaluate-only method's student stage only writes a pointer at its "
                                      "teacher run; it keeps the student template's dependencies" for m in pointers},
        },
        validation=("dualcross/tables.py", "dualcross/train/methods.py", "dualcross/data/splits.py",
                    "dualcross/detection/classes.py", "dualcross/model/spec.py"),
        edges={("dualcross/train/run.py", "dualcross/tables.py"):
               "only to name the teacher stage to re-run in the error of a mismatched teacher (_retrain)"},
    )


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
    raw.update(profile="smoke", shifts=SHIFTS, methods=METHODS, seeds=SEEDS)
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}",
           "MLFLOW_TRACKING_URI": f"sqlite:///{root / 'mlflow.db'}", "MLFLOW_DISABLE_TELEMETRY": "true",
           "DVC_NO_ANALYTICS": "1"}
    env.pop("DVC_ROOT", None)
    _run([sys.executable, "-m", "dualcross.tables", "sync"], root, env)     # the run list of these params
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "smoke"]):
        _run(cmd, root, env)
    # every stage's processes record what they read, write and import (tests/depaudit), for
    # test_every_stage_reads_and_writes_exactly_what_it_declares; the later tests run unrecorded
    audit = root / AUDIT
    audit.mkdir(parents=True)
    recorded = {**env, "DUALCROSS_DEP_AUDIT": str(audit),
                "PYTHONPATH": os.pathsep.join(filter(None, [str(root / "tests" / "depaudit"), env.get("PYTHONPATH")]))}
    log = _run([sys.executable, "-m", "dualcross.runner", "-j", "2"], root, recorded)
    yield root, env, log
    shutil.rmtree(root, ignore_errors=True)     # 0.7 GB of checkpoints, cache and runs: free it for the next module


def test_every_stage_ran(pipeline):
    root, env, log = pipeline
    for stage in ("params", "world", "split", "depth_gt", "teacher@day2night-lidar_teacher-0",
                  "student@day2night-dualcross-1", "evaluate@nuscenes2lyft-lidar_teacher_on_target-0", "report"):
        assert f"runner: {stage} done" in log, log[-3000:]


def test_every_stage_reads_and_writes_exactly_what_it_declares(pipeline):
    """A stage that reads a file it does not depend on goes stale when that file changes; one that
    depends on a file it never reads re-runs for nothing (tests/depaudit/check.py)."""
    from tests.depaudit.check import declared, problems, records
    root, _, _ = pipeline
    seen = records(root / AUDIT)
    assert set(seen) == set(declared(root)), "stages run but not recorded, or recorded but not declared"
    found = problems(root, root / AUDIT, _allowed())
    assert not found, "\n".join(found)


def test_results_have_every_shift_and_method(pipeline):
    root, _, _ = pipeline
    records = json.loads((root / "reports" / "results.json").read_text())
    fields = {"table", "shift", "method", "class", "split", "metric", "value", "seed", "profile", "dataset"}
    per_seed = [r for r in records if r["seed"] is not None]
    aggregates = [r for r in records if r["seed"] is None]
    assert per_seed and all(set(r) == fields for r in per_seed)
    assert aggregates and all(set(r) == fields | {"n", "ci95", "seeds"} for r in aggregates)
    for shift in SHIFTS:
        for method in METHODS:
            found = [r for r in aggregates if r["shift"] == shift and r["method"] == method
                     and r["split"] == "target_val" and r["metric"] == "iou"]
            assert found and all(r["n"] == 2 and r["seeds"] == SEEDS for r in found), (shift, method)
    assert {r["profile"] for r in records} == {"smoke"}
    tables = (root / "reports" / "tables.md").read_text()
    assert "not implemented" in tables and "17.0" in tables and "±" in tables     # paper numbers beside ours
    claims = json.loads((root / "reports" / "claims.json").read_text())
    assert [c["id"] for c in claims] == [f"C{i}" for i in range(1, 10)]
    assert all(c["verdict"] in ("holds", "does not hold", "inconclusive", "not run") for c in claims)


def test_mlflow_has_the_runs(pipeline):
    root, env, _ = pipeline
    from dualcross.tracking import search_runs
    runs = search_runs("dualcross", uri=env["MLFLOW_TRACKING_URI"])
    students = [r for r in runs if r["tags"].get("method") == "dualcross" and r["tags"].get("dvc_stage", "").startswith("student")]
    assert students and all(r["params"]["loss_weight.L_T"] == "1.0" for r in students)
    evals = [r for r in runs if r["tags"].get("dvc_stage", "").startswith("evaluate")]
    assert evals and any(any(k.startswith("target_val") and "iou" in k for k in r["metrics"]) for r in evals)


def test_second_repro_is_a_noop(pipeline):
    root, env, _ = pipeline
    log = _run([sys.executable, "-m", "dvc", "repro"], root, env)
    assert "Running stage" not in log
    log = _run([sys.executable, "-m", "dualcross.runner", "-j", "2"], root, env)
    assert "up to date" in log


def test_the_plan_of_a_lambda_edit_counts_only_the_students_that_read_it(pipeline):
    """The runner runs the params stage before it plans, so a `lambda_T` edit is planned as the
    students with a teacher term (dualcross: 2 shifts x 2 seeds), not the whole pipeline below params."""
    root, env, _ = pipeline
    text = (root / "params.yaml").read_text()
    raw = yaml.safe_load(text)
    raw["lambda_T"] = 0.5
    (root / "params.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    try:
        log = _run([sys.executable, "-m", "dualcross.runner", "-j", "2", "--dry"], root, env)
        assert "running the params stage first" in log and "runner: params done" in log, log[-2000:]
        own = re.search(r"runner: (\d+) out of date themselves \(([^)]*)\)", log)
        assert own and own.group(2) == "4 student", log[-2000:]
        assert re.search(r"the other \d+ \([^)]*evaluate[^)]*\) run only if", log), log[-2000:]
        listed = log.split("run only if", 1)[1]
        assert "student@day2night-dualcross-0" in listed and "student@day2night-lss-0" not in listed
    finally:
        (root / "params.yaml").write_text(text)
    _run([sys.executable, "-m", "dvc", "repro", "params"], root, env)
    assert "up to date" in _run([sys.executable, "-m", "dvc", "status"], root, env)


def test_a_params_typo_fails_before_any_stage_and_deletes_nothing(pipeline):
    root, env, _ = pipeline
    before = sorted(p.name for p in (root / "data" / "world").iterdir())
    text = (root / "params.yaml").read_text()
    (root / "params.yaml").write_text(text + "lamda_T: 0.5\n")          # what `dvc exp run -S +lamda_T=0.5` writes
    try:
        out = subprocess.run([sys.executable, "-m", "dvc", "repro"], cwd=root, env=env, capture_output=True,
                             text=True, timeout=600)
        assert out.returncode != 0
        assert "lamda_T: unknown key" in out.stdout + out.stderr
        assert sorted(p.name for p in (root / "data" / "world").iterdir()) == before
    finally:
        (root / "params.yaml").write_text(text)
    _run([sys.executable, "-m", "dvc", "repro", "params"], root, env)


def test_a_rerun_whose_output_is_unchanged_starts_nothing_downstream(pipeline):
    root, env, _ = pipeline
    script = root / "stages" / "depth_gt.py"
    text = script.read_text()
    script.write_text(text + "\n# an edit that changes no output\n")
    try:
        log = _run([sys.executable, "-m", "dualcross.runner", "-j", "2"], root, env)
        assert "runner: depth_gt done" in log                      # it re-ran (its code changed)
        assert "teacher@" not in log and "evaluate@" not in log     # the same cache: nothing below it starts
        checked = int(re.search(r"runner: (\d+) stages to check", log).group(1))
        assert checked > 1 and f"{checked - 1} not started: their inputs came out unchanged" in log, log[-2000:]
        status = _run([sys.executable, "-m", "dvc", "status"], root, env)
        assert "up to date" in status, status
    finally:
        script.write_text(text)
    _run([sys.executable, "-m", "dvc", "repro", "depth_gt"], root, env)


def test_a_teammate_pulls_from_a_shared_remote_and_has_nothing_to_run(pipeline, tmp_path):
    """`dvc push` to a shared folder remote; a fresh `git clone` + `dvc pull` has every output
    (world, cache, checkpoints, pictures), `dvc status` is clean and `dvc repro` runs nothing."""
    root, env, _ = pipeline
    remote = tmp_path / "shared-remote"
    _run([sys.executable, "-m", "dvc", "remote", "add", "-d", "shared", str(remote)], root, env)   # in .dvc/config
    _run([sys.executable, "-m", "dvc", "push"], root, env)
    for cmd in (["git", "add", "-A"], ["git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "results"]):
        _run(cmd, root, env)
    clone = tmp_path / "clone"
    _run(["git", "clone", "-q", str(root), str(clone)], tmp_path, env)
    mate = {**env, "MLFLOW_TRACKING_URI": f"sqlite:///{clone / 'mlflow.db'}"}
    _run([sys.executable, "-m", "dvc", "pull"], clone, mate)
    for path in ("data/world", "data/cache", "data/teacher/day2night-lidar_teacher-0/checkpoint.pt",
                 "data/student/day2night-dualcross-1/checkpoint.pt", "data/eval/day2night-lss-0/pictures"):
        assert (clone / path).exists(), path
    assert (clone / "data/student/day2night-dualcross-1/checkpoint.pt").read_bytes() == \
        (root / "data/student/day2night-dualcross-1/checkpoint.pt").read_bytes()
    status = _run([sys.executable, "-m", "dvc", "status"], clone, mate)
    assert "up to date" in status, status
    log = _run([sys.executable, "-m", "dvc", "repro"], clone, mate)
    assert "Running stage" not in log, log[-3000:]
