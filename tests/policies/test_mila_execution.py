"""Acting: the DMP runs closed-loop between glances, so a push on the arm is absorbed and
a blind camera between glances changes nothing."""

from __future__ import annotations

import numpy as np
import torch
from policy_datasets import observations

from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.envs.disturbances import Push
from lerobot_mila.policies.mila.planner import SubtaskExecutor


def test_a_push_mid_subtask_still_ends_at_the_planned_goal(training_policy):
    repertoire = training_policy.repertoire
    env = MilaPandaEnv(task="perturbation", image_height=32, image_width=32, episode_length=100)
    try:
        obs, _ = env.reset(seed=0)
        # One push, sideways, while the reach is under way (the env's own push mechanism).
        env._pushes.pushes = [Push(start=1.0, direction=np.array([0.0, 1.0, 0.0]), displacement=0.08)]
        executor = SubtaskExecutor(repertoire, dt=0.1, settle_s=0.5)
        executor.ensure_rows(1)
        position = torch.from_numpy(obs["agent_pos"][8:11].astype(np.float64))
        goal, duration = torch.tensor([0.52, -0.12, 0.10], dtype=torch.float64), 3.0
        executor.set_plan(0, 0, position, goal, duration)
        deviations = []
        for step in range(50):
            position = torch.from_numpy(obs["agent_pos"][8:11].astype(np.float64))
            action = executor.act(0, position)
            obs, *_ = env.step(action.numpy())
            # Sideways distance between the arm and where the plan asked it to be.
            deviations.append(float(np.abs(obs["agent_pos"][9] - float(action[1]))))
        assert len([p for p in env._pushes.pushes if p.origin is not None]) == 1, "the push did not happen"
        assert max(deviations) > 0.03, "the push did not displace the arm"
        final = obs["agent_pos"][8:11]
        assert np.linalg.norm(final - goal.numpy()) < 0.01, f"ended at {final}, planned goal {goal.tolist()}"
    finally:
        env.close()


def test_blanking_the_camera_between_glances_changes_no_action(training_policy, policy_datasets):
    policy = training_policy
    policy.eval()
    record = policy_datasets.train_records[2]

    def run(blank_between_glances: bool) -> tuple[torch.Tensor, int]:
        policy.reset()
        actions, glances = [], 0
        with torch.inference_mode():
            for obs in observations(record, 80):
                policy.executor.ensure_rows(1)
                if policy.executor.next_skill_needed(0) is None:
                    if blank_between_glances:
                        obs["observation.images.top"] = torch.zeros_like(obs["observation.images.top"])
                else:
                    glances += 1
                actions.append(policy.select_action(obs))
        return torch.cat(actions), glances

    seeing, glances = run(False)
    blind, _ = run(True)
    assert glances >= 2
    torch.testing.assert_close(blind, seeing, rtol=0, atol=0)
    # Blanking at a glance does change the plan: the image is what the glance reads.
    assert not torch.equal(first_goal(policy, record, blank=True), first_goal(policy, record, blank=False))


def first_goal(policy, record, blank: bool) -> torch.Tensor:
    policy.reset()
    obs = next(iter(observations(record, 1)))
    if blank:
        obs["observation.images.top"] = torch.zeros_like(obs["observation.images.top"])
    with torch.inference_mode():
        policy.select_action(obs)
    return policy.executor.rows[0].goal.clone()


def test_rows_of_a_vector_env_keep_their_own_plans(training_policy, policy_datasets):
    """B = 2 (lerobot-eval's vector env) acts row by row exactly like two B = 1 runs."""
    policy = training_policy
    policy.eval()
    a, b = policy_datasets.train_records[0], policy_datasets.train_records[3]

    def alone(record):
        policy.reset()
        with torch.inference_mode():
            return torch.cat([policy.select_action(obs) for obs in observations(record, 60)])

    expected = torch.stack([alone(a), alone(b)], dim=1)  # (T, 2, 4)
    policy.reset()
    together = []
    with torch.inference_mode():
        for obs_a, obs_b in zip(observations(a, 60), observations(b, 60)):
            batch = {key: torch.cat([obs_a[key], obs_b[key]]) for key in ("observation.images.top", "observation.state")}
            batch["task"] = obs_a["task"] + obs_b["task"]
            together.append(policy.select_action(batch))
    torch.testing.assert_close(torch.stack(together), expected, rtol=0, atol=0)


def test_the_commanded_point_leads_a_stalled_hand_and_follows_a_pulled_one(training_policy):
    """The DMP integrates the commanded point: against the basket the hand lags behind, and the
    command must keep going (that lead is the pushing force). Pulled off by more than resync_m,
    the DMP goes on from where the hand is."""
    repertoire = training_policy.repertoire
    push = repertoire.skill_index("push")
    executor = SubtaskExecutor(repertoire, dt=0.1, settle_s=0.5, resync_m=0.05)
    executor.ensure_rows(1)
    start = torch.tensor([0.35, 0.0, 0.02], dtype=torch.float64)
    goal = torch.tensor([0.50, 0.0, 0.02], dtype=torch.float64)
    executor.set_plan(0, push, start, goal, 3.0)
    stalled = start + torch.tensor([0.01, 0.0, 0.0], dtype=torch.float64)  # the hand stops at the basket's wall
    targets = [executor.act(0, start)] + [executor.act(0, stalled) for _ in range(9)]
    lead = float(targets[-1][0] - stalled[0])
    assert lead > 0.03, f"after 1 s against a wall the command is only {lead * 100:.1f} cm ahead of the hand"
    # The planned path, not the hand, sets the command: a hand that follows it gets the same one.
    free = SubtaskExecutor(repertoire, dt=0.1, settle_s=0.5)
    free.ensure_rows(1)
    free.set_plan(0, push, start, goal, 3.0)
    followed = [free.act(0, start)]
    for _ in range(9):
        followed.append(free.act(0, followed[-1][:3]))
    torch.testing.assert_close(torch.stack(targets), torch.stack(followed))
    # Pulled 10 cm sideways (a push on the arm): the next command starts from the hand.
    pulled = targets[-1][:3] + torch.tensor([0.0, 0.10, 0.0], dtype=torch.float64)
    after = executor.act(0, pulled)
    assert float(torch.linalg.norm(after[:3] - pulled)) < 0.02
