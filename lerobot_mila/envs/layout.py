"""Random, non-overlapping placement of object, basket and marker within the arm's reach."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_mila.envs.objects import ObjectSpec
from lerobot_mila.envs.scene import BASKET_OUTER_HALF, MARKER_HALF

OBJECT_REGION = np.array([[0.32, -0.26], [0.60, 0.26]])
BASKET_REGION = np.array([[0.36, -0.22], [0.58, 0.22]])
MARKER_REGION = np.array([[0.34, -0.27], [0.64, 0.27]])
PUSH_DISTANCE = (0.11, 0.18)  # basket centre to marker centre
PUSHER_REGION = np.array([[0.27, -0.33], [0.68, 0.33]])  # where the hand must stand to push
PUSHER_CLEARANCE = 0.04  # from the basket wall to the pinch point at the start of a push
# The basket is pushed along the world x axis, away from the robot, within this many degrees.
# Why along x: the open fingers stand side by side along y, so a push along x meets the basket's
# wall with a 10 cm wide face and the basket slides straight; along y a single 2 cm finger meets
# it and the basket turns, which only a controller that watches the basket could correct (the
# expert does; a DMP planned from one glance cannot). Why away: to push towards the robot the
# hand stands beyond the basket, and the arm then covers the marker, which lies between basket
# and robot, at the very glance that plans the push. Measured with the expert's motion on the
# 46 held-out seeds that the arm-shadow rule below left alone: at that glance 0-50% of the marker
# was in view in all 16 pushes towards the robot, and all of it in all 30 away; every one of
# MiLa's 4 failed pushes on clean was towards the robot (session 11).
PUSH_CONE_DEG = 20.0
# Where the arm, in its start pose, hides the table from the top camera: the bounding box of its
# pixels in a 480 px render, cast onto the table (tests/envs/test_panda_env.py measures it again).
# The object is kept out of it (with OBJECT_SHADOW_MARGIN), because one glance at the start plans
# the reach: before this rule 3 of the 50 held-out evaluation seeds (1006, 1020, 1045) started
# with the object 48-100% hidden under the hand, and 25 of the first 300 training seeds more than
# 10%; the policies could only guess there. The basket and the marker are too big to hide.
ARM_SHADOW = np.array([[0.25, -0.14], [0.38, 0.10]])
OBJECT_SHADOW_MARGIN = 0.01
MAX_TRIES = 10_000


@dataclass(frozen=True)
class Layout:
    object_xy: np.ndarray
    basket_xy: np.ndarray
    marker_xy: np.ndarray

    @property
    def push_direction(self) -> np.ndarray:
        d = self.marker_xy - self.basket_xy
        return d / np.linalg.norm(d)


def _inside(point: np.ndarray, region: np.ndarray) -> bool:
    return bool(np.all(point >= region[0]) and np.all(point <= region[1]))


def in_arm_shadow(xy: np.ndarray, half_width: float) -> bool:
    """Whether an object of this half-width at `xy` would be partly hidden by the arm at its start."""
    reach = half_width + OBJECT_SHADOW_MARGIN
    return bool(np.all(xy + reach > ARM_SHADOW[0]) and np.all(xy - reach < ARM_SHADOW[1]))


def sample_layout(rng: np.random.Generator, obj: ObjectSpec) -> Layout:
    """Rejection sampling with the episode's generator: the same seed gives the same layout."""
    for _ in range(MAX_TRIES):
        basket = rng.uniform(BASKET_REGION[0], BASKET_REGION[1])
        # A push towards the robot is drawn and then refused, rather than never drawn, so that
        # every other layout stays the one the same seed gave before the rule (session 11).
        towards_robot = rng.random() < 0.5
        angle = np.deg2rad(rng.uniform(-PUSH_CONE_DEG, PUSH_CONE_DEG))
        direction = np.array([np.cos(angle), np.sin(angle)])
        marker = basket + rng.uniform(*PUSH_DISTANCE) * direction
        pusher = basket - direction * (BASKET_OUTER_HALF * np.sqrt(2) + PUSHER_CLEARANCE)
        obj_xy = rng.uniform(OBJECT_REGION[0], OBJECT_REGION[1])
        if towards_robot:
            continue
        if not (_inside(marker, MARKER_REGION) and _inside(pusher, PUSHER_REGION)):
            continue
        # The object must not touch the basket, and there must be room for the open gripper.
        if np.max(np.abs(obj_xy - basket)) < BASKET_OUTER_HALF + obj.half_width + 0.06:
            continue
        # Keep the object off the marker and out of the basket's push path, so each is seen apart.
        if np.linalg.norm(obj_xy - marker) < MARKER_HALF + obj.half_width + 0.03:
            continue
        if np.linalg.norm(obj_xy - pusher) < 0.06:
            continue
        if in_arm_shadow(obj_xy, obj.half_width):
            continue
        return Layout(object_xy=obj_xy, basket_xy=basket, marker_xy=marker)
    raise RuntimeError("could not place object, basket and marker without overlap; the regions are too small")
