"""Batched, differentiable dynamical movement primitives in torch (paper's Eq. 1-3, DESIGN.md).

The formulation, exactly as in the paper:

    phase           tau * s'       = -alpha * s,                               s(0) = 1
    transformation  tau^2 * xi''   = Kp (g - xi) - tau Kv xi' + s (g - xi0) * f_W(s)
    forcing term    f_W(s)         = W phi(s) / sum_h phi_h(s),   phi_h(s) = exp(-w_h (s - c_h)^2)

Normalised time. With z = t / tau and X(z) = xi(tau z) every tau cancels:

    s = exp(-alpha z),        X'' = Kp (g - X) - Kv X' + s (g - xi0) f_W(s)

so a primitive started at rest depends on time only through t / tau: xi(t; tau) = X(t / tau).
Kp, Kv and alpha are therefore expressed in normalised-time units (defaults: s(1) = 0.01,
Kp = 400, Kv = 2 sqrt(Kp), critically damped, the unforced system is within 1e-7 of its goal
at z = 1).

Affine structure. Writing X = g + (xi0 - g) * P, the profile P of each dimension obeys

    P'' + Kv P' + Kp P = -s f_W(s),          P(0) = 1, P'(0) = 0,

which involves neither xi0, g nor tau, and is linear in W:

    P(z) = h(z) - sum_h W_h psi_h(z)

where h is the unforced response and psi_h the response to the input s * phi_h(s) / sum phi(s).
h and psi are tabulated once per configuration on a fine grid in z (exact discretisation of the
linear system for a forcing interpolated linearly on a grid 4 times finer than the knots, i.e.
second order in the grid step; ~1e-6 of the amplitude at the default 200 knots per unit z). A
rollout for any batch of (xi0, g, tau) is then a table lookup at z = t / tau (cubic Hermite
interpolation using the tabulated derivatives, C1 in z) and an affine map. Consequences:

  * the rollout is differentiable w.r.t. xi0, g, tau (and W): the gradient w.r.t. tau flows
    through z = t / tau continuously, never through a rounded number of steps;
  * doubling tau replays the same path at half the speed, exactly;
  * each dimension keeps the demonstration's shape up to a scale (g - xi0) and an offset; where
    g == xi0 the forcing term vanishes, as the formulation intends, and the primitive stays at g;
  * times beyond the table (z > z_max, default 3, where s = 1e-6) return the last tabulated
    state, which is the goal to within the integration error.

Closed-loop execution (`DMP.step`) solves the same transformation system over one control
step from the measured position and velocity (variation of constants around the tabulated
forced response, exact for any step length), so after a push the primitive re-converges to g.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from scipy.linalg import expm
from torch import nn

from ._validation import broadcast_or_raise, check_durations, check_finite, check_last_dim


@dataclass(frozen=True)
class DMPConfig:
    """Hyperparameters shared by all skills of a repertoire (normalised-time units)."""

    n_basis: int = 10
    """Gaussian basis functions per dimension, centred at equal steps of normalised time."""
    stiffness: float = 400.0
    """Kp."""
    damping: float | None = None
    """Kv; None means critically damped, 2 sqrt(Kp)."""
    phase_end: float = 0.01
    """Phase value at z = 1, which sets alpha = -ln(phase_end)."""
    basis_overlap: float = 0.5
    """Value of each basis function at the centre of the next one (sets the widths)."""
    grid_per_unit: int = 200
    """Tabulation knots per unit of normalised time (rollouts interpolate between them)."""
    substeps: int = 4
    """Integration steps per tabulation step when the tables are built."""
    z_max: float = 3.0
    """End of the tabulated range of normalised time."""

    def __post_init__(self):
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise ValueError(f"DMPConfig.n_basis must be an integer >= 2, got {self.n_basis}")
        if not self.stiffness > 0:
            raise ValueError(f"DMPConfig.stiffness (Kp) must be > 0, got {self.stiffness}")
        if self.damping is not None and not self.damping > 0:
            raise ValueError(f"DMPConfig.damping (Kv) must be > 0 or None, got {self.damping}")
        if not 0 < self.phase_end < 1:
            raise ValueError(f"DMPConfig.phase_end must be in (0, 1), got {self.phase_end}")
        if not 0 < self.basis_overlap < 1:
            raise ValueError(f"DMPConfig.basis_overlap must be in (0, 1), got {self.basis_overlap}")
        if int(self.grid_per_unit) != self.grid_per_unit or self.grid_per_unit < 10:
            raise ValueError(f"DMPConfig.grid_per_unit must be an integer >= 10, got {self.grid_per_unit}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"DMPConfig.substeps must be an integer >= 1, got {self.substeps}")
        if not self.z_max >= 1.5:
            raise ValueError(f"DMPConfig.z_max must be >= 1.5 (room to converge), got {self.z_max}")

    @property
    def kp(self) -> float:
        return float(self.stiffness)

    @property
    def kv(self) -> float:
        return float(self.damping) if self.damping is not None else 2.0 * math.sqrt(self.stiffness)

    @property
    def alpha(self) -> float:
        return -math.log(self.phase_end)

    def signature(self) -> torch.Tensor:
        """The numbers that define the tables, saved with the weights to catch a config mismatch."""
        return torch.tensor(
            [self.n_basis, self.kp, self.kv, self.alpha, self.basis_overlap, self.grid_per_unit, self.z_max,
             self.substeps],
            dtype=torch.float64,
        )

    def to_dict(self) -> dict:
        return asdict(self)


def _augmented_generator(kp: float, kv: float) -> np.ndarray:
    """Generator of (x, x', u, u') for x'' = -Kp x - Kv x' + u with u linear in time over a step.

    exp(M h)[:2, :2] propagates the state, [:2, 2] is the response to u = 1, [:2, 3] to u = r
    (r the time since the step began): the exact solution for a piecewise-linear input
    (first-order hold), so the only error left is that of interpolating the forcing linearly.
    """
    return np.array([[0.0, 1.0, 0.0, 0.0], [-kp, -kv, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])


class DMPBasis(nn.Module):
    """Everything a configuration determines: basis centres and widths, and the tabulated free
    response h(z) and basis responses psi_h(z) with their z-derivatives.

    The tables are recomputed from the config (deterministically) rather than saved; the config's
    signature is saved instead and checked when a state dict is loaded.
    """

    def __init__(self, config: DMPConfig = DMPConfig()):
        super().__init__()
        self.config = config
        n_basis, kp, kv, alpha = config.n_basis, config.kp, config.kv, config.alpha
        self.dz = 1.0 / config.grid_per_unit
        n_knots = int(round(config.z_max * config.grid_per_unit)) + 1

        # Centres equally spaced in normalised time, so each basis covers the same share of
        # the motion whatever alpha is.
        centres = np.exp(-alpha * np.linspace(0.0, 1.0, n_basis))
        widths = np.empty(n_basis)
        widths[:-1] = -math.log(config.basis_overlap) / np.diff(centres) ** 2
        widths[-1] = widths[-2]
        self.register_buffer("centres", torch.tensor(centres), persistent=False)
        self.register_buffer("widths", torch.tensor(widths), persistent=False)

        # Integrate on a grid `substeps` times finer than the knots: the forcing input, linear
        # between fine points, is the only approximation, so the error falls as substeps^-2.
        fine = config.substeps
        h = self.dz / fine
        s_fine = np.exp(-alpha * np.arange((n_knots - 1) * fine + 1) * h)
        inputs = s_fine[:, None] * _normalised_basis_np(s_fine, centres, widths)  # (n_fine, H)
        prop = expm(_augmented_generator(kp, kv) * h)
        transition, hold, slope = prop[:2, :2], prop[:2, 2:3], prop[:2, 3:4] / h

        # Fold the fine steps of each knot interval into one affine map (vectorised over the
        # intervals), so the sequential loop runs over knots only.
        powers = [np.eye(2)]
        for _ in range(fine):
            powers.append(transition @ powers[-1])
        knot_transition = powers[fine]
        lag = np.stack([powers[fine - 1 - j] for j in range(fine)])  # (fine, 2, 2)
        u0 = inputs[:-1].reshape(n_knots - 1, fine, n_basis)
        du = (inputs[1:] - inputs[:-1]).reshape(n_knots - 1, fine, n_basis)
        drive = (np.einsum("jab,b,kjh->kah", lag, hold[:, 0], u0)
                 + np.einsum("jab,b,kjh->kah", lag, slope[:, 0], du))  # (n_knots - 1, 2, H)

        free = np.zeros((n_knots, 2))
        free[0] = (1.0, 0.0)
        response = np.zeros((n_knots, 2, n_basis))
        for k in range(n_knots - 1):
            free[k + 1] = knot_transition @ free[k]
            response[k + 1] = knot_transition @ response[k] + drive[k]
        self.register_buffer("free", torch.tensor(free[:, 0]), persistent=False)
        self.register_buffer("free_rate", torch.tensor(free[:, 1]), persistent=False)
        self.register_buffer("response", torch.tensor(response[:, 0]), persistent=False)
        self.register_buffer("response_rate", torch.tensor(response[:, 1]), persistent=False)
        self.register_buffer("signature", config.signature())
        self.register_load_state_dict_post_hook(_check_signature)

    @property
    def n_knots(self) -> int:
        return self.free.shape[0]

    def phase(self, z: torch.Tensor) -> torch.Tensor:
        return torch.exp(-self.config.alpha * z)

    def normalised_basis(self, s: torch.Tensor) -> torch.Tensor:
        """phi_h(s) / sum phi(s), shape (..., H); a softmax of the log-bases, so it never
        divides by an underflowed sum."""
        centres = self.centres.to(s.dtype)
        widths = self.widths.to(s.dtype)
        return torch.softmax(-widths * (s.unsqueeze(-1) - centres) ** 2, dim=-1)

    def forcing(self, s: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """f_W(s), shape (..., D), for s (...) and weights (..., D, H) (broadcasting)."""
        return (weights @ self.normalised_basis(s).unsqueeze(-1)).squeeze(-1)

    def profile_coefficients(self, weights: torch.Tensor) -> torch.Tensor:
        """Piecewise-cubic coefficients (*S, n_knots - 1, 4D) of the profile P for weights (*S, D, H)."""
        dtype = weights.dtype
        w_t = weights.transpose(-1, -2)  # (*S, H, D)
        value = self.free.to(dtype)[:, None] - self.response.to(dtype) @ w_t
        rate = self.free_rate.to(dtype)[:, None] - self.response_rate.to(dtype) @ w_t
        return hermite_coefficients(value, rate, self.dz)

    def forced_coefficients(self, weights: torch.Tensor) -> torch.Tensor:
        """Piecewise-cubic coefficients (*S, n_knots - 1, 4D) of F_W = sum_h W_h psi_h."""
        dtype = weights.dtype
        w_t = weights.transpose(-1, -2)
        value = self.response.to(dtype) @ w_t
        rate = self.response_rate.to(dtype) @ w_t
        return hermite_coefficients(value, rate, self.dz)

    def transition(self, h: torch.Tensor) -> torch.Tensor:
        """exp(A h) of the free system (x, x') -> (x, x') after normalised time h (...): (..., 2, 2)."""
        m = torch.tensor(_augmented_generator(self.config.kp, self.config.kv)[:2, :2], dtype=h.dtype, device=h.device)
        return torch.linalg.matrix_exp(m * h[..., None, None])


def _normalised_basis_np(s: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    logits = -widths * (s[:, None] - centres) ** 2
    logits -= logits.max(axis=1, keepdims=True)
    phi = np.exp(logits)
    return phi / phi.sum(axis=1, keepdims=True)


def _check_signature(module: DMPBasis, incompatible_keys) -> None:
    # Compared at float32 precision: a checkpoint saved after .float() holds rounded values.
    expected = module.config.signature()
    if not torch.allclose(module.signature.detach().cpu().double(), expected, rtol=1e-6, atol=0.0):
        raise ValueError(
            "the loaded DMP was saved with a different DMPConfig "
            f"(saved [n_basis, Kp, Kv, alpha, overlap, grid, z_max, substeps] = {module.signature.tolist()}, "
            f"this module's = {expected.tolist()}); build the module with the saved config"
        )


def hermite_coefficients(values: torch.Tensor, rates: torch.Tensor, dz: float) -> torch.Tensor:
    """Per-interval cubic coefficients of the Hermite interpolant of knot values and d/dz.

    values, rates (*S, N, C) at knots k * dz -> (*S, N - 1, 4C): [a0 | a1 | a2 | a3] with
    value = a0 + a1 u + a2 u^2 + a3 u^3 on interval k, u = z / dz - k in [0, 1].
    """
    p0, p1 = values[..., :-1, :], values[..., 1:, :]
    m0, m1 = rates[..., :-1, :] * dz, rates[..., 1:, :] * dz
    rise = p1 - p0
    return torch.cat([p0, m0, 3 * rise - 2 * m0 - m1, m0 + m1 - 2 * rise], dim=-1)


def cubic_lookup(coefficients: torch.Tensor, z: torch.Tensor, dz: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Evaluate a piecewise cubic (from `hermite_coefficients`) and its d/dz at arbitrary z.

    coefficients (*S, N - 1, 4C); z (..., T), its leading shape broadcasting with S, clamped
    to the knot range. Returns value and d/dz, each (*L, T, C) with L = broadcast(S, ...).
    The Hermite interpolant is C1, so gradients w.r.t. z are continuous across knots.
    """
    n_int, four_c = coefficients.shape[-2], coefficients.shape[-1]
    c = four_c // 4
    skills = coefficients.shape[:-2]
    z = z.clamp(0.0, n_int * dz)
    knot = torch.floor(z.detach() / dz).clamp(0, n_int - 1)
    u = (z / dz - knot).unsqueeze(-1)
    lead = torch.broadcast_shapes(skills, z.shape[:-1])
    n_t = z.shape[-1]
    # One flat row lookup (index_select) instead of a gather on a broadcast table: the index
    # is (L, T), not (L, T, 4C).
    index = knot.long()
    if skills:
        n_s = math.prod(skills)
        offsets = (torch.arange(n_s, device=z.device) * n_int).view(*skills, 1)
        index = index + offsets
    rows = coefficients.reshape(-1, four_c).index_select(0, index.expand(*lead, n_t).reshape(-1))
    rows = rows.view(*lead, n_t, four_c)
    a0, a1, a2, a3 = rows.split(c, dim=-1)
    value = a0 + u * (a1 + u * (a2 + u * a3))
    rate = (a1 + u * (2 * a2 + 3 * u * a3)) / dz
    return value, rate


class DMP(nn.Module):
    """One primitive, or a stack of them (one per skill), with weights of shape (*S, D, H).

    Inputs broadcast against the skill shape S: with weights (C, D, H), xi0 and g of shape
    (B, C, D) and tau of shape (B, C) give C skills for each of B batch elements. `skill=`
    instead selects weights per element (e.g. a LongTensor (B,) of the skill each env is in).
    """

    def __init__(self, config: DMPConfig = DMPConfig(), dim: int = 3, skill_shape: tuple[int, ...] = (),
                 weights: torch.Tensor | None = None):
        super().__init__()
        self.basis = DMPBasis(config)
        shape = (*skill_shape, dim, config.n_basis)
        if weights is None:
            weights = torch.zeros(shape)
        elif tuple(weights.shape) != shape:
            raise ValueError(f"weights must have shape {shape}, got {tuple(weights.shape)}")
        self.register_buffer("weights", weights.clone())

    @classmethod
    def from_weights(cls, weights: torch.Tensor, config: DMPConfig = DMPConfig()) -> "DMP":
        if weights.ndim < 2 or weights.shape[-1] != config.n_basis:
            raise ValueError(
                f"weights must have shape (..., dim, n_basis={config.n_basis}), got {tuple(weights.shape)}"
            )
        return cls(config, dim=weights.shape[-2], skill_shape=tuple(weights.shape[:-2]), weights=weights)

    @property
    def config(self) -> DMPConfig:
        return self.basis.config

    @property
    def dim(self) -> int:
        return self.weights.shape[-2]

    def _weights(self, skill) -> torch.Tensor:
        if skill is None:
            return self.weights
        if self.weights.ndim < 3:
            raise ValueError("skill= needs a stack of primitives (weights of shape (C, D, H))")
        skill = torch.as_tensor(skill, device=self.weights.device)
        n_skills = self.weights.shape[0]
        if skill.dtype not in (torch.int32, torch.int64) or (skill < 0).any() or (skill >= n_skills).any():
            raise ValueError(f"skill must hold integer indices in [0, {n_skills}), got {skill.tolist()}")
        return self.weights[skill]

    def _prepare(self, xi0, g, tau):
        # The first floating tensor among the task parameters decides the dtype, so float64
        # inputs (gradcheck) get a float64 rollout from float32 weights.
        dtype = next((x.dtype for x in (xi0, g, tau) if torch.is_tensor(x) and x.is_floating_point()),
                     self.weights.dtype)
        xi0 = torch.as_tensor(xi0, dtype=dtype, device=self.weights.device)
        g = torch.as_tensor(g, dtype=dtype, device=self.weights.device)
        tau = torch.as_tensor(tau, dtype=dtype, device=self.weights.device)
        check_last_dim(xi0, self.dim, "xi0 (start)")
        check_last_dim(g, self.dim, "g (goal)")
        check_finite(xi0, "xi0 (start)")
        check_finite(g, "g (goal)")
        check_durations(tau)
        return xi0, g, tau

    def rollout(self, xi0, g, tau, t, *, skill=None, return_velocity: bool = False):
        """Open-loop positions (..., T, D) at times t (seconds since the primitive started).

        xi0, g: (..., D); tau: (...); t: (T,) or (..., T). Differentiable w.r.t. all of them.
        Times before 0 give xi0, times past the tabulated range give the goal.
        With return_velocity, also returns d xi / dt (..., T, D).
        """
        t = torch.as_tensor(t)
        xi0, g, tau = self._prepare(xi0, g, tau)
        t = t.to(dtype=xi0.dtype, device=xi0.device)
        if t.ndim == 0:
            raise ValueError("t must have at least one dimension (T,) of query times")
        check_finite(t, "t (query times)")
        weights = self._weights(skill).to(xi0.dtype)
        broadcast_or_raise({
            "xi0[..., :-1]": xi0.shape[:-1], "g[..., :-1]": g.shape[:-1], "tau": tau.shape,
            "t[..., :-1]": t.shape[:-1], "skills": weights.shape[:-2],
        })
        z = t / tau.unsqueeze(-1)
        value, rate = cubic_lookup(self.basis.profile_coefficients(weights), z, self.basis.dz)
        amplitude = (xi0 - g).unsqueeze(-2)
        position = g.unsqueeze(-2) + amplitude * value
        if not return_velocity:
            return position
        return position, amplitude * rate / tau[..., None, None]

    def step(self, position, velocity, z, xi0, g, tau, dt, *, skill=None):
        """One closed-loop step from the measured state: returns (next position target,
        next velocity, next normalised time z + dt / tau).

        position, velocity: the robot's measured state (..., D), velocity in units per second;
        z: normalised time (...) of the primitive (t / tau; starts at 0); dt: seconds (> 0).
        The step is the transformation system's solution from the measured state (exact up to
        the tabulation error of the forcing response, ~1e-6 of the amplitude), for any dt.
        """
        position = torch.as_tensor(position)
        xi0, g, tau = self._prepare(xi0, g, tau)
        position = position.to(xi0.dtype)
        velocity = torch.as_tensor(velocity, dtype=xi0.dtype, device=xi0.device)
        z = torch.as_tensor(z, dtype=xi0.dtype, device=xi0.device)
        check_last_dim(position, self.dim, "position")
        check_last_dim(velocity, self.dim, "velocity")
        check_finite(position, "position")
        check_finite(velocity, "velocity")
        check_finite(z, "z (normalised time)")
        dt = torch.as_tensor(dt, dtype=xi0.dtype, device=xi0.device)
        if not torch.isfinite(dt).all() or (dt <= 0).any():
            raise ValueError(f"dt must be > 0 seconds, got {dt.tolist()}")
        weights = self._weights(skill).to(xi0.dtype)
        broadcast_or_raise({
            "position[..., :-1]": position.shape[:-1], "velocity[..., :-1]": velocity.shape[:-1],
            "xi0[..., :-1]": xi0.shape[:-1], "g[..., :-1]": g.shape[:-1], "tau": tau.shape,
            "z": z.shape, "skills": weights.shape[:-2],
        })
        h = dt / tau
        # Variation of constants: the forced part of the solution started at rest at z = 0 is
        # tabulated ((g - xi0) * F_W(z), F_W = sum_h W_h psi_h, with its rate), and whatever the
        # measured state, its deviation from that particular solution obeys the free system:
        #     x(z + h) = exp(A h) (x(z) - x_F(z)) + x_F(z + h),    x = (xi - g, tau xi').
        # Exact for any step length, so a push of any size is propagated without sub-steps.
        coefficients = self.basis.forced_coefficients(weights)
        value0, rate0 = cubic_lookup(coefficients, z.unsqueeze(-1), self.basis.dz)
        value1, rate1 = cubic_lookup(coefficients, (z + h).unsqueeze(-1), self.basis.dz)
        amplitude = g - xi0
        transition = self.basis.transition(h)
        a00, a01, a10, a11 = (transition[..., i, j].unsqueeze(-1) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
        de = position - g - amplitude * value0.squeeze(-2)
        dv = velocity * tau.unsqueeze(-1) - amplitude * rate0.squeeze(-2)
        e = a00 * de + a01 * dv + amplitude * value1.squeeze(-2)
        v = a10 * de + a11 * dv + amplitude * rate1.squeeze(-2)
        return g + e, v / tau.unsqueeze(-1), z + h
