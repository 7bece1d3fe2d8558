"""LeRobot's view of the benchmark: ``--env.type=mila_panda --env.task=<variant>``."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_mila.envs.panda_env import AGENT_POS_NAMES, CONTROL_HZ, VARIANTS

GYM_NAMESPACE = "lerobot_mila"


def gym_id_for(variant: str) -> str:
    return f"{GYM_NAMESPACE}/MilaPanda-{variant}-v0"


@EnvConfig.register_subclass("mila_panda")
@dataclass
class MilaPandaEnvConfig(EnvConfig):
    """Reach-grasp, place in basket, push basket onto marker with a Franka Panda (MuJoCo).

    task: clean | occlusion | perturbation | occlusion_perturbation.
    object_set: train | test | path of a YAML/JSON object set.
    privileged: add observation.subtask_index and observation.goal_images, the active subtask and
    the demonstrator's goal image of each subtask of this episode (envs/privileged.py), which the
    baselines gcbc and maml need at evaluation. MiLa never uses them.
    episode_log: a .jsonl file; each finished episode appends its seed, object, success,
    misplacement, stages reached and the hand path's mean squared jerk (envs/episode_log.py).
    """

    task: str | None = "clean"
    fps: int = CONTROL_HZ
    episode_length: int = 300
    object_set: str = "train"
    observation_height: int = 128
    observation_width: int = 128
    occlusion_rate_per_min: float = 8.0
    occlusion_coverage_min: float = 0.3
    occlusion_coverage_max: float = 1.0
    perturbation_rate_per_min: float = 6.0
    perturbation_displacement_min_m: float = 0.05
    perturbation_displacement_max_m: float = 0.15
    privileged: bool = False
    episode_log: str | None = None
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(AGENT_POS_NAMES),)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "pixels/top": f"{OBS_IMAGES}.top",
        }
    )

    def __post_init__(self):
        if self.task not in VARIANTS:
            raise ValueError(f"--env.task={self.task!r} is not a variant of mila_panda: choose one of {list(VARIANTS)}")
        if self.fps != CONTROL_HZ:
            raise ValueError(f"--env.fps={self.fps}: the mila_panda env runs at {CONTROL_HZ} Hz only; drop the flag")
        if self.episode_length < 1:
            raise ValueError(f"--env.episode_length={self.episode_length} must be a positive number of steps")
        if not 0.0 <= self.occlusion_coverage_min <= self.occlusion_coverage_max <= 1.0:
            raise ValueError("occlusion coverage needs 0 <= --env.occlusion_coverage_min <= --env.occlusion_coverage_max <= 1")
        if not 0.0 < self.perturbation_displacement_min_m <= self.perturbation_displacement_max_m:
            raise ValueError("perturbation displacement needs 0 < min <= max (metres)")
        self.features["pixels/top"] = PolicyFeature(
            type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
        )

    @property
    def package_name(self) -> str:
        return "lerobot_mila.envs"

    @property
    def gym_id(self) -> str:
        return gym_id_for(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {
            "object_set": self.object_set,
            "image_height": self.observation_height,
            "image_width": self.observation_width,
            "episode_length": self.episode_length,
            "max_episode_steps": self.episode_length,
            "privileged": self.privileged,
            "episode_log": self.episode_log,
            "occlusion": {
                "rate_per_min": self.occlusion_rate_per_min,
                "coverage": (self.occlusion_coverage_min, self.occlusion_coverage_max),
            },
            "perturbation": {
                "rate_per_min": self.perturbation_rate_per_min,
                "displacement_m": (self.perturbation_displacement_min_m, self.perturbation_displacement_max_m),
            },
        }
