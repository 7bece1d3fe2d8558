"""Task logic of reach-grasp, place-in-basket, push-basket-onto-marker, read from the simulator.

Definitions (also in the README):
- grasped: the object touches a pad of each finger while the gripper command is closed (> 0.5).
- in_basket: the object rests inside the basket: its centre within the inner walls (2 mm
  margin) and below the rim, not touching the table, not grasped, speed below 5 cm/s.
- basket_on_marker: the basket rests (below 1 cm/s) with its centre within MARKER_TOLERANCE
  (3 cm) of the marker's centre in the table plane (the 12 cm marker is then under the basket's
  middle). At rest, because a basket still sliding past the marker is not on it, and because a
  demonstration then ends where the push did, not the moment the basket crossed the 3 cm line.
- success: in_basket, released (gripper command open, no pad contact) and basket_on_marker.
- misplaced: once the object has been grasped and lifted (1 cm), and before it first lands on the basket's floor,
  it touched a basket wall or rim, or it touched the table (it landed outside).
- stage: 0 reach/grasp (until the grasped object is lifted), 1 place (the object is carried,
  or falling after release), 2 push (the object has landed inside the basket), 3 done (success).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_mila.envs.scene import BASKET_FLOOR, BASKET_HEIGHT, BASKET_INNER_HALF, SceneIds

MARKER_TOLERANCE = 0.03
REST_SPEED = 0.05
BASKET_REST_SPEED = 0.01
LIFTED = 0.01  # the object's centre this far above its resting height counts as lifted
STAGES = ("reach", "place", "push", "done")


@dataclass
class TaskState:
    grasped: bool = False
    in_basket: bool = False
    basket_on_marker: bool = False
    released: bool = True
    misplaced: bool = False
    stage: int = 0
    success: bool = False
    # memory across steps
    carried: bool = False  # grasped since the object last lay on the table
    was_grasped: bool = False
    rested_in_basket: bool = False
    landed_in_basket: bool = False  # touched the basket's floor since it was last grasped


def _contacts_with(data: mujoco.MjData, geom: int) -> set[int]:
    pairs = data.contact.geom[: data.ncon]
    if len(pairs) == 0:
        return set()
    mask_a = pairs[:, 0] == geom
    mask_b = pairs[:, 1] == geom
    return set(pairs[mask_a, 1].tolist()) | set(pairs[mask_b, 0].tolist())


def basket_local(data: mujoco.MjData, ids: SceneIds, point: np.ndarray) -> np.ndarray:
    rot = data.xmat[ids.basket_body].reshape(3, 3)
    return rot.T @ (point - data.xpos[ids.basket_body])


def update_task_state(
    state: TaskState,
    data: mujoco.MjData,
    ids: SceneIds,
    object_geom: int,
    gripper_command: float,
    marker_xy: np.ndarray,
    rest_height: float,
) -> TaskState:
    touching = _contacts_with(data, object_geom)
    obj_height_above_rest = float(data.xpos[ids.object_body][2]) - rest_height
    left = any(g in touching for g in ids.left_pad_geoms)
    right = any(g in touching for g in ids.right_pad_geoms)
    closed = gripper_command > 0.5
    state.grasped = left and right and closed
    state.released = not closed and not (left or right)
    on_table = ids.table_geom in touching
    hit_wall = any(g in touching for g in ids.basket_wall_geoms)

    obj_pos = data.xpos[ids.object_body]
    local = basket_local(data, ids, obj_pos)
    speed = float(np.linalg.norm(data.qvel[ids.object_qvel : ids.object_qvel + 3]))
    inside = (
        abs(local[0]) < BASKET_INNER_HALF - 0.002
        and abs(local[1]) < BASKET_INNER_HALF - 0.002
        and BASKET_FLOOR * 0.5 < local[2] < BASKET_HEIGHT
    )
    state.in_basket = inside and not on_table and not state.grasped and speed < REST_SPEED

    lifted = obj_height_above_rest > LIFTED
    if state.grasped and lifted:  # from here on, where it lands counts
        state.was_grasped = True
        state.carried = True
        state.landed_in_basket = False
    if on_table and not inside:
        state.carried = False
    if ids.basket_floor_geom in touching:
        state.landed_in_basket = True
    # A sphere that rolls against a wall after landing on the floor was placed properly; one
    # that hits a wall or the rim on its way in, or lands on the table, was not.
    if state.was_grasped and not state.rested_in_basket and not state.landed_in_basket and (hit_wall or on_table):
        state.misplaced = True
    if state.in_basket:
        state.rested_in_basket = True

    basket_xy = data.xpos[ids.basket_body][:2]
    basket_speed = float(np.linalg.norm(data.qvel[ids.basket_qvel : ids.basket_qvel + 3]))
    state.basket_on_marker = bool(np.linalg.norm(basket_xy - marker_xy) <= MARKER_TOLERANCE
                                  and basket_speed < BASKET_REST_SPEED)
    state.success = state.in_basket and state.released and state.basket_on_marker

    if state.success:
        state.stage = 3
    elif inside and not state.grasped and (state.landed_in_basket or state.rested_in_basket):
        state.stage = 2
    elif state.carried:
        state.stage = 1
    else:
        state.stage = 0
    return state
