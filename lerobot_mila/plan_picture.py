"""Picture of a MiLa episode: the planned DMP paths (one per glance) against the executed end-effector path.

Left: top view (x, y); right: z over time. Each subtask has its colour; planned paths are dashed,
from the glance's start to the predicted goal (cross), executed paths solid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_mila.policy_rollout import PolicyEpisode

SKILL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:red")


def plan_picture(episode: PolicyEpisode, path: str | Path, title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 4.6))
    ee, skills = episode.ee_path, episode.skills
    t = np.arange(len(ee)) * episode.dt
    names = {p.skill: p.skill_name for p in episode.plans}
    for skill in sorted(set(skills.tolist())):
        if skill < 0:
            continue
        colour = SKILL_COLOURS[skill % len(SKILL_COLOURS)]
        mask = skills == skill
        # Executed: the steps under this skill (plus the next one, so the pieces join up).
        idx = np.flatnonzero(mask)
        idx = np.unique(np.concatenate([idx, np.minimum(idx + 1, len(ee) - 1)]))
        label = names.get(skill, f"skill {skill}")
        top.plot(ee[idx, 0], ee[idx, 1], "-", color=colour, lw=2, label=f"{label}: executed")
        side.plot(t[idx], ee[idx, 2], "-", color=colour, lw=2, label=f"{label}: executed")
    for k, plan in enumerate(episode.plans):
        colour = SKILL_COLOURS[plan.skill % len(SKILL_COLOURS)]
        label = f"{plan.skill_name}: planned" if all(p.skill != plan.skill for p in episode.plans[:k]) else None
        top.plot(plan.path[:, 0], plan.path[:, 1], "--", color=colour, lw=1.3, label=label)
        top.plot(*plan.goal[:2], "x", color=colour, ms=9, mew=2)
        tp = plan.step * episode.dt + np.arange(len(plan.path)) * episode.dt
        side.plot(tp, plan.path[:, 2], "--", color=colour, lw=1.3, label=label)
        side.axvline(plan.step * episode.dt, color=colour, lw=0.6, alpha=0.5)
    if len(ee):
        top.plot(*ee[0, :2], "ko", ms=5, label="start")
    top.set_xlabel("x (m)"), top.set_ylabel("y (m)"), top.set_aspect("equal", adjustable="datalim")
    top.set_title("top view"), top.grid(alpha=0.3)
    side.set_xlabel("time (s)   (thin lines: glances)"), side.set_ylabel("z (m)"), side.set_title("height")
    side.grid(alpha=0.3)
    top.legend(fontsize=7, loc="best")
    if title is None:
        title = (f"MiLa, {episode.variant}: {episode.object_name} (seed {episode.seed}) - "
                 f"{'success' if episode.success else 'failure'}")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
