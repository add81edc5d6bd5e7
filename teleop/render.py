"""Off-screen pictures of a teleop run: panels and an MP4.

MuJoCo renders with OSMesa by default (``MUJOCO_GL=osmesa``, set in ``teleop``; ``egl`` where
asked). The run video puts three panels side by side: the depth input with the estimated
skeleton, the reconstructed clean hand (the Augmented Autoencoder's FoldingNet output) over the
input cloud, and the robot grasping, seen by one of the scene's cameras. MP4s are H.264 through
``imageio-ffmpeg`` (its bundled ffmpeg).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from PIL import Image, ImageDraw

from estimator.camera import Intrinsics, depth_mm_to_m
from estimator.skeleton import BONES, finger_of

FINGER_COLOURS = {
    "thumb": (230, 80, 60),
    "index": (240, 180, 40),
    "middle": (90, 200, 90),
    "ring": (60, 160, 230),
    "little": (170, 100, 220),
    None: (250, 250, 250),
}


def shade_depth(
    depth_m: np.ndarray, near: float | None = None, far: float | None = None
) -> np.ndarray:
    """Grey shading of metric depth (nearer is brighter), (H, W, 3) uint8; black = no reading."""
    valid = depth_m > 0
    out = np.zeros((*depth_m.shape, 3), dtype=np.uint8)
    if not valid.any():
        return out
    near = float(depth_m[valid].min()) if near is None else near
    far = float(depth_m[valid].max()) if far is None else far
    v = 1.0 - np.clip((depth_m - near) / max(far - near, 1e-6), 0, 1)
    out[valid] = (40 + 215 * v[valid, None]).astype(np.uint8)
    return out


def draw_skeleton(
    image: np.ndarray, joints_cam: np.ndarray, intrinsics: Intrinsics, width: int = 2
) -> np.ndarray:
    """Bones of ``joints_cam`` (21, 3) projected onto ``image``, coloured per finger."""
    pil = Image.fromarray(image)
    draw = ImageDraw.Draw(pil)
    uv = intrinsics.project(np.asarray(joints_cam, dtype=np.float64))
    for a, b in BONES:
        draw.line([tuple(uv[a]), tuple(uv[b])], fill=FINGER_COLOURS[finger_of(b)], width=width)
    for j, (u, v) in enumerate(uv):
        r = 2
        draw.ellipse([u - r, v - r, u + r, v + r], fill=FINGER_COLOURS[finger_of(j)])
    return np.asarray(pil)


def cloud_panel(
    points_cam: np.ndarray,
    intrinsics: Intrinsics,
    background: np.ndarray | None = None,
    colour=(90, 220, 255),
    radius: int = 1,
) -> np.ndarray:
    """Camera-frame points drawn as dots on ``background`` (default black)."""
    h, w = intrinsics.height, intrinsics.width
    image = np.zeros((h, w, 3), np.uint8) if background is None else background.copy()
    if len(points_cam):
        uv = np.round(intrinsics.project(np.asarray(points_cam, np.float64))).astype(int)
        for du in range(-radius + 1, radius):
            for dv in range(-radius + 1, radius):
                u, v = uv[:, 0] + du, uv[:, 1] + dv
                ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
                image[v[ok], u[ok]] = colour
    return image


def label(image: np.ndarray, text: str) -> np.ndarray:
    pil = Image.fromarray(image)
    ImageDraw.Draw(pil).text((6, 4), text, fill=(255, 255, 255))
    return np.asarray(pil)


def add_skeleton(
    scene: mujoco.MjvScene, joints_world: np.ndarray, radius: float = 0.004, alpha: float = 0.9
) -> None:
    """Bones of ``joints_world`` (21, 3) as capsules in a MuJoCo scene (after
    ``update_scene``), coloured per finger."""
    joints = np.asarray(joints_world, dtype=np.float64)
    for a, b in BONES:
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        rgba = np.r_[np.array(FINGER_COLOURS[finger_of(b)]) / 255.0, alpha].astype(np.float32)
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
        )
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, joints[a], joints[b])
        scene.ngeom += 1


def look_at_camera(
    lookat: np.ndarray, distance: float = 0.45, azimuth: float = 135.0, elevation: float = -30.0
) -> mujoco.MjvCamera:
    """A free camera looking at a world point."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
    return cam


class SceneCamera:
    """RGB frames of a model from one of its cameras (close it, or use ``with``)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera: str | mujoco.MjvCamera = "front",
        transparent: bool = False,
    ):
        self.camera = camera
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        self.option = mujoco.MjvOption()
        self.option.flags[mujoco.mjtVisFlag.mjVIS_TRANSPARENT] = transparent

    def render(self, data: mujoco.MjData, skeleton: np.ndarray | None = None) -> np.ndarray:
        """An RGB frame (H, W, 3); ``skeleton`` (21, 3) world joints are drawn into it."""
        self._renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        if skeleton is not None:
            add_skeleton(self._renderer.scene, skeleton)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> SceneCamera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class VideoWriter:
    """H.264 MP4 frames, written as they come (``append``), finished by ``close``."""

    def __init__(self, path: str | Path, fps: float, width: int, height: int):
        import imageio_ffmpeg

        self._gen = imageio_ffmpeg.write_frames(
            str(path),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            macro_block_size=2,
            quality=7,
            ffmpeg_log_level="error",
        )
        self._gen.send(None)
        self.size = (width, height)

    def append(self, frame: np.ndarray) -> None:
        if frame.shape[1::-1] != self.size:
            raise ValueError(
                f"frame is {frame.shape[1]}x{frame.shape[0]}, video is "
                f"{self.size[0]}x{self.size[1]}"
            )
        self._gen.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        if self._gen is not None:
            self._gen.close()
            self._gen = None


PANEL = (320, 240)  # width, height of each panel of a run video


class RunVideo:
    """The video of a teleop run (module docstring): per frame, the depth input with the
    estimated skeleton | the reconstructed clean hand over the input cloud (or the true joints)
    | the robot, seen by the scene's camera; ``close`` finishes the file."""

    def __init__(
        self, path: str | Path, fps: float, model: mujoco.MjModel, intrinsics: Intrinsics, hand: str
    ):
        self.intrinsics, self.hand = intrinsics, hand
        self._writer = VideoWriter(path, fps, 3 * PANEL[0], PANEL[1])
        self._camera = SceneCamera(model, *PANEL)

    def add(
        self,
        depth_mm: np.ndarray,
        seen,
        time_s: float,
        held: bool,
        data: mujoco.MjData,
        contacts: int,
    ) -> None:
        """One frame: the recorded depth (H, W) uint16 mm, what perception made of it (a
        ``teleop.perception.Percept``), whether the robot held its pose, the scene's state."""
        intr, joints, pose = self.intrinsics, seen.joints_cam, seen.pose
        left = shade_depth(depth_mm_to_m(depth_mm))
        if joints is not None:
            left = draw_skeleton(left, joints, intr)
        middle = np.zeros_like(left)
        if pose is not None:
            middle = cloud_panel(pose.points, intr, colour=(90, 90, 90))
            middle = cloud_panel(pose.reconstruction, intr, middle, (90, 220, 255), 2)
        elif joints is not None:
            middle = draw_skeleton(middle, joints, intr)
        right = self._camera.render(data)
        panels = [
            label(_fit(left), f"depth + estimate  t={time_s:.2f}s" + ("  HELD" if held else "")),
            label(_fit(middle), "reconstructed clean hand" if pose is not None else "true joints"),
            label(right, f"{self.hand}  contacts {contacts}"),
        ]
        self._writer.append(np.concatenate(panels, axis=1))

    def close(self) -> None:
        self._writer.close()
        self._camera.close()


def _fit(image: np.ndarray) -> np.ndarray:
    """An image resized to the panel size."""
    if image.shape[1::-1] == PANEL:
        return image
    return np.asarray(Image.fromarray(image).resize(PANEL))


__all__ = [
    "PANEL",
    "RunVideo",
    "SceneCamera",
    "VideoWriter",
    "add_skeleton",
    "cloud_panel",
    "draw_skeleton",
    "label",
    "look_at_camera",
    "shade_depth",
]
