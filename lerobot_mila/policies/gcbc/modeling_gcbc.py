"""GcbcPolicy: goal-conditioned behaviour cloning per subtask, trained by `lerobot-train` on the
segmented demos and evaluated by `lerobot-eval` with the env's privileged goal images."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_mila.policies.segmented_demos import SegmentedDemos
from lerobot_mila.policies.subtask_bc import SubtaskBCPolicy, action_loss, actions_from_output, active_subtasks

from .configuration_gcbc import GcbcConfig


class GcbcPolicy(SubtaskBCPolicy):
    config_class = GcbcConfig
    name = "gcbc"
    goal_conditioned = True

    def __init__(self, config: GcbcConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        # Created for training (lerobot-train passes the metadata): index the subtasks and goal frames.
        self.demos = SegmentedDemos(dataset_meta, config) if dataset_meta is not None else None

    def reset(self):
        pass  # no state between steps: every action is read from the current observation

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        if self.demos is None:
            raise RuntimeError("GcbcPolicy.forward needs the training dataset's subtasks: create the policy for "
                               "training (make_policy with the dataset's metadata, as lerobot-train does)")
        config = self.config
        for key in ("episode_index", "index", "action"):
            if key not in batch:
                raise KeyError(f"GCBC's forward reads {key!r} from the batch (LeRobot's training batch has it)")
        subtask, goal_image = self.demos.lookup(batch["episode_index"], batch["index"])
        state = batch[config.state_key].float()
        output = self.net(batch[config.image_key], state, subtask.to(state.device), goal_image.to(state.device))
        per_example, metrics = action_loss(output, batch["action"].float(), self.ee_positions(state), config.action_scale_m)
        if reduction == "none":
            return per_example, metrics
        return per_example.mean(), metrics

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        config = self.config
        subtask = active_subtasks(batch, config)
        if config.goal_images_key not in batch:
            raise KeyError(f"GCBC needs the goal image of each subtask, {config.goal_images_key!r}, which the "
                           "observation lacks: evaluate with the env's privileged option, --env.privileged=true")
        state = batch[config.state_key].float()
        image = batch[config.image_key]
        if state.ndim == 1:
            state, image, subtask = state.unsqueeze(0), image.unsqueeze(0), subtask.view(1)
        goals = batch[config.goal_images_key].float()  # (B, C, H, W, 3) in 0..255: LeRobot passes uint8 as float
        goals = goals.view(-1, *goals.shape[-4:])
        goal_image = goals[torch.arange(goals.shape[0]), subtask].permute(0, 3, 1, 2) / 255.0
        output = self.net(image, state, subtask, goal_image.to(image.device))
        return actions_from_output(output, self.ee_positions(state), config.action_scale_m)
