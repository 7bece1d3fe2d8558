"""The gymnasium environment of the benchmark: a Franka Panda reaches and grasps an object, places
it in a basket and pushes the basket onto a red marker, seen by a top camera.

Action (4,): absolute end-effector target x, y, z in metres in the robot base frame (the pinch
point between the fingers), then the gripper command in [0, 1] (0 open, 1 closed). Targets are
clipped to WORKSPACE; the gripper always points down. gym-hil's operational-space controller
tracks the target at the physics rate (2 ms), the env acts at 10 Hz.

Observation: ``pixels = {"top": HxWx3 uint8}`` and ``agent_pos`` (11,) float32 ordered as
AGENT_POS_NAMES: the 7 arm joint positions (rad), the gripper closure in [0, 1] (0 open,
1 closed, measured on the finger driver joint, same convention as the command), and the
end-effector position x, y, z (m). With ``privileged=True`` (``--env.privileged=true``) also
``subtask_index`` and ``goal_images``, the signals the paper gave its baselines (envs/privileged.py;
MiLa never asks for them). With ``episode_log=<file.jsonl>`` each finished episode appends a
line of what lerobot-eval does not keep (envs/episode_log.py).
"""

from __future__ import annotations

import atexit
import weakref
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gym_hil.controllers.opspace import opspace
from gymnasium import spaces

from lerobot_mila.envs.disturbances import (
    OcclusionConfig,
    OcclusionSchedule,
    PerturbationConfig,
    PerturbationSchedule,
)
from lerobot_mila.envs.episode_log import EpisodeLog
from lerobot_mila.envs.layout import Layout, sample_layout
from lerobot_mila.envs.objects import ObjectSpec, load_object_set
from lerobot_mila.envs.privileged import SubtaskGoals
from lerobot_mila.envs.scene import (
    GRIPPER_DOWN_QUAT,
    OBJECT_PARK_Z,
    OCCLUDER_PARK,
    PANDA_HOME,
    build_model,
    scene_ids,
)
from lerobot_mila.envs.task import TaskState, update_task_state

VARIANTS = ("clean", "occlusion", "perturbation", "occlusion_perturbation")
WORKSPACE = np.array([[0.20, -0.36, 0.012], [0.72, 0.36, 0.45]])  # min and max of the target xyz
START_EE = np.array([0.36, 0.0, 0.26])  # where every episode starts, gripper open
AGENT_POS_NAMES = [f"joint{i}" for i in range(1, 8)] + ["gripper", "ee_x", "ee_y", "ee_z"]
GRIPPER_DRIVER_CLOSED = 0.8  # radians of the 2F-85 driver joint when fully closed
MAX_GRIPPER_CTRL = 255.0
CONTROL_HZ = 10
PHYSICS_DT = 0.002
MIN_IMAGE_SIZE, MAX_IMAGE_SIZE = 32, 1024


class MilaPandaEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(
        self,
        task: str = "clean",
        object_set: str = "train",
        image_height: int = 128,
        image_width: int = 128,
        render_mode: str = "rgb_array",
        episode_length: int = 300,
        occlusion: OcclusionConfig | dict | None = None,
        perturbation: PerturbationConfig | dict | None = None,
        msaa_samples: int = 0,
        privileged: bool = False,
        episode_log: str | None = None,
    ):
        if task not in VARIANTS:
            raise ValueError(f"unknown task variant {task!r}: choose one of {VARIANTS}")
        for name, size in (("image_height", image_height), ("image_width", image_width)):
            if not isinstance(size, (int, np.integer)) or not MIN_IMAGE_SIZE <= size <= MAX_IMAGE_SIZE:
                raise ValueError(f"{name}={size!r} is not supported: use an integer in [{MIN_IMAGE_SIZE}, {MAX_IMAGE_SIZE}]")
        if render_mode != "rgb_array":
            raise ValueError(f"render_mode {render_mode!r} is not supported: only 'rgb_array'")
        self.variant = task
        self.objects: list[ObjectSpec] = load_object_set(object_set)
        self.object_set = str(object_set)
        self.render_mode = render_mode
        self.episode_length = int(episode_length)
        self.occlusion_config = OcclusionConfig(**occlusion) if isinstance(occlusion, dict) else occlusion or OcclusionConfig()
        self.perturbation_config = (
            PerturbationConfig(**perturbation) if isinstance(perturbation, dict) else perturbation or PerturbationConfig()
        )
        self.occluded = "occlusion" in task
        self.perturbed = "perturbation" in task
        self.privileged = bool(privileged)
        self._episode_log = EpisodeLog(episode_log, 1.0 / CONTROL_HZ) if episode_log else None
        self.render_each_step = True
        """False: step() leaves the camera alone and render() draws on demand (the privileged
        twin keeps only a few frames of its episode)."""

        self.model = build_model()
        self.model.vis.global_.offwidth = max(image_width, 640)
        self.model.vis.global_.offheight = max(image_height, 480)
        self.model.vis.quality.offsamples = msaa_samples
        self.data = mujoco.MjData(self.model)
        self.ids = scene_ids(self.model)
        self._n_substeps = int(round(1.0 / CONTROL_HZ / PHYSICS_DT))
        self._renderer = mujoco.Renderer(self.model, height=image_height, width=image_width)
        self._finalizer = weakref.finalize(self, self._renderer.close)
        _close_at_exit(self._renderer)
        # Shadows and reflections cost most of the render time on a software renderer and add
        # little for a policy at 128 px.
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._start_qpos = self._settle_start_pose()

        observations = {
            "pixels": spaces.Dict({"top": spaces.Box(0, 255, (image_height, image_width, 3), dtype=np.uint8)}),
            "agent_pos": spaces.Box(-np.inf, np.inf, (len(AGENT_POS_NAMES),), dtype=np.float32),
        }
        self._subtask_goals: SubtaskGoals | None = None
        if self.privileged:
            self._subtask_goals = SubtaskGoals(image_height, image_width)
            observations.update(self._subtask_goals.observation_space)
        self.observation_space = spaces.Dict(observations)
        self.action_space = spaces.Box(
            low=np.array([*WORKSPACE[0], 0.0], dtype=np.float32),
            high=np.array([*WORKSPACE[1], 1.0], dtype=np.float32),
            dtype=np.float32,
        )
        self.object: ObjectSpec = self.objects[0]
        self.task_description = self.object.task_description
        self.layout: Layout | None = None
        self.episode_seed: int | None = None
        self._frame: np.ndarray | None = None

    # ----------------------------------------------------------------------------- setup
    def _settle_start_pose(self) -> np.ndarray:
        """Joint positions with the end-effector at START_EE, found once by running the
        controller from gym-hil's home, so that every reset is a plain state assignment."""
        mujoco.mj_resetData(self.model, self.data)
        self._park_movables()
        self.data.qpos[self.ids.arm_joints] = PANDA_HOME
        mujoco.mj_forward(self.model, self.data)
        for _ in range(1500):
            self._control_substep(START_EE)
        return self.data.qpos[self.ids.arm_joints].copy()

    def _park_movables(self) -> None:
        # Object and basket out of the arm's way while the start pose is found.
        self.data.qpos[self.ids.object_qpos : self.ids.object_qpos + 3] = [1.5, 1.5, OBJECT_PARK_Z]
        self.data.qpos[self.ids.basket_qpos : self.ids.basket_qpos + 3] = [1.5, -1.5, OBJECT_PARK_Z]
        self.data.mocap_pos[self.ids.occluder_mocap] = OCCLUDER_PARK

    def _apply_object(self, obj: ObjectSpec) -> None:
        m, ids = self.model, self.ids
        for shape, gid in ids.object_geoms.items():
            active = shape == obj.shape
            m.geom_contype[gid] = m.geom_conaffinity[gid] = 1 if active else 0
            m.geom_rgba[gid] = [*obj.rgb, 1.0] if active else [0, 0, 0, 0]
            if active:
                size = list(obj.size) + [0.0] * (3 - len(obj.size))
                m.geom_size[gid] = size
                # Collision culling reads the bounding sphere and box, compiled for the old size.
                if obj.shape == "box":
                    half = obj.size
                elif obj.shape == "cylinder":
                    half = (obj.size[0], obj.size[0], obj.size[1])
                else:
                    half = obj.size * 3
                m.geom_aabb[gid] = [0.0, 0.0, 0.0, *half]
                m.geom_rbound[gid] = float(np.linalg.norm(half))
        body = ids.object_body
        m.body_mass[body] = obj.mass
        m.body_inertia[body] = _solid_inertia(obj)
        m.body_ipos[body] = 0.0
        mujoco.mj_setConst(m, self.data)

    # ----------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """options: "object" (a name of the object set) fixes the object; "episode_seed" (the
        `episode_seed` of an earlier reset) replays that episode's scene, e.g. on a copy of the env."""
        super().reset(seed=seed)
        options = options or {}
        # One episode seed feeds separate generators for layout, occlusion and pushes, so that
        # the same seed gives the same scene in every variant.
        episode_seed = int(self.np_random.integers(2**63 - 1))
        if options.get("episode_seed") is not None:
            episode_seed = int(options["episode_seed"])
        self.episode_seed = episode_seed
        layout_rng, occlusion_rng, push_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(episode_seed).spawn(3))
        if "object" in options:
            names = [o.name for o in self.objects]
            if options["object"] not in names:
                raise ValueError(f"object {options['object']!r} is not in the object set {self.object_set!r}: {names}")
            self.object = self.objects[names.index(options["object"])]
            layout_rng.integers(len(self.objects))  # keep the layout draw independent of the choice
        else:
            self.object = self.objects[int(layout_rng.integers(len(self.objects)))]
        self.task_description = self.object.task_description
        self.layout = sample_layout(layout_rng, self.object)

        m, d, ids = self.model, self.data, self.ids
        self._apply_object(self.object)
        mujoco.mj_resetData(m, d)
        d.qpos[ids.arm_joints] = self._start_qpos
        d.qpos[ids.object_qpos : ids.object_qpos + 7] = [*self.layout.object_xy, self.object.half_height + 1e-4, 1, 0, 0, 0]
        d.qpos[ids.basket_qpos : ids.basket_qpos + 7] = [*self.layout.basket_xy, 1e-4, 1, 0, 0, 0]
        m.geom_pos[ids.marker_geom][:2] = self.layout.marker_xy
        d.mocap_pos[ids.occluder_mocap] = OCCLUDER_PARK
        self._target = START_EE.copy()
        self._gripper_cmd = 0.0
        mujoco.mj_forward(m, d)

        horizon = self.episode_length / CONTROL_HZ
        self._occlusion = OcclusionSchedule(self.occlusion_config, occlusion_rng, horizon) if self.occluded else None
        self._pushes = PerturbationSchedule(self.perturbation_config, push_rng, horizon) if self.perturbed else None
        self._state = TaskState()
        self._steps = 0
        self._failure = ""
        self._update_task()
        self._frame = self._render_top()
        if self._subtask_goals is not None:
            self._subtask_goals.demonstrate(self)
        if self._episode_log is not None:
            self._episode_log.begin(seed, self.object.name, self.ee_pos)
        return self._observation(), self._info()

    def step(self, action):
        action = self._check_action(action)
        self._target = np.clip(action[:3].astype(np.float64), WORKSPACE[0], WORKSPACE[1])
        self._gripper_cmd = float(np.clip(action[3], 0.0, 1.0))
        self.data.ctrl[self.ids.gripper_actuator] = self._gripper_cmd * MAX_GRIPPER_CTRL
        # MuJoCo resets the state by itself when the physics blows up, and counts a warning;
        # either that count or a non-finite state means the episode's physics is lost. Checked
        # once per control step: the few substeps after a reset change nothing of that.
        warnings_before = self._instability_warnings()
        for _ in range(self._n_substeps):
            self._apply_push()
            self._control_substep(self._target)
        unstable = self._instability_warnings() > warnings_before or not np.isfinite(self.data.qpos).all()
        self._steps += 1
        if unstable:
            # Keep the evaluation loop alive: end this episode as a failure with the reason.
            self._failure = f"simulation became unstable (non-finite state) at step {self._steps}"
            self._state.success = False
            info = self._info()
            if self._episode_log is not None:
                self._episode_log.step(self._last_obs["agent_pos"][8:11], info)  # the state is lost; its last record
            return self._last_obs, 0.0, True, False, info
        self._update_task()
        self._frame = self._render_top() if self.render_each_step else None
        obs = self._observation()
        success = self._state.success
        info = self._info()
        if self._episode_log is not None:
            self._episode_log.step(self.ee_pos, info)
        return obs, float(success), success, False, info

    def render(self) -> np.ndarray:
        """The top camera frame of the current step, the one the policy sees."""
        if self._frame is None:
            self._frame = self._render_top()
        return self._frame

    def close(self) -> None:
        if getattr(self, "_episode_log", None) is not None:
            self._episode_log.end()
        if getattr(self, "_subtask_goals", None) is not None:
            self._subtask_goals.close()
        if getattr(self, "_finalizer", None) is not None:
            self._finalizer()

    # ----------------------------------------------------------------------------- internals
    def _instability_warnings(self) -> int:
        w = self.data.warning
        return sum(int(w[k].number) for k in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC))

    def _check_action(self, action) -> np.ndarray:
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != (4,):
            raise ValueError(
                f"action must have shape (4,) = (x, y, z, gripper), got shape {arr.shape}; "
                "a batch of actions goes to a vector env, not to one env"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"action contains NaN or infinity: {arr.tolist()}; the policy produced an invalid target")
        return arr

    def _control_substep(self, target: np.ndarray) -> None:
        ids = self.ids
        tau = opspace(
            model=self.model,
            data=self.data,
            site_id=ids.pinch_site,
            dof_ids=ids.arm_joints,
            pos=target,
            ori=GRIPPER_DOWN_QUAT,
            joint=PANDA_HOME,
            gravity_comp=True,
        )
        self.data.ctrl[ids.arm_actuators] = tau
        mujoco.mj_step(self.model, self.data)

    def _apply_push(self) -> None:
        if self._pushes is None:
            return
        t = self.data.time
        force = self._pushes.force(t, self.ee_pos, active_task=self._state.stage < 3)
        self.data.xfrc_applied[self.ids.hand_body, :3] = 0.0 if force is None else force

    def _place_occluder(self) -> bool:
        """Move the forearm for this frame; True if it moved."""
        ids, d = self.ids, self.data
        pose = None
        push = self._pushes.active_push(d.time) if self._pushes is not None else None
        if self.occluded and push is not None:
            # The arm that pushes is seen: the hand rests on the robot's hand from the push side.
            yaw = float(np.arctan2(push.direction[1], push.direction[0]))
            pose = (self.ee_pos - 0.11 * push.direction + np.array([0, 0, 0.06]), yaw)
        elif self._occlusion is not None:
            pose = self._occlusion.pose(d.time)
        before = d.mocap_pos[ids.occluder_mocap].copy()
        if pose is None:
            d.mocap_pos[ids.occluder_mocap] = OCCLUDER_PARK
        else:
            pos, yaw = pose
            d.mocap_pos[ids.occluder_mocap] = pos
            d.mocap_quat[ids.occluder_mocap] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        return not np.array_equal(before, d.mocap_pos[ids.occluder_mocap]) or pose is not None

    def _render_top(self) -> np.ndarray:
        if self._place_occluder():
            mujoco.mj_kinematics(self.model, self.data)  # mocap moves are seen only after kinematics
        self._renderer.update_scene(self.data, camera=self.ids.top_camera)
        return self._renderer.render().copy()

    def _update_task(self) -> None:
        geom = self.ids.object_geoms[self.object.shape]
        update_task_state(
            self._state, self.data, self.ids, geom, self._gripper_cmd, self.layout.marker_xy, self.object.half_height
        )

    @property
    def task(self) -> str:
        """LeRobot looks for both `task` and `task_description`; they are the same string."""
        return self.task_description

    @property
    def occluder_visible(self) -> bool:
        """True while the forearm is out of its hiding place (over or near the workspace)."""
        return bool(self.data.mocap_pos[self.ids.occluder_mocap][2] > 0.0)

    @property
    def ee_pos(self) -> np.ndarray:
        return self.data.site_xpos[self.ids.pinch_site].copy()

    def _agent_pos(self) -> np.ndarray:
        d, ids = self.data, self.ids
        closure = np.clip(d.qpos[ids.gripper_driver_qpos] / GRIPPER_DRIVER_CLOSED, 0.0, 1.0)
        return np.concatenate([d.qpos[ids.arm_joints], [closure], self.ee_pos]).astype(np.float32)

    def _observation(self) -> dict:
        obs = {"pixels": {"top": self._frame}, "agent_pos": self._agent_pos()}
        if self._subtask_goals is not None:
            obs.update(self._subtask_goals.observation(self._state.stage))
        self._last_obs = obs
        return obs

    def _info(self) -> dict:
        s = self._state
        return {
            "is_success": bool(s.success),
            "stage": int(s.stage),
            "grasped": bool(s.grasped),
            "in_basket": bool(s.in_basket),
            "basket_on_marker": bool(s.basket_on_marker),
            "misplaced": bool(s.misplaced),
            "object": self.object.name,
            "failure_reason": self._failure,
        }

    # ----------------------------------------------------------------------------- privileged
    def privileged_state(self) -> dict[str, np.ndarray | float | bool]:
        """Simulator state for the scripted demonstrator (never part of the observation)."""
        d, ids = self.data, self.ids
        return {
            "time": float(d.time),
            "ee_pos": self.ee_pos,
            "ee_vel": _site_linvel(self.model, d, ids.pinch_site),
            "target": self._target.copy(),
            "object_pos": d.xpos[ids.object_body].copy(),
            "object": self.object,
            "basket_pos": d.xpos[ids.basket_body].copy(),
            "basket_mat": d.xmat[ids.basket_body].reshape(3, 3).copy(),
            "marker_xy": self.layout.marker_xy.copy(),
            "gripper_closure": float(self._agent_pos()[7]),
            "grasped": self._state.grasped,
            "in_basket": self._state.in_basket,
            "stage": self._state.stage,
            "success": self._state.success,
        }


_LIVE_RENDERERS: "weakref.WeakSet[mujoco.Renderer]" = weakref.WeakSet()
_EXIT_HOOK_REGISTERED = False


def _close_at_exit(renderer: mujoco.Renderer) -> None:
    """Free GL contexts at exit before MuJoCo terminates the EGL display (its own exit hook,
    registered when the first context is made; hooks run last-registered first), instead of
    in late __del__ calls that fail noisily on a display that is gone."""
    global _EXIT_HOOK_REGISTERED
    _LIVE_RENDERERS.add(renderer)
    if not _EXIT_HOOK_REGISTERED:
        atexit.register(lambda: [r.close() for r in list(_LIVE_RENDERERS)])
        _EXIT_HOOK_REGISTERED = True


def _site_linvel(model: mujoco.MjModel, data: mujoco.MjData, site: int) -> np.ndarray:
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
    return vel[3:]


def _solid_inertia(obj: ObjectSpec) -> np.ndarray:
    m = obj.mass
    if obj.shape == "box":
        x, y, z = (2 * s for s in obj.size)
        return m / 12 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
    if obj.shape == "cylinder":
        r, h = obj.size[0], 2 * obj.size[1]
        side = m * (3 * r * r + h * h) / 12
        return np.array([side, side, m * r * r / 2])
    r = obj.size[0]
    return np.full(3, 2 / 5 * m * r * r)
