"""What a collection is: its inputs, checked, and the layout of the dataset it writes.

The kinds of dataset and their defaults (:data:`KIND_DEFAULTS`), the constants of the dataset
layout (fps, feature names, robot type, the env's time limit), :func:`dataset_features`,
:class:`CollectionSpec` (two runs with equal specs write the same dataset) and :func:`make_spec`,
which checks every input before anything runs, and the two errors a collection can stop with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lerobot_mila.envs import AGENT_POS_NAMES, VARIANTS
from lerobot_mila.envs.objects import ObjectSetError, load_object_set
from lerobot_mila.envs.panda_env import CONTROL_HZ, MAX_IMAGE_SIZE, MIN_IMAGE_SIZE
from lerobot_mila.primitives import DEFAULT_SKILL_SPECS

if TYPE_CHECKING:
    from lerobot_mila.data.collection.summary import CollectionSummary

KINDS = ("meta", "one-shot", "skills")
SKILL_NAMES = tuple(spec.name for spec in DEFAULT_SKILL_SPECS)  # reach, place, push
SKILL_TASKS = tuple(f"skill: {name}" for name in SKILL_NAMES)
FPS = CONTROL_HZ
IMAGE_KEY = "observation.images.top"
ACTION_NAMES = ["x", "y", "z", "gripper"]
MAX_EPISODE_STEPS = 300  # the env's default time limit
ROBOT_TYPE = "franka_panda"


@dataclass(frozen=True)
class KindDefaults:
    object_set: str
    episodes: int
    repo_id: str
    what: str


KIND_DEFAULTS = {
    "meta": KindDefaults("train", 10, "local/mila_panda_meta", "unsegmented long-horizon demonstrations, N per object"),
    "one-shot": KindDefaults("test", 1, "local/mila_panda_one_shot", "one demonstration per held-out object"),
    "skills": KindDefaults("train", 6, "local/mila_panda_skills", "per skill, one episode of that skill alone"),
}


def dataset_features(image_height: int, image_width: int) -> dict:
    """The features of every collected dataset (the layout the policies rely on)."""
    return {
        IMAGE_KEY: {
            "dtype": "video",
            "shape": (image_height, image_width, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (len(AGENT_POS_NAMES),), "names": list(AGENT_POS_NAMES)},
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)},
        "subtask_index": {"dtype": "int64", "shape": (1,), "names": None},
    }


class CollectionError(RuntimeError):
    """A collection stopped because an episode failed to run; complete episodes are kept."""

    def __init__(self, message: str, summary: CollectionSummary | None = None):
        super().__init__(message)
        self.summary = summary


class CollectionInterrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the collection; the dataset holds every complete episode."""

    def __init__(self, message: str, summary: CollectionSummary | None = None):
        super().__init__(message)
        self.summary = summary


@dataclass(frozen=True)
class CollectionSpec:
    """What a collection is; two runs with equal specs write the same dataset."""

    kind: str
    object_set: str  # as given: a built-in name or the absolute path of a file
    objects: tuple[str, ...]
    variant: str
    image_height: int
    image_width: int
    seed: int
    episodes: int  # per object (meta, one-shot) or per skill (skills)
    max_episode_steps: int = MAX_EPISODE_STEPS

    @property
    def n_groups(self) -> int:
        """Attempts form groups that each need `episodes` successes: one per object, or one for skills."""
        return 1 if self.kind == "skills" else len(self.objects)

    def group_of(self, index: int) -> int:
        return index % self.n_groups

    def object_of(self, index: int) -> str:
        return self.objects[index % len(self.objects)]

    @property
    def target_episodes(self) -> int:
        return self.episodes * (len(SKILL_NAMES) if self.kind == "skills" else len(self.objects))

    @property
    def max_failures_per_group(self) -> int:
        return 10 + 2 * self.episodes

    def parameters(self) -> dict:
        return {**asdict(self), "objects": list(self.objects)}


def parse_image_size(value: str | int | tuple[int, int]) -> tuple[int, int]:
    """``128`` or ``"128"`` (square) or ``"96x128"`` (height x width)."""
    if isinstance(value, tuple):
        height, width = value
    elif isinstance(value, (int, np.integer)):
        height = width = int(value)
    else:
        text = str(value).lower().strip()
        try:
            height, width = (int(p) for p in text.split("x")) if "x" in text else (int(text), int(text))
        except ValueError:
            raise ValueError(
                f"image size {value!r} is not a size: give one number for a square image (--image-size 128) "
                "or HEIGHTxWIDTH (--image-size 96x128)"
            ) from None
    for name, size in (("height", height), ("width", width)):
        if not MIN_IMAGE_SIZE <= size <= MAX_IMAGE_SIZE:
            raise ValueError(
                f"image {name} {size} is not supported by the env: use an image size between {MIN_IMAGE_SIZE} "
                f"and {MAX_IMAGE_SIZE} pixels (for example --image-size 128)"
            )
    return int(height), int(width)


def make_spec(
    kind: str,
    *,
    episodes: int | None = None,
    object_set: str | Path | None = None,
    variant: str = "clean",
    image_size: str | int | tuple[int, int] = 128,
    seed: int = 0,
) -> CollectionSpec:
    """Check every input before anything runs; each error names the fix."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind of dataset {kind!r}: choose one of {', '.join(KINDS)}")
    defaults = KIND_DEFAULTS[kind]
    episodes = defaults.episodes if episodes is None else episodes
    per = "per skill" if kind == "skills" else "per object"
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(
            f"--episodes {episodes!r}: the number of episodes {per} must be a positive integer "
            f"(for example --episodes {defaults.episodes})"
        )
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}: choose --variant from {', '.join(VARIANTS)}")
    if kind == "skills" and variant != "clean":
        raise ValueError(
            f"skills demonstrations are cut from clean episodes (a push or an occlusion would be part of the "
            f"skill's demonstration); drop --variant {variant} for the skills set"
        )
    object_set = defaults.object_set if object_set is None else str(object_set)
    try:
        objects = load_object_set(object_set)
    except ObjectSetError as err:
        raise ValueError(
            f"{err}. Use --object-set train or --object-set test (the built-in sets), or the path of a YAML/JSON "
            "list of objects (see lerobot_mila/envs/objects/train.yaml)."
        ) from None
    if object_set not in ("train", "test"):
        object_set = str(Path(object_set).resolve())  # workers and --resume may run from elsewhere
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"--seed {seed!r} must be a non-negative integer")
    height, width = parse_image_size(image_size)
    return CollectionSpec(
        kind=kind,
        object_set=object_set,
        objects=tuple(o.name for o in objects),
        variant=variant,
        image_height=height,
        image_width=width,
        seed=int(seed),
        episodes=int(episodes),
    )
