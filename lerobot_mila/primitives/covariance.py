"""The covariance function Sigma_c(z) = Cov(xi | z) of a skill (DESIGN.md, method step 2).

A Gaussian mixture is fitted with scikit-learn on (z, xi), z the normalised time of each sample
(0 at the start of its demo, 1 at its end), from the extra demonstrations of the skill. Gaussian
mixture regression conditions it on z:

    h_k(z)     = pi_k N(z | mu_z,k, s_zz,k) / sum_j pi_j N(z | mu_z,j, s_zz,j)
    m_k(z)     = mu_x,k + s_xz,k (z - mu_z,k) / s_zz,k
    S_k        = S_xx,k - s_xz,k s_xz,k^T / s_zz,k
    mean(z)    = sum_k h_k m_k(z)
    Sigma(z)   = sum_k h_k (S_k + (m_k(z) - mean(z)) (m_k(z) - mean(z))^T)

(the law of total covariance, written with centred terms so float32 does not cancel). The
mixture is stored as tensors, so Sigma(z) is evaluated in torch, batched, from a saved state.

Positive-definiteness. Sigma(z) is symmetrised and its eigenvalues are floored at
`eig_floor` (default 1e-6, i.e. a standard deviation of 1 mm when positions are in metres):
the loss weights residuals by Sigma^-1, and a direction in which the demos happen not to vary
would otherwise get an unbounded weight. The precision Sigma^-1 comes from the same
eigendecomposition, so it is exactly the inverse of the floored Sigma.

z outside [0, 1] is clamped to it: a skill's variability is only known over its demos.

Accuracy and its limit. Each component models xi | z as linear in z with a constant covariance
over its share of time (about 1/K of the skill), so Sigma(z) is a local average of the demos'
covariance. Inside the skill the average is centred and its bias is second order; at the very
ends (z = 0, 1) it is one-sided, so where the variance changes fast at an end Sigma(0) and
Sigma(1) lean toward the interior value (by ~10-20% in tests/primitives for a variance that
changes by 60% over the first 1/8 of the skill). More components shrink the window.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from ._validation import as_demo


def _symmetric(matrix: torch.Tensor) -> torch.Tensor:
    # V diag(l) V^T is symmetric only up to rounding; averaging with the transpose makes it exact.
    return 0.5 * (matrix + matrix.transpose(-1, -2))


def _time_slices(scaled: np.ndarray, n_components: int, reg_covar: float):
    """Mixture parameters from K equal slices of (sorted) normalised time: the EM start."""
    slices = np.array_split(np.argsort(scaled[:, 0], kind="stable"), n_components)
    resp = np.zeros((scaled.shape[0], n_components))
    for k, idx in enumerate(slices):
        resp[idx, k] = 1.0
    return _weighted_moments(scaled, resp, reg_covar)


def _weighted_moments(data: np.ndarray, resp: np.ndarray, reg_covar: float):
    mass = resp.sum(axis=0) + 1e-12
    means = resp.T @ data / mass[:, None]
    covs = np.empty((resp.shape[1], data.shape[1], data.shape[1]))
    for k in range(resp.shape[1]):
        dev = data - means[k]
        covs[k] = (dev * resp[:, k : k + 1]).T @ dev / mass[k] + reg_covar * np.eye(data.shape[1])
    return mass / mass.sum(), means, covs


class SkillCovariance(nn.Module):
    """GMR covariance of one skill, or a stack of skills (parameters with leading shape S).

    Buffers: log_weights (*S, K), means (*S, K, 1 + D), covariances (*S, K, 1 + D, 1 + D), the
    first coordinate being normalised time.
    """

    def __init__(self, dim: int = 3, n_components: int = 8, skill_shape: tuple[int, ...] = (),
                 eig_floor: float = 1e-6):
        super().__init__()
        if not eig_floor > 0:
            raise ValueError(f"eig_floor must be > 0, got {eig_floor}")
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        self.eig_floor = float(eig_floor)
        k, d1 = n_components, dim + 1
        # Placeholder until fitted: one broad component per skill, unit covariance.
        self.register_buffer("log_weights", torch.full((*skill_shape, k), -math.log(k)))
        self.register_buffer("means", torch.zeros(*skill_shape, k, d1))
        self.register_buffer("covariances", torch.eye(d1).expand(*skill_shape, k, d1, d1).clone())

    @property
    def dim(self) -> int:
        return self.means.shape[-1] - 1

    @property
    def n_components(self) -> int:
        return self.means.shape[-2]

    @classmethod
    def from_demos(cls, demos, n_components: int = 8, eig_floor: float = 1e-6, reg_covar: float = 1e-6,
                   gating: str = "time", random_state: int = 0) -> "SkillCovariance":
        """Fit on a list of demos (T_k, D), each time-normalised to [0, 1] (z_j = j / (T_k - 1)).

        Columns are standardised before fitting (so `reg_covar`, added to the diagonal of every
        component covariance, is relative to each column's spread) and the mixture is mapped
        back to the original units.

        gating="time" (default): scikit-learn's GaussianMixture is fitted by EM to the time
        marginal p(z) (started from K equal time slices, component time spread floored at half
        a sampling step so no component collapses onto one sample time); the joint components
        over (z, xi) are then the responsibility-weighted moments of the data, i.e. the M-step
        of the joint mixture with responsibilities that depend on time only.
        gating="joint": scikit-learn's EM on (z, xi) itself, from the same time slices.

        Why "time" is the default: with 5-6 smooth demonstrations, the data are a few parallel
        curves, and the likelihood of the joint mixture grows without bound when a component
        hugs ONE curve, so joint EM drifts toward components that each follow part of one demo;
        their conditional covariance then measures the spread within a demo, not across demos.
        On the synthetic demos of tests/primitives joint EM misses the sample covariance by
        20-300%, time gating stays within a few percent. Time gating gives exactly what GMR is
        used for here: Cov(xi | z) across demonstrations.
        """
        from sklearn.mixture import GaussianMixture

        if gating not in ("time", "joint"):
            raise ValueError(f"gating must be 'time' or 'joint', got {gating!r}")
        if isinstance(demos, np.ndarray) and demos.ndim == 2:
            demos = [demos]
        demos = list(demos)
        if len(demos) < 2:
            raise ValueError(
                f"the covariance of a skill needs at least 2 demonstrations (5-6 recommended), got {len(demos)}"
            )
        dim = as_demo(demos[0], "covariance demo 0").shape[1]
        rows = []
        for i, demo in enumerate(demos):
            demo = as_demo(demo, f"covariance demo {i}", dim=dim)
            rows.append(np.column_stack([np.linspace(0.0, 1.0, demo.shape[0]), demo]))
        data = np.concatenate(rows)
        lengths = [r.shape[0] for r in rows]
        if gating == "joint":
            needed = n_components * (1 + (dim + 1) + (dim + 1) * (dim + 2) // 2)  # free parameters
        else:
            needed = n_components * (dim + 2)  # a full (1+D) covariance per time slice
        if data.shape[0] < needed:
            raise ValueError(
                f"{data.shape[0]} samples over {len(demos)} demos are too few for {n_components} "
                f"full-covariance components in {dim + 1} dimensions with gating={gating!r} "
                f"(at least {needed}); lower n_components or provide more or longer demonstrations"
            )
        if min(lengths) < n_components:
            raise ValueError(
                f"the shortest covariance demo has {min(lengths)} samples, fewer than n_components="
                f"{n_components} time slices; lower n_components"
            )
        centre = data.mean(axis=0)
        spread = data.std(axis=0)
        spread[spread <= 0] = 1.0
        scaled = (data - centre) / spread
        w0, m0, c0 = _time_slices(scaled, n_components, reg_covar)
        if gating == "joint":
            gmm = GaussianMixture(n_components=n_components, covariance_type="full", reg_covar=reg_covar,
                                  random_state=random_state, weights_init=w0, means_init=m0,
                                  precisions_init=np.linalg.inv(c0))
            gmm.fit(scaled)
            weights, means, covs = gmm.weights_, gmm.means_, gmm.covariances_
        else:
            step = 1.0 / (max(lengths) - 1) / spread[0]
            time_gmm = GaussianMixture(
                n_components=n_components, covariance_type="full",
                reg_covar=max(reg_covar, (0.5 * step) ** 2), random_state=random_state,
                weights_init=w0, means_init=m0[:, :1],
                precisions_init=1.0 / np.maximum(c0[:, :1, :1], (0.5 * step) ** 2),
            )
            time_gmm.fit(scaled[:, :1])
            resp = time_gmm.predict_proba(scaled[:, :1])
            weights, means, covs = _weighted_moments(scaled, resp, reg_covar)
        module = cls(dim=dim, n_components=n_components, eig_floor=eig_floor)
        module.log_weights.copy_(torch.from_numpy(np.log(np.maximum(weights, 1e-300))))
        module.means.copy_(torch.from_numpy(means * spread + centre))
        module.covariances.copy_(torch.from_numpy(covs * np.outer(spread, spread)))
        return module

    @classmethod
    def stack(cls, skills: list["SkillCovariance"]) -> "SkillCovariance":
        """One module with a leading skill dimension from per-skill modules of equal shape."""
        shapes = {(s.dim, s.n_components) for s in skills}
        if len(shapes) != 1:
            raise ValueError(f"cannot stack skill covariances of different (dim, n_components): {shapes}")
        dim, k = shapes.pop()
        module = cls(dim=dim, n_components=k, skill_shape=(len(skills),), eig_floor=skills[0].eig_floor)
        for name in ("log_weights", "means", "covariances"):
            getattr(module, name).copy_(torch.stack([getattr(s, name) for s in skills]))
        return module

    def _conditional(self, z: torch.Tensor):
        """Per-component responsibilities and conditional moments at z (..., T)."""
        dtype = z.dtype if z.is_floating_point() else torch.get_default_dtype()
        z = z.to(dtype).clamp(0.0, 1.0).unsqueeze(-1)  # (..., T, 1) against (*S, 1, K)
        log_w = self.log_weights.to(dtype).unsqueeze(-2)
        mu = self.means.to(dtype).unsqueeze(-3)  # (*S, 1, K, 1+D)
        cov = self.covariances.to(dtype).unsqueeze(-4)  # (*S, 1, K, 1+D, 1+D)
        mu_z, mu_x = mu[..., 0], mu[..., 1:]
        s_zz, s_xz, s_xx = cov[..., 0, 0], cov[..., 1:, 0], cov[..., 1:, 1:]
        log_resp = log_w - 0.5 * ((z - mu_z) ** 2 / s_zz + torch.log(2 * math.pi * s_zz))
        resp = torch.softmax(log_resp, dim=-1)  # (..., T, K)
        m_k = mu_x + s_xz * ((z - mu_z) / s_zz).unsqueeze(-1)  # (..., T, K, D)
        s_k = s_xx - s_xz.unsqueeze(-1) * s_xz.unsqueeze(-2) / s_zz[..., None, None]
        return resp, m_k, s_k

    def mean_and_covariance(self, z: torch.Tensor, floor: bool = True):
        """GMR mean (..., T, D) and covariance (..., T, D, D) at normalised times z (..., T).

        With floor=True the covariance is symmetric with eigenvalues >= eig_floor.
        """
        resp, m_k, s_k = self._conditional(torch.as_tensor(z))
        mean = (resp.unsqueeze(-1) * m_k).sum(-2)
        dev = m_k - mean.unsqueeze(-2)
        spread = s_k + dev.unsqueeze(-1) * dev.unsqueeze(-2)
        cov = _symmetric((resp[..., None, None] * spread).sum(-3))
        if floor:
            vals, vecs = torch.linalg.eigh(cov)
            cov = _symmetric((vecs * vals.clamp_min(self.eig_floor).unsqueeze(-2)) @ vecs.transpose(-1, -2))
        return mean, cov

    def covariance(self, z: torch.Tensor) -> torch.Tensor:
        return self.mean_and_covariance(z)[1]

    def precision(self, z: torch.Tensor) -> torch.Tensor:
        """Sigma(z)^-1 (..., T, D, D) of the floored covariance, from one eigendecomposition."""
        _, cov = self.mean_and_covariance(z, floor=False)
        vals, vecs = torch.linalg.eigh(cov)
        return _symmetric((vecs / vals.clamp_min(self.eig_floor).unsqueeze(-2)) @ vecs.transpose(-1, -2))

    def precision_table(self, n_grid: int = 101, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """Sigma^-1 on a uniform grid of normalised time: (*S, n_grid, D, D)."""
        if n_grid < 2:
            raise ValueError(f"n_grid must be >= 2, got {n_grid}")
        grid = torch.linspace(0.0, 1.0, n_grid, dtype=dtype, device=self.means.device)
        grid = grid.expand(*self.means.shape[:-2], n_grid)
        return self.precision(grid)

    @staticmethod
    def interpolate_table(table: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Piecewise-linear interpolation of a (*S, n, D, D) table at z (..., T), leading shape
        broadcasting with S; differentiable in z. Each value is a convex combination of two
        SPD matrices, hence SPD itself."""
        n, d = table.shape[-3], table.shape[-1]
        skills = table.shape[:-3]
        x = z.clamp(0.0, 1.0) * (n - 1)
        knot = torch.floor(x.detach()).clamp(0, n - 2)
        w = (x - knot)[..., None, None].to(table.dtype)
        index = knot.long()
        if skills:
            index = index + (torch.arange(math.prod(skills), device=z.device) * n).view(*skills, 1)
        lead = torch.broadcast_shapes(skills, z.shape[:-1])
        flat = table.reshape(-1, d * d)
        index = index.expand(*lead, z.shape[-1]).reshape(-1)
        lo = flat.index_select(0, index).view(*lead, z.shape[-1], d, d)
        hi = flat.index_select(0, index + 1).view(*lead, z.shape[-1], d, d)
        return lo + w * (hi - lo)

    def forward(self, z: torch.Tensor):
        return self.mean_and_covariance(z)
