"""How fast MiLa's high-level policy learns under one configuration: per-skill goal errors every
100 steps of a short in-process training run on the recipe's datasets.

    python -m recipes.learning_probe --data outputs/mila_targets/data --steps 800 \
        --set inner_steps=0 --set eq6_timing=predicted

The same loop as lerobot-train's (forward, backward, gradient clipping at 10, Adam), without its
start-up and checkpoints, so configurations can be compared in a few minutes each. `--set`
takes any MilaConfig field, parsed as lerobot-train parses --policy.<field>=<value>. With inner_steps=0 a
step costs about a fifth of a second-order MAML step, which is how the loss's defaults were
chosen (the closing note of issue 5 has the figures). The goal error is the distance of each
predicted goal from the demo at the skill's inferred end (goal_error_<skill>_m of lerobot-train).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="a folder with meta/ and skills/ datasets")
    parser.add_argument("--meta-repo-id", default="local/mila_targets_meta")
    parser.add_argument("--skills-repo-id", default="local/mila_targets_skills")
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        help="MilaConfig field=value, as lerobot-train's --policy.field=value")
    args = parser.parse_args(argv)
    for name in ("meta", "skills"):
        if not (args.data / name / "meta" / "info.json").is_file():
            parser.error(f"{args.data / name} is not a LeRobot dataset: run python -m recipes.mila_targets first "
                         "(its datasets stage), or point --data at a folder with meta/ and skills/")

    import draccus

    import lerobot_mila  # noqa: F401  (registers the policy)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    # draccus, as lerobot-train's --policy.<field>=<value> is parsed: the same values mean the same.
    config = draccus.parse(PreTrainedConfig.get_choice_class("mila"), args=[
        "--device=cpu", "--push_to_hub=false", f"--skills_repo_id={args.skills_repo_id}",
        f"--skills_root={args.data / 'skills'}", f"--frame_cache_dir={args.data.parent / 'frame_cache'}",
        *(f"--{item}" for item in args.overrides)])
    torch.manual_seed(args.seed)
    policy = make_policy(config, ds_meta=LeRobotDatasetMetadata(args.meta_repo_id, root=args.data / "meta"))
    optimizer = torch.optim.Adam(policy.get_optim_params(), args.lr)
    rng = np.random.default_rng(args.seed)
    names = list(config.skill_names)
    history, started = [], time.perf_counter()
    print(f"{' '.join(args.overrides) or 'defaults'}: goal error (cm) per skill {names}, mean over the last 50 steps")
    for step in range(1, args.steps + 1):
        batch = {"episode_index": torch.tensor(rng.choice(policy.episodes.episodes, args.batch_size))}
        loss, metrics = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)  # lerobot-train's default
        optimizer.step()
        history.append([metrics[f"goal_error_{n}_m"] * 100 for n in names] + [metrics.get("tau_error_s", np.nan)])
        if step % 100 == 0 or step == args.steps:
            recent = np.mean(history[-50:], axis=0)
            print(f"step {step:5d}  {time.perf_counter() - started:6.0f} s  goal cm "
                  + " ".join(f"{v:5.1f}" for v in recent[:-1]) + f"  tau error {recent[-1]:.2f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
