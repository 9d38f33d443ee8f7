"""dualcross.tracking: the store location, the CSV plot file, a real sqlite MLflow run, and the
clear error before training when the store cannot be reached."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from dualcross import tracking


def test_importing_tracking_does_not_import_mlflow():
    code = "import sys, dualcross.tracking; assert 'mlflow' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_default_store_is_an_absolute_sqlite_uri_in_the_repo_root(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "sub").mkdir(parents=True)
    (repo / "dvc.yaml").write_text("stages: {}\n")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.delenv("DVC_ROOT", raising=False)
    monkeypatch.chdir(repo / "sub")
    assert tracking.tracking_uri() == f"sqlite:///{repo.resolve()}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://team-server:5000")
    assert tracking.tracking_uri() == "http://team-server:5000"


def test_a_queued_experiment_logs_into_the_main_repo_store(tmp_path, monkeypatch):
    main = tmp_path / "repo"
    temp = main / ".dvc" / "tmp" / "exps" / "tmpab12cd"
    temp.mkdir(parents=True)
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setenv("DVC_ROOT", str(temp))
    assert tracking.store_root() == main.resolve()


def test_flatten_uses_dotted_keys():
    assert tracking.flatten({"a": 1, "b": {"c": [1, 2], "d": {"e": "x"}}}) == {"a": 1, "b.c": [1, 2], "b.d.e": "x"}


def test_step_csv_keeps_the_rows_up_to_the_resume_step(tmp_path):
    log = tracking.StepCsv(tmp_path / "losses.csv")
    log.resume(0)
    for step in (1, 2, 3, 4):
        log.write(step, {"L_GT": 1.0 / step, "lr": 1e-3})
    again = tracking.StepCsv(tmp_path / "losses.csv")
    again.resume(2)
    again.write(3, {"L_GT": 0.5, "lr": 1e-3})
    lines = (tmp_path / "losses.csv").read_text().splitlines()
    assert lines[0] == "step,L_GT,lr" and [line.split(",")[0] for line in lines[1:]] == ["1", "2", "3"]
    assert lines[-1] == "3,0.5,0.001"


def test_a_run_logs_params_per_step_values_metrics_tags_and_artifacts(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.setenv("DVC_STAGE", "pipelines/student/dvc.yaml:student@day2night-dualcross")   # DVC: file and name
    (tmp_path / "metrics.json").write_text("{}")
    tags = tracking.run_tags("student", "day2night", "dualcross", "smoke", 0)
    with tracking.start_run(experiment="t", stage="student", name="student/day2night/dualcross", tags=tags,
                            params={"lambda_T": 1.0, "train": {"lr": 1e-3}}, csv_path=tmp_path / "l.csv") as run:
        run.resume(0)
        run.log_step(10, {"L_GT": 0.5, "lr": 1e-3})
        run.log_metrics({"target_val": {"iou": {"vehicle": 0.2, "road": None}}})
        run.log_artifact(tmp_path / "metrics.json")
        run_id = run.run_id
    import mlflow
    got = mlflow.MlflowClient(uri).get_run(run_id)
    assert got.data.params["lambda_T"] == "1.0" and got.data.params["train.lr"] == "0.001"
    assert got.data.metrics["target_val.iou.vehicle"] == 0.2 and "target_val.iou.road" not in got.data.metrics
    assert got.data.metrics["L_GT"] == 0.5
    assert got.data.tags["dvc_stage"] == "student@day2night-dualcross" and got.data.tags["method"] == "dualcross"
    assert {"git_sha", "git_dirty", "shift", "profile", "seed"} <= set(got.data.tags)
    # the versions and CPU its bytes depend on
    from importlib import metadata
    assert got.data.tags["env.numpy"] == metadata.version("numpy") and got.data.tags["env.torch"] == metadata.version("torch")
    assert got.data.tags["env.opencv-python-headless"] == metadata.version("opencv-python-headless")
    assert got.data.tags["env.cpu"] and "family/model/stepping" in got.data.tags["env.cpu"]
    assert got.info.status == "FINISHED" and got.info.run_name == "student/day2night/dualcross"
    artifacts = [a.path for a in mlflow.MlflowClient(uri).list_artifacts(run_id)]
    assert artifacts == ["metrics.json"]


def test_an_unreachable_server_fails_fast_with_a_clear_error(monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:9")        # nothing listens on port 9
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_TIMEOUT", "3")
    start = time.perf_counter()
    with pytest.raises(tracking.TrackingError, match="cannot be used.*MLFLOW_TRACKING_URI"):
        tracking.start_run(experiment="t", stage="teacher", name="x", tags={})
    assert time.perf_counter() - start < 30


def test_tracking_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("DUALCROSS_TRACKING", "off")
    with tracking.start_run(experiment="t", stage="s", name="n", tags={}, csv_path=tmp_path / "l.csv") as run:
        run.resume(0)
        run.log_step(1, {"L_GT": 1.0})
    assert (tmp_path / "l.csv").read_text().splitlines() == ["step,L_GT", "1,1"]


def test_concurrent_first_runs_share_one_new_store(tmp_path):
    # `dvc queue start -j 2`: two workers open a store that does not exist yet. Without the lock
    # around its first use both ran MLflow's table creation ("table _alembic_tmp_tags already
    # exists") and one stage failed.
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    code = ("import sys; from dualcross import tracking\n"
            "with tracking.start_run(experiment='e', stage='s', name=sys.argv[1], tags={}) as run:\n"
            "    run.log_metrics({'m': 1.0})\n")
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri, "MLFLOW_DISABLE_TELEMETRY": "true"}
    env.pop("DUALCROSS_TRACKING", None)
    workers = [subprocess.Popen([sys.executable, "-c", code, f"w{i}"], env=env, stderr=subprocess.PIPE,
                                text=True) for i in range(3)]
    errors = [w.communicate(timeout=240)[1] for w in workers]
    assert [w.returncode for w in workers] == [0, 0, 0], errors
    assert sorted(r["name"] for r in tracking.search_runs("e", uri)) == ["w0", "w1", "w2"]


def test_git_dirty_ignores_what_the_pipeline_writes_and_names_an_edited_file(tiny_dvc_repo):
    repo, env = tiny_dvc_repo.path, tiny_dvc_repo.env
    written = ["dvc.lock", "pipelines/detection/dvc.lock", "pipelines/student/day2night-0/dvc.lock",
               "metrics/eval/a.json", "plots/student/a.csv", "reports/tables.md"]
    for path in [*written, "pipelines/student/day2night-0/dvc.yaml", "code.py"]:
        (repo / path).parent.mkdir(parents=True, exist_ok=True)
        (repo / path).write_text("0\n")
    for cmd in (["git", "add", "-A"], ["git", "commit", "-qm", "base"]):
        subprocess.run(cmd, cwd=repo, env=env, check=True, capture_output=True)
    for path in written:                          # a running pipeline rewrites these: still clean
        (repo / path).write_text("1\n")
    assert tracking.git_state(repo)["git_dirty"] == "false"
    (repo / "pipelines/student/day2night-0/dvc.yaml").write_text("1\n")      # an edited stage definition is not
    (repo / "code.py").write_text("1\n")
    state = tracking.git_state(repo)
    assert state["git_dirty"] == "true" and state["git_dirty_paths"] == "code.py pipelines/student/day2night-0/dvc.yaml"
