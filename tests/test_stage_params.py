"""The params stage: each stage kind's file changes exactly when a value it reads changes."""
from __future__ import annotations

import dataclasses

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
    assert changed(profiles__default__train__teacher_steps=500) == {"teacher"}
    assert changed(profiles__default__train__student_steps=500) == {"student"}
    assert changed(profiles__default__train__lr=1.0e-3) == {"teacher", "student"}


def test_a_loss_weight_reaches_only_the_methods_that_use_it():
    assert changed(lambda_T=0.5) == {"objective/dualcross", "objective/input_fusion_teacher"}
    assert changed(lambda_D1=0.2) == {f"objective/{m}" for m in ("vanilla_da", "depth_supv_da", "dualcross",
                                                                "input_fusion_teacher")}


def test_tracking_and_the_lists_train_nothing():
    assert changed(tracking__experiment="other") == set()
    assert changed(seeds=[0]) == {"report"}
    assert changed(methods=["lss", "dualcross"]) == {"report"}
    assert changed(eval__pictures=2) == set()                # the default profile sets its own
    assert changed(profiles__default__eval__pictures=2) == {"evaluate"}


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
