"""Learning: the meta-loss falls, an inner step helps the train demo, every parameter learns,
and NoWeight is exactly the identity-covariance loss."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from policy_datasets import make_training_policy

from lerobot_mila.policies.mila.meta_learning import (
    adapt,
    demo_loss,
    duration_loss,
    duration_prior_loss,
    plan_demo,
    plan_loss,
    segment_duration_loss,
    segment_end_points,
    segment_goal_loss,
)
from lerobot_mila.data.collection.segments import clean_skill_runs
from lerobot_mila.primitives import covariance_weighted_loss


def frame_batch(policy, episodes):
    """What LeRobot's sampler gives forward: single frames naming their episode."""
    return {"episode_index": torch.tensor(episodes)}


def test_meta_loss_falls_within_a_few_dozen_steps(policy_datasets, frame_cache_dir):
    # A fresh policy: the shared one's pairing generator depends on which tests ran before.
    policy = make_training_policy(policy_datasets, frame_cache_dir)
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-2)
    episodes = policy.episodes.episodes
    rng = np.random.default_rng(0)
    losses = []
    for _ in range(60):
        batch = frame_batch(policy, rng.choice(episodes, size=2).tolist())
        loss, metrics = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        if len(losses) == 1:
            first_goal_error = metrics["goal_error_m"]
    first, last = np.mean(losses[:5]), np.mean(losses[-5:])
    assert last < 0.6 * first, f"meta-loss went {first:.4f} -> {last:.4f}"
    assert metrics["goal_error_m"] < 0.8 * first_goal_error, (first_goal_error, metrics["goal_error_m"])
    for key in ("outer_loss", "inner_loss", "goal_error_m", "duration_pred_s", "demo_length_s", "tau_reach_s",
                "goal_error_push_m", "tau_error_s"):
        assert np.isfinite(metrics[key])
    per_skill = [metrics[f"goal_error_{name}_m"] for name in policy.config.skill_names]
    assert metrics["goal_error_m"] == pytest.approx(np.mean(per_skill))


def test_the_durations_are_fitted_to_the_demos_segmentation(training_policy):
    # With Eq. 6 played on the inferred segmentation (the default eq6_timing), the predicted
    # durations learn from the segmentation term alone: trained on it, the network must move
    # them onto each demo's own, not only onto the mean (which the prior start already is).
    policy, config = training_policy, training_policy.config
    params = dict(policy.net.named_parameters())
    optimizer = torch.optim.Adam(policy.net.parameters(), lr=1e-2)
    demos = [policy.episodes.demo(e) for e in policy.episodes.episodes]

    def error() -> float:
        with torch.no_grad():
            plans = [plan_demo(policy.net, params, policy.repertoire, d, use_goal_image=False) for d in demos]
        return float(np.mean([(p.duration - d.segment_durations).abs().mean() for p, d in zip(plans, demos)]))

    before = error()
    for _ in range(40):
        loss = sum(segment_duration_loss(plan_demo(policy.net, params, policy.repertoire, d, use_goal_image=False), d,
                                         config.segment_duration_log_std) for d in demos)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = error()
    assert after < 0.5 * before, f"duration error went {before:.3f} -> {after:.3f} s"


def test_the_goals_are_fitted_to_where_each_skill_ends_in_the_segmentation(training_policy, policy_datasets):
    # --policy.segment_goal_weight adds the term to each demo's loss, and trained on it alone
    # the network moves every goal towards that demo's own segment ends.
    policy, config = training_policy, training_policy.config
    params = dict(policy.net.named_parameters())
    demos = [policy.episodes.demo(e) for e in policy.episodes.episodes]
    for episode, record in enumerate(policy_datasets.train_records):  # the targets: where the demonstrator
        runs, _ = clean_skill_runs(np.asarray(record.primitives))     # switched skills (never read by MiLa)
        switched = policy.episodes.demo(episode).trajectory[[min(end, len(record.actions) - 1) for _, _, end in runs]]
        off = (segment_end_points(policy.episodes.demo(episode), config.dt) - switched).norm(dim=-1)
        assert off.max() < 0.015, (episode, off)  # 0 to 1.1 cm: boundaries within a frame or two
    plan = plan_demo(policy.net, params, policy.repertoire, demos[0], use_goal_image=False)
    term = segment_goal_loss(plan, demos[0], config.dt, 0.02)
    without, weighted = copy.deepcopy(config), copy.deepcopy(config)
    without.segment_goal_weight = 0.0
    weighted.segment_goal_weight, weighted.segment_goal_std_m = 0.5, 0.02
    with torch.no_grad():
        base = demo_loss(policy.net, params, policy.repertoire, demos[0], without, use_goal_image=False)[0]
        added = demo_loss(policy.net, params, policy.repertoire, demos[0], weighted, use_goal_image=False)[0]
    torch.testing.assert_close(added - base, 0.5 * term.detach(), rtol=1e-5, atol=1e-6)

    def error() -> float:
        with torch.no_grad():
            plans = [plan_demo(policy.net, params, policy.repertoire, d, use_goal_image=False) for d in demos]
        return float(np.mean([(p.goal - segment_end_points(d, config.dt)).norm(dim=-1).mean()
                              for p, d in zip(plans, demos)]))

    optimizer = torch.optim.Adam(policy.net.parameters(), lr=1e-2)
    before = error()
    for _ in range(40):
        loss = sum(segment_goal_loss(plan_demo(policy.net, params, policy.repertoire, d, use_goal_image=False), d,
                                     config.dt, config.segment_goal_std_m) for d in demos)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = error()
    assert after < 0.5 * before, f"goal error went {100 * before:.1f} -> {100 * after:.1f} cm"


def test_the_demos_are_segmented_where_the_demonstrator_switched_primitives(training_policy, policy_datasets):
    # Inferred from the trajectory by the repertoire; the demonstrator's own switches (never
    # given to the policy) are the truth here.
    dt = training_policy.config.dt
    for episode, record in enumerate(policy_datasets.train_records):
        runs, _ = clean_skill_runs(np.asarray(record.primitives))
        true = np.array([(end - start) * dt for _, start, end in runs])
        inferred = training_policy.episodes.demo(episode).segment_durations.numpy()
        assert np.abs(inferred - true).max() <= 0.3 + 1e-6, (episode, inferred.round(2), true.round(2))


def test_demos_the_repertoire_cannot_explain_are_left_out_of_meta_training(training_policy):
    index = training_policy.episodes
    assert not index.unexplained  # the tiny set's demos are clean
    # One task with all four demos and made-up costs: the rule, not the segmenter (which
    # test_a_regrasp_costs_far_more_than_the_median_demo covers).
    task = index.tasks[0]
    index.by_task = {task: list(index.episodes)}
    index.tasks = {e: task for e in index.episodes}
    index._leave_out_unexplained({0: 1.0, 1: 1.2, 2: 40.0, 3: 1.1}, ratio=5.0)
    assert index.unexplained == {2: 40.0}
    assert index.episodes == [0, 1, 3] and index.by_task[task] == [0, 1, 3]
    assert index.stand_in(2, np.random.default_rng(0)) in (0, 1, 3)
    with pytest.raises(ValueError, match="episode 2 is not in"):
        index.demo(2)
    # A task never drops below the 2 demos a MAML pair needs, however costly they are.
    index._leave_out_unexplained({0: 1.0, 1: 50.0, 3: 60.0}, ratio=5.0)
    assert index.episodes == [0, 1, 3]


@pytest.mark.parametrize("policy_type", ["mila", "mila_noweight"])
def test_one_inner_step_lowers_the_train_demo_loss(policy_datasets, frame_cache_dir, policy_type):
    policy = make_training_policy(policy_datasets, frame_cache_dir, policy_type)
    config = policy.config
    theta = dict(policy.net.named_parameters())
    for episode in policy.episodes.episodes:
        demo = policy.episodes.demo(episode)
        before, _ = demo_loss(policy.net, theta, policy.repertoire, demo, config, use_goal_image=True)
        phi, _ = adapt(policy.net, theta, policy.repertoire, demo, config, steps=1, create_graph=False)
        after, _ = demo_loss(policy.net, phi, policy.repertoire, demo, config, use_goal_image=True)
        before, after = float(before.detach()), float(after.detach())
        assert after < before, f"episode {episode}: {before:.4f} -> {after:.4f}"


@pytest.mark.parametrize("first_order", [False, True])
def test_every_parameter_gets_a_gradient(policy_datasets, frame_cache_dir, first_order):
    policy = make_training_policy(policy_datasets, frame_cache_dir, first_order=first_order)
    loss, _ = policy.forward(frame_batch(policy, [0, 2]))
    loss.backward()
    missing = [n for n, p in policy.net.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()
               or float(p.grad.abs().sum()) == 0.0]
    if first_order:
        # The goal-image embedding is used only in the inner step (the outer one sees z0), and
        # first-order MAML cuts the outer gradient's path through the inner step: by design it
        # gets nothing. Second order (the default) trains it.
        assert sorted(missing) == ["goal_embedding.bias", "goal_embedding.weight"]
    else:
        assert not missing, f"no gradient for {missing}"
    # The repertoire is fitted once from the skills dataset, never trained.
    assert not any(p.requires_grad for p in policy.repertoire.parameters())


def test_learned_inner_step_sizes_start_at_inner_lr_and_are_meta_trained(policy_datasets, frame_cache_dir, tmp_path):
    """Meta-SGD (--policy.learn_inner_lr): one step size per adapted element, trained by the
    outer loss and saved with the checkpoint."""
    from lerobot_mila.policies.mila.modeling_mila import MilaPolicy

    learned = make_training_policy(policy_datasets, frame_cache_dir, learn_inner_lr=True, seed=2)
    plain = make_training_policy(policy_datasets, frame_cache_dir, seed=2)
    names = plain.net.inner_parameter_names(plain.config.adapt_scope)
    assert learned.net.inner_parameter_names(learned.config.adapt_scope) == names
    sizes = learned.net.inner_learning_rates(dict(learned.net.named_parameters()), names)
    assert sorted(sizes) == sorted(names)
    # At the start every step size is inner_lr: the inner step is MAML's.
    demo = plain.episodes.demo(plain.episodes.episodes[0])
    steps = [adapt(p.net, dict(p.net.named_parameters()), p.repertoire, demo, p.config, steps=1, create_graph=False)[0]
             for p in (learned, plain)]
    for name in names:
        torch.testing.assert_close(steps[0][name], steps[1][name])
    loss, _ = learned.forward(frame_batch(learned, [0, 2]))
    loss.backward()
    idle = [n for n, p in learned.net.inner_log_lr.named_parameters() if p.grad is None or float(p.grad.abs().sum()) == 0]
    assert not idle, f"no outer gradient for the step sizes {idle}"
    with torch.no_grad():
        for p in learned.net.inner_log_lr.parameters():
            p.add_(0.5)  # as training would move them
    learned.save_pretrained(tmp_path / "checkpoint")
    loaded = MilaPolicy.from_pretrained(tmp_path / "checkpoint")
    for (name, p), (_, q) in zip(learned.net.inner_log_lr.named_parameters(), loaded.net.inner_log_lr.named_parameters(),
                                 strict=True):
        torch.testing.assert_close(p, q, msg=name)


def test_second_order_differs_from_first_order(policy_datasets, frame_cache_dir):
    grads = []
    for first_order in (False, True):
        policy = make_training_policy(policy_datasets, frame_cache_dir, first_order=first_order, seed=1)
        policy._pairing_rng = np.random.default_rng(5)
        loss, _ = policy.forward(frame_batch(policy, [1]))
        loss.backward()
        grads.append(policy.net.head[0].weight.grad.clone())
    assert not torch.allclose(grads[0], grads[1])


def test_noweight_is_the_identity_covariance_loss(policy_datasets, frame_cache_dir):
    from lerobot.policies.factory import get_policy_class

    noweight = make_training_policy(policy_datasets, frame_cache_dir, "mila_noweight", seed=3)
    assert noweight.config.identity_covariance and get_policy_class("mila_noweight") is type(noweight)
    weighted = make_training_policy(policy_datasets, frame_cache_dir, "mila", seed=3)
    demo = noweight.episodes.demo(0)
    plan = plan_demo(noweight.net, dict(noweight.net.named_parameters()), noweight.repertoire, demo,
                     use_goal_image=True)
    # Eq. 6 is played on the demo's inferred segmentation (eq6_timing="segmented", the default).
    assert noweight.config.eq6_timing == "segmented"
    expected = covariance_weighted_loss(noweight.repertoire, plan.start[None], plan.goal[None],
                                        demo.segment_durations[None], demo.trajectory[None], identity_covariance=True)
    got = plan_loss(noweight.repertoire, plan, demo, identity_covariance=noweight.config.identity_covariance,
                    scale=noweight.config.effective_loss_scale, timing=noweight.config.eq6_timing)
    torch.testing.assert_close(got, expected * noweight.config.effective_loss_scale)
    # The flag is what differs: the same network and plan under MiLa's covariance give another loss.
    with_sigma = plan_loss(weighted.repertoire, plan, demo, identity_covariance=weighted.config.identity_covariance,
                           scale=weighted.config.effective_loss_scale, timing=weighted.config.eq6_timing)
    assert not torch.allclose(got, with_sigma)
    # demo_loss is that plus the same duration and goal terms for both (MilaConfig.duration_loss_weight,
    # duration_prior_weight, segment_duration_weight, segment_goal_weight; NoWeight's segmentation is by
    # the identity too).
    total, _ = demo_loss(noweight.net, dict(noweight.net.named_parameters()), noweight.repertoire, demo,
                         noweight.config, use_goal_image=True)
    config = noweight.config
    durations = (config.duration_loss_weight * duration_loss(plan, demo, 0.1)
                 + config.duration_prior_weight * duration_prior_loss(plan, noweight.repertoire)
                 + config.segment_duration_weight * segment_duration_loss(plan, demo, config.segment_duration_log_std))
    goals = config.segment_goal_weight * segment_goal_loss(plan, demo, config.dt, config.segment_goal_std_m)
    torch.testing.assert_close(total, got + durations + goals)
    # And through forward: the same pairs give the identity loss for NoWeight.
    for policy in (noweight, weighted):
        policy._pairing_rng = np.random.default_rng(0)
    loss_noweight, _ = noweight.forward(frame_batch(noweight, [0]))
    loss_weighted, _ = weighted.forward(frame_batch(weighted, [0]))
    assert not torch.allclose(loss_noweight, loss_weighted)


def test_forward_never_reads_the_privileged_subtask_index(training_policy):
    # A batch carrying a corrupted subtask_index gives the very same loss.
    policy = training_policy
    policy._pairing_rng = np.random.default_rng(0)
    clean, _ = policy.forward({"episode_index": torch.tensor([0, 3])})
    policy._pairing_rng = np.random.default_rng(0)
    corrupted, _ = policy.forward({"episode_index": torch.tensor([0, 3]), "subtask_index": torch.tensor([[7], [9]])})
    torch.testing.assert_close(clean, corrupted)


def test_each_subtask_sees_the_frame_at_the_predicted_end_of_the_previous(training_policy):
    policy = training_policy
    demo = policy.episodes.demo(1)
    plan = plan_demo(policy.net, dict(policy.net.named_parameters()), policy.repertoire, demo, use_goal_image=True)
    ends = torch.cumsum(plan.duration.detach(), 0)[:-1]
    expected = [0] + [min(int(round(float(t) / 0.1)), len(demo) - 1) for t in ends]
    assert plan.frames == expected
    # Continuity: each later subtask starts at the previous goal; the first at the measured ee.
    torch.testing.assert_close(plan.start[0], demo.start)
    torch.testing.assert_close(plan.start[1:], plan.goal[:-1])
