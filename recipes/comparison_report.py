"""The comparison recipe's report: one cell per (method, condition) from lerobot-eval's summary and
the env's episode log, the Markdown tables shaped like the paper's, and the bar chart."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

# The paper's real-robot table (20 trials each, held-out objects): overall = with misplacement + proper placing.
PAPER = {"gcbc": (25, 20), "maml": (40, 5), "mila_noweight": (15, 55), "mila": (0, 70)}
SUBTASKS = (("reach/grasp", 1), ("place", 2), ("push", 3))  # furthest stage that counts as the subtask done


def cell(method: str, condition: str, summary: dict, episodes: list[dict]) -> dict:
    """Success from lerobot-eval; misplacement, subtasks and jerk from the episode log, matched by seed."""
    by_seed = {e["seed"]: e for e in episodes}
    seeds = summary["seeds"] or []
    logged = [by_seed.get(s) for s in seeds]
    n = summary["n_episodes"]
    row = {"method": method, "condition": condition, "episodes": n, "success": summary["successes"],
           "pc_success": summary["pc_success"], "videos": summary["video_paths"][:2],
           "logged": sum(e is not None for e in logged)}
    if row["logged"] == n and n > 0:
        flags = list(zip(summary["per_episode_success"], logged, strict=True))
        row["with_misplacement"] = sum(ok and e["misplaced"] for ok, e in flags)
        row["proper_placing"] = sum(ok and not e["misplaced"] for ok, e in flags)
        row["agreement"] = sum(ok == e["success"] for ok, e in flags)
        row["subtasks"] = {name: sum(e["furthest_stage"] >= stage for e in logged) for name, stage in SUBTASKS}
        jerks = [e["mean_squared_jerk"] for e in logged if e["mean_squared_jerk"] is not None
                 and math.isfinite(e["mean_squared_jerk"])]
        row["mean_squared_jerk"] = float(np.mean(jerks)) if jerks else None
        successful = [e["mean_squared_jerk"] for ok, e in flags if ok and math.isfinite(e["mean_squared_jerk"])]
        row["mean_squared_jerk_successes"] = float(np.mean(successful)) if successful else None
    return row


def training_info(train_dir: Path, checkpoint: Path) -> dict:
    timing = Path(train_dir) / "pipeline_timing.json"
    if timing.is_file() and Path(checkpoint).resolve().is_relative_to(Path(train_dir).resolve()):
        return json.loads(timing.read_text())
    return {"checkpoint": str(checkpoint), "given": True}


def percent(count: int | None, n: int) -> str:
    """`count` of `n` as a whole percentage, "n/a" when the count is unknown."""
    return "n/a" if count is None else f"{100.0 * count / max(n, 1):.0f}%"


def markdown(cells: list[dict], trainings: dict, methods: dict, args) -> str:
    conditions = list(dict.fromkeys(c["condition"] for c in cells))
    keys = list(dict.fromkeys(c["method"] for c in cells))
    at = {(c["method"], c["condition"]): c for c in cells}
    n = max((c["episodes"] for c in cells), default=0)
    lines = [f"# MiLa and its baselines in simulation{' (quick mode: NOT the comparison run)' if args.quick else ''}",
             "", f"Held-out objects, {n} episodes per cell on seeds {args.seed}.., `lerobot-eval`; misplacement, "
             "subtasks and jerk from the env's episode log (`--env.episode_log`). MiLa and MAML adapt on one "
             "demo of each held-out object; GCBC and MAML are told the active subtask, and GCBC sees the "
             "demonstrator's goal image of each subtask (`--env.privileged=true`).", "",
             "## Overall success", "", "| method | " + " | ".join(conditions) + " | paper (real robot) |",
             "|---|" + "---|" * (len(conditions) + 1)]
    for key in keys:
        paper = PAPER.get(key)
        cells_text = [percent(at[(key, c)]["success"], at[(key, c)]["episodes"]) if (key, c) in at else "n/a"
                      for c in conditions]
        lines.append(f"| {methods[key].label} | " + " | ".join(cells_text) + f" | {sum(paper) if paper else '-'}"
                     + ("%" if paper else "") + " |")
    for condition in conditions:
        lines += ["", f"## {condition}", "",
                  "| method | success with misplacement | success with proper placing | overall | reach/grasp | "
                  "place | push | mean squared jerk (m²/s⁶): all / successful episodes |", "|---|---|---|---|---|---|---|---|"]
        for key in keys:
            c = at.get((key, condition))
            if c is None:
                continue
            subtasks = c.get("subtasks", {})
            jerk = " / ".join("n/a" if c.get(k) is None else f"{c[k]:.1f}"
                              for k in ("mean_squared_jerk", "mean_squared_jerk_successes"))
            lines.append(f"| {methods[key].label} | {percent(c.get('with_misplacement'), c['episodes'])} | "
                         f"{percent(c.get('proper_placing'), c['episodes'])} | {percent(c['success'], c['episodes'])} | "
                         + " | ".join(percent(subtasks.get(name), c["episodes"]) for name, _ in SUBTASKS)
                         + f" | {jerk} |")
    lines += ["", "Jerk: the mean of |d³p/dt³|² along the measured hand path at 10 Hz; under perturbation the pushes "
              "on the arm dominate it, so compare it within a condition, and on successful episodes across methods.",
              "", "Paper (real robot, 20 trials): " + "; ".join(
        f"{methods[k].label if k in methods else k} {a}% + {b}% = {a + b}%" for k, (a, b) in PAPER.items()), "",
        "## Training", ""]
    for key in keys:
        info, method = trainings.get(key, {}), methods[key]
        if info.get("given"):
            lines.append(f"- {method.label}: given checkpoint {info['checkpoint']}")
        else:
            minutes = info.get("wall_s", float("nan")) / 60
            lines.append(f"- {method.label} (`--policy.type={method.policy_type}` {' '.join(method.args)}): "
                         f"{info.get('steps')} steps at batch {info.get('batch_size')} in {minutes:.1f} min. {method.why}")
    notes = [c for c in cells if c.get("agreement") is not None and c["agreement"] < c["episodes"]]
    notes += [c for c in cells if c["logged"] < c["episodes"]]
    if notes:
        lines += ["", "## Notes", ""]
        for c in notes:
            lines.append(f"- {c['method']} / {c['condition']}: episode log has {c['logged']}/{c['episodes']} episodes"
                         + (f", success agrees on {c['agreement']}" if c.get("agreement") is not None else ""))
    lines += ["", "## Videos (lerobot-eval renders the first 10 episodes of each cell)", ""]
    for c in cells:
        if c["videos"]:
            lines.append(f"- {c['method']} / {c['condition']}: {c['videos'][0]}")
    return "\n".join(lines) + "\n"


def bar_chart(cells: list[dict], methods: dict, conditions: list[str], path: Path) -> None:
    """Grouped bars: per condition one bar per method, proper placing solid, misplacement hatched on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(dict.fromkeys(c["method"] for c in cells))
    at = {(c["method"], c["condition"]): c for c in cells}
    width = 0.8 / max(len(keys), 1)
    fig, ax = plt.subplots(figsize=(2.2 + 2.0 * len(conditions), 4.2))
    colours = plt.get_cmap("tab10")
    for k, key in enumerate(keys):
        x = np.arange(len(conditions)) + (k - (len(keys) - 1) / 2) * width
        proper, misplaced = [], []
        for condition in conditions:
            c = at.get((key, condition), {})
            n = max(c.get("episodes", 1), 1)
            success = 100.0 * c.get("success", 0) / n
            wrong = 100.0 * c["with_misplacement"] / n if "with_misplacement" in c else 0.0
            proper.append(success - wrong)
            misplaced.append(wrong)
        ax.bar(x, proper, width, color=colours(k), label=methods[key].label)
        ax.bar(x, misplaced, width, bottom=proper, color=colours(k), alpha=0.45, hatch="//")
        for xi, total in zip(x, np.add(proper, misplaced), strict=True):
            ax.text(xi, total + 1.0, f"{total:.0f}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(np.arange(len(conditions)), conditions)
    ax.set_ylabel("success on held-out objects (%)")
    ax.set_ylim(0, 100)
    ax.set_title("Proper placing (solid) and with misplacement (hatched)")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
