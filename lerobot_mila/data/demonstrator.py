"""A scripted expert that solves reach-grasp, place and push from the simulator's state.

It is closed-loop: every step it reads the env's privileged state, so a dropped object is
grasped again and a push on the arm only delays it. Each episode draws a style (speeds, heights,
via-points, pauses) from the demonstrator's own seed, so demonstrations vary like a person's
while the same seed gives the same demonstration.

The demonstrator commands a point that moves with bounded speed and acceleration through
via-points; that point is the action (absolute end-effector target plus gripper command), so
recorded actions are smooth trajectories that a DMP can be fitted to.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from lerobot_mila.envs.scene import BASKET_FLOOR, BASKET_HEIGHT, BASKET_OUTER_HALF

DT = 0.1
GRIPPER_FINGER_HALF = (0.011, 0.051)  # half footprint of the open fingers around the pinch point (x, y)


class Skill(IntEnum):
    REACH = 0
    PLACE = 1
    PUSH = 2
    DONE = 3


@dataclass(frozen=True)
class Style:
    speed: float
    accel: float
    approach_height: float
    carry_height: float
    release_height: float
    push_height: float
    push_speed: float
    via_offset: float
    grasp_pause: int
    release_pause: int
    hesitation_step: int  # a short pause somewhere on the way, as a person does; -1 for none
    hesitation_len: int
    place_offset: np.ndarray

    @staticmethod
    def draw(rng: np.random.Generator) -> "Style":
        return Style(
            speed=rng.uniform(0.22, 0.38),
            accel=rng.uniform(0.8, 1.6),
            approach_height=rng.uniform(0.05, 0.10),
            carry_height=rng.uniform(0.17, 0.24),
            release_height=rng.uniform(0.035, 0.06),
            push_height=rng.uniform(0.016, 0.022),
            push_speed=rng.uniform(0.08, 0.13),
            via_offset=rng.uniform(-0.06, 0.06),
            grasp_pause=int(rng.integers(2, 5)),
            release_pause=int(rng.integers(2, 5)),
            hesitation_step=int(rng.integers(3, 40)) if rng.random() < 0.5 else -1,
            hesitation_len=int(rng.integers(2, 6)),
            place_offset=rng.uniform(-0.012, 0.012, size=2),
        )


class _Mover:
    """A commanded point with bounded speed and acceleration, moving through via-points."""

    def __init__(self, pos: np.ndarray):
        self.pos = pos.astype(np.float64).copy()
        self.vel = np.zeros(3)
        self.path: list[tuple[np.ndarray, bool]] = []  # (point, stop there?)

    def go(self, points: list[tuple[np.ndarray, bool]]) -> None:
        self.path = [(np.asarray(p, dtype=np.float64), stop) for p, stop in points]

    @property
    def arrived(self) -> bool:
        return not self.path and float(np.linalg.norm(self.vel)) < 1e-3

    def hold(self) -> None:
        self.vel[:] = 0.0

    def step(self, speed: float, accel: float) -> np.ndarray:
        if not self.path:
            self.vel *= 0.0
            return self.pos.copy()
        point, stop = self.path[0]
        delta = point - self.pos
        dist = float(np.linalg.norm(delta))
        final = stop or len(self.path) == 1
        tolerance = 1e-3 if final else 0.025
        if dist < tolerance:
            self.path.pop(0)
            if final:
                self.pos, self.vel = point.copy(), np.zeros(3)
                return self.pos.copy()
            return self.step(speed, accel)
        # Brake so as to stop at a final point; pass through intermediate ones at cruise speed.
        desired_speed = min(speed, np.sqrt(2 * accel * dist) if final else speed)
        desired = delta / dist * desired_speed
        change = desired - self.vel
        max_change = accel * DT
        norm = float(np.linalg.norm(change))
        if norm > max_change:
            change *= max_change / norm
        self.vel += change
        step = self.vel * DT
        if final and np.linalg.norm(step) >= dist:
            self.pos, self.vel = point.copy(), np.zeros(3)
        else:
            self.pos += step
        return self.pos.copy()


def _basket_support(basket_mat: np.ndarray, direction_xy: np.ndarray) -> float:
    """Half-extent of the (possibly rotated) square basket along a horizontal direction."""
    u = np.array([direction_xy[0], direction_xy[1], 0.0])
    local = basket_mat.T @ u
    return BASKET_OUTER_HALF * (abs(local[0]) + abs(local[1]))


def _finger_support(direction_xy: np.ndarray) -> float:
    return GRIPPER_FINGER_HALF[0] * abs(direction_xy[0]) + GRIPPER_FINGER_HALF[1] * abs(direction_xy[1])


class Primitive(IntEnum):
    """The motion primitives a demonstration is cut into: MiLa's skills (the skills dataset and
    primitives.DEFAULT_SKILL_SPECS, in this order). The push skill is two primitives: moving
    behind the basket (APPROACH) and pushing it (PUSH). A DMP scales each axis of its demo by
    (g - xi0); one DMP from above the basket to the pushed end would have to go back by a fixed
    clearance and then forward by a push distance that varies from episode to episode, which no
    single scaling reproduces. Each half is a shape a DMP generalises: up-over-down to a point
    behind the basket, then a straight push."""

    REACH = 0
    PLACE = 1
    APPROACH = 2
    PUSH = 3
    HOLD = 4  # the push is over: the hand stays while the basket comes to rest; no skill, left out of skill demos


class ScriptedDemonstrator:
    """``act(state)`` maps the env's ``privileged_state()`` to an action; ``skill`` tells which
    skill the action belongs to, ``primitive`` which motion primitive (the segmentations that
    only baselines and the skills dataset may use)."""

    GRASP_TIMEOUT = 15  # steps to wait for a grasp before opening and trying again
    GOAL_TOLERANCE = 0.008  # basket centre to marker centre at which the push stops
    ACCEPT_DISTANCE = 0.02  # a push line that ends this close to the marker is done (the task allows 3 cm)
    SLOWDOWN = 0.3  # per step, the push advances at most this share of what remains (the basket slides on)

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)
        self.style: Style | None = None
        self.skill = Skill.REACH

    def reset(self, state: dict) -> None:
        self.style = Style.draw(self.rng)
        self.skill = Skill.REACH
        self.mover = _Mover(state["target"])
        self.gripper = 0.0
        self.wait = 0
        self.phase = "plan"
        self.steps = 0
        self.attempts = 0
        self.pushing_started = False
        self.push_direction: np.ndarray | None = None

    @property
    def primitive(self) -> Primitive:
        """Once the basket has been touched, a re-approach after it slid away belongs to the push."""
        if self.skill == Skill.DONE:
            return Primitive.HOLD
        if self.skill == Skill.REACH:
            return Primitive.REACH
        if self.skill == Skill.PLACE:
            return Primitive.PLACE
        return Primitive.PUSH if self.pushing_started else Primitive.APPROACH

    # ------------------------------------------------------------------ one step
    def act(self, state: dict) -> np.ndarray:
        if self.style is None:
            raise RuntimeError("call reset(state) at the start of every episode")
        s = self.style
        self.steps += 1
        if self.steps == s.hesitation_step:
            self.wait = max(self.wait, s.hesitation_len)
        if self.wait > 0:
            self.wait -= 1
            self.mover.hold()
            return self._action(self.mover.pos)
        handler = {
            Skill.REACH: self._reach,
            Skill.PLACE: self._place,
            Skill.PUSH: self._push,
            Skill.DONE: self._done,
        }[self.skill]
        handler(state)
        speed = s.push_speed if (self.skill == Skill.PUSH and self.phase == "pushing") else s.speed
        return self._action(self.mover.step(speed, s.accel))

    def _action(self, pos: np.ndarray) -> np.ndarray:
        return np.array([*pos, self.gripper], dtype=np.float32)

    def _switch(self, skill: Skill) -> None:
        self.skill = skill
        self.phase = "plan"

    # ------------------------------------------------------------------ skills
    def _reach(self, st: dict) -> None:
        s, obj = self.style, st["object"]
        obj_pos = st["object_pos"]
        grasp = np.array([obj_pos[0], obj_pos[1], max(obj_pos[2], 0.014)])
        if st["stage"] >= 2 and not st["grasped"]:
            # It slipped out of the hand into the basket: there it is where it should be, and
            # the fingers could not reach it between the walls anyway.
            self._switch(Skill.PUSH)
            return
        if self.phase == "plan":
            self.gripper = 0.0
            above = grasp + [0, 0, obj.half_height + s.approach_height]
            start = self.mover.pos
            mid = (start + above) / 2 + [0, 0, 0.03]
            side = np.array([-(above - start)[1], (above - start)[0], 0.0])
            if np.linalg.norm(side) > 1e-6:
                mid += s.via_offset * side / np.linalg.norm(side)
            self.mover.go([(mid, False), (above, False), (grasp, True)])
            self.planned_grasp = grasp
            self.phase = "approach"
        elif self.phase == "approach":
            if np.linalg.norm(grasp[:2] - self.planned_grasp[:2]) > 0.02:
                self.phase = "plan"  # the object was moved: approach it again
            elif self.mover.arrived:
                self.gripper = 1.0
                self.phase = "closing"
                self.close_steps = 0
        elif self.phase == "closing":
            self.close_steps += 1
            if st["grasped"] and self.close_steps >= s.grasp_pause + 2:
                self._switch(Skill.PLACE)
            elif self.close_steps > self.GRASP_TIMEOUT:
                self.gripper = 0.0
                self.attempts += 1
                self.mover.go([(self.mover.pos + [0, 0, 0.06], True)])
                self.phase = "retry"
        elif self.phase == "retry" and self.mover.arrived:
            self.phase = "plan"

    def _place(self, st: dict) -> None:
        s, obj = self.style, st["object"]
        basket = st["basket_pos"]
        if self.phase == "plan":
            self.gripper = 1.0
            lift = self.mover.pos.copy()
            lift[2] = s.carry_height
            release = np.array([*(basket[:2] + s.place_offset), BASKET_HEIGHT + obj.half_height + s.release_height])
            over = np.array([*release[:2], s.carry_height])
            self.mover.go([(lift, False), (over, False), (release, True)])
            self.phase = "carry"
        elif self.phase == "carry":
            dropped = not st["grasped"] and np.linalg.norm(st["object_pos"] - st["ee_pos"]) > 0.04
            if dropped:
                self._switch(Skill.REACH)  # lost it on the way (a push?): grasp it again
            elif self.mover.arrived:
                self.gripper = 0.0
                self.wait = s.release_pause
                self.phase = "released"
        elif self.phase == "released":
            self._switch(Skill.PUSH)

    def _push(self, st: dict) -> None:
        s = self.style
        basket, marker = st["basket_pos"], st["marker_xy"]
        outside = np.max(np.abs(st["object_pos"][:2] - basket[:2])) > BASKET_OUTER_HALF
        if st["stage"] < 2 and outside and st["object_pos"][2] < BASKET_FLOOR + 0.05:
            self._switch(Skill.REACH)  # the release missed the basket: pick the object up again
            return
        to_goal = marker - basket[:2]
        dist = float(np.linalg.norm(to_goal))
        if self.phase == "plan":
            # One straight line per push, fixed when it is planned: the fingers' wide face meets
            # the basket's wall and slides it straight, so the push needs no steering, and a push
            # the demonstrator does not steer is one a DMP can replay.
            self.push_direction = to_goal / max(dist, 1e-9)
        u = self.push_direction
        at_line_end = self.phase == "pushing" and float(to_goal @ u) < self.GOAL_TOLERANCE
        if dist < self.GOAL_TOLERANCE or (at_line_end and dist < self.ACCEPT_DISTANCE):
            # Stay where the push ended (no lift: the open fingers do not touch the object, and a
            # demo that ends holding still is what MiLa's last skill does once it has arrived).
            self.mover.go([(self.mover.pos.copy(), True)])
            self._switch(Skill.DONE)
            return
        if at_line_end:  # the end of the push line, but beside the marker: push again from the new side
            self.phase = "plan"
            self.push_direction = u = to_goal / dist
        offset = _basket_support(st["basket_mat"], u) + _finger_support(u)
        contact = basket[:2] - u * offset  # where the fingers touch the basket's back
        safe_z = BASKET_HEIGHT + 0.07
        if self.phase == "plan":
            self.gripper = 0.0
            start = np.array([*(contact - u * 0.025), s.push_height])
            up = self.mover.pos.copy()
            up[2] = max(up[2], safe_z)
            self.mover.go([(up, False), (np.array([*start[:2], safe_z]), False), (start, True)])
            self.phase = "approach"
        elif self.phase == "approach":
            if self.mover.arrived:
                self.phase = "pushing"
                self.pushing_started = True
        elif self.phase == "pushing":
            pinch = st["ee_pos"]
            normal = np.array([-u[1], u[0]])
            rel = pinch[:2] - basket[:2]
            behind = float(rel @ u) < -0.8 * BASKET_OUTER_HALF
            if not behind or abs(float(rel @ normal)) > 0.05 or pinch[2] > s.push_height + 0.03:
                self.phase = "plan"  # lost the basket (the arm was pushed?): approach again from above
                return
            # Walk the commanded point along the push line, never far ahead of the hand (bounded
            # force), slowing down near the end so the basket does not slide past the marker.
            cmd = self.mover.pos[:2]
            new = cmd + u * min(s.push_speed * DT, self.SLOWDOWN * float(to_goal @ u))
            lead = float((new - pinch[:2]) @ u)
            if lead > 0.03:
                new -= u * (lead - 0.03)
            self.mover.go([(np.array([*new, s.push_height]), True)])

    def _done(self, st: dict) -> None:
        self.gripper = 0.0
