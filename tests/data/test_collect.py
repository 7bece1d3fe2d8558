"""Collection with the real scripted expert in the MuJoCo scene (32 px, few episodes)."""

from __future__ import annotations

import json
from importlib.metadata import entry_points

import numpy as np
import pytest

from collect_helpers import TWO_OBJECTS, assert_same_dataset, columns, episode_tasks, load
from lerobot_mila.data.collect import (
    SIDECAR,
    SKILL_TASKS,
    CollectionError,
    collect,
    main,
    read_sidecar,
)
from lerobot_mila.data.demonstrator import Primitive
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import AGENT_POS_NAMES, MilaPandaEnv
from lerobot_mila.envs.objects import load_object_set


def test_meta_dataset_has_the_agreed_layout_and_content(base_meta, two_objects):
    root = base_meta.root
    assert base_meta.status == "complete"
    ds = load(root)
    assert ds.meta.fps == 10 and ds.meta.info.codebase_version == "v3.0"
    f = ds.meta.features
    assert f["observation.images.top"]["dtype"] == "video"
    assert tuple(f["observation.images.top"]["shape"]) == (32, 32, 3)
    assert f["observation.images.top"]["names"] == ["height", "width", "channels"]
    assert f["observation.state"]["dtype"] == "float32" and tuple(f["observation.state"]["shape"]) == (11,)
    assert f["observation.state"]["names"] == list(AGENT_POS_NAMES)
    assert f["action"]["dtype"] == "float32" and f["action"]["names"] == ["x", "y", "z", "gripper"]
    assert f["subtask_index"]["dtype"] == "int64" and tuple(f["subtask_index"]["shape"]) == (1,)

    # Round-robin objects; the failed seed 1 is dropped and its object retried with seed 3.
    objects = {o.name: o for o in load_object_set(two_objects)}
    assert episode_tasks(root) == [objects[name].task_description for name in TWO_OBJECTS]
    sidecar = read_sidecar(root)
    assert [e["seed"] for e in sidecar["episodes"]] == [0, 3]
    assert [(a["seed"], a["outcome"]) for a in sidecar["attempts"]] == [(0, "written"), (1, "dropped"), (3, "written")]
    assert len(base_meta.dropped) == 1 and base_meta.dropped[0]["seed"] == 1
    assert "1 failed demonstration(s) dropped" in str(base_meta)

    cols = columns(root)
    lengths = [int(ds.meta.episodes[i]["length"]) for i in range(ds.meta.total_episodes)]
    assert len(ds) == sum(lengths) == len(cols["action"]) == base_meta.total_frames
    assert [e["length"] for e in sidecar["episodes"]] == lengths
    for k in range(ds.meta.total_episodes):
        sub = cols["subtask_index"][cols["episode_index"] == k].reshape(-1)
        assert np.all(np.diff(sub) >= 0), f"subtask_index goes back within episode {k}"
        assert set(np.unique(sub)) == {0, 1, 2}  # every stage, and never the final 'done' frame

    # The states are the env's agent_pos before each action: the expert's first state is the start pose.
    env = MilaPandaEnv(task="clean", object_set=str(two_objects), image_height=32, image_width=32)
    obs, _ = env.reset(seed=0, options={"object": TWO_OBJECTS[0]})
    env.close()
    np.testing.assert_array_equal(cols["observation.state"][0], obs["agent_pos"])
    card = (root / "README.md").read_text()
    assert "subtask_index" in card and "MiLa must never read it" in card


def test_a_worker_crash_keeps_complete_episodes_and_resume_gives_the_same_dataset(base_meta, two_objects, tmp_path):
    """Two workers: seed 1 fails, its retry (seed 3) raises in its worker while seed 0 runs.
    Seed 0 is still written, the dataset loads; --resume with one worker completes it to exactly
    the uninterrupted one-worker collection (same rows, tasks and decoded frames)."""
    root = tmp_path / "meta"
    settings = dict(object_set=two_objects, episodes=1, image_size=32, seed=0, root=root, progress=False)
    with pytest.raises(CollectionError, match="seed 3") as info:
        collect("meta", workers=2, _faults={1: "fail", 3: "raise"}, **settings)
    assert "--resume" in str(info.value)
    assert info.value.summary.total_episodes == 1
    partial = load(root)
    assert partial.meta.total_episodes == 1
    assert len(partial) == read_sidecar(base_meta.root)["episodes"][0]["length"]
    np.testing.assert_array_equal(columns(root)["action"], columns(base_meta.root)["action"][: len(partial)])

    summary = collect("meta", workers=1, resume=True, _faults={1: "fail"}, **settings)
    assert summary.status == "complete" and summary.resumed and summary.episodes_written == 1
    assert_same_dataset(base_meta.root, root)


def test_skills_set_from_the_command_line_has_one_skill_per_episode(two_objects, base_meta, tmp_path, capsys):
    root = tmp_path / "skills"
    code = main(
        ["skills", "--episodes", "1", "--object-set", str(two_objects), "--image-size", "32", "--workers", "1",
         "--root", str(root), "--repo-id", "alice/mila_skills"]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    assert "4/4 episodes" in out and "episodes/min" in out and "picture" in out
    assert episode_tasks(root) == list(SKILL_TASKS) == ["skill: reach", "skill: place", "skill: approach", "skill: push"]
    sidecar = read_sidecar(root)
    assert [e["seed"] for e in sidecar["episodes"]] == [0, 0, 0, 0]

    # Attempt 0 is seed 0 on the first object, clean, 32 px: the same expert episode as the meta
    # set's episode 0. The four skills cut it into consecutive pieces that cover all of it but
    # the hand's final rest...
    cols, base = columns(root), columns(base_meta.root)
    base_actions = base["action"][base["episode_index"] == 0]
    pushed = sidecar["episodes"][-1]["source_frames"][1]
    np.testing.assert_array_equal(cols["action"], base_actions[:pushed])
    # ...and each piece is exactly the run of one motion primitive of the demonstrator.
    env = MilaPandaEnv(task="clean", object_set=str(two_objects), image_height=32, image_width=32)
    record = run_expert_episode(env, seed=0, options={"object": TWO_OBJECTS[0]})
    env.close()
    primitives = np.asarray(record.primitives)
    np.testing.assert_array_equal(np.stack(record.actions), base_actions)
    for k, entry in enumerate(sidecar["episodes"]):
        start, end = entry["source_frames"]
        assert np.all(primitives[start:end] == k), f"episode {k} ({entry['task']}) mixes primitives"
        np.testing.assert_array_equal(cols["action"][cols["episode_index"] == k], base_actions[start:end])
    assert sidecar["episodes"][0]["source_frames"][0] == 0
    assert np.all(primitives[pushed:] == Primitive.HOLD)


def test_picture_of_a_collected_episode(base_meta, tmp_path, capsys):
    out = tmp_path / "ep1.png"
    assert main(["picture", str(base_meta.root), "--episode", "1", "--output", str(out)]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["picture", str(base_meta.root), "--episode", "7"]) == 2
    assert "episodes 0..1" in capsys.readouterr().err


def test_sidecar_is_plain_json_in_meta(base_meta):
    data = json.loads((base_meta.root / SIDECAR).read_text())
    assert data["state"] == "finalized" and data["complete"] is True
    assert data["parameters"]["objects"] == list(TWO_OBJECTS)


def test_console_script_is_registered():
    scripts = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert scripts.get("lerobot-mila-collect") == "lerobot_mila.data.collect:main"
