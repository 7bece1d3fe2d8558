"""Opening the datasets MiLa reads besides the training one: the skills dataset (fits the
skill repertoire) and the one-shot dataset (adaptation at evaluation). A local `root` is read
as is; with only a repo id, LeRobot fetches it from the hub (or the server named by HF_ENDPOINT)."""

from __future__ import annotations

import logging

import numpy as np

from lerobot_mila.primitives import SkillRepertoire
from lerobot_mila.primitives.dmp import DMPConfig

from lerobot_mila.policies.dataset_files import check_feature, describe, episode_tasks, open_dataset_meta, read_columns

from .episode_index import MilaDataError

logger = logging.getLogger(__name__)

MIN_SKILL_DEMOS = 3  # 1 fits the DMP, >= 2 fit the covariance


def empty_repertoire(config) -> SkillRepertoire:
    """A repertoire of the configured shapes (filled by `fit_repertoire` or a checkpoint)."""
    return SkillRepertoire(config.skill_specs, dim=3, dmp_config=DMPConfig(n_basis=config.dmp_n_basis),
                           n_components=config.covariance_components, eig_floor=config.covariance_eig_floor,
                           dt=config.dt)


def skill_demos_from_meta(meta, config) -> dict[str, list[np.ndarray]]:
    """Per configured skill, the action xyz of its episodes, in episode order."""
    check_feature(meta, "action", "action", "the dataset's action feature")
    if int(meta.fps) != int(config.fps):
        raise MilaDataError(
            f"skills {describe(meta)} is recorded at {meta.fps} fps but --policy.fps={config.fps}: "
            "record the skills at the policy's rate"
        )
    tasks = episode_tasks(meta)
    actions = read_columns(meta, ["action"])
    wanted = {config.skills_task_format.format(name=name): name for name in config.skill_names}
    demos: dict[str, list[np.ndarray]] = {name: [] for name in config.skill_names}
    for episode in sorted(actions):
        name = wanted.get(tasks.get(episode, ""))
        if name is not None:
            demos[name].append(actions[episode]["action"][:, :3].astype(np.float64))
    present = sorted(set(tasks.values()))
    for task, name in wanted.items():
        if not demos[name]:
            raise MilaDataError(
                f"skills {describe(meta)} has no episode of skill {name!r} (task {task!r}); its tasks are "
                f"{present}. Record demos of that skill with task {task!r}, or configure "
                "--policy.skill_names / --policy.skills_task_format to match"
            )
        if len(demos[name]) < MIN_SKILL_DEMOS:
            raise MilaDataError(
                f"skills {describe(meta)} has {len(demos[name])} demo(s) of skill {name!r} (task {task!r}); "
                f"it needs at least {MIN_SKILL_DEMOS} (1 fits the DMP, the others its covariance; 6 "
                "recommended): record more demos of that skill"
            )
        for i, demo in enumerate(demos[name]):
            if len(demo) < 3:
                raise MilaDataError(
                    f"skills {describe(meta)}: demo {i} of skill {name!r} has {len(demo)} frame(s); a DMP "
                    "needs at least 3: re-record it"
                )
    return demos


def fit_repertoire(config) -> SkillRepertoire:
    if not config.skills_repo_id:
        raise MilaDataError(
            "MiLa builds its skill repertoire from a skills dataset when it is created for training: "
            "pass --policy.skills_repo_id=<repo id> (and --policy.skills_root=<path> for a local copy)"
        )
    meta = open_dataset_meta(config.skills_repo_id, config.skills_root, what="skills dataset",
                             flag="--policy.skills_repo_id", download_videos=False)
    demos = skill_demos_from_meta(meta, config)
    repertoire = SkillRepertoire.from_demos(
        config.skill_specs, demos, dt=config.dt, dmp_config=DMPConfig(n_basis=config.dmp_n_basis),
        n_components=config.covariance_components, eig_floor=config.covariance_eig_floor,
        tied_dims=tuple(tuple(group) for group in config.tied_dims), covariance_of=config.covariance_of,
    )
    logger.info("MiLa: skill repertoire fitted from %s: %s", describe(meta),
                {n: len(d) for n, d in demos.items()})
    return repertoire
