"""GCBC's configuration, registered with LeRobot as `gcbc`."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from lerobot_mila.policies.subtask_bc import SubtaskBCConfig


@PreTrainedConfig.register_subclass("gcbc")
@dataclass
class GcbcConfig(SubtaskBCConfig):
    """Goal-conditioned behaviour cloning (Lynch et al. 2020, as the MiLa paper uses it): per time
    step, the current top image, the robot state and the goal image of the active subtask give the
    next action.

    Training: `--dataset.repo_id` holds whole demos with a per-frame `subtask_index`; a frame's
    goal image is the frame of its demo at which its subtask ends. Evaluation needs the active
    subtask and this episode's goal images: `--env.privileged=true`.
    """

    goal_images_key: str = "observation.goal_images"
    """(B, n_subtasks, H, W, 3) at evaluation, from the env's privileged option."""

    def __post_init__(self):
        super().__post_init__()
        if self.predict_segment_end:
            raise ValueError("--policy.predict_segment_end is MAML's auxiliary output; GCBC reads where the subtask "
                             "ends from its goal image: leave it false")
