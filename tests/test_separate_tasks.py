"""The separate-tasks table's segmentation column: the frozen_depth network, the depth_net run it
lifts with, the three students, their runs and stages, and the report's cells."""
from __future__ import annotations

import json
import os

import pytest
import torch

from dualcross.config import load
from dualcross.model.factory import build_network
from dualcross.train.methods import METHODS
from tests.test_train_objective import CFG, CLASSES, GRID, FINAL_DIM, make_batch


@pytest.fixture(autouse=True)
def _no_tracking(monkeypatch):
    monkeypatch.setenv("DUALCROSS_TRACKING", "off")


def test_frozen_depth_lifts_with_the_frozen_encoders_depth_and_trains_only_the_rest():
    """The depth is the softmax of the frozen encoder's logits (the same numbers a student network
    with that encoder predicts); backward reaches the context encoder and the decoder but not the
    depth encoder, whose BatchNorm statistics stay put in train mode."""
    torch.manual_seed(0)
    net = build_network(CFG, GRID, FINAL_DIM, CLASSES, "frozen_depth")
    member = net.members[0]
    assert member.encoder.depth_bins == 0 and member.depth_encoder.depth_bins == 8
    assert not any(p.requires_grad for p in member.depth_encoder.parameters())
    student = build_network(CFG, GRID, FINAL_DIM, CLASSES, "student")
    student.members[0].encoder.load_state_dict(member.depth_encoder.state_dict())
    net.train()
    assert member.training and member.encoder.training and not member.depth_encoder.training
    stats = {k: v.clone() for k, v in member.depth_encoder.state_dict().items()}
    batch = make_batch(0, 0)
    out = net(batch)
    student.eval()
    with torch.no_grad():
        expected = student(batch).depth_logits
    torch.testing.assert_close(out.depth_logits, expected)
    out.logits.sum().backward()
    assert all(p.grad is None for p in member.depth_encoder.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in member.encoder.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in member.decoder.parameters())
    for k, v in member.depth_encoder.state_dict().items():
        assert torch.equal(v, stats[k]), k


def test_methods_weights_and_stage_params():
    """depth_net trains L_dp alone at weight 1 whatever lambda_dp says (a teacher stage reads no
    lambda); the three students differ only in their terms and all lift with depth_net."""
    params = load("params.yaml")
    weights = METHODS["depth_net"].weights(params)
    assert weights["GT"] == 0.0 and weights["dp"] == 1.0 and sum(weights.values()) == 1.0
    assert not any(k.startswith("lambda_") for k in METHODS["depth_net"].param_keys())
    rows = [METHODS[m] for m in ("frozen_depth_lss", "frozen_depth_da", "frozen_depth_dualcross")]
    assert [sorted(m.terms) for m in rows] == [[], ["D1", "D2"], ["D1", "D2", "T"]]
    assert {(m.network, m.depth_net, m.wide_aug, m.progressive) for m in rows} == {("frozen_depth", "depth_net", True,
                                                                                   False)}
    from dualcross.stage_params import stage_params
    files = stage_params(params)
    assert "objective/depth_net" not in files and "objective/frozen_depth_dualcross" in files


def test_separate_tasks_runs_train_one_depth_net_per_seed():
    from dualcross.tables import runs
    r = runs(["separate_tasks"], ["day2night"], ["lss"], [0, 1])
    assert set(r["teacher"]) == {f"day2night-{k}-{s}" for k in ("lidar_teacher", "depth_net") for s in (0, 1)}
    item = r["student"]["day2night-frozen_depth_dualcross-1"]
    assert item["depth_net"] == "data/teacher/day2night-depth_net-1"
    assert item["teacher"] == "data/teacher/day2night-lidar_teacher-1"
    assert r["student"]["day2night-frozen_depth_lss-0"]["teacher"] == "data/splits/day2night.json"
    # a student without a depth network repeats its split file (one more dependency, no new stage)
    assert r["student"]["day2night-lss-0"]["depth_net"] == "data/splits/day2night.json"
    # the main table alone trains no depth network
    assert not any("depth_net" in k for k in runs(["main"], ["day2night"], ["lss", "dualcross"], [0])["teacher"])


@pytest.fixture(scope="module")
def frozen_runs(smoke_world, tmp_path_factory):
    """A smoke depth_net and LiDAR teacher of day2night, and frozen_depth_dualcross on them,
    through the teacher and student stages."""
    from stages import student, teacher
    tmp = tmp_path_factory.mktemp("frozen")
    before = os.environ.get("DUALCROSS_TRACKING")
    os.environ["DUALCROSS_TRACKING"] = "off"
    common = ["--params", str(smoke_world.params), "--splits", str(smoke_world.splits),
              "--cache", str(smoke_world.cache), "--shift", "day2night", "--seed", "0"]
    try:
        for kind in ("depth_net", "lidar_teacher"):
            assert teacher.main(common + ["--method", kind, "--out", str(tmp / kind)]) == 0
        assert student.main(common + ["--method", "frozen_depth_dualcross", "--teacher", str(tmp / "lidar_teacher"),
                                      "--depth-net", str(tmp / "depth_net"), "--out", str(tmp / "student")]) == 0
    finally:
        if before is None:
            os.environ.pop("DUALCROSS_TRACKING")
        else:
            os.environ["DUALCROSS_TRACKING"] = before
    return smoke_world, tmp


def test_depth_net_learns_depth_without_a_segmentation_loss(frozen_runs):
    _, tmp = frozen_runs
    info = json.loads((tmp / "depth_net" / "run.json").read_text())
    assert info["weights"]["GT"] == 0.0 and info["weights"]["dp"] == 1.0
    import csv
    rows = list(csv.DictReader((tmp / "depth_net" / "losses.csv").open()))
    assert "L_dp" in rows[0] and not rows[0].get("L_GT")
    assert float(rows[-1]["L_dp"]) < float(rows[0]["L_dp"])          # it learns depth


def test_the_student_keeps_the_depth_networks_encoder_unchanged(frozen_runs):
    """After training, the student's frozen depth encoder is bit for bit the depth_net run's
    encoder (weights and BatchNorm statistics); its run info names the depth network."""
    from dualcross.train.run import load_network
    world, tmp = frozen_runs
    params = load(world.params)
    depth, _, _ = load_network(tmp / "depth_net", current=params)
    net, _, info = load_network(tmp / "student", current=params)
    assert info["depth_net"] == "../depth_net" and info["network"] == "frozen_depth"
    got, want = net.members[0].depth_encoder.state_dict(), depth.members[0].encoder.state_dict()
    assert got.keys() == want.keys() and all(torch.equal(got[k], want[k]) for k in want)
    # and the context encoder did train: it is not the depth network's
    assert any(not torch.equal(a, b) for a, b in zip(net.members[0].encoder.state_dict().values(),
                                                     depth.members[0].encoder.state_dict().values())
               if a.shape == b.shape)


def test_wrong_or_missing_depth_network_is_refused(frozen_runs, tmp_path):
    from stages import student
    world, tmp = frozen_runs
    common = ["--params", str(world.params), "--splits", str(world.splits), "--cache", str(world.cache),
              "--shift", "day2night", "--seed", "0", "--method", "frozen_depth_lss", "--out", str(tmp_path / "s")]
    with pytest.raises(ValueError, match="needs a 'depth_net' run, but .* holds a 'lidar_teacher' run"):
        student.main(common + ["--depth-net", str(tmp / "lidar_teacher")])
    with pytest.raises(ValueError, match="pass --depth-net or --teachers"):
        student.main(common)
    with pytest.raises(ValueError, match="seed 0, this run has seed 1"):
        student.main([a if a != "0" else "1" for a in common] + ["--depth-net", str(tmp / "depth_net")])


def test_the_report_fills_the_segmentation_column():
    from tests.test_report_ablations import context, records, section
    from dualcross.report.results import build_tables
    rs = records({("day2night", "frozen_depth_lss"): [20.0, 21.0, 22.0],
                  ("day2night", "frozen_depth_da"): [23.0, 24.0, 25.0]})
    doc = build_tables(rs, {**context(["lss"]), "configured": [("day2night", m) for m in
                                                                ("frozen_depth_lss", "frozen_depth_da",
                                                                 "frozen_depth_dualcross")]})
    intro, table = section(doc, "Depth estimation and segmentation apart").blocks
    assert "profile `default`, dataset `synthetic`; seeds 0, 1, 2, n = 3" in intro
    rows = {r[0].text.split(" = ")[0]: r for r in table.rows}
    assert rows["Direct Inference"][3].text == "21.0 ± 2.5" and rows["Direct Inference"][4].text == "27.5"
    assert rows["Adversarial Learning, AL"][3].text == "24.0 ± 2.5"
    missing = rows["Lidar-Teacher Supervision + AL"][3]
    assert missing.kind == "not_run" and "evaluate@day2night-frozen_depth_dualcross-0" in missing.text
