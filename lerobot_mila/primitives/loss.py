"""MiLa's covariance-weighted trajectory loss (DESIGN.md's Eq. 6):

    L = 1/T sum_c sum_{0 <= t <= tau_c} gamma_c (k(t_c + t) - k_c(t))^T Sigma_c(t)^-1 (k(t_c + t) - k_c(t)),
    t_c = tau_1 + ... + tau_{c-1},

k the unsegmented demo trajectory, k_c the rollout of skill c with its predicted (xi0, g, tau).

Differentiable time indexing. The demo is sampled on a fixed grid t_j = j dt. Each skill is
evaluated at its local times u_jc = t_j - t_c (the DMP accepts any real time, so k_c(u) is
differentiable in tau through u / tau_c and through t_c), and the hard indicator
[0 <= u_jc <= tau_c] is replaced by a window of two sigmoids,

    w_jc = sigmoid(u_jc / kappa) * sigmoid((tau_c - u_jc) / kappa),

with a temperature kappa (default dt / 2): samples well inside a skill weigh 1, a sample at a
boundary is shared half and half between the two skills, and moving a boundary changes the
loss continuously, so durations get gradients from which skill explains which sample, not only
from the shape of each rollout.

Ends. The first skill has no lower window (t_j >= 0 always) and, by default (hold_last=True),
the last skill has no upper window: after its duration it holds its goal (the DMP converges to
g), and demo samples past sum(tau) are compared with it. Without that, Eq. 6 read literally
would let a network shrink every tau to leave demo samples out of the sum.

Sigma_c(t)^-1 is evaluated at the normalised time z = u_jc / tau_c clamped to [0, 1], by linear
interpolation of a table of the exact GMR precision on `precision_grid` points (default 201):
one eigendecomposition per grid point per call instead of one per sample, a weight that is
SPD everywhere (convex combinations of SPD matrices) and differentiable in z, so the loss's
gradient w.r.t. tau is its true gradient, weighting included. The interpolation differs from
the exact precision by less than 1% at the default grid (tests/primitives).
`identity_covariance=True` replaces Sigma by the identity (the MiLa-NoWeight ablation).

Log-determinant (`log_det=True`). Where the durations are learned, Eq. 6 alone rewards moving
demo samples into the stretches where Sigma is wide: the push runs at a height every demo
agrees on (Sigma_z of a few mm), the carry of the place at heights that vary by centimetres, so
stretching reach and place over the whole demo and pushing the tight skills past its end lowers
Eq. 6 without fitting anything (lerobot-train drove every tau to its bound on the test data).
The Gaussian negative log-likelihood adds log det Sigma_c(z) per sample, the price of a wide
window; it is offset by D log(eig_floor), the smallest value it can take, so the loss stays >= 0
and is 0 for a perfect fit where Sigma is at its floor.
"""

from __future__ import annotations

import math

import torch

from ._validation import check_durations, check_finite, check_last_dim
from .repertoire import SkillRepertoire


def skill_windows(local_time: torch.Tensor, tau: torch.Tensor, temperature: float,
                  hold_last: bool = True) -> torch.Tensor:
    """Soft membership w (B, C, T) of demo samples in skills, local_time (B, C, T), tau (B, C)."""
    lower = torch.sigmoid(local_time / temperature)
    upper = torch.sigmoid((tau.unsqueeze(-1) - local_time) / temperature)
    ones = torch.ones_like(lower[:, :1])
    lower = torch.cat([ones, lower[:, 1:]], dim=1)
    if hold_last:
        upper = torch.cat([upper[:, :-1], ones], dim=1)
    return lower * upper


def covariance_weighted_loss(repertoire: SkillRepertoire, xi0: torch.Tensor, g: torch.Tensor, tau: torch.Tensor,
                             demo: torch.Tensor, mask: torch.Tensor | None = None, *, dt: float | None = None,
                             temperature: float | None = None, identity_covariance: bool = False,
                             hold_last: bool = True, precision_grid: int = 201, log_det: bool = False,
                             reduction: str = "mean") -> torch.Tensor:
    """Eq. 6 for a batch.

    xi0, g: (B, C, D) predicted starts and goals; tau: (B, C) predicted durations (s);
    demo: (B, T, D) demo trajectories sampled every dt (default: the repertoire's dt);
    mask: (B, T) bool, True on valid (non-padded) samples; T in 1/T is each demo's valid length.
    reduction: "mean" over the batch, "sum", or "none" for the (B,) per-demo losses.
    """
    if reduction not in ("mean", "sum", "none"):
        raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")
    dt = repertoire.dt if dt is None else float(dt)
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    temperature = 0.5 * dt if temperature is None else float(temperature)
    if not temperature > 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    n_skills, dim = repertoire.n_skills, repertoire.dim
    if demo.ndim != 3:
        raise ValueError(f"demo must have shape (B, T, {dim}), got {tuple(demo.shape)}")
    check_last_dim(demo, dim, "demo")
    batch, n_t = demo.shape[:2]
    if tau.shape != (batch, n_skills):
        raise ValueError(f"tau must have shape (B={batch}, C={n_skills}), got {tuple(tau.shape)}")
    for name, value in (("xi0", xi0), ("g", g)):
        if value.shape != (batch, n_skills, dim):
            raise ValueError(f"{name} must have shape (B={batch}, C={n_skills}, D={dim}), got {tuple(value.shape)}")
    check_durations(tau)
    if mask is None:
        mask = torch.ones(batch, n_t, dtype=torch.bool, device=demo.device)
    elif mask.shape != (batch, n_t):
        raise ValueError(f"mask must have shape (B={batch}, T={n_t}), got {tuple(mask.shape)}")
    valid = mask.to(demo.dtype)
    # Padded samples may hold anything; keep them finite so 0 * value stays 0.
    demo = torch.where(mask.unsqueeze(-1), demo, torch.zeros((), dtype=demo.dtype, device=demo.device))
    check_finite(demo, "demo (valid samples)")

    times = torch.arange(n_t, dtype=tau.dtype, device=tau.device) * dt
    starts = torch.cumsum(tau, dim=-1) - tau
    local = times - starts.unsqueeze(-1)  # (B, C, T)
    rollout = repertoire.rollout(xi0, g, tau, local)  # (B, C, T, D)
    residual = demo.unsqueeze(1) - rollout
    if identity_covariance:
        weighted = (residual ** 2).sum(-1)
    else:
        table = repertoire.covariance.precision_table(precision_grid, dtype=residual.dtype)
        precision = repertoire.covariance.interpolate_table(table, local / tau.unsqueeze(-1))
        weighted = (residual.unsqueeze(-2) @ precision @ residual.unsqueeze(-1)).squeeze(-1).squeeze(-1)
        if log_det:
            # log det Sigma - D log(floor) = -(log det Sigma^-1 + D log(floor)) >= 0.
            floor = float(repertoire.covariance.eig_floor)
            weighted = weighted - torch.logdet(precision) - dim * math.log(floor)
    window = skill_windows(local, tau, temperature, hold_last)
    gamma = repertoire.loss_weight.to(residual.dtype)[:, None]
    per_sample = (gamma * window * weighted).sum(dim=1)  # (B, T)
    per_demo = (per_sample * valid).sum(-1) / valid.sum(-1).clamp_min(1.0)
    if reduction == "none":
        return per_demo
    return per_demo.mean() if reduction == "mean" else per_demo.sum()
