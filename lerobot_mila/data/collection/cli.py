"""The command line ``lerobot-mila-collect {meta,one-shot,skills,picture}``.

:func:`build_parser` has one subcommand per kind of dataset (with the kind's defaults) and
``picture`` (a PNG of one episode); :func:`main` runs it and turns errors into exit codes (2 bad
input, 1 failed or incomplete, 130 interrupted).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from lerobot_mila.data.collection.collector import collect
from lerobot_mila.data.collection.spec import KIND_DEFAULTS, KINDS, CollectionError, CollectionInterrupted
from lerobot_mila.envs import VARIANTS

def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lerobot-mila-collect",
        description="Collect scripted demonstrations of the MuJoCo Panda benchmark into LeRobotDatasets (v3.0).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for kind in KINDS:
        d = KIND_DEFAULTS[kind]
        p = sub.add_parser(kind, help=d.what, description=f"Collect the {kind} set: {d.what}.")
        per = "per skill" if kind == "skills" else "per object"
        p.add_argument("--episodes", type=int, default=d.episodes, help=f"episodes {per} (default {d.episodes})")
        p.add_argument(
            "--object-set", default=d.object_set, help=f"train, test or a YAML/JSON file (default {d.object_set})"
        )
        p.add_argument("--variant", default="clean", help=f"one of {', '.join(VARIANTS)} (default clean)")
        p.add_argument("--image-size", default="128", help="N (square) or HEIGHTxWIDTH (default 128)")
        p.add_argument("--seed", type=int, default=0, help="base seed: attempt j uses seed + j (default 0)")
        p.add_argument("--repo-id", default=None, help=f"namespace/name (default {d.repo_id})")
        p.add_argument("--root", type=Path, default=None, help="output folder (default $HF_LEROBOT_HOME/<repo-id>)")
        p.add_argument(
            "--workers", type=int, default=None, help=f"worker processes (default: the cores, {os.cpu_count()})"
        )
        p.add_argument("--resume", action="store_true", help="continue a collection that stopped")
        p.add_argument("--push-to-hub", action="store_true", help="push the finished dataset (HF_ENDPOINT, HF_TOKEN)")
        p.add_argument("--private", action="store_true", help="with --push-to-hub: create a private repo")
        p.add_argument(
            "--checkpoint-every", type=int, default=10,
            help="finalize and reopen the dataset every N episodes, so that a hard kill loses at most N (default 10)",
        )
    pic = sub.add_parser("picture", help="a PNG of one episode of a dataset", description="Draw one episode.")
    pic.add_argument("root", type=Path, help="the dataset's folder")
    pic.add_argument("--episode", type=int, default=0, help="episode index (default 0)")
    pic.add_argument("--output", type=Path, default=None, help="PNG path (default ./<folder>_episode_<k>.png)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "picture":
        from lerobot_mila.data.dataset_picture import dataset_episode_picture

        try:
            path = dataset_episode_picture(args.root, args.episode, args.output)
        except (FileNotFoundError, ValueError, IndexError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"Picture of episode {args.episode}: {path}")
        return 0
    try:
        summary = collect(
            args.command,
            episodes=args.episodes,
            object_set=args.object_set,
            variant=args.variant,
            image_size=args.image_size,
            seed=args.seed,
            root=args.root,
            repo_id=args.repo_id,
            workers=args.workers,
            resume=args.resume,
            push_to_hub=args.push_to_hub,
            private=args.private,
            checkpoint_every=args.checkpoint_every,
        )
    except (ValueError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except CollectionInterrupted as stop:
        if stop.summary is not None:
            print(stop.summary)
        print(stop, file=sys.stderr)
        return 130
    except CollectionError as err:
        if err.summary is not None:
            print(err.summary)
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(summary)
    print(f"Look at an episode: lerobot-mila-collect picture {summary.root} --episode 0")
    return 0 if summary.status == "complete" else 1


if __name__ == "__main__":
    raise SystemExit(main())
