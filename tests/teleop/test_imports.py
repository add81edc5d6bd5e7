"""What the robot side imports: the objects package, never the synthetic-data generator."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import trimesh

PROGRAM = """
import json, sys

import gymnasium
import numpy as np

import teleop.envs

env = gymnasium.make("teleop/GraspImitation-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
after_env = sorted(sys.modules)

import teleop.grasp_eval
import teleop.recording
import teleop.run
from teleop.sim import RobotScene

named = {"object": {"name": "mug_001", "category": "mug"}}
assert teleop.recording.recorded_object(named).name == "mug_001"
assert teleop.recording.recorded_object({}, sys.argv[1]).category == "mesh"
scene = RobotScene("adroit")
q = scene.data.qpos[scene.actuated_qpos].copy()
grasp = teleop.grasp_eval.Grasp("adroit", "box_001", np.array([0.3, 0.3, 0.06, 1, 0, 0, 0.0]),
                                tuple(scene.joint_names), q, q, "test")
teleop.grasp_eval.evaluate(grasp, duration=0.1)
print(json.dumps({"env": after_env, "all": sorted(sys.modules)}))
"""


def _synth(modules: list[str]) -> list[str]:
    return [m for m in modules if m == "estimator.synth" or m.startswith("estimator.synth.")]


def test_the_env_run_and_grasp_eval_load_objects_without_the_data_generator(tmp_path):
    mesh = tmp_path / "brick.obj"
    trimesh.creation.box(extents=(0.05, 0.08, 0.05)).export(mesh)
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(PROGRAM), str(mesh)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "HOME": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stderr
    modules = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "estimator.objects" in modules["env"]
    assert "torch" not in modules["env"]  # the objects need no part of the estimator's network
    assert _synth(modules["env"]) == [] and _synth(modules["all"]) == []
