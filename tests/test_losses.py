"""The loss terms against hand-computed values and their masking."""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from dualcross.losses import bev_bce, depth_ce, domain_bce, feature_l2


def test_depth_ce_equals_hand_computed_value():
    # One camera, one valid 1x1 cell, D = 3: logits (0, 1, 2), GT (0.5, 0.5, 0).
    logits = torch.tensor([0.0, 1.0, 2.0]).view(1, 1, 3, 1, 1)
    gt = torch.tensor([0.5, 0.5, 0.0]).view(1, 1, 3, 1, 1)
    log_z = math.log(1 + math.e + math.e ** 2)
    expected = -(0.5 * (0.0 - log_z) + 0.5 * (1.0 - log_z))
    loss = depth_ce(logits, gt, torch.ones(1, 1, 1, 1, dtype=torch.bool))
    assert math.isclose(loss.item(), expected, rel_tol=1e-6)


def test_depth_ce_one_hot_gives_minus_log_p_and_averages_valid_cells():
    generator = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 3, 5, 2, 4, generator=generator)                 # (B, N, D, fH, fW)
    bins = torch.randint(0, 5, (2, 3, 2, 4), generator=generator)
    gt = F.one_hot(bins, 5).permute(0, 1, 4, 2, 3).float()                    # (B, N, D, fH, fW)
    valid = torch.rand(2, 3, 2, 4, generator=generator) > 0.5
    log_p = F.log_softmax(logits, dim=2).gather(2, bins.unsqueeze(2)).squeeze(2)   # (B, N, fH, fW)
    expected = -log_p[valid].mean()
    torch.testing.assert_close(depth_ce(logits, gt, valid), expected)
    # The flattened (B*N, D, fH, fW) layout gives the same number.
    torch.testing.assert_close(depth_ce(logits.flatten(0, 1), gt.flatten(0, 1), valid.flatten(0, 1)),
                               expected)


def test_depth_ce_invalid_cells_do_not_contribute():
    generator = torch.Generator().manual_seed(1)
    logits = torch.randn(1, 2, 4, 3, 3, generator=generator, requires_grad=True)
    gt = torch.softmax(torch.randn(1, 2, 4, 3, 3, generator=generator), dim=2)
    valid = torch.zeros(1, 2, 3, 3, dtype=torch.bool)
    valid[0, 1, 2, 0] = valid[0, 0, 0, 1] = True
    loss = depth_ce(logits, gt, valid)
    loss.backward()
    changed = logits.detach().clone()
    changed[~valid.unsqueeze(2).expand_as(changed)] = 50.0        # wild logits in invalid cells
    torch.testing.assert_close(depth_ce(changed, gt, valid), loss.detach())
    grad_per_cell = logits.grad.abs().sum(dim=2)                                  # (B, N, fH, fW)
    assert (grad_per_cell[~valid] == 0).all() and (grad_per_cell[valid] > 0).all()


def test_depth_ce_with_nothing_valid_is_zero_with_grad():
    logits = torch.randn(1, 1, 4, 2, 2, requires_grad=True)
    loss = depth_ce(logits, torch.zeros(1, 1, 4, 2, 2), torch.zeros(1, 1, 2, 2, dtype=torch.bool))
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert (logits.grad == 0).all()


def test_depth_ce_is_finite_for_extreme_logits():
    logits = torch.tensor([200.0, -200.0, 0.0]).view(1, 1, 3, 1, 1)
    gt = torch.tensor([0.0, 1.0, 0.0]).view(1, 1, 3, 1, 1)
    loss = depth_ce(logits, gt, torch.ones(1, 1, 1, 1, dtype=torch.bool))
    # log(softmax) would be log(0) = -inf here; log_softmax gives the exact 400.
    assert math.isclose(loss.item(), 400.0, rel_tol=1e-6)


def test_bev_bce_pos_weight_and_valid_pairs():
    # Logit 0 everywhere: a positive pixel costs pos_weight * log 2, a negative one log 2.
    logits = torch.zeros(2, 2, 3, 3, requires_grad=True)
    target = torch.zeros(2, 2, 3, 3)
    target[0, 0] = 1.0
    valid = torch.tensor([[True, False], [False, False]])
    loss = bev_bce(logits, target, valid, pos_weight=2.13)
    assert math.isclose(loss.item(), 2.13 * math.log(2), rel_tol=1e-6)
    valid = torch.tensor([[True, False], [True, False]])
    loss = bev_bce(logits, target, valid, pos_weight=2.13)
    assert math.isclose(loss.item(), (2.13 + 1.0) / 2 * math.log(2), rel_tol=1e-6)
    loss.backward()
    assert (logits.grad[:, 1] == 0).all() and (logits.grad[:, 0] != 0).all()


def test_bev_bce_matches_torch_on_all_valid():
    generator = torch.Generator().manual_seed(2)
    logits = torch.randn(2, 3, 4, 5, generator=generator)
    target = (torch.rand(2, 3, 4, 5, generator=generator) > 0.7).float()
    expected = F.binary_cross_entropy_with_logits(logits, target, pos_weight=torch.tensor(2.13))
    torch.testing.assert_close(bev_bce(logits, target, torch.ones(2, 3, dtype=torch.bool), 2.13), expected)


def test_bev_bce_with_nothing_valid_is_zero_with_grad():
    logits = torch.randn(1, 2, 3, 3, requires_grad=True)
    loss = bev_bce(logits, torch.ones(1, 2, 3, 3), torch.zeros(1, 2, dtype=torch.bool), 2.13)
    assert loss.item() == 0.0 and loss.requires_grad
    loss.backward()
    assert (logits.grad == 0).all()


def test_feature_l2_is_mse_and_teacher_gets_no_gradient():
    student = torch.tensor([[1.0, 2.0], [3.0, 4.0]], requires_grad=True)
    teacher = torch.tensor([[1.0, 0.0], [3.0, 1.0]], requires_grad=True)
    loss = feature_l2(student, teacher)
    assert math.isclose(loss.item(), (4.0 + 9.0) / 4)
    loss.backward()
    assert teacher.grad is None
    torch.testing.assert_close(student.grad, torch.tensor([[0.0, 1.0], [0.0, 1.5]]))


def test_domain_bce_labels_source_0_target_1():
    logits = torch.tensor([0.0, 0.0])
    assert math.isclose(domain_bce(logits, 0).item(), math.log(2), rel_tol=1e-6)
    confident_target = torch.tensor([20.0, 20.0])
    assert domain_bce(confident_target, 1).item() < 1e-6
    assert domain_bce(confident_target, 0).item() > 19.0
    mixed = domain_bce(torch.tensor([-20.0, 20.0]), torch.tensor([0, 1]))
    assert mixed.item() < 1e-6


def test_bev_bce_per_class_pos_weight_matches_torch():
    generator = torch.Generator().manual_seed(3)
    logits = torch.randn(2, 3, 4, 5, generator=generator)
    target = (torch.rand(2, 3, 4, 5, generator=generator) > 0.7).float()
    weights = [5.0, 2.13, 1.0]
    expected = F.binary_cross_entropy_with_logits(
        logits, target, pos_weight=torch.tensor(weights).view(3, 1, 1))
    got = bev_bce(logits, target, torch.ones(2, 3, dtype=torch.bool), weights)
    torch.testing.assert_close(got, expected)
    # class by class, it is the scalar-weight loss of that class
    for k, w in enumerate(weights):
        one = bev_bce(logits[:, k:k + 1], target[:, k:k + 1], torch.ones(2, 1, dtype=torch.bool), w)
        torch.testing.assert_close(one, F.binary_cross_entropy_with_logits(
            logits[:, k], target[:, k], pos_weight=torch.tensor(w)))
