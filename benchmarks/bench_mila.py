"""Where a MiLa training step spends its time: LeRobot's data loader against the policy update,
and MiLa's frame source (memory-mapped cache) against the alternatives.

Measured, per training step at batch size B (every number a median over steps):
  loader      LeRobot's DataLoader over the dataset (single frames, video decoded per frame:
              what lerobot-train does before every step; MiLa only needs `episode_index` of it)
  update      MilaPolicy.forward + backward + Adam step (MAML, second order)
  frames/mmap the frames MiLa's forward reads (4 per demo, 2 demos per meta-example), from
              the uint8 memory-mapped cache built once
  frames/video the same frames decoded from the videos on every step (no cache)
  window      one sample with a symmetric delta window of the image over the episode
              (the alternative of delta indices with padding), per sample
  select_action  the policy acting in the occlusion env (one episode, --act-steps steps, LeRobot's
              processors as in lerobot-eval): a glance step (reads the image, predicts goal and
              duration) against a plain step (DMP step from the measured state only)

    python -m benchmarks.bench_mila                       (tiny datasets recorded in a temp dir)
    python -m benchmarks.bench_mila --train-root DIR --train-repo ID --skills-root DIR --skills-repo ID
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import median_seconds  # noqa: E402


def main() -> None:
    workdir = Path(tempfile.mkdtemp(prefix="bench_mila_"))
    try:
        run(workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def run(workdir: Path) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-root"), parser.add_argument("--train-repo", default="local/mila_meta_train")
    parser.add_argument("--skills-root"), parser.add_argument("--skills-repo", default="local/mila_skills")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--act-steps", type=int, default=150, help="env steps for the select_action latency")
    args = parser.parse_args()
    torch.set_num_threads(1)

    import lerobot_mila  # noqa: F401
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.video_utils import decode_video_frames
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    if args.train_root is None or args.skills_root is None:
        # Until the collector exists: the test suite's tiny recorder (2 objects x 2 demos).
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "policies"))
        from policy_datasets import SKILLS_REPO, TRAIN_REPO, build_policy_datasets

        print("recording tiny datasets (about a minute) ...")
        data = build_policy_datasets(workdir / "data")
        args.train_root, args.train_repo = str(data.train_root), TRAIN_REPO
        args.skills_root, args.skills_repo = str(data.skills_root), SKILLS_REPO

    dataset = LeRobotDataset(args.train_repo, root=args.train_root)
    config = PreTrainedConfig.get_choice_class("mila")(
        device="cpu", push_to_hub=False, skills_repo_id=args.skills_repo, skills_root=args.skills_root,
        image_size=args.image_size, frame_cache_dir=str(workdir / "cache"))
    start = time.perf_counter()
    policy = make_policy(config, ds_meta=dataset.meta)
    build_s = time.perf_counter() - start
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    optimizer = torch.optim.Adam(policy.get_optim_params(), lr=1e-3)
    loader = iter(torch.utils.data.DataLoader(dataset, batch_size=args.batch, shuffle=True, num_workers=0,
                                              drop_last=True))

    def next_batch():
        nonlocal loader
        try:
            return next(loader)
        except StopIteration:
            loader = iter(torch.utils.data.DataLoader(dataset, batch_size=args.batch, shuffle=True, drop_last=True))
            return next(loader)

    batches = []
    loader_s = median_seconds(lambda: batches.append(preprocessor(next_batch())), args.steps)

    def update():
        loss, _ = policy.forward(batches[len(batches) % len(batches) - 1])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    update_s = median_seconds(update, args.steps)

    index = policy.episodes
    rng = np.random.default_rng(0)
    picks = [(int(e), rng.integers(0, index.lengths[int(e)], size=4)) for e in rng.choice(index.episodes, 2 * args.batch)]

    def frames_mmap():
        for episode, frames in picks:
            demo = index.demo(episode)
            for f in frames:
                demo.frame(int(f))

    meta = dataset.meta
    key = config.image_key
    rows = {int(r["episode_index"]): r for r in meta.episodes}

    def frames_video():
        for episode, frames in picks:
            row = rows[episode]
            t0 = float(row[f"videos/{key}/from_timestamp"])
            decode_video_frames(Path(meta.root) / meta.get_video_file_path(episode, key),
                                [t0 + int(f) / meta.fps for f in sorted(set(frames.tolist()))], 1e-4)

    mmap_s = median_seconds(frames_mmap, args.steps)
    video_s = median_seconds(frames_video, max(3, args.steps // 3))
    longest = max(index.lengths.values())
    window = LeRobotDataset(args.train_repo, root=args.train_root,
                            delta_timestamps={key: [i / meta.fps for i in range(-longest, longest + 1)]})
    window_s = median_seconds(lambda: window[int(rng.integers(len(window)))], 3)

    print(f"\nMiLa training step, batch {args.batch}, image {args.image_size}px, {index.episodes.__len__()} episodes "
          f"({sum(index.lengths.values())} frames); policy built in {build_s:.1f} s (repertoire fit + frame cache)")
    print(f"  loader (LeRobot, per step)          {loader_s * 1e3:8.1f} ms")
    print(f"  update (forward+backward+step)      {update_s * 1e3:8.1f} ms")
    print(f"  -> data loading share of a step     {loader_s / (loader_s + update_s):8.1%}")
    print(f"  frames MiLa reads, mmap cache       {mmap_s * 1e3:8.2f} ms   (inside update)")
    print(f"  same frames decoded from video      {video_s * 1e3:8.1f} ms   ({video_s / mmap_s:.0f}x the cache)")
    print(f"  one delta-window sample ({2 * longest + 1} frames)  {window_s * 1e3:8.1f} ms   "
          f"(x{args.batch} per step = {window_s * args.batch / max(loader_s, 1e-9):.0f}x the single-frame loader)")

    latency = select_action_latency(policy, config, preprocessor, postprocessor, args)
    print(f"  select_action, glance step          {latency['glance_ms']:8.1f} ms   ({latency['glance_steps']} steps)")
    print(f"  select_action, plain step           {latency['plain_ms']:8.2f} ms   ({latency['plain_steps']} steps)")


def select_action_latency(policy, config, preprocessor, postprocessor, args) -> dict:
    """Median select_action time at glance and plain steps over one occlusion episode (meta-parameters)."""
    from lerobot.envs.factory import make_env_config, make_env_pre_post_processors

    from lerobot_mila.envs import MilaPandaEnv
    from lerobot_mila.policy_rollout import LoadedPolicy, latency_ms, run_policy_episode

    policy.eval()
    env_cfg = make_env_config("mila_panda", task="occlusion", observation_height=args.image_size,
                              observation_width=args.image_size)
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=config)
    env = MilaPandaEnv(task="occlusion", object_set="test", image_height=args.image_size, image_width=args.image_size)
    loaded = LoadedPolicy(policy, preprocessor, postprocessor, env_pre, env_post)
    episode = run_policy_episode(loaded, env, seed=0, max_steps=args.act_steps, variant="occlusion")
    env.close()
    return latency_ms([episode])


if __name__ == "__main__":
    main()
