"""Fixtures shared by the teleop tests."""

from __future__ import annotations

import pytest

from estimator.objects import load_object
from teleop.record_synthetic import record
from teleop.recording import save_recording


@pytest.fixture(scope="session")
def short_recording(tmp_path_factory):
    """About 30 frames of the hand reaching for, grasping and lifting a mug."""
    path = tmp_path_factory.mktemp("rec") / "short.npz"
    save_recording(record(load_object("mug_001", None), seed=0, time_scale=0.3), path)
    return path
