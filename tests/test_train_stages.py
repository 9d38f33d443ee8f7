"""The teacher, student and evaluate stages end to end on the tiny world, with a sqlite MLflow
store under tmp: outputs, MLflow runs, the lidar_teacher_on_target pointer, and resuming through the
stage CLI (the curve and the MLflow run survive it)."""
from __future__ import annotations

import csv
import json

import numpy as np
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


def run_args(world, *extra: str) -> list[str]:
    return common(world) + ["--shift", SHIFT, "--seed", "0", *extra]


def test_teacher_student_evaluate_and_oracle_stages(smoke_world, tmp_path, store, capfd):
    runs, evals = tmp_path / "runs", tmp_path / "eval"
    assert teacher.main(run_args(smoke_world, "--out", str(runs / "teacher"))) == 0
    assert student.main(run_args(smoke_world, "--method", "dualcross", "--teacher", str(runs / "teacher"),
                                 "--out", str(runs / "dualcross"))) == 0
    assert student.main(run_args(smoke_world, "--method", "lidar_teacher_on_target", "--teacher",
                                 str(runs / "teacher"), "--out", str(runs / "oracle"))) == 0
    for name in ("teacher", "dualcross"):
        assert {p.name for p in (runs / name).iterdir()} == {"checkpoint.pt", "run.json", "losses.csv",
                                                             "train_metrics.json"}
    assert {p.name for p in (runs / "oracle").iterdir()} == {"run.json"}
    with open(runs / "dualcross" / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["step", "L_GT", "L_T", "L_dp", "L_D1", "L_D2", "loss", "grad_norm", "lr", "grl"]
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4]

    capfd.readouterr()
    for name in ("dualcross", "oracle"):
        assert evaluate.main(common(smoke_world) + ["--model", str(runs / name), "--out", str(evals / name)]) == 0
    logged = capfd.readouterr()
    # MLflow checks the input example when it logs the model; it only warns when that fails (with
    # the pytorch flavor it failed on every evaluation)
    assert "Failed to validate serving input" not in logged.err + logged.out
    assert "Successfully registered model" in logged.err + logged.out
    metrics = json.loads((evals / "dualcross" / "metrics.json").read_text())
    assert metrics["method"] == "dualcross" and metrics["shift"] == SHIFT and metrics["profile"] == "smoke"
    for split in ("target_val", "source_val"):
        assert set(metrics[split]["iou"]) == {"vehicle", "road", "lane"}
        assert {"iou_near", "iou_mid", "iou_far", "depth_cee", "samples"} <= set(metrics[split])
    assert metrics["params_m"] > 0 and "fps" not in metrics and "ms_per_sample" not in metrics   # no timing
    # the schedule of the evaluated run (the report's steps column): one phase on the target here
    assert metrics["train_steps"] == 4 and metrics["phases"] == [{"name": metrics["phases"][0]["name"], "steps": 4}]
    assert len(list((evals / "dualcross" / "pictures").glob("*.png"))) == 1
    oracle = json.loads((evals / "oracle" / "metrics.json").read_text())
    assert oracle["method"] == "lidar_teacher_on_target" and oracle["target_val"]["depth_cee"] is None

    import mlflow
    client = mlflow.MlflowClient(store)
    found = client.search_runs([client.get_experiment_by_name("dualcross").experiment_id])
    by_name = {r.info.run_name: r for r in found}
    assert {"teacher/day2night/lidar_teacher", "student/day2night/dualcross", "evaluate/day2night/dualcross",
            "evaluate/day2night/lidar_teacher_on_target"} <= set(by_name)
    ev = by_name["evaluate/day2night/dualcross"]
    assert ev.data.params["loss_weight.L_T"] == "1.0" and ev.data.params["method.uses_L_T"] == "True"
    assert "lambda_T" not in ev.data.params                           # the method's weights, not the globals
    assert ev.data.params["shift.source"] == "day" and ev.data.params["shift.target"] == "night"
    assert ev.data.params["method.description"].startswith("DualCross")
    vehicle = metrics["target_val"]["iou"]["vehicle"]
    assert ev.data.metrics["target_val.iou.vehicle"] == pytest.approx(100 * vehicle)   # in %, as the report
    assert not any(k.startswith("final.") for k in ev.data.metrics)
    assert ev.data.metrics["fps"] > 0                                   # the timing goes to MLflow
    assert ev.data.tags["checkpoint"].endswith("dualcross/checkpoint.pt")
    assert not ev.data.tags["checkpoint"].startswith("/")               # repo-relative
    tr = client.get_metric_history(by_name["student/day2night/dualcross"].info.run_id, "L_T")
    assert [m.step for m in tr] == [1, 2, 3, 4]
    student_params = by_name["student/day2night/dualcross"].data.params
    assert student_params["loss_weight.L_dp"] == "0.05" and student_params["method.teacher"] == "lidar_teacher"
    experiment = client.get_experiment_by_name("dualcross")
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"   # the UI's runs list

    # The evaluated networks are registered models that load and run without the pipeline's classes.
    from dualcross.tracking import ui_url
    assert ui_url("dualcross", store).endswith(f"/#/experiments/{experiment.experiment_id}?workflowType=machine_learning")
    mlflow.set_tracking_uri(store)
    model = mlflow.pyfunc.load_model(f"models:/dualcross-{SHIFT}-dualcross/latest")
    same = mlflow.pyfunc.load_model(f"models:/dualcross-{SHIFT}-dualcross@seed0")
    example = mlflow.models.Model.load(f"models:/dualcross-{SHIFT}-dualcross/latest").load_input_example()
    assert set(example) == {"images", "intrinsics", "ego_T_cam", "post_rot", "post_tran"}
    logits = model.predict(example)                                   # the pyfunc interface: a dict of arrays
    assert logits.shape[:2] == (1, 3) and logits.dtype == np.float32 and np.isfinite(logits).all()
    assert np.array_equal(logits, same.predict(example))
    import torch
    network = model.get_raw_model()                                   # the torch module
    with torch.inference_mode():
        direct = network(**{k: torch.as_tensor(v) for k, v in example.items()})
    assert np.array_equal(direct.numpy(), logits)
    # what `mlflow models predict` and `mlflow models serve --env-manager local` do with a JSON
    # request: parse it, check it against the signature and predict (with the pytorch flavor,
    # predict raised TypeError on a dict of inputs)
    mlflow.models.predict(f"models:/dualcross-{SHIFT}-dualcross/latest", input_data=example, content_type="json",
                          env_manager="local", output_path=str(tmp_path / "served.json"))
    served = json.loads((tmp_path / "served.json").read_text())["predictions"]
    assert np.array_equal(np.asarray(served, dtype=np.float32), logits)
    teacher_model = mlflow.pyfunc.load_model(f"models:/dualcross-{SHIFT}-lidar_teacher_on_target/latest")
    teacher_example = mlflow.models.Model.load(
        f"models:/dualcross-{SHIFT}-lidar_teacher_on_target/latest").load_input_example()
    assert "depth_gt" in teacher_example and teacher_model.predict(teacher_example).shape[:2] == (1, 3)
    with pytest.raises(mlflow.exceptions.MlflowException, match="depth_gt"):   # the signature names it
        teacher_model.predict(example)
    with pytest.raises(ValueError, match="depth_gt"):
        teacher_model.get_raw_model()(**{k: torch.as_tensor(v) for k, v in example.items()})


def test_a_stage_killed_mid_training_resumes_when_rerun(smoke_world, tmp_path, store):
    out, plot = tmp_path / "lss", tmp_path / "plots" / "lss.csv"
    args = run_args(smoke_world, "--method", "lss", "--out", str(out), "--losses", str(plot))
    assert student.main(args + ["--stop-after", "2"]) == 0
    assert not (out / "run.json").exists()                    # not a finished run: evaluate refuses it
    with pytest.raises(FileNotFoundError, match="not a finished training run"):
        evaluate.main(common(smoke_world) + ["--model", str(out), "--out", str(tmp_path / "e")])
    plot.unlink()                                             # DVC deletes a stage's plot file before re-running it
    assert student.main(args) == 0
    done = json.loads((out / "train_metrics.json").read_text())
    assert done["steps"] == 4 and done["final"]["step"] == 4 and (out / "run.json").is_file()
    steps = ["step", "1", "2", "3", "4"]
    assert [line.split(",")[0] for line in (out / "losses.csv").read_text().splitlines()] == steps
    assert [line.split(",")[0] for line in plot.read_text().splitlines()] == steps     # the whole curve

    import mlflow
    client = mlflow.MlflowClient(store)
    runs = client.search_runs([client.get_experiment_by_name("dualcross").experiment_id],
                              filter_string="attributes.run_name = 'student/day2night/lss'")
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"     # one training, one MLflow run
    assert runs[0].data.tags["resumed_from_step"] == "2"
    history = client.get_metric_history(runs[0].info.run_id, "L_GT")
    assert sorted({m.step for m in history}) == [1, 2, 3, 4]

    # forced again on a finished run: nothing lost, nothing NaN
    plot.unlink()
    assert student.main(args) == 0
    again = json.loads((out / "train_metrics.json").read_text())
    assert again == done and [line.split(",")[0] for line in plot.read_text().splitlines()] == steps


def test_a_killed_run_that_is_not_resumed_is_marked_killed(smoke_world, tmp_path, store):
    out = tmp_path / "lss"
    args = run_args(smoke_world, "--method", "lss", "--out", str(out))
    assert student.main(args + ["--stop-after", "2"]) == 0
    import mlflow
    client = mlflow.MlflowClient(store)
    sidecar = json.loads((tmp_path / "lss.mlflow.json").read_text())
    client.update_run(sidecar["run_id"], status="RUNNING")          # as a SIGKILLed training leaves it
    assert student.main(args + ["--no-resume"]) == 0
    assert client.get_run(sidecar["run_id"]).info.status == "KILLED"


def test_a_method_without_its_teacher_fails_before_training(smoke_world, tmp_path, store):
    with pytest.raises(ValueError, match="pass --teacher"):
        student.main(run_args(smoke_world, "--method", "dualcross", "--out", str(tmp_path / "x")))
    with pytest.raises(SystemExit):                            # argparse: not a student method
        student.main(run_args(smoke_world, "--method", "lidar_teacher", "--out", str(tmp_path)))


def test_student_reads_its_objective_file_and_finds_its_teacher_in_a_teachers_folder(smoke_world, tmp_path, store):
    teachers = tmp_path / "teacher"
    assert teacher.main(run_args(smoke_world, "--out", str(teachers / f"{SHIFT}-lidar_teacher-0"),
                                 "--losses", str(tmp_path / "plots" / "t.csv"))) == 0
    assert (tmp_path / "plots" / "t.csv").read_text() == (teachers / f"{SHIFT}-lidar_teacher-0" / "losses.csv").read_text()
    objective = tmp_path / "dualcross.json"
    objective.write_text(json.dumps({"method": "dualcross",
                                     "weights": {"GT": 1.0, "T": 0.5, "dp": 0.05, "D1": 0.1, "D2": 0.01}}))
    out = tmp_path / "student"
    assert student.main(run_args(smoke_world, "--method", "dualcross", "--teachers", str(teachers),
                                 "--objective", str(objective), "--out", str(out))) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["weights"]["T"] == 0.5 and info["teacher"] == f"../teacher/{SHIFT}-lidar_teacher-0"
    objective.write_text(json.dumps({"method": "lss", "weights": {}}))
    with pytest.raises(ValueError, match="objective of 'lss'"):
        student.main(run_args(smoke_world, "--method", "dualcross", "--teachers", str(teachers),
                              "--objective", str(objective), "--out", str(out)))
    with pytest.raises(ValueError, match="seed"):             # seed 1 must not distil from seed 0's teacher
        student.main(common(smoke_world) + ["--shift", SHIFT, "--seed", "1", "--method", "dualcross",
                                            "--teacher", str(teachers / f"{SHIFT}-lidar_teacher-0"),
                                            "--out", str(tmp_path / "s1")])


def test_two_trainings_at_once_are_bit_identical(smoke_world, tmp_path, store):
    """The same run in two processes at the same time (each loading the machine for the other):
    the checkpoints and curves are byte-identical (1 torch thread, deterministic algorithms)."""
    import subprocess
    import sys
    procs = []
    for name in ("a", "b"):
        out = tmp_path / name / "run"
        args = [sys.executable, "-m", "stages.student"] + run_args(smoke_world, "--method", "vanilla_da",
                                                                   "--out", str(out))
        procs.append(subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
    for proc in procs:
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err[-2000:]
    for name in ("checkpoint.pt", "losses.csv", "train_metrics.json", "run.json"):
        assert (tmp_path / "a" / "run" / name).read_bytes() == (tmp_path / "b" / "run" / name).read_bytes(), name
