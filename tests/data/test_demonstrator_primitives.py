"""The demonstrator's motion primitives: the push skill split into approach and push."""

from __future__ import annotations

import numpy as np

from lerobot_mila.data.collection.segments import skill_runs
from lerobot_mila.data.demonstrator import Primitive
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.envs.scene import BASKET_OUTER_HALF


def test_a_clean_episode_runs_each_primitive_once_and_the_approach_ends_behind_the_basket():
    env = MilaPandaEnv(task="clean", image_height=32, image_width=32)
    env.reset(seed=1)  # seed 0's object slips out of the hand once (reach, place, reach, place, ...)
    before = env.privileged_state()  # the same seed gives the same layout below
    basket, marker = before["basket_pos"][:2].copy(), before["marker_xy"].copy()
    record = run_expert_episode(env, seed=1)
    final_basket = env.privileged_state()["basket_pos"][:2].copy()
    env.close()
    assert record.success
    primitives = np.asarray(record.primitives)
    runs = skill_runs(primitives)
    order = [p for p, _, _ in runs]
    assert order[:4] == [Primitive.REACH, Primitive.PLACE, Primitive.APPROACH, Primitive.PUSH]
    assert set(order[4:]) <= {Primitive.HOLD}
    # The primitives refine the skills: approach, push and hold are the push skill.
    assert np.array_equal(np.minimum(primitives, 2), np.asarray(record.skills))
    # The approach ends at push height, behind the basket on the line from the marker.
    _, _, approach_end = runs[2]
    hand = np.asarray(record.actions)[approach_end - 1, :3]
    along = (marker - basket) / np.linalg.norm(marker - basket)
    across = np.array([-along[1], along[0]])
    assert hand[2] < 0.03
    assert float((hand[:2] - basket) @ along) < -BASKET_OUTER_HALF
    assert abs(float((hand[:2] - basket) @ across)) < 0.02
    # The push walks one straight line: its commanded points stay on the line from its first to
    # its last point, and it ends with the basket on the marker.
    _, push_start, push_end = runs[3]
    path = np.asarray(record.actions)[push_start:push_end, :2]
    line = (path[-1] - path[0]) / np.linalg.norm(path[-1] - path[0])
    off_line = np.abs((path - path[0]) @ np.array([-line[1], line[0]]))
    assert off_line.max() < 0.002, off_line.max()
    assert float(np.linalg.norm(final_basket - marker)) < 0.02


def test_an_object_that_slips_into_the_basket_is_pushed_not_grasped_again():
    # Train seed 10: the pink cylinder slips out of the hand on the way and lands in the basket.
    # Grasping it there again failed between the walls until the time limit.
    env = MilaPandaEnv(task="clean", image_height=32, image_width=32)
    record = run_expert_episode(env, seed=10, options={"object": "pink cylinder"})
    env.close()
    order = [p for p, _, _ in skill_runs(np.asarray(record.primitives))]
    assert order[:3] == [Primitive.REACH, Primitive.PLACE, Primitive.REACH], order  # the slip happened
    assert record.success, record.failure_reason
