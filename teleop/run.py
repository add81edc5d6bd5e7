"""The main job: a depth recording of a hand grasping an object in, a robot hand grasping it out.

    python -m teleop.run --input assets/recordings/demo.npz --out runs/demo
    python -m teleop.run --input rec.npz --hand quad16 --source truth --overwrite

Per frame (in the recording's own time, ``dt`` from its timestamps), one stage after another:

1. **see** (``teleop.perception``): the table plane (world z below ``TABLE_CUT``, known from
   ``camera_to_world``) is cut from the depth, as a calibrated tabletop rig does;
2. **estimate** (``teleop.perception``): the Augmented Autoencoder (``estimator.infer``, the
   shipped checkpoint by default) finds the hand, cropping around the last estimate's centroid
   when there is one, and the joints move to the world; ``--source truth`` uses the recording's
   true joints instead (the upper bound); ``--separation grow`` (the default; ``none`` turns it
   off) keeps only the
   crop's surfaces connected to the last estimate's palm (``estimator.separation``);
3. **retarget**: the world joints go to ``teleop.retarget`` (a frame without a hand, or under
   ``--min-confidence``, holds the last robot pose and counts in ``frames_held``; a frame
   under ``--shape-confidence`` keeps the hand's shape from the last frame at or over it, moved
   with the palm, and counts in ``frames_shape_held``: ``teleop.perception.ShapeHold``; where
   two of its fingertips come near the simulated object, the estimated hand is moved, at most
   ``--contact-snap`` metres, to put them on its surface, and until the grip engages no
   fingertip is put in it: ``teleop.snap``; where the robot's
   palm meets the object before the grip engages, the hand but its fingertips backs away, at
   most ``--palm-clearance`` metres: ``teleop.clearance``, for either source; while the
   grip presses and the object is carried, the estimated hand's shape is low-passed with time
   constant ``--carry-smoothing`` seconds, its place not: ``teleop.carry``; a hand with
   ``[retarget] palm_margin`` has the IK keep its palm that far off the simulated object
   until the grip engages, and one with ``finger_margin`` its fingers, with
   ``finger_release`` only until the human's hand has closed that far); where
   two of the human's fingertips touch the simulated object (as perceived, neither held nor
   snapped: the fingers' closing shows there first), the hand's grip (``teleop.grip``,
   ``[grip]`` of its TOML; ``--no-grip`` turns it off) moves the closing joints' targets past
   the retargeted pose (with ``[grip] closing``, only once the human's hand has also closed
   that far; with ``[grip] oppose``, from when the robot's thumb or palm touches the object,
   or that many seconds later), so that the fingers press what they touch;
4. **simulate**: the robot scene (``teleop.sim``: table, robot, the recording's object at its
   first recorded pose) steps ``dt`` under position control. At the first frame with a hand
   to follow, the robot is first brought, at rest, to the pose the IK solves for it, as a
   teleoperated robot is homed onto its operator's hand before control starts, instead of
   sweeping there from its reference pose through the scene (``RobotScene.start_at``; not
   where that pose would touch the object or the table, or where the IK finds no pose within
   its limits). A step that diverges (NaN state, exploding contacts: ``RobotScene``) puts the
   scene back into its last good state, and the frame is flagged ``diverged`` and counted in
   ``diverged_steps``;
5. **record**: the frame goes into the trajectory and its metrics (``teleop.trajectory``) and,
   with video, into the video's panels (``teleop.render.RunVideo``).

The run folder (written whole under a temporary name and renamed into place, so that a failed
run leaves nothing; an existing one is refused without ``--overwrite``):

==================  ==========================================================================
``video.mp4``       depth + estimated skeleton | reconstructed clean hand | robot (off-screen)
``trajectory.npz``  per frame: ``joints`` (T,21,3) estimated, camera frame (NaN when none),
                    ``confidence`` (T,), ``held`` (T,), ``robot_qpos`` (T,n) the actuated
                    joints as simulated and ``robot_target`` (T,n) as commanded (names in
                    ``robot_joint_names``), ``robot_passive_qpos`` (T,p) the joints no servo
                    drives (Shadow's distal ones; names in ``robot_passive_joint_names``),
                    ``object_pose`` (T,7), ``contacts`` (T,), ``diverged`` (T,) the frame's
                    step diverged (its state is the last good one), ``grip`` (T,) the grip's
                    level, 0 to 1 (its ramp; the finger servos are that far towards the
                    ``[grip]``'s stiffness and force limit where it sets them:
                    ``teleop.sim.FingerServos``), ``timestamps`` (T,)
``metrics.json``    ``pose_error_mm`` (mean and per frame, when the recording has truth),
                    ``fingertip_retarget_error_mm`` (the IK's fingertips from the joints it
                    was given, after the shape hold and the snap),
                    ``tracking_error_mm`` (mean, p95 over frames of how far the simulated
                    robot is from the IK's pose: ``palm``, world; ``fingertips_in_palm``),
                    ``grasp_success``, ``object_lift_m``,
                    ``frames``, ``frames_held``, ``diverged_steps``, ``loop_fps``,
                    ``render_fps``, ``robot_start_frame`` and ``robot_start_s`` (the frame
                    the robot was brought to the hand at, None where it started from its
                    reference pose, and the seconds that took, not in ``loop_fps``),
                    ``grip_frames`` (frames the grip pressed),
                    ``frames_shape_held`` (estimates whose shape ``ShapeHold`` kept),
                    ``frames_snapped`` (the estimates with which ``teleop.snap.ContactSnap``
                    sought the object's surface), ``snap_shift_mm`` (mean, max over the
                    frames: how far it moved the hand) and ``frames_tips_kept_out`` (the
                    frames it put a fingertip back out of the object before the grip
                    engaged), ``frames_cleared`` and
                    ``clearance_mm`` (``teleop.clearance.PalmClearance``: the frames the palm
                    met the object and backed off, and how far the hand was moved),
                    ``frames_carry_smoothed`` (``teleop.carry.CarrySmoothing``: the
                    estimates whose shape it smoothed while the robot carried the object),
                    ``frames_palm_kept_off`` (a hand with ``[retarget] palm_margin``: the
                    frames whose IK pose had the palm within ``KEPT_OFF_NEAR`` of its
                    margin from the object), ``frames_fingers_released`` (a hand with
                    ``[retarget] finger_release``: the frames on which the human's hand had
                    closed that far and the fingers were let go before the grip engaged),
                    ``ik_keep_off_relaxed`` (a hand with a
                    palm or finger margin: the IK iterations that could not back the hand
                    out of its margin, ``teleop.retarget.keep_off``), ``contact_distance_mm`` and
                    ``contact_frames`` (``teleop.grip.ContactPlaces``: how far, on the
                    object, the robot's contacts are from the human's fingertip contacts;
                    with true joints and per-frame object poses), and the settings
                    (``separation`` when one is on, ``shape_confidence``, ``contact_snap``
                    and ``carry_smoothing`` for the estimate; ``palm_clearance``);
                    with ``--object-mesh``, ``object_mesh``: the file's absolute ``path``
                    and ``sha256``, by which ``teleop.grasp_eval --run`` finds it again
==================  ==========================================================================

``grasp_success``: the object rose at least ``LIFT_SUCCESS`` (``teleop.trajectory``) above where
it rested and the robot still touches it at the end. ``loop_fps`` counts estimate + retarget +
physics per frame (no video); ``render_fps`` the video's rendering and encoding per frame.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from teleop import TeleopError
from teleop.carry import TAU as CARRY_TAU
from teleop.carry import CarrySmoothing
from teleop.clearance import MAX_SHIFT as CLEARANCE
from teleop.clearance import PalmClearance, check_clearance
from teleop.perception import (
    DEFAULT_SEPARATION,
    SEPARATION_HELP,
    SHAPE_CONFIDENCE,
    EstimateSettings,
)
from teleop.sim import NOSLIP_ITERATIONS
from teleop.snap import MAX_SHIFT, raised

# The robot's start at the hand's first pose (``_Stages._start``): the IK's iterations and step
# tolerance there; within 1 mm at the fingertips of the pose solved to 1e-5 on the demo.
START_ITERATIONS = 100
START_TOLERANCE = 1e-4
KEPT_OFF_NEAR = 0.005  # m: a palm within its margin and this of the object counts as kept off

# Below this the frame holds. On the mug recording, grasp frames (an object in the crop: points
# no hand explains) read 0.2-0.3 at about 20 mm error; frames read 0.06-0.10 at about 40 mm.
MIN_CONFIDENCE = 0.1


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


def run(
    input_path: str,
    hand: str = "adroit",
    out: str | None = None,
    video: bool = True,
    source: str = "estimate",
    overwrite: bool = False,
    checkpoint: str | None = None,
    min_confidence: float = MIN_CONFIDENCE,
    progress: bool = True,
    object_mesh: str | None = None,
    separation: str = DEFAULT_SEPARATION,
    grip: bool = True,
    shape_confidence: float = SHAPE_CONFIDENCE,
    contact_snap: float = MAX_SHIFT,
    palm_clearance: float = CLEARANCE,
    carry_smoothing: float = CARRY_TAU,
) -> dict:
    from teleop.recording import first_object_pose, load_recording, mesh_identity

    if source not in ("estimate", "truth"):
        raise TeleopError(f"--source must be estimate or truth, not {source!r}")
    if not 0.0 <= min_confidence <= 1.0:  # NaN too: it would hold every frame
        raise TeleopError(f"--min-confidence must be in [0, 1], not {min_confidence}")
    # an unknown separation or a setting out of range fails before any work
    estimate = EstimateSettings(
        checkpoint, separation, shape_confidence, contact_snap, carry_smoothing
    ).check()
    check_clearance(palm_clearance)
    rec = load_recording(input_path)
    if rec.camera_to_world is None:
        raise TeleopError(
            f"{input_path}: camera_to_world is missing: the robot needs the hand "
            "in the table's frame"
        )
    if source == "truth" and rec.joints is None:
        raise TeleopError(f"{input_path}: --source truth needs the recording's joints")
    first_object_pose(rec.meta, input_path)  # a malformed object pose fails before any work
    out_dir = Path(out) if out else Path("runs") / Path(input_path).stem
    tmp, commit = _atomic_folder(out_dir, overwrite)
    try:
        metrics = _run(
            rec,
            tmp,
            hand,
            video,
            source,
            estimate,
            min_confidence,
            progress,
            object_mesh,
            grip,
            palm_clearance=palm_clearance,
        )
        metrics["input"] = str(input_path)
        metrics["palm_clearance"] = palm_clearance
        if source == "estimate":  # the settings that made the estimate; truth has none
            if separation != "none":
                metrics["separation"] = separation
            metrics["shape_confidence"] = shape_confidence
            metrics["contact_snap"] = contact_snap
            metrics["carry_smoothing"] = carry_smoothing
        if object_mesh is not None:  # what teleop.grasp_eval needs to score this run
            metrics["object_mesh"] = mesh_identity(object_mesh)
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
        commit()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    metrics["out"] = str(out_dir)
    return metrics


class _Stages:
    """Stages 1-4 of the module docstring for one recording: ``step`` takes frame ``t`` from the
    recording to the simulated robot."""

    def __init__(
        self,
        rec,
        hand: str,
        source: str,
        estimate: EstimateSettings,
        min_confidence: float,
        grip: bool,
        obj,
        palm_clearance: float = CLEARANCE,
        noslip: int = NOSLIP_ITERATIONS,
    ):
        from teleop.grip import Grip, HandClosure
        from teleop.hands import load_robot, robot_with_object
        from teleop.perception import Perception, ShapeHold
        from teleop.recording import first_object_pose
        from teleop.retarget import Retargeter
        from teleop.sim import RobotScene
        from teleop.snap import ContactSnap

        self.rec, self.source = rec, source
        intr = rec.intrinsics_obj()
        self.perception = (
            Perception(intr, rec.camera_to_world)
            if source == "truth"
            else Perception.from_checkpoint(
                intr, rec.camera_to_world, estimate.checkpoint, estimate.separation
            )
        )
        pose = first_object_pose(rec.meta) if obj is not None else None
        self.scene = RobotScene(hand, obj, pose, noslip=noslip)
        robot = load_robot(hand)
        # the hand's palm and fingers kept off the object by the IK until the grip engages
        margins = robot.config.retarget.palm_margin, robot.config.retarget.finger_margin
        self.keep_off = max(margins) > 0 and obj is not None
        if self.keep_off:
            robot = robot_with_object(robot.config, obj)
        # how far the human's hand has closed, where it frees the fingers of the keep-off
        self.release = robot.config.retarget.finger_release
        self.closure = HandClosure() if self.keep_off and self.release > 0 else None
        self.frames_fingers_released = 0  # frames the closing hand let the fingers go early
        self.retargeter = Retargeter(
            robot, min_confidence=min_confidence, obstacle="object" if self.keep_off else None
        )
        self.frames_palm_kept_off = 0  # frames the IK held the palm near its margin
        self.started = False  # whether the robot has been brought to the hand (_start)
        self.start_frame: int | None = None  # the frame it was brought there at
        self.start_s = 0.0  # the seconds that took: once, not the loop's (loop_fps)
        self.index = self.scene.qpos_index(robot.model)  # retargeter qpos -> scene joint order
        settings = robot.config.grip
        self.gripper = (
            Grip(settings, obj, self.scene.joint_names, str(robot.config.source))
            if grip and obj is not None and settings.squeeze > 0
            else None
        )
        self.shape = ShapeHold(estimate.shape_confidence)
        self.snap = (
            ContactSnap(obj, float(self.scene.object_start[2]), estimate.contact_snap)
            if estimate.contact_snap > 0 and source == "estimate" and obj is not None
            else None
        )
        self.clearance = (
            PalmClearance(self.scene, obj, float(self.scene.object_start[2]), palm_clearance)
            if obj is not None and palm_clearance > 0
            else None
        )
        self.carry = (
            CarrySmoothing(float(self.scene.object_start[2]), estimate.carry_smoothing)
            if estimate.carry_smoothing > 0 and source == "estimate" and obj is not None
            else None
        )

    def step(self, t: int, dt: float):
        """Frame ``t``: (what was seen, the joints retargeted, the retargeting's result, the
        target commanded, whether the physics step stayed stable)."""
        if self.source == "truth":
            seen = self.perception.given(self.rec.joints[t])
        else:
            seen = self.perception.see(self.rec.depth[t])
        joints = self.shape(seen.joints_world, seen.confidence)
        engaged = self.gripper is not None and self.gripper.engaged_s is not None
        if self.snap is not None:  # fingertips kept out of the object until the grip engages
            keep_out = self.gripper is not None and not engaged
            joints = self.snap(joints, self.scene.object_pose(), keep_out)
        if self.clearance is not None:
            joints = self.clearance(joints, engaged)
        if self.carry is not None:
            joints = self.carry(joints, engaged, self.scene.object_pose(), dt)
        if self.keep_off:
            pose = self.scene.object_pose()
            carried = raised(pose, self.scene.object_start[2])
            closure = None if self.closure is None else self.closure.update(seen.joints_world, dt)
            closing = closure is not None and closure >= self.release
            kept = not (engaged or carried)
            self.frames_fingers_released += int(kept and closing)
            self.retargeter.keep_off(pose if kept else None, fingers=not closing)
        if not self.started:
            self._start(t, joints, seen.confidence)
        result = self.retargeter.step(joints, dt, seen.confidence)
        gap = self.retargeter.palm_gap()  # None unless it keeps the palm off now
        if gap is not None and gap < self.retargeter.settings.palm_margin + KEPT_OFF_NEAR:
            self.frames_palm_kept_off += 1
        target = result.qpos[self.index]
        if self.gripper is not None:
            press = (
                self.gripper.hold()
                if result.held  # a held frame keeps the last press
                else self.gripper.offsets(
                    seen.joints_world,
                    self.scene.object_pose(),
                    dt,
                    joints,
                    self.scene.opposes if self.gripper.settings.oppose > 0 else None,
                )
            )
            target = target + press
            self.scene.finger_servos.set(self.gripper.level)
        stable = self.scene.step(target, dt)
        return seen, joints, result, target, stable

    def _start(self, t: int, joints: np.ndarray | None, confidence: float | None) -> None:
        """At the first frame whose hand can be followed, the robot is brought to its pose
        (solved to convergence) before the stream drives it, as a teleoperated robot is
        homed onto the operator's hand before control starts, rather than sweeping there from
        its reference pose through whatever lies between; where that pose touches the object
        or the table (``RobotScene.start_at``), or the IK finds no pose within its limits on
        the way to it, it starts from the reference pose and the stream drives it from there
        (a streamed frame with no solution holds: ``Retargeter.step``)."""
        if self.retargeter.check(joints, confidence) is not None:
            return  # no hand to follow yet: the robot waits where it is
        t0 = time.perf_counter()
        self.started = True
        try:
            start = self.retargeter.solve(joints, START_ITERATIONS, START_TOLERANCE).qpos
        except TeleopError:  # the frame passed check(): its QP had no solution
            start = None
        if start is not None and self.scene.start_at(start[self.index]):
            self.start_frame = t
        else:
            self.retargeter.reset()
        self.start_s = time.perf_counter() - t0

    def figures(self) -> dict:
        """The stages' own metrics: the grip's, the shape hold's, the snap's and the palm
        clearance's."""
        out = {
            "grip_frames": self.gripper.frames_pressed if self.gripper is not None else 0,
            "frames_shape_held": self.shape.frames,
            "robot_start_frame": self.start_frame,
            "robot_start_s": round(self.start_s, 3),
        }
        if self.keep_off:
            out["ik_keep_off_relaxed"] = self.retargeter.keep_off_relaxed
            if self.retargeter.settings.palm_margin > 0:
                out["frames_palm_kept_off"] = self.frames_palm_kept_off
            if self.closure is not None:
                out["frames_fingers_released"] = self.frames_fingers_released
        out |= self.snap.figures() if self.snap is not None else {}
        out |= self.carry.figures() if self.carry is not None else {}
        return out | (self.clearance.figures() if self.clearance is not None else {})


def _run(
    rec,
    folder: Path,
    hand: str,
    video: bool,
    source: str,
    estimate: EstimateSettings,
    min_confidence: float,
    progress: bool,
    object_mesh: str | None = None,
    grip: bool = True,
    obj=None,
    palm_clearance: float = CLEARANCE,
    noslip: int = NOSLIP_ITERATIONS,
) -> dict:
    """The stages of the module docstring over ``rec``, into ``folder``, the estimate read
    with ``estimate`` (when ``source`` is ``"estimate"``); the metrics. ``obj``:
    the object (``estimator.objects.SynthObject``) when the caller has it, instead of the one
    the recording (or ``object_mesh``) names; ``noslip``: the physics' no-slip pass
    (``teleop.sim``)."""
    from estimator.camera import transform_points
    from teleop.grip import ContactPlaces
    from teleop.recording import object_poses, recorded_object
    from teleop.render import RunVideo
    from teleop.trajectory import Trajectory, tracking_gaps

    fps = rec.fps or 30.0
    obj = obj if obj is not None else recorded_object(rec.meta, object_mesh)
    stages = _Stages(rec, hand, source, estimate, min_confidence, grip, obj, palm_clearance, noslip)
    scene, retargeter = stages.scene, stages.retargeter
    human_poses = object_poses(rec.meta, rec.frames) if rec.joints is not None else None
    places = ContactPlaces(obj) if obj is not None and human_poses is not None else None
    log = Trajectory(rec.frames, scene)
    film = (
        RunVideo(folder / "video.mp4", fps, scene.model, rec.intrinsics_obj(), hand)
        if video
        else None
    )
    dts = np.diff(rec.timestamps, prepend=rec.timestamps[0] - (1 / fps))
    try:
        for t in tqdm(range(rec.frames), desc="teleop", disable=not progress, dynamic_ncols=True):
            t0 = time.perf_counter()
            seen, joints, result, target, stable = stages.step(t, float(dts[t]))
            log.loop_s += time.perf_counter() - t0
            if places is not None:  # measured outside the loop's time
                places.add(
                    transform_points(rec.camera_to_world, rec.joints[t]),
                    human_poses[t],
                    np.array([c.pos for _, c, _, _ in scene.robot_object_contacts()]),
                    scene.object_pose(),
                )
            followed = seen.joints_world is not None and not result.held
            log.add(
                t,
                seen,
                result.held,
                target,
                not stable,
                retargeter.fingertip_error(joints) if followed else None,
                tracking_gaps(scene, retargeter),
            )
            if film is not None:
                t1 = time.perf_counter()
                film.add(
                    rec.depth[t],
                    seen,
                    rec.timestamps[t],
                    result.held,
                    scene.data,
                    int(log.contacts[t]),
                )
                log.render_s += time.perf_counter() - t1
    finally:
        if film is not None:
            film.close()
    log.loop_s -= stages.start_s  # bringing the robot to the hand is done once, before streaming
    log.save(folder / "trajectory.npz", rec.timestamps)
    metrics = log.metrics(
        hand, source, min_confidence, rec.joints, obj.name if obj is not None else None
    )
    metrics.update(stages.figures())
    if places is not None:
        metrics.update(places.figures())
    return metrics


def lifts(rec, obj, hand: str) -> bool:
    """Whether ``hand`` driven by ``rec``'s true joints lifts ``obj`` (``grasp_success``):
    the loop of ``run`` without video, keeping nothing, and without the palm clearance (the
    recordings' own hand has the human's palm) or the no-slip pass (``teleop.sim``): the
    recordings a seed makes stay the files that the seeded set's version was made as."""
    with tempfile.TemporaryDirectory() as folder:
        metrics = _run(
            rec,
            Path(folder),
            hand,
            False,
            "truth",
            EstimateSettings(),
            MIN_CONFIDENCE,
            False,
            obj=obj,
            palm_clearance=0.0,
            noslip=0,
        )
    return bool(metrics["grasp_success"])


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
    p.add_argument(
        "--min-confidence",
        type=float,
        default=MIN_CONFIDENCE,
        help="frames under this confidence hold the robot's pose",
    )
    p.add_argument(
        "--shape-confidence",
        type=float,
        default=SHAPE_CONFIDENCE,
        help="frames under this confidence keep the hand's shape from the last "
        "frame at or over it, moved with the palm (0: off)",
    )
    p.add_argument(
        "--object-mesh",
        default=None,
        help="the mesh of a recording made with record_synthetic --object-mesh",
    )
    p.add_argument(
        "--separation",
        default=DEFAULT_SEPARATION,
        help=SEPARATION_HELP,
    )
    p.add_argument(
        "--no-grip",
        action="store_true",
        help="no press where the human closed on the object (the hand's [grip])",
    )
    p.add_argument(
        "--contact-snap",
        type=float,
        default=MAX_SHIFT,
        metavar="M",
        help="the estimated hand is moved at most M metres to put its fingertips "
        f"near the object on its surface (default {MAX_SHIFT}; 0: off)",
    )
    p.add_argument(
        "--palm-clearance",
        type=float,
        default=CLEARANCE,
        metavar="M",
        help="a robot palm that meets the object before the grip engages backs away, at "
        f"most M metres, the fingertips kept (default {CLEARANCE}; 0: off)",
    )
    p.add_argument(
        "--carry-smoothing",
        type=float,
        default=CARRY_TAU,
        metavar="S",
        help="while the robot carries the object, the estimated hand's shape is low-passed "
        f"with time constant S seconds, its place not (default {CARRY_TAU}; 0: off)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    metrics = run(
        args.input,
        args.hand,
        args.out,
        not args.no_video,
        args.source,
        args.overwrite,
        args.checkpoint,
        args.min_confidence,
        not args.quiet,
        args.object_mesh,
        args.separation,
        not args.no_grip,
        args.shape_confidence,
        args.contact_snap,
        args.palm_clearance,
        args.carry_smoothing,
    )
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
