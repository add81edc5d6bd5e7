"""The main job: a depth recording of a hand grasping an object in, a robot hand grasping it out.

    python -m teleop.run --input assets/recordings/demo.npz --out runs/demo
    python -m teleop.run --input rec.npz --hand quad16 --source truth --overwrite

Per frame (in the recording's own time, ``dt`` from its timestamps):

1. **see**: the table plane (world z below ``TABLE_CUT``, known from ``camera_to_world``) is cut
   from the depth, as a calibrated tabletop rig does;
2. **estimate**: the Augmented Autoencoder (``estimator.infer``, the shipped checkpoint by
   default) finds the hand, cropping around the last estimate's centroid when there is one;
   ``--source truth`` uses the recording's true joints instead (the upper bound);
3. **retarget**: the joints, moved to the world, go to ``teleop.retarget`` (a frame without a
   hand, or under ``--min-confidence``, holds the last robot pose and counts in ``frames_held``);
4. **simulate**: the robot scene (``teleop.sim``: table, robot, the recording's object at its
   first recorded pose) steps ``dt`` under position control. A step that diverges (NaN state,
   exploding contacts: ``RobotScene``) puts the scene back into its last good state, and the frame
   is flagged ``diverged`` and counted in ``diverged_steps``.

The run folder (written whole under a temporary name and renamed into place, so that a failed
run leaves nothing; an existing one is refused without ``--overwrite``):

==================  ==========================================================================
``video.mp4``       depth + estimated skeleton | reconstructed clean hand | robot (off-screen)
``trajectory.npz``  per frame: ``joints`` (T,21,3) estimated, camera frame (NaN when none),
                    ``confidence`` (T,), ``held`` (T,), ``robot_qpos`` (T,n) the actuated
                    joints as simulated and ``robot_target`` (T,n) as commanded (names in
                    ``robot_joint_names``),
                    ``object_pose`` (T,7), ``contacts`` (T,), ``diverged`` (T,) the frame's
                    step diverged (its state is the last good one), ``timestamps`` (T,)
``metrics.json``    ``pose_error_mm`` (mean and per frame, when the recording has truth),
                    ``fingertip_retarget_error_mm``, ``grasp_success``, ``object_lift_m``,
                    ``frames``, ``frames_held``, ``diverged_steps``, ``loop_fps``,
                    ``render_fps``, and the settings
==================  ==========================================================================

``grasp_success``: the object rose at least ``LIFT_SUCCESS`` above where it rested and the robot
still touches it at the end. ``loop_fps`` counts estimate + retarget + physics per frame (no
video); ``render_fps`` the video's rendering and encoding per frame.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

from estimator.camera import Intrinsics
from estimator.errors import EstimatorError
from estimator.skeleton import TIPS
from teleop import TeleopError

TABLE_CUT = 0.008  # m above the table top: depth below this is the table
LIFT_SUCCESS = 0.05  # m
# Below this the frame holds. On the mug recording, grasp frames (an object in the crop: points
# no hand explains) read 0.2-0.3 at about 20 mm error; frames read 0.06-0.10 at about 40 mm.
MIN_CONFIDENCE = 0.1
# Fingertip targets closed past the human's towards their centroid (m). 0: at 1.5 cm, the
# earlier default, truth-driven runs lifted 1 of 10 recordings instead of 4 (RESULTS.md).
SQUEEZE = 0.0
PANEL = (320, 240)


def _object_for(meta: dict, mesh: str | None = None):
    """The recording's object: ``mesh`` (a file the user named) if given, else the procedural
    object named in ``meta``, else None (the robot then grasps at nothing)."""
    from teleop.record_synthetic import load_object

    if mesh is not None:
        return load_object(None, mesh)
    entry = meta.get("object")
    name = entry.get("name") if isinstance(entry, dict) else None
    if not name or entry.get("category") == "mesh":
        return None  # a mesh object needs --object-mesh: a recording never names files to read
    from estimator.synth.objects import ObjectLibrary

    library = ObjectLibrary.procedural()
    return library.get(name) if name in library.names() else None


def cut_table(depth_m: np.ndarray, intrinsics: Intrinsics, cam_to_world: np.ndarray,
              height: float = TABLE_CUT) -> np.ndarray:
    """Depth with every reading at world z < ``height`` removed (set to 0)."""
    return np.where(depth_m * _height_rate(intrinsics, cam_to_world, depth_m.shape)
                    + cam_to_world[2, 3] >= height, depth_m, 0.0).astype(np.float32)


@lru_cache(maxsize=4)
def _height_rate_cached(fx, fy, cx, cy, r20, r21, r22, h, w) -> np.ndarray:
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return (r20 * (u - cx) / fx + r21 * (v - cy) / fy + r22).astype(np.float32)


def _height_rate(intrinsics: Intrinsics, cam_to_world: np.ndarray, shape) -> np.ndarray:
    """World height per metre of depth along each pixel's ray (H, W): world z = depth * this
    + the camera's height."""
    r = cam_to_world[2, :3]
    return _height_rate_cached(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
                               float(r[0]), float(r[1]), float(r[2]), *shape)


def _atomic_folder(out: Path, overwrite: bool):
    """A temporary folder beside ``out``; ``commit()`` renames it into place."""
    if out.exists() and not overwrite:
        raise TeleopError(f"{out} exists: pass --overwrite to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in out.parent.glob(f".{out.name}.*.tmp"):  # left by a run that was killed
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))

    def commit() -> None:
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}.tmp")  # swept if killed
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)

    return tmp, commit


def run(input_path: str, hand: str = "adroit", out: str | None = None, video: bool = True,
        source: str = "estimate", overwrite: bool = False, checkpoint: str | None = None,
        min_confidence: float = MIN_CONFIDENCE, progress: bool = True,
        squeeze: float = SQUEEZE, object_mesh: str | None = None) -> dict:
    from teleop.recording import first_object_pose, load_recording

    if source not in ("estimate", "truth"):
        raise TeleopError(f"--source must be estimate or truth, not {source!r}")
    if not 0.0 <= min_confidence <= 1.0:  # NaN too: it would hold every frame
        raise TeleopError(f"--min-confidence must be in [0, 1], not {min_confidence}")
    if not 0.0 <= squeeze < 0.1:
        raise TeleopError(f"--squeeze must be in [0, 0.1) m, not {squeeze}")
    rec = load_recording(input_path)
    if rec.camera_to_world is None:
        raise TeleopError(f"{input_path}: camera_to_world is missing: the robot needs the hand "
                          "in the table's frame")
    if source == "truth" and rec.joints is None:
        raise TeleopError(f"{input_path}: --source truth needs the recording's joints")
    first_object_pose(rec.meta, input_path)  # a malformed object pose fails before any work
    out_dir = Path(out) if out else Path("runs") / Path(input_path).stem
    tmp, commit = _atomic_folder(out_dir, overwrite)
    try:
        metrics = _run(rec, tmp, hand, video, source, checkpoint, min_confidence, progress,
                       squeeze, object_mesh)
        metrics["input"] = str(input_path)
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
        commit()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    metrics["out"] = str(out_dir)
    return metrics


def _run(rec, folder: Path, hand: str, video: bool, source: str, checkpoint: str | None,
         min_confidence: float, progress: bool, squeeze: float,
         object_mesh: str | None = None) -> dict:
    from estimator.io import write_npz
    from teleop.hands import load_robot
    from teleop.recording import first_object_pose
    from teleop.render import (
        SceneCamera,
        VideoWriter,
        cloud_panel,
        draw_skeleton,
        label,
        shade_depth,
    )
    from teleop.retarget import Retargeter
    from teleop.sim import RobotScene

    intr = rec.intrinsics_obj()
    c2w = rec.camera_to_world
    r_wc, t_wc = c2w[:3, :3], c2w[:3, 3]
    estimator = None
    if source == "estimate":
        from estimator.infer import HandPoseEstimator

        # one frame at a time: one thread is as fast, and never waits on busy cores
        estimator = HandPoseEstimator.from_checkpoint(checkpoint, threads=1)
    obj = _object_for(rec.meta, object_mesh)
    scene = RobotScene(hand, obj, first_object_pose(rec.meta) if obj is not None else None)
    robot = load_robot(hand)
    retargeter = Retargeter(robot, min_confidence=min_confidence, squeeze=squeeze)
    index = scene.qpos_index(robot.model)
    robot_q = scene.actuated_qpos

    T = rec.frames
    dts = np.diff(rec.timestamps, prepend=rec.timestamps[0] - (1 / (rec.fps or 30.0)))
    est = np.full((T, 21, 3), np.nan, np.float32)
    conf = np.full(T, np.nan, np.float32)
    held = np.zeros(T, bool)
    qpos = np.zeros((T, len(robot_q)))
    target = np.zeros((T, len(robot_q)))
    obj_pose = np.full((T, 7), np.nan)
    contacts = np.zeros(T, np.int32)
    tip_err = []
    diverged = np.zeros(T, bool)
    loop_s, render_s = 0.0, 0.0
    writer = camera = None
    if video:
        writer = VideoWriter(folder / "video.mp4", rec.fps or 30.0, 3 * PANEL[0], PANEL[1])
        camera = SceneCamera(scene.model, *PANEL)
    center = None
    try:
        for t in tqdm(range(T), desc="teleop", disable=not progress, dynamic_ncols=True):
            t0 = time.perf_counter()
            pose = None
            if source == "truth":
                joints_cam, confidence = rec.joints[t].astype(np.float64), None
            else:
                depth = cut_table(rec.depth[t].astype(np.float32) / 1000.0, intr, c2w)
                try:
                    pose = estimator.predict(depth, intr, center)
                except EstimatorError:
                    pose = None
                if pose is None and center is not None:  # lost it: look again from scratch
                    try:
                        pose = estimator.predict(depth, intr, None)
                    except EstimatorError:
                        pose = None
                joints_cam = None if pose is None else pose.joints.astype(np.float64)
                confidence = None if pose is None else pose.confidence
            if joints_cam is not None:
                est[t] = joints_cam
                conf[t] = np.nan if confidence is None else confidence
                center = joints_cam.mean(axis=0)
            world = None if joints_cam is None else joints_cam @ r_wc.T + t_wc
            result = retargeter.step(world, float(dts[t]), confidence)
            held[t] = result.held
            target[t] = result.qpos[index]
            diverged[t] = not scene.step(result.qpos[index], float(dts[t]))
            loop_s += time.perf_counter() - t0
            if world is not None and not result.held:
                tip_err.append(retargeter.fingertip_error(world))
            qpos[t] = scene.data.qpos[robot_q]
            obj_pose[t] = scene.object_pose()
            contacts[t] = scene.contacts().count
            if writer is not None:
                t1 = time.perf_counter()
                left = shade_depth(rec.depth[t].astype(np.float32) / 1000.0)
                if joints_cam is not None:
                    left = draw_skeleton(left, joints_cam, intr)
                middle = np.zeros_like(left)
                if pose is not None:
                    middle = cloud_panel(pose.points, intr, colour=(90, 90, 90))
                    middle = cloud_panel(pose.reconstruction, intr, middle, (90, 220, 255), 2)
                elif joints_cam is not None:
                    middle = draw_skeleton(middle, joints_cam, intr)
                right = camera.render(scene.data)
                panels = [label(_fit(left), f"depth + estimate  t={rec.timestamps[t]:.2f}s"
                                + ("  HELD" if held[t] else "")),
                          label(_fit(middle), "reconstructed clean hand" if pose is not None
                                else "true joints"),
                          label(right, f"{hand}  contacts {contacts[t]}")]
                writer.append(np.concatenate(panels, axis=1))
                render_s += time.perf_counter() - t1
    finally:
        if writer is not None:
            writer.close()
        if camera is not None:
            camera.close()

    write_npz(folder / "trajectory.npz", {
        "timestamps": rec.timestamps, "joints": est, "confidence": conf, "held": held,
        "robot_qpos": qpos, "robot_target": target,
        "robot_joint_names": np.array(scene.joint_names),
        "object_pose": obj_pose, "contacts": contacts, "diverged": diverged}, compress=True)
    metrics: dict = {"hand": hand, "source": source, "frames": int(T),
                     "frames_held": int(held.sum()), "diverged_steps": int(diverged.sum()),
                     "min_confidence": min_confidence, "squeeze_m": squeeze,
                     "loop_fps": round(T / loop_s, 1) if loop_s > 0 else None,
                     "render_fps": round(T / render_s, 1) if render_s > 0 else None}
    if rec.joints is not None:
        per_frame = np.linalg.norm(est - rec.joints, axis=-1).mean(axis=1) * 1000.0
        seen = np.isfinite(per_frame)
        metrics["pose_error_mm"] = {
            "mean": round(float(per_frame[seen].mean()), 2) if seen.any() else None,
            "fingertips_mean": round(float(np.linalg.norm(
                est[seen][:, list(TIPS)] - rec.joints[seen][:, list(TIPS)], axis=-1).mean()
                * 1000.0), 2) if seen.any() else None,
            "per_frame": [None if not s else round(float(e), 2)
                          for e, s in zip(per_frame, seen, strict=True)]}
    metrics["fingertip_retarget_error_mm"] = (round(1000 * float(np.mean(tip_err)), 2)
                                              if tip_err else None)
    if obj is not None:
        rise = obj_pose[:, 2] - scene.object_start[2]
        metrics["object"] = obj.name
        metrics["object_lift_m"] = round(float(np.nanmax(rise)), 4)
        metrics["grasp_success"] = bool(np.nanmax(rise) >= LIFT_SUCCESS
                                        and rise[-1] >= LIFT_SUCCESS and contacts[-1] > 0)
    else:
        metrics["object"], metrics["grasp_success"] = None, None
    return metrics


def _fit(image: np.ndarray) -> np.ndarray:
    """An image resized to the panel size."""
    if image.shape[1::-1] == PANEL:
        return image
    from PIL import Image

    return np.asarray(Image.fromarray(image).resize(PANEL))


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser

    p = ArgumentParser(prog="python -m teleop.run", description=__doc__.split("\n")[0])
    p.add_argument("--input", required=True, help="a recording .npz or a folder of depth PNGs")
    p.add_argument("--hand", default="adroit", help="a robot hand of assets/hands or a TOML file")
    p.add_argument("--out", default=None, help="run folder (default runs/<input name>)")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--source", default="estimate", help="estimate (default) or truth")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder")
    p.add_argument("--checkpoint", default=None, help="estimator checkpoint (default: shipped)")
    p.add_argument("--min-confidence", type=float, default=MIN_CONFIDENCE,
                   help="frames under this confidence hold the robot's pose")
    p.add_argument("--squeeze", type=float, default=SQUEEZE,
                   help="metres the fingertip targets close past the human's (grip force)")
    p.add_argument("--object-mesh", default=None,
                   help="the mesh of a recording made with record_synthetic --object-mesh")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    metrics = run(args.input, args.hand, args.out, not args.no_video, args.source,
                  args.overwrite, args.checkpoint, args.min_confidence, not args.quiet,
                  args.squeeze, args.object_mesh)
    summary = {k: v for k, v in metrics.items() if k != "pose_error_mm"}
    if "pose_error_mm" in metrics:
        summary["pose_error_mm"] = metrics["pose_error_mm"]["mean"]
    print(json.dumps(summary))
    if metrics.get("out") and (Path(metrics["out"]) / "video.mp4").exists():
        print(f"video: {Path(metrics['out']) / 'video.mp4'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    from teleop.cli import run as run_cli

    sys.exit(run_cli(main))
