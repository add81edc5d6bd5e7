"""The grasp imitation environment: gymnasium's checks, determinism, copies, vectors, options."""

from __future__ import annotations

import copy
import json
import os
import pickle
import subprocess
import sys
import textwrap
import tomllib
import warnings
from pathlib import Path

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import teleop
from estimator.objects import ObjectLibrary
from teleop import TeleopError
from teleop.envs import GRASP_HAND_IDS, GRASP_ID, grasp, register_envs
from teleop.envs.grasp import HOLD, LIFT, THROW_PENALTY, GraspImitationEnv
from teleop.hands import hand_names

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def env():
    e = gymnasium.make(GRASP_ID)
    yield e
    e.close()


def _rollout(env, seed: int, steps: int) -> list[np.ndarray]:
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs)
    return out


def test_registered_once_and_spaces(env):
    register_envs()
    teleop.envs.register_envs()
    assert GRASP_ID in gymnasium.registry
    assert env.spec.max_episode_steps == 150
    n = len(env.unwrapped.joint_names)
    assert n == 30  # Adroit: 6 arm + 24 hand
    assert env.action_space.shape == (n,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.shape == (2 * n + 20 + 5,)
    assert env.observation_space.dtype == np.float32


FRESH = """
import json, sys
import gymnasium
{setup}
env = gymnasium.make({env_id!r})
obs, info = env.reset(seed=0)
env.step(env.action_space.sample())
print(json.dumps({{"id": env.spec.id, "hand": env.unwrapped.hand,
                   "steps": env.spec.max_episode_steps, "obs": len(obs)}}))
"""


@pytest.mark.parametrize(
    "setup, env_id, hand",
    [
        ("", "teleop:teleop/GraspImitation-v0", "adroit"),  # gymnasium imports teleop itself
        ("import teleop", "teleop/GraspImitationQuad16-v0", "quad16"),
    ],
)
def test_the_documented_ways_to_make_it_work_in_a_fresh_interpreter(setup, env_id, hand):
    # gymnasium 1.x loads no plugin entry points: the README's two ways, each in a new process
    program = textwrap.dedent(FRESH.format(setup=setup, env_id=env_id))
    proc = subprocess.run(
        [sys.executable, "-c", program],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    made = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (
        made == {"id": env_id.split(":")[-1], "hand": hand, "steps": 150, "obs": made["obs"]}
        and made["obs"] > 0
    )
    # and the package declares no entry point gymnasium would ignore
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "gymnasium.envs" not in project.get("entry-points", {})


def test_one_id_per_shipped_hand():
    assert sorted(GRASP_HAND_IDS) == hand_names() == ["adroit", "human", "quad16", "shadow"]
    assert GRASP_HAND_IDS["quad16"] == "teleop/GraspImitationQuad16-v0"
    assert GRASP_HAND_IDS["shadow"] == "teleop/GraspImitationShadow-v0"
    for hand, env_id in GRASP_HAND_IDS.items():
        spec = gymnasium.spec(env_id)
        assert (
            spec.kwargs == {"hand": hand}
            and spec.entry_point == gymnasium.spec(GRASP_ID).entry_point
        )


def test_dt_and_an_episode_of_five_seconds_at_any_control_rate(env):
    assert env.unwrapped.dt == pytest.approx(1 / 30) and env.spec.max_episode_steps == 150
    for hz, steps in [(60, 300), (100, 500), (12.5, 62)]:
        e = gymnasium.make(GRASP_ID, control_hz=hz)
        assert e.unwrapped.dt == pytest.approx(1 / hz)
        assert e.spec.max_episode_steps == e.unwrapped.max_episode_steps == steps
        e.close()
    # the time limit truncates at that many steps: one second at 60 Hz
    e = gymnasium.make(GRASP_ID, control_hz=60, episode_seconds=1.0)
    e.reset(seed=0)
    start, hold = e.unwrapped.scene.data.time, _hold_action(e.unwrapped)
    ends = [e.step(hold)[3] for _ in range(60)]
    assert ends == [False] * 59 + [True]
    assert e.unwrapped.scene.data.time - start == pytest.approx(1.0)
    e.close()


def test_check_env(env):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # infinite observation bounds are meant
        check_env(env.unwrapped)
        check_env(env)


def test_same_seed_same_observations(env):
    other = gymnasium.make(GRASP_ID)
    a, b = _rollout(env, 7, 20), _rollout(other, 7, 20)
    other.close()
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _rollout(env, 8, 0)
    assert not np.array_equal(a[0], c[0])


@pytest.mark.parametrize("how", ["pickle", "pickle-unwrapped", "deepcopy"])
def test_a_copy_continues_identically(env, how):
    env.action_space.seed(3)
    env.reset(seed=3)
    for _ in range(10):
        env.step(env.action_space.sample())
    if how == "pickle-unwrapped":
        env = env.unwrapped
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    actions = [env.action_space.sample() for _ in range(15)]
    for a in actions:
        o1, r1, t1, u1, i1 = env.step(a)
        o2, r2, t2, u2, i2 = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1, u1, i1) == (r2, t2, u2, i2)
    # np_random came along: the next episode is the same too
    np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])
    twin.close()


def test_vector_of_two():
    vec = gymnasium.make_vec(GRASP_ID, num_envs=2, vectorization_mode="sync")
    obs, info = vec.reset(seed=0)
    assert obs.shape == (2, *vec.single_observation_space.shape)
    assert not np.array_equal(obs[0], obs[1])  # seeds 0 and 1
    for _ in range(5):
        obs, reward, *_, info = vec.step(vec.action_space.sample())
    assert obs.shape[0] == reward.shape[0] == 2 and "success" in info
    vec.close()
    sync = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(GRASP_ID)] * 2)
    sync.reset(seed=1)
    sync.step(sync.action_space.sample())
    sync.close()


def test_actions_at_plus_minus_one_hit_the_joint_range_ends(env):
    u = env.unwrapped
    m = u.scene.model
    ids = [m.joint(n).id for n in u.joint_names]
    lo, hi = m.jnt_range[ids, 0], m.jnt_range[ids, 1]
    n = len(ids)
    np.testing.assert_allclose(u.action_to_targets(-np.ones(n)), lo)
    np.testing.assert_allclose(u.action_to_targets(np.ones(n)), hi)
    np.testing.assert_allclose(u.action_to_targets(np.zeros(n)), (lo + hi) / 2)
    np.testing.assert_allclose(u.action_to_targets(np.full(n, 5.0)), hi)  # clipped
    # the servos are sent those targets: fingers (free to move) get near the upper ends
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.ones(n, dtype=np.float32))
    q = u.scene.data.qpos[u.scene.actuated_qpos]
    finger = np.array(["FF" in j or "MF" in j for j in u.joint_names])
    assert np.all(np.abs(q[finger] - hi[finger]) < 0.1)


def test_sparse_and_dense_rewards():
    dense = gymnasium.make(GRASP_ID, reward="dense")
    sparse = gymnasium.make(GRASP_ID, reward="sparse")
    for e in (dense, sparse):
        e.reset(seed=2)
    a = np.zeros(dense.action_space.shape, dtype=np.float32)
    _, rd, *_ = dense.step(a)
    _, rs, _, _, info = sparse.step(a)
    assert type(rd) is float and type(rs) is float
    assert rd < 0  # approach term, nothing touched yet
    assert rs == 0.0 and info["success"] is False
    assert set(info) >= {"success", "object", "lift_m", "diverged"}
    dense.close()
    sparse.close()


def _hold_action(u) -> np.ndarray:
    low, high = u.joint_range
    return ((u._targets - low) / (high - low) * 2 - 1).astype(np.float32)


def test_success_after_half_a_second_held(monkeypatch):
    e = GraspImitationEnv(reward="sparse")
    e.reset(seed=0, options={"object": "box_000"})
    scene = e.scene
    scene.model.opt.gravity[:] = 0  # the object floats where it is put
    a = scene.model.body_jntadr[scene.object]
    scene.data.qpos[scene.model.jnt_qposadr[a] + 2] += 0.12
    dof = scene.model.jnt_dofadr[a]
    scene.data.qvel[dof : dof + 6] = 0  # settled means under 1 cm/s, not still
    monkeypatch.setattr(e, "_fingers_in_contact", lambda _: 3)  # "held"
    hold = _hold_action(e)
    steps = [e.step(hold) for _ in range(15)]
    assert [s[4]["success"] for s in steps] == [False] * 14 + [True]
    assert [s[4]["is_success"] for s in steps] == [False] * 14 + [True]  # stable-baselines3's
    assert [s[1] for s in steps] == [0.0] * 14 + [1.0]
    assert steps[-1][4]["lift_m"] == pytest.approx(0.12, abs=1e-3)
    assert not any(s[2] for s in steps)  # no termination on success
    e.reward_mode = "dense"
    _, reward, *_ = e.step(hold)
    assert reward > HOLD + LIFT * 0.1
    # let go: the episode has succeeded (kept), the sparse reward is for holding
    e.reward_mode = "sparse"
    monkeypatch.setattr(e, "_fingers_in_contact", lambda _: 0)
    _, reward, terminated, _, info = e.step(hold)
    assert info["success"] and info["is_success"] and info["held_steps"] == 0
    assert reward == 0.0 and not terminated
    _, info = e.reset(seed=1)
    assert not info["success"] and not info["is_success"]
    e.close()


def test_a_fall_terminates_and_a_divergence_truncates():
    e = GraspImitationEnv()
    e.reset(seed=0, options={"object": "box_000"})
    scene = e.scene
    q = scene.model.jnt_qposadr[scene.model.body_jntadr[scene.object]]
    dof = scene.model.jnt_dofadr[scene.model.body_jntadr[scene.object]]
    scene.data.qvel[dof : dof + 3] = [0.0, 0.0, 100.0]  # flung: RobotScene calls it diverged
    obs, _, terminated, truncated, info = e.step(_hold_action(e))
    assert truncated and not terminated and info["diverged"]
    assert np.isfinite(obs).all() and "flung" in scene.divergence
    scene.data.qpos[0] = np.nan  # MuJoCo resets the data to the model's defaults
    obs, _, terminated, truncated, info = e.step(_hold_action(e))
    assert truncated and not terminated and info["diverged"] and np.isfinite(obs).all()
    scene.data.qpos[q : q + 3] = [0.8, 0.0, -0.2]  # beside the table, below its top
    _, _, terminated, truncated, info = e.step(_hold_action(e))
    assert terminated and not truncated and not info["diverged"]
    e.close()


def test_random_actions_throw_objects_and_that_is_a_termination_not_a_divergence():
    # PPO's first updates act as uniform random actions do: Adroit's palm reaches 5-12 m/s, its
    # points 10-23 m/s, and a hit object flies off faster than 5 m/s (episode 5 at step 38)
    e = gymnasium.make(GRASP_ID)
    diverged, thrown = 0, 0
    for episode in range(8):
        e.action_space.seed(episode)
        e.reset(seed=episode)
        while True:
            _, reward, terminated, truncated, info = e.step(e.action_space.sample())
            if terminated or truncated:
                break
        diverged += info["diverged"]
        if info["thrown"]:
            thrown += 1
            assert terminated and not truncated and reward < -THROW_PENALTY + 2
    assert diverged / 8 < 0.02 and thrown >= 1
    e.close()


def _fling(env: GraspImitationEnv, object_speed: float, arm_speed: float):
    """A step from the state with the object moving up at ``object_speed`` and Adroit's arm up
    at ``arm_speed`` (m/s)."""
    env.reset(seed=0, options={"object": "box_000"})
    m, d = env.scene.model, env.scene.data
    dof = m.jnt_dofadr[m.body_jntadr[env.scene.object]]
    d.qvel[dof : dof + 3] = [0.0, 0.0, object_speed]
    d.qvel[m.jnt_dofadr[m.joint("robot/ARTz").id]] = arm_speed
    return env.step(_hold_action(env))


def test_a_thrown_object_terminates_with_the_penalty(monkeypatch):
    e = GraspImitationEnv()
    obs, reward, terminated, truncated, info = _fling(e, 6.0, 8.0)  # the hand threw it
    assert terminated and not truncated and info["thrown"] and not info["diverged"]
    assert not info["fell"] and e.scene.divergence is None and np.isfinite(obs).all()
    dof = e._cur.object_dof
    assert np.linalg.norm(e.scene.data.qvel[dof : dof + 3]) > 5  # the state reached: flying
    monkeypatch.setattr(grasp, "THROW_PENALTY", 0.0)
    assert _fling(e, 6.0, 8.0)[1] - reward == pytest.approx(THROW_PENALTY) == 10.0
    e.reward_mode = "sparse"
    assert _fling(e, 6.0, 8.0)[1] == 0.0
    monkeypatch.undo()
    assert _fling(e, 6.0, 8.0)[1] == -THROW_PENALTY
    # as fast with a still hand: the contact solver's doing, a divergence as before
    _, reward, terminated, truncated, info = _fling(e, 6.0, 0.0)
    assert truncated and not terminated and info["diverged"] and not info["thrown"]
    assert "over 2 times the robot's fastest point" in e.scene.divergence
    assert reward > -1
    e.close()


def test_test_split_draws_test_objects():
    names = set(ObjectLibrary.procedural().names("test"))
    e = gymnasium.make(GRASP_ID, split="test")
    for seed in range(3):
        _, info = e.reset(seed=seed)
        assert info["object"] in names
    e.close()


def test_render_rgb_array():
    e = GraspImitationEnv(render_mode="rgb_array")
    e.reset(seed=0)
    image = e.render()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8 and image.std() > 0
    e.close()
    e.close()


def _reach(env: GraspImitationEnv, point) -> np.ndarray:
    """An action holding the fingers and putting the palm site at ``point`` (world): the arm
    or base joints by damped least squares on the kinematics."""
    scene = env.scene
    m, d = scene.model, mujoco.MjData(scene.model)
    d.qpos[:] = scene.data.qpos
    low, high = env.joint_range
    q, arm = env._targets.copy(), env._arm
    addr = scene.actuated_qpos[arm]

    def palm(qa):
        d.qpos[addr] = qa
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[scene.robot.palm_site].copy()

    for _ in range(20):
        here = palm(q[arm])
        jac = np.stack(
            [(palm(q[arm] + 1e-5 * np.eye(len(arm))[k]) - here) / 1e-5 for k in range(len(arm))],
            axis=1,
        )
        step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(3), point - here)
        q[arm] = np.clip(q[arm] + step, low[arm], high[arm])
    return ((q - low) / (high - low) * 2 - 1).astype(np.float32)


def _in_frame(env: GraspImitationEnv, renderer: mujoco.Renderer) -> dict:
    """Pixels of the hand (palm and finger geoms) and of the object in the env's camera, and
    how many of each lie on the image's border (cut off)."""
    renderer.update_scene(env.scene.data, camera=env.camera)
    seg = renderer.render()
    m = env.scene.model
    geom = np.where(seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, seg[..., 0], -1)
    body = np.where(geom >= 0, m.geom_bodyid[geom], -1)
    hand = np.isin(body, m.geom_bodyid[env._cur.hand_geom])  # visual geoms too
    obj = body == env.scene.object
    border = np.ones(hand.shape, bool)
    border[1:-1, 1:-1] = False
    return {
        "hand": int(hand.sum()),
        "object": int(obj.sum()),
        "cut": int((hand & border).sum() + (obj & border).sum()),
    }


@pytest.mark.parametrize("hand", ["adroit", "quad16", "human", "shadow"])
def test_the_camera_frames_the_hand_and_the_object(hand):
    # segmentation: the hand and the object show, and neither touches the image's border, at
    # reset, with the palm at the object and with it lifted 20 cm above
    e = GraspImitationEnv(hand=hand, render_mode="rgb_array")
    e.reset(seed=1)
    renderer = mujoco.Renderer(e.scene.model, *e.render().shape[:2])
    renderer.enable_segmentation_rendering()
    seen = [_in_frame(e, renderer)]
    target = e.scene.data.xpos[e.scene.object].copy()
    for rise in (0.07, 0.27):
        action = _reach(e, target + [0.0, 0.0, rise])
        for _ in range(25):
            e.step(action)
        seen.append(_in_frame(e, renderer))
    renderer.close()
    e.close()
    assert all(s["hand"] > 300 and s["object"] > 100 and s["cut"] == 0 for s in seen), seen


def test_a_rendering_env_simulates_the_same():
    # without rendering the env drops the visual meshes and textures: the physics is the same
    lean, full = GraspImitationEnv(), GraspImitationEnv(render_mode="rgb_array")
    assert lean.scene.model.nmesh < full.scene.model.nmesh and lean.scene.model.ntex == 0
    for x, y in zip(_rollout(lean, 4, 30), _rollout(full, 4, 30), strict=True):
        np.testing.assert_array_equal(x, y)
    lean.close()
    full.close()


def test_physics_steps_and_the_state_observed():
    e = GraspImitationEnv()
    assert e.timestep == pytest.approx(1 / 180) and e.scene.model.opt.timestep == e.timestep
    assert GraspImitationEnv(control_hz=100).timestep == pytest.approx(0.005)
    _rollout(e, 5, 25)
    # after a step the env updates kinematics and contacts only: what it observes is the state
    # a full mj_forward of that state gives
    obs, fingers = e._observation(), e._fingers_in_contact(e._cur)
    mujoco.mj_forward(e.scene.model, e.scene.data)
    np.testing.assert_allclose(e._observation(), obs, rtol=0, atol=1e-6)
    assert e._fingers_in_contact(e._cur) == fingers
    e.close()


@pytest.mark.parametrize("hand, tips", [("quad16", 4), ("human", 5), ("shadow", 5)])
def test_other_hands(hand, tips):
    e = gymnasium.make(GRASP_HAND_IDS[hand])
    assert e.unwrapped.hand == hand
    n = len(e.unwrapped.joint_names)
    assert e.observation_space.shape == (2 * n + 20 + tips,)
    obs, _ = e.reset(seed=0)
    assert e.observation_space.contains(obs)
    for _ in range(3):
        obs, *_ = e.step(e.action_space.sample())
    assert e.observation_space.contains(obs)
    e.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"hand": "no_such_hand"}, "unknown hand"),
        ({"reward": "shaped"}, "reward='shaped'"),
        ({"split": "val"}, "split='val'"),
        ({"render_mode": "depth_array"}, "render_mode"),
        ({"control_hz": 0}, "control_hz"),
        ({"max_timestep": 0.05}, "max_timestep"),
        ({"episode_seconds": 0}, "episode_seconds"),
    ],
)
def test_bad_options_raise_teleop_errors(kwargs, words):
    with pytest.raises(TeleopError, match=words):
        gymnasium.make(GRASP_ID, **kwargs)


def test_bench_prints_one_json_object(capsys):
    import json

    from teleop.envs.__main__ import main

    assert main(["bench", "--steps", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["hand"] == "adroit" and out["control_hz"] == 30
    assert out["single"]["env_steps_per_s"] > 0 and out["vector"]["num_envs"] == 2
    assert out["vector"]["env_steps_per_s"] == pytest.approx(
        2 * out["vector"]["vector_steps_per_s"], rel=0.01
    )
    from teleop.cli import run

    assert run(main, ["bench", "--steps", "2", "--hand", "nope"]) == 1
    assert capsys.readouterr().err.startswith("error: unknown hand 'nope'")
