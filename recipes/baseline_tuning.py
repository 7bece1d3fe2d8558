"""Tune a baseline on the TRAINING objects, in closed loop: lerobot-eval of each given checkpoint on
new layouts of the objects it was trained on, so that choosing hyper-parameters never looks at the
held-out objects of the comparison table.

    python -m recipes.baseline_tuning --data outputs/comparison/data \\
        --checkpoint maml=outputs/maml_a/train/checkpoints/last/pretrained_model \\
        --checkpoint maml_shift4=outputs/maml_b/train/checkpoints/last/pretrained_model

Each checkpoint is evaluated on --episodes episodes of --variant with seeds --seed.. (2000 by
default: the meta demos used seeds 0..~460, so these layouts were never demonstrated). Policies that
adapt (MiLa, MAML) adapt on the first demo of each training object in the meta dataset, as they
would on a one-shot demo; the baselines get the env's privileged subtask and goal images. Why
closed loop: MAML's open-loop action error matched GCBC's while it never grasped an object.

Writes <output>/tuning.md (success and the subtasks reached, per checkpoint given) and keeps every
evaluation: run it again with one more checkpoint and only that one is evaluated.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from lerobot_mila import pipeline
from lerobot_mila.data.collection.sidecar import read_sidecar
from lerobot_mila.envs.episode_log import read_episode_log

from recipes import comparison_report


class TuningInputError(SystemExit):
    def __init__(self, message: str):
        super().__init__(f"recipes.baseline_tuning: {message}")


def given_checkpoints(pairs: list[str]) -> dict[str, tuple[Path, str]]:
    """LABEL=PATH pairs -> {label: (path, policy type)}, or an error naming the bad one."""
    checkpoints = {}
    for pair in pairs:
        label, _, path = pair.partition("=")
        config = Path(path) / "config.json"
        if not label or not path:
            raise TuningInputError(f"--checkpoint {pair!r}: write LABEL=PATH")
        if not config.is_file() or not (Path(path) / "model.safetensors").is_file():
            raise TuningInputError(f"--checkpoint {pair}: {path} is not a LeRobot checkpoint (no config.json and "
                                   "model.safetensors; lerobot-train writes <output_dir>/checkpoints/last/pretrained_model)")
        checkpoints[label] = (Path(path), json.loads(config.read_text())["type"])
    return checkpoints


NOT_SETTINGS = {"device", "frame_cache_dir", "adaptation_repo_id", "adaptation_root", "push_to_hub", "repo_id",
                "pretrained_path", "image_size", "use_amp", "torch_threads"}


def settings(path: Path, policy_type: str) -> str:
    """What sets a checkpoint apart: its config's values that differ from the type's defaults,
    and lerobot-train's steps and batch size."""
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_mila  # noqa: F401  (registers the plugin's types)

    defaults = vars(PreTrainedConfig.get_choice_class(policy_type)())
    config = json.loads((path / "config.json").read_text())
    changed = [f"{k}={v}" for k, v in config.items() if k not in NOT_SETTINGS and k in defaults
               and isinstance(v, (bool, int, float, str)) and v != defaults[k]]
    train = path / "train_config.json"
    if train.is_file():
        run = json.loads(train.read_text())
        changed.insert(0, f"{run.get('steps')} steps at batch {run.get('batch_size')}")
    return ", ".join(changed) or "defaults"


def training_datasets(data: Path) -> pipeline.Datasets:
    """The recipe's datasets with the meta set standing in for the one-shot set (training objects)."""
    specs = {}
    for kind, folder in (("meta", "meta"), ("skills", "skills")):
        root = data / folder
        sidecar = read_sidecar(root)
        if pipeline.dataset_status(root) != "complete" or not sidecar:
            raise TuningInputError(f"--data {data}: no complete {kind} dataset at {root}; collect it with "
                                   f"`lerobot-mila-collect {kind} --root {root}` or run recipes.comparison first")
        specs[kind] = pipeline.DatasetSpec(kind, root, sidecar["repo_id"], 0)
    return pipeline.Datasets(meta=specs["meta"], skills=specs["skills"], one_shot=specs["meta"])


def markdown(rows: list[dict], args) -> str:
    lines = [
        f"# Baseline tuning on the training objects: {args.variant}, {args.episodes} episodes, seeds "
        f"{args.seed}..{args.seed + args.episodes - 1}",
        "",
        "| checkpoint | policy type | settings | success | reach/grasp | place | push |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        subtasks = row.get("subtasks", {})
        pcs = [comparison_report.percent(subtasks.get(name), row["episodes"]) for name, _ in comparison_report.SUBTASKS]
        lines.append(f"| {row['method']} | {row['policy_type']} | {row.get('settings', '')} | {row['pc_success']:.0f}% | "
                     + " | ".join(pcs) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="the folder with the meta/ and skills/ datasets")
    parser.add_argument("--checkpoint", action="append", default=[], metavar="LABEL=PATH", required=True)
    parser.add_argument("--variant", default="clean", choices=["clean", "occlusion", "perturbation",
                                                               "occlusion_perturbation"])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--eval-jobs", type=int, default=2)
    parser.add_argument("--output", type=Path, default=Path("outputs/baseline_tuning"))
    args = parser.parse_args(argv)
    checkpoints = given_checkpoints(args.checkpoint)
    datasets = training_datasets(args.data)

    def evaluate(label: str, slot: int) -> dict:
        path, policy_type = checkpoints[label]
        # Side by side in --output, so that every MAML/MiLa evaluation shares one frame cache there.
        eval_dir = args.output / f"{label}.{args.variant}_{args.seed}_{args.episodes}"
        summary = pipeline.evaluate(path, eval_dir, datasets, variant=args.variant, n_episodes=args.episodes,
                                    seed=args.seed, object_set="train", image_size=args.image_size,
                                    policy_type=policy_type, episode_log=True, progress_position=slot, label=label)
        row = comparison_report.cell(label, args.variant, summary, read_episode_log(eval_dir / "episodes.jsonl"))
        return {**row, "policy_type": policy_type, "checkpoint": str(path), "settings": settings(path, policy_type)}

    with ThreadPoolExecutor(max(1, args.eval_jobs)) as pool:
        rows = list(pool.map(evaluate, checkpoints, [k % max(1, args.eval_jobs) for k in range(len(checkpoints))]))
    text = markdown(rows, args)
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "tuning.md").write_text(text)
    (args.output / "tuning.json").write_text(json.dumps(rows, indent=1))
    print("\n" + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
