"""MiLa's policy configuration, registered with LeRobot as `mila` (and `mila_noweight`).

Everything that fixes the shapes of the saved state is here (skills, DMP basis functions, GMM
components, encoder widths), so `from_pretrained` can build an empty policy of the right shape
before the safetensors load into it: a checkpoint needs neither the skills nor the training
dataset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig

from lerobot_mila.policies.encoder import ENCODERS
from lerobot_mila.policies.presets import PluginTrainingPresets, identity_normalization
from lerobot_mila.primitives import DEFAULT_SKILL_SPECS, SkillSpec
from lerobot_mila.primitives.fitting import check_tied_dims

ADAPT_SCOPES = ("all", "head")


@PreTrainedConfig.register_subclass("mila")
@dataclass
class MilaConfig(PluginTrainingPresets, PreTrainedConfig):
    """Meta-Imitation Learning with Adaptive Dynamical Primitives.

    Data: `--dataset.repo_id` is the meta-training dataset (whole unsegmented demos, one task per
    object, >= 2 demos per task); `--policy.skills_repo_id` (+ `--policy.skills_root`) the skills
    dataset that fits the skill repertoire when the policy is created for training; at
    evaluation `--policy.adaptation_repo_id` (+ `..._root`) the one-shot demos.
    """

    # ------------------------------------------------------------------ datasets
    skills_repo_id: str | None = None
    skills_root: str | None = None
    skills_task_format: str = "skill: {name}"
    """Task string of each skill's episodes in the skills dataset."""
    adaptation_repo_id: str | None = None
    adaptation_root: str | None = None
    frame_cache_dir: str | None = None
    """Where decoded training frames are memory-mapped (default: $HF_LEROBOT_HOME/mila_frame_cache)."""

    # ------------------------------------------------------------------ inputs
    image_key: str = "observation.images.top"
    state_key: str = "observation.state"
    ee_position_indices: list[int] = field(default_factory=lambda: [8, 9, 10])
    """Where the end-effector xyz sits in the state vector (the DMPs run from it)."""
    fps: int = 10
    """Control rate of the datasets and the env; the DMPs' time step is 1 / fps."""

    # ------------------------------------------------------------------ skill repertoire
    skill_names: list[str] = field(default_factory=lambda: [s.name for s in DEFAULT_SKILL_SPECS])
    """reach, place, approach, push: the push subtask is two DMPs (see DEFAULT_SKILL_SPECS)."""
    skill_gripper_during: list[float] = field(default_factory=lambda: [s.gripper_during for s in DEFAULT_SKILL_SPECS])
    skill_gripper_at_end: list[float] = field(default_factory=lambda: [s.gripper_at_end for s in DEFAULT_SKILL_SPECS])
    skill_loss_weights: list[float] = field(default_factory=lambda: [s.loss_weight for s in DEFAULT_SKILL_SPECS])
    """gamma_c of Eq. 6."""
    tied_dims: list[list[int]] = field(default_factory=lambda: [[0, 1]])
    """Groups of end-effector axes whose DMPs share one profile (fit_dmp's tied_dims): with x and
    y tied a skill moves on the straight line from its start to its goal in the table plane,
    whatever the direction; fitted per axis, a push demoed along x bends when the goal lies
    along y. [] fits every axis on its own."""
    dmp_n_basis: int = 10
    covariance_components: int = 8
    covariance_eig_floor: float = 1e-4
    """Smallest eigenvalue of Sigma_c(t) (m^2): 1e-4 is a 1 cm tolerance. Why not 1e-6 (1 mm):
    the reach's end, where the hand holds still while the gripper closes, sits at the floor in
    every demo, so at 1 mm a reach goal error outweighed the same error of the approach 25-fold;
    trained on the recipe's data for 800 steps the approach goal stayed 15.7 cm off and the reach
    13.7 cm, against 4.5 and 2.6 cm at 1 cm (recipes.learning_probe, inner_steps=0)."""
    covariance_of: str = "residual"
    """Sigma_c(t) of what the skill's DMP does not explain in each demo ("residual"), or of the
    demos' positions ("position"); SkillRepertoire.from_demos says why residual."""
    identity_covariance: bool = False
    """MiLa-NoWeight: Sigma_c(t) replaced by the identity in the loss."""
    covariance_log_det: bool = True
    """Add log det Sigma_c(t) to Eq. 6's Mahalanobis terms (the Gaussian negative log-likelihood,
    primitives/loss.py says why): without it the learned durations stretch the wide skills over
    the demo and push the tight ones (approach, push) past its end. No effect with the identity."""

    # ------------------------------------------------------------------ network
    image_size: int = 64
    encoder: str = "keypoints"
    """"keypoints" (spatial softmax) or "flatten" (policies/encoder.py compares them)."""
    encoder_channels: list[int] = field(default_factory=lambda: [32, 32, 64, 64])
    encoder_keypoints: int = 32
    embedding_dim: int = 64
    head_hidden_dim: int = 128
    workspace_low: list[float] = field(default_factory=lambda: [0.20, -0.36, 0.012])
    workspace_high: list[float] = field(default_factory=lambda: [0.72, 0.36, 0.45])
    max_duration_factor: float = 3.0
    """A predicted duration stays within [prior / f, prior * f] of the skill's mean demo duration."""

    # ------------------------------------------------------------------ meta-learning
    inner_lr: float = 0.003
    """On a fresh network one inner step on a test demo took Eq. 6 from 31.8 to 17.3 at 0.003; at
    0.01 to 43.3 and at 0.1 to 91.7 (the durations ran to their bound)."""
    learn_inner_lr: bool = False
    """Meta-SGD (Li et al. 2017): every element of the adapted parameters gets its own inner step
    size, starting at inner_lr and meta-learned by the outer loss, so one step can move, say, the
    goal's height more than its lateral position. Saved in the checkpoint; off keeps MAML's one
    inner_lr."""
    inner_steps: int = 1
    first_order: bool = False
    """First-order MAML: cheaper, but the goal-image embedding (used only by the inner step)
    then gets no outer gradient and stays at its initialisation."""
    adapt_scope: str = "head"
    """Parameters the inner step adapts: "head" (the goal and duration heads) or "all" (encoder
    and goal embedding too). Why head: a second-order step at batch 8 took 0.47 s against 0.96 s
    for "all" on the recipe's data, so twice the steps fit the 60 minutes, and the encoder is
    still meta-trained by the outer loss."""
    loss_scale: float | None = None
    """Eq. 6 is multiplied by this, so the inner step's size means the same with and without
    Sigma: default 0.1 with the covariance (Mahalanobis terms of ~1e2 where the demos agree to
    the 1 cm floor) and 10 with the identity (squared metres, ~1e-2). It changes no optimum of
    Eq. 6 itself, only its balance against the duration terms below."""
    duration_loss_weight: float = 1.0
    """Weight of ((sum_c tau_c - T) / T)^2 (T the demo's length, no segmentation needed) added to
    the scaled Eq. 6; 0 gives the paper's Eq. 6 alone. Why: Sigma_c is evaluated at t / tau_c, so
    Eq. 6 can be lowered by moving demo samples into low-precision stretches (the held end of the
    last skill) instead of fitting them; on the tiny test data lerobot-train with 0 shrank every
    duration to its lower bound within 50 steps (3.5 s planned for 10 s demos)."""
    duration_prior_weight: float = 0.0
    """Weight of a log-normal prior on each tau_c from the skills dataset's durations
    (meta_learning.duration_prior_loss). Why it existed: while the goals are still wrong, Eq. 6
    is far cheaper where Sigma is wide (reach, place) than where it is tight (approach, push at
    one height), and stretching the wide skills over the whole demo moves the tight ones past
    its end (one inner step at inner_lr 0.1 on a fresh network multiplied the taus by 3). The
    segmentation target below does that job per demo; this prior pulls every demo towards the
    same mean durations, which is what a trained network ended up predicting."""
    segment_duration_weight: float = 1.0
    """Weight of the fit of each tau_c to the durations at which the repertoire explains that
    demo best (meta_learning.segment_duration_loss, primitives.segment_demo, inferred once per
    episode from its trajectory; no label is read). Why: trained on Eq. 6 alone the network
    predicted the same durations for every episode (subtask ends 1.8 / 4.0-4.3 / 5.0-5.3 /
    7.0-7.4 s against the demos' 1.6-2.5 / 4.7-5.7 / 5.8-7.2 / 7.8-10.5 s), so the approach's
    glance and window fell on the end of the place and its goal was learned 13-25 cm off. 0
    turns it off (with --policy.eq6_timing=predicted and --policy.segment_goal_weight=0: the
    paper's loss)."""
    eq6_timing: str = "segmented"
    """Which durations place the rollouts of Eq. 6 on the demo: "predicted" (the paper) or
    "segmented" (the demo's inferred ones, so each goal is compared with its own skill's stretch
    whatever the predicted durations; these are then fitted by the segmentation term alone)."""
    segment_duration_log_std: float = 0.1
    """The segmentation fit's scale in log-duration: a duration 10% off costs 1."""
    segment_goal_weight: float = 1.0
    """Weight of the fit of each goal g_c to where the demo is at the end of skill c in the
    inferred segmentation (meta_learning.segment_goal_loss; no label is read), beside Eq. 6; 0 is
    Eq. 6 alone. Why: Eq. 6's own optimum, goals free per demo with the inferred durations, lies
    0.5 / 0.8 / 0.7 / 0.3 cm from those end points (median over 30 training demos), yet the
    network trained without this term stayed 1.1 / 2.2 / 2.0 / 1.4 cm away, and its training goal
    error stopped falling after about 2500 steps; the grasp needs about 1 cm. With weight 1 and the
    same 5607 steps on the same 450 demos, the held-out adapted glance errors went 1.5 / 2.6 /
    2.3 / 1.2 -> 1.1 / 1.9 / 1.9 / 1.0 cm, and success on 50 held-out episodes 54 -> 72% clean,
    38 -> 50% occluded, 46 -> 52% perturbed (recipes.mila_targets, one training run each)."""
    segment_goal_std_m: float = 0.01
    """The goal fit's scale: a goal this far from the segment's end costs 1."""
    pairing_seed: int = 0
    exclude_episodes: list[int] = field(default_factory=list)
    """Training episodes MiLa ignores (too short, or the only demo of their task). The policy
    sees the dataset's metadata, not --dataset.episodes, so excluding is said here; a frame the
    sampler still draws from an excluded episode stands for a random included one."""
    max_segmentation_cost_ratio: float = 5.0
    """Meta-training leaves out the demos whose segmentation cost (Eq. 6's weighted cost of
    their best one-pass-per-skill segmentation) is above this multiple of the dataset's median:
    demos the repertoire cannot explain, such as a re-grasp, whose inferred goals are wrong.
    Why 5: on the recipe's 180 meta demos the costs' median is 314, the 169 lowest stay below
    1000 and the 11 highest (6 to 56 times the median, long episodes of 110-268 frames,
    re-grasps among them) lie above 1800; on 450 demos it left out 28. A task keeps at least 2 demos. 0 keeps every demo."""
    min_frames_per_subtask: int = 3
    """A training episode needs at least this many frames per subtask."""

    # ------------------------------------------------------------------ acting
    settle_s: float = 0.5
    """Time given to the skill's end-of-skill gripper command before the next glance."""
    goal_tolerance_m: float = 0.01
    """A skill ends (its end-of-skill gripper command is issued) once tau has passed and the arm
    is this close to its goal, or max_overrun_s after tau at the latest."""
    max_overrun_s: float = 1.5
    resync_m: float = 0.05
    """The DMP integrates the commanded point, which leads the hand as the demos' commands did;
    when the arm is pulled further than this from it (a push on the arm), the DMP restarts from
    the measured position (policies/mila/planner.py says why)."""
    adaptation_steps: int | None = None
    """Inner steps on a one-shot demo at evaluation (default: inner_steps). More than
    meta-training took diverge: on a checkpoint meta-trained with one step, the held-out adapted
    reach goal's median error was 1.2 cm after 1 step, 13.9 cm after 2 and 34-35 cm after 3 to 10
    (recipes.glance_errors' glances, 50 seeds, session 11); halving or doubling inner_lr at
    evaluation alone gave 1.4 and 1.7 cm."""
    clear_view_wait_s: float = 4.0
    """A glance that is due waits, the arm holding still, while the camera's view is covered
    (policies/clear_view.py), for at most this long, and then glances anyway; 0 never waits. Why
    4 s: the benchmark's forearm covers the view for 1-3 s plus half a second in and half a
    second out. A clear view is judged by the colours of the one-shot dataset's frames, so a
    glance never waits without --policy.adaptation_repo_id, nor for a task without a demo there
    (its object's colours are unknown)."""
    clear_view_max_unseen: float = 0.005
    """The view counts as covered when more than this share of its pixels (in solid patches) has
    a colour that no frame of the one-shot dataset has (policies/clear_view.py has the
    measurements: at most 0.001 in clear views of the benchmark)."""

    # ------------------------------------------------------------------ training
    optimizer_lr: float = 1e-3
    optimizer_lr_end: float | None = 1e-4
    """The learning rate falls along a cosine from optimizer_lr to this over the run (LeRobot's
    cosine schedule, scaled to --steps); None keeps it constant. Why: at a constant 1e-3 the
    training goal error flattened over the last quarter of the recipe's run (1.5 -> 1.3 cm over
    its last 1400 of 5470 steps), while the grasp needs about 1 cm. Not measured on its own: it
    came in with 2.5 times the demos (issue 5's notes)."""
    optimizer_weight_decay: float = 0.0
    torch_threads: int = 1
    """torch.set_num_threads when the policy is built (0 leaves torch's default): on a busy
    small machine more threads are slower for these small tensors."""

    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)

    def __post_init__(self):
        super().__post_init__()
        n = len(self.skill_names)
        for name in ("skill_gripper_during", "skill_gripper_at_end", "skill_loss_weights"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"--policy.{name} needs one value per skill {self.skill_names}, got {getattr(self, name)}")
        self.skill_specs  # validates names and values
        try:
            check_tied_dims(self.tied_dims, 3)
        except ValueError as err:
            raise ValueError(f"--policy.tied_dims: {err} (e.g. [[0,1]], or [] for none)") from None
        if len(self.workspace_low) != 3 or len(self.workspace_high) != 3 or any(
            lo >= hi for lo, hi in zip(self.workspace_low, self.workspace_high)):
            raise ValueError("--policy.workspace_low/high must be 3 values each with low < high")
        if len(self.ee_position_indices) != 3:
            raise ValueError("--policy.ee_position_indices must name the 3 state indices of the end-effector xyz")
        if self.covariance_of not in ("residual", "position"):
            raise ValueError(f"--policy.covariance_of={self.covariance_of!r}: choose residual or position")
        if self.encoder not in ENCODERS:
            raise ValueError(f"--policy.encoder={self.encoder!r}: choose one of {ENCODERS}")
        if self.adapt_scope not in ADAPT_SCOPES:
            raise ValueError(f"--policy.adapt_scope={self.adapt_scope!r}: choose one of {ADAPT_SCOPES}")
        if self.clear_view_wait_s < 0 or not 0 < self.clear_view_max_unseen < 1:
            raise ValueError("--policy.clear_view_wait_s must be >= 0 and --policy.clear_view_max_unseen in (0, 1), "
                             f"got {self.clear_view_wait_s} and {self.clear_view_max_unseen}")
        if self.inner_steps < 0 or (self.adaptation_steps is not None and self.adaptation_steps < 0):
            raise ValueError("--policy.inner_steps and --policy.adaptation_steps must be >= 0")
        if self.image_size < 16:
            raise ValueError(f"--policy.image_size={self.image_size} is too small (>= 16)")
        if self.fps <= 0:
            raise ValueError(f"--policy.fps must be > 0, got {self.fps}")
        if self.eq6_timing not in ("predicted", "segmented"):
            raise ValueError(f"--policy.eq6_timing={self.eq6_timing!r}: choose predicted or segmented")
        if self.eq6_timing == "segmented" and self.segment_duration_weight <= 0:
            raise ValueError("--policy.eq6_timing=segmented needs the segmentation: --policy.segment_duration_weight > 0")
        self.check_learning_rates()
        if self.max_segmentation_cost_ratio != 0 and not self.max_segmentation_cost_ratio > 1:
            raise ValueError("--policy.max_segmentation_cost_ratio must be 0 (keep every demo) or > 1 (a multiple "
                             f"of the median cost), got {self.max_segmentation_cost_ratio}")
        if self.segment_goal_weight < 0 or not self.segment_goal_std_m > 0:
            raise ValueError("--policy.segment_goal_weight must be >= 0 and --policy.segment_goal_std_m > 0, "
                             f"got {self.segment_goal_weight} and {self.segment_goal_std_m}")
        if self.segment_goal_weight > 0 and self.segment_duration_weight <= 0:
            raise ValueError("--policy.segment_goal_weight needs the segmentation: --policy.segment_duration_weight > 0, "
                             "or --policy.segment_goal_weight=0")
        if self.segment_duration_weight < 0 or not self.segment_duration_log_std > 0:
            raise ValueError("--policy.segment_duration_weight must be >= 0 and --policy.segment_duration_log_std > 0, "
                             f"got {self.segment_duration_weight} and {self.segment_duration_log_std}")

    @property
    def skill_specs(self) -> tuple[SkillSpec, ...]:
        return tuple(
            SkillSpec(name, gripper_during=d, gripper_at_end=e, loss_weight=w)
            for name, d, e, w in zip(self.skill_names, self.skill_gripper_during, self.skill_gripper_at_end,
                                     self.skill_loss_weights, strict=True)
        )

    @property
    def effective_loss_scale(self) -> float:
        if self.loss_scale is not None:
            return float(self.loss_scale)
        return 10.0 if self.identity_covariance else 0.1

    @property
    def dt(self) -> float:
        return 1.0 / self.fps

    @property
    def n_adaptation_steps(self) -> int:
        return self.inner_steps if self.adaptation_steps is None else self.adaptation_steps

    # ------------------------------------------------------------------ LeRobot's contract

    def validate_features(self) -> None:
        features = self.input_features or {}
        if self.image_key not in features or features[self.image_key].type is not FeatureType.VISUAL:
            cameras = [k for k, f in features.items() if f.type is FeatureType.VISUAL]
            raise ValueError(
                f"MiLa needs the camera {self.image_key!r} among the inputs, but the dataset/env provides "
                f"cameras {cameras}: record the top camera, or name yours with --policy.image_key=<key>"
            )
        state = features.get(self.state_key)
        if state is None or state.type is not FeatureType.STATE:
            raise ValueError(
                f"MiLa needs the robot state {self.state_key!r} (end-effector xyz at indices "
                f"{self.ee_position_indices}) among the inputs, but the inputs are {sorted(features)}: "
                "record the state, or name it with --policy.state_key=<key>"
            )
        if state.shape[-1] <= max(self.ee_position_indices):
            raise ValueError(
                f"{self.state_key!r} has shape {tuple(state.shape)} but --policy.ee_position_indices="
                f"{self.ee_position_indices} point past it: set the indices of the end-effector xyz"
            )


@PreTrainedConfig.register_subclass("mila_noweight")
@dataclass
class MilaNoWeightConfig(MilaConfig):
    """The MiLa-NoWeight ablation: MiLa with Sigma_c(t) = identity in the loss."""

    identity_covariance: bool = True
