"""The skill repertoire: one fitted DMP and one covariance function per skill (DESIGN.md, step 1-2).

Skills, their number and their order come from configuration (a list of `SkillSpec`, or of
dicts with the same keys); nothing below depends on which skills there are. Each skill is
built from its own demonstrations: the first fits the DMP, the others (5-6 recommended) the
covariance Sigma_c(z).

The repertoire is an nn.Module whose state is buffers only, so inside a policy it is saved in
the policy's safetensors checkpoint and restored exactly. To restore, build it with the same
skill specs, dimension and DMPConfig, then load the state dict; a mismatch in skill names or
DMP configuration is refused with a ValueError rather than silently mixing skills.

The fitting API takes plain arrays, so it does not depend on the dataset format: to build a
repertoire from LeRobotDataset episodes, pass each episode's end-effector positions (the xyz
of the action) as the demos of its skill.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from ._validation import as_demo, check_dt, check_durations
from .covariance import SkillCovariance
from .dmp import DMP, DMPConfig
from .fitting import FitReport, fit_dmp


@dataclass(frozen=True)
class SkillSpec:
    """A skill's name and its gripper behaviour (1 = closed, 0 = open).

    The gripper is an event of the skill, not a DMP dimension: `gripper_during` is commanded
    while the skill runs, `gripper_at_end` when it has finished (the executor issues it and
    lets the gripper settle before the next skill starts).
    """

    name: str
    gripper_during: float
    gripper_at_end: float
    loss_weight: float = 1.0
    """gamma_c of the covariance-weighted loss."""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a skill name must be a non-empty string, got {self.name!r}")
        for key in ("gripper_during", "gripper_at_end"):
            value = getattr(self, key)
            if not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"skill {self.name!r}: {key} must be in [0, 1] (1 = closed), got {value}")
        if not float(self.loss_weight) >= 0:
            raise ValueError(f"skill {self.name!r}: loss_weight must be >= 0, got {self.loss_weight}")

    @classmethod
    def from_config(cls, item) -> "SkillSpec":
        if isinstance(item, SkillSpec):
            return item
        if isinstance(item, Mapping):
            unknown = set(item) - {"name", "gripper_during", "gripper_at_end", "loss_weight"}
            if unknown:
                raise ValueError(f"unknown skill spec keys {sorted(unknown)} in {dict(item)}")
            try:
                return cls(**item)
            except TypeError as err:
                raise ValueError(f"incomplete skill spec {dict(item)}: {err}") from None
        raise ValueError(f"a skill spec must be a SkillSpec or a dict, got {type(item).__name__}")

    def to_dict(self) -> dict:
        return asdict(self)


# The Panda task's motion primitives (the demonstrator's `Primitive`). Reach and grasp: open
# while reaching, close at the end. Place: carry closed, release at the end. Approach: from
# above the basket to behind it at push height, open. Push: the straight push, open fingers: in
# the Panda scene the two open fingers touch the basket wall side by side, which pushes
# straight, and success requires a released gripper. The push subtask is two DMPs because one
# DMP scales each axis of its demo by (g - xi0): from above the basket to the pushed end it would
# have to go back by a fixed clearance and then forward by a push distance that varies from
# episode to episode, which no single scaling reproduces.
DEFAULT_SKILL_SPECS: tuple[SkillSpec, ...] = (
    SkillSpec("reach", gripper_during=0.0, gripper_at_end=1.0),
    SkillSpec("place", gripper_during=1.0, gripper_at_end=0.0),
    SkillSpec("approach", gripper_during=0.0, gripper_at_end=0.0),
    SkillSpec("push", gripper_during=0.0, gripper_at_end=0.0),
)


def _dmp_residual(dmp, demo: np.ndarray, dt: float) -> np.ndarray:
    """demo (T, D) minus the DMP rolled out from its first to its last point over its duration."""
    start, goal = torch.from_numpy(demo[0]), torch.from_numpy(demo[-1])
    t = torch.arange(len(demo), dtype=torch.float64) * dt
    with torch.no_grad():
        rollout = dmp.rollout(start, goal, torch.tensor((len(demo) - 1) * dt, dtype=torch.float64), t)
    return demo - rollout.numpy()


def parse_skill_specs(specs) -> tuple[SkillSpec, ...]:
    specs = tuple(SkillSpec.from_config(s) for s in specs)
    if not specs:
        raise ValueError("the repertoire needs at least one skill")
    names = [s.name for s in specs]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ValueError(f"skill names must be unique, repeated: {duplicated}")
    return specs


def _name_codes(specs: Sequence[SkillSpec]) -> torch.Tensor:
    return torch.tensor([zlib.crc32(s.name.encode()) for s in specs], dtype=torch.int64)


@dataclass
class ConcatenatedRollout:
    """Skills played one after the other on a common time grid (all (B, T, ...) but times)."""

    times: torch.Tensor
    """(T,) seconds from the start of the first skill."""
    positions: torch.Tensor
    """(B, T, D)."""
    gripper: torch.Tensor
    """(B, T) gripper command of the active skill (its at-end command after the last skill)."""
    skill: torch.Tensor
    """(B, T) index of the active skill."""
    mask: torch.Tensor
    """(B, T) True up to the end of the last skill (t <= sum of durations)."""


class SkillRepertoire(nn.Module):
    """Per-skill DMP weights, GMR covariance parameters and demo statistics, as buffers.

    Shapes use C = number of skills, D = trajectory dimension. Task parameters for a batch are
    xi0, g (B, C, D) and tau (B, C) (seconds).
    """

    def __init__(self, skill_specs=DEFAULT_SKILL_SPECS, dim: int = 3, dmp_config: DMPConfig = DMPConfig(),
                 n_components: int = 8, eig_floor: float = 1e-6, dt: float = 0.1):
        super().__init__()
        self.specs = parse_skill_specs(skill_specs)
        self.dt = check_dt(dt)
        n = len(self.specs)
        self.dmp = DMP(dmp_config, dim=dim, skill_shape=(n,))
        self.covariance = SkillCovariance(dim=dim, n_components=n_components, skill_shape=(n,), eig_floor=eig_floor)
        self.register_buffer("demo_start", torch.zeros(n, dim))
        self.register_buffer("demo_goal", torch.zeros(n, dim))
        self.register_buffer("demo_duration", torch.ones(n))
        self.register_buffer("duration_mean", torch.ones(n))
        self.register_buffer("duration_std", torch.zeros(n))
        self.register_buffer("skill_name_codes", _name_codes(self.specs))
        # Derived from the specs (which travel in the policy config), so not saved twice.
        self.register_buffer("gripper_during", torch.tensor([s.gripper_during for s in self.specs]), persistent=False)
        self.register_buffer("gripper_at_end", torch.tensor([s.gripper_at_end for s in self.specs]), persistent=False)
        self.register_buffer("loss_weight", torch.tensor([s.loss_weight for s in self.specs]), persistent=False)
        self.register_load_state_dict_post_hook(_check_names)
        self.fit_reports: dict[str, FitReport] = {}

    # ---------------------------------------------------------------- building

    @classmethod
    def from_demos(cls, skill_specs, demos_per_skill: Mapping[str, Sequence[np.ndarray]], dt: float = 0.1,
                   dmp_config: DMPConfig = DMPConfig(), n_components: int = 8, eig_floor: float = 1e-6,
                   fit_method: str = "position", amplitude_eps: float = 3e-3, gating: str = "time",
                   random_state: int = 0, tied_dims=(), covariance_of: str = "residual") -> "SkillRepertoire":
        """Fit every skill from its demos (each (T_k, D), sampled every dt seconds).

        demos_per_skill[name][0] fits the skill's DMP; demos_per_skill[name][1:] (at least 2,
        5-6 recommended) fit its covariance function. All demos count for the duration
        statistics (duration_mean, duration_std), a prior for the policy's tau. `tied_dims`
        (see `fit_dmp`) is applied to every skill.

        covariance_of="residual" (default) fits Sigma_c(z) to what the DMP does not explain:
        each covariance demo minus the skill's DMP rolled out with that demo's own start, goal
        and duration. "position" fits it to the demos' positions themselves. Why residual: the
        positions vary across demos mostly because the goals do (the object and the basket lie
        elsewhere every episode), so Sigma of the positions is widest at the goals, and Eq. 6
        weighted by it hardly cares where a predicted goal lies: with it, training on the test
        data lowered Eq. 6 fifty-fold while the goals stayed 30 cm off. The residuals vary
        where the demos' shapes do (a via-point, a pause), and every demo ends at its own goal,
        so Sigma is tight there and a goal error is expensive.
        """
        if covariance_of not in ("residual", "position"):
            raise ValueError(f"covariance_of must be 'residual' or 'position', got {covariance_of!r}")
        specs = parse_skill_specs(skill_specs)
        dt = check_dt(dt)
        names = [s.name for s in specs]
        missing = [n for n in names if n not in demos_per_skill]
        extra = [n for n in demos_per_skill if n not in names]
        if missing or extra:
            raise ValueError(
                f"demos_per_skill must have one entry per configured skill {names}; "
                f"missing {missing}, not configured {extra}"
            )
        dim = None
        dmps, covariances, stats, reports = [], [], [], {}
        for spec in specs:
            demos = list(demos_per_skill[spec.name])
            if len(demos) < 3:
                raise ValueError(
                    f"skill {spec.name!r} has {len(demos)} demo(s); it needs 1 for its DMP and at "
                    "least 2 more (5-6 recommended) for its covariance"
                )
            checked = [as_demo(d, f"skill {spec.name!r} demo {i}", dim=dim) for i, d in enumerate(demos)]
            dim = checked[0].shape[1]
            dmp, report = fit_dmp(checked[0], dt, dmp_config, method=fit_method, amplitude_eps=amplitude_eps,
                                  tied_dims=tied_dims)
            spread = checked[1:] if covariance_of == "position" else [_dmp_residual(dmp, d, dt) for d in checked[1:]]
            covariance = SkillCovariance.from_demos(spread, n_components=n_components, eig_floor=eig_floor,
                                                    gating=gating, random_state=random_state)
            durations = np.array([(d.shape[0] - 1) * dt for d in checked])
            dmps.append(dmp.weights)
            covariances.append(covariance)
            stats.append((checked[0][0], checked[0][-1], durations))
            reports[spec.name] = report
        module = cls(specs, dim=dim, dmp_config=dmp_config, n_components=n_components, eig_floor=eig_floor, dt=dt)
        with torch.no_grad():
            module.dmp.weights.copy_(torch.stack(dmps))
            stacked = SkillCovariance.stack(covariances)
            for name in ("log_weights", "means", "covariances"):
                getattr(module.covariance, name).copy_(getattr(stacked, name))
            for c, (start, goal, durations) in enumerate(stats):
                module.demo_start[c] = torch.from_numpy(start)
                module.demo_goal[c] = torch.from_numpy(goal)
                module.demo_duration[c] = float(durations[0])
                module.duration_mean[c] = float(durations.mean())
                module.duration_std[c] = float(durations.std())
        module.fit_reports = reports
        return module

    # ---------------------------------------------------------------- properties

    @property
    def skill_names(self) -> list[str]:
        return [s.name for s in self.specs]

    @property
    def n_skills(self) -> int:
        return len(self.specs)

    @property
    def dim(self) -> int:
        return self.dmp.dim

    def skill_index(self, name: str) -> int:
        try:
            return self.skill_names.index(name)
        except ValueError:
            raise ValueError(f"unknown skill {name!r}; the repertoire has {self.skill_names}") from None

    # ---------------------------------------------------------------- evaluation

    def rollout(self, xi0, g, tau, t, *, return_velocity: bool = False):
        """All skills at once: xi0, g (..., C, D), tau (..., C), t (T,) or (..., C, T) seconds
        since each skill's start -> positions (..., C, T, D). Differentiable."""
        return self.dmp.rollout(xi0, g, tau, t, return_velocity=return_velocity)

    def step(self, position, velocity, z, xi0, g, tau, dt, *, skill):
        """Closed-loop step of skill `skill` (int, or LongTensor (B,) for envs in different
        skills); see DMP.step. Returns (target position, velocity, next z)."""
        if isinstance(skill, str):
            skill = self.skill_index(skill)
        return self.dmp.step(position, velocity, z, xi0, g, tau, dt, skill=skill)

    def mean_and_covariance(self, z):
        """GMR mean (..., C, T, D) and Sigma (..., C, T, D, D) at normalised times z (..., C, T)."""
        return self.covariance.mean_and_covariance(z)

    def precision(self, z):
        """Sigma_c(z)^-1 (..., C, T, D, D) for z (..., C, T)."""
        return self.covariance.precision(z)

    def gripper(self, t, tau, *, skill=None):
        """Gripper command at time t (..., T) of a skill of duration tau (...): gripper_during
        while t < tau, gripper_at_end afterwards. Without `skill`, tau's last axis is the skill."""
        t = torch.as_tensor(t)
        tau = torch.as_tensor(tau, dtype=self.gripper_during.dtype)
        if skill is None:
            during, at_end = self.gripper_during, self.gripper_at_end
        else:
            if isinstance(skill, str):
                skill = self.skill_index(skill)
            skill = torch.as_tensor(skill)
            during, at_end = self.gripper_during[skill], self.gripper_at_end[skill]
        running = t < tau.unsqueeze(-1)
        return torch.where(running, during.unsqueeze(-1), at_end.unsqueeze(-1))

    def rollout_concatenated(self, xi0, g, tau, dt: float | None = None,
                             n_steps: int | None = None) -> ConcatenatedRollout:
        """Skill c starts at t_c = tau_1 + ... + tau_{c-1} (DESIGN.md's Eq. 6 timing); each is
        sampled every dt seconds (default: the demos' period) on one common grid.

        xi0, g (B, C, D), tau (B, C). n_steps defaults to covering the longest batch element.
        Values are differentiable in xi0, g and tau; which skill is active at a sample is not
        (use `covariance_weighted_loss` for duration gradients).
        """
        dt = self.dt if dt is None else check_dt(dt)
        tau = torch.as_tensor(tau)
        check_durations(tau)
        if tau.ndim != 2 or tau.shape[-1] != self.n_skills:
            raise ValueError(f"tau must have shape (B, {self.n_skills}), got {tuple(tau.shape)}")
        starts = torch.cumsum(tau, dim=-1) - tau  # (B, C)
        total = starts[:, -1] + tau[:, -1]
        if n_steps is None:
            n_steps = int(torch.floor(total.detach().max() / dt + 1e-9).item()) + 1
        times = torch.arange(n_steps, dtype=tau.dtype, device=tau.device) * dt
        local = times - starts.unsqueeze(-1)  # (B, C, T)
        per_skill = self.rollout(xi0, g, tau, local)  # (B, C, T, D)
        ends = (starts + tau).detach()
        skill = (times.unsqueeze(0).unsqueeze(0) >= ends.unsqueeze(-1)).sum(dim=1).clamp(max=self.n_skills - 1)
        positions = torch.gather(per_skill, 1, skill[:, None, :, None].expand(-1, 1, -1, self.dim)).squeeze(1)
        during = self.gripper_during.to(tau.dtype)[skill]
        after = self.gripper_at_end.to(tau.dtype)[-1].expand_as(during)
        finished = times.unsqueeze(0) >= total.detach().unsqueeze(-1)
        gripper = torch.where(finished, after, during)
        mask = times.unsqueeze(0) <= total.detach().unsqueeze(-1) + 1e-9
        return ConcatenatedRollout(times=times, positions=positions, gripper=gripper, skill=skill, mask=mask)


def _check_names(module: SkillRepertoire, incompatible_keys) -> None:
    expected = _name_codes(module.specs)
    if not torch.equal(module.skill_name_codes.cpu(), expected):
        raise ValueError(
            f"the loaded repertoire was built for different skills than this one ({module.skill_names}); "
            "build the SkillRepertoire with the skill specs it was saved with"
        )
