"""MilaPolicy: LeRobot's view of MiLa (training through `lerobot-train`, acting through
`lerobot-eval`, no fork of either loop).

State saved in model.safetensors: the high-level network (encoder, goal embedding, z0, head)
and the skill repertoire (DMP weights, GMR covariance parameters, duration statistics) as
buffers, so a checkpoint is self-contained.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.func import functional_call

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_mila.policies.dataset_files import check_feature, open_dataset_meta
from lerobot_mila.policies.clear_view import SceneColours
from lerobot_mila.policies.encoder import resize_images

from .configuration_mila import MilaConfig, MilaNoWeightConfig
from .datasets import empty_repertoire, fit_repertoire
from .episode_index import EpisodeIndex
from .high_level import HighLevelPolicy
from .meta_learning import adapt, demo_loss, goal_errors
from .planner import SubtaskExecutor

logger = logging.getLogger(__name__)

MILA_TYPES = ("mila", "mila_noweight")


class MilaPolicy(PreTrainedPolicy):
    config_class = MilaConfig
    name = "mila"

    def __init__(self, config: MilaConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        if not isinstance(config, MilaConfig):
            raise ValueError(
                f"{type(self).__name__} needs a MiLa config, got one of policy type "
                f"{getattr(config, 'type', type(config).__name__)!r}: use that policy's class, or --policy.type=mila"
            )
        super().__init__(config)
        if config.torch_threads > 0:
            torch.set_num_threads(config.torch_threads)
        if dataset_meta is not None:
            # Name the dataset in the message, not only the missing key.
            check_feature(dataset_meta, config.image_key, "camera", "--policy.image_key")
            check_feature(dataset_meta, config.state_key, "robot state", "--policy.state_key")
        config.validate_features()
        self.config = config
        self.repertoire = empty_repertoire(config)
        self.net = HighLevelPolicy(
            n_skills=len(config.skill_names), image_size=config.image_size, channels=list(config.encoder_channels),
            embedding_dim=config.embedding_dim, hidden_dim=config.head_hidden_dim,
            workspace_low=list(config.workspace_low), workspace_high=list(config.workspace_high),
            max_duration_factor=config.max_duration_factor, encoder=config.encoder, keypoints=config.encoder_keypoints,
            learned_inner_lr=config.inner_lr if config.learn_inner_lr else None, adapt_scope=config.adapt_scope,
        )
        self.episodes: EpisodeIndex | None = None
        if dataset_meta is not None:
            # Created for training: fit the repertoire once and index the training episodes.
            fitted = fit_repertoire(config)
            self.repertoire.load_state_dict(fitted.state_dict())
            self.episodes = self._indexed(EpisodeIndex(dataset_meta, config))
        self._pairing_rng = np.random.default_rng(config.pairing_seed)
        self.executor = SubtaskExecutor(self.repertoire, config.dt, config.settle_s, config.goal_tolerance_m,
                                        config.max_overrun_s, config.resync_m)
        self._adapted: dict[str, dict[str, Tensor]] = {}
        self._adaptation_index: EpisodeIndex | None = None
        self._warned_tasks: set[str] = set()
        self._colours: SceneColours | None = None

    # ------------------------------------------------------------------ loading

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config=None, **kwargs):
        if config is None:
            config_type = _checkpoint_type(pretrained_name_or_path)
            if config_type is not None and config_type not in MILA_TYPES:
                raise ValueError(
                    f"{pretrained_name_or_path} is a checkpoint of policy type {config_type!r}, not MiLa "
                    f"({' or '.join(MILA_TYPES)}): load it with that policy's class (lerobot's "
                    "make_policy with --policy.path picks it), or point at a MiLa checkpoint"
                )
        elif config.type not in MILA_TYPES:
            raise ValueError(f"config of type {config.type!r} given to {cls.__name__}.from_pretrained: use a MiLa config")
        # Strict: a checkpoint without its repertoire must not load into an empty one silently.
        kwargs.setdefault("strict", True)
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)

    def get_optim_params(self) -> dict:
        return self.net.parameters()

    def reset(self):
        self.executor.reset()

    # ------------------------------------------------------------------ training

    def _params(self) -> dict[str, Tensor]:
        return dict(self.net.named_parameters())

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        if self.episodes is None:
            raise RuntimeError(
                "MilaPolicy.forward needs the training episodes: create the policy for training "
                "(make_policy with the dataset's metadata, as lerobot-train does)"
            )
        if "episode_index" not in batch:
            raise KeyError("MiLa's forward reads `episode_index` from the batch to find each frame's episode")
        config = self.config
        episodes = [int(e) for e in batch["episode_index"].reshape(-1).tolist()]
        theta = self._params()
        outer, inner_before, errors, predicted, lengths, off_segment = [], [], [], [], [], []
        taus = []
        # Each sampled frame is one meta-example: its episode is the train demo, another demo of
        # the same task the validation demo.
        for episode in episodes:
            episode = self.episodes.stand_in(episode, self._pairing_rng)
            train_demo = self.episodes.demo(episode)
            val_demo = self.episodes.demo(self.episodes.validation_partner(episode, self._pairing_rng))
            phi, losses = adapt(self.net, theta, self.repertoire, train_demo, config, steps=config.inner_steps,
                                create_graph=not config.first_order)
            # The validation demo's goal image is replaced by z0 (none exists at meta-test).
            loss, plan = demo_loss(self.net, phi, self.repertoire, val_demo, config, use_goal_image=False)
            outer.append(loss)
            if losses:
                inner_before.append(losses[0])
            errors.append(goal_errors(plan, val_demo, config.dt))
            predicted.append(float(plan.duration.detach().sum()))
            lengths.append((len(val_demo) - 1) * config.dt)
            taus.append(plan.duration.detach())
            if val_demo.segment_durations is not None:
                off_segment.append(float((plan.duration.detach() - val_demo.segment_durations).abs().mean()))
        per_example = torch.stack(outer)
        tau = torch.stack(taus).mean(0)
        # Per skill as well: a skill planned on the wrong stretch of the demo (its window off the
        # true segment) shows up here long before it shows in the mean.
        per_skill_error = torch.stack(errors).mean(0)
        metrics = {
            "outer_loss": float(per_example.detach().mean()),
            "inner_loss": float(np.mean(inner_before)) if inner_before else float("nan"),
            "goal_error_m": float(per_skill_error.mean()),
            **{f"goal_error_{name}_m": float(e) for name, e in zip(config.skill_names, per_skill_error, strict=True)},
            "duration_pred_s": float(np.mean(predicted)),
            "demo_length_s": float(np.mean(lengths)),
            **{f"tau_{name}_s": float(t) for name, t in zip(config.skill_names, tau, strict=True)},
        }
        if off_segment:
            # How far the predicted durations are from where the skills run in the demo.
            metrics["tau_error_s"] = float(np.mean(off_segment))
        if reduction == "none":
            return per_example, metrics
        return per_example.mean(), metrics

    # ------------------------------------------------------------------ acting

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        config = self.config
        state = batch[config.state_key]
        if state.ndim == 1:
            state = state.unsqueeze(0)
        batch_size = state.shape[0]
        positions = state[:, list(config.ee_position_indices)].detach().cpu()
        tasks = batch.get("task") or [""] * batch_size
        if isinstance(tasks, str):
            tasks = [tasks]
        self.executor.ensure_rows(batch_size)
        actions = []
        for row in range(batch_size):
            skill = self.executor.next_skill_needed(row)
            if skill is not None:
                # The only place an image is read: one glance per subtask, once the view is clear.
                image = batch[config.image_key]
                image = image.unsqueeze(0) if image.ndim == 3 else image
                waited = self.executor.rows[row].waited
                if waited < config.clear_view_wait_s - 1e-9 and self.view_covered(image[row : row + 1], str(tasks[row])):
                    actions.append(self.executor.hold(row, positions[row]))
                    continue
                params = self.params_for_task(str(tasks[row]))
                goal, duration = self.glance(image[row : row + 1], skill, positions[row : row + 1], params)
                self.executor.set_plan(row, skill, positions[row], goal[0], float(duration[0]))
            actions.append(self.executor.act(row, positions[row]))
        return torch.stack(actions).to(dtype=torch.float32, device=state.device)

    def glance(self, image: Tensor, skill: int, start: Tensor, params: dict[str, Tensor] | None = None):
        """Goal and duration of `skill` from one image (z0 in place of a goal image)."""
        image = resize_images(image.detach().float().cpu(), self.config.image_size)
        params = self._params() if params is None else params
        return functional_call(self.net, params, (image, skill, start.float(), self.repertoire.duration_mean[skill]))

    def view_covered(self, image: Tensor, task: str) -> bool:
        """True when something covers the camera's view (policies/clear_view.py); always False
        without a one-shot demo of `task`: the one-shot frames say what a clear view of the scene
        looks like, and without a demo the object's colours are not among them."""
        colours = self._scene_colours()
        if colours is None or not self._adaptation_episodes().episodes_of_task(task):
            return False
        image = resize_images(image.detach().float().cpu(), self.config.image_size)
        return colours.unseen_share(image) > self.config.clear_view_max_unseen

    def _scene_colours(self) -> SceneColours | None:
        if self.config.clear_view_wait_s <= 0 or not self.config.adaptation_repo_id:
            return None
        if self._colours is None:
            self._colours = SceneColours(self._adaptation_episodes().frames)
        return self._colours

    # ------------------------------------------------------------------ one-shot adaptation

    def params_for_task(self, task: str) -> dict[str, Tensor] | None:
        """The parameters adapted on `task`'s one-shot demo (adapted once, then cached), or None
        (the meta-parameters) without an adaptation dataset or a demo of that task."""
        if not self.config.adaptation_repo_id:
            return None
        if task in self._adapted:
            return self._adapted[task]
        index = self._adaptation_episodes()
        episodes = index.episodes_of_task(task)
        if not episodes:
            if task not in self._warned_tasks:
                logger.warning(
                    "MiLa: no one-shot demo of task %r in %s; acting with the meta-parameters", task,
                    index.description)
                self._warned_tasks.add(task)
            return None
        self._adapted[task] = self.adapt_to_demo(index.demo(episodes[0]))
        logger.info("MiLa: adapted to task %r with episode %d of %s (%d inner step(s))", task, episodes[0],
                    index.description, self.config.n_adaptation_steps)
        return self._adapted[task]

    def adapt_to_demo(self, demo) -> dict[str, Tensor]:
        """Inner steps on one demo, as in meta-training (lerobot-eval runs under inference mode,
        so gradients are switched back on locally)."""
        with torch.inference_mode(False), torch.enable_grad():
            theta = self._params()
            phi, _ = adapt(self.net, theta, self.repertoire, demo, self.config,
                           steps=self.config.n_adaptation_steps, create_graph=False)
        return {name: value.detach().clone() for name, value in phi.items()}

    def _adaptation_episodes(self) -> EpisodeIndex:
        if self._adaptation_index is None:
            config = self.config
            meta = open_dataset_meta(config.adaptation_repo_id, config.adaptation_root, what="one-shot dataset",
                                     flag="--policy.adaptation_repo_id", download_videos=True)
            self._adaptation_index = self._indexed(EpisodeIndex(meta, config, require_pairs=False))
        return self._adaptation_index

    def _indexed(self, index: EpisodeIndex) -> EpisodeIndex:
        if self.config.segment_duration_weight > 0:
            index.segment(self.repertoire, self.config)
        return index

    @property
    def adapted_tasks(self) -> list[str]:
        return list(self._adapted)


class MilaNoWeightPolicy(MilaPolicy):
    """MiLa-NoWeight: the same policy trained with Sigma_c(t) = identity."""

    config_class = MilaNoWeightConfig
    name = "mila_noweight"


def _checkpoint_type(path) -> str | None:
    config_file = Path(path) / "config.json"
    if not config_file.is_file():
        return None  # a hub id: LeRobot resolves it; the type check happens on the parsed config
    try:
        return json.loads(config_file.read_text()).get("type")
    except (OSError, json.JSONDecodeError):
        return None
