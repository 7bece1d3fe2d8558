"""The main job on a small built-in default: ``lerobot-mila-demo``.

For now (the policies come later): run the scripted expert for a few episodes in the occlusion
variant, print a success summary and write a picture of one episode.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tqdm import tqdm

from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.data.visualize import episode_picture
from lerobot_mila.envs import VARIANTS, MilaPandaEnv


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--variant", default="occlusion", choices=VARIANTS)
    parser.add_argument("--object-set", default="train", help="train, test or a YAML/JSON file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")

    env = MilaPandaEnv(task=args.variant, object_set=args.object_set)
    start = time.time()
    records = []
    bar = tqdm(range(args.episodes), desc=f"expert episodes ({args.variant})", unit="ep")
    for k in bar:
        records.append(run_expert_episode(env, seed=args.seed + k))
        bar.set_postfix(success=f"{sum(r.success for r in records)}/{len(records)}")
    env.close()

    shown = next((r for r in records if r.success and any(r.occluded)), records[0])
    picture = episode_picture(
        frames=shown.frames,
        ee_path=shown.ee_path,
        stages=shown.stages,
        occluded=shown.occluded,
        path=args.output / "episode.png",
        title=f"{args.variant}: {shown.object_name} ({'success' if shown.success else 'failure'})",
    )
    successes = sum(r.success for r in records)
    print(
        f"\n{successes}/{len(records)} expert episodes succeeded in the {args.variant} variant "
        f"({sum(r.misplaced for r in records)} with misplacement), "
        f"{sum(len(r) for r in records)} steps in {time.time() - start:.0f} s. Picture: {picture}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
