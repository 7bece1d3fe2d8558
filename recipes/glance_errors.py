"""What a trained MiLa checkpoint's glances predict, skill by skill, against the expert's truth.

    python -m recipes.glance_errors --checkpoint outputs/mila_targets/train/checkpoints/last/pretrained_model \
        --one-shot-root outputs/mila_targets/data/one_shot --episodes 10

The expert solves each held-out seed (clean, `object_set=test`, the seeds lerobot-eval uses);
its motion primitives (a diagnostic here, never given to the policy) say where each skill
started and ended. Each skill's glance is then taken on the image at the skill's true start,
from the true previous goal, once with the meta-parameters and once with the parameters
adapted on the object's one-shot demo, and its goal and duration are compared with the truth.

This separates what the high-level policy learned from how the episode then went: a goal 10 cm
off fails the task whatever the low level does (recipes.oracle_plans measures the low level
with perfect plans). Writes a Markdown table and a JSON file next to the checkpoint's run
(--output).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_mila.data.collection.segments import clean_skill_runs
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import MilaPandaEnv
from lerobot_mila.policy_rollout import load_policy

TEST_SEED = 1000


def glance_errors(policy, record, params) -> list[dict] | None:
    """Per skill: goal error (m) and duration error (s) of the glance at its true start."""
    runs, _ = clean_skill_runs(np.asarray(record.primitives))
    if not runs:
        return None
    config = policy.config
    actions = np.asarray(record.actions)[:, :3].astype(np.float64)
    start = torch.tensor(np.asarray(record.states[0])[list(config.ee_position_indices)], dtype=torch.float32)
    out = []
    for skill, first, end in runs:
        image = torch.from_numpy(np.asarray(record.frames[first])).permute(2, 0, 1).float().div(255.0).unsqueeze(0)
        with torch.no_grad():
            goal, duration = policy.glance(image, skill, start.unsqueeze(0), params)
        true_goal = actions[end - 1]
        out.append({"skill": config.skill_names[skill],
                    "goal_error_m": float(np.linalg.norm(goal[0].numpy() - true_goal)),
                    "duration_error_s": float(duration[0]) - (end - first) * config.dt})
        start = torch.tensor(true_goal, dtype=torch.float32)
    return out


def table(rows: dict[str, list[list[dict]]], skills: list[str]) -> str:
    lines = ["| parameters | " + " | ".join(f"{s} goal (cm)" for s in skills) + " | "
             + " | ".join(f"{s} tau (s)" for s in skills) + " |",
             "|---|" + "---|" * (2 * len(skills))]
    for name, episodes in rows.items():
        goal = [np.median([e[i]["goal_error_m"] for e in episodes]) * 100 for i in range(len(skills))]
        tau = [np.median([abs(e[i]["duration_error_s"]) for e in episodes]) for i in range(len(skills))]
        lines.append(f"| {name} | " + " | ".join(f"{g:.1f}" for g in goal) + " | "
                     + " | ".join(f"{t:.2f}" for t in tau) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="a MiLa pretrained_model directory")
    parser.add_argument("--one-shot-root", type=Path, required=True, help="the one-shot dataset's root")
    parser.add_argument("--one-shot-repo-id", default=None, help="its repo id (default: local/<root folder name>)")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--output", type=Path, default=None, help="default: next to the checkpoint's run")
    args = parser.parse_args(argv)
    if not (args.checkpoint / "config.json").is_file():
        parser.error(f"{args.checkpoint} is not a checkpoint (no config.json): train one with recipes.mila_targets")
    if not (args.one_shot_root / "meta" / "info.json").is_file():
        parser.error(f"{args.one_shot_root} is not a LeRobot dataset: collect it with lerobot-mila-collect one-shot")
    repo_id = args.one_shot_repo_id or f"local/{args.one_shot_root.name}"
    output = args.output or args.checkpoint.parents[2] / "glance_errors"
    output.mkdir(parents=True, exist_ok=True)

    loaded = load_policy(args.checkpoint, adaptation_repo_id=repo_id, adaptation_root=args.one_shot_root,
                         frame_cache_dir=output / "frame_cache", variant="clean", image_size=args.image_size)
    policy = loaded.policy
    env = MilaPandaEnv(task="clean", object_set="test", image_height=args.image_size, image_width=args.image_size)
    rows: dict[str, list[list[dict]]] = {"meta-parameters (z0)": [], "one-shot adapted": []}
    seeds = []
    for seed in tqdm(range(TEST_SEED, TEST_SEED + args.episodes), desc="expert + glances", unit="ep"):
        record = run_expert_episode(env, seed)
        meta = glance_errors(policy, record, None)
        if meta is None or not record.success:
            continue
        seeds.append(seed)
        rows["meta-parameters (z0)"].append(meta)
        rows["one-shot adapted"].append(glance_errors(policy, record, policy.params_for_task(record.task)))
    env.close()
    if not seeds:
        raise SystemExit("the expert solved none of the seeds cleanly: nothing to compare with")
    text = (f"# Glance errors of {args.checkpoint}\n\nMedians over {len(seeds)} held-out clean episodes "
            f"(seeds {seeds[0]}..{seeds[-1]}), each skill's glance at its true start.\n\n"
            + table(rows, list(policy.config.skill_names)) + "\n")
    (output / "glance_errors.md").write_text(text)
    (output / "glance_errors.json").write_text(json.dumps({"seeds": seeds, **rows}, indent=1))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
