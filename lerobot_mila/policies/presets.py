"""What every policy of the plugin tells LeRobot the same way: no delta windows (each policy reads
what it needs from the frame it is handed), Adam, and a cosine decay over exactly the run.

A mixin ahead of PreTrainedConfig in a config's bases; the config defines optimizer_lr,
optimizer_lr_end (None: constant) and optimizer_weight_decay.
"""

from __future__ import annotations

from lerobot.configs import NormalizationMode
from lerobot.optim import AdamConfig, CosineDecayWithWarmupSchedulerConfig


class PluginTrainingPresets:
    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay, grad_clip_norm=10.0)

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig | None:
        if self.optimizer_lr_end is None:
            return None
        # num_decay_steps far above any run: LeRobot then stretches the decay over exactly --steps.
        return CosineDecayWithWarmupSchedulerConfig(num_warmup_steps=0, num_decay_steps=10**9,
                                                    peak_lr=self.optimizer_lr, decay_lr=self.optimizer_lr_end)

    def check_learning_rates(self) -> None:
        if self.optimizer_lr_end is not None and not 0 < self.optimizer_lr_end <= self.optimizer_lr:
            raise ValueError(f"--policy.optimizer_lr_end={self.optimizer_lr_end} must lie in (0, --policy.optimizer_lr="
                             f"{self.optimizer_lr}], or be None for a constant rate")


def identity_normalization() -> dict[str, NormalizationMode]:
    """Every policy here reads metres and raw pixels: MiLa's DMPs need absolute positions, and
    the baselines predict targets relative to the measured hand position."""
    return {kind: NormalizationMode.IDENTITY for kind in ("VISUAL", "STATE", "ACTION")}
