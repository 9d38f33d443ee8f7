"""The objective: switching terms off, the frozen teacher, the target half, gradient reversal,
and the method table / schedules it is configured from. Synthetic batches, no world needed."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

import dualcross.train.objective as objective_module
from dualcross.config import GridConfig, GrlConfig, LrSchedule
from dualcross.data.batch import Batch
from dualcross.geometry import camera_rotation, transform_matrix
from dualcross.losses import domain_bce
from dualcross.model.factory import build_network
from dualcross.model.spec import ModelConfig
from dualcross.train.methods import METHODS, get_method
from dualcross.train.objective import LossWeights, TrainedModel, build_heads, freeze_teacher, objective
from dualcross.train.schedules import grl_coefficient, learning_rate
from tests.test_train_loop import Recorder

FINAL_DIM = (32, 88)
GRID = GridConfig(xbound=(-16.0, 16.0, 1.0), ybound=(-16.0, 16.0, 1.0), zbound=(-10.0, 10.0, 20.0),
                  dbound=(4.0, 20.0, 2.0), stride=8)
CFG = ModelConfig(encoder="small", encoder_weights="", stochastic_depth=0.0, neck_channels=16,
                  context_channels=8, bev_decoder="lean", pooling="mean", heads="joint",
                  discriminator_hidden=8)
CLASSES = 2


def make_batch(seed: int, domain: int, batch: int = 2, cams: int = 2) -> Batch:
    """A 1600x900 two-camera rig resized to FINAL_DIM, random images, depth and labels."""
    gen = torch.Generator().manual_seed(seed)
    scale = FINAL_DIM[1] / 1600.0
    post_rot = torch.diag(torch.tensor([scale, scale, 1.0]))
    post_tran = torch.tensor([0.5 * scale - 0.5, 0.5 * scale - 0.5 - (900 * scale - FINAL_DIM[0]), 0.0])
    K = torch.tensor([[1266.0, 0.0, 816.0], [0.0, 1266.0, 491.0], [0.0, 0.0, 1.0]])
    rig = torch.tensor(np.stack([transform_matrix((1.0, 0.0, 1.5), camera_rotation(np.deg2rad(y)))
                                 for y in (0.0, 180.0)][:cams]), dtype=torch.float32)
    fh, fw, d = FINAL_DIM[0] // 8, FINAL_DIM[1] // 8, 8
    depth = torch.rand(batch, cams, d, fh, fw, generator=gen)
    return Batch(images=torch.randn(batch, cams, 3, *FINAL_DIM, generator=gen),
                 intrinsics=K.expand(batch, cams, 3, 3).clone(), ego_T_cam=rig.expand(batch, cams, 4, 4).clone(),
                 post_rot=post_rot.expand(batch, cams, 3, 3).clone(),
                 post_tran=post_tran.expand(batch, cams, 3).clone(),
                 depth_gt=depth / depth.sum(2, keepdim=True),
                 depth_valid=torch.rand(batch, cams, fh, fw, generator=gen) > 0.3,
                 bev=(torch.rand(batch, CLASSES, 32, 32, generator=gen) > 0.8).float(),
                 bev_valid=torch.ones(batch, CLASSES, dtype=torch.bool),
                 domain=torch.full((batch,), domain, dtype=torch.int64), lidar_paint=None,
                 tokens=[f"{'st'[domain]}{seed}-{i}" for i in range(batch)])


def make_model(weights: LossWeights, seed: int = 0) -> TrainedModel:
    torch.manual_seed(seed)
    net = build_network(CFG, GRID, FINAL_DIM, CLASSES, "student")
    return TrainedModel(net, build_heads(net, CFG, weights))


def make_teacher(seed: int = 1):
    torch.manual_seed(seed)
    return freeze_teacher(build_network(CFG, GRID, FINAL_DIM, CLASSES, "lidar_teacher"))


ALL_ON = LossWeights(T=1.0, dp=0.05, D1=0.1, D2=0.01)


# --------------------------------------------------------------------------------------------
# Methods
# --------------------------------------------------------------------------------------------

def test_unknown_method_raises_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown method 'dualcros'.*dualcross"):
        get_method("dualcros")


def test_method_weights_come_from_the_top_level_lambdas_and_zero_elsewhere():
    params = type("P", (), {"lambda_T": 0.5, "lambda_dp": 0.05, "lambda_D1": 0.1, "lambda_D2": 0.01})()
    off = {"adv": 0.0, "sf": 0.0, "of": 0.0, "or": 0.0}
    assert get_method("dualcross").weights(params) == {"GT": 1.0, "T": 0.5, "dp": 0.05, "D1": 0.1, "D2": 0.01, **off}
    assert get_method("lss").weights(params) == {"GT": 1.0, "T": 0.0, "dp": 0.0, "D1": 0.0, "D2": 0.0, **off}
    assert get_method("depth_supv_da").weights(params)["T"] == 0.0
    assert not get_method("wide_aug").uses_target and get_method("vanilla_da").uses_target


def test_only_methods_with_the_teacher_term_read_lambda_T():
    readers = {name for name, m in METHODS.items() if "lambda_T" in m.param_keys()}
    assert readers == {"dualcross", "input_fusion_teacher", "dualcross_dp_majority", "dualcross_dp_random",
                       "dualcross_dp_softmax", "dualcross_soft_label", "dualcross_no_dp", "dualcross_no_da",
                       "dualcross_d1", "dualcross_no_scale_fov", "dualcross_no_fov", "frozen_depth_dualcross"}
    assert not any(k.startswith("lambda_") for k in get_method("lidar_teacher").param_keys())


# --------------------------------------------------------------------------------------------
# Terms on and off
# --------------------------------------------------------------------------------------------

def test_zero_weights_remove_their_terms_without_computing_them(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a term with weight 0 was computed")
    monkeypatch.setattr(objective_module, "depth_term", forbidden)
    monkeypatch.setattr(objective_module, "teacher_term", forbidden)
    monkeypatch.setattr(objective_module, "target_parts", forbidden)
    weights = LossWeights(T=0.0, dp=0.0, D1=0.0, D2=0.0)
    model = make_model(weights)
    assert model.heads is None                                  # no discriminator is even built
    loss, parts = objective(model, None, make_batch(0, 0), None, weights, 2.13)
    assert set(parts) == {"L_GT", "loss"}
    assert torch.equal(loss, parts["L_GT"])


def test_each_weight_switches_exactly_its_term():
    source, target, teacher = make_batch(0, 0), make_batch(1, 1), make_teacher()
    for term in ("T", "dp", "D1", "D2"):
        weights = LossWeights(**{t: (0.5 if t == term else 0.0) for t in ("T", "dp", "D1", "D2")})
        model = make_model(weights)
        loss, parts = objective(model, teacher, source, target, weights, 2.13)
        assert set(parts) == {"L_GT", f"L_{term}", "loss"}, term
        torch.testing.assert_close(loss, parts["L_GT"] + 0.5 * parts[f"L_{term}"])


def test_total_is_the_weighted_sum_of_every_part():
    source, target = make_batch(0, 0), make_batch(1, 1)
    model = make_model(ALL_ON)
    loss, parts = objective(model, make_teacher(), source, target, ALL_ON, 2.13)
    expected = (parts["L_GT"] + 1.0 * parts["L_T"] + 0.05 * parts["L_dp"] + 0.1 * parts["L_D1"]
                + 0.01 * parts["L_D2"])
    torch.testing.assert_close(loss, expected)


# --------------------------------------------------------------------------------------------
# Teacher and target
# --------------------------------------------------------------------------------------------

def test_teacher_is_frozen_gets_no_gradient_and_never_sees_target_batches():
    teacher = make_teacher()
    seen: list[list[str]] = []
    teacher.register_forward_pre_hook(lambda module, args: seen.append(list(args[0].tokens)))
    model = make_model(ALL_ON)
    source, target = make_batch(0, 0), make_batch(1, 1)
    loss, parts = objective(model, teacher, source, target, ALL_ON, 2.13)
    loss.backward()
    assert seen == [source.tokens]                              # once, on the source batch only
    assert all(p.grad is None and not p.requires_grad for p in teacher.parameters())
    assert not teacher.training
    # L_T does reach the student: its decoder gets a gradient from the teacher term alone.
    only_t = LossWeights(T=1.0, dp=0.0, D1=0.0, D2=0.0, GT=0.0)
    student = make_model(only_t)
    objective(student, teacher, source, None, only_t, 2.13)[0].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in student.network.parameters())


def test_an_unfrozen_teacher_is_refused():
    teacher = build_network(CFG, GRID, FINAL_DIM, CLASSES, "lidar_teacher")
    with pytest.raises(AssertionError, match="frozen"):
        objective(make_model(ALL_ON), teacher, make_batch(0, 0), make_batch(1, 1), ALL_ON, 2.13)


def test_target_labels_and_lidar_are_never_read():
    source, target = make_batch(0, 0), make_batch(1, 1)
    target.bev = torch.full_like(target.bev, float("nan"))
    target.depth_gt = torch.full_like(target.depth_gt, float("nan"))
    loss, parts = objective(make_model(ALL_ON), make_teacher(), source, target, ALL_ON, 2.13)
    assert torch.isfinite(loss) and all(torch.isfinite(v) for v in parts.values())


def test_domain_terms_label_source_zero_and_target_one(monkeypatch):
    calls = []
    real = objective_module.domain_bce
    monkeypatch.setattr(objective_module, "domain_bce", lambda logits, domain: calls.append(domain) or real(logits, domain))
    weights = LossWeights(T=0.0, dp=0.0, D1=1.0, D2=1.0)
    objective(make_model(weights), None, make_batch(0, 0), make_batch(1, 1), weights, 2.13)
    assert calls == [0, 0, 1, 1]                                # D1, D2 on source; D1, D2 on target


def test_gradient_reversal_direction_and_scale_in_the_full_objective():
    """Discriminator: the plain gradient of L_D1 (it learns to tell the domains apart). Network:
    minus the coefficient times it (the encoder learns to fool the discriminator)."""
    weights = LossWeights(T=0.0, dp=0.0, D1=1.0, D2=0.0, GT=0.0)
    source, target = make_batch(0, 0), make_batch(1, 1)
    model = make_model(weights)
    model.heads.set_coefficient(0.5)
    objective(model, None, source, target, weights, 2.13)[0].backward()
    reversed_grads = {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}

    model.zero_grad(set_to_none=True)
    disc = model.heads.discriminators["D1"]
    plain = (domain_bce(disc(model.network(source).bev_feature), 0)
             + domain_bce(disc(model.network(target).bev_feature), 1))
    plain.backward()
    compared = 0
    for name, p in model.named_parameters():
        if p.grad is None:
            continue
        factor = 1.0 if name.startswith("heads.") else -0.5
        torch.testing.assert_close(reversed_grads[name], factor * p.grad, rtol=1e-4, atol=1e-7)
        compared += 1
    assert compared > 10 and any(n.startswith("network.") for n in reversed_grads)


# --------------------------------------------------------------------------------------------
# Schedules
# --------------------------------------------------------------------------------------------

def test_schedules_are_pure_functions_of_the_step():
    constant = LrSchedule("constant", 0, 0.0, 1, 1.0)
    assert [learning_rate(s, 100, 1e-3, constant) for s in (0, 50, 99)] == [1e-3] * 3
    warm_cosine = LrSchedule("cosine", 10, 0.1, 1, 1.0)
    assert learning_rate(0, 100, 1e-3, warm_cosine) == pytest.approx(1e-4)
    assert learning_rate(10, 100, 1e-3, warm_cosine) == pytest.approx(1e-3)
    assert learning_rate(99, 100, 1e-3, warm_cosine) == pytest.approx(1e-4)
    step = LrSchedule("step", 0, 0.0, 30, 0.5)
    assert learning_rate(65, 100, 1e-3, step) == pytest.approx(2.5e-4)
    assert grl_coefficient(7, 100, GrlConfig(1.0, "constant")) == 1.0
    dann = [grl_coefficient(s, 100, GrlConfig(2.0, "dann")) for s in (0, 50, 100)]
    assert dann[0] == 0.0 and 0 < dann[1] < dann[2] < 2.0


def test_a_per_class_network_gets_heads_of_its_concatenated_width():
    cfg = dataclasses.replace(CFG, heads="per_class")
    net = build_network(cfg, GRID, FINAL_DIM, CLASSES, "student")
    heads = build_heads(net, cfg, ALL_ON)
    model = TrainedModel(net, heads)
    loss, parts = objective(model, None, make_batch(0, 0), make_batch(1, 1),
                            dataclasses.replace(ALL_ON, T=0.0), 2.13)
    assert torch.isfinite(loss) and {"L_D1", "L_D2", "L_dp"} <= set(parts)


# --------------------------------------------------------------------------------------------
# The ablation variants: another L_dp target (the depth-GT table), soft-label distillation
# --------------------------------------------------------------------------------------------

def test_a_depth_target_changes_only_the_l_dp_target_not_depth_gt_or_the_augmentation(smoke_world):
    from dualcross.config import load
    from dualcross.data.dataset import collate
    from dualcross.train.data import load_manifest, make_dataset
    params = load(smoke_world.params)
    manifest = load_manifest(smoke_world.splits, "day2night")
    kw = dict(train=True, label=0, seed=3, wide_aug=True)
    plain = make_dataset(smoke_world.cache, manifest["source"], manifest["source_train"], params, **kw)
    batches = {}
    for kind in ("majority", "random", "softmax", "count"):
        ds = make_dataset(smoke_world.cache, manifest["source"], manifest["source_train"], params, depth_target=kind, **kw)
        batches[kind] = collate([ds[0], ds[1]])
    ref = collate([plain[0], plain[1]])
    assert ref.depth_target is None
    valid = ref.depth_valid.unsqueeze(2).expand_as(ref.depth_gt)
    for kind, b in batches.items():
        assert torch.equal(b.images, ref.images) and torch.equal(b.depth_gt, ref.depth_gt), kind
        assert b.depth_target.shape == ref.depth_gt.shape
        sums = b.depth_target.sum(dim=2)
        assert torch.allclose(sums[ref.depth_valid], torch.ones(()), atol=1e-5) and (sums[~ref.depth_valid] == 0).all()
    assert torch.equal(batches["count"].depth_target, ref.depth_gt)
    for kind in ("majority", "random"):                             # one-hot where there are points
        t = batches[kind].depth_target
        assert ((t == 0) | (t == 1)).all() and (t[valid] == 1).sum() == ref.depth_valid.sum()
        # the chosen bin holds points
        assert (ref.depth_gt[t == 1] > 0).all()
    majority = batches["majority"].depth_target
    assert (ref.depth_gt[majority == 1] >= ref.depth_gt.max(dim=2, keepdim=True).values.expand_as(majority)[majority == 1]).all()


def test_soft_label_distillation_is_the_bce_against_the_teachers_probabilities(smoke_world, smoke_teacher, tmp_path):
    import torch.nn.functional as F

    from dualcross.config import load
    from dualcross.train.objective import freeze_teacher, teacher_term
    from dualcross.train.run import prepare
    params = load(smoke_world.params)
    setup, _ = prepare(params, "dualcross_soft_label", smoke_teacher.shift, smoke_world.splits, smoke_world.cache,
                       tmp_path / "run", smoke_teacher.run_dir, seed=0)
    assert setup.distill == "logits"
    from dualcross.train.data import stream
    batch = next(stream(setup.source, 2, 0, 0, 0))
    teacher = freeze_teacher(setup.teacher)
    out = setup.model.network(batch)
    with torch.no_grad():
        t = teacher(batch)
    want = F.binary_cross_entropy_with_logits(out.logits.float(), torch.sigmoid(t.logits.float()))
    assert torch.allclose(teacher_term(out, teacher, batch, "logits"), want)
    assert not torch.allclose(teacher_term(out, teacher, batch, "feature"), want)


@pytest.mark.parametrize("method", ["dualcross_dp_softmax", "dualcross_soft_label"])
def test_the_ablation_variants_train_a_step(smoke_world, smoke_teacher, tmp_path, method):
    from dualcross.config import load
    from dualcross.train.loop import train
    from dualcross.train.run import prepare
    params = load(smoke_world.params)
    setup, _ = prepare(params, method, smoke_teacher.shift, smoke_world.splits, smoke_world.cache, tmp_path / "run",
                       smoke_teacher.run_dir, seed=0)

    log = Recorder()
    result = train(setup, log, stop_after=1)
    assert result.steps == 1 and {"L_GT", "L_T", "L_dp", "L_D1", "L_D2"} <= set(log.rows[-1][1])
    assert all(math.isfinite(v) for v in log.rows[-1][1].values())


def test_a_method_without_fov_matching_trains_and_is_evaluated_without_it(smoke_world, smoke_teacher, tmp_path):
    from dualcross.config import load
    from dualcross.evaluate import _splits
    from dualcross.train.data import load_manifest
    from dualcross.train.run import prepare
    params = load(smoke_world.params)
    assert params.data.fov_match
    focal = {}
    for method in ("dualcross", "dualcross_no_fov", "dualcross_no_scale_fov"):
        setup, _ = prepare(params, method, "nuscenes2lyft", smoke_world.splits, smoke_world.cache,
                           tmp_path / method, smoke_teacher.run_dir, seed=0)
        focal[method] = setup.phases[0].target.opts.reference_focal
    assert focal["dualcross"] is not None and focal["dualcross_no_fov"] is None and focal["dualcross_no_scale_fov"] is None
    manifest = load_manifest(smoke_world.splits, "nuscenes2lyft")
    assert _splits(manifest, smoke_world.cache, params, "dualcross")["target_val"][3] is not None
    assert _splits(manifest, smoke_world.cache, params, "dualcross_no_fov")["target_val"][3] is None
    assert not get_method("dualcross_no_scale_fov").wide_aug and get_method("dualcross_no_fov").wide_aug
