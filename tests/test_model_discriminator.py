"""Gradient reversal (sign and scale) and the domain discriminator's shapes."""
from __future__ import annotations

import pytest
import torch

from dualcross.model.discriminator import DomainDiscriminator, GradientReversal


@pytest.mark.parametrize("coefficient", [1.0, 0.3])
def test_gradient_reversal_is_identity_forward_and_scaled_negation_backward(coefficient: float):
    grl = GradientReversal(coefficient)
    x = torch.randn(3, 4, generator=torch.Generator().manual_seed(0), requires_grad=True)
    weights = torch.arange(12.0).view(3, 4)
    y = grl(x)
    assert torch.equal(y, x)
    (y * weights).sum().backward()
    torch.testing.assert_close(x.grad, -coefficient * weights)


def test_gradient_reversal_coefficient_follows_a_schedule():
    grl = GradientReversal()
    x = torch.ones(2, requires_grad=True)
    grads = []
    for coefficient in (0.0, 0.5, 2.0):
        grl.coefficient = coefficient       # what a schedule does before each step
        x.grad = None
        grl(x).sum().backward()
        grads.append(x.grad[0].item())
    assert grads == [0.0, -0.5, -2.0]


def test_discriminator_gives_one_logit_per_sample():
    torch.manual_seed(0)
    disc = DomainDiscriminator(in_channels=8, hidden=16)
    features = torch.randn(5, 8, 7, 9, requires_grad=True)
    logits = disc(features)
    assert logits.shape == (5,)
    logits.sum().backward()
    assert features.grad.abs().sum() > 0
    # Global average pooling first: the logit depends on the spatial mean only.
    shuffled = features.detach().flatten(2)[..., torch.randperm(63)].view(5, 8, 7, 9)
    torch.testing.assert_close(disc(shuffled), logits.detach())
    with pytest.raises(AssertionError):
        disc(torch.randn(5, 4, 7, 9))


def test_reversed_gradient_reaches_the_encoder_through_the_discriminator():
    torch.manual_seed(1)
    disc = DomainDiscriminator(in_channels=3, hidden=4)
    features = torch.randn(2, 3, 5, 5, requires_grad=True)
    plain = torch.autograd.grad(disc(features).sum(), features)[0]
    reversed_ = torch.autograd.grad(disc(GradientReversal(0.3)(features)).sum(), features)[0]
    torch.testing.assert_close(reversed_, -0.3 * plain)
