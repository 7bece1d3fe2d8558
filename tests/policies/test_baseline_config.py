"""The baselines' configs: registered with LeRobot, and a bad value stops with the flag to fix."""

from __future__ import annotations

import pytest
from lerobot.configs.policies import PreTrainedConfig

import lerobot_mila  # noqa: F401  (registers the configs)
from lerobot_mila.policies.gcbc import GcbcConfig
from lerobot_mila.policies.maml import MamlConfig


def test_the_baselines_are_registered_beside_mila():
    assert PreTrainedConfig.get_choice_class("gcbc") is GcbcConfig
    assert PreTrainedConfig.get_choice_class("maml") is MamlConfig
    assert {"mila", "mila_noweight", "gcbc", "maml"} <= set(PreTrainedConfig.get_known_choices())


@pytest.mark.parametrize(
    "policy_type, values, flag",
    [
        ("gcbc", dict(action_scale_m=0.0), "--policy.action_scale_m"),
        ("gcbc", dict(ee_position_indices=[8, 9]), "--policy.ee_position_indices"),
        ("gcbc", dict(optimizer_lr_end=0.1), "--policy.optimizer_lr_end"),
        ("gcbc", dict(n_subtasks=0), "--policy.n_subtasks"),
        ("maml", dict(adapt_scope="encoder"), "--policy.adapt_scope"),
        ("maml", dict(frames_per_segment=0), "--policy.frames_per_segment"),
        ("maml", dict(inner_lr=0.0), "--policy.inner_lr"),
        ("maml", dict(inner_steps=-1), "--policy.inner_steps"),
        ("maml", dict(image_size=8), "--policy.image_size"),
        ("gcbc", dict(augment_shift_px=16), "--policy.augment_shift_px"),
        ("maml", dict(augment_shift_px=-1), "--policy.augment_shift_px"),
        ("gcbc", dict(predict_segment_end=True), "--policy.predict_segment_end"),
        ("maml", dict(segment_end_loss_weight=-1.0), "--policy.segment_end_loss_weight"),
        ("maml", dict(hold_segment_end=True, predict_segment_end=True), "--policy.first_frame_in_segments"),
    ],
)
def test_bad_values_name_their_flag(policy_type, values, flag):
    with pytest.raises(ValueError, match=flag):
        PreTrainedConfig.get_choice_class(policy_type)(**values)
