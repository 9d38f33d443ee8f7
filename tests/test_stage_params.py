"""The params stage: each stage kind's file changes exactly when a value it reads changes."""
from __future__ import annotations

import pytest
import yaml

from dualcross.config import resolve
from dualcross.runner import to_run
from dualcross.stage_params import stage_params
from tests.conftest import REPO


def files_for(**edits) -> dict[str, dict]:
    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    for key, value in edits.items():
        tree = raw
        *parents, leaf = key.split("__")
        for p in parents:
            tree = tree[p]
        tree[leaf] = value
    return stage_params(resolve(raw))


def changed(**edits) -> set[str]:
    base, other = files_for(), files_for(**edits)
    return {name for name in base if base[name] != other[name]}


def test_a_profile_override_reaches_only_the_stages_that_read_it():
    # train_det trains the detection tables' teachers and students in one stage kind
    assert changed(profiles__default__train__teacher_steps=500) == {"teacher", "train_det"}
    assert changed(profiles__default__train__student_steps=500) == {"student", "train_det"}
    assert changed(profiles__default__train__lr=1.0e-3) == {"teacher", "student", "train_det"}
    assert changed(detection__box_weight=0.5) == {"train_det", "evaluate_det"}
    assert changed(detection__score_threshold=0.1) == {"train_det", "evaluate_det"}


def test_a_loss_weight_reaches_only_the_methods_that_use_it():
    from dualcross.train.methods import METHODS

    def users(term: str) -> set[str]:
        # a teacher-stage method (depth_net's L_dp) weighs its terms 1 and reads no lambda
        return {f"objective/{m}" for m, method in METHODS.items() if term in method.terms and method.kind != "teacher"}
    assert users("T") >= {"objective/dualcross", "objective/input_fusion_teacher"}
    assert "objective/lss" not in users("T") | users("dp") | users("D1") and users("adv") == {"objective/monolayout"}
    assert users("sf") == users("of") == users("or") == {"objective/monodistill"}
    for term, value in (("T", 0.5), ("D1", 0.2), ("dp", 0.1), ("adv", 0.5), ("sf", 0.5), ("or", 2.0)):
        assert changed(**{f"lambda_{term}": value}) == users(term), term


def test_tracking_and_the_lists_train_nothing():
    assert changed(tracking__experiment="other") == set()
    assert changed(seeds=[0]) == {"report"}
    assert changed(methods=["lss", "dualcross"]) == {"report"}
    assert changed(tables=["main", "depth_supervision"]) == {"report"}
    assert changed(eval__pictures=2) == set()                # the default profile sets its own
    assert changed(profiles__default__eval__pictures=2) == {"evaluate", "evaluate_det"}


def test_world_changes_reach_the_world_only():
    assert changed(world__illumination={"severity": 0.5}) == {"world"}
    assert changed(depth_gt__nsweeps=2) == {"depth_gt"}


def test_the_runner_runs_stale_stages_and_everything_downstream():
    order = ["params", "world", "split", "teacher@a", "student@a", "evaluate@a", "report", "sheets"]
    upstream = {"params": set(), "world": {"params"}, "split": {"world"}, "teacher@a": {"split"},
                "student@a": {"teacher@a"}, "evaluate@a": {"student@a"}, "report": {"evaluate@a"},
                "sheets": {"world"}}
    assert to_run(order, upstream, {"student@a"}) == ["student@a", "evaluate@a", "report"]
    assert to_run(order, upstream, {"world"}) == [s for s in order if s != "params"]
    assert to_run(order, upstream, set()) == []


def test_the_runner_starts_no_stage_whose_inputs_came_out_unchanged():
    from dualcross.runner import needs_start
    upstream = {"depth_gt": set(), "teacher@a": {"depth_gt"}, "student@a": {"teacher@a", "depth_gt"},
                "report": {"student@a"}}
    inside = set(upstream)
    stale = {"depth_gt"}
    assert needs_start("depth_gt", stale, upstream, inside, {})
    # depth_gt re-ran and its output hash is the same: nothing downstream needs DVC
    assert not needs_start("teacher@a", stale, upstream, inside, {"depth_gt": False})
    assert not needs_start("student@a", stale, upstream, inside, {"depth_gt": False, "teacher@a": False})
    # one changed upstream is enough, and a stage out of date itself always runs
    assert needs_start("student@a", stale, upstream, inside, {"depth_gt": False, "teacher@a": True})
    assert needs_start("teacher@a", stale | {"teacher@a"}, upstream, inside, {"depth_gt": False})
    # an upstream stage not known to have finished unchanged counts as changed
    assert needs_start("teacher@a", stale, upstream, inside, {})


def test_runner_targets_are_the_matching_stages_and_everything_they_depend_on():
    from dualcross.runner import with_upstream
    order = ["params", "world", "teacher@a-t-0", "student@a-x-0", "student@a-y-0", "evaluate@a-x-0",
             "evaluate@a-y-0", "report"]
    upstream = {"params": set(), "world": {"params"}, "teacher@a-t-0": {"world"},
                "student@a-x-0": {"teacher@a-t-0"}, "student@a-y-0": {"world"},
                "evaluate@a-x-0": {"student@a-x-0"}, "evaluate@a-y-0": {"student@a-y-0"},
                "report": {"evaluate@a-x-0", "evaluate@a-y-0"}}
    assert with_upstream(order, upstream, ["evaluate@a-y-*"]) == {"params", "world", "student@a-y-0", "evaluate@a-y-0"}
    assert with_upstream(order, upstream, ["report"]) == set(order)
    address = {s: (f"pipelines/{s.split('@')[0]}/dvc.yaml:{s}" if "@" in s else s) for s in order}
    assert with_upstream(order, upstream, ["pipelines/student/dvc.yaml:student@a-x-0"], address) == {
        "params", "world", "teacher@a-t-0", "student@a-x-0"}                # a DVC address
    with pytest.raises(ValueError):                       # the right name in the wrong file matches nothing
        with_upstream(order, upstream, ["pipelines/teacher/dvc.yaml:student@a-x-0"], address)
    assert with_upstream(order, upstream, ["pipelines/student/dvc.yaml"], address) == {
        "params", "world", "teacher@a-t-0", "student@a-x-0", "student@a-y-0"}  # a dvc.yaml: all its stages
    with pytest.raises(ValueError, match="no stage of the pipeline matches 'evaluate@b-\\*'"):
        with_upstream(order, upstream, ["evaluate@a-x-0", "evaluate@b-*"])


def test_lock_outputs_reads_each_stages_output_hashes(tmp_path):
    from dualcross.runner import lock_outputs
    assert lock_outputs(tmp_path) == {}
    (tmp_path / "dvc.lock").write_text(
        "schema: '2.0'\nstages:\n  world:\n    cmd: x\n    outs:\n    - path: data/world\n      hash: md5\n"
        "      md5: abc.dir\n  report:\n    cmd: y\n")
    assert lock_outputs(tmp_path) == {"world": (("data/world", "abc.dir"),), "report": ()}
