"""Speed of the mila_panda env against the raw MuJoCo loop on the same scene, same process.

    python -m benchmarks.bench_env [--steps 200] [--size 128]

Raw loop = what one control step cannot avoid: 50 physics steps of 2 ms, each with gym-hil's
operational-space controller computing the torques, plus one render of the top camera. The env
adds the task logic, the disturbance schedules, input checks and building the observation;
its overhead is the ratio of the two. Also: steps/s without rendering, and render cost for the
shadow and multisampling settings (with a picture of each in outputs/bench_env_render.png).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np

from lerobot_mila.envs import MilaPandaEnv


def _actions(n: int) -> np.ndarray:
    t = np.arange(n)
    return np.stack([0.45 + 0.1 * np.sin(t / 15), 0.15 * np.cos(t / 20), 0.15 + 0.05 * np.sin(t / 10), (t // 30) % 2], 1).astype(np.float32)


def time_env(env: MilaPandaEnv, actions: np.ndarray, render: bool) -> float:
    env.reset(seed=0)
    if not render:
        env._render_top = lambda: env._frame  # the observation reuses the first frame
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    elapsed = time.perf_counter() - start
    if not render:
        del env._render_top
    return len(actions) / elapsed


def time_raw(env: MilaPandaEnv, actions: np.ndarray, render: bool) -> float:
    """The same physics, controller and render, with none of the env around them."""
    env.reset(seed=0)
    model, data, renderer, camera = env.model, env.data, env._renderer, env.ids.top_camera
    substeps = env._n_substeps
    start = time.perf_counter()
    for a in actions:
        data.ctrl[env.ids.gripper_actuator] = a[3] * 255.0
        for _ in range(substeps):
            env._control_substep(a[:3].astype(np.float64))
        if render:
            renderer.update_scene(data, camera=camera)
            renderer.render()
    return len(actions) / (time.perf_counter() - start)


def time_physics_only(env: MilaPandaEnv, n: int) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(n * env._n_substeps):
        mujoco.mj_step(env.model, env.data)
    return n / (time.perf_counter() - start)


def render_settings(size: int, repeats: int, picture: Path) -> list[tuple[str, float]]:
    """Frames per second of the top camera for shadow/MSAA settings, and a picture of each."""
    rows, frames = [], []
    for shadows, samples in ((True, 8), (True, 0), (False, 8), (False, 4), (False, 0)):
        env = MilaPandaEnv(task="clean", image_height=size, image_width=size, msaa_samples=samples)
        # The scene's light casts no shadow by default; switch it on to see what shadows cost.
        env.model.light_castshadow[:] = shadows
        env._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        env.reset(seed=3)
        for _ in range(20):
            env.step(np.array([0.42, 0.05, 0.08, 0.0], dtype=np.float32))
        env._render_top()
        start = time.perf_counter()
        for _ in range(repeats):
            frame = env._render_top()
        fps = repeats / (time.perf_counter() - start)
        label = f"shadows {'on' if shadows else 'off'}, MSAA {samples}"
        rows.append((label, fps))
        frames.append((label, fps, frame))
        env.close()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 3.2), dpi=110)
    for ax, (label, fps, frame) in zip(axes, frames):
        ax.imshow(frame)
        ax.set_title(f"{label}\n{fps:.0f} fps", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    picture.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(picture)
    plt.close(fig)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--repeats", type=int, default=3, help="runs of each loop; the best is kept")
    parser.add_argument("--picture", type=Path, default=Path("outputs/bench_env_render.png"))
    args = parser.parse_args(argv)
    actions = _actions(args.steps)
    print(f"{args.steps} control steps at {args.size}x{args.size}, best of {args.repeats} runs, same process")
    results = {}
    for variant in ("clean", "occlusion_perturbation"):
        env = MilaPandaEnv(task=variant, image_height=args.size, image_width=args.size)
        for render in (True, False):
            # Interleaved, best of each: the machine's load drifts, and the best run is the one
            # least disturbed by it.
            raw = full = 0.0
            for _ in range(args.repeats):
                raw = max(raw, time_raw(env, actions, render))
                full = max(full, time_env(env, actions, render))
            results[(variant, render)] = (full, raw)
            print(
                f"  {variant:24s} render={'yes' if render else 'no '}  env {full:6.1f} steps/s   raw loop {raw:6.1f} steps/s"
                f"   env overhead {100 * (raw / full - 1):5.1f}%"
            )
        if variant == "clean":
            physics = max(time_physics_only(env, args.steps) for _ in range(args.repeats))
            print(f"  (physics alone, no controller: {physics:.0f} control periods/s)")
        env.close()
    print("\nrender settings (top camera, frames/s):")
    for label, fps in render_settings(args.size, repeats=50, picture=args.picture):
        print(f"  {label:24s} {fps:6.1f}")
    print(f"picture of each setting: {args.picture}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
