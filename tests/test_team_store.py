"""A team MLflow server: a real `mlflow server` (sqlite backend + an artifact folder it serves,
on 127.0.0.1 and a free port) started by the test, the smoke teacher / student / evaluate stages
logging into it over HTTP, and their runs, params, metrics, artifacts and registered model found
there."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from stages import evaluate, student, teacher

SHIFT = "day2night"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def server(tmp_path, monkeypatch):
    port = _free_port()
    mlflow_cli = Path(sys.executable).parent / "mlflow"
    cmd = [str(mlflow_cli), "server", "--backend-store-uri", f"sqlite:///{tmp_path / 'team.db'}",
           "--artifacts-destination", str(tmp_path / "team-artifacts"), "--host", "127.0.0.1",
           "--port", str(port), "--workers", "1"]
    log = open(tmp_path / "server.log", "w")
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                            env={**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"})
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 120
        while True:
            try:
                with urllib.request.urlopen(f"{url}/health", timeout=2) as answer:
                    if answer.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.time() > deadline:
                raise RuntimeError(f"mlflow server did not start:\n{(tmp_path / 'server.log').read_text()[-3000:]}")
            time.sleep(0.5)
        monkeypatch.setenv("MLFLOW_TRACKING_URI", url)
        yield url, tmp_path / "team-artifacts"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


def test_the_stages_log_into_a_team_server(smoke_world, tmp_path, server):
    url, artifacts = server
    common = ["--params", str(smoke_world.params), "--splits", str(smoke_world.splits), "--cache", str(smoke_world.cache)]
    runs = tmp_path / "runs"
    run = common + ["--shift", SHIFT, "--seed", "0"]
    assert teacher.main(run + ["--out", str(runs / "teacher")]) == 0
    assert student.main(run + ["--method", "lss", "--out", str(runs / "lss")]) == 0
    assert evaluate.main(common + ["--model", str(runs / "lss"), "--out", str(tmp_path / "eval")]) == 0

    import mlflow
    client = mlflow.MlflowClient(url)
    experiment = client.get_experiment_by_name("dualcross")
    assert experiment is not None and experiment.artifact_location.startswith("mlflow-artifacts:")
    by_name = {r.info.run_name: r for r in client.search_runs([experiment.experiment_id])}
    assert {"teacher/day2night/lidar_teacher", "student/day2night/lss", "evaluate/day2night/lss"} <= set(by_name)
    trained, evaluated = by_name["student/day2night/lss"], by_name["evaluate/day2night/lss"]
    assert trained.data.params["loss_weight.L_T"] == "0.0" and trained.data.params["method.uses_L_T"] == "False"
    assert [m.step for m in client.get_metric_history(trained.info.run_id, "L_GT")] == [1, 2, 3, 4]
    assert "target_val.iou.road" in evaluated.data.metrics
    names = {a.path for a in client.list_artifacts(evaluated.info.run_id)}
    assert {"metrics.json", "pictures"} <= names
    assert any(artifacts.rglob("metrics.json"))                  # stored by the server, not by the client
    mlflow.set_tracking_uri(url)
    network = mlflow.pyfunc.load_model(f"models:/dualcross-{SHIFT}-lss/latest")
    example = mlflow.models.Model.load(f"models:/dualcross-{SHIFT}-lss/latest").load_input_example()
    assert network.predict(example).shape[:2] == (1, 3)
