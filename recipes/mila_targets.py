"""MiLa against issue 5's targets: held-out objects, one-shot adapted, 50 episodes per variant.

    python -m recipes.mila_targets                 # full: about 1 h 45 min (55 min of it training)
    python -m recipes.mila_targets --quick         # tiny, same code path (a few minutes)

Targets: success >= 90% on clean, >= 80% on occlusion, >= 85% on perturbation; misplacement
<= 5%; trained on this machine's CPU in <= 60 min from the recipe's datasets.

Stages (each skipped when its result is in --output, default outputs/mila_targets[_quick]):
  1. datasets: meta (25 demos per training object), skills (6 per skill), one-shot (1 per held-out
     object), through lerobot_mila.pipeline.ensure_datasets;
  2. throughput: a short lerobot-train run measures steps/s; --steps is derived from --minutes
     (the budget covers the whole lerobot-train process, start-up and checkpoint included);
  3. lerobot-train --policy.type=mila for those steps, saving 5 checkpoints (a run cut short
     resumes from its last: lerobot_mila.pipeline.train);
  4. per variant, lerobot-eval on the held-out objects with one-shot adaptation (success, videos
     of the first 10 episodes), then the same seeds in this process
     (lerobot_mila.policy_rollout) for what eval_info.json does not hold: misplacement and
     select_action latency at glance steps and at plain steps; --eval-jobs variants at a time;
  5. results.md (table, targets, benchmarks) and results.json.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm import tqdm

from lerobot_mila import pipeline
from lerobot_mila.envs.task import STAGES

TARGETS = {"clean": 90.0, "occlusion": 80.0, "perturbation": 85.0}
MAX_MISPLACED_PC = 5.0
MAX_TRAIN_MINUTES = 60.0


def datasets_for(output: Path, args) -> pipeline.Datasets:
    data = output / "data"
    subset = pipeline.object_subset(data / "meta_objects.yaml", every=args.object_stride)
    tag = "_quick" if args.quick else ""
    return pipeline.Datasets(
        meta=pipeline.DatasetSpec("meta", data / "meta", f"local/mila_targets_meta{tag}", args.meta_episodes, subset,
                                  args.image_size),
        skills=pipeline.DatasetSpec("skills", data / "skills", f"local/mila_targets_skills{tag}", args.skills_episodes,
                                    None, args.image_size),
        one_shot=pipeline.DatasetSpec("one-shot", data / "one_shot", f"local/mila_targets_one_shot{tag}", 1, "test",
                                      args.image_size),
    )


def measure_throughput(output: Path, datasets: pipeline.Datasets, args) -> dict:
    path = output / "throughput.json"
    if path.is_file():
        print(f"  reusing {path}")
        return json.loads(path.read_text())
    probe = output / "throughput_probe"
    started = time.perf_counter()
    pipeline.train(probe / "train", datasets, steps=args.probe_steps, batch_size=args.batch_size,
                   image_size=args.image_size, log_freq=max(1, args.probe_steps // 10), extra=args.train_arg)
    wall = time.perf_counter() - started
    rates = pipeline.train_rates((probe / "train.log").read_text(), args.batch_size)
    if rates is None:
        raise RuntimeError(f"no updt_s/data_s lines in {probe / 'train.log'}")
    # Fixed cost of a run (start-up, repertoire fit, frame cache, checkpoint) = wall - steps / rate.
    rates["overhead_s"] = max(0.0, wall - args.probe_steps / rates["steps_per_s"])
    rates["probe_wall_s"], rates["probe_steps"] = wall, args.probe_steps
    path.write_text(json.dumps(rates, indent=1))
    return rates


def steps_for(minutes: float, rates: dict, margin: float = 0.9) -> int:
    """Training steps that fit in `minutes` of wall time at the measured rate, with a margin."""
    return max(1, int(math.floor((minutes * 60.0 * margin - rates["overhead_s"]) * rates["steps_per_s"])))


def in_process_pass(checkpoint: Path, datasets: pipeline.Datasets, variant: str, seeds: list[int], args,
                    output: Path) -> dict:
    """The lerobot-eval seeds again in this process: misplacement, success, select_action latency."""
    from lerobot_mila.envs import MilaPandaEnv
    from lerobot_mila.policy_rollout import latency_ms, load_policy, run_policy_episode

    path = output / f"rollout_{variant}.json"
    if path.is_file():
        print(f"  reusing {path}")
        return json.loads(path.read_text())
    loaded = load_policy(checkpoint, adaptation_repo_id=datasets.one_shot.repo_id,
                         adaptation_root=datasets.one_shot.root, frame_cache_dir=output / "frame_cache",
                         variant=variant, image_size=args.image_size)
    env = MilaPandaEnv(task=variant, object_set="test", image_height=args.image_size, image_width=args.image_size)
    episodes = []
    bar = tqdm(seeds, desc=f"in-process {variant}", unit="ep")
    for seed in bar:
        episodes.append(run_policy_episode(loaded, env, seed=seed, max_steps=args.episode_length, variant=variant))
        bar.set_postfix(success=f"{sum(e.success for e in episodes)}/{len(episodes)}")
    env.close()
    # Steps after the first glance of each episode (the first includes the one-shot adaptation
    # the first time a task is seen) are what the latency is about.
    result = {"seeds": seeds, "success": [e.success for e in episodes], "misplaced": [e.misplaced for e in episodes],
              "failure_reason": [e.failure_reason for e in episodes], "final_stage": [e.final_stage for e in episodes],
              "waited_s": [float(e.waiting.sum() * e.dt) for e in episodes],
              "latency": latency_ms(episodes)}
    path.write_text(json.dumps(result, indent=1))
    return result


def evaluate_variant(checkpoint: Path, datasets: pipeline.Datasets, variant: str, args, output: Path) -> dict:
    """lerobot-eval on one variant, then its in-process replay: the variant's row of the table."""
    summary = pipeline.evaluate(checkpoint, output / f"eval_{variant}", datasets, variant=variant,
                                n_episodes=args.episodes, seed=args.seed, image_size=args.image_size,
                                episode_length=args.episode_length)
    replay = in_process_pass(checkpoint, datasets, variant, summary["seeds"], args, output)
    row = pipeline.variant_row(variant, summary, replay["misplaced"])
    row["latency"] = replay["latency"]
    waited = replay.get("waited_s")  # an older replay file has no waits
    row["glance_waits"] = None if waited is None else {"episodes": sum(w > 0 for w in waited),
                                                       "total_s": float(sum(waited))}
    row["agreement"] = sum(a == b for a, b in zip(summary["per_episode_success"], replay["success"], strict=True))
    row["videos"] = summary["video_paths"][:2]
    # Where the failed episodes of the replay stopped (an older replay file has no stages).
    stages = [s for s, ok in zip(replay.get("final_stage", []), replay["success"], strict=False) if not ok]
    row["failures_by_stage"] = {name: stages.count(i) for i, name in enumerate(STAGES[:-1])} if stages else None
    return row


def report(rows: list[dict], bench: dict, train_info: dict, args) -> str:
    lines = [f"# MiLa on issue 5's targets{' (quick mode: NOT the targets run)' if args.quick else ''}", "",
             f"Held-out objects (`--env.object_set=test`), one-shot adapted, {args.episodes} episodes per variant, "
             f"seeds {args.seed}..{args.seed + args.episodes - 1}; success from `lerobot-eval`, misplacement from the "
             "same seeds replayed in-process."
             + (f" Trained with `{' '.join(args.train_arg)}`." if args.train_arg else ""),
             "", pipeline.markdown_table(rows), "", "## Targets", ""]
    for row in rows:
        target = TARGETS.get(row["variant"])
        if target is not None:
            ok = row["pc_success"] >= target
            lines.append(f"- {row['variant']}: success {row['pc_success']:.0f}% (target >= {target:.0f}%): "
                         f"{'met' if ok else 'NOT met'}")
    worst = max((row.get("pc_misplaced", float("nan")) for row in rows), default=float("nan"))
    # Misplacement counts among successes: with none, a 0% says nothing about placing.
    verdict = ("not assessed (no success)" if not any(row["pc_success"] > 0 for row in rows)
               else "met" if worst <= MAX_MISPLACED_PC else "NOT met")
    lines.append(f"- misplacement at most {MAX_MISPLACED_PC:.0f}%: worst variant {worst:.0f}%: {verdict}")
    minutes = train_info["wall_s"] / 60
    lines.append(f"- training <= {MAX_TRAIN_MINUTES:.0f} min on this CPU: {minutes:.1f} min "
                 f"({train_info['steps']} steps, batch {train_info['batch_size']}): "
                 f"{'met' if minutes <= MAX_TRAIN_MINUTES else 'NOT met'}")
    lines += ["", "## Benchmarks", "",
              f"- meta-training: {bench['examples_per_s']:.1f} examples/s ({bench['steps_per_s']:.2f} steps/s at batch "
              f"{args.batch_size}); data loading {bench['data_share']:.1%} of a step (lerobot-train's data_s / "
              "(updt_s + data_s); MiLa's frame reads from its memory-mapped cache are inside updt_s)"]
    for row in rows:
        lat = row.get("latency")
        if lat:
            lines.append(f"- select_action, {row['variant']}: {lat['glance_ms']:.1f} ms at a glance step "
                         f"({lat['glance_steps']} steps), {lat['plain_ms']:.2f} ms at a plain step ({lat['plain_steps']})")
    for row in rows:
        waits = row.get("glance_waits")
        if waits is not None:
            lines.append(f"- {row['variant']}: in {waits['episodes']} of {row['episodes']} episodes a glance waited "
                         f"for a clear view ({waits['total_s']:.1f} s in all)")
    for row in rows:
        if row.get("failures_by_stage"):
            counts = ", ".join(f"{name} {n}" for name, n in row["failures_by_stage"].items())
            lines.append(f"- failures of {row['variant']} by the stage they ended in: {counts}")
    for row in rows:
        if row.get("agreement") is not None and row["agreement"] < row["episodes"]:
            lines.append(f"- note: {row['variant']}: in-process success agrees with lerobot-eval on "
                         f"{row['agreement']}/{row['episodes']} episodes")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="tiny run through the same code path")
    parser.add_argument("--output", type=Path, default=None)
    parser.add_argument("--minutes", type=float, default=None, help="training budget (default 55; quick 1)")
    parser.add_argument("--steps", type=int, default=None, help="training steps (default: from --minutes)")
    parser.add_argument("--episodes", type=int, default=None, help="evaluation episodes per variant (default 50)")
    parser.add_argument("--variants", nargs="+", default=list(TARGETS))
    parser.add_argument("--meta-episodes", type=int, default=None, help="meta demos per training object (default 25)")
    parser.add_argument("--object-stride", type=int, default=None, help="meta set: every N-th training object (1)")
    parser.add_argument("--skills-episodes", type=int, default=6)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--train-arg", action="append", default=[],
                        help="an extra lerobot-train argument, repeatable: --train-arg=--policy.adapt_scope=head")
    parser.add_argument("--probe-steps", type=int, default=None, help="throughput measurement steps (default 30)")
    parser.add_argument("--episode-length", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--eval-jobs", type=int, default=3,
                        help="variants evaluated at the same time (default 3: on 2 cores, 3 jobs ran "
                             "lerobot-eval of 50 episodes each in 10 min)")
    args = parser.parse_args(argv)
    quick = args.quick
    defaults = {"minutes": (55.0, 1.0), "episodes": (50, 2), "meta_episodes": (25, 2), "object_stride": (1, 6),
                "probe_steps": (30, 4)}
    for name, (full, small) in defaults.items():
        if getattr(args, name) is None:
            setattr(args, name, small if quick else full)
    if quick and args.steps is None:
        args.steps = 10
    output = args.output or Path("outputs/mila_targets_quick" if quick else "outputs/mila_targets")
    output.mkdir(parents=True, exist_ok=True)
    clock = pipeline.StageClock()
    datasets = datasets_for(output, args)

    clock.stage("1/5 datasets")
    pipeline.ensure_datasets(datasets.all(), workers=args.workers)

    clock.stage("2/5 training throughput")
    rates = measure_throughput(output, datasets, args)
    steps = args.steps if args.steps is not None else steps_for(args.minutes, rates)
    print(f"  {rates['steps_per_s']:.2f} steps/s, {rates['overhead_s']:.0f} s fixed cost -> {steps} steps "
          f"{'(given)' if args.steps is not None else f'for {args.minutes:g} min'}")

    clock.stage(f"3/5 lerobot-train ({steps} steps)")
    checkpoint = pipeline.train(output / "train", datasets, steps=steps, batch_size=args.batch_size,
                                image_size=args.image_size, extra=args.train_arg, save_every=max(1, steps // 5))
    train_info = json.loads((output / "train" / "pipeline_timing.json").read_text())
    bench = pipeline.train_rates((output / "train.log").read_text(), args.batch_size) if (output / "train.log").is_file() \
        else None
    bench = bench or rates

    jobs = max(1, min(args.eval_jobs, len(args.variants)))
    if jobs == 1:
        rows = []
        for k, variant in enumerate(args.variants):
            clock.stage(f"4/5 evaluation {k + 1}/{len(args.variants)}: {variant}")
            rows.append(evaluate_variant(checkpoint, datasets, variant, args, output))
    else:
        clock.stage(f"4/5 evaluation of {len(args.variants)} variants, {jobs} at a time")
        # Spawned, not forked: each worker builds its own MuJoCo renderer.
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(evaluate_variant, checkpoint, datasets, v, args, output) for v in args.variants]
            rows = [future.result() for future in futures]

    clock.stage("5/5 report")
    text = report(rows, bench, train_info, args)
    (output / "results.md").write_text(text)
    clock.stop()
    (output / "results.json").write_text(json.dumps(
        {"quick": quick, "rows": rows, "training": {**train_info, **bench}, "throughput_probe": rates,
         "targets": {"success_pc": TARGETS, "max_misplaced_pc": MAX_MISPLACED_PC, "max_train_min": MAX_TRAIN_MINUTES},
         "stage_seconds": clock.stages}, indent=1))
    print("\n" + text)
    print(f"Written: {output / 'results.md'}, {output / 'results.json'} (total {clock.total_s:.0f} s this run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
