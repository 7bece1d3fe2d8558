"""recipes.mila_targets' report: what the in-process replay adds to lerobot-eval's numbers."""

from __future__ import annotations

from argparse import Namespace

from recipes.mila_targets import report


def row(variant: str, pc: float, waits: dict | None) -> dict:
    return {"variant": variant, "episodes": 50, "success": int(pc / 2), "pc_success": pc, "pc_misplaced": 0.0,
            "glance_waits": waits}


def test_the_report_says_how_often_a_glance_waited_for_a_clear_view():
    rows = [row("clean", 78.0, {"episodes": 0, "total_s": 0.0}), row("occlusion", 78.0, {"episodes": 31, "total_s": 62.5}),
            row("perturbation", 60.0, None)]  # a replay file from before the waits were recorded
    bench = {"examples_per_s": 15.0, "steps_per_s": 1.9, "data_share": 0.03}
    args = Namespace(quick=False, episodes=50, seed=1000, train_arg=[], batch_size=8)
    text = report(rows, bench, {"wall_s": 3372.0, "steps": 5607, "batch_size": 8}, args)
    assert "- clean: in 0 of 50 episodes a glance waited for a clear view (0.0 s in all)" in text
    assert "- occlusion: in 31 of 50 episodes a glance waited for a clear view (62.5 s in all)" in text
    assert "perturbation: in" not in text
    assert "- occlusion: success 78% (target >= 80%): NOT met" in text
