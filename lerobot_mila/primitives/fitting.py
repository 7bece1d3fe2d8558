"""Fitting a DMP's weights W from ONE demonstration.

The demo is a sequence of positions (N, D) sampled every dt seconds; its first sample is the
start xi0, its last the goal g, and tau = (N - 1) dt. Two estimators, both least squares with
the same regularisation:

* "position" (default). The rollout is linear in W (see dmp.py: X = g + (xi0 - g)(h - Psi W)),
  so W is fitted to the demo's positions directly: minimise
      sum_j |(xi0 - g) (h(z_j) - Psi(z_j) W) - (y_j - g)|^2.
  No derivative of the demo is needed, and the criterion is the reproduction error itself.
  The last sample (the goal, where the next skill takes over) gets an extra weight of
  `end_weight` times the number of samples, so that a rollout to a new, farther goal still
  arrives there at t = tau: the end error scales with |g - xi0|, so it is pinned (0.4 mm ->
  0.03 mm on a 44 cm reach) while the RMSE barely moves (+2%).
* "forcing" (the classic DMP regression). Velocities and accelerations of the demo are
  estimated with a Savitzky-Golay filter (a local cubic fit over `derivative_window` samples,
  robust to sampling noise, unlike repeated finite differences), the forcing target
      r_j = X''_j + Kv X'_j - Kp (g - X_j)       (normalised time, X' = tau y', X'' = tau^2 y'')
  is formed, and s (g - xi0) f_W(s) is regressed on it.

Regularisation where g - xi0 is near zero. There the forcing term carries no information (it
is multiplied by g - xi0) and dividing the demo by g - xi0 would blow noise up. Both
estimators are therefore written in metres, not in units of g - xi0, and use a ridge penalty
whose strength is an amplitude `amplitude_eps` (default 3 mm, a few times the wobble of a
demonstration that is meant to keep a coordinate constant):

    minimise |a G w - r|^2 + amplitude_eps^2 * (trace(G^T G) / H) * |w|^2

with a = g - xi0 (forcing) or xi0 - g (position). In units of the motion this is a ridge of
relative strength (amplitude_eps / |g - xi0|)^2: negligible for a 30 cm reach (1e-4), mild for
3 cm (1e-2), dominant for a 1 mm height change, and W = 0 exactly when g == xi0. W shrinks
smoothly to 0 (the plain spring-damper) instead of switching at a threshold. Measured on a
push whose height changes by 0.3 mm under 0.5 mm of wobble: unregularised, |W| reaches 1e5
and a rollout to a 5 cm lower height swings over 20 cm; with the default, |W| < 150 and the
rollout stays between the two heights (tests/primitives/test_primitives_fitting.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.signal import savgol_filter

from ._validation import as_demo, check_dt
from .dmp import DMP, DMPBasis, DMPConfig, cubic_lookup, hermite_coefficients

FIT_METHODS = ("position", "forcing")


@dataclass(frozen=True)
class FitReport:
    """How well a fitted DMP reproduces its demonstration (rolled out at the demo's times)."""

    method: str
    start: np.ndarray
    goal: np.ndarray
    duration: float
    rmse: float
    """Root mean squared Euclidean error over the demo's samples (same units as the demo)."""
    rmse_per_dim: np.ndarray
    amplitude: float
    """Largest distance of the demo from its start (the motion's amplitude)."""
    relative_rmse: float
    """rmse / amplitude."""
    max_error: float
    end_error: float
    """Distance between the rollout at t = tau and the goal."""
    shrunk_dims: tuple[int, ...]
    """Dimensions with |g - xi0| < 10 amplitude_eps, where the ridge visibly shrinks W."""


def _design_position(basis: DMPBasis, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    psi, _ = cubic_lookup(hermite_coefficients(basis.response, basis.response_rate, basis.dz), z, basis.dz)
    free, _ = cubic_lookup(hermite_coefficients(basis.free[:, None], basis.free_rate[:, None], basis.dz), z, basis.dz)
    return psi, free[:, 0]


def _derivatives(demo: np.ndarray, dt: float, window: int) -> tuple[np.ndarray, np.ndarray]:
    n = demo.shape[0]
    window = min(window, n if n % 2 == 1 else n - 1)
    if window < 5:
        raise ValueError(
            f"the 'forcing' fit needs at least 5 samples to estimate accelerations, the demo has {n}"
        )
    kwargs = dict(window_length=window, polyorder=3, delta=dt, axis=0, mode="interp")
    return savgol_filter(demo, deriv=1, **kwargs), savgol_filter(demo, deriv=2, **kwargs)


def _ridge_solve(design: torch.Tensor, amplitude: torch.Tensor, target: torch.Tensor,
                 amplitude_eps: float, sample_weight: torch.Tensor | None = None,
                 tied_dims: tuple[tuple[int, ...], ...] = ()) -> torch.Tensor:
    """Per dimension d: argmin_w sum_j c_j (a_d G_j w - r_jd)^2 + eps^2 (tr(G^T C G)/H) |w|^2.
    Each group in `tied_dims` shares one w, fitted to the sum of its dimensions' criteria.

    design G (N, H); amplitude a (D,); target r (N, D); sample weights c (N,). Returns W (D, H).
    """
    if sample_weight is not None:
        root = sample_weight.sqrt()
        design, target = design * root[:, None], target * root[:, None]
    design = design.expand(target.shape[1], *design.shape)
    n_basis = design.shape[-1]
    gram = design.transpose(-1, -2) @ design  # (D, H, H)
    scale = torch.diagonal(gram, dim1=-2, dim2=-1).sum(-1) / n_basis  # (D,)
    # A tiny absolute term keeps the system solvable when amplitude_eps = 0 and g == xi0.
    ridge = (amplitude_eps ** 2 + 1e-12) * scale
    eye = torch.eye(n_basis, dtype=design.dtype)
    lhs = amplitude[:, None, None] ** 2 * gram + ridge[:, None, None] * eye
    rhs = amplitude[:, None] * (design.transpose(-1, -2) @ target.T.unsqueeze(-1)).squeeze(-1)
    for group in tied_dims:
        # Summed normal equations: the dimensions of the group share one profile, weighted by
        # their amplitudes, so the one that actually moves decides its shape. The design is the
        # same for every dimension, so are the ridges: the sum keeps one of them.
        index = list(group)
        lhs[index] = lhs[index].sum(0) - (len(index) - 1) * ridge[index].mean() * eye
        rhs[index] = rhs[index].sum(0)
    return torch.linalg.solve(lhs, rhs)


def fit_dmp(demo, dt: float, config: DMPConfig = DMPConfig(), *, method: str = "position",
            amplitude_eps: float = 3e-3, end_weight: float = 1.0, derivative_window: int = 7,
            basis: DMPBasis | None = None, tied_dims=()) -> tuple[DMP, FitReport]:
    """Fit a DMP to one demonstration (N, D) sampled every dt seconds.

    Returns the DMP (weights (D, H), float64) and a FitReport with its reproduction errors.
    The start, goal and duration of the demo are in the report (they are what the DMP is
    rolled out with to reproduce it). `tied_dims`, e.g. ((0, 1),), gives the dimensions of each
    group one shared profile P, so X = g + (xi0 - g) P keeps those coordinates on the straight
    line from xi0 to g whatever its direction (a push fitted going along x still goes straight
    when the new goal lies along y); untied, each axis keeps the demo's own timing and a path
    that was straight in the demo bends when the direction changes.
    """
    if method not in FIT_METHODS:
        raise ValueError(f"method must be one of {FIT_METHODS}, got {method!r}")
    if not end_weight >= 0:
        raise ValueError(f"end_weight must be >= 0, got {end_weight}")
    if not amplitude_eps >= 0:
        raise ValueError(f"amplitude_eps must be >= 0, got {amplitude_eps}")
    dt = check_dt(dt)
    demo = as_demo(demo)
    n, dim = demo.shape
    tied_dims = check_tied_dims(tied_dims, dim)
    if n < config.n_basis:
        raise ValueError(
            f"demo has {n} samples but the DMP has n_basis={config.n_basis} basis functions per "
            f"dimension, so W is underdetermined; use n_basis <= {n} or a longer demonstration"
        )
    basis = basis if basis is not None and basis.config == config else DMPBasis(config)
    y = torch.from_numpy(demo)
    start, goal = y[0], y[-1]
    tau = (n - 1) * dt
    z = torch.arange(n, dtype=torch.float64) / (n - 1)

    if method == "position":
        psi, free = _design_position(basis, z)
        amplitude = start - goal
        target = amplitude[None, :] * free[:, None] - (y - goal)
        sample_weight = torch.ones(n, dtype=torch.float64)
        sample_weight[-1] += end_weight * n
        weights = _ridge_solve(psi, amplitude, target, amplitude_eps, sample_weight, tied_dims)
    else:
        vel, acc = (torch.from_numpy(a) for a in _derivatives(demo, dt, derivative_window))
        kp, kv = config.kp, config.kv
        target = (tau ** 2) * acc + kv * tau * vel - kp * (goal - y)
        s = basis.phase(z)
        design = s[:, None] * basis.normalised_basis(s)
        weights = _ridge_solve(design, goal - start, target, amplitude_eps, tied_dims=tied_dims)

    dmp = DMP.from_weights(weights, config).double()
    report = evaluate_fit(dmp, demo, dt, method=method, amplitude_eps=amplitude_eps)
    return dmp, report


def check_tied_dims(tied_dims, dim: int) -> tuple[tuple[int, ...], ...]:
    groups = tuple(tuple(int(d) for d in group) for group in tied_dims)
    flat = [d for group in groups for d in group]
    if any(not 0 <= d < dim for d in flat) or len(set(flat)) != len(flat) or any(len(g) < 2 for g in groups):
        raise ValueError(f"tied_dims must be disjoint groups of >= 2 dimensions among 0..{dim - 1}, got {tied_dims}")
    return groups


def evaluate_fit(dmp: DMP, demo, dt: float, *, method: str = "", amplitude_eps: float = 3e-3) -> FitReport:
    """Roll the DMP out with the demo's own start, goal and duration and measure the error."""
    demo = as_demo(demo, dim=dmp.dim)
    dt = check_dt(dt)
    n = demo.shape[0]
    y = torch.from_numpy(demo)
    tau = torch.tensor((n - 1) * dt, dtype=torch.float64)
    times = torch.arange(n, dtype=torch.float64) * dt
    with torch.no_grad():
        rollout = dmp.rollout(y[0], y[-1], tau, times)
    err = (rollout - y).numpy()
    rmse = float(np.sqrt((err ** 2).sum(axis=1).mean()))
    amplitude = float(np.linalg.norm(demo - demo[0], axis=1).max())
    shrunk = tuple(int(d) for d in np.flatnonzero(np.abs(demo[-1] - demo[0]) < 10 * amplitude_eps))
    return FitReport(
        method=method,
        start=demo[0].copy(),
        goal=demo[-1].copy(),
        duration=float(tau),
        rmse=rmse,
        rmse_per_dim=np.sqrt((err ** 2).mean(axis=0)),
        amplitude=amplitude,
        relative_rmse=rmse / amplitude if amplitude > 0 else 0.0,
        max_error=float(np.linalg.norm(err, axis=1).max()),
        end_error=float(np.linalg.norm(err[-1])),
        shrunk_dims=shrunk,
    )
