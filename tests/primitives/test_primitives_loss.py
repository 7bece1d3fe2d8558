"""The covariance-weighted trajectory loss (Eq. 6) on unsegmented demos."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from primitives_synthetic import DT

from lerobot_mila.primitives import SkillRepertoire, covariance_weighted_loss

F64 = torch.float64


def chained_parameters(repertoire: SkillRepertoire, batch: int, seed: int):
    gen = torch.Generator().manual_seed(seed)
    n_skills = repertoire.n_skills  # reach, place, approach, push
    goal = repertoire.demo_goal.double() + 0.03 * torch.randn(batch, n_skills, 3, generator=gen, dtype=F64)
    start = torch.cat([repertoire.demo_start.double()[:1].expand(batch, 1, 3), goal[:, :-1]], dim=1)
    # Durations off the 10 Hz grid, so no demo sample falls exactly on a skill boundary.
    jitter = 0.1 * torch.rand(batch, n_skills, generator=gen, dtype=F64)
    tau = torch.tensor([[2.43, 2.17, 1.31, 1.88]], dtype=F64).expand(batch, n_skills) + jitter
    return start, goal, tau


def unsegmented_demo(repertoire, start, goal, tau, extra_steps: int = 5):
    """The concatenated rollout itself, sampled at 10 Hz, with a few samples held at the end."""
    n = int(float(tau.sum(-1).max()) / DT) + 1 + extra_steps
    out = repertoire.rollout_concatenated(start, goal, tau, n_steps=n)
    return out.positions.detach()


def eq6_by_hand(repertoire, start, goal, tau, demo):
    """DESIGN.md's Eq. 6 with hard indicators, sample by sample."""
    losses = []
    for b in range(demo.shape[0]):
        starts = torch.cumsum(tau[b], 0) - tau[b]
        total = 0.0
        for j in range(demo.shape[1]):
            t = j * DT
            for c in range(repertoire.n_skills):
                u = t - float(starts[c])
                if 0 <= u <= float(tau[b, c]):
                    at_u = torch.full((repertoire.n_skills, 1), u, dtype=F64)
                    k_c = repertoire.rollout(start[b], goal[b], tau[b], at_u)[c, 0]
                    r = demo[b, j] - k_c
                    prec = repertoire.precision(at_u / float(tau[b, c]))[c, 0]
                    total += float(repertoire.loss_weight[c]) * float(r @ prec.double() @ r)
        losses.append(total / demo.shape[1])
    return torch.tensor(losses, dtype=F64)


def test_loss_is_eq6_with_hard_windows(repertoire):
    start, goal, tau = chained_parameters(repertoire, 2, 0)
    demo = unsegmented_demo(repertoire, start, goal, tau, extra_steps=0)
    noisy = demo + 0.01 * torch.randn(demo.shape, generator=torch.Generator().manual_seed(0), dtype=F64)
    ours = covariance_weighted_loss(repertoire, start, goal, tau, noisy, temperature=1e-5, hold_last=False,
                                    precision_grid=2001, reduction="none")
    expected = eq6_by_hand(repertoire, start, goal, tau, noisy)
    assert torch.allclose(ours, expected, rtol=2e-3), (ours, expected)


def test_interpolated_precision_is_within_one_percent_of_the_exact_gmr_precision(repertoire):
    z = torch.rand(repertoire.n_skills, 200, dtype=F64)
    exact = repertoire.precision(z).double()
    table = repertoire.covariance.precision_table(201)
    interpolated = repertoire.covariance.interpolate_table(table, z)
    rel = torch.linalg.matrix_norm(interpolated - exact) / torch.linalg.matrix_norm(exact)
    assert float(rel.max()) < 0.01
    assert float(torch.linalg.eigvalsh(interpolated).min()) > 0


def test_loss_vanishes_at_the_true_parameters_and_grows_away_from_them(repertoire):
    start, goal, tau = chained_parameters(repertoire, 3, 1)
    demo = unsegmented_demo(repertoire, start, goal, tau)
    plain = covariance_weighted_loss(repertoire, start, goal, tau, demo, identity_covariance=True)
    weighted = covariance_weighted_loss(repertoire, start, goal, tau, demo)
    # < (1 mm)^2 per sample: what is left comes from the soft windows, which near a boundary
    # compare a sample with both neighbouring skills.
    assert float(plain) < 1e-6
    shifted = covariance_weighted_loss(repertoire, start, goal, tau * 1.1, demo)
    assert float(weighted) < 0.01 * float(shifted)
    moved = covariance_weighted_loss(repertoire, start, goal + 0.02, tau, demo)
    assert float(weighted) < 0.01 * float(moved)


def test_gradcheck_of_the_loss_float64(repertoire):
    start, goal, tau = chained_parameters(repertoire, 1, 2)
    demo = unsegmented_demo(repertoire, start, goal, tau)[:, ::3]  # a 3.3 Hz demo keeps it small
    demo = demo + 0.005 * torch.randn(demo.shape, generator=torch.Generator().manual_seed(1), dtype=F64)
    inputs = tuple(x.clone().requires_grad_() for x in (start, goal, tau))
    for identity in (False, True):
        def f(xi0, g, tau_):
            return covariance_weighted_loss(repertoire, xi0, g, tau_, demo, dt=3 * DT, identity_covariance=identity)

        assert torch.autograd.gradcheck(f, inputs, eps=1e-6, atol=1e-5, rtol=1e-4)


def test_durations_are_recovered_by_gradient_descent_without_segmentation(repertoire):
    start, goal, tau_true = chained_parameters(repertoire, 2, 3)
    demo = unsegmented_demo(repertoire, start, goal, tau_true).float()
    off_by = torch.tensor([[1.25, 0.8, 0.85, 1.2], [0.8, 1.2, 1.15, 0.85]], dtype=F64)  # +-15-25% wrong
    log_tau = torch.log(tau_true * off_by).float().requires_grad_()
    optimiser = torch.optim.Adam([log_tau], lr=0.03)
    for _ in range(150):
        optimiser.zero_grad()
        loss = covariance_weighted_loss(repertoire, start.float(), goal.float(), log_tau.exp(), demo)
        loss.backward()
        optimiser.step()
    error = (log_tau.exp().detach().double() - tau_true).abs()
    assert float(error.max()) < 0.05, (log_tau.exp(), tau_true)


def test_padded_samples_do_not_count(repertoire):
    start, goal, tau = chained_parameters(repertoire, 2, 4)
    demo = unsegmented_demo(repertoire, start, goal, tau)
    demo = demo + 0.01 * torch.randn(demo.shape, generator=torch.Generator().manual_seed(2), dtype=F64)
    reference = covariance_weighted_loss(repertoire, start, goal, tau, demo, reduction="none")
    padded = torch.cat([demo, torch.full((2, 7, 3), float("nan"), dtype=F64)], dim=1)
    mask = torch.ones(2, padded.shape[1], dtype=torch.bool)
    mask[:, demo.shape[1]:] = False
    got = covariance_weighted_loss(repertoire, start, goal, tau, padded, mask, reduction="none")
    assert torch.allclose(got, reference)


def test_collapsed_durations_cannot_hide_demo_samples(repertoire):
    start, goal, tau = chained_parameters(repertoire, 1, 5)
    demo = unsegmented_demo(repertoire, start, goal, tau)
    demo = demo + 0.005 * torch.randn(demo.shape, generator=torch.Generator().manual_seed(3), dtype=F64)
    # The degenerate prediction: every skill stays at the demo's first point for 50 ms.
    still = demo[:, :1].expand(1, repertoire.n_skills, 3)
    short = torch.full_like(tau, 0.05)
    for identity in (False, True):
        kwargs = dict(identity_covariance=identity)
        assert covariance_weighted_loss(repertoire, still, still, short, demo, **kwargs) > \
            10 * covariance_weighted_loss(repertoire, start, goal, tau, demo, **kwargs)
        # Eq. 6 read literally (no hold of the last goal) would prefer it to the truth.
        literal = dict(hold_last=False, **kwargs)
        assert covariance_weighted_loss(repertoire, still, still, short, demo, **literal) < \
            covariance_weighted_loss(repertoire, start, goal, tau, demo, **literal)


def test_no_weight_ablation_is_the_plain_squared_error(repertoire):
    start, goal, tau = chained_parameters(repertoire, 2, 6)
    demo = unsegmented_demo(repertoire, start, goal, tau)
    noisy = demo + 0.01 * torch.randn(demo.shape, generator=torch.Generator().manual_seed(4), dtype=F64)
    got = covariance_weighted_loss(repertoire, start, goal, tau, noisy, identity_covariance=True,
                                   temperature=1e-6, reduction="none")
    out = repertoire.rollout_concatenated(start, goal, tau, n_steps=noisy.shape[1])
    # With hard windows and the last goal held, every sample is compared with exactly one skill.
    expected = ((noisy - out.positions) ** 2).sum(-1).mean(-1)
    assert torch.allclose(got, expected, rtol=1e-6)


def test_bad_loss_inputs_raise_value_errors(repertoire):
    start, goal, tau = chained_parameters(repertoire, 2, 7)
    demo = torch.zeros(2, 30, 3, dtype=F64)
    with pytest.raises(ValueError, match=r"tau must have shape \(B=2, C=4\)"):
        covariance_weighted_loss(repertoire, start, goal, tau[:, :2], demo)
    with pytest.raises(ValueError, match="xi0 must have shape"):
        covariance_weighted_loss(repertoire, start[:1], goal, tau, demo)
    with pytest.raises(ValueError, match="demo must end with the trajectory dimension 3"):
        covariance_weighted_loss(repertoire, start, goal, tau, demo[..., :2])
    with pytest.raises(ValueError, match="mask must have shape"):
        covariance_weighted_loss(repertoire, start, goal, tau, demo, torch.ones(2, 29, dtype=torch.bool))
    with pytest.raises(ValueError, match="durations"):
        covariance_weighted_loss(repertoire, start, goal, tau * 0, demo)
    with pytest.raises(ValueError, match="non-finite"):
        covariance_weighted_loss(repertoire, start, goal, tau, demo * np.nan)


def test_log_det_adds_the_price_of_each_window_and_stays_non_negative(repertoire):
    start, goal, tau = chained_parameters(repertoire, 1, 8)
    demo = unsegmented_demo(repertoire, start, goal, tau, extra_steps=0)  # a perfect fit: Eq. 6 is 0
    kwargs = dict(temperature=1e-5, hold_last=False, precision_grid=2001)
    plain = covariance_weighted_loss(repertoire, start, goal, tau, demo, **kwargs)
    nll = covariance_weighted_loss(repertoire, start, goal, tau, demo, log_det=True, **kwargs)
    assert float(plain) < 1e-6
    # By hand: per sample, log det Sigma_c(z) - D log(floor) of the skill whose window holds it.
    starts = torch.cumsum(tau[0], 0) - tau[0]
    floor = repertoire.covariance.eig_floor
    total = 0.0
    for j in range(demo.shape[1]):
        for c in range(repertoire.n_skills):
            u = j * DT - float(starts[c])
            if 0 <= u <= float(tau[0, c]):
                z = torch.full((repertoire.n_skills, 1), u / float(tau[0, c]), dtype=F64)
                total += float(-torch.logdet(repertoire.precision(z)[c, 0].double())) - 3 * np.log(floor)
    expected = total / demo.shape[1]
    assert expected > 0
    assert float(nll) == pytest.approx(expected, rel=2e-3)
    # With the identity (MiLa-NoWeight) there is no Sigma, so nothing is added.
    identity = dict(identity_covariance=True, **kwargs)
    assert float(covariance_weighted_loss(repertoire, start, goal, tau, demo + 0.01, log_det=True, **identity)) == \
        pytest.approx(float(covariance_weighted_loss(repertoire, start, goal, tau, demo + 0.01, **identity)))
