"""Fixtures for the primitives tests (data in primitives_synthetic.py)."""

from __future__ import annotations

import numpy as np
import pytest
from primitives_synthetic import DT, skill_demo_set

from lerobot_mila.primitives import DEFAULT_SKILL_SPECS, SkillRepertoire


@pytest.fixture(scope="session")
def skill_demos() -> dict[str, list[np.ndarray]]:
    return skill_demo_set(np.random.default_rng(0))


@pytest.fixture(scope="session")
def repertoire(skill_demos) -> SkillRepertoire:
    return SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, skill_demos, dt=DT)
