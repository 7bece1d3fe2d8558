"""recipes.baseline_tuning's pure parts: the table of the training-object evaluations and the
bad-input messages. (Its lerobot-eval stage is pipeline.evaluate, run by the CLI tests.)"""

from __future__ import annotations

import json

import pytest
from test_comparison_recipe import episode, summary

from recipes import baseline_tuning, comparison_report


def test_the_table_has_success_and_subtasks_per_checkpoint():
    rows = [{**comparison_report.cell(label, "clean", summary(flags, seed=2000), logs), "policy_type": "maml",
             "settings": "augment_shift_px=4" if label.endswith("shift4") else "defaults"}
            for label, flags, logs in (
                ("maml_shift4", [True, False], [episode(2000, True), episode(2001, False, furthest=1)]),
                ("maml", [False, False], [episode(2000, False, furthest=0), episode(2001, False, furthest=0)]))]
    args = type("Args", (), {"variant": "clean", "episodes": 2, "seed": 2000})()
    text = baseline_tuning.markdown(rows, args)
    assert "seeds 2000..2001" in text
    assert "| maml_shift4 | maml | augment_shift_px=4 | 50% | 100% | 50% | 50% |" in text
    assert "| maml | maml | defaults | 0% | 0% | 0% | 0% |" in text


def test_settings_name_what_differs_from_the_defaults(tmp_path):
    from lerobot_mila.policies.maml import MamlConfig

    config = {**vars(MamlConfig()), "augment_shift_px": 4, "frame_cache_dir": "/somewhere", "input_features": {}}
    config = {k: v for k, v in config.items() if isinstance(v, (bool, int, float, str, dict, type(None)))}
    (tmp_path / "config.json").write_text(json.dumps(config))
    (tmp_path / "train_config.json").write_text(json.dumps({"steps": 4000, "batch_size": 8}))
    assert baseline_tuning.settings(tmp_path, "maml") == "4000 steps at batch 8, augment_shift_px=4"


def test_bad_checkpoints_and_data_name_what_to_do(tmp_path):
    with pytest.raises(SystemExit, match="not a LeRobot checkpoint"):
        baseline_tuning.main(["--data", str(tmp_path), "--checkpoint", f"a={tmp_path / 'nothing'}"])
    with pytest.raises(SystemExit, match="LABEL=PATH"):
        baseline_tuning.main(["--data", str(tmp_path), "--checkpoint", "just_a_label"])
    model = tmp_path / "model"
    model.mkdir()
    (model / "config.json").write_text(json.dumps({"type": "maml"}))
    (model / "model.safetensors").write_bytes(b"")
    with pytest.raises(SystemExit, match="no complete meta dataset.*lerobot-mila-collect meta"):
        baseline_tuning.main(["--data", str(tmp_path / "data"), "--checkpoint", f"a={model}"])
