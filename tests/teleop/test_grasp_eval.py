"""Grasp quality measures on cases whose answer is known, and malformed grasp files."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

from teleop import TeleopError
from teleop.envs import GRASP_ID
from teleop.grasp_eval import (
    Grasp,
    contact_wrenches,
    evaluate,
    ferrari_canny,
    grasp_from_run,
    load_grasps,
)
from teleop.hands import load_robot
from teleop.retarget.stream import reference_palm
from teleop.sim import RobotScene

OPPOSED = (
    np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]]),
    np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
)  # normals into the box


def _q1(points, normals, torsion=0.005, mu=0.5, centre=None, rotation=None):
    n = len(points)
    centre = np.zeros(3) if centre is None else centre
    return ferrari_canny(
        contact_wrenches(
            points, normals, np.full(n, mu), centre, 0.05, np.full(n, torsion), rotation=rotation
        )
    )


def test_two_opposed_fingertips_on_a_box_hold():
    assert _q1(*OPPOSED) > 0.05


def test_point_contacts_without_torsion_cannot_resist_a_twist_about_their_line():
    assert _q1(*OPPOSED, torsion=0.0) == 0.0


def test_one_contact_or_one_face_gives_zero():
    points, normals = OPPOSED
    assert _q1(points[:1], normals[:1]) == 0.0
    face = np.array([[0.03, 0.01, 0.01], [0.03, -0.01, 0.01], [0.03, 0.0, -0.01]])
    assert _q1(face, np.tile([-1.0, 0.0, 0.0], (3, 1))) == 0.0


def test_q1_does_not_depend_on_the_objects_pose_in_the_world():
    rng = np.random.default_rng(0)
    points = np.array([[0.03, 0.01, 0.0], [-0.03, -0.01, 0.005], [0.0, 0.03, 0.0]])
    normals = -points / np.linalg.norm(points, axis=1, keepdims=True)
    base = _q1(points, normals)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, q)
    rot = rot.reshape(3, 3)
    shift = np.array([0.4, -0.2, 0.7])
    moved = _q1(points @ rot.T + shift, normals @ rot.T, centre=shift, rotation=rot)
    assert base > 0 and moved == pytest.approx(base, rel=1e-6)


def _grasp_at(object_pose):
    scene = RobotScene("adroit")
    names = tuple(scene.joint_names)
    q = scene.data.qpos[scene.actuated_qpos].copy()
    return Grasp(
        "adroit", "box_001", np.asarray(object_pose, dtype=np.float64), names, q, q, "test"
    )


def test_an_object_inside_the_palm_reports_its_penetration():
    frame, origin = reference_palm(load_robot("adroit"))
    inside = origin + frame @ np.array([0.05, 0.0, 0.0])  # in the palm, 5 cm from the wrist
    result = evaluate(_grasp_at(np.r_[inside, 1, 0, 0, 0]), duration=0.2)
    assert result["penetration_m"] > 0.005


def test_an_untouched_object_fails_the_lift():
    result = evaluate(_grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0]), duration=0.2)
    assert result["contacts"] == 0 and result["q1"] == 0.0
    assert not result["lift"]["success"] and not result["disturbance"]["success"]


def test_the_control_without_force_tells_a_still_object_from_a_moving_one():
    """Untouched, the object floats still with gravity off: it is at rest, yet every push
    carries it away. Pushed out of the palm it sank into, it moves by itself."""
    free = evaluate(_grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0]), duration=0.2)
    assert free["disturbance"]["at_rest"]["held"]
    assert free["disturbance"]["at_rest"]["shift_m"] < 0.002  # the arm settling a little
    assert not any(d["held"] for d in free["disturbance"]["directions"].values())
    frame, origin = reference_palm(load_robot("adroit"))
    inside = origin + frame @ np.array([0.05, 0.0, 0.0])
    # 2 cm deep, it is pushed out along the palm's normal: 3 cm and 57 degrees in 2 s (the
    # physics' no-slip pass keeps it from sliding off sideways, as it did at once without it)
    pushed_out = evaluate(_grasp_at(np.r_[inside, 1, 0, 0, 0]), duration=2.0)
    assert not pushed_out["disturbance"]["at_rest"]["held"]
    assert pushed_out["disturbance"]["at_rest"]["shift_m"] >= 0.02 or (
        pushed_out["disturbance"]["at_rest"]["turn_deg"] >= 15
    )


def test_the_disturbance_measures_the_object_in_the_palms_frame():
    from teleop.grasp_eval import _in_palm, _moved, _Setup
    from teleop.hands import PREFIX

    setup = _Setup(_grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0]))
    s = setup.scene
    m, d = s.model, s.data
    palm = m.body(PREFIX + setup.config.palm).id
    mujoco.mj_forward(m, d)
    before = _in_palm(s, palm)
    t0, r0 = d.xpos[palm].copy(), d.xmat[palm].reshape(3, 3).copy()
    object0 = d.xpos[s.object].copy(), d.xmat[s.object].reshape(3, 3).copy()
    for joint, value in (("ARTx", 0.03), ("ARRz", 0.2)):  # the arm gives way
        d.qpos[m.joint(PREFIX + joint).qposadr[0]] += value
    mujoco.mj_forward(m, d)
    t1, r1 = d.xpos[palm].copy(), d.xmat[palm].reshape(3, 3)
    moved_palm = np.linalg.norm(t1 - t0)
    assert moved_palm > 0.02
    # an object still where it was in the world has moved in the palm's frame
    assert _moved(before, _in_palm(s, palm))[0] > 0.02
    # one carried along with the palm has not
    carry = r1 @ r0.T
    xyz = t1 + carry @ (object0[0] - t0)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (carry @ object0[1]).ravel())
    a = s.object_qpos
    d.qpos[a : a + 7] = np.r_[xyz, quat]
    mujoco.mj_forward(m, d)
    shift, turn = _moved(before, _in_palm(s, palm))
    assert shift < 1e-6 and turn < 1e-3


# --- grasp files: one line naming the file; a file names only shipped hands ------------------


def _grasps(**changes) -> dict:
    arrays = {
        "hand": np.array("adroit"),
        "object": np.array(["box_001", "mug_001"]),
        "object_pose": np.tile([0.0, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0], (2, 1)),
        "robot_joint_names": np.array(["j0", "j1", "j2"]),
        "robot_qpos": np.zeros((2, 3)),
    }
    arrays.update(changes)
    return {k: v for k, v in arrays.items() if v is not None}


BAD_GRASPS = {
    "no hand": ({"hand": None}, "missing key 'hand'"),
    "a hand file": ({"hand": np.array("/tmp/elsewhere/evil.toml")}, "is not a shipped hand"),
    "poses of other grasps": ({"object_pose": np.zeros((3, 7))}, "object_pose must be floats"),
    "text joints": ({"robot_qpos": np.array([["a"] * 3] * 2)}, "robot_qpos must be floats"),
    "NaN joints": ({"robot_qpos": np.full((2, 3), np.nan)}, "robot_qpos: non-finite"),
    "numbered joint names": ({"robot_joint_names": np.arange(3)}, "robot_joint_names must be"),
    "one object name": ({"object": np.array("box_001")}, "object must be a 1-d array"),
    "passive joints without names": (
        {"robot_passive_qpos": np.zeros((2, 1))},
        "robot_passive_qpos and robot_passive_joint_names go together",
    ),
    "passive joints of other grasps": (
        {"robot_passive_qpos": np.zeros((3, 1)), "robot_passive_joint_names": np.array(["p"])},
        "robot_passive_qpos must be finite floats of shape (2, 1)",
    ),
    "a grip level past 1": (
        {"grip": np.array([0.5, 1.5])},
        "grip must be floats from 0 to 1 of shape (2,)",
    ),
}


@pytest.mark.parametrize("case", BAD_GRASPS)
def test_a_malformed_grasps_file_is_one_line_naming_it(tmp_path, case):
    changes, expected = BAD_GRASPS[case]
    path = tmp_path / "grasps.npz"
    np.savez(path, **_grasps(**changes))
    with pytest.raises(TeleopError) as e:
        load_grasps(path)
    text = str(e.value)
    assert text.startswith(f"{path}: ") and expected in text and "\n" not in text, text


def test_grasp_files_that_are_no_archive_and_the_command_line_hand(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not really a zip")
    np.save(tmp_path / "array.npy", np.zeros(3))
    for name in ("junk.npz", "array.npy", "missing.npz"):
        with pytest.raises(TeleopError) as e:
            load_grasps(tmp_path / name)
        assert str(e.value).startswith(f"{tmp_path / name}: ") and "\n" not in str(e.value)
    path = tmp_path / "grasps.npz"
    np.savez(path, **_grasps(hand=np.array("/tmp/elsewhere/evil.toml")))
    assert {g.hand for g in load_grasps(path, hand="quad16")} == {"quad16"}


def test_a_malformed_run_folder_is_one_line(tmp_path):
    run = tmp_path / "run"
    with pytest.raises(TeleopError, match="not a teleop run folder"):
        grasp_from_run(run)
    run.mkdir()
    (run / "metrics.json").write_text('{"hand": "adroit", "object": "box_001"}')
    np.savez(
        run / "trajectory.npz",
        **{k: v for k, v in _grasps().items() if k.startswith(("object_", "robot_"))},
    )
    with pytest.raises(TeleopError, match=r"trajectory\.npz: contacts must be"):
        grasp_from_run(run)
    np.savez(
        run / "trajectory.npz",
        contacts=np.array([0, 2]),
        **{k: v for k, v in _grasps().items() if k.startswith(("object_", "robot_"))},
    )
    assert grasp_from_run(run).source == f"{run}#1"
    (run / "metrics.json").write_text('{"hand": "../../evil.toml", "object": "box_001"}')
    with pytest.raises(TeleopError, match=r"metrics\.json: hand '\.\./\.\./evil\.toml' is not"):
        grasp_from_run(run)
    assert grasp_from_run(run, hand="adroit").hand == "adroit"
    (run / "metrics.json").write_text("[1, 2]")
    with pytest.raises(TeleopError, match=r"metrics\.json: not a JSON object"):
        grasp_from_run(run)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        (
            EnvSpec("evil/Shell-v0", entry_point="subprocess:run", kwargs={"args": ["true"]}),
            "recorded in env 'evil/Shell-v0'",
        ),
        (EnvSpec(GRASP_ID, kwargs={"hand": "/tmp/evil.toml"}), "is not a shipped hand"),
        (EnvSpec(GRASP_ID, kwargs={"objects": "/home"}), "only the procedural objects"),
        (None, "no env_spec"),
    ],
)
def test_a_dataset_env_spec_is_read_not_made(spec, expected):
    from types import SimpleNamespace

    from teleop.imitation import dataset_env_kwargs

    dataset = SimpleNamespace(spec=SimpleNamespace(env_spec=spec))
    with pytest.raises(TeleopError, match=expected):
        dataset_env_kwargs(dataset, "teleop/x-v0")
    good = SimpleNamespace(
        spec=SimpleNamespace(
            env_spec=EnvSpec(
                GRASP_ID,
                entry_point="subprocess:run",
                kwargs={"hand": "quad16", "reward": "sparse"},
            )
        )
    )
    assert dataset_env_kwargs(good, "teleop/x-v0") == {"hand": "quad16", "reward": "sparse"}
    assert dataset_env_kwargs(good, "teleop/x-v0", hand="my.toml")["hand"] == "my.toml"


def test_a_diverging_simulation_is_reported_and_fails_its_test(monkeypatch):
    import teleop.grasp_eval as ge

    grasp = _grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0])
    real = ge._run_for
    calls = {"n": 0}

    def explode_in_the_lift(scene, seconds, force=None):
        calls["n"] += 1
        if calls["n"] == 3:  # after settle and the lift's first segment: poison the state
            scene.data.qvel[:] = np.nan
        return real(scene, seconds, force)

    monkeypatch.setattr(ge, "_run_for", explode_in_the_lift)
    result = ge.evaluate(grasp, duration=0.2)
    assert "lift" in result["diverged"] and not result["lift"]["success"]
    assert ge.summarise([result])["diverged_grasps"] == 1
    assert evaluate(grasp, duration=0.2)["diverged"] == {}  # the real thing does not diverge


def test_a_diverged_settle_fails_every_test_it_started(monkeypatch):
    import teleop.grasp_eval as ge

    frame, origin = reference_palm(load_robot("adroit"))
    grasp = _grasp_at(np.r_[origin + frame @ np.array([0.05, 0.0, 0.0]), 1, 0, 0, 0])
    real = ge._run_for
    calls = {"n": 0}

    def explode_first(scene, seconds, force=None):
        calls["n"] += 1
        if calls["n"] == 1:
            scene.data.qpos[:] = np.nan
        return real(scene, seconds, force)

    monkeypatch.setattr(ge, "_run_for", explode_first)
    result = ge.evaluate(grasp, duration=0.2)
    assert "settle" in result["diverged"]
    assert result["q1"] == 0.0 and result["contacts"] == 0 and not result["lift"]["success"]
    assert not any(d["held"] for d in result["disturbance"]["directions"].values())
    assert not result["disturbance"]["at_rest"]["held"]
    with pytest.raises(TeleopError, match="no grasps"):
        ge.summarise([])


def test_a_mesh_run_is_scored_with_the_mesh_it_grasped(tmp_path):
    import json

    import trimesh

    from teleop.recording import mesh_identity

    mesh = tmp_path / "block.stl"
    trimesh.creation.box(extents=[0.05, 0.04, 0.06]).export(mesh)
    run = tmp_path / "run"
    run.mkdir()
    metrics = {"hand": "adroit", "object": "block", "object_mesh": mesh_identity(mesh)}
    (run / "metrics.json").write_text(json.dumps(metrics))
    np.savez(
        run / "trajectory.npz",
        contacts=np.array([0, 2]),
        **{k: v for k, v in _grasps().items() if k.startswith(("object_", "robot_"))},
    )
    grasp = grasp_from_run(run)
    assert grasp.object_mesh == str(mesh.resolve())
    from dataclasses import replace

    far = replace(
        _grasp_at([0.0, 0.3, 0.03, 1, 0, 0, 0]), object="block", object_mesh=grasp.object_mesh
    )
    result = evaluate(far, duration=0.1)  # the mesh object, built and simulated, is not held
    assert result["penetration_m"] == 0.0 and not result["lift"]["success"]
    moved = tmp_path / "moved.stl"
    mesh.rename(moved)
    with pytest.raises(TeleopError, match=r"object mesh .*block\.stl is gone; pass --object-mesh"):
        grasp_from_run(run)
    assert grasp_from_run(run, object_mesh=str(moved)).object_mesh == str(moved)
    trimesh.creation.box(extents=[0.05, 0.05, 0.05]).export(moved)
    with pytest.raises(TeleopError, match="not the mesh the run grasped"):
        grasp_from_run(run, object_mesh=str(moved))
    (run / "metrics.json").write_text(json.dumps({**metrics, "object_mesh": None}))
    with pytest.raises(TeleopError, match="grasped a procedural object, not a mesh"):
        grasp_from_run(run, object_mesh=str(moved))


def test_a_shadow_grasp_is_set_up_with_its_distal_joints_as_the_run_held_them(
    tmp_path, short_recording
):
    """Shadow's distal joints have no servo, so the run records them beside the actuated ones,
    and the grasp's set-up puts the whole hand where the run had it."""
    from teleop.grasp_eval import _Setup
    from teleop.run import run

    out = tmp_path / "run"
    run(short_recording, hand="shadow", out=out, video=False, source="truth", progress=False)
    traj = np.load(out / "trajectory.npz")
    names = list(traj["robot_passive_joint_names"])
    assert len(names) == 4 and all(n.endswith("J0") for n in names)
    grasp = grasp_from_run(out, frame=len(traj["contacts"]) - 1)
    assert dict(grasp.passive) == pytest.approx(
        dict(zip(names, traj["robot_passive_qpos"][-1], strict=True))
    )
    setup = _Setup(grasp)
    setup.reset(np.asarray(grasp.object_pose), gravity=False)
    s = setup.scene
    np.testing.assert_allclose(s.data.qpos[s.actuated_qpos], traj["robot_qpos"][-1])
    np.testing.assert_allclose(
        s.data.qpos[[a for a, _ in s.passive_joints]], traj["robot_passive_qpos"][-1]
    )
    assert max(abs(traj["robot_passive_qpos"][-1])) > 0.05  # the fingers were bent


def test_a_grasp_naming_passive_joints_the_hand_lacks_is_one_line():
    from dataclasses import replace

    grasp = replace(_grasp_at([0.3, 0.3, 0.06, 1, 0, 0, 0]), passive=(("robot/FFJ9", 0.1),))
    with pytest.raises(TeleopError, match=r"test: passive joints \['robot/FFJ9'\] are not"):
        evaluate(grasp, duration=0.2)


def test_a_grasp_is_scored_with_the_finger_servos_it_held_with(tmp_path, short_recording):
    """quad16's finger servos stiffen while its grip presses: the run records how far, frame by
    frame, and a grasp of the run is set up with them."""
    from teleop.grasp_eval import _Setup
    from teleop.run import run

    out = tmp_path / "run"
    metrics = run(
        short_recording, hand="quad16", out=out, video=False, source="truth", progress=False
    )
    traj = np.load(out / "trajectory.npz")
    grip = traj["grip"]
    assert metrics["grip_frames"] == int((grip > 0).sum()) > 0
    # on this fast recording the ramp may end with the recording, short of the full press
    assert grip.max() > 0.5 and grip[0] == 0.0
    frame = int(np.argmax(grip))
    setup = _Setup(grasp_from_run(out, frame=frame))
    ids = setup.scene.finger_servos.ids
    # [sim]'s 12 N m/rad moved towards the grip's 24 as far as the grip's level at that frame
    pressing = 12.0 + float(grip[frame]) * (24.0 - 12.0)
    assert np.allclose(-setup.scene.model.actuator_biasprm[ids, 1], pressing, atol=1e-4)
    first = _Setup(grasp_from_run(out, frame=0))
    assert np.allclose(-first.scene.model.actuator_biasprm[ids, 1], 12.0)
