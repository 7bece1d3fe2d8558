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
episode, before training. What depends on the repertoire alone (each skill's normalised profile
and its weighting for every candidate length) is tabulated once in a `Segmenter`; a demo then
costs a few NumPy products per candidate length.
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


class Segmenter:
    """The repertoire's profiles and weights for every candidate duration, for segmenting many demos.

    A DMP rollout is g + (xi0 - g) P_c(t / tau) (DMP.rollout), so for a duration of L frames
    the profile P_c (L, D) and the precision Sigma_c(z)^-1 at z = j / L are the same for every
    demo and every start; only xi0 and g change.
    """

    def __init__(self, repertoire: SkillRepertoire, *, duration_factor: float = 3.0, identity_covariance: bool = False,
                 log_det: bool = True, max_frames: int = 1000, precision_grid: int = 201):
        if not duration_factor >= 1.0:
            raise ValueError(f"duration_factor must be >= 1, got {duration_factor}")
        self.n_skills, self.dim, self.dt = repertoire.n_skills, repertoire.dim, repertoire.dt
        self.duration_factor = float(duration_factor)
        self.gamma = repertoire.loss_weight.double().numpy()
        table = None if identity_covariance else repertoire.covariance.precision_table(precision_grid, dtype=torch.float64)
        floor = float(repertoire.covariance.eig_floor)
        self.lengths: list[range] = []
        # tables[c][L] = (profile (L, D), precision (L, D, D) or None, offset (L,)): the cost of a
        # sample is r^T precision r + offset.
        self.tables: list[dict[int, tuple[np.ndarray, np.ndarray | None, np.ndarray]]] = []
        with torch.no_grad():
            for c in range(self.n_skills):
                mean = float(repertoire.duration_mean[c]) / self.dt
                low = max(2, int(math.floor(mean / duration_factor)))
                high = max(low, min(max_frames, int(math.ceil(mean * duration_factor))))
                self.lengths.append(range(low, high + 1))
                tables = {}
                for length in self.lengths[c]:
                    local = torch.arange(length, dtype=torch.float64) * self.dt
                    # xi0 = 1, g = 0: the rollout is the profile itself.
                    profile = repertoire.dmp.rollout(torch.ones(self.dim, dtype=torch.float64),
                                                     torch.zeros(self.dim, dtype=torch.float64),
                                                     torch.tensor(length * self.dt, dtype=torch.float64), local,
                                                     skill=c).numpy()
                    if table is None:
                        tables[length] = (profile, None, np.zeros(length))
                        continue
                    z = (local / (length * self.dt)).expand(self.n_skills, -1)
                    precision = repertoire.covariance.interpolate_table(table, z)[c]
                    offset = (-torch.logdet(precision) - self.dim * math.log(floor)) if log_det else torch.zeros(length)
                    tables[length] = (profile, precision.numpy(), offset.numpy())
                self.tables.append(tables)
            self.hold_precision = None if table is None else repertoire.covariance.interpolate_table(
                table, torch.ones(self.n_skills, 1, dtype=torch.float64))[-1, 0].numpy()
            self.hold_offset = 0.0 if table is None or not log_det else float(
                -np.linalg.slogdet(self.hold_precision)[1] - self.dim * math.log(floor))

    def stretch_costs(self, demo: np.ndarray, skill: int, length: int) -> np.ndarray:
        """cost[s] (T - length,) of skill `skill` explaining demo[s : s + length] with its DMP
        from demo[s] to demo[s + length] over length dt."""
        n_starts = demo.shape[0] - length
        profile, precision, offset = self.tables[skill][length]
        start, goal = demo[:n_starts, None, :], demo[length : length + n_starts, None, :]
        windows = np.lib.stride_tricks.sliding_window_view(demo, length, axis=0)[:n_starts]  # (S, D, L)
        residual = windows.transpose(0, 2, 1) - (goal + (start - goal) * profile)  # (S, L, D)
        if precision is None:
            weighted = (residual ** 2).sum(-1)
        else:
            weighted = np.einsum("sld,ldf,slf->sl", residual, precision, residual) + offset
        return self.gamma[skill] * weighted.sum(-1)

    def hold_costs(self, demo: np.ndarray) -> np.ndarray:
        """hold[e]: cost of demo[e + 1 :] against demo[e], weighted as the last skill's end (z = 1)."""
        residual = demo[None, :, :] - demo[:, None, :]  # [e, j] = demo[j] - demo[e]
        if self.hold_precision is None:
            weighted = (residual ** 2).sum(-1)
        else:
            weighted = np.einsum("ejd,df,ejf->ej", residual, self.hold_precision, residual) + self.hold_offset
        after = np.arange(len(demo))[None, :] > np.arange(len(demo))[:, None]
        return (weighted * after).sum(-1) * self.gamma[-1]

    def __call__(self, demo) -> Segmentation:
        """The boundaries of every skill in `demo` (T, D) (see the module docstring). Raises
        ValueError when no segmentation within the duration limits exists."""
        demo = np.asarray(demo, dtype=np.float64)
        if demo.ndim != 2 or demo.shape[1] != self.dim:
            raise ValueError(f"demo must have shape (T, {self.dim}), got {tuple(demo.shape)}")
        n_frames, n_skills = demo.shape[0], self.n_skills
        # best[c][e]: least cost of skills 0..c with skill c ending at frame e; parent: its start.
        best = np.full((n_skills, n_frames), np.inf)
        parent = np.zeros((n_skills, n_frames), dtype=np.int64)
        previous = np.full(n_frames, np.inf)
        previous[0] = 0.0  # the first skill starts at frame 0
        for c in range(n_skills):
            for length in self.lengths[c]:
                starts = np.arange(0, n_frames - length)
                if starts.size == 0:
                    break
                ends = starts + length
                total = previous[starts] + self.stretch_costs(demo, c, length)
                better = total < best[c, ends]
                best[c, ends[better]] = total[better]
                parent[c, ends[better]] = starts[better]
            previous = best[c]
        # After the last skill's end the demo is compared with its goal (the DMP holds there).
        final = best[-1] + self.hold_costs(demo)
        end = int(np.argmin(final))
        if not np.isfinite(final[end]):
            raise ValueError(
                f"no segmentation of a {n_frames}-frame demo into {n_skills} skills within durations "
                f"{self.duration_factor}x of the skills' demos: the demo is too short or too long for them"
            )
        boundaries = [end]
        for c in range(n_skills - 1, -1, -1):
            boundaries.append(int(parent[c, boundaries[-1]]))
        return Segmentation(starts=tuple(reversed(boundaries[1:])), end=end, cost=float(final[end]))


def segment_demo(repertoire: SkillRepertoire, demo, *, duration_factor: float = 3.0,
                 identity_covariance: bool = False, log_det: bool = True) -> Segmentation:
    """One demo (T, D); for many, build one `Segmenter` and call it on each."""
    return Segmenter(repertoire, duration_factor=duration_factor, identity_covariance=identity_covariance,
                     log_det=log_det, max_frames=len(demo))(demo)
