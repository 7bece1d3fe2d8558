"""The high-level policy pi_theta(xi0, g, tau | o_c, o_T) of the paper, one subtask at a time.

Inputs per subtask c: the image at its start o_c, a goal embedding (the encoded goal image o_T
during the inner MAML step, the learned vector z0 otherwise), the skill index, and the start
position xi0_c (the measured end-effector position for c = 1, the previous subtask's goal for the
others, see `meta_learning.plan_demo`). Outputs: the goal g_c and the duration tau_c; a second small
head gives the duration from the same inputs and the planned displacement g_c - xi0_c.

Why the start is not predicted: the DMP is always run from the robot's measured state at
execution, and during training continuity (xi0_c = g_{c-1}) is what the concatenated rollout of
Eq. 6 assumes; predicting offsets would add outputs that execution ignores.

Parametrisation. g = low + (high - low) * sigmoid(.) keeps goals in the reachable workspace;
tau = prior_c * exp(f * tanh(.)) (f = log max_duration_factor) starts at the skill's mean demo
duration and stays positive and bounded, so early training never produces degenerate DMPs.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from lerobot_mila.policies.encoder import make_encoder


class HighLevelPolicy(nn.Module):
    def __init__(self, n_skills: int, image_size: int, channels: list[int], embedding_dim: int, hidden_dim: int,
                 workspace_low: list[float], workspace_high: list[float], max_duration_factor: float,
                 encoder: str = "keypoints", keypoints: int = 32, learned_inner_lr: float | None = None,
                 adapt_scope: str = "head"):
        super().__init__()
        self.n_skills = n_skills
        self.encoder = make_encoder(encoder, channels, embedding_dim, image_size, keypoints)
        self.goal_embedding = nn.Linear(embedding_dim, embedding_dim)
        # z0 stands in for the goal image's embedding when no goal image exists (meta-test).
        self.z0 = nn.Parameter(torch.zeros(embedding_dim))
        inputs = 2 * embedding_dim + n_skills + 3
        self.head = nn.Sequential(
            nn.Linear(inputs, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, 3),
        )
        # The duration also reads the planned displacement g - xi0: how long a movement takes
        # grows with how far it goes, which one image shows only indirectly.
        self.duration_head = nn.Sequential(
            nn.Linear(inputs + 3, hidden_dim), nn.ReLU(),
            nn.Linear(hidden_dim, 1),
        )
        self.register_buffer("workspace_low", torch.tensor(workspace_low, dtype=torch.float32), persistent=False)
        self.register_buffer("workspace_high", torch.tensor(workspace_high, dtype=torch.float32), persistent=False)
        self.log_duration_range = math.log(max_duration_factor)
        with torch.no_grad():
            # Start at the centre of the workspace and at the prior duration.
            for last in (self.head[-1], self.duration_head[-1]):
                last.weight.mul_(0.1)
                last.bias.zero_()
        # Meta-SGD: a learned log step size per element of every adapted parameter, starting at
        # learned_inner_lr; None keeps MAML's single inner learning rate (and no such parameters).
        self.inner_log_lr = nn.ParameterDict()
        if learned_inner_lr is not None:
            for name in self.inner_parameter_names(adapt_scope):
                value = self.get_parameter(name)
                self.inner_log_lr[_lr_key(name)] = nn.Parameter(torch.full_like(value, math.log(learned_inner_lr)))

    def inner_parameter_names(self, scope: str) -> list[str]:
        """Parameters a MAML inner step adapts. z0 never: the inner step sees a goal image."""
        names = [n for n, _ in self.named_parameters() if n != "z0" and not n.startswith("inner_log_lr.")]
        return names if scope == "all" else [n for n in names if n.startswith(("head.", "duration_head."))]

    def inner_learning_rates(self, params: dict[str, torch.Tensor], names: list[str]) -> dict[str, torch.Tensor] | None:
        """Meta-SGD's step sizes of `names`, read from `params` (so that they are trained through
        the outer loss), or None when the network has none."""
        if not len(self.inner_log_lr):
            return None
        return {name: params[f"inner_log_lr.{_lr_key(name)}"].exp() for name in names}

    def forward(self, image: torch.Tensor, skill: int, start: torch.Tensor, duration_prior: torch.Tensor,
                goal_image: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """image (B, 3, S, S), start (B, 3), duration_prior (scalar s), goal_image (B, 3, S, S) or
        None for z0 -> goal (B, 3), duration (B,) seconds."""
        batch = image.shape[0]
        if goal_image is None:
            features = self.encoder(image)
            goal = self.z0.expand(batch, -1)
        else:
            # One encoder pass for both images.
            both = self.encoder(torch.cat([image, goal_image], dim=0))
            features, goal = both[:batch], self.goal_embedding(both[batch:])
        onehot = torch.zeros(batch, self.n_skills, dtype=image.dtype, device=image.device)
        onehot[:, skill] = 1.0
        span = self.workspace_high - self.workspace_low
        start_normalised = (start - self.workspace_low) / span * 2.0 - 1.0
        inputs = torch.cat([features, goal, onehot, start_normalised], dim=-1)
        unit = torch.sigmoid(self.head(inputs))
        goal_position = self.workspace_low + span * unit
        # Detached: fitting a duration must not move the goal.
        displacement = unit.detach() * 2.0 - 1.0 - start_normalised
        out = self.duration_head(torch.cat([inputs, displacement], dim=-1))[:, 0]
        duration = duration_prior * torch.exp(self.log_duration_range * torch.tanh(out))
        return goal_position, duration


def _lr_key(name: str) -> str:
    return name.replace(".", "__")  # ParameterDict keys cannot hold dots
