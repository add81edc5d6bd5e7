"""Grasp transfer: does the robot hold what the human hand held? ``teleop.run`` over a fixed,
seeded set of recordings, driven by the true joints and by the shipped estimator.

    python -m teleop.transfer bench --hand adroit --json            # the default set
    python -m teleop.transfer bench --recordings DIR --sources truth --out runs/transfer
    python -m teleop.transfer bench --sources estimate --separation grow
    python -m teleop.transfer bench --sources estimate --shape-confidence 0
    python -m teleop.transfer bench --sources estimate --contact-snap 0
    python -m teleop.transfer bench --objects meshes/ --sources truth    # the set and meshes
    python -m teleop.transfer bench --objects meshes/ --no-set           # the meshes alone
    python -m teleop.transfer plot runs/adroit runs/quad16 --out transfer.png  # benches' --out

The default set is the first 48 recordings of each object split (train, test) of the seeded
recording set (``teleop.recording_sets``), made once into the project's cache; the first 24 of
each are ``teleop.perception_eval``'s, the first 48 of the set's no-grasp recordings (kind
``reach``: the hand reaches and withdraws open) and the first 16 of its grasps of one end of a
long object (kind ``end``). ``--quick`` takes the first 4 of each split and 2 of each kind.
``--objects DIR`` adds a folder of meshes (OBJ/STL/PLY): each mesh recorded once
(``record_synthetic``'s folder mode, its first of 3 seeds that finds a grasp) into the cache
(``objects-<digest>``, the digest of the folder's mesh files, their names and bytes, and of the
grasp search's version), its runs given the mesh (``teleop.run --object-mesh``), their rows of
category ``mesh`` and split ``user``, and the report's ``objects`` the coverage (meshes,
recorded). Any other recording must name a procedural object; one whose meta says
``"intent": "reach"`` is a no-grasp recording, one with a ``grasp_point`` a grasp of one end.

Per run (``teleop.run`` without video), the figures are read from its ``metrics.json`` and
``trajectory.npz``:

=================  ==========================================================================
``success``        ``grasp_success``: lifted at least 5 cm and still touched at the end
``pushed``         the object moved more than ``PUSH_SHIFT`` (or turned more than
                   ``PUSH_TURN_DEG``) from its start before the recording's ``close`` phase:
                   the robot knocked it before the human grasped
``stayed``         no-grasp recordings: the object never rose ``STAY_RISE`` above where it
                   rested and ended on the table top (not pushed off it); ``disturbed``: it
                   moved more than ``PUSH_SHIFT`` (or turned more than ``PUSH_TURN_DEG``) at
                   some point; ``gripped``: the hand's grip (``teleop.grip``) pressed in it;
                   ``fingers_released``: the human's hand closed enough in it to let the
                   robot's fingers go of their keep-off (``[retarget] finger_release``; the
                   report counts it over the grasp recordings too)
``held_there``     grasps of one end (``record_synthetic --grasp-at end``): lifted, with the
                   robot's contacts, in the object's frame, on the half of the object the
                   human's fingertips held (``human_end_side``, ``robot_end_side``: -1 and 1
                   at the ends of its long axis, 0 at its middle)
``contact``        ``contact_distance_mm``: how far, on the object, the robot's contacts were
                   from the human's fingertip contacts (``teleop.grip.ContactPlaces``), mean
                   over the frames both touched; the report's mean is over the runs with any
``grasp_eval``     with ``--grasp-eval``, each lifted run's firmest grasp scored by
                   ``teleop.grasp_eval``: its lift test, how many of the 6 disturbance
                   directions (k = 10) it held and which (``directions_held``), the fingers
                   (``[collision.fingers]``) that touched the object as it was set up
                   (``fingers_touching``), its penetration, whether it held the object
                   still with no force (``at_rest``); the report gives the lift passes, the
                   grasps holding at least 4 of 6 (and of the others, those not at rest:
                   ``under_4_not_at_rest``), the grasps that held each
                   direction, the grasps each finger touched and the penetration's p95
``tracking``       ``tracking_error_mm``: the simulated palm (world) and fingertips (palm
                   frame) from the IK's pose, mean over frames
``loop_fps``       the run's loop (estimate + retarget + physics) frames per second
=================  ==========================================================================

The report, per source: the success rate over the grasp recordings, per split and per object
category, the share pushed before the grasp, the share of no-grasp recordings that stayed on
the table (``no_grasp``), the grasps of one end held there and their contact distance
(``end_grasps``, not counted in the success rate), the means (tracking, contact distance, loop
rate) over the grasp recordings, and one row per recording. Each finished run is appended to
``OUT/runs.jsonl`` (``--out``), so that an interrupted bench resumes where it stopped: a row is
reused only for the same recording (``recording_sha256``, its bytes), hand (``hand_sha256``, the
bytes of its TOML and of the MJCF files it is built from: an edited hand is run again), source
and settings (checkpoint, separation, ``shape_confidence``, ``contact_snap``,
``carry_smoothing``, grip, ``palm_clearance``).
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from teleop import TeleopError
from teleop.carry import TAU as CARRY_TAU
from teleop.clearance import MAX_SHIFT as CLEARANCE
from teleop.clearance import check_clearance
from teleop.perception import DEFAULT_SEPARATION, SHAPE_CONFIDENCE, EstimateSettings
from teleop.snap import MAX_SHIFT

SOURCES = ("truth", "estimate")
DEFAULT_COUNT = 48  # recordings per object split
QUICK_COUNT = 4
REACH_COUNT = 48  # no-grasp recordings in the default set
QUICK_REACH_COUNT = 2
END_COUNT = 16  # grasps of one end of a long object in the default set
QUICK_END_COUNT = 2
STAY_RISE = 0.01  # m
PUSH_SHIFT = 0.01  # m
PUSH_TURN_DEG = 10.0


def moved(object_pose: np.ndarray) -> bool | None:
    """Whether the object (T, 7 world poses, xyz + wxyz) left its first pose by more than
    ``PUSH_SHIFT`` or turned by more than ``PUSH_TURN_DEG``; None without finite poses."""
    if len(object_pose) == 0 or not np.isfinite(object_pose).all():
        return None
    shift = np.linalg.norm(object_pose[:, :3] - object_pose[0, :3], axis=1).max()
    dots = np.abs(object_pose[:, 3:] @ object_pose[0, 3:]).clip(0.0, 1.0)
    turn = np.degrees(2 * np.arccos(dots)).max()
    return bool(shift > PUSH_SHIFT or turn > PUSH_TURN_DEG)


def pushed_before_grasp(object_pose: np.ndarray, phases: list[str] | None) -> bool | None:
    """``moved`` before the first ``close`` frame; None when the recording names no phases
    or no close."""
    if not phases or "close" not in phases:
        return None
    return moved(object_pose[: phases.index("close")])


def run_one(
    recording: Path,
    hand: str,
    source: str,
    estimate: EstimateSettings | None = None,
    grasp_eval: bool = False,
    grip: bool = True,
    palm_clearance: float = CLEARANCE,
    object_mesh: Path | None = None,
) -> dict:
    """One ``teleop.run`` of ``recording`` (no video; ``estimate`` for the estimate;
    ``object_mesh``: the mesh of a mesh object): the row of the report; with ``grasp_eval``, a
    lifted run's grasp scored by ``teleop.grasp_eval``."""
    estimate = estimate or EstimateSettings()
    from teleop.recording import load_recording, recorded_object
    from teleop.run import run

    meta = load_recording(recording).meta
    mesh = None if object_mesh is None else str(object_mesh)
    target = recorded_object(meta, mesh)
    if target is None:
        raise TeleopError(
            f"{recording}: names no procedural object to grasp (recordings of meshes come "
            "from --objects DIR)"
        )
    obj = meta.get("object") if isinstance(meta.get("object"), dict) else {}
    reach = meta.get("intent") == "reach"
    # a grasp of one end: where the human held it, checked before the run
    human_end = (
        _human_end_side(target, meta, str(recording))
        if "grasp_point" in meta and not reach
        else None
    )
    with tempfile.TemporaryDirectory(prefix="transfer-") as tmp:
        m = run(
            str(recording),
            hand,
            f"{tmp}/run",
            video=False,
            source=source,
            checkpoint=estimate.checkpoint,
            separation=estimate.separation if source == "estimate" else "none",
            grip=grip,
            progress=False,
            shape_confidence=estimate.shape_confidence,
            contact_snap=estimate.contact_snap,
            palm_clearance=palm_clearance,
            carry_smoothing=estimate.carry_smoothing,
            object_mesh=mesh,
        )
        with np.load(f"{tmp}/run/trajectory.npz") as z:
            object_pose = z["object_pose"]
        scored = _grasp_scores(f"{tmp}/run", hand) if grasp_eval and m["grasp_success"] else {}
    phases = meta.get("phases") if isinstance(meta.get("phases"), list) else None
    track = m["tracking_error_mm"] or {}
    rise = m.get("object_lift_m")
    end = _end_row(target, human_end, m) if human_end is not None else {}
    return {
        "recording": _key(recording),
        "source": source,
        "intent": "reach" if reach else "grasp",
        **_settings(hand, source, estimate, grip, palm_clearance),
        "object": m["object"],
        "category": obj.get("category"),
        "split": obj.get("split"),
        "success": bool(m["grasp_success"]),
        "lift_m": m.get("object_lift_m"),
        "pushed": None if reach else pushed_before_grasp(object_pose, phases),
        # never lifted, and still on the table top (z = 0) at the end, not pushed off it
        "stayed": bool(rise is not None and rise < STAY_RISE and object_pose[-1, 2] > 0)
        if reach
        else None,
        "disturbed": moved(object_pose) if reach else None,
        "palm_tracking_mm": track.get("palm", {}).get("mean"),
        "fingertip_tracking_mm": track.get("fingertips_in_palm", {}).get("mean"),
        "loop_fps": m["loop_fps"],
        "grip_frames": m.get("grip_frames", 0),
        "frames_snapped": m.get("frames_snapped", 0),
        "frames_cleared": m.get("frames_cleared", 0),
        "frames_palm_kept_off": m.get("frames_palm_kept_off", 0),
        "frames_fingers_released": m.get("frames_fingers_released", 0),
        "ik_keep_off_relaxed": m.get("ik_keep_off_relaxed", 0),
        "contact_distance_mm": m.get("contact_distance_mm"),
        **end,
        **scored,
    }


def _human_end_side(obj, meta: dict, source: str = "recording") -> float:
    """Where along the object's long axis the human's fingertips held a grasp of one end
    (``record_synthetic --grasp-at end``, meta ``grasp_point``; ``record_synthetic.end_side``:
    -1 and 1 at the ends); a one-line error for a malformed ``grasp_point``."""
    from teleop import is_finite_number
    from teleop.record_synthetic import end_side

    point = meta["grasp_point"]
    if not isinstance(point, list) or len(point) != 3 or not all(map(is_finite_number, point)):
        raise TeleopError(
            f"{source}: meta 'grasp_point' must be 3 finite numbers (metres, the "
            f"object's frame), not {str(point)[:60]}"
        )
    return end_side(obj, point)


def _end_row(obj, human: float, metrics: dict) -> dict:
    """A grasp of one end, its human's side ``human`` (``_human_end_side``): where along the
    object's long axis the robot's contacts were, and ``held_there``: lifted, with the
    robot's contacts on the human's half of the object."""
    from teleop.record_synthetic import end_side

    point = metrics.get("robot_contact_point_m")
    robot = None if point is None else round(end_side(obj, point), 3)
    return {
        "grasp_at": "end",
        "human_end_side": round(human, 3),
        "robot_end_side": robot,
        "held_there": bool(metrics["grasp_success"] and robot is not None and human * robot > 0),
    }


def _settings(
    hand: str, source: str, estimate: EstimateSettings, grip: bool, palm_clearance: float
) -> dict:
    """What a row was run with: a resumed bench reruns the rows of other settings. A truth
    row has no estimate settings."""
    robot = {"grip": grip, "palm_clearance": palm_clearance}
    if source == "estimate":
        return {"hand": hand, **estimate.row(), **robot}
    none = {
        "checkpoint": None,
        "separation": "none",
        "shape_confidence": None,
        "contact_snap": None,
        "carry_smoothing": None,
    }
    return {"hand": hand, **none, **robot}


def _grasp_scores(run: str, hand: str) -> dict:
    """``teleop.grasp_eval`` of a run's firmest grasp: the row's lift, disturbance and
    penetration figures."""
    from teleop.grasp_eval import evaluate, grasp_from_run

    r = evaluate(grasp_from_run(run, hand=hand))
    directions = r["disturbance"]["directions"]
    return {
        "grasp_lift": r["lift"]["success"],
        "disturbance_held": sum(d["held"] for d in directions.values()),
        "directions_held": [k for k, d in directions.items() if d["held"]],
        "at_rest": r["disturbance"]["at_rest"]["held"],
        "fingers_touching": sorted(f for f in r["contacts_per_finger"] if f != "palm"),
        "penetration_mm": round(1000 * r["penetration_m"], 2),
    }


def summarise(rows: list[dict]) -> dict:
    """The figures of the module docstring over ``rows`` of one source."""
    from teleop.grasp_eval import DIRECTIONS

    def rate(group: list[dict]) -> dict:
        pushed = [r["pushed"] for r in group if r["pushed"] is not None]
        return {
            "runs": len(group),
            "success": sum(r["success"] for r in group),
            "success_rate": round(sum(r["success"] for r in group) / len(group), 3),
            "pushed_before_grasp": round(sum(pushed) / len(pushed), 3) if pushed else None,
        }

    reach = [r for r in rows if r.get("intent") == "reach"]
    ends = [r for r in rows if r.get("grasp_at") == "end"]
    rows = [r for r in rows if r.get("intent") != "reach" and r.get("grasp_at") != "end"]

    def mean(key: str) -> float | None:  # over the grasp recordings
        values = [r.get(key) for r in rows if r.get(key) is not None]
        return round(float(np.mean(values)), 2) if values else None

    no_grasp = {
        "runs": len(reach),
        "stayed_on_table": sum(r["stayed"] for r in reach),
        "stayed_rate": round(sum(r["stayed"] for r in reach) / len(reach), 3) if reach else None,
        "disturbed": sum(bool(r["disturbed"]) for r in reach),
        "gripped": sum(r.get("grip_frames", 0) > 0 for r in reach),
        "fingers_released": sum(r.get("frames_fingers_released", 0) > 0 for r in reach),
    }

    by: dict[str, dict[str, list[dict]]] = {
        "split": defaultdict(list),
        "category": defaultdict(list),
    }
    for r in rows:
        for key in by:
            by[key][str(r[key])].append(r)
    scored = [r for r in rows if "grasp_lift" in r]
    grasps = {
        "scored": len(scored),
        "lift_passed": sum(r["grasp_lift"] for r in scored),
        "disturbance_4_of_6": sum(r["disturbance_held"] >= 4 for r in scored),
        # of those holding fewer, the grasps that did not hold the object still by itself
        "under_4_not_at_rest": sum(
            r["disturbance_held"] < 4 and r.get("at_rest") is False for r in scored
        ),
        "penetration_p95_mm": round(
            float(np.percentile([r["penetration_mm"] for r in scored], 95)), 2
        )
        if scored
        else None,
        # a kept row without them (an --out folder from an older bench) counts as holding and
        # touching none
        "directions_held": {
            k: sum(k in r.get("directions_held", ()) for r in scored) for k in DIRECTIONS
        },
        "fingers_touching": dict(
            sorted(Counter(f for r in scored for f in r.get("fingers_touching", ())).items())
        ),
    }
    end_distances = [
        r["contact_distance_mm"] for r in ends if r.get("contact_distance_mm") is not None
    ]
    by_end = {
        "runs": len(ends),
        "success": sum(r["success"] for r in ends),
        "held_there": sum(r["held_there"] for r in ends),
        "held_there_rate": round(sum(r["held_there"] for r in ends) / len(ends), 3)
        if ends
        else None,
        "contact_distance_mm": round(float(np.mean(end_distances)), 2) if end_distances else None,
    }
    return {
        **(rate(rows) if rows else {"runs": 0}),
        "no_grasp": no_grasp,
        "end_grasps": by_end,
        "grasp_eval": grasps,
        "splits": {k: rate(v) for k, v in sorted(by["split"].items())},
        "categories": {k: rate(v) for k, v in sorted(by["category"].items())},
        "fingers_released": sum(r.get("frames_fingers_released", 0) > 0 for r in rows),
        "contact_distance_mm": mean("contact_distance_mm"),
        "palm_tracking_mm": mean("palm_tracking_mm"),
        "fingertip_tracking_mm": mean("fingertip_tracking_mm"),
        "loop_fps": mean("loop_fps"),
    }


def _key(recording: Path) -> str:
    """A recording's name in the report: its folder and file (the set's kinds share names)."""
    return f"{recording.parent.name}/{recording.name}"


def _digest(path: Path) -> str:
    """The SHA-256 of a file (a recording, a hand's TOML), in hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _hand_digest(config) -> str:
    """The SHA-256 of a hand's TOML and of the MJCF files it is built from
    (``HandConfig.model_files``), in hex: an edited TOML or MJCF is another hand."""
    h = hashlib.sha256()
    for path in (config.source, *config.model_files):
        h.update(_digest(path).encode())
    return h.hexdigest()


def kept_rows(log: Path | None) -> dict[tuple[str, str], dict]:
    """The rows ``log`` (``runs.jsonl``) holds, by (recording, source)."""
    if log is None or not log.is_file():
        return {}
    rows = {}
    for line in log.read_text().splitlines():
        try:
            row = json.loads(line)
            rows[(row["recording"], row["source"])] = row
        except (ValueError, KeyError, TypeError):
            continue  # a line cut short by a killed run: that run is made again
    return rows


def bench_groups(folders: list[str]) -> dict[str, list[dict]]:
    """The rows of each bench folder, by a label "hand source" (the folder's name added where
    two folders hold the same hand and source); a one-line error for a folder without rows."""
    groups: dict[str, list[dict]] = {}
    for folder in map(Path, folders):
        log = folder / "runs.jsonl"
        if not log.is_file():
            raise TeleopError(f"{folder}: no runs.jsonl (give the --out folder of a bench)")
        rows = list(kept_rows(log).values())
        if not rows:
            raise TeleopError(f"{log}: no complete row")
        by_source: dict[str, list[dict]] = {}
        for row in rows:
            hand = Path(str(row.get("hand", "hand"))).stem
            by_source.setdefault(f"{hand} {row['source']}", []).append(row)
        for label, group in by_source.items():
            groups[f"{label} ({folder.name})" if label in groups else label] = group
    return groups


def object_recordings(
    folders: list[str], progress: bool = True
) -> tuple[list[Path], dict[Path, Path], list[dict]]:
    """The recordings of each folder of meshes (module docstring), each recording's mesh,
    and per folder its coverage (folder, meshes, recorded)."""
    from estimator.objects import mesh_name
    from estimator.resources import cache_path
    from teleop.record_synthetic import SEARCH_VERSION, record_folder

    files: list[Path] = []
    meshes: dict[Path, Path] = {}
    coverage = []
    for folder, found in _mesh_files(folders).items():
        digest = hashlib.sha256(f"search {SEARCH_VERSION}".encode())
        for p in found:
            digest.update(p.relative_to(folder).as_posix().encode() + b"\0" + p.read_bytes())
        out = cache_path("recordings", f"objects-{digest.hexdigest()[:16]}")
        made = record_folder(folder, out, progress=progress)
        for row in made["per_mesh"]:
            if row["recorded"]:
                recording = out / f"{mesh_name(row['mesh'])}.npz"
                files.append(recording)
                meshes[recording] = folder / row["mesh"]
        coverage.append(
            {"folder": str(folder), "meshes": made["meshes"], "recorded": made["recorded"]}
        )
    return files, meshes, coverage


def _mesh_files(folders: list[str]) -> dict[Path, list[Path]]:
    """Each folder of ``--objects`` and its mesh files, searched recursively; a one-line
    error for a folder that is not one or holds none."""
    from teleop.record_synthetic import mesh_files

    found = {}
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise TeleopError(f"--objects {folder}: no such folder")
        found[folder] = mesh_files(folder, "--objects")
    return found


def _check_sources(sources: tuple[str, ...]) -> None:
    unknown = [s for s in sources if s not in SOURCES]
    if unknown or not sources:
        raise TeleopError(
            f"--sources {','.join(unknown) or '(none)'}: use {' and/or '.join(SOURCES)}"
        )


def bench(
    recordings: list[Path],
    hand: str = "adroit",
    sources: tuple[str, ...] = SOURCES,
    out: str | Path | None = None,
    estimate: EstimateSettings | None = None,
    progress: bool = True,
    grasp_eval: bool = False,
    grip: bool = True,
    palm_clearance: float = CLEARANCE,
    meshes: dict[Path, Path] | None = None,
) -> dict:
    """Every recording under every source, the estimate read with ``estimate`` (``meshes``:
    the mesh of each recording of a mesh object, ``object_recordings``); the report (module
    docstring)."""
    from teleop.hands import load_hand

    meshes = meshes or {}
    _check_sources(sources)
    estimate = (estimate or EstimateSettings()).check()
    check_clearance(palm_clearance)
    if not recordings:
        raise TeleopError("grasp transfer needs at least one recording")
    log = None
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        log = Path(out) / "runs.jsonl"
    done = kept_rows(log)
    if log is not None and log.is_file() and not log.read_bytes().endswith(b"\n"):
        with log.open("a") as f:  # a line a killed run cut short: the next row starts anew
            f.write("\n")
    rows: dict[str, list[dict]] = {s: [] for s in sources}
    jobs = [(r, s) for s in sources for r in recordings]
    digests = {r: _digest(r) for r in recordings}  # once per file, not once per source
    hand_digest = _hand_digest(load_hand(hand))
    with tqdm(total=len(jobs), desc="transfer", disable=not progress, dynamic_ncols=True) as bar:
        for recording, source in jobs:
            row = done.get((_key(recording), source))
            wanted = _settings(hand, source, estimate, grip, palm_clearance)
            wanted["recording_sha256"] = digests[recording]  # a remade file is run again
            wanted["hand_sha256"] = hand_digest  # so is an edited hand
            if (
                row is None
                or any(row.get(k) != v for k, v in wanted.items())
                or (grasp_eval and row["success"] and "at_rest" not in row)
            ):
                row = run_one(
                    recording,
                    hand,
                    source,
                    estimate,
                    grasp_eval,
                    grip,
                    palm_clearance,
                    object_mesh=meshes.get(recording),
                )
                row["recording_sha256"] = wanted["recording_sha256"]
                row["hand_sha256"] = hand_digest
                if log is not None:
                    with log.open("a") as f:
                        f.write(json.dumps(row) + "\n")
            rows[source].append(row)
            bar.update(1)
    return {
        "hand": hand,
        "separation": estimate.separation,
        "shape_confidence": estimate.shape_confidence,
        "contact_snap": estimate.contact_snap,
        "carry_smoothing": estimate.carry_smoothing,
        "palm_clearance": palm_clearance,
        "recordings": len(recordings),
        "sources": {s: summarise(r) for s, r in rows.items()},
        "runs": [r for s in sources for r in rows[s]],
    }


def main(argv: list[str] | None = None) -> int:
    from estimator.cli import ArgumentParser

    p = ArgumentParser(prog="python -m teleop.transfer", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="grasp transfer over a set of recordings")
    b.add_argument("--hand", default="adroit", help="a robot hand of assets/hands or a TOML file")
    b.add_argument(
        "--recordings",
        nargs="+",
        default=None,
        help="recordings or folders of them (default: the seeded set)",
    )
    b.add_argument(
        "--objects",
        nargs="+",
        default=None,
        metavar="DIR",
        help="folders of meshes (OBJ/STL/PLY) added to the set: each mesh recorded once into the "
        "cache (record_synthetic's folder mode)",
    )
    b.add_argument(
        "--no-set",
        action="store_true",
        help="leave the seeded set out: the --objects meshes alone",
    )
    b.add_argument(
        "--quick",
        action="store_true",
        help=f"the first {QUICK_COUNT} recordings of each split of the seeded set",
    )
    b.add_argument("--sources", default="truth,estimate", help="truth and/or estimate")
    b.add_argument("--checkpoint", default=None, help="estimator checkpoint (default: shipped)")
    b.add_argument(
        "--separation",
        default=DEFAULT_SEPARATION,
        help="the estimate's hand-object separation (teleop.run --separation)",
    )
    b.add_argument(
        "--shape-confidence",
        type=float,
        default=SHAPE_CONFIDENCE,
        help="the estimate's shape hold (teleop.run --shape-confidence; 0: off)",
    )
    b.add_argument(
        "--contact-snap",
        type=float,
        default=MAX_SHIFT,
        metavar="M",
        help="the estimate's contact snap (teleop.run --contact-snap; 0: off)",
    )
    b.add_argument(
        "--carry-smoothing",
        type=float,
        default=CARRY_TAU,
        metavar="S",
        help="the estimate's carry smoothing (teleop.run --carry-smoothing; 0: off)",
    )
    b.add_argument("--no-grip", action="store_true", help="teleop.run --no-grip")
    b.add_argument(
        "--palm-clearance",
        type=float,
        default=CLEARANCE,
        metavar="M",
        help="teleop.run --palm-clearance (0: off)",
    )
    b.add_argument(
        "--grasp-eval",
        action="store_true",
        help="score each lifted run's grasp with teleop.grasp_eval (about 10 s each)",
    )
    b.add_argument("--out", default=None, help="a folder for runs.jsonl (resumable)")
    b.add_argument("--json", action="store_true", help="print the whole report as JSON")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    f = sub.add_parser("plot", help="a figure of benches' --out folders (teleop.transfer_plot)")
    f.add_argument("folders", nargs="+", help="--out folders of benches (their runs.jsonl)")
    f.add_argument("--out", default="transfer.png", help="the PNG to write")
    args = p.parse_args(argv)
    if args.command == "plot":
        from teleop.transfer_plot import plot

        groups = bench_groups(args.folders)
        print(plot({label: summarise(rows) for label, rows in groups.items()}, args.out))
        return 0
    from teleop.recording_sets import END, REACH, recording_files, seeded_set

    sources = tuple(s for s in args.sources.split(",") if s)
    estimate = EstimateSettings(
        args.checkpoint,
        args.separation,
        args.shape_confidence,
        args.contact_snap,
        args.carry_smoothing,
    )
    # before any recording is made, even where the rows would be reused
    _check_sources(sources)
    estimate.check()
    check_clearance(args.palm_clearance)
    _mesh_files(args.objects or [])
    if args.no_set and (args.recordings or not args.objects):
        raise TeleopError("--no-set leaves the seeded set out of --objects: give --objects alone")
    count = QUICK_COUNT if args.quick else DEFAULT_COUNT
    reach = QUICK_REACH_COUNT if args.quick else REACH_COUNT
    ends = QUICK_END_COUNT if args.quick else END_COUNT
    files = (
        recording_files(args.recordings)
        if args.recordings
        else []
        if args.no_set
        else seeded_set(
            {"train": count, "test": count, REACH: reach, END: ends}, progress=not args.quiet
        )
    )
    extra, meshes, coverage = object_recordings(args.objects or [], progress=not args.quiet)
    report = bench(
        files + extra,
        args.hand,
        sources,
        args.out,
        estimate,
        not args.quiet,
        args.grasp_eval,
        not args.no_grip,
        args.palm_clearance,
        meshes,
    )
    if coverage:
        report["objects"] = coverage
    if args.json:
        print(json.dumps(report))
    else:
        for source, s in report["sources"].items():
            splits = ", ".join(f"{k} {v['success']}/{v['runs']}" for k, v in s["splits"].items())
            ng, end = s["no_grasp"], s["end_grasps"]
            print(
                f"{report['hand']} {source}: {s.get('success', 0)}/{s['runs']} lifted "
                f"({splits}); pushed before the grasp {s.get('pushed_before_grasp')}; "
                f"no-grasp left on the table {ng['stayed_on_table']}/{ng['runs']}; one end "
                f"held there {end['held_there']}/{end['runs']}; tracking "
                f"palm {s['palm_tracking_mm']} mm, fingertips {s['fingertip_tracking_mm']} mm"
            )
        for c in coverage:
            print(f"objects {c['folder']}: {c['recorded']} of {c['meshes']} meshes recorded")
    return 0


if __name__ == "__main__":
    from teleop.cli import run as run_cli

    sys.exit(run_cli(main))
