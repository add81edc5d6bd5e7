"""Interacting samples: the synthetic hand holds an object it grasped in physics.

Per sample: an object of the split, a hand shape, a grasp (``estimator.synth.grasp``) that must
hold under gravity with under 2 mm of interpenetration, then a view (as for clean samples). The
grasp is rendered twice from that view: hand and object together, unsegmented, as a depth camera
sees them (the input ``points``), and the hand alone (``clean_points``: the ground truth of the
clean hand that SynthHands lacks). ``is_object`` labels the input points that the object, not
the hand, produced (where the two noise-free renders differ).

Rendering uses one model per process holding the hand and every object of the split as hidden
mocap bodies; the object of a sample is shown (its geom group switched on) and posed, so one GL
context serves all objects. Physics uses one small model per object (hand + that object).

The shard keys it adds (``clean_points``, ``is_object``, the object's id, pose, penetration
and contacts) are in ``estimator.shards``' table.
"""

from __future__ import annotations

from typing import Final

import mujoco
import numpy as np

from estimator.errors import EstimatorError
from estimator.geometry import quat_from_matrix, sample_indices
from estimator.objects import OBJECT_GEOM_GROUP, open_library
from estimator.preprocess import CropConfig, hand_points
from estimator.synth.grasp import GraspSimulator
from estimator.synth.hand import (
    PALM_CENTRE,
    HandModel,
    HandShape,
    build_hand_spec,
)
from estimator.synth.render import DepthNoise, DepthRenderer, add_depth_camera, hand_window
from estimator.synth.sampler import GenerateConfig, ShardMaker, fits_image
from estimator.synth.views import ViewSampler

HIDDEN_GROUP: Final = 5  # objects not in the current sample


class InteractingSampler(ShardMaker):
    """Interacting samples in one process (see the module docstring)."""

    MIN_POINTS: Final = 256
    MAX_ATTEMPTS: Final = 60
    LABEL_TOLERANCE: Final = 0.001  # metres: input depth this much nearer than the hand = object

    def __init__(self, config: GenerateConfig):
        self.config = config
        self.camera = config.camera
        self.library = open_library(config.objects)
        self.names = self.library.names(config.split)
        if not self.names:
            raise EstimatorError(f"the {self.library.source} library has no {config.split} objects")
        spec = build_hand_spec()
        add_depth_camera(spec, self.camera)
        for i, name in enumerate(self.names):
            self.library.get(name).add_to_spec(
                spec, f"obj{i}", mocap=True, group=HIDDEN_GROUP, collide=False
            )
        self.hand = HandModel(spec=spec)
        m = self.hand.model
        self._object_geoms = []
        self._mocap = []
        for i in range(len(self.names)):
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"obj{i}")
            self._object_geoms.append(np.nonzero(m.geom_bodyid == body)[0])
            self._mocap.append(int(m.body_mocapid[body]))
        self.renderer = DepthRenderer(m, config.window, config.window)
        self.renderer.scene_option.geomgroup[OBJECT_GEOM_GROUP] = 1
        self.renderer.scene_option.geomgroup[HIDDEN_GROUP] = 0
        self.grasps = GraspSimulator(cache_size=len(self.names))
        self.views = ViewSampler(egocentric_probability=config.egocentric_probability)
        self.noise = DepthNoise() if config.noise else None
        self.crop = CropConfig()

    def shard_metadata(self) -> dict[str, np.ndarray]:
        return {
            "object_names": np.array(self.names),
            "object_categories": np.array([self.library.get(n).category for n in self.names]),
            "object_source": np.array(self.library.source),
        }

    def _show(self, index: int | None) -> None:
        """Show object ``index`` only (None: no object)."""
        groups = self.hand.model.geom_group
        for geoms in self._object_geoms:
            groups[geoms] = HIDDEN_GROUP
        if index is not None:
            groups[self._object_geoms[index]] = OBJECT_GEOM_GROUP

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        cfg = self.config
        for _ in range(self.MAX_ATTEMPTS):
            index = int(rng.integers(len(self.names)))
            obj = self.library.get(self.names[index])
            shape = HandShape.sample(rng)
            grasp, _ = self.grasps.grasp(obj, shape, rng)
            if not grasp.held:
                continue
            view = self.views.sample(rng, self.camera)
            rotation = view.rotation  # camera_from_hand
            translation = view.palm_centre - rotation @ (PALM_CENTRE * shape.scale)
            # Pose the render model: the hand in the camera frame, the object with it.
            self.hand.set_shape(shape)
            self.hand.set_pose(grasp.angles, translation, quat_from_matrix(rotation))
            obj_pos = rotation @ grasp.object_pose[:3] + translation
            obj_rot = np.empty(9)
            mujoco.mju_quat2Mat(obj_rot, grasp.object_pose[3:])
            obj_quat = quat_from_matrix(rotation @ obj_rot.reshape(3, 3))
            mocap = self._mocap[index]
            self.hand.data.mocap_pos[mocap] = obj_pos
            self.hand.data.mocap_quat[mocap] = obj_quat
            mujoco.mj_kinematics(self.hand.model, self.hand.data)
            joints = self.hand.keypoints()
            if not fits_image(self.camera, joints):
                continue
            center = joints.mean(axis=0).astype(np.float64)
            window = hand_window(self.camera, center, self.crop.half_extent, joints, cfg.window)
            if window is None:
                continue
            self._show(index)
            both = self.renderer.render(self.hand.data, window.intrinsics)
            self._show(None)
            alone = self.renderer.render(self.hand.data, window.intrinsics)
            on_object = (both > 0) & ((alone == 0) | (both < alone - self.LABEL_TOLERANCE))
            if self.noise is not None:
                both = self.noise.apply(both, rng)
                alone = self.noise.apply(alone, rng)
            try:
                seen = hand_points(both, window.intrinsics, center=center, config=self.crop)
                clean = hand_points(alone, window.intrinsics, center=center, config=self.crop)
            except EstimatorError:
                continue
            if len(clean.points) < self.MIN_POINTS or len(seen.points) < self.MIN_POINTS:
                continue
            labels = on_object[seen.pixels[:, 0], seen.pixels[:, 1]]
            if labels.all():
                continue
            pick = sample_indices(len(seen.points), cfg.points, rng)
            pick_clean = sample_indices(len(clean.points), cfg.points, rng)
            return {
                "points": seen.points[pick],
                "clean_points": clean.points[pick_clean],
                "is_object": labels[pick],
                "joints": joints,
                "num_points": np.int32(len(seen.points)),
                "crop_center": center.astype(np.float32),
                "shape": shape.as_array(),
                "angles": grasp.angles.astype(np.float32),
                "wrist_pose": np.concatenate([translation, quat_from_matrix(rotation)]).astype(
                    np.float32
                ),
                "family": np.int8(grasp.family),
                "blend_family": np.int8(-1),
                "blend": np.float32(0.0),
                "view": np.int8(view.kind),
                "object_id": np.int16(index),
                "object_pose": np.concatenate([obj_pos, obj_quat]).astype(np.float32),
                "penetration": np.float32(grasp.penetration),
                "contacts": np.int16(grasp.contacts),
            }
        raise EstimatorError(
            f"no held grasp in {self.MAX_ATTEMPTS} attempts on the "
            f"{self.config.split} objects of {self.library.source}"
        )

    def close(self) -> None:
        self.renderer.close()


__all__ = ["InteractingSampler"]
