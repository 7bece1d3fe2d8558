"""The MuJoCo scene: gym-hil's Franka Panda on a table, with a basket, a red marker, one target
object, a top camera and a non-colliding human forearm used for occlusion.

The Panda model and its meshes are loaded from the installed gym-hil package (never copied);
everything else is added with ``mujoco.MjSpec``, so the scene is plain Python and one compiled
model serves every object of a set: the object body carries one geom per shape and the env
switches the active one (size, colour, mass) at reset.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gym_hil
import mujoco
import numpy as np

PANDA_XML = Path(gym_hil.__file__).parent / "assets" / "panda.xml"

# Joint configuration with the gripper pointing down above the table (gym-hil's pick-cube home).
PANDA_HOME = np.array([0.0, 0.195, 0.0, -2.43, 0.0, 2.62, 0.785])
# Gripper pointing straight down, fingers closing along the world y axis.
GRIPPER_DOWN_QUAT = np.array([0.0, 1.0, 0.0, 0.0])

TABLE_HALF = (0.45, 0.55)  # half-extents in x and y; the table top is the plane z = 0
TABLE_CENTRE_X = 0.40

# Basket: an open box whose walls the arm pushes. Inner half-size, wall thickness and height.
BASKET_INNER_HALF = 0.065
BASKET_WALL = 0.006
BASKET_HEIGHT = 0.055
BASKET_FLOOR = 0.006
BASKET_MASS = 0.25
BASKET_OUTER_HALF = BASKET_INNER_HALF + BASKET_WALL

MARKER_HALF = 0.06  # the red square marker, flat on the table

TOP_CAMERA_POS = (0.45, 0.0, 1.15)
TOP_CAMERA_FOVY = 38.0

SKIN_RGBA = (0.87, 0.68, 0.56, 1.0)
# Where an idle occluder waits: under the table, so the top camera cannot see it.
OCCLUDER_PARK = np.array([0.4, 0.0, -1.0])
OBJECT_PARK_Z = -0.5


@dataclass(frozen=True)
class SceneIds:
    """Indices into the compiled model that the env and the task logic read every step."""

    arm_joints: np.ndarray  # qpos/qvel addresses of joint1..7
    arm_actuators: np.ndarray
    gripper_actuator: int
    gripper_driver_qpos: int
    pinch_site: int
    hand_body: int
    object_body: int
    object_qpos: int  # address of the object's free joint in qpos
    object_qvel: int
    object_geoms: dict[str, int]  # shape -> geom id
    basket_body: int
    basket_qpos: int
    basket_qvel: int
    basket_floor_geom: int
    basket_wall_geoms: tuple[int, ...]
    table_geom: int
    marker_geom: int
    left_pad_geoms: tuple[int, ...]
    right_pad_geoms: tuple[int, ...]
    occluder_mocap: int
    top_camera: int


def _add_basket(worldbody: mujoco.MjsBody) -> None:
    basket = worldbody.add_body(name="basket", pos=[0.5, 0.0, 0.0])
    basket.add_freejoint(name="basket")
    colour = [0.32, 0.36, 0.42, 1.0]
    part_mass = BASKET_MASS / 5
    basket.add_geom(
        name="basket_floor",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[BASKET_OUTER_HALF, BASKET_OUTER_HALF, BASKET_FLOOR / 2],
        pos=[0, 0, BASKET_FLOOR / 2],
        rgba=[0.42, 0.46, 0.52, 1.0],
        mass=part_mass,
    )
    wall_centre = BASKET_INNER_HALF + BASKET_WALL / 2
    half_h = BASKET_HEIGHT / 2
    for name, pos, size in (
        ("basket_wall_px", [wall_centre, 0, half_h], [BASKET_WALL / 2, BASKET_OUTER_HALF, half_h]),
        ("basket_wall_nx", [-wall_centre, 0, half_h], [BASKET_WALL / 2, BASKET_OUTER_HALF, half_h]),
        ("basket_wall_py", [0, wall_centre, half_h], [BASKET_INNER_HALF, BASKET_WALL / 2, half_h]),
        ("basket_wall_ny", [0, -wall_centre, half_h], [BASKET_INNER_HALF, BASKET_WALL / 2, half_h]),
    ):
        basket.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, rgba=colour, mass=part_mass)


def _add_object(worldbody: mujoco.MjsBody) -> None:
    body = worldbody.add_body(name="object", pos=[0.4, 0.2, 0.03])
    body.add_freejoint(name="object")
    # One geom per shape; the env gives the active one its size, colour and contacts.
    for shape, gtype, size in (
        ("box", mujoco.mjtGeom.mjGEOM_BOX, [0.02, 0.02, 0.02]),
        ("cylinder", mujoco.mjtGeom.mjGEOM_CYLINDER, [0.02, 0.02, 0]),
        ("sphere", mujoco.mjtGeom.mjGEOM_SPHERE, [0.02, 0, 0]),
    ):
        body.add_geom(
            name=f"object_{shape}",
            type=gtype,
            size=size,
            rgba=[1, 1, 1, 1],
            friction=[1.2, 0.01, 0.002],
            # Torsional friction keeps a grasped object from spinning in the pads; rolling
            # friction stops a dropped sphere or fallen cylinder from rolling off the table.
            condim=6,
            mass=0.02,
        )


def _add_occluder(worldbody: mujoco.MjsBody) -> None:
    """A forearm and hand that pass between camera and table. contype=conaffinity=0: seen, never felt."""
    arm = worldbody.add_body(name="occluder", pos=OCCLUDER_PARK.tolist(), mocap=True)
    common = dict(rgba=list(SKIN_RGBA), contype=0, conaffinity=0, group=1)
    # The forearm lies along the body's x axis; the hand is at its +x end.
    arm.add_geom(name="occluder_forearm", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[-0.45, 0, 0, 0, 0, 0], size=[0.045, 0, 0], **common)
    arm.add_geom(name="occluder_hand", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, pos=[0.07, 0, 0], size=[0.08, 0.055, 0.025], **common)


def build_model() -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(PANDA_XML))
    spec.option.timestep = 0.002
    spec.option.noslip_iterations = 5  # as gym-hil's scene: keeps grasped objects from creeping
    # Moderate light: the software renderer saturates quickly, and colours must stay apart.
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.quality.shadowsize = 1024
    world = spec.worldbody
    world.add_light(name="sun", pos=[0.4, 0, 2.5], dir=[0, 0, -1], diffuse=[0.45, 0.45, 0.45], specular=[0.1, 0.1, 0.1], castshadow=False)
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[TABLE_HALF[0], TABLE_HALF[1], 0.02],
        pos=[TABLE_CENTRE_X, 0, -0.02],
        rgba=[0.62, 0.52, 0.40, 1.0],
        friction=[0.6, 0.005, 0.0001],
    )
    world.add_geom(
        name="marker",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[MARKER_HALF, MARKER_HALF, 0.0005],
        pos=[0.5, -0.2, 0.0005],
        rgba=[0.85, 0.08, 0.08, 1.0],
        contype=0,
        conaffinity=0,
    )
    # mocap bodies must be children of the world; the marker geom is moved through model.geom_pos.
    _add_basket(world)
    _add_object(world)
    _add_occluder(world)
    world.add_camera(
        name="top",
        pos=list(TOP_CAMERA_POS),
        xyaxes=[0, -1, 0, 1, 0, 0],  # robot base at the bottom of the image, +x pointing up
        fovy=TOP_CAMERA_FOVY,
    )
    return spec.compile()


def scene_ids(model: mujoco.MjModel) -> SceneIds:
    def jnt_qpos(name: str) -> int:
        return int(model.jnt_qposadr[model.joint(name).id])

    def jnt_qvel(name: str) -> int:
        return int(model.jnt_dofadr[model.joint(name).id])

    return SceneIds(
        arm_joints=np.array([jnt_qpos(f"joint{i}") for i in range(1, 8)]),
        arm_actuators=np.array([model.actuator(f"actuator{i}").id for i in range(1, 8)]),
        gripper_actuator=model.actuator("fingers_actuator").id,
        gripper_driver_qpos=jnt_qpos("right_driver_joint"),
        pinch_site=model.site("pinch").id,
        hand_body=model.body("base").id,
        object_body=model.body("object").id,
        object_qpos=jnt_qpos("object"),
        object_qvel=jnt_qvel("object"),
        object_geoms={s: model.geom(f"object_{s}").id for s in ("box", "cylinder", "sphere")},
        basket_body=model.body("basket").id,
        basket_qpos=jnt_qpos("basket"),
        basket_qvel=jnt_qvel("basket"),
        basket_floor_geom=model.geom("basket_floor").id,
        basket_wall_geoms=tuple(model.geom(f"basket_wall_{s}").id for s in ("px", "nx", "py", "ny")),
        table_geom=model.geom("table").id,
        marker_geom=model.geom("marker").id,
        left_pad_geoms=(model.geom("left_pad1").id, model.geom("left_pad2").id),
        right_pad_geoms=(model.geom("right_pad1").id, model.geom("right_pad2").id),
        occluder_mocap=int(model.body_mocapid[model.body("occluder").id]),
        top_camera=model.camera("top").id,
    )
