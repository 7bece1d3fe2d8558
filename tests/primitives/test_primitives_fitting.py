"""Fitting a DMP from one demonstration: reproduction, generalisation, regularisation, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from primitives_synthetic import DT, lifted_motion, minimum_jerk

from lerobot_mila.primitives import DMPConfig, fit_dmp

F64 = torch.float64
DEMOS = {
    "reach, 25 samples": lifted_motion([0.30, 0.00, 0.40], [0.55, 0.10, 0.05], 25, lift=0.08),
    "place, 15 samples": lifted_motion([0.55, 0.10, 0.05], [0.60, -0.20, 0.15], 15, lift=0.12),
    "long reach, 60 samples": lifted_motion([0.20, 0.30, 0.30], [0.70, -0.20, 0.02], 60, lift=0.05),
}


def normalised_profile(traj: np.ndarray, start, goal) -> np.ndarray:
    return (traj - goal) / (start - goal)


@pytest.mark.parametrize("method", ["position", "forcing"])
@pytest.mark.parametrize("name", list(DEMOS))
def test_a_fitted_dmp_reproduces_its_demonstration(name, method):
    demo = DEMOS[name]
    _, report = fit_dmp(demo, DT, method=method)
    assert report.relative_rmse < 0.01, report
    if method == "position":  # the default: several times better, and on the end point
        assert report.relative_rmse < 0.004, report
        assert report.end_error < 5e-4, report


def test_noisy_demonstration_is_still_reproduced_within_one_percent():
    rng = np.random.default_rng(0)
    demo = DEMOS["reach, 25 samples"] + rng.normal(0.0, 1e-3, (25, 3))  # 1 mm sensor noise
    for method in ("position", "forcing"):
        _, report = fit_dmp(demo, DT, method=method)
        assert report.relative_rmse < 0.01, (method, report)


def test_new_starts_and_goals_end_at_the_goal_and_keep_the_demo_shape():
    demo = DEMOS["reach, 25 samples"]
    dmp, report = fit_dmp(demo, DT)
    times = torch.arange(demo.shape[0], dtype=F64) * DT
    tau = torch.tensor(report.duration, dtype=F64)
    profile_demo = normalised_profile(demo, demo[0], demo[-1])
    rng = np.random.default_rng(1)
    for _ in range(20):
        xi0 = demo[0] + rng.uniform(-0.2, 0.2, 3)
        g = demo[-1] + rng.uniform(-0.2, 0.2, 3)
        out = dmp.rollout(torch.tensor(xi0), torch.tensor(g), tau, times).numpy()
        assert np.linalg.norm(out[-1] - g) < 1e-3  # ends within 1 mm of the new goal
        profile = normalised_profile(out, xi0, g)
        for d in range(3):
            assert np.corrcoef(profile[:, d], profile_demo[:, d])[0, 1] > 0.99


def test_doubling_the_duration_gives_the_same_path_slower():
    demo = DEMOS["place, 15 samples"]
    dmp, report = fit_dmp(demo, DT)
    xi0, g = torch.tensor([0.5, 0.0, 0.1], dtype=F64), torch.tensor([0.7, -0.3, 0.2], dtype=F64)
    tau = torch.tensor(report.duration, dtype=F64)
    t = torch.linspace(0, float(tau), 50, dtype=F64)
    assert torch.allclose(dmp.rollout(xi0, g, tau, t), dmp.rollout(xi0, g, 2 * tau, 2 * t), atol=1e-12)
    # ...and the slower one is not the same trajectory in time: at t it lags behind.
    assert (dmp.rollout(xi0, g, tau, t) - dmp.rollout(xi0, g, 2 * tau, t)).abs().max() > 0.05


def push_demo(height_change: float) -> np.ndarray:
    rng = np.random.default_rng(2)
    demo = minimum_jerk([0.60, -0.20, 0.10], [0.75, -0.20, 0.10 + height_change], 20)
    demo[:, 2] += rng.normal(0.0, 5e-4, 20)  # 0.5 mm of wobble, comparable to the height change
    demo[0, 2], demo[-1, 2] = 0.10, 0.10 + height_change
    return demo


def lower_push_heights(dmp) -> torch.Tensor:
    """z of a rollout asked to push from 10 cm down to 5 cm height."""
    xi0, g = torch.tensor([0.6, -0.2, 0.10], dtype=F64), torch.tensor([0.75, -0.2, 0.05], dtype=F64)
    return dmp.rollout(xi0, g, torch.tensor(1.9, dtype=F64), torch.linspace(0, 2.5, 60, dtype=F64))[:, 2]


@pytest.mark.parametrize("method", ["position", "forcing"])
@pytest.mark.parametrize("height_change", [0.0, 3e-4, 2e-3])
def test_a_push_at_constant_height_does_not_blow_up(height_change, method):
    """g - xi0 ~ 0 in z: the forcing term carries no information there and must shrink to 0."""
    dmp, report = fit_dmp(push_demo(height_change), DT, method=method)
    assert torch.isfinite(dmp.weights).all()
    assert float(dmp.weights[2].abs().max()) < 1e3
    assert report.rmse < 1e-3
    z = lower_push_heights(dmp)
    # Moves to the new height with < 5 mm (10% of the 5 cm change) of overshoot either way.
    assert float(z.max()) <= 0.10 + 5e-3 and float(z.min()) >= 0.05 - 5e-3
    assert abs(float(z[-1]) - 0.05) < 1e-3


def test_without_the_regularisation_the_same_push_blows_up():
    dmp, _ = fit_dmp(push_demo(3e-4), DT, amplitude_eps=0.0)
    assert float(dmp.weights[2].abs().max()) > 1e4
    z = lower_push_heights(dmp)
    assert float(z.max() - z.min()) > 0.1  # a 5 cm height change swings over more than 10 cm


def test_more_basis_functions_fit_better():
    demo = DEMOS["long reach, 60 samples"]
    errors = [fit_dmp(demo, DT, DMPConfig(n_basis=h))[1].rmse for h in (5, 10, 20)]
    assert errors[0] > errors[1] > errors[2]


def test_bad_demonstrations_raise_value_errors_that_say_what_is_wrong():
    demo = DEMOS["place, 15 samples"]
    with pytest.raises(ValueError, match="15 samples but the DMP has n_basis=20"):
        fit_dmp(demo, DT, DMPConfig(n_basis=20))
    bad = demo.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite.*sample 4, dimension 1"):
        fit_dmp(bad, DT)
    with pytest.raises(ValueError, match=r"shape \(n_samples, dim\)"):
        fit_dmp(demo[:, 0], DT)
    with pytest.raises(ValueError, match="dt must be a finite time step > 0"):
        fit_dmp(demo, 0.0)
    with pytest.raises(ValueError, match="method must be one of"):
        fit_dmp(demo, DT, method="magic")
    with pytest.raises(ValueError, match="at least 5 samples to estimate accelerations"):
        fit_dmp(demo[:4], DT, DMPConfig(n_basis=3), method="forcing")


def straight_push_along_x() -> np.ndarray:
    """A push along x at constant y and height, with 0.5 mm of wobble in y and z."""
    rng = np.random.default_rng(2)
    demo = minimum_jerk([0.60, -0.20, 0.02], [0.75, -0.20, 0.02], 20)
    demo[1:-1, 1:] += rng.normal(0.0, 5e-4, (18, 2))
    return demo


def largest_distance_from_the_straight_line(dmp, xi0, g) -> float:
    path = dmp.rollout(xi0, g, torch.tensor(1.9, dtype=F64), torch.linspace(0, 3, 80, dtype=F64))
    direction = (g - xi0)[:2] / (g - xi0)[:2].norm()
    offset = path[:, :2] - xi0[:2]
    return float((offset[:, 0] * direction[1] - offset[:, 1] * direction[0]).abs().max())


def test_tied_horizontal_axes_keep_a_push_straight_in_a_new_direction():
    """Per-axis scaling gives y (which did not move in the demo) the unforced profile, so a
    diagonal push bends by centimetres; one profile shared by x and y keeps it on the line."""
    demo = straight_push_along_x()
    xi0, g = torch.tensor([0.5, 0.0, 0.02], dtype=F64), torch.tensor([0.6, 0.1, 0.02], dtype=F64)
    untied, untied_report = fit_dmp(demo, DT)
    tied, tied_report = fit_dmp(demo, DT, tied_dims=((0, 1),))
    assert torch.equal(tied.weights[0], tied.weights[1])
    assert tied_report.rmse < 1e-3 and abs(tied_report.rmse - untied_report.rmse) < 1e-4
    assert largest_distance_from_the_straight_line(untied, xi0, g) > 0.03
    assert largest_distance_from_the_straight_line(tied, xi0, g) < 1e-3
    with pytest.raises(ValueError, match="tied_dims must be disjoint groups"):
        fit_dmp(demo, DT, tied_dims=((0, 3),))
