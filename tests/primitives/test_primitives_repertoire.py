"""The skill repertoire: building from demos, configuration, checkpoints, execution helpers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from primitives_synthetic import DT, skill_demo_set
from safetensors.torch import load_file, save_file

from lerobot_mila.primitives import DEFAULT_SKILL_SPECS, DMPConfig, SkillRepertoire, SkillSpec

F64 = torch.float64


def task_parameters(repertoire: SkillRepertoire, batch: int, seed: int = 0):
    """Chained task parameters: each skill starts where the previous one ends."""
    gen = torch.Generator().manual_seed(seed)
    goal = repertoire.demo_goal.double() + 0.05 * torch.randn(batch, repertoire.n_skills, 3, generator=gen, dtype=F64)
    start = torch.cat([repertoire.demo_start.double()[:1].expand(batch, 1, 3), goal[:, :-1]], dim=1)
    stretch = 1 + 0.2 * torch.rand(batch, repertoire.n_skills, generator=gen, dtype=F64)
    tau = repertoire.demo_duration.double() * stretch
    return start, goal, tau


def test_built_from_one_demo_per_skill_each_dmp_reproduces_its_demo(repertoire, skill_demos):
    assert repertoire.skill_names == ["reach", "place", "approach", "push"]
    for c, name in enumerate(repertoire.skill_names):
        report = repertoire.fit_reports[name]
        assert report.relative_rmse < 0.01, (name, report)
        demo = skill_demos[name][0]
        assert torch.allclose(repertoire.demo_start[c].double(), torch.tensor(demo[0]), atol=1e-6)
        assert float(repertoire.demo_duration[c]) == pytest.approx((len(demo) - 1) * DT)
        durations = np.array([(len(d) - 1) * DT for d in skill_demos[name]])
        assert float(repertoire.duration_mean[c]) == pytest.approx(durations.mean(), rel=1e-6)
        # The DMP rolled out through the repertoire reproduces the demo too.
        t = torch.arange(len(demo), dtype=F64) * DT
        x0, g = torch.tensor(demo[0]), torch.tensor(demo[-1])
        xi0 = repertoire.demo_start.double().clone()
        goal = repertoire.demo_goal.double().clone()
        xi0[c], goal[c] = x0, g
        out = repertoire.rollout(xi0, goal, repertoire.demo_duration.double(), t)[c]
        assert np.sqrt(((out.numpy() - demo) ** 2).sum(1).mean()) < 0.01 * report.amplitude


def test_the_number_and_order_of_skills_come_from_configuration(skill_demos):
    specs = [
        {"name": "push", "gripper_during": 1.0, "gripper_at_end": 1.0},
        {"name": "reach", "gripper_during": 0.0, "gripper_at_end": 1.0, "loss_weight": 2.0},
    ]
    rep = SkillRepertoire.from_demos(specs, {"push": skill_demos["push"], "reach": skill_demos["reach"]},
                                     n_components=4)
    assert rep.skill_names == ["push", "reach"] and rep.n_skills == 2
    assert rep.loss_weight.tolist() == [1.0, 2.0]
    assert torch.allclose(rep.dmp.weights[1], SkillRepertoire.from_demos(
        DEFAULT_SKILL_SPECS, skill_demos, n_components=4).dmp.weights[0])


def test_save_and_restore_through_safetensors_gives_identical_rollouts(repertoire, tmp_path):
    path = tmp_path / "repertoire.safetensors"
    save_file(repertoire.state_dict(), str(path))
    restored = SkillRepertoire(DEFAULT_SKILL_SPECS, dim=3, dmp_config=repertoire.dmp.config, n_components=8)
    restored.load_state_dict(load_file(str(path)))
    xi0, g, tau = task_parameters(repertoire, 5)
    t = torch.linspace(-0.5, 4.0, 47, dtype=F64)
    assert torch.equal(restored.rollout(xi0, g, tau, t), repertoire.rollout(xi0, g, tau, t))
    z = torch.rand(5, repertoire.n_skills, 11)
    assert torch.equal(restored.precision(z), repertoire.precision(z))
    assert torch.equal(restored.rollout_concatenated(xi0, g, tau).positions,
                       repertoire.rollout_concatenated(xi0, g, tau).positions)
    step_a = restored.step(xi0[:, 0], torch.zeros(5, 3), torch.zeros(5), xi0[:, 0], g[:, 0], tau[:, 0], 0.1, skill=0)
    step_b = repertoire.step(xi0[:, 0], torch.zeros(5, 3), torch.zeros(5), xi0[:, 0], g[:, 0], tau[:, 0], 0.1, skill=0)
    assert all(torch.equal(a, b) for a, b in zip(step_a, step_b))


def test_a_float32_checkpoint_restores_into_a_fresh_module(repertoire, tmp_path):
    # .float() also rounds the saved DMPConfig signature; the fresh module holds it in float64.
    module = SkillRepertoire()
    module.load_state_dict(repertoire.state_dict())
    module = module.float()
    path = tmp_path / "float32.safetensors"
    save_file(module.state_dict(), str(path))
    restored = SkillRepertoire()
    restored.load_state_dict(load_file(str(path)))
    xi0, g, tau = task_parameters(repertoire, 2)
    t = torch.linspace(0, 3, 31)
    assert torch.equal(restored.rollout(xi0.float(), g.float(), tau.float(), t),
                       module.rollout(xi0.float(), g.float(), tau.float(), t))


def test_restoring_into_a_different_configuration_is_refused(repertoire):
    state = repertoire.state_dict()
    renamed = [SkillSpec("reach", 0.0, 1.0), SkillSpec("drop", 1.0, 0.0), SkillSpec("approach", 0.0, 0.0),
               SkillSpec("push", 1.0, 1.0)]
    with pytest.raises(ValueError, match="built for different skills"):
        SkillRepertoire(renamed).load_state_dict(state)
    with pytest.raises(ValueError, match="different DMPConfig"):
        SkillRepertoire(DEFAULT_SKILL_SPECS, dmp_config=DMPConfig(stiffness=100.0)).load_state_dict(state)


def test_gripper_behaviour_of_each_skill(repertoire):
    # Default skills: reach opens then grasps, place carries then releases, approach and push stay open.
    t = torch.tensor([0.0, 1.0, 5.0])
    tau = torch.full((4,), 2.0)
    command = repertoire.gripper(t, tau)
    assert command.tolist() == [[0.0, 0.0, 1.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    assert repertoire.gripper(t, torch.tensor(2.0), skill="place").tolist() == [1.0, 1.0, 0.0]
    per_env = repertoire.gripper(t, torch.full((2,), 2.0), skill=torch.tensor([0, 1]))
    assert per_env.tolist() == [[0.0, 0.0, 1.0], [1.0, 1.0, 0.0]]


def test_concatenated_rollout_chains_skills_on_a_10hz_grid(repertoire):
    xi0, g, tau = task_parameters(repertoire, 3)
    out = repertoire.rollout_concatenated(xi0, g, tau)
    assert torch.allclose(out.times[1] - out.times[0], torch.tensor(DT, dtype=F64))
    total = tau.sum(-1)
    for b in range(3):
        starts = torch.cumsum(tau[b], 0) - tau[b]
        per_skill = repertoire.rollout(xi0[b], g[b], tau[b], out.times - starts[:, None])  # (C, T, D)
        for j, t in enumerate(out.times):
            if t > total[b]:
                assert not out.mask[b, j]
                continue
            assert out.mask[b, j]
            c = int(out.skill[b, j])
            assert starts[c] <= t + 1e-9 and (t < starts[c] + tau[b, c] or c == repertoire.n_skills - 1)
            assert torch.allclose(out.positions[b, j], per_skill[c, j])
            assert float(out.gripper[b, j]) == repertoire.specs[c].gripper_during
    # Chained parameters give a continuous trajectory: no jump larger than the motion per step.
    steps = (out.positions[:, 1:] - out.positions[:, :-1]).norm(dim=-1)
    assert float(steps[out.mask[:, 1:]].max()) < 0.1


def test_closed_loop_step_with_each_env_in_its_own_skill(repertoire):
    xi0, g, tau = task_parameters(repertoire, 3)
    skill = torch.tensor([0, 2, 1])
    rows = torch.arange(3)
    pos, vel, z = xi0[rows, skill].clone(), torch.zeros(3, 3, dtype=F64), torch.zeros(3, dtype=F64)
    for _ in range(60):
        pos, vel, z = repertoire.step(pos, vel, z, xi0[rows, skill], g[rows, skill], tau[rows, skill], DT, skill=skill)
    assert (pos - g[rows, skill]).norm(dim=-1).max() < 1e-3


def test_bad_repertoire_inputs_raise_value_errors(skill_demos):
    with pytest.raises(ValueError, match=r"missing \['approach', 'push'\]"):
        SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, {"reach": skill_demos["reach"], "place": skill_demos["place"]})
    with pytest.raises(ValueError, match="skill 'place' has 2 demo"):
        SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, {**skill_demos, "place": skill_demos["place"][:2]})
    with pytest.raises(ValueError, match="skill 'push' demo 0 has 2 dimensions, expected 3"):
        flat_push = [d[:, :2] for d in skill_demos["push"]]
        SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, {**skill_demos, "push": flat_push})
    with pytest.raises(ValueError, match="unique"):
        SkillRepertoire([SkillSpec("a", 0, 1), SkillSpec("a", 1, 0)])
    with pytest.raises(ValueError, match="gripper_at_end must be in"):
        SkillSpec("a", 0.0, 2.0)
    with pytest.raises(ValueError, match="unknown skill spec keys"):
        SkillSpec.from_config({"name": "a", "gripper_during": 0, "gripper_at_end": 1, "colour": "red"})
    rep = SkillRepertoire()
    with pytest.raises(ValueError, match="unknown skill 'fly'"):
        rep.skill_index("fly")
    with pytest.raises(ValueError, match=r"tau must have shape \(B, 4\)"):
        rep.rollout_concatenated(torch.zeros(2, 4, 3), torch.zeros(2, 4, 3), torch.ones(2, 2))


def test_a_differently_seeded_demo_set_builds_too():
    demos = skill_demo_set(np.random.default_rng(5), n_demos=6)
    rep = SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, demos, n_components=6)
    assert all(r.relative_rmse < 0.01 for r in rep.fit_reports.values())
    eig = torch.linalg.eigvalsh(rep.covariance.covariance(torch.rand(rep.n_skills, 20)).double())
    assert float(eig.min()) >= 1e-6 * (1 - 1e-4)


def test_residual_covariance_is_tight_at_the_goals_the_positions_disagree_on(skill_demos):
    """Sigma of the demos' positions is widest where their goals differ; Sigma of what the DMP
    does not explain is tight there, since every demo ends at its own goal."""
    residual = SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, skill_demos, n_components=4)
    position = SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, skill_demos, n_components=4, covariance_of="position")
    end = torch.ones(residual.n_skills, 1, dtype=F64)
    spread_residual = torch.linalg.eigvalsh(residual.covariance.covariance(end).double()).amax(-1).sqrt()
    spread_position = torch.linalg.eigvalsh(position.covariance.covariance(end).double()).amax(-1).sqrt()
    assert float(spread_position.min()) > 0.01, spread_position  # goals drawn 2 cm apart
    assert bool((spread_residual < 0.4 * spread_position).all()), (spread_residual, spread_position)
    with pytest.raises(ValueError, match="covariance_of"):
        SkillRepertoire.from_demos(DEFAULT_SKILL_SPECS, skill_demos, covariance_of="velocity")
