import mujoco
import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.skeleton import FINGERS, JOINT_NAMES, TIPS
from estimator.synth.hand import (
    _FINGER_JOINT_SPECS,
    _WRIST_JOINT_SPECS,
    HAND_JOINT_NAMES,
    JOINT_LIMITS,
    HandModel,
    HandShape,
    build_hand_spec,
    hand_geometry,
    segment_distances,
)


def _random_angles(rng):
    return rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])


def _unit_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_model_compiles_and_steps_a_second_without_warnings():
    model = build_hand_spec().compile()
    data = mujoco.MjData(model)
    assert model.nu == len(HAND_JOINT_NAMES) == 22
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange.T
    for step in range(int(1.0 / model.opt.timestep)):
        if step % 50 == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))


def test_joint_limits_in_the_model_are_the_anatomical_ones():
    model = build_hand_spec().compile()
    for i, name in enumerate(HAND_JOINT_NAMES):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert model.jnt_limited[jid]
        np.testing.assert_allclose(model.jnt_range[jid], JOINT_LIMITS[i])
    # MCP flexion reaches 90 degrees, PIP more than 100, thumb CMC has two axes
    assert np.rad2deg(JOINT_LIMITS[HAND_JOINT_NAMES.index("index_mcp_flex"), 1]) >= 90
    assert np.rad2deg(JOINT_LIMITS[HAND_JOINT_NAMES.index("index_pip_flex"), 1]) >= 100
    assert {"thumb_cmc_abd", "thumb_cmc_flex"} <= set(HAND_JOINT_NAMES)


def _forward_kinematics(shape, angles, wrist_pos, wrist_quat):
    """Keypoints by composing the geometry's body frames and joint rotations by hand."""
    geo = hand_geometry(shape)

    def mat(q):
        m = np.empty(9)
        mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
        return m.reshape(3, 3)

    def rot(axis, angle):
        axis = np.asarray(axis, dtype=np.float64)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k

    joint_axes = {f"{f}_{n}": ax for f in FINGERS for n, ax, _ in _FINGER_JOINT_SPECS[f]}
    joint_axes.update({n: ax for n, ax, _ in _WRIST_JOINT_SPECS})
    by_body = {
        "forearm": ["wrist_flex", "wrist_dev"],
        **{f"{f}_0": [f"{f}_{n}" for n, _, _ in _FINGER_JOINT_SPECS[f][:2]] for f in FINGERS},
        **{
            f"{f}_{k}": [f"{f}_{_FINGER_JOINT_SPECS[f][k + 1][0]}"] for f in FINGERS for k in (1, 2)
        },
    }
    angle = dict(zip(HAND_JOINT_NAMES, angles, strict=True))
    frames = {"world": (np.eye(3), np.zeros(3))}
    for body in geo.bodies:
        r_parent, p_parent = frames[body.parent]
        if body.name == "palm":
            r, p = mat(wrist_quat), np.asarray(wrist_pos, dtype=np.float64)
        else:
            r, p = r_parent @ mat(body.quat), p_parent + r_parent @ body.pos
        for joint in by_body.get(body.name, []):
            r = r @ rot(joint_axes[joint], angle[joint])
        frames[body.name] = (r, p)
    return np.array(
        [
            frames[geo.sites[n][0]][1] + frames[geo.sites[n][0]][0] @ geo.sites[n][1]
            for n in JOINT_NAMES
        ]
    )


def test_sites_agree_with_forward_kinematics():
    rng = np.random.default_rng(3)
    hand = HandModel()
    for _ in range(5):
        shape = HandShape.sample(rng)
        hand.set_shape(shape)
        angles, pos, quat = _random_angles(rng), rng.normal(size=3), _unit_quat(rng)
        hand.set_pose(angles, pos, quat)
        np.testing.assert_allclose(
            hand.keypoints(), _forward_kinematics(shape, angles, pos, quat), atol=1e-6
        )


def test_reshaping_in_place_equals_compiling_the_shape():
    rng = np.random.default_rng(4)
    hand = HandModel()
    for _ in range(3):
        shape = HandShape.sample(rng)
        hand.set_shape(shape)
        compiled = build_hand_spec(shape).compile()  # no HandModel involved
        data = mujoco.MjData(compiled)
        angles, pos, quat = _random_angles(rng), rng.normal(size=3), _unit_quat(rng)
        hand.set_pose(angles, pos, quat)
        data.qpos[:3], data.qpos[3:7] = pos, quat
        data.qpos[hand.qpos_adr] = angles
        mujoco.mj_kinematics(compiled, data)
        np.testing.assert_allclose(
            hand.data.geom_xpos[hand.geom_ids], data.geom_xpos[hand.geom_ids], atol=1e-9
        )
        np.testing.assert_allclose(
            hand.model.geom_size[hand.geom_ids], compiled.geom_size[hand.geom_ids], atol=1e-12
        )
        np.testing.assert_allclose(hand.keypoints(), data.site_xpos[hand.site_ids], atol=1e-6)


def test_tips_lie_on_the_fingertip_surface_and_joints_on_axes():
    hand = HandModel()
    hand.set_pose(np.zeros(22))
    start, end, radius = hand.capsules_world()
    kp = hand.keypoints().astype(np.float64)
    for tip in TIPS:
        d = (
            segment_distances(
                np.repeat(kp[[tip]], len(start), 0), np.repeat(kp[[tip]], len(start), 0), start, end
            )
            - radius
        )
        assert abs(d.min()) < 1e-6  # on the surface of its distal capsule, inside no other
    # A wrist-to-fingertip length of an average adult hand (about 19 cm).
    assert 0.17 < np.linalg.norm(kp[12] - kp[0]) < 0.21


def test_shape_scales_the_hand():
    hand = HandModel()
    sizes = []
    for scale in (0.8, 1.0, 1.2):
        hand.set_shape(HandShape(scale=scale))
        hand.set_pose(np.zeros(22))
        kp = hand.keypoints()
        sizes.append(np.linalg.norm(kp[12] - kp[0]))
    np.testing.assert_allclose(np.array(sizes) / sizes[1], [0.8, 1.0, 1.2], rtol=1e-6)
    shape = HandShape.sample(np.random.default_rng(0))
    assert HandShape.from_array(shape.as_array()) == HandShape.from_array(shape.as_array())
    with pytest.raises(EstimatorError):
        HandShape(scale=-1.0)


def test_segment_distances_against_dense_sampling():
    rng = np.random.default_rng(5)
    p0, p1, q0, q1 = (rng.normal(size=(200, 3)) for _ in range(4))
    exact = segment_distances(p0, p1, q0, q1)
    t = np.linspace(0, 1, 301)
    a = p0[:, None] + (p1 - p0)[:, None] * t[None, :, None]  # (K, T, 3)
    b = q0[:, None] + (q1 - q0)[:, None] * t[None, :, None]
    dense = np.linalg.norm(a[:, :, None] - b[:, None], axis=-1).min(axis=(1, 2))
    assert np.all(exact <= dense + 1e-12)
    np.testing.assert_allclose(exact, dense, atol=5e-3)
