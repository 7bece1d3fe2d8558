"""The main job on a small built-in default: ``lerobot-mila-demo``.

The whole path, small: collect the three datasets (meta-training demos of a subset of the
training objects, the skills set, one one-shot demo per held-out object), train MiLa briefly with
``lerobot-train``, evaluate it with ``lerobot-eval`` on the occlusion variant with the held-out
objects and one-shot adaptation (success summary + LeRobot's evaluation videos), then run one
episode in this process to draw the planner's planned DMP paths against the executed
end-effector path.

Everything goes to --output (default outputs/demo); a rerun skips the finished stages (complete
datasets, the checkpoint, eval_info.json, the picture). A briefly trained MiLa succeeds rarely:
the default is sized for the path to run in minutes, not for the paper's numbers (see
recipes/mila_targets.py for those).

``lerobot-mila-demo --expert-only`` is the quick check without learning: the scripted expert for
a few episodes and a picture of one.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from tqdm import tqdm

from lerobot_mila.envs import VARIANTS


def expert_only(args) -> int:
    from lerobot_mila.data.rollout import run_expert_episode
    from lerobot_mila.data.visualize import episode_picture
    from lerobot_mila.envs import MilaPandaEnv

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


def demo_datasets(output: Path, args):
    from lerobot_mila.pipeline import Datasets, DatasetSpec, object_subset

    data = output / "data"
    subset = object_subset(data / "meta_objects.yaml", every=args.object_stride)
    return Datasets(
        meta=DatasetSpec("meta", data / "meta", "local/mila_demo_meta", args.meta_episodes, subset, args.image_size),
        skills=DatasetSpec("skills", data / "skills", "local/mila_demo_skills", args.skills_episodes, None,
                           args.image_size),
        one_shot=DatasetSpec("one-shot", data / "one_shot", "local/mila_demo_one_shot", 1, "test", args.image_size),
    )


def full(args) -> int:
    from lerobot_mila import pipeline
    from lerobot_mila.envs import MilaPandaEnv
    from lerobot_mila.plan_picture import plan_picture
    from lerobot_mila.policy_rollout import load_policy, run_policy_episode

    output = args.output
    output.mkdir(parents=True, exist_ok=True)
    summary_path = output / "summary.json"
    previous = json.loads(summary_path.read_text()).get("stage_seconds", {}) if summary_path.is_file() else {}
    clock = pipeline.StageClock(previous=previous)
    datasets = demo_datasets(output, args)

    clock.stage("1/4 datasets (lerobot-mila-collect)")
    if set(pipeline.ensure_datasets(datasets.all(), workers=args.workers).values()) == {"reused"}:
        clock.reused()

    clock.stage("2/4 training (lerobot-train --policy.type=mila)")
    if pipeline.checkpoint_path(output / "train").is_dir():
        clock.reused()
    checkpoint = pipeline.train(output / "train", datasets, steps=args.steps, batch_size=args.batch_size,
                                image_size=args.image_size)

    clock.stage(f"3/4 evaluation (lerobot-eval, {args.variant}, held-out objects, one-shot adapted, "
                f"{args.episodes} episodes)")
    if (output / f"eval_{args.variant}" / "eval_info.json").is_file():
        clock.reused()
    summary = pipeline.evaluate(checkpoint, output / f"eval_{args.variant}", datasets, variant=args.variant,
                                n_episodes=args.episodes, seed=args.seed, image_size=args.image_size,
                                episode_length=args.episode_length)

    clock.stage("4/4 planned vs executed (one episode in this process)")
    picture = output / "plan_vs_executed.png"
    record_path = output / "plan_episode.json"
    if picture.is_file() and record_path.is_file():
        print(f"  reusing {picture}")
        clock.reused()
        record = json.loads(record_path.read_text())
    else:
        loaded = load_policy(checkpoint, adaptation_repo_id=datasets.one_shot.repo_id,
                             adaptation_root=datasets.one_shot.root, frame_cache_dir=output / "frame_cache",
                             variant=args.variant, image_size=args.image_size)
        env = MilaPandaEnv(task=args.variant, object_set="test", image_height=args.image_size,
                           image_width=args.image_size)
        episode = run_policy_episode(loaded, env, seed=args.seed, max_steps=args.episode_length, variant=args.variant)
        env.close()
        plan_picture(episode, picture)
        record = {"seed": episode.seed, "object": episode.object_name, "steps": len(episode),
                  "success": episode.success, "misplaced": episode.misplaced,
                  "glances": [{"step": p.step, "skill": p.skill_name, "goal": p.goal.round(4).tolist(),
                               "duration_s": round(p.duration, 2)} for p in episode.plans]}
        record_path.write_text(json.dumps(record, indent=1))
    clock.stop()

    timing = output / "train" / "pipeline_timing.json"
    trained_steps = json.loads(timing.read_text())["steps"] if timing.is_file() else args.steps
    result = {"eval": summary, "trained_steps": trained_steps, "plan_episode": record, "checkpoint": str(checkpoint),
              "stage_seconds": clock.stages, "this_run_s": round(clock.total_s, 1)}
    summary_path.write_text(json.dumps(result, indent=1))
    videos = summary["video_paths"]
    print(
        f"\nMiLa after {trained_steps} training steps, {args.variant} variant, held-out objects, one-shot adapted: "
        f"{summary['successes']}/{summary['n_episodes']} episodes succeeded ({summary['pc_success']:.0f}%).\n"
        f"  (A briefly trained MiLa rarely succeeds; recipes/mila_targets.py trains for the paper's numbers.)\n"
        f"  Planned vs executed: {picture} ({record['object']}, seed {record['seed']}, "
        f"{'success' if record['success'] else 'failure'}, {len(record['glances'])} glances)\n"
        f"  Evaluation video{'s' if len(videos) != 1 else ''}: {', '.join(videos) if videos else 'none'}\n"
        f"  eval_info.json: {output / f'eval_{args.variant}' / 'eval_info.json'}\n"
        f"  Checkpoint: {checkpoint}\n"
        f"  Logs: {output / 'train.log'}, {output / f'eval_{args.variant}.log'}; summary: {output / 'summary.json'}\n"
        f"  Stages (s, as first run): {clock.stages}; this run {clock.total_s:.0f} s (a rerun skips finished stages)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--expert-only", action="store_true", help="only the scripted expert and a picture (fast)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="evaluation episodes (default 5; with --expert-only, expert episodes, default 3)")
    parser.add_argument("--variant", default="occlusion", choices=VARIANTS)
    parser.add_argument("--object-set", default="train", help="--expert-only: train, test or a YAML/JSON file")
    parser.add_argument("--seed", type=int, default=None, help="first evaluation seed (default 1000; expert-only 0)")
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    parser.add_argument("--meta-episodes", type=int, default=2, help="meta demos per training object (default 2)")
    parser.add_argument("--object-stride", type=int, default=2,
                        help="meta set: every N-th training object (default 2: 9 of the 18)")
    parser.add_argument("--skills-episodes", type=int, default=6, help="skills demos per skill (default 6)")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--steps", type=int, default=500, help="training steps (default 500)")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--episode-length", type=int, default=300)
    parser.add_argument("--workers", type=int, default=None, help="collection workers (default: the cores)")
    args = parser.parse_args(argv)
    if args.expert_only:
        args.episodes = 3 if args.episodes is None else args.episodes
        args.seed = 0 if args.seed is None else args.seed
        if args.episodes < 1:
            parser.error("--episodes must be at least 1")
        return expert_only(args)
    args.episodes = 5 if args.episodes is None else args.episodes
    args.seed = 1000 if args.seed is None else args.seed
    if args.episodes < 1 or args.steps < 1:
        parser.error("--episodes and --steps must be at least 1")
    return full(args)


if __name__ == "__main__":
    raise SystemExit(main())
