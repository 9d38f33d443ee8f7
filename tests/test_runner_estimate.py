"""The runner's time estimate: durations recorded by earlier runs (or read from a training log's
"N steps in X s" line), by stage or by method, divided over the stages run at once."""
from __future__ import annotations

import pytest

from dualcross.runner import estimate, read_durations, record_duration, stage_kind


def test_a_stage_kind_drops_the_shift_and_the_seed():
    assert stage_kind("student@boston2singapore-input_fusion_teacher-2") == "student:input_fusion_teacher"
    assert stage_kind("teacher@day2night-lidar_teacher-0") == "teacher:lidar_teacher"
    assert stage_kind("report") == "report"


def test_durations_come_from_the_record_and_from_training_logs(tmp_path):
    (tmp_path / "student__day2night-lss-0.log").write_text(
        "Running stage 'student@day2night-lss-0':\nlss day2night seed 0: 300 steps in 88 s (0.293 s/step, bf16)\n")
    (tmp_path / "evaluate__day2night-lss-0.log").write_text("no timing line here\n")
    record_duration(tmp_path, "evaluate@day2night-lss-0", 31.04)
    record_duration(tmp_path, "student@day2night-lss-0", 95.0)       # the record wins over the log
    assert read_durations(tmp_path) == {"student@day2night-lss-0": 95.0, "evaluate@day2night-lss-0": 31.0}


def test_the_estimate_uses_the_stage_then_its_method_then_the_median():
    known = {"student@day2night-lss-0": 100.0, "student@day2night-dualcross-0": 200.0, "report": 10.0}
    todo = ["student@day2night-lss-0",            # its own: 100
            "student@dry2rain-lss-1",             # its method's: 100
            "student@dry2rain-dualcross-2",       # its method's: 200
            "evaluate@dry2rain-lss-0"]            # nothing of its kind: the median of all, 100
    seconds, measured = estimate(todo, 2, known)
    assert measured == 3 and seconds == pytest.approx((100 + 100 + 200 + 100) / 2)
    assert estimate(todo, 2, {}) == (None, 0)


def test_the_runner_finishes_whole_chains_first_seed_by_seed_and_shift_by_shift():
    from dualcross.runner import chain_order
    dag = ["params", "world", "split", "depth_gt", "teacher@a-lidar_teacher-0", "teacher@b-lidar_teacher-0",
           "teacher@a-lidar_teacher-1", "student@a-lss-0", "student@b-lss-0", "student@a-lss-1",
           "evaluate@a-lss-0", "evaluate@b-lss-0", "evaluate@a-lss-1", "sheets", "report"]
    assert chain_order(dag) == ["params", "world", "split", "depth_gt",
                                "teacher@a-lidar_teacher-0", "student@a-lss-0", "evaluate@a-lss-0",
                                "teacher@b-lidar_teacher-0", "student@b-lss-0", "evaluate@b-lss-0",
                                "teacher@a-lidar_teacher-1", "student@a-lss-1", "evaluate@a-lss-1",
                                "sheets", "report"]
    assert sorted(chain_order(dag)) == sorted(dag)
