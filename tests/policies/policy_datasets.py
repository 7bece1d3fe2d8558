"""Tiny datasets in the benchmark's layout, recorded from the scripted demonstrator, for the
MiLa policy tests (stand-in for lerobot_mila/data/collect.py until it exists).

Three datasets, as the policy expects them:
- meta-training: one task per object, a few whole unsegmented episodes per task;
- skills: tasks "skill: reach", "skill: place", "skill: approach", "skill: push", one skill
  alone per episode (cut from expert episodes by the demonstrator's own motion primitives, which
  is how a skills dataset is recorded; the first of each skill fits the DMP, the others the
  covariance);
- one-shot: one episode of a held-out object.
`subtask_index` is written like the real collector does; MiLa must never read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_mila.data.collection.segments import clean_skill_runs
from lerobot_mila.data.rollout import EpisodeRecord, run_expert_episode
from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.envs.objects import load_object_set
from lerobot_mila.primitives import DEFAULT_SKILL_SPECS

FPS = 10
IMAGE_SIZE = 32
SKILLS = tuple(spec.name for spec in DEFAULT_SKILL_SPECS)  # the demonstrator's Primitive 0..3


def features(image_size: int = IMAGE_SIZE) -> dict:
    return {
        "observation.images.top": {"dtype": "video", "shape": (image_size, image_size, 3),
                                   "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (11,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
        "subtask_index": {"dtype": "int64", "shape": (1,), "names": None},
    }


def record_episodes(object_set: str, objects_and_seeds: list[tuple[str, int]], image_size: int = IMAGE_SIZE) -> list[EpisodeRecord]:
    env = MilaPandaEnv(task="clean", object_set=object_set, image_height=image_size, image_width=image_size)
    try:
        records = []
        for name, seed in objects_and_seeds:
            record = run_expert_episode(env, seed=seed, options={"object": name})
            runs, why = clean_skill_runs(np.asarray(record.primitives))
            if not record.success or not runs:
                # The skills set is cut from these episodes: each primitive must run once, in order.
                raise RuntimeError(f"expert episode seed={seed} object={name!r} is not a clean demo: success "
                                   f"{record.success} ({record.failure_reason}) {why}")
            records.append(record)
        return records
    finally:
        env.close()


@dataclass
class Segment:
    """Frames [start, stop) of one record, written as one episode with `task`."""

    record: EpisodeRecord
    task: str
    start: int = 0
    stop: int | None = None


def write_dataset(root: Path, repo_id: str, segments: list[Segment], image_size: int = IMAGE_SIZE,
                  drop_keys: tuple[str, ...] = ()) -> LeRobotDataset:
    feats = {k: v for k, v in features(image_size).items() if k not in drop_keys}
    dataset = LeRobotDataset.create(repo_id, fps=FPS, features=feats, root=root, use_videos=True)
    for seg in segments:
        stop = len(seg.record) if seg.stop is None else seg.stop
        for i in range(seg.start, stop):
            frame = {
                "observation.images.top": seg.record.frames[i],
                "observation.state": np.asarray(seg.record.states[i], dtype=np.float32),
                "action": np.asarray(seg.record.actions[i], dtype=np.float32),
                "subtask_index": np.array([seg.record.skills[i]], dtype=np.int64),
                "task": seg.task,
            }
            for key in drop_keys:
                frame.pop(key, None)
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return dataset


def skill_segments(record: EpisodeRecord) -> list[Segment]:
    primitives = np.asarray(record.primitives)
    segments = []
    for k, name in enumerate(SKILLS):
        where = np.flatnonzero(primitives == k)
        segments.append(Segment(record, f"skill: {name}", int(where[0]), int(where[-1]) + 1))
    return segments


@dataclass
class PolicyDatasets:
    root: Path
    train_records: list[EpisodeRecord]
    oneshot_records: list[EpisodeRecord]
    extra_records: list[EpisodeRecord]

    @property
    def train_root(self) -> Path:
        return self.root / "meta_train"

    @property
    def skills_root(self) -> Path:
        return self.root / "skills"

    @property
    def oneshot_root(self) -> Path:
        return self.root / "oneshot"


TRAIN_REPO, SKILLS_REPO, ONESHOT_REPO = "local/mila_meta_train", "local/mila_skills", "local/mila_oneshot"


def build_policy_datasets(root: Path) -> PolicyDatasets:
    """2 train objects x 2 demos, a skills set of 6 demos per skill, 1 one-shot demo (~40 s)."""
    # Seeds whose expert episodes are clean (a pink cylinder slips out of the hand on seeds 0 and
    # 10, and on the layouts of session 11 is grasped twice on 30 and 40).
    train = record_episodes("train", [("pink cylinder", 20), ("pink cylinder", 50), ("orange sphere", 2), ("orange sphere", 12)])
    extra = record_episodes("train", [("orange sphere", 22), ("orange sphere", 32)])
    oneshot = record_episodes("test", [(load_object_set("test")[0].name, 3)])
    data = PolicyDatasets(root=root, train_records=train, oneshot_records=oneshot, extra_records=extra)
    write_dataset(data.train_root, TRAIN_REPO, [Segment(r, r.task) for r in train])
    skill_episodes = [seg for r in train + extra for seg in skill_segments(r)]
    # Group by skill so each skill's first episode is the one that fits its DMP.
    skill_episodes.sort(key=lambda s: SKILLS.index(s.task.removeprefix("skill: ")))
    write_dataset(data.skills_root, SKILLS_REPO, skill_episodes)
    write_dataset(data.oneshot_root, ONESHOT_REPO, [Segment(r, r.task) for r in oneshot])
    return data


# ---------------------------------------------------------------------- policies on these datasets

def mila_config(data: PolicyDatasets, cache: Path, policy_type: str = "mila", **overrides):
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_mila  # noqa: F401  (registers the configs)

    values = dict(device="cpu", push_to_hub=False, skills_repo_id=SKILLS_REPO, skills_root=str(data.skills_root),
                  image_size=32, frame_cache_dir=str(cache))
    values.update(overrides)
    return PreTrainedConfig.get_choice_class(policy_type)(**values)


def dataset_meta(root: Path, repo_id: str = TRAIN_REPO):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    return LeRobotDatasetMetadata(repo_id, root=root)


def make_training_policy(data: PolicyDatasets, cache: Path, policy_type: str = "mila", seed: int = 0,
                         train_root: Path | None = None, **overrides):
    """The policy as lerobot-train creates it (make_policy with the dataset's metadata)."""
    import torch
    from lerobot.policies.factory import make_policy

    torch.manual_seed(seed)
    meta = dataset_meta(train_root or data.train_root)
    return make_policy(mila_config(data, cache, policy_type, **overrides), ds_meta=meta)


def policy_input(frame: np.ndarray, state: np.ndarray, task: str) -> dict:
    """One env observation (an HxWx3 uint8 frame, the agent_pos vector) as lerobot-eval hands it
    to the policy: a batch of one, the image as floats in [0, 1], channels first."""
    import torch

    return {"observation.images.top": torch.from_numpy(frame).permute(2, 0, 1).float().div(255.0).unsqueeze(0),
            "observation.state": torch.from_numpy(np.asarray(state, dtype=np.float32)).unsqueeze(0), "task": [task]}


def observations(record: EpisodeRecord, steps: int):
    """The env's observations of a recorded episode as lerobot-eval hands them to the policy."""
    for i in range(min(steps, len(record.frames))):
        yield policy_input(record.frames[i], record.states[i], record.task)
