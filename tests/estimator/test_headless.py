"""Rendering stays headless whatever the estimator's modules were imported first."""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
import sys
import estimator.infer
assert "mujoco" not in sys.modules, "inference imported MuJoCo"
from estimator.synth.sampler import GenerateConfig, Sampler, sample_rng
with Sampler(GenerateConfig(count=1)) as s:
    assert s.sample(sample_rng(0, 0, 0))["points"].shape == (1024, 3)
"""


def test_inference_then_rendering_without_mujoco_gl_set():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
