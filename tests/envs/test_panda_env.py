"""The Panda benchmark env: gym protocol, determinism, the expert, disturbances, LeRobot, bad input."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_mila.data.collection.segments import clean_skill_runs
from lerobot_mila.data.rollout import run_expert_episode
from lerobot_mila.envs import VARIANTS, WORKSPACE, MilaPandaEnv, MilaPandaEnvConfig, gym_id_for
from lerobot_mila.envs.disturbances import OcclusionPass, Push, _coverage_height
from lerobot_mila.envs.layout import ARM_SHADOW, OBJECT_REGION, PUSH_CONE_DEG, PUSH_DISTANCE, sample_layout
from lerobot_mila.envs.objects import ObjectSetError, load_object_set
from lerobot_mila.envs.scene import TOP_CAMERA_FOVY, TOP_CAMERA_POS

SMALL = dict(image_height=64, image_width=64)


@pytest.fixture(scope="module")
def clean_env():
    env = MilaPandaEnv(task="clean", **SMALL)
    yield env
    env.close()


def test_gymnasium_env_checker_passes():
    env = gym.make(gym_id_for("occlusion_perturbation"), **SMALL)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_observation_layout(clean_env):
    obs, info = clean_env.reset(seed=3)
    assert obs["pixels"]["top"].shape == (64, 64, 3) and obs["pixels"]["top"].dtype == np.uint8
    assert obs["agent_pos"].shape == (11,) and obs["agent_pos"].dtype == np.float32
    # the end-effector part of agent_pos is the pinch point the action targets
    np.testing.assert_allclose(obs["agent_pos"][8:], clean_env.ee_pos, atol=1e-6)
    assert obs["agent_pos"][7] < 0.05  # starts with the gripper open
    assert set(info) >= {"is_success", "stage", "grasped", "in_basket", "basket_on_marker", "misplaced"}
    assert clean_env.object.name in clean_env.task_description
    assert np.array_equal(clean_env.render(), obs["pixels"]["top"])


def test_same_seed_gives_the_same_episode_bit_for_bit():
    runs = []
    for _ in range(2):
        env = MilaPandaEnv(task="occlusion_perturbation", **SMALL)
        obs, _ = env.reset(seed=11)
        frames, states = [obs["pixels"]["top"]], [obs["agent_pos"]]
        for t in range(25):
            obs, *_ = env.step(np.array([0.45, 0.05 * np.sin(t / 4), 0.15, t > 12], dtype=np.float32))
            frames.append(obs["pixels"]["top"])
            states.append(obs["agent_pos"])
        runs.append((np.stack(frames), np.stack(states), env.data.qpos.copy()))
        env.close()
    for a, b in zip(runs[0], runs[1]):
        assert np.array_equal(a, b)
    other = MilaPandaEnv(task="occlusion_perturbation", **SMALL)
    obs, _ = other.reset(seed=12)
    assert not np.array_equal(obs["pixels"]["top"], runs[0][0][0])
    other.close()


def test_layout_is_shared_across_variants_for_a_seed():
    layouts = []
    for variant in ("clean", "perturbation"):
        env = MilaPandaEnv(task=variant, **SMALL)
        env.reset(seed=5)
        layouts.append((env.object.name, env.layout.object_xy, env.layout.basket_xy, env.layout.marker_xy))
        env.close()
    assert layouts[0][0] == layouts[1][0]
    for a, b in zip(layouts[0][1:], layouts[1][1:]):
        assert np.array_equal(a, b)


def test_the_basket_is_pushed_along_x_within_the_cone():
    rng = np.random.default_rng(0)
    obj = load_object_set("train")[0]
    angles = []
    for _ in range(300):
        layout = sample_layout(rng, obj)
        distance = np.linalg.norm(layout.marker_xy - layout.basket_xy)
        assert PUSH_DISTANCE[0] - 1e-9 <= distance <= PUSH_DISTANCE[1] + 1e-9
        u = layout.push_direction
        assert u[0] > 0  # away from the robot: pushed towards it, the marker would lie under the arm
        angles.append(np.degrees(np.arctan2(abs(u[1]), u[0])))  # 0 along +x, 90 along y
    angles = np.array(angles)
    assert angles.max() <= PUSH_CONE_DEG + 1e-6
    assert angles.max() > 0.7 * PUSH_CONE_DEG  # the whole cone is used


def _top_segmentation(env, renderer) -> np.ndarray:
    """The geom id of every pixel of the top camera (-1 for the background)."""
    renderer.update_scene(env.data, camera=env.ids.top_camera)
    return renderer.render()[..., 0].copy()


def _segmenting_renderer(env, size: int):
    renderer = mujoco.Renderer(env.model, height=size, width=size)
    renderer.enable_segmentation_rendering()
    return renderer


def _robot_geoms(env) -> np.ndarray:
    ids = env.ids
    others = [ids.table_geom, ids.marker_geom, ids.basket_floor_geom, *ids.basket_wall_geoms, *ids.object_geoms.values(),
              env.model.geom("occluder_forearm").id, env.model.geom("occluder_hand").id]
    return np.setdiff1d(np.arange(env.model.ngeom), others)


def _visible_share(env, renderer, geoms, robot) -> float:
    """Share of `geoms`' pixels in the top camera that the arm leaves in view."""
    seen = int(np.isin(_top_segmentation(env, renderer), geoms).sum())
    alpha = env.model.geom_rgba[robot, 3].copy()
    env.model.geom_rgba[robot, 3] = 0.0  # the arm transparent
    unhidden = int(np.isin(_top_segmentation(env, renderer), geoms).sum())
    env.model.geom_rgba[robot, 3] = alpha
    assert unhidden > 10
    return seen / unhidden


def test_arm_shadow_bounds_what_the_arm_hides_of_the_object_region():
    env = MilaPandaEnv(task="clean", **SMALL)
    env.reset(seed=0)
    size = 480
    renderer = _segmenting_renderer(env, size)
    rows, cols = np.nonzero(np.isin(_top_segmentation(env, renderer), _robot_geoms(env)))
    renderer.close()
    env.close()
    # Cast each robot pixel onto the table plane (image up is +x, image right is -y).
    half_view = TOP_CAMERA_POS[2] * np.tan(np.deg2rad(TOP_CAMERA_FOVY / 2))  # on the table, in metres
    x = TOP_CAMERA_POS[0] + (1 - (rows + 0.5) / size * 2) * half_view
    y = TOP_CAMERA_POS[1] - ((cols + 0.5) / size * 2 - 1) * half_view
    near = x >= OBJECT_REGION[0, 0] - 0.05
    assert near.sum() > 1000  # the hand is there, seen from above
    assert x[near].min() >= ARM_SHADOW[0, 0] - 0.005 and x[near].max() <= ARM_SHADOW[1, 0] + 0.005
    assert y[near].min() >= ARM_SHADOW[0, 1] - 0.005 and y[near].max() <= ARM_SHADOW[1, 1] + 0.005
    assert x[near].max() >= ARM_SHADOW[1, 0] - 0.01  # and the box is not needlessly large


@pytest.mark.parametrize("object_set", ["train", "test"])
def test_the_arm_hides_no_part_of_the_object_at_the_first_glance(object_set):
    """The reach is planned from the first frame, so the arm must not hide the object there (the
    basket may hide a sliver of it: a perspective view past its wall)."""
    env = MilaPandaEnv(task="clean", object_set=object_set, **SMALL)
    renderer = _segmenting_renderer(env, 128)
    robot = _robot_geoms(env)
    hidden = []
    for seed in range(1000, 1060):
        env.reset(seed=seed)
        share = _visible_share(env, renderer, [env.ids.object_geoms[env.object.shape]], robot)
        if share < 1.0:
            hidden.append((seed, env.object.name, share))
    renderer.close()
    env.close()
    assert not hidden


def test_the_marker_is_in_view_when_the_push_is_planned():
    """The push's glance comes with the hand at the basket's wall: pushing away from the robot,
    the marker lies beyond the basket, where the arm does not reach over it."""
    env = MilaPandaEnv(task="clean", object_set="test", **SMALL)
    renderer = _segmenting_renderer(env, 128)
    robot = _robot_geoms(env)
    shares = []
    for seed in (1002, 1007):  # pushed towards the robot before session 11, the marker 0% in view
        record = run_expert_episode(env, seed=seed)
        runs, why = clean_skill_runs(np.asarray(record.primitives))
        assert runs, why
        push_start = runs[-1][1]
        env.reset(seed=seed)
        for action in np.asarray(record.actions)[:push_start]:  # the same episode, stopped at the glance
            env.step(action.astype(np.float32))
        shares.append(_visible_share(env, renderer, [env.ids.marker_geom], robot))
    renderer.close()
    env.close()
    assert min(shares) > 0.95, shares


@pytest.mark.parametrize("variant", VARIANTS)
def test_expert_solves_each_variant(variant):
    env = MilaPandaEnv(task=variant, **SMALL)
    # Two seeds as a smoke check; the expert's rates over many seeds are recipes/expert_success.py's
    # (on seed 0 the pink cylinder slips out of the hand and is placed again, a misplacement).
    results = [run_expert_episode(env, seed=seed) for seed in (1, 2)]
    env.close()
    for r in results:
        assert r.success, f"{variant}: expert failed on {r.object_name} ({r.failure_reason})"
        if "perturbation" not in variant:  # a push may knock the object out of the hand
            assert not r.misplaced
        # the privileged stage went through reach, place and push in order, ending done
        assert r.stages[0] == 0 and r.stages[-1] == 3
        assert np.all(np.diff(r.stages) >= 0) or variant != "clean"
        assert len(r) < env.episode_length


def test_occlusion_hides_a_measurable_share_of_the_view():
    env = MilaPandaEnv(task="occlusion", occlusion=dict(rate_per_min=0.0), **SMALL)
    env.reset(seed=2)
    clear = env.render().copy()
    shares = {}
    for coverage in (0.2, 1.0):
        height = _coverage_height(coverage)
        env._occlusion.passes = [
            OcclusionPass(start=0.0, enter=np.array([1.3, 0.0, height]), dwell=np.array([0.45, 0.0, height]), yaw=np.pi, duration=5.0)
        ]
        env.data.time = 1.0  # in the middle of the pass
        frame = env._render_top()
        shares[coverage] = float(np.mean(np.abs(frame.astype(int) - clear.astype(int)).max(axis=-1) > 30))
    env.close()
    assert 0.05 < shares[0.2] < shares[1.0]
    assert shares[1.0] > 0.95  # at full coverage the forearm fills the image


def test_occlusion_schedule_produces_passes_that_the_camera_sees():
    env = MilaPandaEnv(task="occlusion", **SMALL)
    env.reset(seed=0)
    assert env._occlusion.passes, "the default rate should give at least one pass in 30 s"
    seen = 0
    for _ in range(120):
        env.step(np.array([0.4, 0.0, 0.25, 0.0], dtype=np.float32))
        seen += env.occluder_visible
    env.close()
    assert seen > 5


def test_a_push_displaces_the_end_effector_5_to_15_cm():
    env = MilaPandaEnv(task="perturbation", perturbation=dict(rate_per_min=0.0), **SMALL)
    displacements = []
    for k, wanted in enumerate((0.05, 0.10, 0.15)):
        env.reset(seed=k)
        angle = 2.0 * k
        env._pushes.pushes = [Push(start=0.55, direction=np.array([np.cos(angle), np.sin(angle), 0.0]), displacement=wanted)]
        hold = np.array([0.45, 0.0, 0.2, 0.0], dtype=np.float32)
        for _ in range(5):
            env.step(hold)
        origin, moved = env.ee_pos.copy(), 0.0
        for _ in range(15):
            env.step(hold)
            moved = max(moved, float(np.linalg.norm((env.ee_pos - origin)[:2])))
        displacements.append(moved)
        # and the controller brings it back
        assert np.linalg.norm(env.ee_pos - hold[:3]) < 0.01
    env.close()
    for wanted, moved in zip((0.05, 0.10, 0.15), displacements):
        assert 0.05 <= moved <= wanted + 0.03, displacements


def test_actions_are_clipped_to_the_workspace(clean_env):
    clean_env.reset(seed=0)
    for _ in range(15):
        clean_env.step(np.array([2.0, -2.0, -1.0, 3.0], dtype=np.float32))
    np.testing.assert_allclose(clean_env._target, [WORKSPACE[1][0], WORKSPACE[0][1], WORKSPACE[0][2]])
    assert clean_env._gripper_cmd == 1.0


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(3), "shape"),
        (np.zeros((1, 4)), "shape"),
        (np.array([0.4, np.nan, 0.2, 0.0]), "NaN or infinity"),
        (np.array([0.4, 0.0, np.inf, 0.0]), "NaN or infinity"),
    ],
)
def test_bad_actions_raise_clear_errors(clean_env, action, message):
    clean_env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        clean_env.step(action)


def test_unstable_simulation_ends_the_episode_as_a_failure(clean_env):
    clean_env.reset(seed=0)
    clean_env.data.qvel[:7] = 1e12  # as if the physics had exploded
    obs, reward, terminated, truncated, info = clean_env.step(np.array([0.4, 0.0, 0.2, 0.0]))
    assert terminated and not info["is_success"]
    assert "unstable" in info["failure_reason"]
    assert np.isfinite(obs["agent_pos"]).all()


def test_object_sets(tmp_path):
    train, test = load_object_set("train"), load_object_set("test")
    assert len(train) >= 16 and len(test) >= 6
    combos = lambda objs: {(o.shape, o.rgb) for o in objs}  # noqa: E731
    assert not combos(train) & combos(test), "held-out shape/colour combinations must not appear in training"
    assert len({(o.shape, o.size, o.rgb, o.mass) for o in train}) == len(train)
    # Held-out boxes and cylinders keep to what one grasp holds (test.yaml); spheres held at 0.022.
    across_fingers = [o.size[1] if o.shape == "box" else o.size[0] for o in test if o.shape != "sphere"]
    assert max(across_fingers) <= 0.020

    custom = tmp_path / "mine.yaml"
    custom.write_text("- {name: grey puck, shape: cylinder, size: [0.02, 0.012], colour: grey, mass: 0.05}\n")
    env = MilaPandaEnv(object_set=str(custom), **SMALL)
    env.reset(seed=0)
    assert env.object.name == "grey puck" and "grey puck" in env.task_description
    env.close()
    as_json = tmp_path / "mine.json"
    as_json.write_text('[{"name": "tiny cube", "shape": "box", "size": [0.015, 0.015, 0.015], "colour": [0.2, 0.2, 0.9], "mass": 0.03}]')
    assert load_object_set(as_json)[0].rgb == (0.2, 0.2, 0.9)


@pytest.mark.parametrize(
    "text, message",
    [
        ("- {name: a, shape: torus, size: [0.02], colour: blue, mass: 0.1}", r"entry 0 \('a'\): shape 'torus'"),
        ("- {name: ok, shape: sphere, size: [0.02], colour: blue, mass: 0.1}\n- {name: b, shape: box, size: [0.02], colour: blue, mass: 0.1}", r"entry 1 \('b'\): a box needs size"),
        ("- {name: c, shape: sphere, size: [0.05], colour: blue, mass: 0.1}", "across the fingers"),
        ("- {name: d, shape: sphere, size: [0.02], colour: mauve, mass: 0.1}", "colour 'mauve'"),
        ("- {name: e, shape: sphere, size: [0.02], colour: blue}", "missing mass"),
        ("- {name: f, shape: sphere, size: [0.02], colour: blue, mass: 0.1}\n- {name: f, shape: sphere, size: [0.02], colour: cyan, mass: 0.1}", "repeated"),
        ("not: [a list", "not valid YAML"),
    ],
)
def test_malformed_object_set_names_the_bad_entry(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ObjectSetError, match=message):
        load_object_set(path)


def test_other_bad_construction_arguments():
    with pytest.raises(ValueError, match="unknown task variant"):
        MilaPandaEnv(task="foggy")
    with pytest.raises(ObjectSetError, match="neither a built-in set"):
        MilaPandaEnv(object_set="no/such/file.yaml")
    with pytest.raises(ValueError, match="image_height"):
        MilaPandaEnv(image_height=8)
    with pytest.raises(ValueError, match="not a variant"):
        MilaPandaEnvConfig(task="foggy")
    env = MilaPandaEnv(**SMALL)
    with pytest.raises(ValueError, match="not in the object set"):
        env.reset(seed=0, options={"object": "golden egg"})
    env.close()


def test_a_basket_sliding_over_the_marker_is_not_on_it(clean_env):
    """basket_on_marker needs the basket at rest: a demo then ends where the push did."""
    import mujoco

    env = clean_env.unwrapped
    env.reset(seed=1)
    ids, data = env.ids, env.data
    data.qpos[ids.basket_qpos : ids.basket_qpos + 2] = env.layout.marker_xy
    data.qvel[ids.basket_qvel : ids.basket_qvel + 3] = [0.05, 0.0, 0.0]  # sliding at 5 cm/s
    mujoco.mj_forward(env.model, data)
    env._update_task()
    assert not env._state.basket_on_marker
    data.qvel[ids.basket_qvel : ids.basket_qvel + 6] = 0.0
    mujoco.mj_forward(env.model, data)
    env._update_task()
    assert env._state.basket_on_marker
