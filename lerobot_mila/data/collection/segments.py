"""What an attempt becomes in the dataset: its episodes (segments), or the reason it is dropped.

An attempt of the meta and one-shot sets gives one episode; one of the skills set gives one
episode per skill (reach, place, approach, push: the demonstrator's motion primitives), cut from
an expert episode whose primitives ran once each, in order; the hand's rest at the end, while
the basket comes to rest (Primitive.HOLD), belongs to no skill.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_mila.data.collection.attempt import AttemptResult
from lerobot_mila.data.collection.spec import SKILL_NAMES, SKILL_TASKS
from lerobot_mila.data.demonstrator import Primitive

@dataclass(frozen=True)
class Segment:
    task: str
    start: int
    end: int
    skill: str | None = None


def skill_runs(skills: np.ndarray) -> list[tuple[int, int, int]]:
    """(skill, start, end) for each contiguous run of the same skill."""
    runs = []
    start = 0
    for i in range(1, len(skills) + 1):
        if i == len(skills) or skills[i] != skills[start]:
            runs.append((int(skills[start]), start, i))
            start = i
    return runs


def clean_skill_runs(primitives: np.ndarray) -> tuple[list[tuple[int, int, int]], str]:
    """(skill, start, end) of each skill of an episode whose primitives ran once each, in order
    (the final hold left out), or ([], why not)."""
    runs = [run for run in skill_runs(primitives) if run[0] != Primitive.HOLD]
    order = [skill for skill, _, _ in runs]
    if order != list(range(len(SKILL_NAMES))):
        names = ",".join(Primitive(s).name.lower() for s in order)
        return [], (f"skills ran as {names}, not once each in order (a re-grasp or a second push): "
                    "not a clean skill demonstration")
    return runs, ""


def segments_for(kind: str, result: AttemptResult) -> tuple[list[Segment], str]:
    """The episodes an attempt gives (none for a failed one) and, if none, why."""
    if not result.success:
        return [], result.failure_reason or "the demonstrator did not solve the task"
    if kind != "skills":
        return [Segment(result.task, 0, len(result))], ""
    runs, reason = clean_skill_runs(result.primitives)
    return [Segment(SKILL_TASKS[s], a, b, SKILL_NAMES[s]) for s, a, b in runs], reason
