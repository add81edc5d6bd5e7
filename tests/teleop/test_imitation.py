"""Imitation from teleoperation: recordings -> Minari dataset -> behaviour cloning.

Minari is the ``imitation`` extra; these tests need it (no skip: CI installs it)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import gymnasium
import minari
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec

from estimator.objects import load_object
from teleop import TeleopError
from teleop.clearance import MAX_SHIFT as CLEARANCE
from teleop.cli import run as run_cli
from teleop.envs import GRASP_ID
from teleop.imitation import bc, collect, dataset_root, load_dataset, targets_to_actions
from teleop.imitation.make_recordings import make_recordings
from teleop.imitation.policy import load_policy, make_net, save_policy
from teleop.record_synthetic import record
from teleop.recording import save_recording

DATASET = "teleop/test-grasp-v0"


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recordings")
    obj = load_object("mug_001", None)
    poses = []
    for seed in (0, 1):
        rec = record(obj, seed=seed, time_scale=0.3)
        save_recording(rec, folder / f"rec_{seed}.npz")
        poses.append(rec.meta["object_poses"][0])
    return folder, poses


AUTHOR = {
    "author": "A. Tester",
    "author_email": "tester@example.org",
    "code_permalink": "https://example.org/aae-teleop/tree/0123abc",
}


@pytest.fixture(scope="module")
def made(recordings, tmp_path_factory):
    root = tmp_path_factory.mktemp("minari")
    summary = collect.collect(
        recordings[0],
        DATASET,
        source="truth",
        root=root,
        progress=False,
        command="collect (test)",
        **AUTHOR,
    )
    return root, summary


@pytest.fixture(scope="module")
def reach_made(tmp_path_factory):
    """A dataset of one demonstration that never lifts: a hand that reaches and withdraws."""
    folder = tmp_path_factory.mktemp("reach")
    rec = record(load_object("mug_001", None), seed=0, time_scale=0.3, grasp=False)
    save_recording(rec, folder / "reach.npz")
    root = tmp_path_factory.mktemp("minari-reach")
    collect.collect(
        folder,
        "teleop/test-reach-v0",
        source="truth",
        root=root,
        progress=False,
        command="collect (test)",
    )
    return root


@pytest.fixture(scope="module")
def bc_run(made, tmp_path_factory):
    """Two seeds of a tiny BC run, their policies saved."""
    root, _ = made
    out = tmp_path_factory.mktemp("bc")
    results = out / "RESULTS.md"
    results.write_text("# Results\n\n## Another section\n\nkept\n")
    code = bc.main(
        [
            "--dataset",
            DATASET,
            "--root",
            str(root),
            "--eval-episodes",
            "1",
            "--epochs",
            "2",
            "--episodes",
            "all",
            "--json",
            str(out / "bc.json"),
            "--results",
            str(results),
            "--quiet",
            "--seed",
            "0",
            "1",
            "--save",
            str(out / "policies" / "bc.pt"),
        ]
    )
    assert code == 0
    return json.loads((out / "bc.json").read_text()), results


def test_collected_dataset_loads_with_minari(made, recordings, monkeypatch):
    root, summary = made
    assert summary["episodes"] == 2 and summary["skipped"] == 0
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    ds = minari.load_dataset(DATASET)
    assert ds.total_episodes == 2 and ds.total_steps == summary["steps"] == 2 * 150
    env = gymnasium.make(GRASP_ID)
    d, n = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    for ep in ds.iterate_episodes():
        assert ep.observations.shape == (151, d) and ep.actions.shape == (150, n)
        assert ep.rewards.shape == ep.terminations.shape == ep.truncations.shape == (150,)
        assert np.all(np.abs(ep.actions) <= 1.0)
        assert ep.truncations[-1] and not ep.terminations.any()
        assert {"success", "object", "lift_m"} <= set(ep.infos)
    meta = ds.storage.metadata
    assert meta["algorithm_name"] == "teleop-replay" and meta["teleop_collect"]["source"] == "truth"
    # teleop.run's settings: the truth takes no shape hold and no contact snap
    settings = meta["teleop_collect"]["run_settings"]
    assert set(settings) <= {"separation", "palm_clearance"}
    assert settings["palm_clearance"] == CLEARANCE
    assert meta["code_permalink"] == AUTHOR["code_permalink"]
    assert meta["author"] == {AUTHOR["author"]} and meta["author_email"] == {AUTHOR["author_email"]}
    # what recovers the env: this package (it registers it) and the physics' version
    assert meta["requirements"][0].startswith("aae-teleop")
    assert meta["requirements"][1].startswith("mujoco~=")
    # the env's every keyword, not only those that differ from today's defaults
    for spec in (ds.spec.env_spec, EnvSpec.from_json(meta["eval_env_spec"])):
        assert spec.id == GRASP_ID and spec.kwargs == {
            "hand": "adroit",
            "objects": "procedural",
            "split": "train",
            "reward": "dense",
            "control_hz": 30,
            "max_timestep": 0.006,
            "episode_seconds": 5.0,
        }
    episodes = list(ds.storage.get_episode_metadata(ds.episode_indices))
    assert [e["seed"] for e in episodes] == [0, 1]
    for e, pose in zip(episodes, recordings[1], strict=True):
        assert e["options"]["object"] == "mug_001"
        np.testing.assert_allclose(e["options"]["object_pose"], pose)
        assert "robot_qpos" not in e["options"]  # the env's reset drew the robot's start
    assert meta["teleop_collect"]["robot_start"] == "env"


def test_demonstrations_can_start_where_the_teleop_run_brought_the_robot(
    recordings, tmp_path, monkeypatch
):
    """``--robot-start run``: each episode's reset puts the robot at its run's start, and
    resetting the env with the episode's options gives its first observation."""
    folder, _ = recordings
    summary = collect.collect(
        folder, DATASET, source="truth", root=tmp_path, progress=False, robot_start="run"
    )
    assert summary["episodes"] == 2
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    ds = minari.load_dataset(DATASET)
    episodes = list(ds.storage.get_episode_metadata(ds.episode_indices))
    env = gymnasium.make(GRASP_ID)
    for ep, e in zip(ds.iterate_episodes(), episodes, strict=True):
        obs, _ = env.reset(seed=e["seed"], options=e["options"])
        np.testing.assert_allclose(obs, ep.observations[0], atol=1e-5)  # the episode's start
        scene = env.unwrapped.scene
        start = scene.data.qpos[scene.actuated_qpos]
        assert np.abs(start - e["options"]["robot_qpos"]).max() < 0.05
    env.close()
    assert ds.storage.metadata["teleop_collect"]["robot_start"] == "run"
    with pytest.raises(TeleopError, match="robot-start"):
        collect.collect(folder, DATASET, root=tmp_path, robot_start="hand")


def test_reset_with_an_exact_object_pose(recordings):
    env = gymnasium.make(GRASP_ID)
    pose = np.asarray(recordings[1][0])
    env.reset(seed=0, options={"object": "mug_001", "object_pose": pose})
    placed = env.unwrapped.scene.object_pose()
    assert np.linalg.norm(placed[:3] - pose[:3]) < 0.01  # it settles, barely moving
    with pytest.raises(TeleopError, match="object_pose"):
        env.reset(seed=0, options={"object": "mug_001", "object_pose": [0.0, 0.0]})
    # a robot start of the caller's: held there; refused where it touches the object
    scene = env.unwrapped.scene
    start = scene.model.qpos0[scene.actuated_qpos].copy()
    env.reset(seed=0, options={"object": "mug_001", "object_pose": pose, "robot_qpos": start})
    scene = env.unwrapped.scene
    assert np.abs(scene.data.qpos[scene.actuated_qpos] - start).max() < 0.02
    with pytest.raises(TeleopError, match="robot_qpos"):
        env.reset(seed=0, options={"object": "mug_001", "robot_qpos": start[:3]})
    with pytest.raises(TeleopError, match="robot_qpos"):
        env.reset(seed=0, options={"object": "mug_001", "robot_qpos": "up"})
    palm = scene.data.xpos[scene.model.body("robot/palm").id]
    inside = np.r_[palm, 1.0, 0.0, 0.0, 0.0]
    with pytest.raises(TeleopError, match="into contact"):
        env.reset(seed=0, options={"object": "mug_001", "object_pose": inside, "robot_qpos": start})
    # targets_to_actions inverts action_to_targets
    a = np.linspace(-0.9, 0.9, env.action_space.shape[0]).astype(np.float32)
    back = targets_to_actions(env, env.unwrapped.action_to_targets(a))
    np.testing.assert_allclose(back, a, atol=1e-6)
    env.close()


def test_bc_trains_and_the_numpy_policy_matches_torch(made):
    import torch

    root, _ = made
    with dataset_root(root):
        data = bc.read_dataset(load_dataset(DATASET))
    assert data.obs.shape == (300, 85) and data.act.shape == (300, 30)
    policy, record_ = bc.train(data, epochs=2, progress=False, policy="absolute", chunk=1)
    assert record_["samples"] == 300 and np.isfinite(record_["loss_last"])
    obs = data.obs[:5]
    with torch.no_grad():
        expected = policy.net(
            torch.from_numpy(np.clip((obs - policy.mean) / policy.std, -bc.CLIP, bc.CLIP))
        )
    np.testing.assert_allclose(np.stack([policy(o) for o in obs]), expected.numpy(), atol=1e-5)
    # residual: the net's output plus the joint positions in action units
    env = gymnasium.make(GRASP_ID)
    u = env.unwrapped
    low, high = u.joint_range
    joints = bc.JointScale(low.astype(np.float32), high.astype(np.float32))
    residual, _ = bc.train(data, epochs=2, progress=False, joints=joints, chunk=1)
    with torch.no_grad():
        out = residual.net(
            torch.from_numpy(np.clip((obs - residual.mean) / residual.std, -bc.CLIP, bc.CLIP))
        ).numpy()
    expected = np.clip(out + joints(obs), -1, 1)
    np.testing.assert_allclose(np.stack([residual(o) for o in obs]), expected, atol=1e-5)
    # a net that outputs zero holds the hand where it is: the action of its joint positions
    for layer in residual.net:
        if isinstance(layer, torch.nn.Linear):
            torch.nn.init.zeros_(layer.weight)
            torch.nn.init.zeros_(layer.bias)
    still = bc.Policy(residual.net, residual.mean, residual.std, joints)
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(u.action_to_targets(still(obs)), obs[:30], atol=1e-5)
    env.close()
    with pytest.raises(TeleopError, match="joint ranges"):
        bc.train(data, epochs=1, progress=False)


def test_chunks_are_the_next_actions_and_the_ensemble_averages_them():
    act = np.arange(10, dtype=np.float32).reshape(5, 2)  # episodes of 3 and 2 steps
    data = bc.Data(np.zeros((5, 1), np.float32), act, [{}, {}], np.array([0, 0, 0, 1, 1]))
    chunks = bc.chunk_targets(data, 3)
    assert chunks[:, :, 0].tolist() == [[0, 2, 4], [2, 4, 4], [4, 4, 4], [6, 8, 8], [8, 8, 8]]
    # the ensemble of a step: every prediction made for it, the oldest weighted most
    import torch

    policy = bc.Policy(
        torch.nn.Sequential(torch.nn.Linear(1, 6)), np.zeros(1), np.ones(1), chunk=3, decay=0.5
    )
    calls = iter([np.full((3, 2), 0.1), np.full((3, 2), 0.4), np.full((3, 2), 0.7)])
    policy.chunk = lambda obs: next(calls)
    assert np.allclose(policy.act(None, 0), 0.1)
    w = np.exp(-0.5 * np.arange(3))
    assert np.allclose(policy.act(None, 1), (w[:2] @ [0.1, 0.4]) / w[:2].sum())
    assert np.allclose(policy.act(None, 2), (w @ [0.1, 0.4, 0.7]) / w.sum())
    calls = iter([np.full((3, 2), 0.9)])
    assert np.allclose(policy.act(None, 0), 0.9)  # step 0 forgets the last episode


def test_a_chunked_policy_predicts_its_first_action_as_torch_does(made):
    import torch

    root, _ = made
    with dataset_root(root):
        data = bc.read_dataset(load_dataset(DATASET))
    env = gymnasium.make(GRASP_ID)
    u = env.unwrapped
    low, high = u.joint_range
    joints = bc.JointScale(low.astype(np.float32), high.astype(np.float32))
    env.close()
    policy, record_ = bc.train(data, epochs=1, progress=False, joints=joints, chunk=4)
    assert record_["chunk"] == 4 and policy.net[-1].out_features == 4 * 30
    obs = data.obs[7]
    with torch.no_grad():
        out = policy.net(
            torch.from_numpy(np.clip((obs - policy.mean) / policy.std, -bc.CLIP, bc.CLIP))
        ).numpy()
    expected = np.clip(out.reshape(4, 30) + joints(obs), -1, 1)
    np.testing.assert_allclose(policy.chunk(obs), expected, atol=1e-5)
    np.testing.assert_allclose(policy(obs), expected[0], atol=1e-5)
    with pytest.raises(TeleopError, match="--chunk"):
        bc.train(data, epochs=1, progress=False, joints=joints, chunk=0)


def test_only_successful_demonstrations_and_their_copies_are_selected():
    act = np.zeros((6, 2), np.float32)
    episodes = [
        {"noise": 0.0, "demo_success": True},
        {"noise": 0.0, "demo_success": False},
        {"noise": 0.01, "demo_success": True},
    ]
    data = bc.Data(
        np.arange(12, dtype=np.float32).reshape(6, 2), act, episodes, np.array([0, 0, 1, 1, 2, 2])
    )
    chosen = data.select("successful")
    assert chosen.episode_of.tolist() == [0, 0, 2, 2] and chosen.obs[:, 0].tolist() == [0, 2, 8, 10]
    assert data.select("all") is data and len(data.demonstrations) == 2
    for e in episodes:
        e["demo_success"] = False
    with pytest.raises(TeleopError, match="no demonstration in the dataset succeeded"):
        data.select("successful")
    with pytest.raises(TeleopError, match="--episodes"):
        data.select("best")


def test_perturbed_copies_record_the_demonstrations_actions(recordings, tmp_path):
    summary = collect.collect(
        recordings[0],
        "teleop/test-dart-v0",
        source="truth",
        root=tmp_path,
        progress=False,
        noise=0.05,
        repeats=2,
    )
    assert summary["demonstrations"] == 2 and summary["perturbed"] == 4
    with dataset_root(tmp_path):
        ds = load_dataset("teleop/test-dart-v0")
        data = bc.read_dataset(ds)
        info = ds.storage.metadata["teleop_collect"]
    assert [e["noise"] for e in data.episodes] == [0.0, 0.05, 0.05] * 2
    assert [e["demo_episode"] for e in info["episodes"]] == [0, 0, 0, 3, 3, 3]
    eps = list(ds.iterate_episodes())
    for demo, copy_ in ((0, 1), (0, 2), (3, 4)):
        np.testing.assert_array_equal(eps[demo].actions, eps[copy_].actions)  # the labels
        assert not np.array_equal(eps[demo].observations, eps[copy_].observations)  # the states
    np.testing.assert_array_equal(eps[0].observations[0], eps[1].observations[0])  # one reset
    assert not np.array_equal(eps[1].observations, eps[2].observations)  # each its own noise
    assert len(data.demonstrations) == 2
    meta = ds.storage.metadata  # no author or permalink given: none recorded, none made up
    assert not {"author", "author_email", "code_permalink"} & set(meta)
    with pytest.raises(TeleopError, match="--noise"):
        collect.collect(recordings[0], "teleop/test-dart-v1", root=tmp_path, noise=-1)


def test_evaluate_gives_rates_in_0_1(bc_run, made):
    result, _ = bc_run
    assert result["seeds"] == [0, 1] and [r["seed"] for r in result["runs"]] == [0, 1]
    for run in result["runs"]:
        sets = run["evaluation"]["sets"]
        assert set(sets) == {
            "dataset_starts",
            "seen_objects_new_poses",
            "train_split_new_poses",
            "test_split",
        }
        for policies in sets.values():
            for s in policies.values():
                assert 0.0 <= s["success_rate"] <= 1.0 and s["episodes"] >= 1
    # the replay (the ceiling) runs once: it is the same for every seed
    assert set(result["runs"][0]["evaluation"]["sets"]["dataset_starts"]) == {"replay", "bc"}
    assert set(result["runs"][1]["evaluation"]["sets"]["dataset_starts"]) == {"bc"}
    assert result["replay"]["episodes"] == 2
    # the replay in fresh resets is the collection again (the env is deterministic)
    assert result["replay"]["success_rate"] == made[1]["replay_success_rate"]
    assert result["hand"] == "adroit" and result["data"]["steps"] == 300
    # the summary pools the seeds' episodes
    for set_name in ("train_split_new_poses", "test_split"):
        pooled = result["summary"][set_name]["bc"]
        per = [r["evaluation"]["sets"][set_name]["bc"] for r in result["runs"]]
        assert pooled["episodes"] == 2 and pooled["per_seed"] == [p["successes"] for p in per]
        assert pooled["successes"] == sum(p["successes"] for p in per)


def test_results_section_written_once_and_replaced(bc_run):
    result, results = bc_run
    text = results.read_text()
    assert text.count(bc.SECTION) == 1 and "## Another section\n\nkept" in text
    assert "collect (test)" in text and "--seed 0 1" in text
    head = (
        "| policy | `--seed` | dataset starts | seen objects, new poses | "
        "train-split objects | test-split objects |"
    )
    assert head in text
    replay = result["replay"]
    assert (
        f"| replay (the ceiling: the demonstrations' own actions) | – | "
        f"{replay['successes']}/2 ({replay['success_rate']:.3f}) | – | – | – |"
    ) in text
    for run in result["runs"]:
        sets = run["evaluation"]["sets"]
        assert (
            f"| bc | {run['seed']} | "
            + " | ".join(
                f"{sets[s]['bc']['successes']}/{sets[s]['bc']['episodes']}" for s in bc.SET_LABELS
            )
            + " |"
        ) in text
    assert "| bc | all 2 | " in text and "| random | all 2 | – | " in text
    assert "seed 0: MSE" in text and "seed 1: MSE" in text
    bc.write_results(results, result | {"date": "REPLACED"})
    text = results.read_text()
    assert text.count(bc.SECTION) == 1 and "Date: REPLACED" in text and "kept" in text


def test_results_are_written_only_when_asked():
    assert bc.build_parser().parse_args(["--dataset", DATASET]).results is None


def test_a_saved_policy_evaluates_as_it_did_when_trained(bc_run, made, tmp_path):
    result, _ = bc_run
    root, _ = made
    files = [Path(r["policy_file"]) for r in result["runs"]]
    assert [f.name for f in files] == ["bc-seed0.pt", "bc-seed1.pt"]
    assert all(f.is_file() for f in files) and not any(files[0].parent.glob(".*.tmp"))
    policy, info = load_policy(files[1])
    assert policy.chunk(np.zeros(85, np.float32)).shape == (10, 30)
    assert info["dataset"] == DATASET and info["training"]["seed"] == 1
    assert info["env"]["id"] == GRASP_ID and info["env"]["kwargs"]["hand"] == "adroit"
    assert info["config"] == {
        "policy": "residual",
        "obs_dim": 85,
        "act_dim": 30,
        "hidden": 256,
        "layers": 2,
        "chunk": 10,
        "decay": 0.01,
    }
    out = tmp_path / "eval.json"
    assert (
        bc.main(
            [
                "eval",
                "--policy",
                str(files[1]),
                "--root",
                str(root),
                "--eval-episodes",
                "1",
                "--json",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    again = json.loads(out.read_text())
    assert again["seeds"] == [1]  # the training seed: the same episodes
    trained = result["runs"][1]["evaluation"]["sets"]
    for set_name, policies in again["runs"][0]["evaluation"]["sets"].items():
        for pname, s in policies.items():
            expected = result["replay"] if pname == "replay" else trained[set_name][pname]
            assert s == expected, (set_name, pname)


def _policy_file(path, **change):
    """A small valid policy file, then ``change`` applied to its payload (None: key removed)."""
    import torch

    net = make_net(4, 2 * 3, hidden=5, layers=1, tanh=False)
    policy = bc.Policy(
        net,
        np.zeros(4),
        np.ones(4),
        bc.JointScale(-np.ones(2, np.float32), np.ones(2, np.float32)),
        chunk=3,
    )
    save_policy(
        path,
        policy,
        env_id=GRASP_ID,
        env_kwargs={"hand": "adroit"},
        dataset=DATASET,
        training={"seed": 0},
    )
    payload = torch.load(path, weights_only=True)
    for key, value in change.items():
        if value is None:
            payload.pop(key)
        else:
            payload[key] = value(payload[key]) if callable(value) else value
    torch.save(payload, path)
    return path


def test_bad_policy_files_are_refused_in_one_line(tmp_path, made, capsys):
    import torch

    good = _policy_file(tmp_path / "good.pt")
    policy, info = load_policy(good)
    assert info["config"]["chunk"] == 3 and policy.chunk(np.zeros(4, np.float32)).shape == (3, 2)
    cases = {
        "format": ({"format_version": 2}, "policy format 2, this code reads 1"),
        "kind": ({"kind": None}, "not a teleop.imitation.bc policy file"),
        "config": ({"config": lambda c: c | {"hidden": 0}}, "config 'hidden' must be a positive"),
        "decay": ({"config": lambda c: c | {"decay": float("nan")}}, "config 'decay'"),
        "std": ({"std": torch.zeros(4)}, "'std' must be positive"),
        "mean": ({"mean": torch.zeros(5)}, "'mean' has shape (5,), the config says (4,)"),
        "joints": ({"joint_low": None}, "'joint_low' must be a floating-point tensor"),
        "state": (
            {"state": lambda st: st | {"0.weight": torch.zeros(5, 3)}},
            "state '0.weight' has shape (5, 3), the config makes (5, 4)",
        ),
        "extra": ({"state": lambda st: st | {"9.bias": torch.zeros(1)}}, "has '9.bias'"),
        "nan": (
            {"state": lambda st: st | {"2.bias": torch.full((6,), float("nan"))}},
            "state '2.bias' must be dense, finite",
        ),
        "env": ({"env": "adroit"}, "'env' must be a dict"),
    }
    for name, (change, words) in cases.items():
        with pytest.raises(TeleopError, match=re.escape(words)):
            load_policy(_policy_file(tmp_path / f"{name}.pt", **change))
    (tmp_path / "torn.pt").write_bytes(b"PK\x03\x04 torn")
    with pytest.raises(TeleopError, match="not a loadable policy file"):
        load_policy(tmp_path / "torn.pt")
    with pytest.raises(TeleopError, match="no such policy file"):
        load_policy(tmp_path / "missing.pt")
    # a valid file of another env's sizes: refused by eval before any episode
    root, _ = made
    err = _one_line_error(bc.main, ["eval", "--policy", str(good), "--root", str(root)], capsys)
    assert "(observation 4, action 2) cannot act in teleop/test-grasp-v0's env" in err
    err = _one_line_error(bc.main, ["eval", "--policy", str(tmp_path / "mean.pt")], capsys)
    assert "mean.pt: 'mean' has shape (5,)" in err


def test_without_minari_the_error_names_the_extra(tmp_path, monkeypatch, capsys, recordings):
    monkeypatch.setitem(sys.modules, "minari", None)  # import minari now fails
    err = _one_line_error(bc.main, ["--dataset", DATASET, "--root", str(tmp_path)], capsys)
    assert "minari is not installed" in err and "pip install 'aae-teleop[imitation]'" in err
    err = _one_line_error(
        collect.main,
        ["--recordings", str(recordings[0]), "--out", DATASET, "--root", str(tmp_path)],
        capsys,
    )
    assert "pip install 'aae-teleop[imitation]'" in err


def test_make_recordings(tmp_path):
    index = make_recordings(tmp_path / "recs", 1, seed=0, time_scale=0.3, progress=False)
    files = sorted((tmp_path / "recs").glob("*.npz"))
    assert len(files) == len(index["recordings"]) == 1
    assert index["recordings"][0]["file"] == files[0].name
    assert (tmp_path / "recs" / "index.json").is_file()
    with pytest.raises(TeleopError, match="--overwrite"):
        make_recordings(tmp_path / "recs", 1, progress=False)


def _one_line_error(main, argv, capsys) -> str:
    assert run_cli(main, argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    return err


def test_bad_inputs_give_one_line_errors(tmp_path, made, reach_made, recordings, capsys):
    root, _ = made
    (tmp_path / "empty").mkdir()
    err = _one_line_error(
        collect.main,
        ["--recordings", str(tmp_path / "empty"), "--out", "teleop/x-v0", "--root", str(root)],
        capsys,
    )
    assert "no recordings" in err
    err = _one_line_error(
        collect.main, ["--recordings", str(tmp_path / "nope"), "--out", "teleop/x-v0"], capsys
    )
    assert "no such folder" in err
    err = _one_line_error(bc.main, ["--dataset", "teleop/no-such-v0", "--root", str(root)], capsys)
    assert "no Minari dataset 'teleop/no-such-v0'" in err
    err = _one_line_error(bc.main, ["--dataset", "not an id", "--root", str(root)], capsys)
    assert "Minari ids look like" in err
    # the default keeps the successful demonstrations: a hand that never closes has none
    err = _one_line_error(
        bc.main, ["--dataset", "teleop/test-reach-v0", "--root", str(reach_made)], capsys
    )
    assert "no demonstration in the dataset succeeded" in err and "--episodes all" in err
    for bad in ("-1", "nan", "x"):
        with pytest.raises(SystemExit):
            bc.main(["--dataset", DATASET, "--root", str(root), "--decay", bad])
        assert "--decay: expected a number >= 0" in capsys.readouterr().err
    err = _one_line_error(
        collect.main,
        [
            "--recordings",
            str(recordings[0]),
            "--out",
            "teleop/x-v0",
            "--root",
            str(root),
            "--seed",
            "-1",
        ],
        capsys,
    )
    assert "--seed must be >= 0" in err
    err = _one_line_error(
        collect.main,
        [
            "--recordings",
            str(recordings[0]),
            "--out",
            "teleop/x-v0",
            "--root",
            str(root),
            "--code-permalink",
            "local",
        ],
        capsys,
    )
    assert "--code-permalink 'local': give a URL" in err
    with pytest.raises(TeleopError, match="exists"):
        collect.collect(recordings[0], DATASET, root=root)  # checked before any replay


def test_an_episode_whose_simulation_diverges_is_skipped_not_saved(
    recordings, tmp_path, monkeypatch, capsys
):
    from teleop.sim import RobotScene

    env = gymnasium.make(GRASP_ID)
    scene = env.unwrapped.scene
    hold = np.tile(scene.model.qpos0[scene.actuated_qpos], (30, 1))  # the reference pose
    names = list(env.unwrapped.joint_names)
    env.close()
    replaying = {"file": None}

    def retarget(recording, *args):  # no teleop run: the reference pose held, at the start pose
        replaying["file"] = recording.name
        pose = recordings[1][int(recording.stem[-1])]
        return {
            "targets": hold,
            "joint_names": names,
            "object": "mug_001",
            "object_pose": np.asarray(pose),
            "robot_qpos": None,
            "run": {"grasp_success": None},
        }

    step = RobotScene.step

    def exploding_step(self, targets, seconds):  # rec_1's replay blows up 2 s in
        if replaying["file"] == "rec_1.npz" and self.data.time > 2.0:
            self.data.qvel[:] = 1e12
        return step(self, targets, seconds)

    monkeypatch.setattr(collect, "retarget", retarget)
    monkeypatch.setattr(RobotScene, "step", exploding_step)
    dataset_id = "teleop/test-diverged-v0"
    summary = collect.collect(
        recordings[0], dataset_id, source="truth", root=tmp_path, progress=False
    )
    assert summary["episodes"] == 1 and summary["skipped"] == summary["diverged"] == 1
    err = capsys.readouterr().err
    assert "skipped rec_1.npz: the replay's simulation diverged at step" in err
    assert "mjWARN_BADQVEL" in err and "not saved as data" in err
    with dataset_root(tmp_path):
        ds = load_dataset(dataset_id)
    assert ds.total_episodes == 1 and ds.total_steps == summary["steps"] == 150
    for ep in ds.iterate_episodes():
        assert not np.any(ep.infos["diverged"]) and np.isfinite(ep.observations).all()
        assert ep.truncations[-1] and ep.truncations.sum() == 1
    info = ds.storage.metadata["teleop_collect"]
    assert [e["file"] for e in info["episodes"]] == ["rec_0.npz"]
    assert [(s["file"], s["diverged"]) for s in info["skipped"]] == [("rec_1.npz", True)]


def test_the_targets_start_at_the_frame_the_run_brought_the_robot_to_the_hand(
    recordings, monkeypatch
):
    """The frames before ``robot_start_frame`` (the run's robot waited at its reference pose)
    are not replayed, and ``robot_qpos`` is the first target replayed."""
    import teleop.run as run_module

    names, stamps = ["robot/a", "robot/b"], np.arange(30) / 30.0
    targets = np.stack([np.arange(30.0), -np.arange(30.0)], axis=1)

    def fake_run(recording, hand, out, **kwargs):
        Path(out).mkdir(parents=True)
        np.savez(
            Path(out) / "trajectory.npz",
            robot_target=targets,
            robot_joint_names=np.array(names),
            timestamps=stamps,
        )
        return {"object": "mug_001", "robot_start_frame": 3}

    monkeypatch.setattr(run_module, "run", fake_run)
    r = collect.retarget(recordings[0] / "rec_0.npz", "adroit", "truth", None)
    assert r["targets"][0] == pytest.approx([3.0, -3.0]) and len(r["targets"]) == 27
    assert r["robot_qpos"] == pytest.approx([3.0, -3.0])
