"""The real-dataset readers and their conversion, on tiny fixtures in the datasets' formats."""

import json
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from estimator.camera import SYNTHHANDS
from estimator.cli import run
from estimator.datasets import (
    HANDS2017_TO_PROJECT,
    EgoDexter,
    Hands2017,
    SynthHands,
    convert,
    mirror_joints,
    read_depth_png,
)
from estimator.datasets.__main__ import main
from estimator.datasets.hands2017 import HANDS2017
from estimator.errors import EstimatorError
from estimator.skeleton import TIPS

W, H = 640, 480


def hand_joints_mm(shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    """21 distinct joints (project order, mm) of a flat 'hand' around (20, 10, 600) mm."""
    j = np.zeros((21, 3))
    j[0] = (20, 70, 605)
    for f in range(5):
        for k in range(4):
            j[1 + 4 * f + k] = (20 + (f - 2) * 18 + k, 40 - 18 * k, 600 - f - k)
    return j + np.asarray(shift)


def depth_with_blob(joints_mm: np.ndarray, K=SYNTHHANDS, radius=45) -> np.ndarray:
    """uint16 mm: a wall at 1.5 m and a disc at the joints' depth around their projection."""
    depth = np.full((H, W), 1500, dtype=np.uint16)
    u, v = K.project(joints_mm.mean(axis=0))
    vv, uu = np.mgrid[0:H, 0:W]
    disc = (uu - u) ** 2 + (vv - v) ** 2 <= radius**2
    depth[disc] = np.rint(joints_mm[:, 2].mean() + 0.01 * (uu[disc] - u)).astype(np.uint16)
    return depth


def write_png16(path, depth: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(depth, dtype=np.uint16)).save(path)


def fmt(values, sep) -> str:
    return sep.join(f"{x:.6f}" for x in np.ravel(values))


# ---------------------------------------------------------------------------------------------
# Depth files.


def test_depth_png_reads_as_metres_and_other_pngs_are_refused(tmp_path):
    write_png16(tmp_path / "d.png", np.array([[0, 600], [1500, 65535]], dtype=np.uint16))
    d = read_depth_png(tmp_path / "d.png")
    assert d.dtype == np.float32
    np.testing.assert_allclose(d, [[0, 0.6], [1.5, 65.535]], rtol=1e-6)
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "grey8.png")
    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(tmp_path / "rgb.png")
    (tmp_path / "text.png").write_text("not an image")
    for name, message in (
        ("grey8.png", "16-bit PNG, this one is 8-bit grey"),
        ("rgb.png", "8-bit RGB"),
        ("text.png", "not a PNG"),
        ("none.png", "no such depth image"),
    ):
        with pytest.raises(EstimatorError, match=message) as e:
            read_depth_png(tmp_path / name)
        assert str(tmp_path / name) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(EstimatorError, match="is 2x2, expected 640x480"):
        read_depth_png(tmp_path / "d.png", shape=(H, W))

    # a 16-bit PNG claiming 30000 x 30000 pixels: Pillow's decompression-bomb guard
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    header = struct.pack(">IIBBBBB", 30_000, 30_000, 16, 0, 0, 0, 0)
    (tmp_path / "bomb.png").write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(bytes(64)))
        + chunk(b"IEND", b"")
    )
    with pytest.raises(EstimatorError, match=r"unreadable PNG .*exceeds limit") as e:
        read_depth_png(tmp_path / "bomb.png")
    assert str(e.value).startswith(str(tmp_path / "bomb.png"))


# ---------------------------------------------------------------------------------------------
# SynthHands.


def synthhands_root(tmp_path):
    """male_noobject: frames 0 (hand), 2 (no hand), 3 (depth without joints), 1 missing;
    female_object: frame 5."""
    root = tmp_path / "SynthHands"
    clean = root / "male_noobject" / "seq01" / "cam01" / "01"
    joints = hand_joints_mm()
    joints[7] = (100, 50, 600)
    write_png16(clean / "00000000_depth.png", depth_with_blob(joints))
    (clean / "00000000_joint_pos.txt").write_text(fmt(joints, ",") + "\n")
    write_png16(clean / "00000002_depth.png", np.zeros((H, W), np.uint16))
    (clean / "00000002_joint_pos.txt").write_text(fmt(joints, ", "))
    write_png16(clean / "00000003_depth.png", depth_with_blob(joints))
    (clean / "00000001_color.png").write_bytes(b"")
    inter = root / "female_object" / "seq01" / "cam02" / "01"
    joints2 = hand_joints_mm((-30, 20, 50))
    write_png16(inter / "00000005_depth.png", depth_with_blob(joints2))
    (inter / "00000005_joint_pos.txt").write_text(fmt(joints2, " , ") + " ,\n")
    return root, joints, joints2


def test_synthhands_frames_units_order_and_kinds(tmp_path):
    root, joints, joints2 = synthhands_root(tmp_path)
    reader = SynthHands(root)
    assert reader.subsets == ("male_noobject", "female_object")
    assert len(reader) == 3 and reader.unpaired == 1
    frames = list(reader.frames())
    assert [f.name for f in frames] == [
        "male_noobject/seq01/cam01/01/00000000",
        "male_noobject/seq01/cam01/01/00000002",
        "female_object/seq01/cam02/01/00000005",
    ]
    assert [f.kind for f in frames] == ["clean", "clean", "interacting"]
    f = frames[0]
    assert f.depth_m.shape == (H, W) and f.depth_m.dtype == np.float32
    assert f.joints.shape == (21, 3) and f.joints.dtype == np.float32
    np.testing.assert_allclose(f.joints[7], [0.1, 0.05, 0.6], atol=1e-6)
    np.testing.assert_allclose(f.joints, joints / 1000, atol=1e-6)
    np.testing.assert_allclose(frames[2].joints, joints2 / 1000, atol=1e-6)
    assert f.intrinsics == SYNTHHANDS
    # the blob's depth is where the joints are
    u, v = np.rint(SYNTHHANDS.project(f.joints.mean(0))).astype(int)
    assert abs(f.depth_m[v, u] - f.joints[:, 2].mean()) < 0.002
    only = SynthHands(root, subsets=("female_object",))
    assert len(only) == 1 and next(only.frames()).kind == "interacting"


def test_synthhands_bad_input_is_one_clear_line(tmp_path):
    root, _, _ = synthhands_root(tmp_path)
    with pytest.raises(EstimatorError, match="unknown SynthHands subset 'male'"):
        SynthHands(root, subsets=("male",))
    with pytest.raises(EstimatorError, match="female_noobject: no such SynthHands subset"):
        SynthHands(root, subsets=("female_noobject",))
    with pytest.raises(EstimatorError, match="holds none of the SynthHands subsets"):
        SynthHands(tmp_path / "SynthHands" / "male_noobject")
    bad = root / "female_object" / "seq01" / "cam02" / "01" / "00000005_joint_pos.txt"
    bad.write_text(fmt(np.arange(62), ","))
    reader = SynthHands(root, subsets=("female_object",))
    with pytest.raises(EstimatorError) as e:
        list(reader.frames())
    assert str(e.value) == f"{bad}:1: expected 63 numbers (21 joints x, y, z in mm), found 62"
    bad.write_text(fmt(np.arange(62), ",") + ",abc")
    with pytest.raises(EstimatorError, match=r"_joint_pos.txt:1: not a number: 'abc'"):
        list(reader.frames())


# ---------------------------------------------------------------------------------------------
# Hands2017.


def to_bighand(project: np.ndarray) -> np.ndarray:
    big = np.empty_like(project)
    big[list(HANDS2017_TO_PROJECT)] = project
    return big


def hands2017_root(tmp_path):
    root = tmp_path / "Hands2017"
    images = root / "training" / "images"
    j1 = hand_joints_mm()
    j2 = hand_joints_mm((40, -30, 80))
    big1, big2 = to_bighand(j1), to_bighand(j2)
    big1[6] = (100, 50, 600)  # BigHand's TPIP: the project's thumb MCP (2)
    j1 = big1[list(HANDS2017_TO_PROJECT)]
    for i, j in ((1, j1), (2, j2)):
        write_png16(images / f"image_D{i:08d}.png", depth_with_blob(j, HANDS2017))
    (root / "training" / "Training_Annotation.txt").write_text(
        "image_D00000001.png\t" + fmt(big1, "\t") + "\t\n"
        "\n"
        "image_D00000002.png  " + fmt(big2, " ") + " \n"
    )
    return root, j1, j2


def test_hands2017_reorders_joints_and_reads_both_separators(tmp_path):
    root, j1, j2 = hands2017_root(tmp_path)
    reader = Hands2017(root)
    assert len(reader) == 2
    frames = list(reader)
    assert [f.name for f in frames] == [
        "training/images/image_D00000001.png",
        "training/images/image_D00000002.png",
    ]
    assert all(f.kind == "clean" and f.intrinsics == HANDS2017 for f in frames)
    np.testing.assert_allclose(frames[0].joints[2], [0.1, 0.05, 0.6], atol=1e-6)
    np.testing.assert_allclose(frames[0].joints, j1 / 1000, atol=1e-6)
    np.testing.assert_allclose(frames[1].joints, j2 / 1000, atol=1e-6)
    # the order: BigHand's thumb chain is 1, 6, 7, 8 and the index finger's 2, 9, 10, 11
    assert HANDS2017_TO_PROJECT[1:9] == (1, 6, 7, 8, 2, 9, 10, 11)
    assert sorted(HANDS2017_TO_PROJECT) == list(range(21))


def test_hands2017_bad_input_is_one_clear_line(tmp_path):
    root, _, _ = hands2017_root(tmp_path)
    ann = root / "training" / "Training_Annotation.txt"
    lines = ann.read_text().splitlines()
    ann.write_text(lines[0] + "\n" + "image_D00000002.png " + fmt(np.arange(62), " ") + "\n")
    with pytest.raises(EstimatorError) as e:
        list(Hands2017(root))
    assert str(e.value) == (
        f"{ann}:2: expected 63 numbers (21 joints x, y, z in mm) after the image name, found 62"
    )
    ann.write_text(fmt(np.arange(63), " ") + "\n")
    with pytest.raises(EstimatorError, match=r"Annotation.txt:1: expected an image file name"):
        list(Hands2017(root))
    ann.write_text(lines[0].replace("image_D00000001", "image_D00000009") + "\n")
    with pytest.raises(EstimatorError, match=r"image_D00000009.png: no such depth image"):
        list(Hands2017(root))
    img = root / "training" / "images" / "image_D00000001.png"
    Image.fromarray(np.zeros((H, W), np.uint8)).save(img)
    ann.write_text(lines[0] + "\n")
    with pytest.raises(EstimatorError) as e:
        list(Hands2017(root))
    assert (
        str(e.value) == f"{img}: depth must be a single-channel 16-bit PNG, this one is 8-bit grey"
    )
    ann.unlink()
    with pytest.raises(EstimatorError) as e:
        Hands2017(root)
    assert str(e.value) == f"{ann}: no such annotation file"
    with pytest.raises(EstimatorError, match="unknown Hands2017 split 'testing'"):
        Hands2017(root, split="testing")
    with pytest.raises(EstimatorError) as e:
        Hands2017(tmp_path / "nowhere")
    assert str(e.value) == f"{tmp_path / 'nowhere'}: no such Hands2017 folder"


# ---------------------------------------------------------------------------------------------
# EgoDexter.

THUMB_PIXEL = (400, 200)  # where EgoDexter frame 0's thumb tip projects, exactly


def egodexter_root(tmp_path):
    """Desk: frame 0 all tips (thumb on THUMB_PIXEL, middle missing as -0), frame 1 two tips
    missing as 0, frame 2 an empty line, frame 3 a short line; Fruits, Rotunda and Kitchen
    one frame each."""
    root = tmp_path / "EgoDexter"
    data = root / "data"
    tips = hand_joints_mm()[list(TIPS)]
    thumb = SYNTHHANDS.pixel_rays(*THUMB_PIXEL) * 600.0
    tips[0] = thumb
    desk = data / "Desk"
    for i in range(4):
        depth = depth_with_blob(tips)
        if i == 0:
            depth[THUMB_PIXEL[1], THUMB_PIXEL[0]] = 600
        write_png16(desk / "depth" / f"image_{i:05d}_depth.png", depth)
    t = [", ".join(f"{x:.6f}" for x in tip) for tip in tips]
    (desk / "annotation.txt_3D.txt").write_text(
        f"{t[0]}; {t[1]};-0, -0, -0;{t[3]} ; {t[4]};\n"
        f"0, 0, 0; 0,0,0; {t[2]} ;0 ,0, 0;{t[4]}\n"
        "\n"
        "1.0, 2.0;\n"
    )
    for seq in ("Fruits", "Rotunda", "Kitchen"):
        write_png16(data / seq / "depth" / "image_00000_depth.png", depth_with_blob(tips))
        (data / seq / "annotation.txt_3D.txt").write_text(";".join(t) + ";\n")
    return root, tips


def test_egodexter_tips_missing_tips_and_unannotated_frames(tmp_path):
    root, tips = egodexter_root(tmp_path)
    reader = EgoDexter(root, sequences=("Desk",), mirror=False)
    assert len(reader) == 2  # the empty and the short line are skipped
    f0, f1 = list(reader)
    assert f0.kind == "interacting" and f0.name == "data/Desk/depth/image_00000_depth.png"
    assert f1.name == "data/Desk/depth/image_00001_depth.png"
    np.testing.assert_array_equal(f0.annotated, np.isin(np.arange(21), [4, 8, 16, 20]))
    np.testing.assert_array_equal(f1.annotated, np.isin(np.arange(21), [12, 20]))
    np.testing.assert_allclose(f0.joints[[4, 8, 16, 20]], tips[[0, 1, 3, 4]] / 1000, atol=1e-6)
    np.testing.assert_allclose(f1.joints[12], tips[2] / 1000, atol=1e-6)
    assert np.isnan(f0.joints[~f0.annotated]).all()
    every = EgoDexter(root, sequences=("Desk",), mirror=False, unannotated="nan")
    assert len(every) == 4
    assert [bool(f.annotated.any()) for f in every] == [True, True, False, False]
    # the paper's three sequences by default, Kitchen on request
    assert len(EgoDexter(root)) == 4
    with_kitchen = EgoDexter(root, sequences=("Desk", "Fruits", "Kitchen", "Rotunda"))
    assert len(with_kitchen) == 5
    assert "Kitchen" in [f.name.split("/")[1] for f in with_kitchen]
    assert len(EgoDexter(root / "data", sequences=("Kitchen",))) == 1


def test_egodexter_mirror_lands_joints_on_mirrored_pixels(tmp_path):
    root, _ = egodexter_root(tmp_path)
    plain = next(EgoDexter(root, sequences=("Desk",), mirror=False).frames())
    mirrored = next(EgoDexter(root, sequences=("Desk",)).frames())
    K = plain.intrinsics
    assert mirrored.intrinsics == K
    np.testing.assert_array_equal(mirrored.depth_m, plain.depth_m[:, ::-1])
    # the thumb tip projects onto its pixel, and after the mirror onto the mirrored pixel,
    # where the mirrored depth image holds the same depth as the tip's
    u, v = K.project(plain.joints[4])
    np.testing.assert_allclose((u, v), THUMB_PIXEL, atol=1e-3)
    um, vm = K.project(mirrored.joints[4])
    np.testing.assert_allclose((um, vm), (W - 1 - u, v), atol=1e-3)
    col, row = round(um), round(vm)
    assert col == W - 1 - THUMB_PIXEL[0]
    assert mirrored.depth_m[row, col] == pytest.approx(mirrored.joints[4, 2], abs=1e-6)
    # every annotated tip lands on the mirror image of its pixel; depth is kept
    ok = plain.annotated
    uv, uvm = K.project(plain.joints[ok]), K.project(mirrored.joints[ok])
    np.testing.assert_allclose(uvm[:, 0], W - 1 - uv[:, 0], atol=1e-3)
    np.testing.assert_allclose(uvm[:, 1], uv[:, 1], atol=1e-3)
    np.testing.assert_allclose(mirrored.joints[ok, 1:], plain.joints[ok, 1:])
    assert np.isnan(mirrored.joints[~ok]).all()
    # back-projecting the mirrored image agrees with the mirrored points; an involution
    p = K.pixel_rays(THUMB_PIXEL[0], THUMB_PIXEL[1]) * 0.6
    q = K.pixel_rays(W - 1 - THUMB_PIXEL[0], THUMB_PIXEL[1]) * 0.6
    np.testing.assert_allclose(mirror_joints(p, K), q, atol=1e-6)
    np.testing.assert_allclose(mirror_joints(mirrored.joints, K), plain.joints, atol=1e-6)


def test_egodexter_bad_input_is_one_clear_line(tmp_path):
    root, _ = egodexter_root(tmp_path)
    ann = root / "data" / "Desk" / "annotation.txt_3D.txt"
    lines = ann.read_text().splitlines()
    ann.write_text("\n".join([lines[0], "1, 2, x; 4, 5, 6;"]))
    with pytest.raises(EstimatorError) as e:
        EgoDexter(root, sequences=("Desk",))
    assert str(e.value) == f"{ann}:2: not a number: 'x'"
    ann.write_text("\n".join([lines[0], lines[0] + " 7, 8, 9;"]))
    with pytest.raises(EstimatorError, match=r"txt_3D.txt:2: expected five .* found 18"):
        EgoDexter(root, sequences=("Desk",))
    ann.write_text("\n".join([*lines, lines[0], lines[0], ""]))
    with pytest.raises(
        EstimatorError,
        match=r"txt_3D.txt:5: an annotation line for frame 4, "
        r"beyond the last depth image \(image_00003_",
    ):
        EgoDexter(root, sequences=("Desk",))
    ann.unlink()
    with pytest.raises(EstimatorError) as e:
        EgoDexter(root, sequences=("Desk",))
    assert str(e.value) == f"{ann}: no such annotation file"
    with pytest.raises(EstimatorError, match="Lab/depth: no such EgoDexter depth folder"):
        EgoDexter(root, sequences=("Lab",))
    with pytest.raises(EstimatorError, match="unannotated must be"):
        EgoDexter(root, unannotated="zero")


# ---------------------------------------------------------------------------------------------
# Conversion.


def test_convert_synthhands_shards_load_for_training(tmp_path):
    from estimator.io import read_npz
    from estimator.pools import load_pools

    root, joints, _ = synthhands_root(tmp_path)
    out = tmp_path / "out"
    result = convert(SynthHands(root), out, points=64, seed=3, progress=False)
    assert result.frames == 3
    assert result.written == {"clean": 1, "interacting": 1}
    assert result.skipped == {"no_annotation": 0, "no_hand": 1}
    assert sorted(p.name for p in out.iterdir()) == [
        "clean-00000.npz",
        "interacting-00000.npz",
        "manifest.json",
    ]
    clean = read_npz(out / "clean-00000.npz")
    assert clean["points"].shape == (1, 64, 3) and clean["points"].dtype == np.float32
    assert clean["joints"].shape == (1, 21, 3) and clean["joints"].dtype == np.float32
    np.testing.assert_allclose(clean["joints"][0], joints / 1000, atol=1e-6)
    np.testing.assert_allclose(clean["crop_center"][0], joints.mean(0) / 1000, atol=1e-5)
    assert np.all(np.abs(clean["points"][0] - clean["crop_center"][0]) <= 0.16 + 1e-6)
    assert str(clean["kind"]) == "clean" and int(clean["format_version"]) == 1
    np.testing.assert_allclose(clean["intrinsics"], SYNTHHANDS.as_array())
    np.testing.assert_array_equal(clean["image_size"], [W, H])
    assert clean["num_points"][0] > 1000 and "clean_points" not in clean
    inter = read_npz(out / "interacting-00000.npz")
    np.testing.assert_array_equal(inter["clean_points"], inter["points"])
    assert bool(inter["clean_points_placeholder"])
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["source"]["dataset"] == "synthhands"
    assert manifest["skipped"] == {"no_annotation": 0, "no_hand": 1}
    pools = load_pools([str(out)])
    assert len(pools["clean"]) == 1 and len(pools["interacting"]) == 1
    assert pools["interacting"].clean.shape == (1, 64, 3)
    with pytest.raises(EstimatorError, match="already holds a dataset"):
        convert(SynthHands(root), out, points=64, progress=False)


def test_data_spec_converts_once_and_trains_and_evaluates_unchanged(tmp_path, monkeypatch):
    from estimator.datasets import resolve
    from estimator.evaluate import evaluate
    from estimator.pools import load_pools

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache"))
    root, joints, _ = synthhands_root(tmp_path)
    spec = f"synthhands:{root}"
    folder = resolve(spec, progress=False)
    assert folder.startswith(str(tmp_path / "cache" / "synthhands-"))
    stamp = (Path(folder) / "manifest.json").stat().st_mtime_ns
    assert resolve(spec, progress=False) == folder  # cached: not converted again
    assert (Path(folder) / "manifest.json").stat().st_mtime_ns == stamp
    assert resolve("data/clean-test") == "data/clean-test"  # a folder stays a folder
    pools = load_pools([spec])
    np.testing.assert_array_equal(pools["interacting"].clean_weight, [0.0])  # a placeholder
    np.testing.assert_allclose(pools["clean"].joints[0].numpy(), joints / 1000, atol=1e-6)
    results, _ = evaluate([None], [spec], progress=False)
    assert sorted(results["shipped"]) == ["synthhands-clean", "synthhands-interacting"]
    assert results["shipped"]["synthhands-clean"]["frames"] == 1
    for bad, message in (
        (f"synthhands:{tmp_path / 'nope'}", "is not a folder"),
        ("egodexter:", "give the dataset's folder"),
    ):
        with pytest.raises(EstimatorError, match=message):
            resolve(bad)
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.endswith(".tmp")]


def test_a_conversion_finished_first_by_another_process_is_used_not_deleted(tmp_path, monkeypatch):
    import estimator.datasets as ds

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache"))
    root, _, _ = synthhands_root(tmp_path)
    real = ds.convert

    def convert_while_another_rank_finishes(reader, out, **kw):
        real(reader, out, **kw)
        winner = Path(out).parent / Path(out).name.split(".")[1]  # .<target>.<pid>.tmp
        real(reader, winner, **kw)  # the other rank's folder lands first

    monkeypatch.setattr(ds, "convert", convert_while_another_rank_finishes)
    folder = Path(ds.resolve(f"synthhands:{root}", progress=False))
    assert (folder / "manifest.json").exists()
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [folder.name]  # no temporary


def test_convert_cli_hands2017_is_reproducible(tmp_path, capsys):
    root, _, _ = hands2017_root(tmp_path)
    for name in ("a", "b"):
        argv = [
            "convert",
            "--dataset",
            "hands2017",
            "--root",
            str(root),
            "--out",
            str(tmp_path / name),
            "--points",
            "32",
            "--shard-size",
            "1",
            "--quiet",
        ]
        assert main(argv) == 0
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert report["samples"] == {"clean": 2} and report["shards"] == 2
    for shard in ("clean-00000.npz", "clean-00001.npz"):
        assert (tmp_path / "a" / shard).read_bytes() == (tmp_path / "b" / shard).read_bytes()
    assert main(argv[:-1] + ["--limit", "1", "--out", str(tmp_path / "c")]) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == [
        "clean-00000.npz",
        "manifest.json",
    ]


def test_convert_cli_egodexter_counts_unannotated_and_loads(tmp_path, capsys):
    from estimator.io import read_npz
    from estimator.pools import load_pools

    root, _ = egodexter_root(tmp_path)
    out = tmp_path / "ego"
    assert (
        run(
            main,
            [
                "convert",
                "--dataset",
                "egodexter",
                "--root",
                str(root),
                "--out",
                str(out),
                "--points",
                "32",
                "--quiet",
            ],
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert report["frames"] == 6  # Desk 4, Fruits 1, Rotunda 1
    assert report["samples"] == {"interacting": 4}
    assert report["skipped"] == {"no_annotation": 2, "no_hand": 0}
    z = read_npz(out / "interacting-00000.npz")
    assert bool(z["mirrored"]) and str(z["source"]) == "egodexter"
    np.testing.assert_array_equal(z["joint_valid"][0], np.isin(np.arange(21), [4, 8, 16, 20]))
    assert np.isnan(z["joints"][0, 0]).all() and np.isfinite(z["joints"][0, 4]).all()
    # mirrored: the thumb tip projects onto the mirrored pixel
    u, v = SYNTHHANDS.project(z["joints"][0, 4])
    np.testing.assert_allclose((u, v), (W - 1 - THUMB_PIXEL[0], THUMB_PIXEL[1]), atol=1e-3)
    pools = load_pools([str(out)])
    assert len(pools["interacting"]) == 4
    # one-line errors for options of another dataset
    assert (
        run(
            main,
            [
                "convert",
                "--dataset",
                "egodexter",
                "--root",
                str(root),
                "--out",
                str(tmp_path / "x"),
                "--subsets",
                "male_object",
            ],
        )
        == 1
    )
    err = capsys.readouterr().err
    assert err == "error: --subsets is for --dataset synthhands only\n"


def test_datasets_do_not_import_teleop():
    code = (
        "import sys, estimator.datasets, estimator.datasets.__main__; "
        "sys.exit(any(m.split('.')[0] == 'teleop' for m in sys.modules))"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# ---------------------------------------------------------------------------------------------
# Damaged copies: non-finite numbers, missing or repeated files, changed folders.


def test_a_non_finite_token_is_refused_with_file_and_line(tmp_path):
    root, joints, _ = synthhands_root(tmp_path / "s")
    jfile = root / "male_noobject" / "seq01" / "cam01" / "01" / "00000000_joint_pos.txt"
    h_root, _, _ = hands2017_root(tmp_path / "h")
    ann = h_root / "training" / "Training_Annotation.txt"
    h_lines = ann.read_text().splitlines()
    e_root, _ = egodexter_root(tmp_path / "e")
    e_ann = e_root / "data" / "Desk" / "annotation.txt_3D.txt"
    e_lines = e_ann.read_text().splitlines()
    for token in ("nan", "inf", "-Infinity", "1e999"):
        values = [f"{x:.6f}" for x in joints.ravel()]
        values[22] = token  # joint 7's y
        jfile.write_text(",".join(values) + "\n")
        with pytest.raises(EstimatorError) as e:
            list(SynthHands(root, subsets=("male_noobject",)))
        assert str(e.value) == f"{jfile}:1: not a finite number: {token!r}"
        parts = h_lines[2].split()
        parts[5] = token
        ann.write_text("\n".join([h_lines[0], h_lines[1], " ".join(parts)]) + "\n")
        with pytest.raises(EstimatorError) as e:
            list(Hands2017(h_root))
        assert str(e.value) == f"{ann}:3: not a finite number: {token!r}"
        e_ann.write_text(
            "\n".join([e_lines[0], e_lines[1].replace("0, 0, 0;", f"0, {token}, 0;", 1)])
        )
        with pytest.raises(EstimatorError) as e:
            EgoDexter(e_root, sequences=("Desk",))
        assert str(e.value) == f"{e_ann}:2: not a finite number: {token!r}"


def test_egodexter_pairs_labels_with_images_by_frame_index(tmp_path):
    root, tips = egodexter_root(tmp_path)
    depth = root / "data" / "Desk" / "depth"
    (depth / "image_00000_depth.png").unlink()  # line 1 now has no image
    reader = EgoDexter(root, sequences=("Desk",), mirror=False, unannotated="nan")
    frames = list(reader)
    assert [f.name[-21:] for f in frames] == [
        "image_00001_depth.png",
        "image_00002_depth.png",
        "image_00003_depth.png",
    ]
    # frame 1 keeps line 2's labels (middle and little tips), not line 1's
    np.testing.assert_array_equal(frames[0].annotated, np.isin(np.arange(21), [12, 20]))
    np.testing.assert_allclose(frames[0].joints[[12, 20]], tips[[2, 4]] / 1000, atol=1e-6)
    assert not frames[1].annotated.any() and not frames[2].annotated.any()
    assert reader.notes == (
        "1 frame left out: an annotated frame without its depth image "
        "(first: data/Desk/depth/image_00000_depth.png)",
    )
    assert len(EgoDexter(root, sequences=("Desk",))) == 1
    # a missing image in the middle shifts nothing after it either
    write_png16(depth / "image_00000_depth.png", depth_with_blob(tips))
    (depth / "image_00001_depth.png").unlink()
    f0, f2, f3 = EgoDexter(root, sequences=("Desk",), mirror=False, unannotated="nan")
    np.testing.assert_array_equal(f0.annotated, np.isin(np.arange(21), [4, 8, 16, 20]))
    assert not f2.annotated.any() and not f3.annotated.any()
    # two images of one index
    write_png16(depth / "image_2_depth.png", depth_with_blob(tips))
    with pytest.raises(EstimatorError) as e:
        EgoDexter(root, sequences=("Desk",))
    assert str(e.value) == (
        f"{depth}: two depth images of frame 2: image_00002_depth.png and image_2_depth.png"
    )


def test_egodexter_conversion_with_an_image_missing_says_so(tmp_path, capsys):
    root, _ = egodexter_root(tmp_path)
    (root / "data" / "Desk" / "depth" / "image_00000_depth.png").unlink()
    assert (
        run(
            main,
            [
                "convert",
                "--dataset",
                "egodexter",
                "--root",
                str(root),
                "--out",
                str(tmp_path / "ego"),
                "--points",
                "32",
                "--quiet",
            ],
        )
        == 0
    )
    out, err = capsys.readouterr()
    note = (
        "1 frame left out: an annotated frame without its depth image (first: "
        "data/Desk/depth/image_00000_depth.png)"
    )
    assert json.loads(out.splitlines()[-1])["notes"] == [note]
    assert err == f"note: egodexter: {note}\n"
    assert json.loads((tmp_path / "ego" / "manifest.json").read_text())["notes"] == [note]


def test_hands2017_refuses_an_image_annotated_twice(tmp_path):
    root, _, _ = hands2017_root(tmp_path)
    ann = root / "training" / "Training_Annotation.txt"
    lines = ann.read_text().splitlines()
    ann.write_text("\n".join([*lines, lines[0]]) + "\n")
    expected = (
        f"{ann}:4: image_D00000001.png is annotated again (first on line 1); keep one "
        "of the two lines"
    )
    with pytest.raises(EstimatorError) as e:
        len(Hands2017(root))
    assert str(e.value) == expected
    with pytest.raises(EstimatorError) as e:
        next(iter(Hands2017(root)))  # before the first frame
    assert str(e.value) == expected


def test_synthhands_frames_of_half_a_pair_are_counted_and_said(tmp_path, capsys):
    root, _, _ = synthhands_root(tmp_path)
    part = root / "male_noobject" / "seq01" / "cam01" / "01"
    (part / "00000000_joint_pos.txt").unlink()
    (part / "00000007_joint_pos.txt").write_text(fmt(hand_joints_mm(), ","))
    (part / "notes_joint_pos.txt").write_text("not a frame")
    reader = SynthHands(root)
    assert len(reader) == 2 and reader.unpaired == 3
    assert reader.notes == (
        "2 frames left out: a depth image without its joint file (first: "
        "male_noobject/seq01/cam01/01/00000000_depth.png)",
        "1 frame left out: a joint file without its depth image (first: "
        "male_noobject/seq01/cam01/01/00000007_joint_pos.txt)",
    )
    result = convert(reader, tmp_path / "out", points=32, progress=False)
    assert result.notes == reader.notes
    err = capsys.readouterr().err
    assert err == "".join(f"note: synthhands: {n}\n" for n in reader.notes)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["notes"] == list(reader.notes)


def test_data_spec_cache_follows_the_folder_content(tmp_path, monkeypatch):
    import os

    from estimator.datasets import resolve
    from estimator.pools import load_pools

    cache = tmp_path / "cache"
    monkeypatch.setenv("AAE_DATA_CACHE", str(cache))
    root = tmp_path / "SynthHands"
    (root / "male_noobject" / "seq01" / "cam01" / "01").mkdir(parents=True)
    spec = f"synthhands:{root}"
    with pytest.raises(EstimatorError, match="no shards in it"):
        load_pools([spec])
    empty = resolve(spec, progress=False)
    synthhands_root(tmp_path)  # the folder is filled
    pools = load_pools([spec])
    assert len(pools["clean"]) == 1 and len(pools["interacting"]) == 1
    filled = resolve(spec, progress=False)
    assert filled != empty and not Path(empty).exists()  # the stale conversion is gone
    assert resolve(spec, progress=False) == filled  # unchanged: reused
    # a file rewritten in place (same name and size, new time) is new content
    joint = root / "female_object" / "seq01" / "cam02" / "01" / "00000005_joint_pos.txt"
    os.utime(joint, ns=(joint.stat().st_atime_ns, joint.stat().st_mtime_ns + 10**9))
    touched = resolve(spec, progress=False)
    assert touched != filled and [p.name for p in cache.iterdir()] == [Path(touched).name]


def test_egodexter_partial_copy_is_read_with_what_it_holds(tmp_path, monkeypatch, capsys):
    import shutil

    from estimator.datasets import resolve
    from estimator.pools import load_pools

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache"))
    root, _ = egodexter_root(tmp_path)
    shutil.rmtree(root / "data" / "Fruits")
    reader = EgoDexter(root)
    assert reader.sequences == ("Desk", "Rotunda") and len(reader) == 3
    note = "a partial copy: sequences Desk, Rotunda found, Fruits not found"
    assert reader.notes == (note,)
    pools = load_pools([f"egodexter:{root}"])
    assert len(pools["interacting"]) == 3
    assert f"note: egodexter: {note}\n" in capsys.readouterr().err
    # named explicitly, a sequence must exist
    with pytest.raises(EstimatorError, match="Fruits/depth: no such EgoDexter depth folder"):
        EgoDexter(root, sequences=("Desk", "Fruits"))
    for seq in ("Desk", "Rotunda"):
        shutil.rmtree(root / "data" / seq)
    with pytest.raises(EstimatorError) as e:  # Kitchen alone is not one of the default three
        resolve(f"egodexter:{root}", progress=False)
    assert str(e.value) == (
        f"{root / 'data'}: holds none of the EgoDexter sequences Desk, "
        "Fruits, Rotunda (folders with a depth/ folder)"
    )


def test_quiet_silences_the_conversion_progress_bar(tmp_path, monkeypatch, capsys):
    from estimator.evaluate import main as evaluate_main

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache"))
    root, _, _ = synthhands_root(tmp_path)
    assert run(evaluate_main, ["--data", f"synthhands:{root}", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "convert synthhands" not in err and "%|" not in err
    assert err.startswith("note: synthhands: 1 frame left out")  # notes are not progress
    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache2"))
    assert run(evaluate_main, ["--data", f"synthhands:{root}"]) == 0
    assert "convert synthhands" in capsys.readouterr().err
    # training's --quiet too
    from estimator.train import main as train_main

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache3"))
    assert (
        run(
            train_main,
            [
                "--data",
                f"synthhands:{root}",
                "--out",
                str(tmp_path / "run"),
                "--steps",
                "1",
                "--batch",
                "2",
                "--points",
                "32",
                "--no-augment",
                "--quiet",
            ],
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "convert synthhands" not in err and "%|" not in err


def test_evaluate_keeps_the_results_of_two_copies_of_one_dataset(tmp_path, monkeypatch):
    import shutil

    from estimator.evaluate import evaluate

    monkeypatch.setenv("AAE_DATA_CACHE", str(tmp_path / "cache"))
    a = synthhands_root(tmp_path / "a")[0].rename(tmp_path / "a" / "Synth")
    b = synthhands_root(tmp_path / "b")[0].rename(tmp_path / "b" / "Hands")
    shutil.rmtree(b / "female_object")  # one kind: no -clean suffix
    specs = [f"synthhands:{a}", f"synthhands:{b}"]
    results, raw = evaluate([None], specs, progress=False)
    assert sorted(results["shipped"]) == [
        "synthhands-Hands",
        "synthhands-Synth-clean",
        "synthhands-Synth-interacting",
    ]
    assert sorted(raw["shipped"]) == sorted(results["shipped"])
    assert all(r["frames"] == 1 for r in results["shipped"].values())
    with pytest.raises(EstimatorError) as e:
        evaluate([None], [specs[0], specs[0]], progress=False)
    assert str(e.value) == f"--data {specs[0]} is given twice"
    # two roots of one name: no name tells them apart
    shutil.copytree(a, tmp_path / "c" / "Synth")
    with pytest.raises(EstimatorError, match=r"would both be named 'synthhands-Synth'"):
        evaluate([None], [specs[0], f"synthhands:{tmp_path / 'c' / 'Synth'}"], progress=False)
