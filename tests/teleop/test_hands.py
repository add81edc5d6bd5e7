"""Robot hands from TOML: the shipped ones load, config errors are one clear line (also for
fuzzed configs), files outside a hand's folder are refused, the palm frame, and the shipped human
hand is what ``estimator.synth export-hand`` writes."""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import tomllib

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teleop import TeleopError
from teleop.hands import (
    HandConfig,
    hand_names,
    hands_dir,
    load_hand,
    load_robot,
    palm_frame,
    palm_frame_one,
)


def test_every_shipped_hand_loads():
    assert {"adroit", "human", "quad16", "shadow"} <= set(hand_names())
    for name in hand_names():
        robot = load_robot(name)
        assert len(robot.keypoint_sites) >= 18 and robot.reference_length > 0.1


def _write(tmp_path, text):
    path = tmp_path / "hand.toml"
    path.write_text(text)
    return path


BASE = """
[model]
file = "h.xml"
root = "palm"
palm = "palm"
base = "floating"
[keypoints]
wrist = "w"
index_mcp = "i"
little_mcp = "l"
[retarget]
scale = 1.0
"""
XML = """<mujoco><worldbody><body name="palm"><geom size="0.01"/>
<site name="w"/><site name="i" pos="0.02 0.08 0"/><site name="l" pos="-0.02 0.08 0"/>
</body></worldbody></mujoco>"""


def test_a_minimal_toml_hand_builds(tmp_path):
    (tmp_path / "h.xml").write_text(XML)
    robot = load_robot(_write(tmp_path, BASE))
    assert robot.model.nu == 6  # the floating base's servos


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('little_mcp = "l"', 'little_mcp = "nope"'), "keypoints.little_mcp: no site 'nope'"),
        (('wrist = "w"', 'wristt = "w"'), "keypoints.wristt: not a joint name"),
        (('wrist = "w"\n', ""), "keypoints lacks ['wrist']"),
        (('file = "h.xml"', 'file = "../../etc/passwd"'), "leaves"),
        (('file = "h.xml"', 'file = "missing.xml"'), "no such file"),
        (('root = "palm"', 'root = "hand"'), "model.root: no body 'hand'"),
        (("scale = 1.0", "scale = -2"), "retarget.scale must be"),
        (("scale = 1.0", "scale = 1.0\nweight = 3"), "unknown retarget keys ['weight']"),
        (('base = "floating"', 'base = "rocket"'), "model.base must be"),
        (("[model]", "[modle]"), "unknown keys ['modle']"),
        (("[model]", "[model"), "not valid TOML"),
        (("[model]", "x = " + "[" * 3000 + "]" * 3000 + "\n[model]"), "nested too deeply"),
        (('file = "h.xml"', 'file = "h\\u0000.xml"'), "not a usable path"),
        (('file = "h.xml"', 'file = "h.xml"\npackage = "os.path"'), "top-level package"),
        (('file = "h.xml"', 'file = "h.xml"\neulr = [0, 0, 0]'), "unknown model keys ['eulr']"),
        (("scale = 1.0", "scale = true"), "retarget.scale must be"),
        (("scale = 1.0", "scale = 1.0\niterations = 1000000"), "retarget.iterations must be"),
        (("scale = 1.0", "scale = 1.0\npalm_margin = -0.01"), "retarget.palm_margin must be"),
        (("scale = 1.0", "scale = 1.0\npalm_margin = 0.2"), "palm_margin must be at most"),
        (("scale = 1.0", "scale = 1.0\nfinger_margin = 0.2"), "finger_margin must be at most"),
        (("scale = 1.0", "scale = 1.0\nfinger_margin = -1"), "retarget.finger_margin must be"),
        (
            ("scale = 1.0", 'scale = 1.0\nfinger_keep_off = "arm"'),
            "retarget.finger_keep_off must be one of ['hand', 'fingers'], got 'arm'",
        ),
        (("scale = 1.0", "scale = 1.0\nfinger_release = -1"), "retarget.finger_release must be"),
        (
            ("scale = 1.0", "scale = 1.0\nfinger_release = 0.005"),
            "retarget.finger_release shapes the fingers' keep-off, which needs a "
            "retarget.finger_margin > 0",
        ),
        (("scale = 1.0", "scale = 1.0\n[collision]\nfingers = 3"), "collision.fingers must be"),
        (("scale = 1.0", 'scale = 1.0\n[collision]\nmargin = "x"'), "collision.margin must be"),
        (("scale = 1.0", 'scale = 1.0\n[collision]\ntable = "no"'), "collision.table must be"),
        (('wrist = "w"', '"wri\\nst" = "w"'), "keypoints.wri\\nst: not a joint name"),
        (("scale = 1.0", "scale = 1.0\n[sim]\narm_kp_scale = 0"), "sim.arm_kp_scale must be"),
        (("scale = 1.0", "scale = 1.0\n[sim]\nfinger_kp = true"), "sim.finger_kp must be"),
        (("scale = 1.0", "scale = 1.0\n[sim]\nfinger_torque = -1"), "sim.finger_torque must be"),
        (("scale = 1.0", "scale = 1.0\n[sim]\narm_kp = 3"), "unknown sim keys ['arm_kp']"),
        (("scale = 1.0", "scale = 1.0\n[sim]\nskin_friction = 3"), "sim.skin_friction must be"),
        (("scale = 1.0", "scale = 1.0\n[sim]\nskin_timeconst = 0"), "sim.skin_timeconst must be"),
        (("scale = 1.0", "scale = 1.0\n[sim]\nskin_friction = 0.1"), "a real pad's"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nsqueeze = 0.3"), "grip.squeeze needs grip.close"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nclose = { j = 2 }"), "grip.close must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nclose = { j = 0 }"), "grip.close must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nclose = { j = true }"), "grip.close must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nsqueeze = -1"), "grip.squeeze must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nrelease = 0.001"), "grip.release must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\npress = 1"), "unknown grip keys ['press']"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nfinger_kp = 0"), "grip.finger_kp must be"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nfinger_torque = 'x'"), "grip.finger_torque must"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nclose = { nope = 1 }"), "grip.close: ['nope']"),
        (("scale = 1.0", "scale = 1.0\n[grip]\noppose = -1"), "grip.oppose must be a number"),
        (("scale = 1.0", "scale = 1.0\n[grip]\noppose = 0.2"), "grip.oppose needs a thumb"),
        (("scale = 1.0", "scale = 1.0\n[grip]\nclosing = -0.01"), "grip.closing must be a number"),
    ],
)
def test_bad_toml_configs_give_one_clear_line(tmp_path, change, message):
    (tmp_path / "h.xml").write_text(XML)
    path = _write(tmp_path, BASE.replace(*change))
    with pytest.raises(TeleopError) as e:
        load_robot(path)
    text = str(e.value)
    assert message in text and "\n" not in text and str(path) in text


def test_unknown_hand_names_the_known_ones():
    with pytest.raises(TeleopError, match="known: adroit, human, quad16, shadow"):
        load_hand("allegro")


def test_a_symlink_out_of_the_hand_folder_is_refused(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "h.xml").write_text(XML)
    hand = tmp_path / "hand"
    hand.mkdir()
    os.symlink(outside / "h.xml", hand / "h.xml")
    os.symlink(outside, hand / "models")
    for name in ("h.xml", "models/h.xml"):
        path = hand / "hand.toml"
        path.write_text(BASE.replace('"h.xml"', f'"{name}"'))
        with pytest.raises(TeleopError, match=f"model.file = '{name}' leaves"):
            load_hand(path)
    (hand / "h.xml").unlink()
    (hand / "h.xml").write_text(XML)
    os.symlink(hand / "h.xml", hand / "inside.xml")  # a link that stays inside is fine
    path.write_text(BASE.replace('"h.xml"', '"inside.xml"'))
    assert load_hand(path).mjcf == hand / "h.xml"


@pytest.mark.parametrize(
    "mjcf",
    [
        '<mujoco><include file="/etc/passwd"/></mujoco>',
        '<mujoco><include file="../secret.xml"/></mujoco>',
        '<mujoco><compiler meshdir="/etc"/><asset><mesh name="m" file="a.stl"/></asset></mujoco>',
        '<mujoco><asset><mesh name="m" file="../../a.stl"/></asset></mujoco>',
        '<mujoco><asset><texture name="t" type="cube" fileleft="/etc/a.png"/></asset></mujoco>',
        '<mujoco><include file="inc.xml"/></mujoco>',  # inc.xml sets meshdir="../.."
    ],
)
def test_an_mjcf_cannot_name_files_outside_the_hand_folder(tmp_path, mjcf):
    (tmp_path / "h.xml").write_text(mjcf)
    (tmp_path / "inc.xml").write_text('<mujocoinclude><compiler meshdir="../.."/></mujocoinclude>')
    path = _write(tmp_path, BASE)
    with pytest.raises(TeleopError) as e:
        load_hand(path)
    text = str(e.value)
    assert text.startswith(f"{path}: model.file: ") and "outside" in text and "\n" not in text


# --- fuzzed configs: a HandConfig or one TeleopError line naming the file, nothing else --------


def _toml(value) -> str:
    """``value`` as TOML, tables inline."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(map(_toml, value)) + "]"
    return "{" + ", ".join(f"{_toml(str(k))} = {_toml(v)}" for k, v in value.items()) + "}"


def _toml_document(config: dict) -> str:
    return "".join(f"{_toml(str(k))} = {_toml(v)}\n" for k, v in config.items())


SHIPPED = {name: tomllib.loads((hands_dir() / f"{name}.toml").read_text()) for name in hand_names()}
PLAUSIBLE_KEYS = [
    "model",
    "file",
    "package",
    "root",
    "palm",
    "base",
    "pos",
    "euler",
    "sites",
    "body",
    "keypoints",
    "wrist",
    "index_tip",
    "retarget",
    "scale",
    "tip_scale",
    "iterations",
    "pinch",
    "collision",
    "fingers",
    "table",
    "margin",
    "sim",
    "finger_kp",
    "arm_kp_scale",
    "finger_torque",
    "skin_friction",
    "skin_timeconst",
    "name",
]
PLAUSIBLE_VALUES = st.sampled_from(
    [
        "auto",
        "scale",
        "floating",
        "model",
        "palm",
        "gymnasium_robotics",
        "os.path",
        "",
        "h.xml",
        "../../etc/passwd",
        "/etc/passwd",
        "human/../human/human.xml",
        "quad16",
        0,
        -1,
        1e300,
        10**30,
        True,
        [0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
        {"body": "palm"},
    ]
)
TOML_VALUES = st.recursive(
    st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats()
    | st.text(max_size=6)
    | PLAUSIBLE_VALUES,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
).map(copy.deepcopy)  # a fresh copy: mutations must not reach a sampled list


def _places(node, prefix=()):
    """The key path of every value inside ``node``."""
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, dict | list):
            yield from _places(value, (*prefix, key))


@st.composite
def mutated_configs(draw) -> dict:
    """A shipped config with up to four entries dropped, replaced, renamed or added."""
    config = copy.deepcopy(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    for _ in range(draw(st.integers(1, 4))):
        places = list(_places(config))
        if not places:
            break
        *parents, key = draw(st.sampled_from(places))
        node = config
        for parent in parents:
            node = node[parent]
        kind = draw(st.sampled_from(["drop", "replace", "rename", "add"]))
        new_key = draw(st.sampled_from(PLAUSIBLE_KEYS) | st.text(max_size=5))
        if kind == "drop":
            del node[key]
        elif kind == "replace":
            node[key] = draw(TOML_VALUES)
        elif kind == "rename" and isinstance(node, dict):
            node[new_key] = node.pop(key)
        elif kind == "add" and isinstance(node, dict):
            node[new_key] = draw(TOML_VALUES)
        elif kind == "add":
            node.append(draw(TOML_VALUES))
    return config


@pytest.fixture(scope="module")
def hands_copy(tmp_path_factory):
    """A copy of assets/hands, where fuzzed configs find the shipped MJCFs."""
    folder = tmp_path_factory.mktemp("fuzz") / "hands"
    shutil.copytree(hands_dir(), folder)
    return folder


def _loads_or_one_line_error(path) -> None:
    try:
        config = load_hand(path)
    except TeleopError as e:
        text = str(e)
        assert text.startswith(f"{path}: ") and "\n" not in text and "\r" not in text, text
    else:
        assert isinstance(config, HandConfig)
        inside = config.mjcf.is_relative_to(path.parent.resolve())
        assert inside or "gymnasium_robotics" in config.mjcf.parts, config.mjcf


SETTINGS = settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@SETTINGS
@given(config=mutated_configs())
def test_mutated_shipped_configs_load_or_give_one_line(hands_copy, config):
    path = hands_copy / "fuzz.toml"
    path.write_text(_toml_document(config), encoding="utf-8")
    _loads_or_one_line_error(path)


@settings(SETTINGS, max_examples=60)
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_bytes_as_a_config_give_one_line(hands_copy, data):
    path = hands_copy / "bytes.toml"
    path.write_bytes(data)
    _loads_or_one_line_error(path)


@settings(SETTINGS, max_examples=20)
@given(depth=st.integers(1, 4000), opening=st.sampled_from(["[", "{a = ", "{a = ["]))
def test_deeply_nested_configs_give_one_line(hands_copy, depth, opening):
    closing = "".join({"[": "]", "{": "}"}[c] for c in opening if c in "[{")[::-1]
    path = hands_copy / "deep.toml"
    path.write_text(f"x = {opening * depth}1{closing * depth}\n[model]\n")
    _loads_or_one_line_error(path)


def test_the_shipped_human_hand_is_what_export_hand_writes(tmp_path, capsys):
    from estimator.synth.__main__ import main

    shipped = load_hand("human").mjcf
    assert shipped == (hands_dir() / "human" / "human.xml").resolve()
    assert main(["export-hand", "--out", str(tmp_path / "human.xml")]) == 0
    assert json.loads(capsys.readouterr().out)["written"] == str(tmp_path / "human.xml")
    assert (tmp_path / "human.xml").read_bytes() == shipped.read_bytes()


def test_the_one_frame_palm_frame_agrees_with_the_batched_one():
    rng = np.random.default_rng(0)
    w, i, li = rng.normal(size=(3, 500, 3))  # (500, 3) each
    batched = palm_frame(w, i, li)  # (500, 3, 3)
    np.testing.assert_allclose(
        batched @ batched.transpose(0, 2, 1),
        np.broadcast_to(np.eye(3), batched.shape),
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_allclose(np.linalg.det(batched), 1.0, rtol=0, atol=1e-12)
    for k in range(len(w)):
        np.testing.assert_allclose(
            palm_frame_one(w[k], i[k], li[k]), batched[k], rtol=0, atol=1e-12
        )
        np.testing.assert_allclose(palm_frame(w[k], i[k], li[k]), batched[k], rtol=0, atol=1e-12)


def test_a_hands_skybox_gives_way_to_the_scenes_backdrop():
    config = load_hand("shadow")
    skybox = mujoco.mjtTexture.mjTEXTURE_SKYBOX
    assert any(t.type == skybox for t in mujoco.MjSpec.from_file(str(config.mjcf)).textures)
    assert skybox not in load_robot("shadow").model.tex_type
