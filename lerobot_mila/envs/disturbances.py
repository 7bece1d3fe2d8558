"""Seeded disturbances of the benchmark's variants: a human forearm that occludes the top camera,
and pushes on the arm that displace the end-effector.

Both are drawn once per episode from their own random generator, so the same seed gives the
same occlusions and pushes, and adding one kind of disturbance does not change the other or the
scene layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_mila.envs.scene import TOP_CAMERA_POS


@dataclass(frozen=True)
class OcclusionConfig:
    rate_per_min: float = 8.0  # mean number of passes per minute of episode
    coverage: tuple[float, float] = (0.3, 1.0)  # share of the view at the closest point of a pass
    duration_s: tuple[float, float] = (1.0, 3.0)  # time the forearm stays over the workspace


@dataclass(frozen=True)
class PerturbationConfig:
    rate_per_min: float = 6.0  # mean number of pushes per minute while the task is not done
    displacement_m: tuple[float, float] = (0.05, 0.15)  # how far each push moves the end-effector
    force_n: float = 90.0  # push force; the push stops as soon as the displacement is reached
    max_duration_s: float = 0.6
    first_after_s: float = 1.0  # no push before the arm has started to move


@dataclass
class OcclusionPass:
    start: float
    enter: np.ndarray  # where the forearm comes from (outside the view)
    dwell: np.ndarray  # where it stays while it covers the view
    yaw: float
    duration: float
    travel: float = 0.5  # seconds to come in and to go out


@dataclass
class Push:
    start: float
    direction: np.ndarray  # unit vector in the horizontal plane
    displacement: float
    origin: np.ndarray | None = None  # end-effector position when the push began
    end: float | None = None


def _poisson_times(rng: np.random.Generator, rate_per_min: float, horizon_s: float, first_after_s: float) -> list[float]:
    times: list[float] = []
    if rate_per_min <= 0:
        return times
    t = first_after_s
    while True:
        t += rng.exponential(60.0 / rate_per_min)
        if t >= horizon_s:
            return times
        times.append(t)


def _coverage_height(coverage: float) -> float:
    """Height of the forearm for a given share of the view covered: the closer to the camera,
    the more of the view it hides (at coverage 1 it fills the whole image)."""
    low, high = 0.30, TOP_CAMERA_POS[2] - 0.10
    return low + float(np.clip(coverage, 0.0, 1.0)) * (high - low)


class OcclusionSchedule:
    def __init__(self, config: OcclusionConfig, rng: np.random.Generator, horizon_s: float):
        self.passes: list[OcclusionPass] = []
        for start in _poisson_times(rng, config.rate_per_min, horizon_s, first_after_s=0.0):
            if self.passes and start < self.passes[-1].start + self.passes[-1].duration + 1.0:
                continue  # one forearm: a pass starts after the previous one has left
            height = _coverage_height(rng.uniform(*config.coverage))
            side = rng.uniform(0, 2 * np.pi)
            centre = np.array([TOP_CAMERA_POS[0], TOP_CAMERA_POS[1]]) + rng.uniform(-0.08, 0.08, size=2)
            enter_xy = centre + 0.9 * np.array([np.cos(side), np.sin(side)])
            self.passes.append(
                OcclusionPass(
                    start=start,
                    enter=np.array([*enter_xy, height]),
                    dwell=np.array([*centre, height]),
                    yaw=side + np.pi,  # the hand leads, the forearm trails back to where it came from
                    duration=rng.uniform(*config.duration_s),
                )
            )

    def pose(self, t: float) -> tuple[np.ndarray, float] | None:
        """Forearm position and yaw at time t, or None when no pass is under way."""
        for p in self.passes:
            rel = t - p.start
            if rel < 0 or rel > p.duration + 2 * p.travel:
                continue
            if rel < p.travel:
                a = rel / p.travel
            elif rel < p.travel + p.duration:
                a = 1.0
            else:
                a = 1.0 - (rel - p.travel - p.duration) / p.travel
            a = 0.5 - 0.5 * np.cos(np.pi * a)  # ease in and out like a moving arm
            return p.enter + a * (p.dwell - p.enter), p.yaw
        return None


class PerturbationSchedule:
    def __init__(self, config: PerturbationConfig, rng: np.random.Generator, horizon_s: float):
        self.config = config
        self.pushes: list[Push] = []
        for start in _poisson_times(rng, config.rate_per_min, horizon_s, first_after_s=config.first_after_s):
            if self.pushes and start < self.pushes[-1].start + 2.0:
                continue  # let the controller recover between pushes
            angle = rng.uniform(0, 2 * np.pi)
            self.pushes.append(
                Push(
                    start=start,
                    direction=np.array([np.cos(angle), np.sin(angle), 0.0]),
                    displacement=rng.uniform(*config.displacement_m),
                )
            )

    def force(self, t: float, ee_pos: np.ndarray, active_task: bool) -> np.ndarray | None:
        """The force on the hand at time t (None when no push acts). A push lasts until the
        end-effector has moved the drawn displacement from where the push found it."""
        for p in self.pushes:
            if p.end is not None or t < p.start:
                continue
            if p.origin is None:
                if not active_task:
                    p.end = t  # the task is finished: this push is skipped, not postponed
                    continue
                p.origin = ee_pos.copy()
            moved = float(np.linalg.norm((ee_pos - p.origin)[:2]))
            if moved >= p.displacement or t - p.start >= self.config.max_duration_s:
                p.end = t
                continue
            return self.config.force_n * p.direction
        return None

    def active_push(self, t: float) -> Push | None:
        for p in self.pushes:
            if p.origin is not None and p.end is None and t >= p.start:
                return p
        return None


@dataclass
class DisturbanceLog:
    """What happened, for info and for pictures: per push the achieved displacement."""

    push_displacements: list[float] = field(default_factory=list)
    occluded_steps: int = 0
