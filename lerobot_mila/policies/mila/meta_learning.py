"""MiLa's learning step (paper's Algorithm 1): plan a whole demo subtask by subtask, score the
concatenated DMP rollouts against the unsegmented demo with Eq. 6, and MAML around it.

The network is evaluated functionally (torch.func.functional_call) with an explicit parameter
dict, so the inner step produces adapted parameters phi = theta - alpha * grad L(theta, d_tr)
as tensors that stay in the autograd graph (second order) or are cut from it (first order).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.func import functional_call

from lerobot_mila.policies.inner_loop import Params, gradient_steps
from lerobot_mila.primitives import SkillRepertoire, covariance_weighted_loss

from .episode_index import Demo
from .high_level import HighLevelPolicy


@dataclass
class Plan:
    """Task parameters of every subtask of one demo: xi0, g (C, 3), tau (C,), and the frame
    each subtask's glance saw."""

    start: torch.Tensor
    goal: torch.Tensor
    duration: torch.Tensor
    frames: list[int]


def plan_demo(net: HighLevelPolicy, params: Params, repertoire: SkillRepertoire, demo: Demo, *,
              use_goal_image: bool) -> Plan:
    """Subtask c looks at the frame at the predicted end of subtask c-1 (round(t_c / dt)); its
    start is the measured end-effector position (c = 1) or the previous goal. The frame choice is
    discrete (no gradient); durations get their gradient from the segmentation term
    (segment_duration_loss) and, with eq6_timing="predicted", from Eq. 6 itself."""
    dt = repertoire.dt
    goal_image = demo.goal_image() if use_goal_image else None
    start = demo.start.unsqueeze(0)
    elapsed = 0.0
    starts, goals, durations, frames = [], [], [], []
    for skill in range(repertoire.n_skills):
        index = min(int(round(elapsed / dt)), len(demo) - 1)
        goal, duration = functional_call(
            net, params, (demo.frame(index), skill, start, repertoire.duration_mean[skill]),
            {"goal_image": goal_image},
        )
        starts.append(start[0])
        goals.append(goal[0])
        durations.append(duration[0])
        frames.append(index)
        start = goal
        elapsed += float(duration.detach())
    return Plan(torch.stack(starts), torch.stack(goals), torch.stack(durations), frames)


def inferred_durations(demo: Demo) -> torch.Tensor:
    if demo.segment_durations is None:
        raise ValueError(f"episode {demo.episode} has no inferred segmentation: call EpisodeIndex.segment first")
    return demo.segment_durations


def plan_loss(repertoire: SkillRepertoire, plan: Plan, demo: Demo, *, identity_covariance: bool,
              scale: float, log_det: bool = False, timing: str = "predicted") -> torch.Tensor:
    """Eq. 6 (gamma_c from the skill specs) between the concatenated rollouts and the demo.

    timing="predicted" (the paper) plays the rollouts with the predicted durations, so a duration
    decides which stretch of the demo a goal is compared with; "segmented" plays them with the
    demo's inferred durations (EpisodeIndex.segment), so each goal is compared with its own skill's
    stretch, and the predicted durations are fitted by segment_duration_loss alone."""
    if timing == "segmented":
        duration = inferred_durations(demo).to(plan.goal.dtype)
    elif timing == "predicted":
        duration = plan.duration
    else:
        raise ValueError(f"timing must be 'predicted' or 'segmented', got {timing!r}")
    loss = covariance_weighted_loss(
        repertoire, plan.start.unsqueeze(0), plan.goal.unsqueeze(0), duration.unsqueeze(0),
        demo.trajectory.unsqueeze(0).to(plan.goal.dtype), identity_covariance=identity_covariance,
        log_det=log_det and not identity_covariance,
    )
    return loss * scale


def duration_loss(plan: Plan, demo: Demo, dt: float) -> torch.Tensor:
    """((sum_c tau_c - T) / T)^2, T the demo's length in seconds (known without segmentation)."""
    length = (len(demo) - 1) * dt
    return ((plan.duration.sum() - length) / length) ** 2


def duration_prior_loss(plan: Plan, repertoire: SkillRepertoire, min_log_std: float = 0.1) -> torch.Tensor:
    """Mean over skills of ((log tau_c - log mean_c) / s_c)^2, with mean_c and std_c the skills
    dataset's durations (s_c = std_c / mean_c, at least min_log_std): a log-normal prior on each
    duration, which no segmentation is needed for."""
    mean = repertoire.duration_mean.to(plan.duration.dtype)
    spread = (repertoire.duration_std.to(plan.duration.dtype) / mean).clamp_min(min_log_std)
    return (((plan.duration.log() - mean.log()) / spread) ** 2).mean()


def segment_duration_loss(plan: Plan, demo: Demo, log_std: float) -> torch.Tensor:
    """Mean over skills of ((log tau_c - log tau*_c) / log_std)^2, tau*_c the durations at which
    the repertoire explains this demo best (primitives.segment_demo): durations fitted to where
    the skills run in this very demo, which Eq. 6's boundary gradients alone did not achieve."""
    target = inferred_durations(demo).to(plan.duration.dtype)
    return (((plan.duration.log() - target.log()) / log_std) ** 2).mean()


def end_points(demo: Demo, durations: torch.Tensor, dt: float) -> torch.Tensor:
    """(C, 3): where the demo is at the end of each subtask when they last `durations` (C,) s."""
    index = torch.clamp(torch.round(torch.cumsum(durations, 0) / dt).long(), max=len(demo) - 1)
    return demo.trajectory[index]


def segment_end_points(demo: Demo, dt: float) -> torch.Tensor:
    """(C, 3): where the demo is at the end of each skill of its inferred segmentation."""
    return end_points(demo, inferred_durations(demo), dt)


def segment_goal_loss(plan: Plan, demo: Demo, dt: float, std_m: float) -> torch.Tensor:
    """Mean over skills of (|g_c - x(end_c)| / std_m)^2, end_c the end of skill c in the demo's
    inferred segmentation: the goals fitted to where each skill ends in this very demo."""
    target = segment_end_points(demo, dt).to(plan.goal.dtype)
    return (((plan.goal - target) / std_m) ** 2).sum(-1).mean()


def demo_loss(net, params, repertoire, demo, config, *, use_goal_image: bool) -> tuple[torch.Tensor, Plan]:
    plan = plan_demo(net, params, repertoire, demo, use_goal_image=use_goal_image)
    loss = plan_loss(repertoire, plan, demo, identity_covariance=config.identity_covariance,
                     scale=config.effective_loss_scale, log_det=config.covariance_log_det, timing=config.eq6_timing)
    if config.duration_loss_weight > 0:
        loss = loss + config.duration_loss_weight * duration_loss(plan, demo, repertoire.dt)
    if config.duration_prior_weight > 0:
        loss = loss + config.duration_prior_weight * duration_prior_loss(plan, repertoire)
    if config.segment_duration_weight > 0:
        loss = loss + config.segment_duration_weight * segment_duration_loss(plan, demo,
                                                                             config.segment_duration_log_std)
    if config.segment_goal_weight > 0:
        loss = loss + config.segment_goal_weight * segment_goal_loss(plan, demo, repertoire.dt,
                                                                     config.segment_goal_std_m)
    return loss, plan


def adapt(net: HighLevelPolicy, params: Params, repertoire, demo: Demo, config, *, steps: int,
          create_graph: bool) -> tuple[Params, list[float]]:
    """Inner MAML steps on `demo` (with its goal image). Returns the adapted parameters and the
    inner loss before each step."""
    names = net.inner_parameter_names(config.adapt_scope)
    learned = net.inner_learning_rates(params, names)
    return gradient_steps(
        lambda p: demo_loss(net, p, repertoire, demo, config, use_goal_image=True)[0], params,
        names, config.inner_lr if learned is None else learned, steps, create_graph)


def goal_errors(plan: Plan, demo: Demo, dt: float) -> torch.Tensor:
    """Per subtask (C,), the distance (m) between its predicted goal and where the demo is at the
    subtask's end (the inferred one when the demo was segmented, else the predicted one): a
    person can read it without knowing Sigma."""
    durations = plan.duration.detach() if demo.segment_durations is None else demo.segment_durations
    return (plan.goal.detach() - end_points(demo, durations.to(plan.goal.dtype), dt)).norm(dim=-1)
