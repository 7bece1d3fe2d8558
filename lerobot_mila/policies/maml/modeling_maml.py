"""MamlPolicy: behaviour cloning per subtask, meta-trained with MAML by `lerobot-train` on the
segmented demos and adapted at evaluation, once per task and subtask, on the matching segment
of the task's one-shot demo."""

from __future__ import annotations

import logging

import numpy as np
import torch
from torch import Tensor
from torch.func import functional_call

from lerobot_mila.policies.dataset_files import DatasetError, open_dataset_meta
from lerobot_mila.policies.inner_loop import Params, gradient_steps
from lerobot_mila.policies.subtask_bc import (
    SubtaskBCPolicy,
    action_loss,
    actions_from_output,
    active_subtasks,
    segment_end_loss,
)

from .configuration_maml import MamlConfig
from .segment_index import SegmentIndex

logger = logging.getLogger(__name__)


class MamlPolicy(SubtaskBCPolicy):
    config_class = MamlConfig
    name = "maml"
    goal_conditioned = False

    def __init__(self, config: MamlConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        # Created for training (lerobot-train passes the metadata): index the demos' segments.
        self.segments = SegmentIndex(dataset_meta, config) if dataset_meta is not None else None
        self._rng = np.random.default_rng(config.pairing_seed)
        self._adapted: dict[str, list[Params]] = {}
        self._adaptation_index: SegmentIndex | None = None
        self._warned_tasks: set[str] = set()
        self._held_ends: dict[int, tuple[int, Tensor]] = {}

    def reset(self):
        # The adapted parameters stay cached per task; only the held subtask ends are per episode.
        self._held_ends = {}

    # ------------------------------------------------------------------ learning

    def _params(self) -> Params:
        return dict(self.net.named_parameters())

    def _inner_names(self) -> list[str]:
        names = [n for n, _ in self.net.named_parameters()]
        return names if self.config.adapt_scope == "all" else [n for n in names if not n.startswith("encoder.")]

    def _segment_loss(self, params: Params, segment: dict[str, Tensor], subtask: int) -> tuple[Tensor, dict]:
        state = segment["state"]
        subtasks = torch.full((state.shape[0],), subtask, dtype=torch.long)
        output = functional_call(self.net, params, (segment["image"], state, subtasks),
                                 {"hold_first_end": self.config.hold_segment_end})
        ee = self.ee_positions(state)
        per_frame, metrics = action_loss(output, segment["action"], ee, self.config.action_scale_m)
        if self.config.predict_segment_end:
            end_loss, end_metrics = segment_end_loss(output, segment["end"], self.config.action_scale_m)
            per_frame = per_frame + self.config.segment_end_loss_weight * end_loss
            metrics.update(end_metrics)
        return per_frame.mean(), metrics

    def adapt(self, params: Params, segment: dict[str, Tensor], subtask: int, steps: int,
              create_graph: bool) -> tuple[Params, list[float]]:
        return gradient_steps(lambda p: self._segment_loss(p, segment, subtask)[0], params, self._inner_names(),
                              self.config.inner_lr, steps, create_graph)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        if self.segments is None:
            raise RuntimeError("MamlPolicy.forward needs the training segments: create the policy for training "
                               "(make_policy with the dataset's metadata, as lerobot-train does)")
        for key in ("episode_index", "index"):
            if key not in batch:
                raise KeyError(f"MAML's forward reads {key!r} from the batch (LeRobot's training batch has it)")
        config = self.config
        theta = self._params()
        outer, inner_before, errors, accuracy, end_errors = [], [], [], [], []
        # Each sampled frame is one meta-example: its subtask's segment of another demo of the
        # task is the inner step's data, the same segment of its own demo the outer loss's.
        for episode, index in zip(batch["episode_index"].reshape(-1).tolist(), batch["index"].reshape(-1).tolist(),
                                  strict=True):
            episode, subtask = self.segments.locate(int(episode), int(index))
            train = self.segments.segment(self.segments.partner(episode, self._rng), subtask,
                                          config.frames_per_segment, self._rng, config.first_frame_in_segments)
            validation = self.segments.segment(episode, subtask, config.frames_per_segment, self._rng,
                                               config.first_frame_in_segments)
            phi, losses = self.adapt(theta, train, subtask, config.inner_steps, create_graph=not config.first_order)
            loss, metrics = self._segment_loss(phi, validation, subtask)
            outer.append(loss)
            inner_before.extend(losses[:1])
            errors.append(metrics["action_error_m"])
            accuracy.append(metrics["gripper_accuracy"])
            end_errors.append(metrics.get("segment_end_error_m", float("nan")))
        per_example = torch.stack(outer)
        metrics = {
            "outer_loss": float(per_example.detach().mean()),
            "inner_loss": float(np.mean(inner_before)) if inner_before else float("nan"),
            "action_error_m": float(np.mean(errors)),
            "gripper_accuracy": float(np.mean(accuracy)),
        }
        if config.predict_segment_end:
            metrics["segment_end_error_m"] = float(np.mean(end_errors))
        if reduction == "none":
            return per_example, metrics
        return per_example.mean(), metrics

    # ------------------------------------------------------------------ acting

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        config = self.config
        subtask = active_subtasks(batch, config)
        state = batch[config.state_key].float()
        image = batch[config.image_key]
        if state.ndim == 1:
            state, image = state.unsqueeze(0), image.unsqueeze(0)
        tasks = batch.get("task") or [""] * state.shape[0]
        tasks = [tasks] if isinstance(tasks, str) else tasks
        actions = []
        for row in range(state.shape[0]):
            c = int(subtask[row])
            adapted = self.params_for_task(str(tasks[row]))
            params = self._params() if adapted is None else adapted[c]
            held = self._held_ends.get(row) if config.hold_segment_end else None
            end = held[1] if held is not None and held[0] == c else None
            output = functional_call(self.net, params, (image[row : row + 1], state[row : row + 1], subtask[row : row + 1]),
                                     {"end": end})
            if config.hold_segment_end and end is None:
                self._held_ends[row] = (c, output[:, 4:7])
            actions.append(actions_from_output(output, self.ee_positions(state[row : row + 1]), config.action_scale_m))
        return torch.cat(actions)

    # ------------------------------------------------------------------ one-shot adaptation

    def params_for_task(self, task: str) -> list[Params] | None:
        """Per subtask, the parameters adapted on that segment of `task`'s one-shot demo (adapted
        once, then cached), or None (the meta-parameters) without a demo of the task."""
        if not self.config.adaptation_repo_id:
            return None
        if task in self._adapted:
            return self._adapted[task]
        index = self._adaptation_segments()
        episodes = index.episodes_of_task(task)
        if not episodes:
            if task not in self._warned_tasks:
                logger.warning("MAML: no one-shot demo of task %r in %s; acting with the meta-parameters", task,
                               index.description)
                self._warned_tasks.add(task)
            return None
        with torch.inference_mode(False), torch.enable_grad():
            adapted = []
            for c in range(self.config.n_subtasks):
                phi, _ = self.adapt(self._params(), index.segment(episodes[0], c), c, self.config.n_adaptation_steps,
                                    create_graph=False)
                adapted.append({name: value.detach().clone() for name, value in phi.items()})
        self._adapted[task] = adapted
        logger.info("MAML: adapted to task %r on the %d segments of episode %d of %s (%d inner step(s))", task,
                    self.config.n_subtasks, episodes[0], index.description, self.config.n_adaptation_steps)
        return adapted

    def _adaptation_segments(self) -> SegmentIndex:
        if self._adaptation_index is None:
            config = self.config
            meta = open_dataset_meta(config.adaptation_repo_id, config.adaptation_root, what="one-shot dataset",
                                     flag="--policy.adaptation_repo_id", download_videos=True)
            try:
                self._adaptation_index = SegmentIndex(meta, config, require_pairs=False)
            except DatasetError as err:
                raise DatasetError(f"the one-shot dataset cannot be adapted on: {err}") from None
        return self._adaptation_index

    @property
    def adapted_tasks(self) -> list[str]:
        return list(self._adapted)
