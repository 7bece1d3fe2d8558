"""A due glance waits while something covers the camera, and only then plans the subtask."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from policy_datasets import ONESHOT_REPO, observations, policy_input

from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.envs.disturbances import OcclusionPass
from lerobot_mila.envs.objects import load_object_set
from lerobot_mila.envs.scene import SKIN_RGBA, TOP_CAMERA_POS
from lerobot_mila.policies.clear_view import SceneColours

IMAGE = 32


def test_scene_colours_count_the_pixels_of_colours_no_clean_frame_had():
    rng = np.random.default_rng(0)
    palette = np.array([[200, 170, 120], [90, 90, 100], [220, 20, 20]], dtype=np.uint8)
    frames = palette[rng.integers(0, 3, size=(5, 16, 16))].transpose(0, 3, 1, 2)  # (N, 3, H, W)
    colours = SceneColours(frames)
    image = torch.from_numpy(frames[0].copy()).float() / 255
    assert colours.unseen_share(image) == 0.0
    image[:, 2:6, 2:10] = torch.tensor([0.1, 0.9, 0.1]).view(3, 1, 1)  # a green patch of 4 x 8 pixels
    # Its 2 x 6 inner pixels count (each has its four neighbours in the patch), not its rim.
    assert colours.unseen_share(image) == pytest.approx(12 / 256)
    assert colours.unseen_share(image.unsqueeze(0)) == pytest.approx(12 / 256)
    image[:, 12, :] = torch.tensor([0.1, 0.9, 0.1]).view(3, 1)  # a line one pixel wide: an edge, not a cover
    assert colours.unseen_share(image) == pytest.approx(12 / 256)
    with pytest.raises(ValueError, match="bits per channel"):
        SceneColours(frames, bits=0)


def covering_pass(start: float, duration: float) -> OcclusionPass:
    """The env's forearm over the middle of the camera's view, low enough to hide most of it."""
    centre = np.array([TOP_CAMERA_POS[0], TOP_CAMERA_POS[1], 0.6])
    return OcclusionPass(start=start, enter=centre + np.array([0.9, 0.0, 0.0]), dwell=centre, yaw=np.pi,
                         duration=duration)


def run_under_a_pass(policy, seed: int, occlusion: OcclusionPass, steps: int):
    """The policy in the occlusion env from reset(seed) with one forearm pass; per step: whether
    the executor had planned a skill, and the end-effector position."""
    env = MilaPandaEnv(task="occlusion", object_set="test", image_height=IMAGE, image_width=IMAGE, episode_length=100)
    try:
        # The one-shot demo's object: a task without a demo never waits (its colours are unknown).
        obs, _ = env.reset(seed=seed, options={"object": load_object_set("test")[0].name})
        env._occlusion.passes = [occlusion]
        obs, *_ = env.step(np.concatenate([obs["agent_pos"][8:11], [0.0]]))  # render the view with the pass
        planned, positions, covered = [], [], []
        policy.reset()
        with torch.inference_mode():
            for _ in range(steps):
                batch = policy_input(obs["pixels"]["top"], obs["agent_pos"], env.task_description)
                covered.append(policy.view_covered(batch["observation.images.top"], env.task_description))
                action = policy.select_action(batch)
                planned.append(policy.executor.rows[0].skill >= 0)
                positions.append(obs["agent_pos"][8:11].copy())
                obs, *_ = env.step(action[0].numpy())
        return np.array(planned), np.array(positions), np.array(covered)
    finally:
        env.close()


@pytest.fixture
def seeing_policy(training_policy, policy_datasets):
    training_policy.eval()
    training_policy.config.adaptation_repo_id = ONESHOT_REPO
    training_policy.config.adaptation_root = str(policy_datasets.oneshot_root)
    return training_policy


def test_the_first_glance_waits_for_the_forearm_to_leave(seeing_policy):
    # Over the view from the start (the loop's step k sees time (k + 1) / 10 s); it stays until
    # 1.0 s and is out again at 1.5 s.
    planned, positions, covered = run_under_a_pass(seeing_policy, seed=3, occlusion=covering_pass(-0.5, 1.0), steps=15)
    assert covered[0], "the forearm over the camera was not seen"
    first = int(np.argmax(planned))
    assert planned[first] and not covered[first], "the glance was taken with the view covered"
    assert covered[first - 1] and 9 <= first <= 14, f"first glance at step {first}, covered: {covered.tolist()}"
    # While it waited the arm stayed where it was.
    assert np.linalg.norm(positions[:first] - positions[0], axis=1).max() < 0.01


def test_a_glance_waits_at_most_clear_view_wait_s(seeing_policy):
    seeing_policy.config.clear_view_wait_s = 0.3
    planned, _, covered = run_under_a_pass(seeing_policy, seed=3, occlusion=covering_pass(-0.5, 10.0), steps=6)
    assert covered.all()
    assert planned.tolist() == [False, False, False, True, True, True]


def test_without_a_one_shot_dataset_a_glance_never_waits(training_policy):
    training_policy.eval()
    planned, _, covered = run_under_a_pass(training_policy, seed=3, occlusion=covering_pass(-0.5, 1.0), steps=2)
    assert not covered.any() and planned.all()


def test_a_task_without_a_one_shot_demo_never_waits(seeing_policy, policy_datasets):
    # The forearm's skin all over. Not black: decoding the one-shot video leaves a few near-black
    # pixels (2e-5 of them, at the arm's dark parts), enough for black to count as seen.
    image = torch.tensor(SKIN_RGBA[:3], dtype=torch.float32).view(1, 3, 1, 1).expand(1, 3, IMAGE, IMAGE).clone()
    assert seeing_policy.view_covered(image, policy_datasets.oneshot_records[0].task)
    assert not seeing_policy.view_covered(image, policy_datasets.train_records[0].task)


def test_clear_views_of_other_scenes_are_not_taken_as_covered(seeing_policy, policy_datasets):
    """Frames rendered for other objects and layouts than the one-shot demo's, never covered."""
    task = policy_datasets.oneshot_records[0].task  # as if they were views of the one-shot task's scene
    for record in policy_datasets.train_records:
        shares = [seeing_policy.view_covered(obs["observation.images.top"], task)
                  for obs in observations(record, len(record.frames))]
        assert not any(shares), f"{record.object_name}: {sum(shares)} of {len(shares)} clear frames taken as covered"
