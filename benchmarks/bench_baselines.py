"""What the baselines cost: the env's privileged option, and a training step and an action of
gcbc and maml, each against a baseline measured in the same process.

  reset       MilaPandaEnv.reset with --env.privileged=true (the demonstrator solves the episode
              on a clean twin for the goal images) against a plain reset
  step        a privileged env step against a plain one (the extra observation keys)
  training    per policy, LeRobot's DataLoader per step against the policy update (forward +
              backward + Adam): the data loading share of a step
  act         per policy, select_action on an env observation against one env step

    python -m benchmarks.bench_baselines                  (tiny datasets recorded in a temp dir)
    python -m benchmarks.bench_baselines --train-root DIR --train-repo ID --oneshot-root DIR --oneshot-repo ID
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import median_seconds  # noqa: E402

BATCH = {"gcbc": 32, "maml": 8}  # recipes.comparison's batch sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-root"), parser.add_argument("--train-repo", default="local/mila_meta_train")
    parser.add_argument("--oneshot-root"), parser.add_argument("--oneshot-repo", default="local/mila_oneshot")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--image-size", type=int, default=64)
    args = parser.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="bench_baselines_"))
    try:
        run(args, workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def run(args, workdir: Path) -> None:
    torch.set_num_threads(1)
    import lerobot_mila  # noqa: F401
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_policy

    from lerobot_mila.envs import MilaPandaEnv

    if args.train_root is None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "policies"))
        from policy_datasets import ONESHOT_REPO, TRAIN_REPO, build_policy_datasets

        print("recording tiny datasets (about a minute) ...")
        data = build_policy_datasets(workdir / "data")
        args.train_root, args.train_repo = str(data.train_root), TRAIN_REPO
        args.oneshot_root, args.oneshot_repo = str(data.oneshot_root), ONESHOT_REPO

    size = args.image_size
    plain = MilaPandaEnv(task="occlusion", object_set="test", image_height=size, image_width=size)
    privileged = MilaPandaEnv(task="occlusion", object_set="test", image_height=size, image_width=size, privileged=True)
    seeds = iter(range(10_000))
    reset_plain = median_seconds(lambda: plain.reset(seed=next(seeds)), 5)
    reset_privileged = median_seconds(lambda: privileged.reset(seed=next(seeds)), 5)
    action = np.array([0.45, 0.0, 0.2, 0.0], dtype=np.float32)
    step_plain = median_seconds(lambda: plain.step(action), 30)
    step_privileged = median_seconds(lambda: privileged.step(action), 30)
    print(f"\nenv at {size}px, occlusion variant (medians)")
    print(f"  reset, plain                   {reset_plain * 1e3:8.1f} ms")
    print(f"  reset, privileged              {reset_privileged * 1e3:8.1f} ms   ({reset_privileged / reset_plain:.0f}x)")
    print(f"  step, plain                    {step_plain * 1e3:8.1f} ms")
    print(f"  step, privileged               {step_privileged * 1e3:8.1f} ms   ({step_privileged / step_plain:.2f}x)")

    dataset = LeRobotDataset(args.train_repo, root=args.train_root)
    obs, _ = privileged.reset(seed=0)
    for policy_type, batch_size in BATCH.items():
        extra = {"adaptation_repo_id": args.oneshot_repo, "adaptation_root": args.oneshot_root,
                 "frame_cache_dir": str(workdir / "cache")} if policy_type == "maml" else {}
        config = PreTrainedConfig.get_choice_class(policy_type)(device="cpu", push_to_hub=False, image_size=size,
                                                                **extra)
        policy = make_policy(config, ds_meta=dataset.meta)
        optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
        loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=True, drop_last=True)
        batches, source = [], iter(loader)

        def load():
            nonlocal source
            try:
                batches.append(next(source))
            except StopIteration:
                source = iter(loader)
                batches.append(next(source))

        def update():
            loss, _ = policy.forward(batches[-1])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

        load_s = median_seconds(load, args.steps)
        update_s = median_seconds(update, args.steps)
        observation = preprocess_observation({k: v[None] if isinstance(v, np.ndarray) else
                                              {c: im[None] for c, im in v.items()} for k, v in obs.items()})
        observation["task"] = [privileged.task_description]
        policy.eval()
        with torch.inference_mode():
            policy.select_action(observation)  # MAML adapts here once per task (cached after)
            act_s = median_seconds(lambda: policy.select_action(observation), 30)
        print(f"\n{policy_type}, batch {batch_size}, {size}px")
        print(f"  loader (LeRobot, per step)     {load_s * 1e3:8.1f} ms")
        print(f"  update (forward+backward+step) {update_s * 1e3:8.1f} ms")
        print(f"  -> data loading share          {load_s / (load_s + update_s):8.1%}")
        print(f"  select_action                  {act_s * 1e3:8.2f} ms   ({act_s / step_plain:.2f}x a plain env step)")
    plain.close()
    privileged.close()


if __name__ == "__main__":
    main()
