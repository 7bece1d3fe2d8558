"""The ceiling of MiLa's low level: the skill repertoire and the executor driven by perfect plans.

    python -m recipes.oracle_plans --episodes 20 --variants clean perturbation
    python -m recipes.oracle_plans --untied
    python -m recipes.oracle_plans --reach-offsets 0.5 1 1.5 2 3   # how precise the reach must be

MiLa's high-level policy only chooses each subtask's goal and duration; the DMPs and the
closed-loop executor (`policies/mila/planner.py`) do the rest. This recipe asks whether that
low level can solve the task at all when the plan is right: on each held-out seed the
demonstrator solves the episode once, every segment's goal is where its commanded point was at
the segment's end and its duration the segment's length, and the env is then reset to the same
seed and run by the executor with those plans (one glance per segment, closed-loop DMPs from the
measured state, exactly as `select_action` does). A failure here cannot be fixed by training.
The plans come from the clean episode of each seed, also for the other variants, which then
run the same plans under their occlusions and pushes.

The repertoire is MiLa's default (MilaConfig: reach, place, approach, push, x/y tied), fitted
the way the skills dataset is: from expert episodes on the training objects whose primitives
ran once each, in order. `--untied` fits every axis on its own.

`--reach-offsets` runs the clean seeds again with the plan's reach goal moved by each offset (cm)
in the table plane, in a seeded random direction per seed: how close to the expert's goal the
high-level policy's reach must land for the grasp to hold.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_mila.data.collection.segments import clean_skill_runs, skill_runs
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.envs.task import MARKER_TOLERANCE, STAGES
from lerobot_mila.policies.mila.configuration_mila import MilaConfig
from lerobot_mila.policies.mila.planner import SubtaskExecutor
from lerobot_mila.primitives import SkillRepertoire
from lerobot_mila.primitives.dmp import DMPConfig

TEST_SEED = 1000  # the held-out seeds of the MiLa recipes


def fit_from_expert(demos_per_skill: int, config: MilaConfig) -> SkillRepertoire:
    specs = config.skill_specs
    env = MilaPandaEnv(task="clean", object_set="train", image_height=32, image_width=32)
    demos: dict[str, list[np.ndarray]] = {spec.name: [] for spec in specs}
    seed = 0
    while min(len(d) for d in demos.values()) < demos_per_skill:
        record = run_expert_episode(env, seed)
        seed += 1
        runs, _ = clean_skill_runs(np.asarray(record.primitives))
        if not record.success or not runs:
            continue
        actions = np.asarray(record.actions)[:, :3].astype(np.float64)
        for skill, start, end in runs:
            demos[specs[skill].name].append(actions[start:end])
    env.close()
    return SkillRepertoire.from_demos(specs, demos, dt=config.dt, dmp_config=DMPConfig(n_basis=config.dmp_n_basis),
                                      n_components=config.covariance_components,
                                      tied_dims=tuple(tuple(group) for group in config.tied_dims))


def oracle_plan(record, n_skills: int, dt: float) -> list[tuple[np.ndarray, float]] | None:
    """(goal, duration) of every segment's first run, or None when a segment never ran."""
    actions = np.asarray(record.actions)[:, :3]
    runs = skill_runs(np.asarray(record.primitives))
    plan = []
    for skill in range(n_skills):
        run = next((r for r in runs if r[0] == skill), None)
        if run is None:
            return None
        _, start, end = run
        plan.append((actions[end - 1].astype(np.float64), (end - start) * dt))
    return plan


def run_plan(env, seed: int, plan, repertoire: SkillRepertoire, config: MilaConfig) -> dict:
    executor = SubtaskExecutor(repertoire, config.dt, config.settle_s, config.goal_tolerance_m, config.max_overrun_s,
                               config.resync_m)
    executor.ensure_rows(1)
    observation, info = env.reset(seed=seed)
    for _ in range(env.episode_length):
        position = torch.tensor(observation["agent_pos"][list(config.ee_position_indices)], dtype=torch.float64)
        skill = executor.next_skill_needed(0)
        if skill is not None:
            goal, duration = plan[skill]
            executor.set_plan(0, skill, position, torch.from_numpy(goal), duration)
        observation, _, terminated, truncated, info = env.step(executor.act(0, position).numpy())
        if terminated or truncated:
            break
    state = env.privileged_state()
    return {"success": bool(info["is_success"]), "stage": int(info["stage"]),
            "basket_to_marker_m": float(np.linalg.norm(state["marker_xy"] - state["basket_pos"][:2]))}


def reach_tolerance(args, repertoire: SkillRepertoire, config: MilaConfig) -> dict:
    """Success of the clean oracle plans with the reach goal moved by each of args.reach_offsets cm."""
    env = MilaPandaEnv(task="clean", object_set="test", image_height=32, image_width=32)
    seeds = range(TEST_SEED, TEST_SEED + args.episodes)
    plans = {seed: oracle_plan(run_expert_episode(env, seed), repertoire.n_skills, config.dt)
             for seed in tqdm(seeds, desc="expert plans")}
    rng = np.random.default_rng(0)
    rows = []
    for offset_cm in args.reach_offsets:
        runs = []
        for seed, plan in tqdm(plans.items(), desc=f"reach goal {offset_cm:g} cm off"):
            if plan is None:
                continue
            angle = rng.uniform(0.0, 2.0 * np.pi)
            goal, duration = plan[0]
            moved = goal + offset_cm / 100.0 * np.array([np.cos(angle), np.sin(angle), 0.0])
            runs.append(run_plan(env, seed, [(moved, duration), *plan[1:]], repertoire, config))
        rows.append({"offset_cm": offset_cm, "episodes": len(runs), "success": sum(r["success"] for r in runs),
                     "ended_in_reach": sum(r["stage"] == STAGES.index("reach") for r in runs)})
    env.close()
    return {"rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="held-out seeds per variant")
    parser.add_argument("--variants", nargs="+", default=["clean"])
    parser.add_argument("--untied", action="store_true", help="fit every axis on its own (MiLa ties x and y)")
    parser.add_argument("--demos-per-skill", type=int, default=6,
                        help="1 fits the DMP, the rest its covariance (8 components need about 6)")
    parser.add_argument("--reach-offsets", type=float, nargs="+", metavar="CM", default=None,
                        help="instead of the variants: the clean seeds with the reach goal moved by each offset")
    parser.add_argument("--output", type=Path, default=Path("outputs/oracle_plans"))
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    config = MilaConfig(tied_dims=[] if args.untied else MilaConfig().tied_dims)
    started = time.time()
    repertoire = fit_from_expert(args.demos_per_skill, config)
    if args.reach_offsets:
        result = reach_tolerance(args, repertoire, config)
        args.output.mkdir(parents=True, exist_ok=True)
        out = args.output / "reach_tolerance.json"
        out.write_text(json.dumps({**result, "wall_s": time.time() - started}, indent=1))
        print("| reach goal off by (cm) | success | ended in stage reach |\n|---|---|---|")
        for row in result["rows"]:
            print(f"| {row['offset_cm']:g} | {row['success']}/{row['episodes']} | {row['ended_in_reach']} |")
        print(f"wrote {out} ({time.time() - started:.0f} s)")
        return 0
    results = {}
    # The plans come from the expert's clean episode of each seed (a seed gives the same layout in
    # every variant): a plan is what one glance at the scene could give, and the expert's own
    # episode under pushes holds its recoveries (a re-approach inside the push) that no plan has.
    planner_env = MilaPandaEnv(task="clean", object_set="test", image_height=32, image_width=32)
    for variant in args.variants:
        env = MilaPandaEnv(task=variant, object_set="test", image_height=32, image_width=32)
        rows = []
        for seed in tqdm(range(TEST_SEED, TEST_SEED + args.episodes), desc=f"oracle plans, {variant}"):
            clean = run_expert_episode(planner_env, seed)
            plan = oracle_plan(clean, repertoire.n_skills, config.dt)
            expert = clean if variant == "clean" else run_expert_episode(env, seed)
            row = {"seed": seed, "expert_success": expert.success}
            row.update(run_plan(env, seed, plan, repertoire, config) if plan else {"success": False, "stage": -1})
            rows.append(row)
        env.close()
        results[variant] = rows
    planner_env.close()
    summary = {v: {"episodes": len(r), "expert_success": sum(x["expert_success"] for x in r),
                   "oracle_success": sum(x["success"] for x in r),
                   "reached_push_stage": sum(x["stage"] >= 2 for x in r)} for v, r in results.items()}
    name = "untied" if args.untied else "tied_xy"
    args.output.mkdir(parents=True, exist_ok=True)
    out = args.output / f"{name}.json"
    out.write_text(json.dumps({"skills": config.skill_names, "tied_dims": config.tied_dims,
                               "marker_tolerance_m": MARKER_TOLERANCE, "summary": summary, "episodes": results,
                               "wall_s": time.time() - started}, indent=1))
    for variant, s in summary.items():
        print(f"{name} {variant}: oracle-plan success {s['oracle_success']}/{s['episodes']}, "
              f"object in basket (push stage) {s['reached_push_stage']}/{s['episodes']}, "
              f"expert {s['expert_success']}/{s['episodes']}")
    print(f"wrote {out} ({time.time() - started:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
