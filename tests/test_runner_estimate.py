"""The runner's time estimate: durations recorded by earlier runs (or read from a training log's
"N steps in X s" line), by stage or by method, divided over the stages run at once."""
from __future__ import annotations

import pytest

from dualcross.runner import estimate, measured_seconds, read_durations, record_duration, stage_kind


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


def test_a_training_that_resumed_from_a_checkpoint_says_nothing_about_its_time(tmp_path):
    full = ("lss day2night seed 0:  50%|#####     | 150/300 [01:00<01:00,  2.5step/s]\r"
            "lss day2night seed 0: 100%|##########| 300/300 [02:00<00:00,  2.5step/s]\n"
            "lss day2night seed 0: 300 steps in 120 s (0.400 s/step, bf16, 1 thread(s))\n")
    finished = "lss day2night seed 0: 100%|##########| 300/300 [00:00<?, ?step/s]\n"      # resumed at its end
    stopped = ("lss day2night seed 0: 100%|##########| 300/300 [01:00<00:00,  2.5step/s]\n"
               "lss day2night seed 0: 150 steps in 60 s (0.400 s/step, bf16, 1 thread(s))\n")  # resumed half-way
    evaluation = "evaluate: 100%|##########| 12/12 [00:20<00:00,  1.7batch/s]\n"
    assert measured_seconds(full, 131.0) == 131.0 and measured_seconds(evaluation, 25.0) == 25.0
    assert measured_seconds(finished, 21.0) is None and measured_seconds(stopped, 70.0) is None
    (tmp_path / "student__day2night-lss-0.log").write_text(stopped)          # nor does its log
    (tmp_path / "student__day2night-lss-1.log").write_text(full)
    assert read_durations(tmp_path) == {"student@day2night-lss-1": 120.0}


def test_the_estimate_uses_the_stage_then_its_method_then_the_median_of_its_stage():
    known = {"student@day2night-lss-0": 100.0, "student@day2night-dualcross-0": 200.0, "report": 10.0}
    todo = ["student@day2night-lss-0",            # its own: 100
            "student@dry2rain-lss-1",             # its method's: 100
            "student@dry2rain-dualcross-2",       # its method's: 200
            "student@day2night-oft-0",            # no oft run: the median of the students, 200
            "evaluate@dry2rain-lss-0"]            # no evaluation ever ran here: not guessed
    seconds, measured, unknown = estimate(todo, 2, known)
    assert measured == 3 and seconds == pytest.approx((100 + 100 + 200 + 200) / 2)
    assert unknown == ["evaluate@dry2rain-lss-0"]
    assert estimate(todo, 2, {}) == (None, 0, todo)


def test_a_first_run_is_not_estimated_from_the_params_stage_alone():
    # The runner runs `params` first and records its 15 s; on a fresh machine that is the only
    # timing there is, and 245 trainings at 15 s each would be a wildly wrong plan.
    from dualcross.runner import plan_lines
    todo = ["world", "teacher@day2night-lidar_teacher-0", "student@day2night-lss-0", "report"]
    lines = plan_lines(todo, set(todo), 2, {"params": 15.0})
    assert "no earlier timings of these stages" in lines[1] and " min " not in lines[1]
    lines = plan_lines(todo, set(todo), 2, {"params": 15.0, "world": 200.0})
    assert "about 2 min" in lines[1] and "1 of 4 measured" in lines[1]
    assert "not counted: 3 (1 teacher, 1 student, 1 report), never run on this machine" in lines[1]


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


def test_the_plan_times_the_stages_out_of_date_themselves_and_bounds_the_ones_below():
    from dualcross.runner import plan_lines
    known = {"student@day2night-dualcross-0": 600.0, "student@day2night-lss-0": 200.0,
             "evaluate@day2night-lss-0": 60.0, "report": 20.0}
    todo = ["student@day2night-dualcross_dp_random-0", "student@day2night-lss-0", "evaluate@day2night-lss-0",
            "evaluate@day2night-dualcross_dp_random-0", "report"]
    stale = {"student@day2night-dualcross_dp_random-0", "evaluate@day2night-dualcross_dp_random-0", "report"}
    lines = plan_lines(todo, stale, 2, known)
    assert lines[0] == "runner: 5 stages to check or run, 2 at a time: 2 student, 2 evaluate, 1 report"
    # the new method's student and evaluation: no record of their own or of their method -> the
    # median of the students (600, 200: 600) and of the evaluations (60); the report its 20 s
    # -> (600 + 60 + 20) / 2 s = 5.7 min
    assert lines[1].startswith("runner: 3 out of date themselves (1 student, 1 evaluate, 1 report): about 6 min")
    assert "1 of 3 measured" in lines[1]
    # lss and its evaluation run only if their inputs change: (200 + 60) / 2 s at most
    assert lines[2] == ("runner: the other 2 (1 student, 1 evaluate) run only if a stage they depend on comes out "
                        "changed: up to about 2 min more")
    assert len(plan_lines(todo[:1], {todo[0]}, 2, {})) == 2 and "no earlier timings" in plan_lines(
        todo[:1], {todo[0]}, 2, {})[1]
