"""GMM/GMR covariance of a skill: accuracy against the sample covariance, SPD guarantees."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lerobot_mila.primitives import SkillCovariance

F64 = torch.float64
MIXING = np.array([[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.2, -0.3, 1.0]])  # correlated dimensions


def synthetic_demos(n_demos: int, n_samples: int, sigma, seed: int) -> list[np.ndarray]:
    """demo_k(z) = m(z) + diag(sigma(z)) A eps_k with eps_k ~ N(0, I): at every z the demos'
    covariance is diag(sigma(z)) A A^T diag(sigma(z)), a known variance profile."""
    rng = np.random.default_rng(seed)
    z = np.linspace(0.0, 1.0, n_samples)
    mean = np.stack([0.4 + 0.2 * z, -0.1 + 0.25 * z**2, 0.2 - 0.1 * np.sin(np.pi * z)], axis=1)
    return [mean + sigma(z) * (MIXING @ rng.standard_normal(3))[None, :] for _ in range(n_demos)]


def smooth_profile(z):
    # Standard deviations of 1-4.5 cm that change by up to 2.5x over the skill, flat at both ends.
    bump = 0.5 * (1 - np.cos(2 * np.pi * z))
    return np.stack([0.010 + 0.025 * z**2 * (3 - 2 * z), 0.030 - 0.015 * bump, 0.015 + 0.015 * bump], axis=1)


def steep_end_profile(z):
    # The variance changes fastest at the ends (by 60% over the first 1/8 of the skill).
    return np.stack([0.010 + 0.020 * z, 0.030 - 0.015 * z, 0.015 + 0.010 * np.sin(np.pi * z)], axis=1)


def relative_errors(model: SkillCovariance, demos) -> tuple[np.ndarray, np.ndarray]:
    stacked = np.stack(demos)  # (K, T, D), all demos of equal length
    z = np.linspace(0.0, 1.0, stacked.shape[1])
    sample = np.stack([np.cov(stacked[:, j].T, bias=True) for j in range(len(z))])
    _, gmr = model.mean_and_covariance(torch.tensor(z))
    gmr = gmr.numpy()
    return z, np.linalg.norm(gmr - sample, axis=(1, 2)) / np.linalg.norm(sample, axis=(1, 2))


@pytest.mark.parametrize("seed", range(4))
def test_gmr_covariance_matches_the_sample_covariance_within_10_percent(seed):
    demos = synthetic_demos(6, 30, smooth_profile, seed)
    model = SkillCovariance.from_demos(demos).double()
    _, errors = relative_errors(model, demos)
    assert errors.max() < 0.10, errors.round(3)


@pytest.mark.parametrize("seed", range(4))
def test_steep_variance_at_the_ends_is_matched_inside_and_biased_at_the_ends(seed):
    """Documented limit (covariance.py): at z = 0 and 1 Sigma is a one-sided average."""
    demos = synthetic_demos(6, 30, steep_end_profile, seed)
    model = SkillCovariance.from_demos(demos).double()
    z, errors = relative_errors(model, demos)
    inside = (z >= 0.05) & (z <= 0.95)
    assert errors[inside].max() < 0.10, errors.round(3)
    assert errors.max() < 0.30, errors.round(3)


def test_gmr_mean_follows_the_demos_mean():
    demos = synthetic_demos(6, 30, smooth_profile, 0)
    model = SkillCovariance.from_demos(demos).double()
    mean, _ = model.mean_and_covariance(torch.linspace(0, 1, 30, dtype=F64))
    spread = np.sqrt(np.stack([np.diag(np.cov(np.stack(demos)[:, j].T, bias=True)) for j in range(30)]))
    assert np.all(np.abs(mean.numpy() - np.stack(demos).mean(0)) < 0.1 * spread)


def test_covariance_is_always_symmetric_positive_definite_with_the_floor():
    rng = np.random.default_rng(3)
    # Degenerate demos: identical in y (no variance at all), nearly identical in z.
    base = np.linspace([0.3, 0.0, 0.2], [0.6, 0.1, 0.2], 25)
    demos = []
    for _ in range(5):
        d = base.copy()
        d[:, 0] += rng.normal(0, 0.01)
        d[:, 2] += rng.normal(0, 1e-5, 25)
        demos.append(d)
    floor = 1e-6
    for gating in ("time", "joint"):
        model = SkillCovariance.from_demos(demos, n_components=4, eig_floor=floor, gating=gating)
        z = torch.linspace(-0.5, 1.5, 41)  # outside [0, 1] is clamped
        cov = model.covariance(z)
        assert torch.equal(cov, cov.transpose(-1, -2))
        assert torch.linalg.eigvalsh(cov.double()).min() >= floor * (1 - 1e-4)
        precision = model.precision(z)
        eye = torch.eye(3).expand_as(cov)
        assert torch.allclose(precision.double() @ cov.double(), eye.double(), atol=1e-4)
        assert torch.allclose(cov[0], model.covariance(torch.tensor([0.0]))[0])


def test_batched_evaluation_over_skills_matches_single_skills():
    models = [SkillCovariance.from_demos(synthetic_demos(6, 30, smooth_profile, s), random_state=0) for s in range(3)]
    stacked = SkillCovariance.stack(models)
    z = torch.rand(4, 3, 7)
    mean, cov = stacked.mean_and_covariance(z)
    assert mean.shape == (4, 3, 7, 3) and cov.shape == (4, 3, 7, 3, 3)
    for c, model in enumerate(models):
        m_c, cov_c = model.mean_and_covariance(z[:, c])
        assert torch.allclose(mean[:, c], m_c, atol=1e-6) and torch.allclose(cov[:, c], cov_c, atol=1e-9)


def test_bad_covariance_demos_raise_value_errors():
    demos = synthetic_demos(6, 30, smooth_profile, 0)
    with pytest.raises(ValueError, match="at least 2 demonstrations"):
        SkillCovariance.from_demos(demos[:1])
    with pytest.raises(ValueError, match="covariance demo 2 has 2 dimensions, expected 3"):
        SkillCovariance.from_demos(demos[:2] + [demos[2][:, :2]])
    with pytest.raises(ValueError, match="too few"):
        SkillCovariance.from_demos([d[:8] for d in demos[:2]], n_components=8)
    bad = [d.copy() for d in demos]
    bad[3][5, 0] = np.inf
    with pytest.raises(ValueError, match="covariance demo 3 contains 1 non-finite"):
        SkillCovariance.from_demos(bad)
    with pytest.raises(ValueError, match="gating"):
        SkillCovariance.from_demos(demos, gating="nope")
    with pytest.raises(ValueError, match="eig_floor"):
        SkillCovariance(eig_floor=0.0)
