"""The pure parts of lerobot_mila.pipeline: stage skipping of the datasets, log and eval_info parsing,
the report table. (The subprocess stages run end to end in tests/policies/test_mila_cli.py.)"""

from __future__ import annotations

import json
from types import SimpleNamespace

from lerobot_mila import pipeline
from lerobot_mila.pipeline import DatasetSpec


def _sidecar(root, complete: bool) -> None:
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "mila_collection.json").write_text(json.dumps({"complete": complete}))


def test_ensure_datasets_reuses_complete_resumes_unfinished_and_collects_missing(tmp_path):
    done, unfinished, missing = (DatasetSpec(k, tmp_path / k, f"local/{k}", 2) for k in ("meta", "skills", "one-shot"))
    _sidecar(done.root, complete=True)
    _sidecar(unfinished.root, complete=False)
    calls = []

    def fake_collect(kind, **kwargs):
        calls.append((kind, kwargs["resume"], kwargs["root"]))
        return SimpleNamespace(status="complete")

    result = pipeline.ensure_datasets([done, unfinished, missing], collect_fn=fake_collect, log=lambda _: None)
    assert result == {"meta": "reused", "skills": "resumed", "one-shot": "collected"}
    assert calls == [("skills", True, unfinished.root), ("one-shot", False, missing.root)]


def test_eval_summary_reads_lerobot_eval_info(tmp_path):
    info = {  # the layout lerobot 0.6.1's lerobot-eval writes
        "per_task": [{"task_group": "mila_panda", "task_id": 0,
                      "metrics": {"sum_rewards": [1.0, 0.0, 1.0], "successes": [True, False, True]}}],
        "overall": {"pc_success": 66.667, "n_episodes": 3, "eval_s": 12.0, "video_paths": ["v/eval_episode_0.mp4"]},
    }
    summary = pipeline.eval_summary(info, tmp_path, seed=1000)
    assert summary["n_episodes"] == 3 and summary["successes"] == 2
    assert summary["seeds"] == [1000, 1001, 1002]
    assert summary["per_episode_success"] == [True, False, True]
    assert summary["video_paths"] == ["v/eval_episode_0.mp4"]

    row = pipeline.variant_row("occlusion", summary, misplaced=[True, True, False])
    assert (row["with_misplacement"], row["proper_placing"]) == (1, 1)  # a failed misplaced episode counts in neither
    table = pipeline.markdown_table([row, pipeline.variant_row("clean", summary)])
    assert "| occlusion | 3 | 67% (2) | 33% (1) | 33% (1) |" in table
    assert "| clean | 3 | 67% (2) | n/a | n/a |" in table


def test_train_log_parsing():
    log = ("INFO ot_train.py:641 step:20 smpl:160 ep:1 loss:0.2 updt_s:0.900 data_s:0.100 smp/s:8\n"
           "INFO ot_train.py:641 step:1K smpl:8K ep:40 loss:0.1 updt_s:0.450 data_s:0.050 smp/s:16\n")
    assert [pipeline.parse_train_step(line) for line in log.splitlines()] == [20, 1000]
    assert pipeline.parse_train_step("Training: 100%|###| 40/40") is None
    rates = pipeline.train_rates(log, batch_size=8)  # the first (warm-up) line is left out
    assert rates["steps_per_s"] == 2.0 and rates["examples_per_s"] == 16.0
    assert abs(rates["data_share"] - 0.1) < 1e-9
    assert pipeline.train_rates("no rates here", 8) is None
