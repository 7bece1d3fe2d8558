"""Fixtures of the collection tests: a small object set and one collection with the real expert,
shared by the tests that only read it."""

from __future__ import annotations

import pytest

from collect_helpers import TWO_OBJECTS, write_object_set
from lerobot_mila.data.collect import collect


@pytest.fixture(scope="session")
def two_objects(tmp_path_factory):
    return write_object_set(tmp_path_factory.mktemp("objects") / "two.yaml", TWO_OBJECTS)


@pytest.fixture(scope="session")
def base_meta(tmp_path_factory, two_objects):
    """Meta set, 1 episode per object, 32 px, one worker; the demonstration of seed 1 is made to
    fail, so the second object's episode comes from its next seed (3)."""
    root = tmp_path_factory.mktemp("base") / "meta"
    summary = collect(
        "meta", object_set=two_objects, episodes=1, image_size=32, seed=0, root=root, workers=1,
        progress=False, _faults={1: "fail"},
    )
    return summary
