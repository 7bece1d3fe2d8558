"""Speed of dataset collection (``lerobot-mila-collect meta``) with 1 and with 2 workers.

Default settings of the collector (clean variant, 128 x 128 images, training objects, LeRobot's
default AV1 encoding), on the first `--objects` training objects with `--episodes` per object, so
that a run stays short. Reports per worker count:
- episodes per minute over the whole run (worker start-up included) and in the steady state
  (from the first written episode of each worker to the last one);
- the share of time spent rendering, simulating (physics + controller), in the demonstrator and
  writing (LeRobot's add_frame/save_episode: video encoding and parquet), summed over processes;
- bytes on disk per episode, and the size of a default meta-training set (10 demos x 18 objects)
  estimated from them.
The 2-worker rate is printed as a ratio against the 1-worker run of the same process. The
numbers depend on what else runs on the machine: the load average is printed with them.

    python -m benchmarks.bench_collect                 (or python benchmarks/bench_collect.py)
    python -m benchmarks.bench_collect --objects 4 --episodes 2 --workers 1 2
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

os.environ.setdefault("MUJOCO_GL", "egl")

import lerobot_mila.envs  # noqa: E402
from lerobot_mila.data.collect import collect, make_spec  # noqa: E402

DEFAULT_META_EPISODES = make_spec("meta").target_episodes  # 10 per object x 18 training objects


def _object_subset(path: Path, n: int) -> Path:
    train = Path(lerobot_mila.envs.__file__).parent / "objects" / "train.yaml"
    path.write_text(yaml.safe_dump(yaml.safe_load(train.read_text())[:n]))
    return path


FIXED = {"meta/info.json", "meta/stats.json", "meta/tasks.parquet", "README.md"}  # do not grow with episodes


def _sizes(root: Path) -> dict[str, int]:
    out = {"videos": 0, "data": 0, "meta": 0, "other": 0, "fixed": 0}
    for p in root.rglob("*"):
        if p.is_file():
            rel = p.relative_to(root)
            top = "fixed" if rel.as_posix() in FIXED else rel.parts[0]
            out[top if top in out else "other"] += p.stat().st_size
    return out


def run_one(workers: int, objects: Path, episodes: int, image_size: int, work: Path) -> dict:
    root = work / f"meta_w{workers}"
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    summary = collect(
        "meta", object_set=objects, episodes=episodes, image_size=image_size, root=root, workers=workers,
        progress=False,
    )
    wall = time.perf_counter() - start
    times = summary.written_at
    steady = None
    if len(times) > workers:
        span = times[-1] - times[workers - 1]
        steady = 60.0 * (len(times) - workers) / span if span > 0 else None
    sizes = _sizes(root)
    return {
        "workers": workers,
        "episodes": summary.episodes_written,
        "frames": summary.frames_written,
        "wall_s": wall,
        "rate": 60.0 * summary.episodes_written / wall,
        "steady": steady,
        "shares": summary.time_shares(),
        "timings": summary.timings,
        "sizes": sizes,
        "bytes_per_episode": (sum(sizes.values()) - sizes["fixed"]) / max(summary.episodes_written, 1),
        "frames_per_episode": summary.frames_written / max(summary.episodes_written, 1),
        "load": (load_before, os.getloadavg()[0]),
        "successes": f"{summary.successes}/{summary.attempts}",
        # CPU time the episodes got against their wall time: 100% unless other work took the cores.
        "cpu_share": summary.timings.get("episode_cpu", 0.0) / max(summary.timings.get("episode", 0.0), 1e-9),
    }


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", type=int, default=6, help="first N training objects (default 6)")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per object (default 1)")
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args(argv)

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start (shared machine)")
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_collect_") as tmp:
        work = Path(tmp)
        objects = _object_subset(work / "objects.yaml", args.objects)
        for w in args.workers:
            r = run_one(w, objects, args.episodes, args.image_size, work)
            results.append(r)
            shares = ", ".join(f"{k} {100 * v:.0f}%" for k, v in r["shares"].items())
            steady = f"{r['steady']:.1f}" if r["steady"] else "n/a"
            print(
                f"{w} worker(s): {r['episodes']} episodes ({r['frames_per_episode']:.0f} frames each, expert ok "
                f"{r['successes']}) in {r['wall_s']:.1f} s = {r['rate']:.1f} episodes/min overall, {steady} steady; "
                f"time: {shares}; episodes got {100 * r['cpu_share']:.0f}% of a core each; "
                f"load {r['load'][0]:.2f} -> {r['load'][1]:.2f}"
            )
    base = results[0]
    for r in results[1:]:
        steady = (
            f", steady {r['steady'] / base['steady']:.2f}x" if r["steady"] and base["steady"] else ""
        )
        print(f"{r['workers']} workers vs {base['workers']}: {r['rate'] / base['rate']:.2f}x overall{steady}")
    per_ep = sum(r["bytes_per_episode"] for r in results) / len(results)
    fixed = results[-1]["sizes"]["fixed"]
    n = results[-1]["episodes"]
    parts = ", ".join(
        f"{k} {v / n / 1e3:.1f} kB" for k, v in results[-1]["sizes"].items() if v and k != "fixed"
    )
    estimate = fixed + per_ep * DEFAULT_META_EPISODES
    print(
        f"disk: {per_ep / 1e3:.0f} kB per episode at {args.image_size} px ({parts}) + {fixed / 1e3:.0f} kB of "
        f"fixed metadata; a default meta-training set ({DEFAULT_META_EPISODES} episodes) is about "
        f"{estimate / 1e6:.1f} MB"
    )
    return results


if __name__ == "__main__":
    main()
