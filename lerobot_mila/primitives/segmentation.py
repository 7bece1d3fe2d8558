"""Where each skill runs in an unsegmented demo: the boundaries that the repertoire itself explains best.

Why. The high-level policy learns durations from Eq. 6 alone only weakly: the gradient a
duration gets is the difference between two skills' rollouts at one boundary sample, and on the
Panda demos a trained network ended up predicting the same durations for every episode while the
demos' own boundaries moved by a second or more from one episode to the next. Every later glance
then looked at the wrong frame and every later goal was learned on the wrong stretch of the demo.

What. For a demo k(0..T-1) and skills c = 1..C played in order, the boundaries
0 = b_1 < b_2 < ... < b_C < e_C <= T-1 minimise the same covariance-weighted cost as Eq. 6, with
each skill's DMP run from the demo's own point at its start to the demo's own point at its end
over exactly that stretch (the way the repertoire's residual covariance was fitted):

    cost = sum_c sum_{b_c <= j < b_{c+1}} gamma_c [r^T Sigma_c(z)^-1 r (+ log det term)],
    r = k(j) - DMP_c(k(b_c), k(b_{c+1}), tau = (b_{c+1} - b_c) dt)((j - b_c) dt),

and after e_C the demo is compared with the last skill's goal (it holds, as in Eq. 6). A dynamic
program over the boundaries finds the exact minimum; durations are limited to the skills'
demo durations divided or multiplied by `duration_factor`.

Only the trajectory is read, never a subtask label. On 30 expert episodes of the Panda task it
put every boundary within 1-4 frames (0.1-0.4 s) of the demonstrator's own switches, except in
the two episodes where the demonstrator ran a skill twice (a re-grasp), which no fixed order of
skills describes. The demo's gripper command would add nothing there: the shapes alone agree.

The result depends only on the demo and the fitted repertoire, so it is computed once per
episode, before training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from .repertoire import SkillRepertoire


@dataclass(frozen=True)
class Segmentation:
    """Frame index where each skill starts (C,), the last skill's end frame, and the cost."""

    starts: tuple[int, ...]
    end: int
    cost: float

    @property
    def boundaries(self) -> tuple[int, ...]:
        """(C + 1,) start frames of every skill, then the last skill's end."""
        return (*self.starts, self.end)

    def durations(self, dt: float) -> np.ndarray:
        """(C,) seconds."""
        return np.diff(np.asarray(self.boundaries, dtype=np.float64)) * dt


def _length_range(repertoire: SkillRepertoire, skill: int, factor: float, n_frames: int) -> tuple[int, int]:
    mean = float(repertoire.duration_mean[skill]) / repertoire.dt
    return max(2, int(math.floor(mean / factor))), max(2, min(n_frames - 1, int(math.ceil(mean * factor))))


@torch.no_grad()
def segment_costs(repertoire: SkillRepertoire, demo: torch.Tensor, skill: int, lengths: range, *,
                  identity_covariance: bool = False, log_det: bool = True,
                  precision_grid: int = 201) -> torch.Tensor:
    """cost[s, L] (T, max(lengths) + 1) of skill `skill` explaining demo[s : s + L] with its DMP
    from demo[s] to demo[s + L] over L dt (inf where s + L is past the demo or L not in lengths)."""
    n_frames, dim = demo.shape
    dt = repertoire.dt
    costs = torch.full((n_frames, lengths.stop), math.inf, dtype=torch.float64)
    table = None if identity_covariance else repertoire.covariance.precision_table(precision_grid, dtype=torch.float64)
    gamma = float(repertoire.loss_weight[skill])
    n_skills = repertoire.n_skills
    for length in lengths:
        n_starts = n_frames - length
        if n_starts <= 0:
            break
        start, goal = demo[:n_starts], demo[length : length + n_starts]  # (S, D)
        local = torch.arange(length, dtype=torch.float64) * dt
        # The repertoire rolls out every skill at once; only this skill's row is used.
        xi0 = start[:, None, :].expand(-1, n_skills, -1)
        g = goal[:, None, :].expand(-1, n_skills, -1)
        tau = torch.full((n_starts, n_skills), length * dt, dtype=torch.float64)
        rollout = repertoire.rollout(xi0, g, tau, local)[:, skill]  # (S, L, D)
        window = demo.unfold(0, length, 1)[:n_starts].transpose(1, 2)  # (S, L, D)
        residual = window - rollout
        if table is None:
            weighted = (residual ** 2).sum(-1)
        else:
            z = (local / (length * dt)).expand(n_skills, -1)
            precision = repertoire.covariance.interpolate_table(table, z)[skill]  # (L, D, D)
            weighted = torch.einsum("sld,ldf,slf->sl", residual, precision, residual)
            if log_det:
                weighted = weighted - torch.logdet(precision) - dim * math.log(float(repertoire.covariance.eig_floor))
        costs[:n_starts, length] = gamma * weighted.sum(-1)
    return costs


@torch.no_grad()
def segment_demo(repertoire: SkillRepertoire, demo, *, duration_factor: float = 3.0,
                 identity_covariance: bool = False, log_det: bool = True) -> Segmentation:
    """The boundaries of every skill in `demo` (T, D) (see the module docstring). Raises
    ValueError when no segmentation within the duration limits exists."""
    demo = torch.as_tensor(np.asarray(demo), dtype=torch.float64)
    n_frames, n_skills = demo.shape[0], repertoire.n_skills
    if demo.ndim != 2 or demo.shape[1] != repertoire.dim:
        raise ValueError(f"demo must have shape (T, {repertoire.dim}), got {tuple(demo.shape)}")
    # best[c][e]: least cost of skills 0..c with skill c ending at frame e; parent: its start.
    best = np.full((n_skills, n_frames), np.inf)
    parent = np.zeros((n_skills, n_frames), dtype=np.int64)
    previous = np.full(n_frames, np.inf)
    previous[0] = 0.0  # the first skill starts at frame 0
    for c in range(n_skills):
        low, high = _length_range(repertoire, c, duration_factor, n_frames)
        costs = segment_costs(repertoire, demo, c, range(low, high + 1), identity_covariance=identity_covariance,
                              log_det=log_det).numpy()
        for length in range(low, high + 1):
            starts = np.arange(0, n_frames - length)
            ends = starts + length
            total = previous[starts] + costs[starts, length]
            better = total < best[c, ends]
            best[c, ends[better]] = total[better]
            parent[c, ends[better]] = starts[better]
        previous = best[c]

    # After the last skill's end the demo is compared with its goal (the DMP holds there).
    hold = _hold_costs(repertoire, demo, identity_covariance, log_det)
    final = best[-1] + hold
    end = int(np.argmin(final))
    if not np.isfinite(final[end]):
        raise ValueError(
            f"no segmentation of a {n_frames}-frame demo into {n_skills} skills within durations "
            f"{duration_factor}x of the skills' demos: the demo is too short or too long for them"
        )
    boundaries = [end]
    for c in range(n_skills - 1, -1, -1):
        boundaries.append(int(parent[c, boundaries[-1]]))
    starts = tuple(reversed(boundaries[1:]))
    return Segmentation(starts=starts, end=end, cost=float(final[end]))


def _hold_costs(repertoire, demo, identity_covariance, log_det) -> np.ndarray:
    """hold[e]: cost of demo[e + 1 :] against demo[e], weighted as the last skill's end (z = 1)."""
    n_frames, dim = demo.shape
    last = repertoire.n_skills - 1
    residual = demo[None, :, :] - demo[:, None, :]  # [e, j] = demo[j] - demo[e]
    if identity_covariance:
        weighted = (residual ** 2).sum(-1)
    else:
        z = torch.ones(repertoire.n_skills, 1, dtype=torch.float64)
        table = repertoire.covariance.precision_table(201, dtype=torch.float64)
        precision = repertoire.covariance.interpolate_table(table, z)[last, 0]
        weighted = torch.einsum("ejd,df,ejf->ej", residual, precision, residual)
        if log_det:
            weighted = weighted - torch.logdet(precision) - dim * math.log(float(repertoire.covariance.eig_floor))
    after = torch.arange(n_frames)[None, :] > torch.arange(n_frames)[:, None]
    hold = (weighted * after).sum(-1) * float(repertoire.loss_weight[last])
    return hold.numpy()
