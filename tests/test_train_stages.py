"""The teacher, student and evaluate stages end to end on the tiny world, with a sqlite MLflow
store under tmp: outputs, MLflow runs, the oracle pointer, and resuming through the stage CLI."""
from __future__ import annotations

import csv
import json

import pytest

from stages import evaluate, student, teacher

SHIFT = "day2night"


@pytest.fixture()
def store(tmp_path, monkeypatch) -> str:
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    return uri


def common(world) -> list[str]:
    return ["--params", str(world.params), "--splits", str(world.splits), "--cache", str(world.cache)]


def test_teacher_student_evaluate_and_oracle_stages(smoke_world, tmp_path, store):
    runs, evals = tmp_path / "runs", tmp_path / "eval"
    assert teacher.main(common(smoke_world) + ["--shift", SHIFT, "--out", str(runs / "teacher")]) == 0
    assert student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "dualcross", "--teacher",
                                               str(runs / "teacher"), "--out", str(runs / "dualcross")]) == 0
    assert student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "oracle", "--teacher",
                                               str(runs / "teacher"), "--out", str(runs / "oracle")]) == 0
    for name in ("teacher", "dualcross"):
        assert {p.name for p in (runs / name).iterdir()} == {"checkpoint.pt", "run.json", "losses.csv",
                                                             "train_metrics.json"}
    assert {p.name for p in (runs / "oracle").iterdir()} == {"run.json"}
    with open(runs / "dualcross" / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["step", "L_GT", "L_T", "L_dp", "L_D1", "L_D2", "loss", "grad_norm", "lr", "grl"]
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4]

    for name in ("dualcross", "oracle"):
        assert evaluate.main(common(smoke_world) + ["--model", str(runs / name), "--out", str(evals / name)]) == 0
    metrics = json.loads((evals / "dualcross" / "metrics.json").read_text())
    assert metrics["method"] == "dualcross" and metrics["shift"] == SHIFT and metrics["profile"] == "smoke"
    for split in ("target_val", "source_val"):
        assert set(metrics[split]["iou"]) == {"vehicle", "road", "lane"}
        assert {"iou_near", "iou_mid", "iou_far", "depth_cee", "samples"} <= set(metrics[split])
    assert metrics["params_m"] > 0 and metrics["fps"] > 0
    assert len(list((evals / "dualcross" / "pictures").glob("*.png"))) == 1
    oracle = json.loads((evals / "oracle" / "metrics.json").read_text())
    assert oracle["method"] == "oracle" and oracle["target_val"]["depth_cee"] is None   # depth from LiDAR

    import mlflow
    client = mlflow.MlflowClient(store)
    found = client.search_runs([client.get_experiment_by_name("dualcross").experiment_id])
    by_name = {r.info.run_name: r for r in found}
    assert {"teacher/day2night/lidar_teacher", "student/day2night/dualcross", "evaluate/day2night/dualcross",
            "evaluate/day2night/oracle"} <= set(by_name)
    ev = by_name["evaluate/day2night/dualcross"]
    assert ev.data.params["lambda_T"] == "1.0" and "target_val.iou.vehicle" in ev.data.metrics
    assert ev.data.tags["checkpoint"].endswith("dualcross/checkpoint.pt")
    tr = client.get_metric_history(by_name["student/day2night/dualcross"].info.run_id, "L_T")
    assert [m.step for m in tr] == [1, 2, 3, 4]


def test_a_stage_killed_mid_training_resumes_when_rerun(smoke_world, tmp_path, store):
    out = tmp_path / "lss"
    args = common(smoke_world) + ["--shift", SHIFT, "--method", "lss", "--out", str(out)]
    assert student.main(args + ["--stop-after", "2"]) == 0
    assert not (out / "run.json").exists()                    # not a finished run: evaluate refuses it
    with pytest.raises(FileNotFoundError, match="not a finished training run"):
        evaluate.main(common(smoke_world) + ["--model", str(out), "--out", str(tmp_path / "e")])
    assert student.main(args) == 0
    done = json.loads((out / "train_metrics.json").read_text())
    assert done["resumed_from"] == 2 and done["steps"] == 4 and (out / "run.json").is_file()
    assert [line.split(",")[0] for line in (out / "losses.csv").read_text().splitlines()] == ["step", "1", "2", "3", "4"]


def test_a_method_without_its_teacher_fails_before_training(smoke_world, tmp_path, store):
    with pytest.raises(ValueError, match="pass --teacher"):
        student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "dualcross", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit):                            # argparse: not a student method
        student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "lidar_teacher", "--out", str(tmp_path)])


def test_student_reads_its_objective_file_and_finds_its_teacher_in_a_teachers_folder(smoke_world, tmp_path, store):
    teachers = tmp_path / "teacher"
    assert teacher.main(common(smoke_world) + ["--shift", SHIFT, "--out", str(teachers / f"{SHIFT}-lidar_teacher"),
                                               "--losses", str(tmp_path / "plots" / "t.csv")]) == 0
    assert (tmp_path / "plots" / "t.csv").is_file() and not (teachers / f"{SHIFT}-lidar_teacher" / "losses.csv").exists()
    objective = tmp_path / "dualcross.json"
    objective.write_text(json.dumps({"method": "dualcross",
                                     "weights": {"GT": 1.0, "T": 0.5, "dp": 0.05, "D1": 0.1, "D2": 0.01}}))
    out = tmp_path / "student"
    assert student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "dualcross", "--teachers", str(teachers),
                                               "--objective", str(objective), "--out", str(out)]) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["weights"]["T"] == 0.5 and info["teacher"] == f"../teacher/{SHIFT}-lidar_teacher"
    objective.write_text(json.dumps({"method": "lss", "weights": {}}))
    with pytest.raises(ValueError, match="objective of 'lss'"):
        student.main(common(smoke_world) + ["--shift", SHIFT, "--method", "dualcross", "--teachers", str(teachers),
                                            "--objective", str(objective), "--out", str(out)])
