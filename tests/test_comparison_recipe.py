"""recipes.comparison's pure parts: a cell from lerobot-eval's summary and the env's episode log,
the paper-shaped tables, the chart, and the bad-input messages. (The whole recipe runs with
--quick; its subprocess stages are those of tests/policies/test_*_cli, gcbc and maml tests.)"""

from __future__ import annotations

import json

import pytest

from recipes import comparison, comparison_report


def episode(seed: int, success: bool, misplaced: bool = False, furthest: int = 3, jerk: float = 10.0) -> dict:
    return {"seed": seed, "object": "white box", "steps": 90, "furthest_stage": furthest, "success": success,
            "misplaced": misplaced, "final_stage": furthest, "failure_reason": "", "mean_squared_jerk": jerk}


def summary(successes: list[bool], seed: int = 1000) -> dict:
    return {"n_episodes": len(successes), "successes": sum(successes), "pc_success": 100.0 * sum(successes) / len(successes),
            "seeds": [seed + i for i in range(len(successes))], "per_episode_success": successes,
            "video_paths": ["v/eval_episode_0.mp4"]}


def test_a_cell_splits_success_by_misplacement_and_counts_subtasks():
    log = [episode(1000, True), episode(1001, True, misplaced=True, jerk=20.0), episode(1002, False, furthest=2),
           episode(1003, False, furthest=0, jerk=float("nan"))]
    cell = comparison_report.cell("mila", "clean", summary([True, True, False, False]), list(reversed(log)))
    assert (cell["success"], cell["with_misplacement"], cell["proper_placing"]) == (2, 1, 1)
    assert cell["subtasks"] == {"reach/grasp": 3, "place": 3, "push": 2}
    assert cell["agreement"] == 4 and cell["logged"] == 4
    assert cell["mean_squared_jerk"] == pytest.approx((10 + 20 + 10) / 3)
    assert cell["mean_squared_jerk_successes"] == pytest.approx(15.0)


def test_a_cell_without_its_episode_log_says_so():
    cell = comparison_report.cell("gcbc", "occlusion", summary([True, False]), [episode(1000, True)])
    assert cell["logged"] == 1 and "with_misplacement" not in cell


def test_the_report_has_the_papers_table_per_condition_and_a_chart(tmp_path):
    cells = [comparison_report.cell(m, c, summary([True, False]), [episode(1000, True), episode(1001, False, furthest=1)])
             for m in ("mila", "gcbc") for c in ("clean", "occlusion")]
    args = type("Args", (), {"quick": False, "seed": 1000})()
    trainings = {"mila": {"steps": 10, "batch_size": 8, "wall_s": 60.0}, "gcbc": {"given": True, "checkpoint": "x"}}
    text = comparison_report.markdown(cells, trainings, comparison.METHODS, args)
    assert "| MiLa | 50% | 50% | 70% |" in text  # overall per condition, then the paper's overall
    assert "## occlusion" in text and "| GCBC | 0% | 50% | 50% | 100% | 50% | 50% | 10.0 / 10.0 |" in text
    comparison_report.bar_chart(cells, comparison.METHODS, ["clean", "occlusion"], tmp_path / "c.png")
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_missing_checkpoint_or_dataset_names_what_to_do(tmp_path):
    with pytest.raises(SystemExit, match="not a LeRobot checkpoint.*pretrained_model"):
        comparison.main(["--checkpoint", f"mila={tmp_path / 'nothing'}", "--output", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="METHOD=PATH"):
        comparison.main(["--checkpoint", "resnet=/x", "--output", str(tmp_path / "out")])
    wrong = tmp_path / "gcbc_model"
    wrong.mkdir()
    (wrong / "config.json").write_text(json.dumps({"type": "gcbc"}))
    (wrong / "model.safetensors").write_bytes(b"")
    with pytest.raises(SystemExit, match="policy type 'gcbc', not 'mila'"):
        comparison.main(["--checkpoint", f"mila={wrong}", "--output", str(tmp_path / "out")])
    with pytest.raises(SystemExit, match="meta dataset .* is missing.*lerobot-mila-collect meta"):
        comparison.main(["--data", str(tmp_path / "no_data"), "--output", str(tmp_path / "out")])
