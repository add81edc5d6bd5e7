import mujoco
import numpy as np
import pytest

from estimator.camera import (
    MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY,
    OPENCV_FROM_MUJOCO_CAMERA,
    SYNTHHANDS,
    Intrinsics,
    depth_m_to_mm,
    depth_mm_to_m,
)
from estimator.errors import EstimatorError
from estimator.synth.render import DepthRenderer, add_depth_camera

SPHERE = np.array([0.05, -0.03, 0.45])
RADIUS = 0.03


def _sphere_scene(intrinsics: Intrinsics) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[RADIUS, 0, 0], pos=SPHERE)
    add_depth_camera(spec, intrinsics)
    spec.visual.quality.numslices = 64  # a finely tessellated sphere
    spec.visual.quality.numstacks = 64
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def _sphere_error(points: np.ndarray) -> float:
    return float(np.abs(np.linalg.norm(points - SPHERE, axis=1) - RADIUS).max())


def test_project_backproject_round_trip():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.2, -0.2, 0.3], [0.2, 0.2, 0.9], (100, 3))
    uv = SYNTHHANDS.project(pts)
    rays = SYNTHHANDS.pixel_rays(uv[:, 0], uv[:, 1])
    np.testing.assert_allclose(rays * pts[:, 2:], pts, atol=1e-12)
    # the principal point projects the optical axis
    np.testing.assert_allclose(SYNTHHANDS.project([0, 0, 1.0]), [SYNTHHANDS.cx, SYNTHHANDS.cy])


def test_window_intrinsics_keep_the_geometry():
    rng = np.random.default_rng(1)
    pts = rng.uniform([-0.1, -0.1, 0.3], [0.1, 0.1, 0.6], (50, 3))
    win = SYNTHHANDS.window(200, 100, 240, 180, 120, 90)
    full = SYNTHHANDS.project(pts)
    # window pixel k covers full-image pixels [u0 - 1/2 + k * s, u0 - 1/2 + (k + 1) * s]
    s = np.array([240 / 120, 180 / 90])
    expected = (full - [200, 100] + 0.5) / s - 0.5
    np.testing.assert_allclose(win.project(pts), expected, atol=1e-9)


def test_mujoco_full_frame_depth_matches_the_pinhole_model():
    model, data = _sphere_scene(SYNTHHANDS)
    with DepthRenderer(model, SYNTHHANDS.width, SYNTHHANDS.height) as renderer:
        depth = renderer.render(data, SYNTHHANDS)
    points = SYNTHHANDS.backproject(depth)
    assert len(points) > 1000
    assert _sphere_error(points) < 5e-4  # half a millimetre (sphere tessellation)
    # The silhouette centre projects where the sphere centre does.
    v, u = np.nonzero(depth > 0)
    np.testing.assert_allclose([u.mean(), v.mean()], SYNTHHANDS.project(SPHERE), atol=0.3)


def test_mujoco_window_depth_matches_the_pinhole_model():
    model, data = _sphere_scene(SYNTHHANDS)
    centre = SYNTHHANDS.project(SPHERE)
    window = SYNTHHANDS.window(centre[0] - 50, centre[1] - 40, 100, 80, 64, 64)
    with DepthRenderer(model, 64, 64) as renderer:
        depth = renderer.render(data, window)
    points = window.backproject(depth)
    assert len(points) > 500
    assert _sphere_error(points) < 5e-4


def test_opencv_mujoco_frames():
    # A MuJoCo camera looks along its -z with y up; OpenCV along +z with y down.
    forward_mj = np.array([0.0, 0.0, -1.0])
    up_mj = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(OPENCV_FROM_MUJOCO_CAMERA @ forward_mj, [0, 0, 1])
    np.testing.assert_allclose(OPENCV_FROM_MUJOCO_CAMERA @ up_mj, [0, -1, 0])
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, MUJOCO_CAMERA_QUAT_FOR_OPENCV_IDENTITY)
    np.testing.assert_allclose(mat.reshape(3, 3) @ OPENCV_FROM_MUJOCO_CAMERA, np.eye(3), atol=1e-12)


def test_depth_unit_conversions():
    mm = np.array([[0, 1, 65535]], dtype=np.uint16)
    np.testing.assert_allclose(depth_mm_to_m(mm), [[0, 0.001, 65.535]], rtol=1e-6)
    back = depth_m_to_mm(np.array([0.0, 0.0014, np.nan, 0.5]))
    assert back.dtype == np.uint16 and back.tolist() == [0, 1, 0, 500]


def test_depth_unit_conversions_round_as_float32_arithmetic_does():
    mm = np.arange(2**16, dtype=np.uint16)
    metres = depth_mm_to_m(mm)
    assert metres.dtype == np.float32
    np.testing.assert_array_equal(metres, mm.astype(np.float32) / 1000.0)
    np.testing.assert_array_equal(depth_m_to_mm(metres), mm)
    # float32 metres are scaled in float32, as a float32 renderer's output is
    noisy = np.random.default_rng(0).uniform(0, 70, 100_000).astype(np.float32)
    expected = np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16)
    np.testing.assert_array_equal(depth_m_to_mm(noisy), expected)


@pytest.mark.parametrize(
    "args", [(0, 1, 1, 1, 640, 480), (1, 1, np.nan, 1, 640, 480), (1, 1, 1, 1, 0, 480)]
)
def test_nonsense_intrinsics_are_refused(args):
    with pytest.raises(EstimatorError):
        Intrinsics(*args)
