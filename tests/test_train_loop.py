"""The training loop on the tiny world: a killed and restarted run ends where an uninterrupted
one does, same seed same numbers, progressive phases, the official alternation."""
from __future__ import annotations

import dataclasses

import pytest
import torch

import dualcross.train.loop as loop_module
from dualcross.config import load
from dualcross.evaluate import evaluate_split
from dualcross.train.checkpoint import load_checkpoint
from dualcross.train.data import StepBatches, eval_loader, load_manifest, make_dataset
from dualcross.train.loop import train
from dualcross.train.run import prepare

SHIFT = "boston2singapore"


class Recorder:
    """A StepLogger that keeps the rows in memory."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, dict]] = []
        self.resumed: int | None = None

    def resume(self, step: int) -> None:
        self.resumed = step

    def log_step(self, step: int, values: dict) -> None:
        self.rows.append((step, dict(values)))


def smoke(world, **train):
    params = load(world.params)
    return dataclasses.replace(params, train=dataclasses.replace(params.train, **train))


def dualcross_setup(world, teacher, out, params, seed: int = 0):
    setup, _ = prepare(params, "dualcross", SHIFT, world.splits, world.cache, out, teacher.run_dir, seed=seed)
    return setup


def state_of(setup) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in setup.model.state_dict().items()}


def target_val_iou(world, setup, params) -> dict:
    manifest = load_manifest(world.splits, SHIFT)
    dataset = make_dataset(world.cache, manifest["target"], manifest["target_val"], params, train=False, label=1,
                           seed=0)
    return evaluate_split(setup.model.network, eval_loader(dataset, 2), list(params.labels.classes),
                          params.grid, (15.0, 30.0))


def assert_same_state(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    different = [k for k in a if not torch.equal(a[k], b[k])]
    assert not different, f"{len(different)} tensors differ, e.g. {different[:3]}"


def test_killed_and_restarted_run_ends_as_the_uninterrupted_one(smoke_world, smoke_teacher, tmp_path, monkeypatch):
    params = smoke(smoke_world, phase_steps=[2, 2], checkpoint_every=2, log_every=1)
    whole = dualcross_setup(smoke_world, smoke_teacher, tmp_path / "whole", params)
    whole_log = Recorder()
    train(whole, whole_log)
    # Interning the optimizer's keys (the resume fix below) changes nothing in a run that never
    # stopped: it writes the bytes it wrote before the fix, so committed checkpoint hashes still hold.
    with monkeypatch.context() as patch:
        patch.setattr("dualcross.train.checkpoint.interned_keys", lambda value: value)
        unfixed = dualcross_setup(smoke_world, smoke_teacher, tmp_path / "unfixed", params)
        train(unfixed, Recorder())
    assert unfixed.checkpoint.read_bytes() == whole.checkpoint.read_bytes()

    first = dualcross_setup(smoke_world, smoke_teacher, tmp_path / "killed", params)
    first_log = Recorder()
    stopped = train(first, first_log, stop_after=1)        # "killed" in phase 1, after step 1
    assert stopped.steps == 1 and load_checkpoint(first.checkpoint)["step"] == 1
    again = dualcross_setup(smoke_world, smoke_teacher, tmp_path / "killed", params)   # a new process
    again_log = Recorder()
    resumed = train(again, again_log)
    assert again_log.resumed == 1 and resumed.resumed_from == 1 and resumed.steps == 4

    assert_same_state(state_of(whole), state_of(again))
    assert first_log.rows + again_log.rows == whole_log.rows
    # The file too, not only its tensors: a DVC output hash is of the bytes.
    assert whole.checkpoint.read_bytes() == again.checkpoint.read_bytes()
    assert target_val_iou(smoke_world, whole, params) == target_val_iou(smoke_world, again, params)


def test_same_seed_same_numbers_other_seed_other_numbers(smoke_world, tmp_path):
    params = smoke(smoke_world, student_steps=2)
    runs = []
    for name, seed in (("a", 0), ("b", 0), ("c", 1)):
        setup, _ = prepare(params, "vanilla_da", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path / name,
                           seed=seed)
        log = Recorder()
        train(setup, log)
        runs.append((state_of(setup), log.rows))
    assert_same_state(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]
    assert runs[0][1] != runs[2][1]


def test_a_checkpoint_of_other_params_is_not_resumed(smoke_world, smoke_teacher, tmp_path):
    params = smoke(smoke_world, phase_steps=[1, 1])
    train(dualcross_setup(smoke_world, smoke_teacher, tmp_path / "run", params), Recorder())
    changed = dataclasses.replace(params, lambda_T=0.5)
    log = Recorder()
    result = train(dualcross_setup(smoke_world, smoke_teacher, tmp_path / "run", changed), log)
    assert log.resumed == 0 and result.resumed_from == 0 and result.steps == 2


def test_progressive_phases_switch_the_target_and_keep_the_optimizer(smoke_world, smoke_teacher, tmp_path,
                                                                      monkeypatch):
    streams = []
    real_stream = loop_module.stream

    def recording_stream(dataset, batch_size, seed, start, num_workers, device=None, block=None):
        streams.append((dataset.opts.domain, sorted({dataset.cache.samples[i]["scene"] for i in dataset.ids}), start))
        return real_stream(dataset, batch_size, seed, start, num_workers, device, block)
    monkeypatch.setattr(loop_module, "stream", recording_stream)
    params = smoke(smoke_world, phase_steps=[2, 3], checkpoint_every=100)
    setup = dualcross_setup(smoke_world, smoke_teacher, tmp_path / "run", params)
    assert [(p.name, p.steps) for p in setup.phases] == [("singapore_day", 2), ("singapore", 3)]
    train(setup, Recorder())
    manifest = load_manifest(smoke_world.splits, SHIFT)
    assert streams == [(0, sorted(manifest["source_train"]), 0),
                       (1, sorted(manifest["phases"]["singapore_day"]["target_train"]), 0),
                       (1, sorted(manifest["target_train"]), 0)]
    adam = load_checkpoint(setup.checkpoint)["optimizer"]["state"]
    assert {float(s["step"]) for s in adam.values()} == {5.0}      # one optimizer across both phases


def test_non_progressive_methods_train_on_the_full_target(smoke_world, tmp_path):
    params = smoke(smoke_world)
    setup, info = prepare(params, "vanilla_da", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    assert [(p.name, p.steps) for p in setup.phases] == [("singapore", params.train.student_steps)]
    lss, _ = prepare(params, "lss", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    assert lss.phases[0].target is None and not lss.weights.uses_target


def test_official_alternation_takes_two_optimizer_steps_per_step(smoke_world, tmp_path):
    params = smoke(smoke_world, alternate=True, student_steps=2)
    setup, _ = prepare(params, "vanilla_da", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    log = Recorder()
    train(setup, log)
    assert {"L_GT", "L_D1", "L_D2", "loss"} <= set(log.rows[-1][1])
    adam = load_checkpoint(setup.checkpoint)["optimizer"]["state"]
    assert max(float(s["step"]) for s in adam.values()) == 4.0           # source + target, twice


def test_step_batches_are_a_function_of_the_step():
    full = StepBatches(10, 3, seed=0, domain=0)
    later = StepBatches(10, 3, seed=0, domain=0, start=4)
    batches = [b for b, _ in zip(iter(full), range(8))]
    assert [b for b, _ in zip(iter(later), range(4))] == batches[4:]
    assert batches[0][0][0] == 0 and batches[3][0][0] == 1                  # 3 batches per epoch
    assert len({i for b in batches[:3] for _, i in b}) == 9               # an epoch: no repeats
    with pytest.warns(UserWarning, match="batch size"):
        assert len(StepBatches(2, 4, 0, 0).batch(0)) == 2


def test_divergence_stops_naming_the_step_and_value_and_writes_no_bad_checkpoint(smoke_world, tmp_path):
    from dualcross.train.loop import DivergenceError
    params = smoke(smoke_world, lr=1.0e6, student_steps=4, checkpoint_every=1, log_every=1)
    setup, _ = prepare(params, "lss", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    with pytest.raises(DivergenceError, match=r"diverged at step [2-4]: (loss = .* over 100 x the first step|non-finite)"):
        train(setup, Recorder())
    if setup.checkpoint.exists():                              # only checkpoints from before the divergence
        state = load_checkpoint(setup.checkpoint)
        assert all(torch.isfinite(v).all() for v in state["model"].values() if v.is_floating_point())


def test_a_non_finite_batchnorm_statistic_is_named(smoke_world, tmp_path):
    from dualcross.train.loop import DivergenceError, check_model_finite
    setup, _ = prepare(smoke(smoke_world), "lss", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    name, buffer = next((n, b) for n, b in setup.model.named_buffers() if n.endswith("running_var"))
    buffer[0] = float("inf")
    with pytest.raises(DivergenceError, match=f"step 7: buffer {name} is not finite"):
        check_model_finite(setup.model, 7)


def test_a_broken_model_writes_no_metrics(smoke_world, tmp_path):
    setup, _ = prepare(smoke(smoke_world), "lss", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    with torch.no_grad():
        next(setup.model.network.parameters()).fill_(float("nan"))
    params = smoke(smoke_world)
    with pytest.raises(FloatingPointError, match="non-finite BEV logits"):
        target_val_iou(smoke_world, setup, params)


def test_bn_adapt_passes_target_batches_without_a_domain_loss(smoke_world, tmp_path):
    params = smoke(smoke_world, student_steps=2)
    setup, _ = prepare(params, "bn_adapt", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    assert setup.target_forward and setup.phases[0].target is not None and setup.model.heads is None
    log = Recorder()
    train(setup, log)
    assert set(log.rows[-1][1]) >= {"L_GT", "loss"} and not {"L_D1", "L_D2"} & set(log.rows[-1][1])
    lss, _ = prepare(params, "wide_aug", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path / "w", seed=0)
    train(lss, Recorder())
    # same init and source batches: the weights follow the same gradients, the BN statistics differ
    bn = {k: v for k, v in setup.model.state_dict().items()}
    wa = {k: v for k, v in lss.model.state_dict().items()}
    stats = [k for k in bn if k.endswith("running_mean")]
    assert any(not torch.equal(bn[k], wa[k]) for k in stats)
    weights = [k for k, _ in setup.model.named_parameters()]
    assert all(torch.equal(bn[k], wa[k]) for k in weights)


def test_target_supervised_trains_on_the_target_train_split(smoke_world, tmp_path):
    params = smoke(smoke_world)
    setup, info = prepare(params, "target_supervised", SHIFT, smoke_world.splits, smoke_world.cache, tmp_path, seed=0)
    manifest = load_manifest(smoke_world.splits, SHIFT)
    assert {setup.source.cache.samples[i]["scene"] for i in setup.source.ids} == set(manifest["target_train"])
    assert info["trains_on"] == "target" and setup.phases[0].target is None


def test_the_run_fingerprint_follows_the_cache_content_not_its_mtimes(smoke_world, tmp_path):
    """A re-run of depth_gt that writes the same bytes keeps resumable checkpoints resumable."""
    import os
    import shutil
    cache = tmp_path / "cache"
    shutil.copytree(smoke_world.cache, cache)
    params = smoke(smoke_world)
    first, _ = prepare(params, "lss", SHIFT, smoke_world.splits, cache, tmp_path / "a", seed=0)
    for path in cache.rglob("*"):
        os.utime(path, (1_000_000_000, 1_000_000_000))            # as a regenerated, identical cache
    again, _ = prepare(params, "lss", SHIFT, smoke_world.splits, cache, tmp_path / "a", seed=0)
    assert again.fingerprint == first.fingerprint
    digest = cache / "nuscenes" / "digest.json"
    digest.write_text(digest.read_text().replace('"labels.npz": "', '"labels.npz": "0'))   # other content
    changed, _ = prepare(params, "lss", SHIFT, smoke_world.splits, cache, tmp_path / "a", seed=0)
    assert changed.fingerprint != first.fingerprint
