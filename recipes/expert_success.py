"""Success table of the scripted demonstrator: every variant on both object sets.

    python -m recipes.expert_success --episodes 50

The expert acts on the simulator's state, not on pixels, so the images are rendered at the
smallest size the env allows to keep the run short; success does not depend on them.
"""

from __future__ import annotations

import argparse
import json
import time
from multiprocessing import Pool
from pathlib import Path

from tqdm import tqdm

from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import VARIANTS, MilaPandaEnv

_ENVS: dict = {}


def _one(job: tuple[str, str, int]) -> tuple[str, str, int, bool, bool, int]:
    variant, object_set, seed = job
    key = (variant, object_set)
    if key not in _ENVS:
        _ENVS[key] = MilaPandaEnv(task=variant, object_set=object_set, image_height=32, image_width=32)
    record = run_expert_episode(_ENVS[key], seed=seed)
    return variant, object_set, seed, record.success, record.misplaced, len(record)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50, help="per variant and object set")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--output", type=Path, default=Path("outputs/expert_success.json"))
    args = parser.parse_args(argv)
    jobs = [(v, s, seed) for v in VARIANTS for s in ("train", "test") for seed in range(args.episodes)]
    start = time.time()
    results = []
    with Pool(args.workers) as pool:
        for r in tqdm(pool.imap_unordered(_one, jobs), total=len(jobs), desc="expert episodes", unit="ep"):
            results.append(r)
    rows = []
    print("\n| variant | object set | episodes | success | with misplacement | mean steps |")
    print("|---|---|---|---|---|---|")
    for v in VARIANTS:
        for s in ("train", "test"):
            cell = [r for r in results if r[0] == v and r[1] == s]
            ok = sum(r[3] for r in cell)
            mis = sum(r[3] and r[4] for r in cell)
            steps = sum(r[5] for r in cell) / len(cell)
            rows.append({"variant": v, "object_set": s, "episodes": len(cell), "success": ok, "misplaced": mis, "mean_steps": steps})
            print(f"| {v} | {s} | {len(cell)} | {100 * ok / len(cell):.0f}% ({ok}) | {mis} | {steps:.0f} |")
    failures = sorted((r[0], r[1], r[2]) for r in results if not r[3])
    print(f"\n{len(results)} episodes in {time.time() - start:.0f} s; failed seeds: {failures}")
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({"rows": rows, "failures": failures}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
