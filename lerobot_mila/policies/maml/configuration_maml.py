"""The MAML baseline's configuration, registered with LeRobot as `maml`."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from lerobot_mila.policies.subtask_bc import SubtaskBCConfig

ADAPT_SCOPES = ("all", "head")


@PreTrainedConfig.register_subclass("maml")
@dataclass
class MamlConfig(SubtaskBCConfig):
    """MAML behaviour cloning per subtask (MIL / DAML style, the MiLa paper's baseline): per time
    step, the current top image and the robot state give the next action, with the network
    adapted by inner gradient steps on the matching subtask segment of a demo of the task.

    Meta-training (`--dataset.repo_id`, whole demos with a per-frame `subtask_index`, >= 2 demos
    per task): each sampled frame is one meta-example; its subtask's segment of another demo of
    the same task is the inner step's data, its own demo's segment the outer loss's. Evaluation:
    `--policy.adaptation_repo_id` (+ `..._root`) names the one-shot demos, and the env's
    privileged option (`--env.privileged=true`) says which subtask is active.
    """

    adaptation_repo_id: str | None = None
    adaptation_root: str | None = None
    frame_cache_dir: str | None = None
    """Where decoded training frames are memory-mapped (default: $HF_LEROBOT_HOME/mila_frame_cache)."""
    inner_lr: float = 0.01
    inner_steps: int = 1
    first_order: bool = False
    adapt_scope: str = "head"
    """Parameters the inner step adapts: "head" (the trunk and the subtask heads) or "all" (the
    image encoder too)."""
    frames_per_segment: int = 8
    """Frames drawn from a segment for the inner step and for the outer loss of one meta-example."""
    first_frame_in_segments: bool = False
    """Every segment drawn for an inner or outer step includes the subtask's first frame: the one
    at which the hand is furthest from where the subtask ends, so the frame from which the
    subtask end is hardest to read, and the one MIL predicts it from."""
    hold_segment_end: bool = False
    """With predict_segment_end: act for the whole subtask towards the end read from its first
    frame (MIL reads the final pose from the initial image), in training (needs
    first_frame_in_segments) and at evaluation (the policy keeps it until the subtask changes),
    instead of re-reading it at every step while the arm moves through the image."""
    adaptation_steps: int | None = None
    """Inner steps on a one-shot segment at evaluation (default: inner_steps)."""
    pairing_seed: int = 0

    def __post_init__(self):
        super().__post_init__()
        if self.adapt_scope not in ADAPT_SCOPES:
            raise ValueError(f"--policy.adapt_scope={self.adapt_scope!r}: choose one of {ADAPT_SCOPES}")
        if self.inner_steps < 0 or (self.adaptation_steps is not None and self.adaptation_steps < 0):
            raise ValueError("--policy.inner_steps and --policy.adaptation_steps must be >= 0")
        if not self.inner_lr > 0:
            raise ValueError(f"--policy.inner_lr must be > 0, got {self.inner_lr}")
        if self.hold_segment_end and not (self.predict_segment_end and self.first_frame_in_segments):
            raise ValueError("--policy.hold_segment_end=true needs --policy.predict_segment_end=true and "
                             "--policy.first_frame_in_segments=true (it holds the first frame's prediction)")
        if self.frames_per_segment < 1:
            raise ValueError(f"--policy.frames_per_segment must be >= 1, got {self.frames_per_segment}")

    @property
    def n_adaptation_steps(self) -> int:
        return self.inner_steps if self.adaptation_steps is None else self.adaptation_steps
