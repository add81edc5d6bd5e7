"""teleop.recording: the recording file format, its loader, saver and ``check`` command."""

from __future__ import annotations

import contextlib
import json
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from estimator.camera import Intrinsics
from teleop import TeleopError
from teleop.recording import (
    Recording,
    RecordingError,
    first_object_pose,
    load_recording,
    main,
    save_recording,
)

T, H, W = 4, 6, 8


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def valid_arrays(t: int = T, h: int = H, w: int = W) -> dict[str, np.ndarray]:
    """A complete, valid file's arrays (every optional key present)."""
    rng = np.random.default_rng(0)
    pose = np.eye(4)
    pose[:3, :3] = _rotation_z(0.3)
    pose[:3, 3] = [0.1, -0.2, 0.5]
    return {
        "format_version": np.array(1),
        "depth": rng.integers(0, 2000, (t, h, w), dtype=np.uint16),
        "intrinsics": np.array([10.0, 11.0, (w - 1) / 2, (h - 1) / 2]),
        "timestamps": np.arange(t, dtype=np.float64) / 30.0,
        "joints": rng.normal(0, 0.1, (t, 21, 3)).astype(np.float32),
        "camera_to_world": pose,
        "rgb": rng.integers(0, 256, (t, h, w, 3), dtype=np.uint8),
        "meta": np.array(json.dumps({"object": "mug", "source": "synth"})),
    }


def write_raw(path: Path, arrays: dict) -> Path:
    """An .npz as any tool might write it (np.savez pickles object arrays)."""
    with path.open("wb") as f:
        np.savez(f, **arrays)
    return path


def assert_same(a: Recording, b: Recording) -> None:
    for key in ("depth", "intrinsics", "timestamps", "joints", "camera_to_world", "rgb"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert x.dtype == y.dtype and np.array_equal(x, y), key
    assert a.meta == b.meta


def message(excinfo: pytest.ExceptionInfo) -> str:
    text = str(excinfo.value)
    assert "\n" not in text
    return text


# --- round trips --------------------------------------------------------------------------


def test_npz_round_trip_is_equal_compressed_and_deterministic(tmp_path):
    rec = load_recording(write_raw(tmp_path / "raw.npz", valid_arrays()))
    assert rec.frames == T
    assert rec.fps == pytest.approx(30.0)
    assert rec.meta == {"object": "mug", "source": "synth"}
    assert rec.intrinsics_obj() == Intrinsics(10.0, 11.0, 3.5, 2.5, width=W, height=H)
    save_recording(rec, tmp_path / "a.npz")
    save_recording(rec, tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        assert {i.compress_type for i in zf.infolist()} == {zipfile.ZIP_DEFLATED}
    assert_same(load_recording(tmp_path / "a.npz"), rec)
    assert not list(tmp_path.glob(".*.tmp"))


def test_minimal_recording_round_trip(tmp_path):
    rec = Recording(
        depth=np.zeros((1, 2, 3), np.uint16),
        intrinsics=np.array([1.0, 1, 1, 0.5]),
        timestamps=np.array([0.25]),
    )
    save_recording(rec, tmp_path / "r.npz")
    back = load_recording(tmp_path / "r.npz")
    assert_same(back, rec)
    assert back.fps is None
    assert back.present_keys() == ["depth", "intrinsics", "timestamps"]
    with np.load(tmp_path / "r.npz") as z:
        assert sorted(z.files) == ["depth", "format_version", "intrinsics", "timestamps"]


def write_pngs(folder: Path, depth: np.ndarray, intrinsics: dict | None = None) -> Path:
    folder.mkdir()
    for i, frame in enumerate(depth):
        Image.fromarray(frame).save(folder / f"frame_{i:04d}.png")
    spec = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5} if intrinsics is None else intrinsics
    (folder / "intrinsics.json").write_text(json.dumps(spec))
    return folder


def test_png_folder_round_trip(tmp_path):
    depth = valid_arrays()["depth"]
    folder = write_pngs(
        tmp_path / "pngs", depth, {"fx": 10, "fy": 11, "cx": 3.5, "cy": 2.5, "fps": 15}
    )
    rec = load_recording(folder)
    assert np.array_equal(rec.depth, depth) and rec.depth.dtype == np.uint16
    assert np.array_equal(rec.intrinsics, [10.0, 11.0, 3.5, 2.5])
    assert np.allclose(rec.timestamps, np.arange(T) / 15) and rec.fps == pytest.approx(15)
    save_recording(rec, tmp_path / "r.npz")
    assert_same(load_recording(tmp_path / "r.npz"), rec)


def test_png_folder_default_fps_and_timestamps_txt(tmp_path):
    depth = valid_arrays()["depth"]
    assert load_recording(write_pngs(tmp_path / "a", depth)).fps == pytest.approx(30)
    folder = write_pngs(tmp_path / "b", depth)
    (folder / "timestamps.txt").write_text("0.5\n0.6\n\n0.75\n0.8\n")
    assert np.array_equal(load_recording(folder).timestamps, [0.5, 0.6, 0.75, 0.8])


# --- bad npz files: one line naming the key (and frame) ------------------------------------


def _set(key, value):
    def change(a):
        a[key] = value(a) if callable(value) else value

    return change


def _drop(key):
    return lambda a: a.pop(key)


def _edit(key, fn):
    def change(a):
        a[key] = a[key].copy()
        fn(a[key])

    return change


def _reflect(m):
    m[:3, 0] *= -1


BAD_NPZ = {
    "missing depth": (_drop("depth"), ["depth", "missing"]),
    "missing intrinsics": (_drop("intrinsics"), ["intrinsics", "missing"]),
    "missing timestamps": (_drop("timestamps"), ["timestamps", "missing"]),
    "missing format_version": (_drop("format_version"), ["format_version", "missing"]),
    "unknown key": (_set("fps", np.array(30.0)), ["'fps'", "unknown"]),
    "depth dtype": (
        _set("depth", lambda a: a["depth"].astype(np.float32)),
        ["depth", "uint16", "float32"],
    ),
    "depth 2-d": (_set("depth", lambda a: a["depth"][0]), ["depth", "(T, H, W)"]),
    "zero frames": (
        lambda a: a.update({k: a[k][:0] for k in ("depth", "timestamps", "joints", "rgb")}),
        ["depth", "zero frames"],
    ),
    "intrinsics shape": (_set("intrinsics", np.array([1.0, 1, 1])), ["intrinsics", "(4,)", "(3,)"]),
    "intrinsics dtype": (_set("intrinsics", np.array([10, 10, 3, 2])), ["intrinsics", "int64"]),
    "fx zero": (_edit("intrinsics", lambda v: v.__setitem__(0, 0.0)), ["intrinsics", "fx"]),
    "fy negative": (_edit("intrinsics", lambda v: v.__setitem__(1, -5.0)), ["intrinsics", "fy"]),
    "cx outside": (_edit("intrinsics", lambda v: v.__setitem__(2, W + 3.0)), ["intrinsics", "cx"]),
    "cy outside": (_edit("intrinsics", lambda v: v.__setitem__(3, -2.0)), ["intrinsics", "cy"]),
    "intrinsics nan": (
        _edit("intrinsics", lambda v: v.__setitem__(3, np.nan)),
        ["intrinsics", "cy", "nan"],
    ),
    "timestamps repeat": (
        _edit("timestamps", lambda v: v.__setitem__(2, v[1])),
        ["timestamps", "frame 2"],
    ),
    "timestamps backwards": (
        _edit("timestamps", lambda v: v.__setitem__(3, -1.0)),
        ["timestamps", "frame 3"],
    ),
    "timestamps nan": (
        _edit("timestamps", lambda v: v.__setitem__(1, np.nan)),
        ["timestamps", "frame 1"],
    ),
    "timestamps inf": (
        _edit("timestamps", lambda v: v.__setitem__(3, np.inf)),
        ["timestamps", "frame 3"],
    ),
    "timestamps dtype": (
        _set("timestamps", lambda a: a["timestamps"].astype(np.float32)),
        ["timestamps", "float64", "float32"],
    ),
    "timestamps length": (
        _set("timestamps", lambda a: a["timestamps"][:-1]),
        ["timestamps", f"({T},)", f"({T - 1},)"],
    ),
    "joints frames": (_set("joints", lambda a: a["joints"][:-1]), ["joints", f"({T}, 21, 3)"]),
    "joints count": (_set("joints", lambda a: a["joints"][:, :20]), ["joints", "(T, 21, 3)"]),
    "joints dtype": (
        _set("joints", lambda a: a["joints"].astype(np.float64)),
        ["joints", "float32", "float64"],
    ),
    "joints nan": (
        _edit("joints", lambda v: v.__setitem__((2, 5, 1), np.nan)),
        ["joints", "frame 2"],
    ),
    "camera_to_world scaled": (
        _edit(
            "camera_to_world", lambda m: m.__setitem__((slice(0, 3), slice(0, 3)), 2 * m[:3, :3])
        ),
        ["camera_to_world", "rigid"],
    ),
    "camera_to_world reflection": (_edit("camera_to_world", _reflect), ["camera_to_world", "det"]),
    "camera_to_world last row": (
        _edit("camera_to_world", lambda m: m.__setitem__((3, 0), 0.5)),
        ["camera_to_world", "last row"],
    ),
    "camera_to_world inf": (
        _edit("camera_to_world", lambda m: m.__setitem__((0, 3), np.inf)),
        ["camera_to_world", "non-finite"],
    ),
    "camera_to_world shape": (_set("camera_to_world", np.eye(3)), ["camera_to_world", "(4, 4)"]),
    "rgb size": (_set("rgb", lambda a: a["rgb"][:, :, 1:]), ["rgb", f"({T}, {H}, {W}, 3)"]),
    "rgb dtype": (_set("rgb", lambda a: a["rgb"].astype(np.uint16)), ["rgb", "uint8"]),
    "meta bad json": (_set("meta", np.array("{not json")), ["meta", "JSON"]),
    "meta not object": (_set("meta", np.array("[1, 2]")), ["meta", "object"]),
    "meta not a string": (_set("meta", np.array(3)), ["meta", "unicode"]),
    "format_version 2": (_set("format_version", np.array(2)), ["format_version", "unsupported"]),
    "format_version float": (_set("format_version", np.array(1.0)), ["format_version", "integer"]),
    "format_version 1-d": (_set("format_version", np.array([1])), ["format_version", "0-d"]),
    "object array": (_set("depth", np.array([1, "a"], dtype=object)), ["depth", "allow_pickle"]),
}


@pytest.mark.parametrize("case", BAD_NPZ)
def test_bad_npz_is_one_line_naming_file_and_key(tmp_path, case):
    change, expected = BAD_NPZ[case]
    arrays = valid_arrays()
    change(arrays)
    path = write_raw(tmp_path / "bad.npz", arrays)
    with pytest.raises(RecordingError) as excinfo:
        load_recording(path)
    text = message(excinfo)
    assert str(path) in text
    for part in expected:
        assert part in text


def test_pickled_object_array_is_refused(tmp_path):
    arrays = valid_arrays()
    arrays["meta"] = np.array({"object": "mug"}, dtype=object)  # a dict only pickle can store
    path = write_raw(tmp_path / "pickled.npz", arrays)
    with pytest.raises(RecordingError, match="meta") as excinfo:
        load_recording(path)
    assert isinstance(excinfo.value, TeleopError) and "pickle" in message(excinfo)


@pytest.mark.parametrize("content", [b"", b"hello, not a zip\n", b"PK\x03\x04truncated"])
def test_not_an_npz(tmp_path, content):
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    with pytest.raises(RecordingError) as excinfo:
        load_recording(path)
    assert str(path) in message(excinfo)


def test_npy_and_missing_file(tmp_path):
    np.save(tmp_path / "depth.npy", np.zeros((1, 2, 2), np.uint16))
    with pytest.raises(RecordingError, match=r"not an \.npz"):
        load_recording(tmp_path / "depth.npy")
    with pytest.raises(RecordingError, match="no such file"):
        load_recording(tmp_path / "absent.npz")


def test_corrupt_member_names_key(tmp_path):
    path = tmp_path / "r.npz"
    save_recording(load_recording(write_raw(tmp_path / "raw.npz", valid_arrays())), path)
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("depth.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    data[start + 10 : start + 40] = bytes(30)  # inside depth's deflate stream
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="depth") as excinfo:
        load_recording(path)
    message(excinfo)


def write_bomb(path: Path, shape: tuple[int, ...], data_bytes: int) -> Path:
    """A recording whose depth header claims ``shape`` (uint16), followed by ``data_bytes``
    zero bytes, deflated: a few hundred kB that would expand to much more."""
    arrays = valid_arrays()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for key, value in arrays.items():
            if key != "depth":
                with zf.open(f"{key}.npy", "w") as f:
                    np.lib.format.write_array(f, value)
        with zf.open("depth.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(
                f, {"descr": "<u2", "fortran_order": False, "shape": shape}
            )
            chunk = bytes(2**20)
            for _ in range(data_bytes // len(chunk)):
                f.write(chunk)
    return path


def test_a_zip_bomb_is_refused_from_its_headers_without_decompressing(tmp_path):
    import time
    import tracemalloc

    # a header claiming 100,000 frames of 640 x 480 (57 GiB) with no data behind it: over the
    # default cap
    claim = write_bomb(tmp_path / "claim.npz", (100_000, 480, 640), 0)
    # 40 MiB of zeros compressed into ~40 kB: over a cap of 16 MiB
    real = write_bomb(tmp_path / "real.npz", (64, 640, 512), 40 * 2**20)
    assert real.stat().st_size < 2**20
    for path, cap, expected in (
        (claim, None, "uint16 of shape (100000, 480, 640) would take 57.2 GiB"),
        (real, 16 * 2**20, "uint16 of shape (64, 640, 512) would take 40 MiB decompressed"),
    ):
        tracemalloc.start()
        start = time.perf_counter()
        with pytest.raises(RecordingError) as excinfo:
            load_recording(path) if cap is None else load_recording(path, max_bytes=cap)
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        text = message(excinfo)
        assert text.startswith(f"{path}: depth: {expected}") and "over the cap of" in text
        assert seconds < 0.5 and peak < 4 * 2**20, (seconds, peak)
    # a recording of exactly the cap loads; one byte less refuses it at its last key
    arrays = valid_arrays()
    total = sum(value.nbytes for value in arrays.values())
    good = write_raw(tmp_path / "good.npz", arrays)
    load_recording(good, max_bytes=total)
    with pytest.raises(RecordingError) as excinfo:
        load_recording(good, max_bytes=total - 1)
    meta = arrays["meta"]
    assert message(excinfo) == (
        f"{good}: meta: {meta.dtype} of shape () would take {meta.nbytes} bytes decompressed "
        f"({total} bytes with the keys before it): over the cap of {total - 1} bytes for a "
        "recording"
    )
    # a folder of PNGs: the first frame's size times the frames
    folder = write_pngs(tmp_path / "pngs", arrays["depth"])
    load_recording(folder, max_bytes=arrays["depth"].nbytes)
    with pytest.raises(RecordingError) as excinfo:
        load_recording(folder, max_bytes=arrays["depth"].nbytes - 1)
    assert message(excinfo) == (
        f"{folder}: 4 frames of 8x6 would take 384 bytes: over the cap of 383 bytes for a recording"
    )


# --- in-memory recordings and saving ------------------------------------------------------


def test_validate_and_save_refuse_bad_recordings(tmp_path):
    good = load_recording(write_raw(tmp_path / "raw.npz", valid_arrays()))
    bad = [
        (Recording(good.depth.tolist(), good.intrinsics, good.timestamps), "depth"),
        (Recording(good.depth, good.intrinsics, good.timestamps, meta=["x"]), "meta"),
        (Recording(good.depth, good.intrinsics, good.timestamps, meta={"a": np.nan}), "meta"),
        (Recording(good.depth, good.intrinsics, good.timestamps, meta={1: "int key"}), "meta"),
        (Recording(good.depth, good.intrinsics, good.timestamps, meta={"a": (1, 2)}), "meta"),
        (Recording(good.depth, good.intrinsics, good.timestamps, meta={"a": np.int64(1)}), "meta"),
    ]
    for rec, key in bad:
        with pytest.raises(RecordingError, match=key):
            rec.validate()
        with pytest.raises(RecordingError, match=key):
            save_recording(rec, tmp_path / "out.npz")
    assert not (tmp_path / "out.npz").exists()


def test_save_to_unwritable_place_names_path(tmp_path):
    rec = load_recording(write_raw(tmp_path / "raw.npz", valid_arrays()))
    target = tmp_path / "no" / "such" / "folder" / "r.npz"
    with pytest.raises(RecordingError) as excinfo:
        save_recording(rec, target)
    assert str(target) in message(excinfo)
    with pytest.raises(RecordingError) as excinfo:
        save_recording(rec, tmp_path)  # a folder: the rename onto it fails
    assert str(tmp_path) in message(excinfo)


# --- bad PNG folders ----------------------------------------------------------------------


def test_bad_png_folders(tmp_path):
    depth = valid_arrays()["depth"]

    def expect_error(folder: Path, *parts: str) -> None:
        with pytest.raises(RecordingError) as excinfo:
            load_recording(folder)
        text = message(excinfo)
        for part in parts:
            assert part in text

    folder = write_pngs(tmp_path / "eight_bit", depth)
    Image.fromarray(depth[2].astype(np.uint8)).save(folder / "frame_0002.png")
    expect_error(folder, "frame_0002.png", "16-bit")

    folder = write_pngs(tmp_path / "size", depth)
    Image.fromarray(depth[1][:, :-1].copy()).save(folder / "frame_0001.png")
    expect_error(folder, "frame_0001.png", "differs")

    folder = write_pngs(tmp_path / "garbage", depth)
    (folder / "frame_0003.png").write_bytes(b"not a png")
    expect_error(folder, "frame_0003.png")

    folder = write_pngs(tmp_path / "no_json", depth)
    (folder / "intrinsics.json").unlink()
    expect_error(folder, "intrinsics.json")

    for i, (spec, parts) in enumerate(
        [
            ({"fx": 10, "fy": 11, "cx": 3.5}, ["intrinsics.json", "cy"]),
            ({"fx": 10, "fy": 11, "cx": 3.5, "cy": 2.5, "k1": 0}, ["intrinsics.json", "k1"]),
            ({"fx": "10", "fy": 11, "cx": 3.5, "cy": 2.5}, ["intrinsics.json", "fx"]),
            ({"fx": 10, "fy": 11, "cx": 3.5, "cy": 2.5, "fps": 0}, ["intrinsics.json", "fps"]),
            ({"fx": 10, "fy": 11, "cx": 99, "cy": 2.5}, ["intrinsics", "cx"]),
            ([10, 11, 3.5, 2.5], ["intrinsics.json", "object"]),
        ]
    ):
        folder = write_pngs(tmp_path / f"spec{i}", depth, spec)
        expect_error(folder, *parts)

    folder = write_pngs(tmp_path / "times_count", depth)
    (folder / "timestamps.txt").write_text("0\n1\n2\n")
    expect_error(folder, "timestamps.txt", "3 timestamps for 4")

    folder = write_pngs(tmp_path / "times_text", depth)
    (folder / "timestamps.txt").write_text("0\n1\nsoon\n3\n")
    expect_error(folder, "timestamps.txt", "line 3")

    folder = write_pngs(tmp_path / "times_order", depth)
    (folder / "timestamps.txt").write_text("0\n1\n1\n3\n")
    expect_error(folder, "timestamps", "frame 2")

    folder = write_pngs(tmp_path / "both", depth, {"fx": 10, "fy": 11, "cx": 3, "cy": 2, "fps": 5})
    (folder / "timestamps.txt").write_text("0\n1\n2\n3\n")
    expect_error(folder, "timestamps.txt", "fps")

    empty = tmp_path / "empty"
    write_pngs(empty, depth[:0])
    expect_error(empty, "*.png")


def _png_with_header(width: int, height: int) -> bytes:
    """A 16-bit grey PNG that claims ``width`` x ``height`` pixels and holds almost nothing."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    header = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(bytes(64)))
        + chunk(b"IEND", b"")
    )


def _replace_frame(image_bytes: bytes):
    def change(folder: Path) -> None:
        (folder / "frame_0001.png").write_bytes(image_bytes)

    return change


def _rgb(folder: Path) -> None:
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(folder / "frame_0001.png")


def _jpeg(folder: Path) -> None:
    Image.fromarray(np.zeros((H, W), np.uint8)).save(folder / "frame_0001.png", format="JPEG")


def _truncate(folder: Path) -> None:
    png = folder / "frame_0001.png"
    png.write_bytes(png.read_bytes()[:60])


def _intrinsics_text(text: str):
    def change(folder: Path) -> None:
        (folder / "intrinsics.json").write_text(text)

    return change


MORE_BAD_FOLDERS = {
    "rgb frame": (_rgb, ["frame_0001.png", "mode RGB"]),
    "jpeg named png": (_jpeg, ["frame_0001.png", "mode L"]),
    "truncated frame": (_truncate, ["frame_0001.png", "not a readable PNG"]),
    "a huge frame header": (
        _replace_frame(_png_with_header(30_000, 30_000)),
        ["frame_0001.png", "exceeds limit"],
    ),
    "a header without its pixels": (
        _replace_frame(_png_with_header(W, H)),
        ["frame_0001.png", "truncated"],
    ),
    "a folder named png": (lambda f: (f / "frame_0009.png").mkdir(), ["frame_0009.png"]),
    "garbled json": (_intrinsics_text('{"fx": 10, fy'), ["intrinsics.json", "JSON"]),
    "json of hundreds of digits": (
        _intrinsics_text('{"fx": 1' + "0" * 400 + ', "fy": 11, "cx": 3.5, "cy": 2.5}'),
        ["intrinsics.json", "fx", "out of range"],
    ),
    "deeply nested json": (
        _intrinsics_text("[" * 100_000 + "]" * 100_000),
        ["intrinsics.json", "nested"],
    ),
    "nan in json": (
        _intrinsics_text('{"fx": NaN, "fy": 11, "cx": 3.5, "cy": 2.5}'),
        ["intrinsics", "fx is nan"],
    ),
    "binary timestamps": (
        lambda f: (f / "timestamps.txt").write_bytes(b"\xff\xfe0\n"),
        ["timestamps.txt", "not readable"],
    ),
}


@pytest.mark.parametrize("case", MORE_BAD_FOLDERS)
def test_more_bad_png_folders_are_one_line_naming_the_file(tmp_path, case):
    change, expected = MORE_BAD_FOLDERS[case]
    folder = write_pngs(tmp_path / "pngs", valid_arrays()["depth"])
    change(folder)
    with pytest.raises(RecordingError) as excinfo:
        load_recording(folder)
    text = message(excinfo)
    assert text.startswith(str(folder))
    for part in expected:
        assert part in text


def test_other_files_beside_the_pngs_are_ignored(tmp_path):
    folder = write_pngs(tmp_path / "pngs", valid_arrays()["depth"])
    (folder / "notes.txt").write_text("taken on a Tuesday")
    (folder / "preview.jpg").write_bytes(b"\xff\xd8 not really")
    assert load_recording(folder).frames == T


# --- meta ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("meta", "key"),
    [
        ({"object_poses": [["0", 0, 0, 1, 0, 0, 0]]}, "object_poses[0]"),
        ({"object_poses": [[0, 0, 0, 1, 0, 0]]}, "object_poses[0]"),
        ({"object_poses": 3}, "object_poses[0]"),
        ({"object_poses": [[0, 0, 10**400, 1, 0, 0, 0]]}, "object_poses[0]"),
        ({"object": {"name": "mug_001", "pose": [0, 0, float("nan"), 1, 0, 0, 0]}}, "object.pose"),
        ({"object": {"name": "mug_001", "pose": "on the table"}}, "object.pose"),
    ],
)
def test_a_malformed_object_pose_in_meta_is_one_line(meta, key):
    with pytest.raises(TeleopError) as e:
        first_object_pose(meta, "rec.npz")
    assert str(e.value).startswith(f"rec.npz: meta: {key} must be 7 finite numbers")
    assert "\n" not in str(e.value)
    assert first_object_pose({"object": {"name": "mug_001"}}) is None
    np.testing.assert_array_equal(
        first_object_pose({"object": {"pose": [0, 0, 1, 1, 0, 0, 0]}}), [0, 0, 1, 1, 0, 0, 0]
    )


# --- command line -------------------------------------------------------------------------


def test_check_command(tmp_path, capsys):
    from teleop.cli import run

    path = write_raw(tmp_path / "r.npz", valid_arrays())
    assert run(main, ["check", str(path)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == {
        "path": str(path),
        "frames": T,
        "height": H,
        "width": W,
        "fps": 30.0,
        "keys": ["depth", "intrinsics", "timestamps", "joints", "camera_to_world", "rgb", "meta"],
    }
    arrays = valid_arrays()
    arrays["timestamps"][2] = 0.0
    write_raw(path, arrays)
    assert run(main, ["check", str(path)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "timestamps" in err and "frame 2" in err


def test_check_command_as_module(tmp_path):
    path = tmp_path / "junk.npz"
    path.write_text("junk")
    result = subprocess.run(
        [sys.executable, "-m", "teleop.recording", "check", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 1
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert str(path) in result.stderr


# --- random malformed files: a Recording or a RecordingError, nothing else -----------------

DTYPES = [
    np.uint8,
    np.uint16,
    np.int64,
    np.float16,
    np.float32,
    np.float64,
    ">f8",
    np.bool_,
    np.complex64,
    "U3",
]


KINDS = ["drop", "extra", "dtype", "shape", "nonfinite", "values", "object"]


@st.composite
def malformed_arrays(draw) -> dict:
    """A valid file's arrays with up to three random mutations."""
    arrays = valid_arrays(draw(st.integers(1, 3)), draw(st.integers(1, 3)), draw(st.integers(1, 3)))
    mutations = draw(
        st.lists(st.tuples(st.sampled_from(list(arrays)), st.sampled_from(KINDS)), max_size=3)
    )
    for key, kind in mutations:
        value = arrays.get(key)
        if value is None or value.size == 0 or value.dtype == object:
            continue  # dropped, emptied or pickled before
        if kind == "drop":
            del arrays[key]
        elif kind == "extra":
            arrays[draw(st.text("abcxyz_", min_size=1, max_size=5))] = value
        elif kind == "dtype":
            with contextlib.suppress(ValueError):  # text that is no number stays text
                arrays[key] = value.astype(draw(st.sampled_from(DTYPES)))
        elif kind == "shape" and value.ndim == 0:
            arrays[key] = draw(st.sampled_from([value[None], value.reshape(1, 1)]))
        elif kind == "shape":
            arrays[key] = draw(
                st.sampled_from(
                    [
                        value[:0],
                        value[None],
                        value.reshape(-1),
                        np.array(value.reshape(-1)[0]),
                        value[..., :-1],
                    ]
                )
            )
        elif kind == "nonfinite" and value.dtype.kind == "f":
            value = value.copy()
            index = draw(st.integers(0, value.size - 1))
            value.reshape(-1)[index] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
            arrays[key] = value
        elif kind == "values" and value.dtype.kind in "fiu":
            values = draw(st.lists(st.floats(-1e3, 1e3), min_size=value.size, max_size=value.size))
            if draw(st.booleans()):
                values.sort()  # timestamps may come out valid
            arrays[key] = np.array(values).reshape(value.shape).astype(value.dtype)
        elif kind == "values" and key == "meta":
            arrays[key] = np.array(
                draw(
                    st.one_of(
                        st.text(max_size=8),
                        st.recursive(
                            st.none() | st.booleans() | st.floats() | st.text(max_size=3),
                            lambda c: (
                                st.lists(c, max_size=3)
                                | st.dictionaries(st.text(max_size=3), c, max_size=3)
                            ),
                            max_leaves=6,
                        ).map(json.dumps),
                    )
                )
            )
        elif kind == "object":
            arrays[key] = np.array([value, None], dtype=object)
    return arrays


def _loads_or_one_line_error(path) -> None:
    """A recording loads and validates, or its error is one line naming the file."""
    try:
        rec = load_recording(path)
    except RecordingError as e:
        assert "\n" not in str(e) and str(path) in str(e)
    else:
        rec.validate()


@settings(max_examples=60, deadline=None)
@given(arrays=malformed_arrays())
def test_random_malformed_files_give_recording_or_recording_error(tmp_path_factory, arrays):
    _loads_or_one_line_error(write_raw(tmp_path_factory.getbasetemp() / "random.npz", arrays))


@st.composite
def damaged_bytes(draw, original: bytes) -> bytes:
    """``original`` cut short, or with up to eight bytes overwritten."""
    if draw(st.booleans()):
        return original[: draw(st.integers(0, len(original) - 1))]
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 8))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    return bytes(data)


@pytest.fixture(scope="module")
def saved_recording(tmp_path_factory) -> bytes:
    """The bytes of a valid compressed recording, every optional key present."""
    raw = write_raw(tmp_path_factory.mktemp("valid") / "raw.npz", valid_arrays(3, 4, 5))
    path = raw.with_name("saved.npz")
    save_recording(load_recording(raw), path)
    return path.read_bytes()


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_damaged_files_give_recording_or_recording_error(tmp_path_factory, saved_recording, data):
    path = tmp_path_factory.getbasetemp() / "damaged.npz"
    path.write_bytes(data.draw(damaged_bytes(saved_recording)))
    _loads_or_one_line_error(path)


def test_archive_of_a_newer_zip_version_is_one_line(tmp_path, saved_recording):
    """zipfile raises NotImplementedError for a zip version it lacks: still a RecordingError."""
    data = bytearray(saved_recording)
    central = data.index(b"PK\x01\x02")  # the first central directory record
    struct.pack_into("<H", data, central + 6, 64)  # version needed to extract: 6.4
    path = tmp_path / "newer-zip.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"newer-zip\.npz: not a readable \.npz archive"):
        load_recording(path)


def test_archive_with_a_member_flagged_encrypted_is_one_line(tmp_path, saved_recording):
    """zipfile raises RuntimeError for a member whose flags say it is encrypted (a damaged
    byte can set the flag): still a RecordingError naming the file, and read_npz's error."""
    from estimator.errors import EstimatorError
    from estimator.io import read_npz

    data = bytearray(saved_recording)
    central = data.index(b"PK\x01\x02", data.index(b"PK\x01\x02") + 4)  # the second member
    struct.pack_into("<H", data, central + 8, 1)  # general purpose flags: encrypted
    path = tmp_path / "encrypted.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"encrypted\.npz: .*encrypted"):
        load_recording(path)
    with pytest.raises(EstimatorError, match=r"encrypted\.npz: not a readable \.npz archive"):
        read_npz(path)


def test_object_poses_are_read_only_when_every_frame_has_a_pose():
    from teleop.recording import object_poses

    good = [[0.0, 0.0, 0.1, 2.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0]]
    got = object_poses({"object_poses": good}, 2)
    assert got.shape == (2, 7) and np.allclose(got[:, 3], 1.0)  # quaternions normalised
    for bad in (
        [good[0]],
        [good[0], [10**400, 0, 0, 1, 0, 0, 0]],
        [good[0], [True] * 7],
        [good[0], [0.0] * 7],
        "x",
        None,
    ):
        assert object_poses({"object_poses": bad}, 2) is None
