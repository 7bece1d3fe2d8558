"""What the paper's two baselines share: behaviour cloning per time step and per subtask.

The network reads the current top image, the robot state and (GCBC) the goal image of the
active subtask, and gives the next action. One trunk with a head per subtask rather than one
model per subtask (the paper's wording): every head sees the same images, and with about 150
frames per subtask and object a shared encoder learns the scene from all of them, at a third of
the parameters. The subtask index picks the head, so each subtask still has its own mapping.

The action is the env's (absolute end-effector target xyz, gripper command). The network gives
the target relative to the measured end-effector position, in units of `action_scale_m`, and
the gripper as a logit: the demos' targets lead the hand by a few centimetres, a scale the same
network can learn in every part of the workspace, where absolute targets would need it to add
the hand's position to its output.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_mila.policies.encoder import make_encoder, random_shift, resize_images
from lerobot_mila.policies.presets import PluginTrainingPresets, identity_normalization


@dataclass
class SubtaskBCConfig(PluginTrainingPresets, PreTrainedConfig):
    """Inputs, network and optimiser of a per-subtask behaviour-cloning baseline (not registered:
    `gcbc` and `maml` are)."""

    image_key: str = "observation.images.top"
    state_key: str = "observation.state"
    ee_position_indices: list[int] = field(default_factory=lambda: [8, 9, 10])
    """Where the end-effector xyz sits in the state vector (actions are predicted relative to it)."""
    subtask_key: str = "observation.subtask_index"
    """The active subtask at evaluation, from the env's privileged option (--env.privileged=true)."""
    dataset_subtask_key: str = "subtask_index"
    """The training dataset's per-frame subtask (the demos' segmentation, which the baselines may read)."""
    n_subtasks: int = 3
    """reach/grasp, place, push: the datasets' and the env's subtask_index."""

    image_size: int = 64
    """As MiLa's: the same image size."""
    encoder_channels: list[int] = field(default_factory=lambda: [32, 32, 64, 64])
    encoder_keypoints: int = 32
    embedding_dim: int = 64
    hidden_dim: int = 128
    action_scale_m: float = 0.05
    """Unit of the predicted target offset from the hand (the demos' targets lead by 0-8 cm)."""
    predict_segment_end: bool = False
    """MIL's auxiliary output (Finn et al. 2017, their `learn_final_eept`): from the image alone,
    predict where the hand will be when the active subtask ends, give the trunk that point relative
    to the hand, and train the prediction on the demos' own subtask ends. Without a goal image,
    it makes the encoder find what the subtask goes to (MAML, session 7, new layouts of the
    training objects: the reach end read from the first frame within 2.0 cm, median, with
    `first_frame_in_segments`, 16 cm without it; closed-loop grasps stayed rare)."""
    segment_end_loss_weight: float = 1.0
    """Weight of the subtask-end error (in units of action_scale_m, squared) against the action loss."""
    augment_shift_px: int = 0
    """While training, shift each image (current and goal) by up to this many pixels at random
    (`encoder.random_shift`); 0 trains on the frames as recorded."""

    optimizer_lr: float = 1e-3
    optimizer_lr_end: float | None = 1e-4
    """Cosine decay to this over --steps, as MiLa's; None keeps the rate constant."""
    optimizer_weight_decay: float = 0.0
    torch_threads: int = 1
    """torch.set_num_threads when the policy is built (0 leaves torch's default)."""

    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)

    def __post_init__(self):
        super().__post_init__()
        if len(self.ee_position_indices) != 3:
            raise ValueError("--policy.ee_position_indices must name the 3 state indices of the end-effector xyz")
        if self.n_subtasks < 1:
            raise ValueError(f"--policy.n_subtasks must be >= 1, got {self.n_subtasks}")
        if self.image_size < 16:
            raise ValueError(f"--policy.image_size={self.image_size} is too small (>= 16)")
        if not 0 <= self.augment_shift_px < self.image_size // 4:
            raise ValueError(f"--policy.augment_shift_px must be in 0..{self.image_size // 4 - 1} (a quarter of "
                             f"--policy.image_size={self.image_size}), got {self.augment_shift_px}")
        if self.segment_end_loss_weight < 0:
            raise ValueError(f"--policy.segment_end_loss_weight must be >= 0, got {self.segment_end_loss_weight}")
        if not self.action_scale_m > 0:
            raise ValueError(f"--policy.action_scale_m must be > 0 (metres), got {self.action_scale_m}")
        self.check_learning_rates()

    def validate_features(self) -> None:
        features = self.input_features or {}
        if self.image_key not in features or features[self.image_key].type is not FeatureType.VISUAL:
            cameras = [k for k, f in features.items() if f.type is FeatureType.VISUAL]
            raise ValueError(f"--policy.type={self.type} needs the camera {self.image_key!r}, but the inputs have cameras "
                             f"{cameras}: record the top camera, or name yours with --policy.image_key=<key>")
        state = features.get(self.state_key)
        if state is None or state.type is not FeatureType.STATE or state.shape[-1] <= max(self.ee_position_indices):
            raise ValueError(f"--policy.type={self.type} needs the robot state {self.state_key!r} with the end-effector "
                             f"xyz at indices {self.ee_position_indices}; the inputs are {sorted(features)}: record "
                             "it, or set --policy.state_key / --policy.ee_position_indices")

    @property
    def state_dim(self) -> int:
        return int(self.input_features[self.state_key].shape[-1])


END_UNIT_M = 0.1
"""The subtask-end head's output unit: subtasks end up to a few decimetres from the hand."""


class SubtaskActionNet(nn.Module):
    """(image, state, subtask[, goal image]) -> (B, 4): target offset / action_scale_m, gripper
    logit; with `predict_segment_end`, (B, 7): the predicted subtask end xyz (m) appended."""

    def __init__(self, config: SubtaskBCConfig, goal_conditioned: bool):
        super().__init__()
        self.n_subtasks = config.n_subtasks
        self.image_size = config.image_size
        self.goal_conditioned = goal_conditioned
        self.augment_shift_px = config.augment_shift_px
        self.ee_indices = list(config.ee_position_indices)
        self.action_scale_m = config.action_scale_m
        self.end_heads = nn.Linear(config.embedding_dim, config.n_subtasks * 3) if config.predict_segment_end else None
        self.encoder = make_encoder("keypoints", list(config.encoder_channels), config.embedding_dim,
                                    config.image_size, config.encoder_keypoints)
        inputs = (config.embedding_dim * (2 if goal_conditioned else 1) + config.state_dim
                  + (3 if config.predict_segment_end else 0))
        self.trunk = nn.Sequential(
            nn.Linear(inputs, config.hidden_dim), nn.ReLU(),
            nn.Linear(config.hidden_dim, config.hidden_dim), nn.ReLU(),
        )
        self.heads = nn.Linear(config.hidden_dim, config.n_subtasks * 4)

    def forward(self, image: torch.Tensor, state: torch.Tensor, subtask: torch.Tensor,
                goal_image: torch.Tensor | None = None, end: torch.Tensor | None = None,
                hold_first_end: bool = False) -> torch.Tensor:
        """image, goal_image (B, 3, H, W) in [0, 1], state (B, D), subtask (B,) long. With the
        subtask-end head, the trunk acts towards `end` (B, 3) when given, else towards the first
        row's predicted end with `hold_first_end` (the rows are one segment in time order), else
        towards each row's own prediction; the output's end columns are always the own prediction."""
        batch = image.shape[0]
        images = resize_images(image.float(), self.image_size)
        if self.goal_conditioned:
            if goal_image is None:
                raise ValueError("a goal-conditioned network needs the goal image of the active subtask")
            images = torch.cat([images, resize_images(goal_image.float(), self.image_size)], dim=0)
        if self.training:
            images = random_shift(images, self.augment_shift_px)
        encoded = self.encoder(images)
        features = torch.cat([encoded[:batch], encoded[batch:]], dim=-1) if self.goal_conditioned else encoded
        rows, subtask, state = torch.arange(batch), subtask.long(), state.float()
        if self.end_heads is None:
            hidden = self.trunk(torch.cat([features, state], dim=-1))
            return self.heads(hidden).view(batch, self.n_subtasks, 4)[rows, subtask]
        # From the current image only (as MIL's), which shows both the hand and what it goes to, as
        # an offset from the hand: an untrained head then points at the hand, not at the origin.
        offset = self.end_heads(encoded[:batch]).view(batch, self.n_subtasks, 3)[rows, subtask] * END_UNIT_M
        hand = state[:, self.ee_indices]
        predicted = hand + offset
        target = end if end is not None else predicted[:1].expand_as(predicted) if hold_first_end else predicted
        hidden = self.trunk(torch.cat([features, state, (target - hand) / self.action_scale_m], dim=-1))
        return torch.cat([self.heads(hidden).view(batch, self.n_subtasks, 4)[rows, subtask], predicted], dim=-1)


def action_loss(output: torch.Tensor, action: torch.Tensor, ee: torch.Tensor, scale: float) -> tuple[torch.Tensor, dict]:
    """Squared error of the target offset in units of `scale` plus the gripper's cross-entropy."""
    target = (action[:, :3] - ee) / scale
    position = F.mse_loss(output[:, :3], target, reduction="none").sum(-1)
    gripper = F.binary_cross_entropy_with_logits(output[:, 3], action[:, 3].clamp(0, 1), reduction="none")
    per_example = position + gripper
    with torch.no_grad():
        metrics = {
            "position_loss": float(position.mean()),
            "gripper_loss": float(gripper.mean()),
            "action_error_m": float((output[:, :3] * scale - (action[:, :3] - ee)).norm(dim=-1).mean()),
            "gripper_accuracy": float(((output[:, 3] > 0) == (action[:, 3] > 0.5)).float().mean()),
        }
    return per_example, metrics


def segment_end_loss(output: torch.Tensor, end: torch.Tensor, scale: float) -> tuple[torch.Tensor, dict]:
    """Squared error of the predicted subtask end (output[:, 4:7], m) in units of `scale`."""
    per_example = ((output[:, 4:7] - end) / scale).pow(2).sum(-1)
    return per_example, {"segment_end_error_m": float((output[:, 4:7] - end).detach().norm(dim=-1).mean())}


def actions_from_output(output: torch.Tensor, ee: torch.Tensor, scale: float) -> torch.Tensor:
    """The env's action: absolute target xyz and a closed (1) or open (0) gripper."""
    return torch.cat([ee + output[:, :3] * scale, (output[:, 3:4] > 0).float()], dim=-1)


def active_subtasks(batch: dict, config: SubtaskBCConfig) -> torch.Tensor:
    """(B,) long: the env's privileged subtask index, or an error that says how to get it."""
    if config.subtask_key not in batch:
        raise KeyError(
            f"--policy.type={config.type} acts on the active subtask, and the observation has no "
            f"{config.subtask_key!r} (it has {sorted(k for k in batch if k.startswith('observation.'))}): "
            "evaluate with the env's privileged option, --env.privileged=true"
        )
    subtask = batch[config.subtask_key].reshape(-1).round().long()
    if subtask.min() < 0 or subtask.max() >= config.n_subtasks:
        raise ValueError(f"{config.subtask_key} holds {subtask.tolist()}, outside 0..{config.n_subtasks - 1}")
    return subtask


class SubtaskBCPolicy(PreTrainedPolicy):
    """What GcbcPolicy and MamlPolicy share: the config check, the network, LeRobot's chunk call."""

    config_class = SubtaskBCConfig  # LeRobot requires both on every subclass; each baseline sets its own
    name = "subtask_bc"
    goal_conditioned: bool

    def __init__(self, config: SubtaskBCConfig):
        if not isinstance(config, self.config_class):
            raise ValueError(f"{type(self).__name__} needs a {self.config_class.__name__}, got one of policy type "
                             f"{getattr(config, 'type', type(config).__name__)!r}: use --policy.type={self.name}")
        super().__init__(config)
        if config.torch_threads > 0:
            torch.set_num_threads(config.torch_threads)
        config.validate_features()
        self.config = config
        self.net = SubtaskActionNet(config, goal_conditioned=self.goal_conditioned)

    def get_optim_params(self) -> dict:
        return self.net.parameters()

    def ee_positions(self, state: torch.Tensor) -> torch.Tensor:
        return state[:, list(self.config.ee_position_indices)].float()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        return self.select_action(batch).unsqueeze(1)
