"""The MiLa paper's comparison table, reproduced in simulation: MiLa, MiLa-NoWeight, MAML and GCBC,
and LeRobot's ACT as a reference beyond the paper, trained by lerobot-train on the same demos and
evaluated by lerobot-eval on the held-out objects under four conditions.

    python -m recipes.comparison            # full: about 3 h 50 on 2 cores (session 9 estimate)
    python -m recipes.comparison --quick    # tiny, the same code path (about 15 min)

Stages (each skipped when its result is in --output, default outputs/comparison[_quick], so an
interrupted run resumes where it stopped):
  1. datasets: the meta demos (25 per training object), the skills (6 per skill) and one one-shot
     demo per held-out object, collected into <output>/data, or the complete ones in --data DIR;
  2. lerobot-train per method (METHODS: policy type, steps, batch size, flags), or --checkpoint
     METHOD=PATH to use a trained one; each saves SAVES_PER_TRAINING checkpoints, and one cut
     short resumes from its last (--resume); and lerobot-eval per cell (method x condition):
     --episodes on seeds --seed.. with the env's episode log (misplacement, stages reached, jerk);
     MiLa and MAML adapt on the one-shot demo, the baselines get the env's privileged subtask and
     goal images. Trainings and cells share --jobs slots (recipes/schedule.py): the longest
     trainings first, at most --train-jobs at a time, and a method's cells as soon as its
     checkpoint exists, so a core that a lone training leaves free evaluates;
  3. comparison.md (the paper's table per condition, per-subtask success, jerk, videos),
     comparison.json and comparison.png (recipes/comparison_report.py).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_mila import pipeline
from lerobot_mila.data.collection.sidecar import read_sidecar
from lerobot_mila.envs.episode_log import read_episode_log

from recipes import comparison_report, schedule

CONDITIONS = ("clean", "occlusion", "perturbation", "occlusion_perturbation")


@dataclass(frozen=True)
class Method:
    label: str
    policy_type: str
    steps: int
    batch_size: int
    args: tuple[str, ...] = ()
    why: str = ""
    minutes: float = 0.0  # training wall time beside one other training here; the longest start first


METHODS = {
    "mila": Method("MiLa", "mila", 5607, 8, why="recipes.mila_targets' budget: 51 min alone on 2 cores",
                   minutes=58),
    "mila_noweight": Method("MiLa-NoWeight", "mila_noweight", 5607, 8, why="MiLa's steps", minutes=58),
    "maml": Method("MAML", "maml", 4000, 8, why="17 min alone: 4 steps/s at batch 8 with 8 frames per segment",
                   minutes=30),
    "gcbc": Method("GCBC", "gcbc", 6000, 32,
                   why="14 min; 4.4 passes over the 43,730 frames, the training action error 1.1 cm at the end",
                   minutes=26),
    "act": Method("ACT (LeRobot, reference)", "act", 6000, 8, (
        "--policy.pretrained_backbone_weights=null", "--policy.chunk_size=20", "--policy.n_action_steps=10",
        "--policy.dim_model=256", "--policy.dim_feedforward=1024", "--policy.optimizer_lr=1e-4",
        "--policy.optimizer_lr_backbone=1e-4",
    ), why="no downloaded weights; a smaller transformer and 2 s chunks for 64 px frames and 10 s demos",
       minutes=77),
}
QUICK_STEPS = 10
SAVES_PER_TRAINING = 5  # a training cut short (a session's end) resumes from the last of these


class RecipeInputError(SystemExit):
    """Bad input to the recipe: the message says what is missing and how to make it."""

    def __init__(self, message: str):
        super().__init__(f"recipes.comparison: {message}")


def datasets_for(args) -> pipeline.Datasets:
    tag = "_quick" if args.quick else ""
    data = args.data or args.output / "data"
    subset = "train" if args.data else pipeline.object_subset(data / "meta_objects.yaml", every=args.object_stride)

    def spec(kind: str, folder: str, default_repo: str, episodes: int, object_set: str | None):
        root = data / folder
        sidecar = read_sidecar(root) if args.data else None
        repo_id = sidecar.get("repo_id", default_repo) if sidecar else default_repo
        return pipeline.DatasetSpec(kind, root, repo_id, episodes, object_set, args.image_size)

    datasets = pipeline.Datasets(
        meta=spec("meta", "meta", f"local/mila_targets_meta{tag}", args.meta_episodes, subset),
        skills=spec("skills", "skills", f"local/mila_targets_skills{tag}", args.skills_episodes, None),
        one_shot=spec("one-shot", "one_shot", f"local/mila_targets_one_shot{tag}", 1, "test"),
    )
    if args.data:
        for d in datasets.all():
            status = pipeline.dataset_status(d.root)
            if status != "complete":
                raise RecipeInputError(
                    f"--data {args.data}: the {d.kind} dataset {d.root} is {status}. Collect it with "
                    f"`lerobot-mila-collect {d.kind} --root {d.root} --image-size {args.image_size}` (add --resume for an "
                    "incomplete one), "
                    "or run without --data to collect all datasets into the output folder")
    return datasets


def checkpoints_given(pairs: list[str]) -> dict[str, Path]:
    given = {}
    for pair in pairs:
        method, _, path = pair.partition("=")
        if method not in METHODS or not path:
            raise RecipeInputError(f"--checkpoint {pair!r}: write METHOD=PATH with METHOD one of {list(METHODS)}")
        path = Path(path)
        if not (path / "config.json").is_file() or not (path / "model.safetensors").is_file():
            raise RecipeInputError(
                f"--checkpoint {pair}: {path} is not a LeRobot checkpoint (no config.json and model.safetensors "
                "there; lerobot-train writes them to <output_dir>/checkpoints/last/pretrained_model). Train it "
                f"with this recipe by dropping --checkpoint {method}=..., or point at the pretrained_model folder")
        policy_type = json.loads((path / "config.json").read_text()).get("type")
        if policy_type != METHODS[method].policy_type:
            raise RecipeInputError(f"--checkpoint {pair}: that checkpoint is of policy type {policy_type!r}, "
                                   f"not {METHODS[method].policy_type!r}")
        given[method] = path
    return given


def train_method(key: str, datasets: pipeline.Datasets, args, slot: int) -> Path:
    method = METHODS[key]
    steps = QUICK_STEPS if args.quick else method.steps
    return pipeline.train(args.output / key / "train", datasets, steps=steps, batch_size=method.batch_size,
                          image_size=args.image_size, policy_type=method.policy_type, extra=method.args,
                          seed=args.train_seed, progress_position=slot,
                          save_every=max(1, steps // SAVES_PER_TRAINING))


def evaluate_cell(key: str, checkpoint: Path, condition: str, datasets: pipeline.Datasets, args, slot: int) -> dict:
    eval_dir = args.output / key / f"eval_{condition}"
    summary = pipeline.evaluate(checkpoint, eval_dir, datasets, variant=condition, n_episodes=args.episodes,
                                seed=args.seed, image_size=args.image_size, episode_length=args.episode_length,
                                policy_type=METHODS[key].policy_type, episode_log=True, progress_position=slot,
                                label=f"{key} {condition}")
    episodes = read_episode_log(eval_dir / "episodes.jsonl")
    return comparison_report.cell(key, condition, summary, episodes)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help=f"tiny run through the same code path ({QUICK_STEPS} "
                        "training steps per method, 2 episodes per cell)")
    parser.add_argument("--output", type=Path, default=None)
    parser.add_argument("--data", type=Path, default=None,
                        help="a folder with complete meta/, skills/ and one_shot/ datasets to use instead of collecting")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=list(CONDITIONS))
    parser.add_argument("--checkpoint", action="append", default=[], metavar="METHOD=PATH",
                        help="evaluate this checkpoint instead of training the method (repeatable)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per cell (default 50; quick 2)")
    parser.add_argument("--meta-episodes", type=int, default=None, help="meta demos per training object (25; quick 2)")
    parser.add_argument("--object-stride", type=int, default=None, help="meta set: every N-th training object (1; quick 6)")
    parser.add_argument("--skills-episodes", type=int, default=6)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--episode-length", type=int, default=None, help="env time limit in steps (300; quick 120)")
    parser.add_argument("--seed", type=int, default=1000, help="first evaluation seed")
    parser.add_argument("--train-seed", type=int, default=1000, help="lerobot-train --seed")
    parser.add_argument("--jobs", type=int, default=3, help="trainings and evaluation cells at a time")
    parser.add_argument("--train-jobs", type=int, default=2, help="of those, trainings at a time (each uses one core)")
    parser.add_argument("--workers", type=int, default=None, help="collection workers")
    args = parser.parse_args(argv)
    for name, (full, small) in {"episodes": (50, 2), "meta_episodes": (25, 2), "object_stride": (1, 6),
                                "episode_length": (300, 120)}.items():
        if getattr(args, name) is None:
            setattr(args, name, small if args.quick else full)
    args.output = args.output or Path("outputs/comparison_quick" if args.quick else "outputs/comparison")
    args.output.mkdir(parents=True, exist_ok=True)
    given = checkpoints_given(args.checkpoint)
    datasets = datasets_for(args)
    clock = pipeline.StageClock()

    clock.stage("1/3 datasets")
    pipeline.ensure_datasets(datasets.all(), workers=args.workers)

    to_train = sorted((m for m in args.methods if m not in given), key=lambda m: -METHODS[m].minutes)
    cells = [(m, c) for m in args.methods for c in args.conditions]
    clock.stage(f"2/3 lerobot-train of {len(to_train)} method(s) and lerobot-eval of {len(cells)} cells, "
                f"{args.jobs} at a time (at most {args.train_jobs} trainings)")

    def evaluations(method: str, checkpoint: Path) -> list:
        return [lambda slot, c=c: evaluate_cell(method, checkpoint, c, datasets, args, slot) for c in args.conditions]

    checkpoints, evaluated = schedule.train_then_evaluate(
        {m: lambda slot, m=m: train_method(m, datasets, args, slot) for m in to_train}, evaluations,
        trained=given, jobs=args.jobs, train_jobs=args.train_jobs)
    results = [cell for m in args.methods for cell in evaluated[m]]

    clock.stage("3/3 report")
    trainings = {m: comparison_report.training_info(args.output / m / "train", checkpoints[m]) for m in args.methods}
    text = comparison_report.markdown(results, trainings, METHODS, args)
    (args.output / "comparison.md").write_text(text)
    comparison_report.bar_chart(results, METHODS, args.conditions, args.output / "comparison.png")
    clock.stop()
    (args.output / "comparison.json").write_text(json.dumps(
        {"quick": args.quick, "cells": results, "training": trainings, "stage_seconds": clock.stages,
         "methods": {m: {"policy_type": METHODS[m].policy_type, "steps": METHODS[m].steps,
                         "batch_size": METHODS[m].batch_size, "args": list(METHODS[m].args)} for m in args.methods}},
        indent=1))
    print("\n" + text)
    print(f"Written: {args.output / 'comparison.md'}, comparison.json, comparison.png "
          f"(total {clock.total_s:.0f} s this run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
