"""Retarget 21 human hand joints (world frame) onto a MuJoCo robot hand with mink.

    r = Retargeter(load_robot("adroit"))
    out = r.step(joints_world, dt=1 / 30, confidence=c)   # a stream: warm-started, filtered
    out = r.solve(joints_world)                           # one frame, to convergence
    python -m teleop.retarget bench --hand adroit --json [--baseline scipy]

The problem, solved by mink's differential IK (QP with the daqp solver) each iteration:

============== ==============================================================================
wrist          ``FrameTask`` on the robot's palm-frame site (``teleop.hands``): position and
               orientation of the human palm frame. It drives the arm or floating base.
keypoints      every mapped keypoint except the wrist, at the human keypoint's offset in the
               human palm frame times the hand's ``scale`` (fingertips: ``tip_scale``, 1 by
               default, so that the robot touches where the human touched), placed in the
               target palm frame.
               Fingertips weigh ``fingertip``, the other keypoints ``intermediate``.
pinch          DexPilot-like: for each finger, the robot thumb-tip -> fingertip vector towards
               the human's *unscaled* one, weighted fully below ``pinch_near`` and fading to
               zero at ``pinch_far``; small pinches survive scaling.
posture        a small pull towards the model's reference pose (regularisation).
limits         joint limits, each drawn in by the joint's limit ``margin`` (MuJoCo's limit
               constraint holds a joint that far inside its range: the IK asks only for
               what the simulated joint reaches); the joint couplings of the hand's MJCF
               (limited fixed tendons,
               e.g. Adroit's distal joint following the middle one: ``coupling``), so that
               the simulated hand, which enforces them, can reach the IK's pose; in
               streaming also a velocity limit (``velocity_limit``); and mink's
               collision-avoidance limit between the collision geoms of different fingers
               and between the fingers and the table; in the teleop loop, for a hand with
               ``palm_margin`` or ``finger_margin``, also between the palm body or the
               fingers and the simulated object until the grip engages
               (``Retargeter(obstacle=)``, ``keep_off``), as a limit that backs them out of
               the margin where the object has come into it (``keep_off``), the fingers'
               through every joint or only their own (``finger_keep_off``) and, with
               ``finger_release``, only while the human's hand is open.
============== ==============================================================================

Input filtering: the one-euro filter (Casiez et al., CHI 2012) per coordinate, with cutoff
``min_cutoff + beta * |speed|`` Hz: still hands are smoothed hard, fast ones follow with little
lag. A frame whose joints are not finite or whose confidence is under ``min_confidence`` holds
the last pose and is flagged ``held``; it never reaches the filter or the solver.

The runtime is ``Retargeter`` (``retargeter``) with its ``KeypointTask`` (``keypoint_task``),
``TendonLimit`` (``coupling``), ``KeepOffLimit`` (``keep_off``) and ``OneEuroFilter``
(``one_euro``); the natural pose stream (``stream``), the SciPy baseline (``baseline``), the
benchmark and its check of the hand's mount (``bench``) and the pictures (``preview``) are for
measuring it, behind ``python -m teleop.retarget``.
"""

from teleop.retarget.coupling import TendonLimit
from teleop.retarget.keep_off import KeepOffLimit
from teleop.retarget.keypoint_task import KeypointTask
from teleop.retarget.one_euro import OneEuroFilter
from teleop.retarget.retargeter import Retargeter, RetargetResult

__all__ = [
    "KeepOffLimit",
    "KeypointTask",
    "OneEuroFilter",
    "RetargetResult",
    "Retargeter",
    "TendonLimit",
]
