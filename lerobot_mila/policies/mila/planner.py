"""Acting: one glance per subtask, then the DMP closed-loop from the measured state.

Per env row the executor keeps the active skill, the time since its glance and its task
parameters (xi0, g, tau). Between glances no image is read, so an occluded camera mid-subtask
changes nothing.

The DMP integrates its own state, the commanded point, which starts at the measured
end-effector position at the glance. Why not the measured state at every step: the demos are
the demonstrator's commanded points, which lead the hand (by up to 3 cm while it pushes the
basket, the lead is the force), and the env's controller follows a target with a lag. A DMP
restarted from the measured position at every step commands a point one control step ahead of
the hand: against the basket's resistance the hand stalls and the push never happens. The
measured state takes over when the arm is pulled more than `resync_m` off the commanded point
(a push on the arm): the DMP then restarts from the measured position, at rest, at the same
phase, and re-converges to the same g, so the plan is unchanged.

A skill runs for tau and then ends as soon as the arm is within `goal_tolerance_m` of g (or
`max_overrun_s` after tau at the latest: the arm tracks the DMP with some lag, and closing the
gripper a centimetre above the object misses it); it then holds its goal with the skill's
end-of-skill gripper command for a settle time (the gripper closes on the object / opens above
the basket), then the next glance. A due glance waits while the camera's view is covered
(`hold`; the policy decides, policies/clear_view.py), for a bounded time.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from lerobot_mila.primitives import SkillRepertoire


@dataclass
class RowState:
    skill: int = -1  # -1: no plan yet
    elapsed: float = 0.0  # seconds since the skill's glance
    z: float = 0.0  # DMP normalised time
    start: torch.Tensor | None = None
    goal: torch.Tensor | None = None
    duration: float = 1.0
    command: torch.Tensor | None = None  # the DMP's own state: the commanded point and its velocity
    command_velocity: torch.Tensor | None = None
    ended_at: float | None = None  # elapsed time when the skill ended (gripper switched)
    waited: float = 0.0  # seconds the due glance has waited for a clear view


class SubtaskExecutor:
    def __init__(self, repertoire: SkillRepertoire, dt: float, settle_s: float, goal_tolerance_m: float = 0.01,
                 max_overrun_s: float = 1.5, resync_m: float = 0.05):
        self.repertoire = repertoire
        self.dt = float(dt)
        self.settle_s = float(settle_s)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.max_overrun_s = float(max_overrun_s)
        self.resync_m = float(resync_m)
        self.rows: list[RowState] = []

    def reset(self) -> None:
        self.rows = []

    def ensure_rows(self, batch: int) -> None:
        if len(self.rows) != batch:
            self.rows = [RowState() for _ in range(batch)]

    def next_skill_needed(self, row: int) -> int | None:
        """The skill whose glance is due at this step for `row`, or None."""
        state = self.rows[row]
        if state.skill < 0:
            return 0
        last = self.repertoire.n_skills - 1
        if state.skill < last and state.ended_at is not None and state.elapsed >= state.ended_at + self.settle_s - 1e-9:
            return state.skill + 1
        return None

    def set_plan(self, row: int, skill: int, start: torch.Tensor, goal: torch.Tensor, duration: float) -> None:
        state = self.rows[row]
        state.skill, state.elapsed, state.z, state.ended_at = int(skill), 0.0, 0.0, None
        state.start, state.goal, state.duration = start.detach().double(), goal.detach().double(), float(duration)
        state.command, state.command_velocity = None, None
        state.waited = 0.0

    def hold(self, row: int, position: torch.Tensor) -> torch.Tensor:
        """The action while a due glance waits for a clear view: the ended skill goes on holding
        its goal with its end-of-skill gripper; before the first glance the arm stays where it is."""
        state = self.rows[row]
        state.waited += self.dt
        if state.skill < 0:
            gripper = self.repertoire.specs[0].gripper_during
            return torch.cat([position.detach().double(), torch.tensor([gripper], dtype=torch.float64)])
        return self.act(row, position)

    def act(self, row: int, position: torch.Tensor) -> torch.Tensor:
        """Action (4,) = the DMP's next commanded xyz, gripper of the skill; `position` is the
        measured end-effector xyz."""
        state = self.rows[row]
        position = position.detach().double()
        if state.command is None or float(torch.linalg.norm(position - state.command)) > self.resync_m:
            # A new plan, or the arm was pulled away: the DMP goes on from where the arm is.
            state.command, state.command_velocity = position, torch.zeros_like(position)
        target, velocity, z = self.repertoire.step(
            state.command, state.command_velocity, torch.tensor(state.z, dtype=torch.float64), state.start,
            state.goal, torch.tensor(state.duration, dtype=torch.float64), self.dt, skill=state.skill,
        )
        state.command, state.command_velocity = target, velocity
        if state.ended_at is None and state.elapsed >= state.duration - 1e-9:
            arrived = float(torch.linalg.norm(position - state.goal)) <= self.goal_tolerance_m
            if arrived or state.elapsed >= state.duration + self.max_overrun_s - 1e-9:
                state.ended_at = state.elapsed
        spec = self.repertoire.specs[state.skill]
        gripper = spec.gripper_during if state.ended_at is None else spec.gripper_at_end
        state.z = float(z)
        state.elapsed += self.dt
        return torch.cat([target, torch.tensor([gripper], dtype=torch.float64)])
