"""The lift-splat network: shapes per role and encoder, heads, the teacher's LiDAR depth, gradients,
local weight files, channels_last and the geometry cache. Tiny sizes: 64x176 images, 50x50 grid."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import torchvision

from dualcross.config import GridConfig
from dualcross.data.batch import Batch
from dualcross.geometry import camera_rotation, transform_matrix
from dualcross.model.bev_decoder import BevDecoder
from dualcross.model.encoders import SmallTrunk
from dualcross.model.factory import ROLES, build_network
from dualcross.model.network import LiftSplatNet, count_parameters
from dualcross.model.spec import ModelConfig

FINAL_DIM = (64, 176)
GRID = GridConfig(xbound=(-25.0, 25.0, 1.0), ybound=(-25.0, 25.0, 1.0), zbound=(-10.0, 10.0, 20.0),
                  dbound=(4.0, 24.0, 2.0), stride=8)
DEPTH_BINS, FH, FW = 10, 8, 22
CFG = ModelConfig(encoder="small", encoder_weights="", stochastic_depth=0.0, neck_channels=64,
                  context_channels=16, bev_decoder="lean", pooling="sum", heads="joint",
                  discriminator_hidden=32)
NATIVE_K = np.array([[1266.0, 0.0, 816.0], [0.0, 1266.0, 491.0], [0.0, 0.0, 1.0]])


def make_batch(batch: int = 1, cams: int = 2, classes: int = 2, seed: int = 0) -> Batch:
    """A 1600x900 rig (front, front-left, ... cameras) resized by 176/1600 and bottom-cropped."""
    height, width = FINAL_DIM
    scale = width / 1600.0
    post_rot = np.diag([scale, scale, 1.0])
    post_tran = np.array([0.5 * scale - 0.5, 0.5 * scale - 0.5 - (900 * scale - height), 0.0])
    yaws = [0.0, 55.0, -55.0, 180.0, 110.0, -110.0][:cams]
    ego_T_cam = np.stack([transform_matrix((1.0, 0.0, 1.5), camera_rotation(np.deg2rad(y))) for y in yaws])

    def per_camera(a: np.ndarray, per_cam: bool = False) -> torch.Tensor:
        t = torch.tensor(a, dtype=torch.float32)
        t = t if per_cam else t.expand(cams, *t.shape)                       # (N, ...)
        return t.expand(batch, *t.shape).clone()                             # (B, N, ...)

    gen = torch.Generator().manual_seed(seed)
    depth_gt = torch.rand(batch, cams, DEPTH_BINS, FH, FW, generator=gen)
    depth_gt = depth_gt / depth_gt.sum(dim=2, keepdim=True)
    nx = int((GRID.xbound[1] - GRID.xbound[0]) / GRID.xbound[2])
    return Batch(images=torch.randn(batch, cams, 3, height, width, generator=gen),
                 intrinsics=per_camera(NATIVE_K), ego_T_cam=per_camera(ego_T_cam, per_cam=True),
                 post_rot=per_camera(post_rot), post_tran=per_camera(post_tran),
                 depth_gt=depth_gt, depth_valid=torch.ones(batch, cams, FH, FW, dtype=torch.bool),
                 bev=torch.zeros(batch, classes, nx, nx), bev_valid=torch.ones(batch, classes, dtype=torch.bool),
                 domain=torch.zeros(batch, dtype=torch.int64),
                 lidar_paint=torch.randn(batch, cams, 3, height, width, generator=gen),
                 tokens=[f"s{i}" for i in range(batch)])


def build(role: str = "student", classes: int = 2, seed: int = 0, **changes) -> LiftSplatNet:
    torch.manual_seed(seed)
    return build_network(dataclasses.replace(CFG, **changes), GRID, FINAL_DIM, classes, role).eval()


@pytest.mark.parametrize("encoder", ["small", "efficientnet_b0"])
@pytest.mark.parametrize("role", sorted(ROLES))
def test_output_shapes_per_role_and_encoder(role: str, encoder: str):
    batch = make_batch(batch=2, cams=2)
    with torch.no_grad():
        out = build(role, encoder=encoder)(batch)
    assert out.logits.shape == (2, 2, 50, 50)
    assert out.bev_feature.shape == (2, 64, 25, 25)                # lean decoder: 64 channels
    assert out.image_feature.shape == (4, 64, FH, FW)
    if role == "lidar_teacher":
        assert out.depth_logits is None
    else:
        assert out.depth_logits.shape == (2, 2, DEPTH_BINS, FH, FW)
    assert torch.isfinite(out.logits).all()


def test_paper_decoder_and_resnet50_encoder_shapes():
    batch = make_batch(batch=1, cams=1)
    with torch.no_grad():
        out = build(encoder="resnet50", bev_decoder="resnet18", neck_channels=32)(batch)
    assert out.logits.shape == (1, 2, 50, 50) and out.bev_feature.shape == (1, 256, 25, 25)
    assert out.image_feature.shape == (1, 32, FH, FW)


def test_resnet18_decoder_has_torchvision_resnet18_layers():
    """Same parameter count as LSS's BevEncode trunk: resnet18 bn1 + layer1-3 and a 64-channel conv1."""
    tv = torchvision.models.resnet18(weights=None)
    expected = 64 * 64 * 49 + sum(count_parameters(m) for m in (tv.bn1, tv.layer1, tv.layer2, tv.layer3))
    decoder = BevDecoder(64, 1, "resnet18")
    got = sum(count_parameters(m) for m in (decoder.stem, decoder.layer1, decoder.layer2, decoder.layer3))
    assert got == expected
    with pytest.raises(ValueError, match="known"):
        BevDecoder(64, 1, "resnet34")


def test_per_class_members_are_independent_networks():
    batch = make_batch(cams=2, classes=3)
    joint, per_class = build(classes=3), build(classes=3, heads="per_class")
    assert len(joint.members) == 1 and len(per_class.members) == 3
    assert count_parameters(per_class) > 2 * count_parameters(joint)
    with torch.no_grad():
        out = per_class(batch)
        assert out.members == 3 and out.logits.shape == (1, 3, 50, 50)
        assert out.bev_feature.shape == (1, 3 * 64, 25, 25)
        assert out.image_feature.shape == (2, 3 * 64, FH, FW)
        assert out.depth_logits.shape == (1, 2, 3 * DEPTH_BINS, FH, FW)
        assert [d.shape for d in out.member_depth_logits()] == [(1, 2, DEPTH_BINS, FH, FW)] * 3
        per_class.members[1].decoder.up2[-1].bias.add_(1.0)         # only class 1's network changes
        changed = per_class(batch).logits
    assert torch.equal(changed[:, [0, 2]], out.logits[:, [0, 2]])
    assert torch.allclose(changed[:, 1], out.logits[:, 1] + 1.0, atol=1e-5)


def test_teacher_lifts_with_lidar_depth_and_has_no_depth_head():
    teacher = build("lidar_teacher")
    assert teacher.members[0].encoder.head.out_channels == CFG.context_channels
    batch = make_batch(cams=2)
    with torch.no_grad():
        out = teacher(batch).logits
        shifted = dataclasses.replace(batch, depth_gt=batch.depth_gt.roll(3, dims=2))
        assert not torch.allclose(teacher(shifted).logits, out)
        # Without LiDAR points (depth_gt all zero) nothing is lifted: every BEV cell is empty.
        features, _, _ = teacher.members[0].camera_features(
            dataclasses.replace(batch, depth_gt=torch.zeros_like(batch.depth_gt)))
    assert not features.any()


def test_student_lift_is_the_outer_product_with_a_depth_distribution():
    student = build()
    batch = make_batch(cams=2)
    member = student.members[0]
    with torch.no_grad():
        features, depth_logits, _ = member.camera_features(batch)            # (B, N, D, fH, fW, C)
        _, context, _ = member.encoder(batch.images.flatten(0, 1))           # (B*N, C, fH, fW)
    context = context.permute(0, 2, 3, 1).unflatten(0, (1, 2))               # (B, N, fH, fW, C)
    assert features.shape == (1, 2, DEPTH_BINS, FH, FW, CFG.context_channels)
    # Depth sums to one over the bins, so summing the lifted features over depth gives the context.
    assert torch.allclose(features.sum(dim=2), context, atol=1e-5)
    probability = depth_logits.softmax(dim=2)[..., None]                     # (B, N, D, fH, fW, 1)
    assert torch.allclose(features, probability * context[:, :, None], atol=1e-6)


def test_gradients_reach_the_encoder_from_every_output():
    student = build().train()
    out = student(make_batch(batch=2, cams=2))
    encoder = student.members[0].encoder
    out.logits.sum().backward(retain_graph=True)
    first_conv = encoder.stage8[0][0].weight                             # the stem conv
    assert first_conv.grad is not None and first_conv.grad.abs().sum() > 0
    # The depth rows of the head learn through the lift (softmax), before any depth loss.
    assert encoder.head.weight.grad[:DEPTH_BINS].abs().sum() > 0
    student.zero_grad()
    out.image_feature.mean().backward()
    assert first_conv.grad.abs().sum() > 0 and student.members[0].decoder.up2[-1].weight.grad is None


@pytest.mark.parametrize("encoder", ["small", "efficientnet_b0"])
def test_encoder_weights_load_from_a_local_file(tmp_path, encoder: str):
    torch.manual_seed(123)
    source = SmallTrunk() if encoder == "small" else torchvision.models.efficientnet_b0(weights=None)
    path = tmp_path / f"{encoder}.pth"
    torch.save(source.state_dict(), path)
    images = torch.randn(2, 3, *FINAL_DIM)
    trunks = [build(encoder=encoder, encoder_weights=str(path), seed=seed).members[0].encoder
              for seed in (1, 2)]
    source.eval()
    with torch.no_grad():
        expected = source(images)[0] if encoder == "small" else source.features[:4](images)
        for trunk in trunks:
            assert torch.equal(trunk.stage8(images), expected)              # the stride-8 feature
        # The input-fusion trunk keeps the RGB filters and starts with zero LiDAR-paint filters.
        fusion = build("input_fusion", encoder=encoder, encoder_weights=str(path)).members[0].encoder
        painted = torch.cat([images, torch.randn_like(images)], dim=1)
        assert torch.allclose(fusion.stage8(painted), expected, atol=1e-5)


def test_missing_or_mismatched_weights_file_names_the_file(tmp_path):
    missing = tmp_path / "nowhere" / "efficientnet_b0.pth"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        build(encoder="efficientnet_b0", encoder_weights=str(missing))
    wrong = tmp_path / "small.pth"
    torch.save(SmallTrunk().state_dict(), wrong)
    with pytest.raises(ValueError, match=f"{wrong}.*does not match the efficientnet_b0"):
        build(encoder="efficientnet_b0", encoder_weights=str(wrong))


def test_channels_last_gives_the_same_outputs():
    batch = make_batch(batch=1, cams=2)
    net = build(encoder="efficientnet_b0")
    with torch.no_grad():
        reference = net(batch)
        fast = net.to(memory_format=torch.channels_last)(batch)
    assert torch.allclose(fast.logits, reference.logits, atol=1e-4, rtol=1e-4)
    assert torch.allclose(fast.depth_logits, reference.depth_logits, atol=1e-4, rtol=1e-4)


def test_geometry_cache_hits_only_on_equal_calibration():
    batch = make_batch(cams=2)
    net = build_network(CFG, GRID, FINAL_DIM, 2, "student", cache_geometry=True).eval()
    first = net.pool_index(batch)
    assert net.pool_index(dataclasses.replace(batch, images=batch.images + 1)) is first
    moved = dataclasses.replace(batch, post_tran=batch.post_tran + torch.tensor([4.0, 0.0, 0.0]))
    second = net.pool_index(moved)
    assert second is not first and not torch.equal(second.cell, first.cell)
    # An index made under inference_mode cannot be saved for backward: training recomputes it.
    with torch.inference_mode():
        inference_index = net.pool_index(batch)
    assert net.pool_index(batch) is not inference_index
    net.train()(batch).logits.sum().backward()
    uncached = build_network(CFG, GRID, FINAL_DIM, 2, "student")
    uncached.load_state_dict(net.state_dict())
    with torch.no_grad():
        assert torch.equal(uncached.eval()(moved).logits, net.eval()(moved).logits)


def test_forward_is_deterministic_and_factory_rejects_unknown_roles():
    net, batch = build(), make_batch()
    with torch.no_grad():
        assert torch.equal(net(batch).logits, net(batch).logits)
    with pytest.raises(ValueError, match="'teacher'.*input_fusion.*lidar_teacher.*student"):
        build_network(CFG, GRID, FINAL_DIM, 1, "teacher")
    with pytest.raises(ValueError, match="stride"):
        build_network(CFG, dataclasses.replace(GRID, stride=16), FINAL_DIM, 1, "student")


def test_model_config_validation_names_the_keys():
    bad = dataclasses.replace(CFG, neck_channels=0, stochastic_depth=0.2)
    problems = bad.validate("model")
    assert any(p.startswith("model.neck_channels: must be > 0") for p in problems)
    assert any(p.startswith("model.stochastic_depth:") for p in problems)
    assert CFG.validate("model") == []


@pytest.mark.parametrize("role", ["student", "lidar_teacher", "input_fusion"])
def test_batchnorm_fusion_keeps_the_outputs(role):
    """Evaluation folds every BatchNorm into its convolution: no BatchNorm is left and the
    eval-mode outputs agree with the unfused network to float rounding."""
    from dualcross.model.fuse import count_batchnorms, fuse_batchnorm
    net = build(role)
    for module in net.modules():                      # non-trivial statistics and affine terms
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
            module.weight.data.uniform_(0.5, 1.5)
            module.bias.data.uniform_(-0.2, 0.2)
    net.eval()
    fused = fuse_batchnorm(net)
    assert count_batchnorms(net) > 0 and count_batchnorms(fused) == 0
    assert net.training is False and any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())  # a copy
    batch = make_batch()
    if role == "input_fusion":
        batch.lidar_paint = torch.zeros_like(batch.images)
    with torch.no_grad():
        a, b = net(batch), fused(batch)
    assert torch.allclose(a.logits, b.logits, atol=1e-4, rtol=1e-4)
    assert torch.allclose(a.bev_feature, b.bev_feature, atol=1e-4, rtol=1e-4)
