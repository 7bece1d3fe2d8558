"""Pictures of episodes: top-camera frames at the stage changes, an occluded frame, and the
end-effector path coloured by stage."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STAGE_NAMES = ("reach/grasp", "place", "push", "done")
STAGE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:gray")


def stage_change_indices(stages: np.ndarray) -> list[int]:
    """The first frame, every frame whose stage differs from the one before, and the last."""
    stages = np.asarray(stages)
    changes = [0] + [int(i) for i in np.flatnonzero(np.diff(stages)) + 1]
    if changes[-1] != len(stages) - 1:
        changes.append(len(stages) - 1)
    return changes


def episode_picture(
    frames: np.ndarray,
    ee_path: np.ndarray,
    stages: np.ndarray,
    path: str | Path,
    title: str = "",
    occluded: np.ndarray | None = None,
    fps: float = 10.0,
) -> Path:
    """Write a PNG: frames at stage changes (and the most occluded frame, if any) on top,
    the end-effector path seen from above and its height over time below."""
    frames, ee_path, stages = np.asarray(frames), np.asarray(ee_path), np.asarray(stages)
    if not (len(frames) == len(ee_path) == len(stages)) or len(frames) == 0:
        raise ValueError(
            f"frames ({len(frames)}), ee_path ({len(ee_path)}) and stages ({len(stages)}) must be equally long and non-empty"
        )
    picks = [(i, f"t={i / fps:.1f}s {STAGE_NAMES[min(int(stages[i]), 3)]}") for i in stage_change_indices(stages)]
    if occluded is not None and np.any(occluded):
        # The occluded frame that differs most from the last clear frame before it.
        occluded = np.asarray(occluded, dtype=bool)
        best, best_share = -1, -1.0
        for i in np.flatnonzero(occluded):
            clear = np.flatnonzero(~occluded[:i])
            ref = frames[clear[-1]] if len(clear) else frames[0]
            share = float(np.mean(np.abs(frames[i].astype(np.int16) - ref.astype(np.int16)).max(axis=-1) > 30))
            if share > best_share:
                best, best_share = int(i), share
        picks.append((best, f"t={best / fps:.1f}s occluded ({100 * best_share:.0f}% of view)"))

    cols = max(len(picks), 3)
    fig = plt.figure(figsize=(2.2 * cols, 5.2), dpi=110)
    grid = fig.add_gridspec(2, cols, height_ratios=[1, 1.15])
    for k, (i, label) in enumerate(picks):
        ax = fig.add_subplot(grid[0, k])
        ax.imshow(frames[i])
        ax.set_title(label, fontsize=8)
        ax.axis("off")

    half = cols // 2
    ax_xy = fig.add_subplot(grid[1, :half])
    ax_z = fig.add_subplot(grid[1, half:])
    t = np.arange(len(stages)) / fps
    for s in np.unique(stages):
        mask = stages == s
        colour, name = STAGE_COLOURS[min(int(s), 3)], STAGE_NAMES[min(int(s), 3)]
        # Seen from the top camera: image right is -y, image up is +x.
        ax_xy.scatter(-ee_path[mask, 1], ee_path[mask, 0], s=6, c=colour, label=name)
        ax_z.scatter(t[mask], ee_path[mask, 2], s=6, c=colour, label=name)
    ax_xy.set_xlabel("-y (m)")
    ax_xy.set_ylabel("x (m)")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.set_title("end-effector path, top view", fontsize=9)
    ax_xy.legend(fontsize=7, loc="best")
    ax_z.set_xlabel("time (s)")
    ax_z.set_ylabel("z (m)")
    ax_z.set_title("end-effector height", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
