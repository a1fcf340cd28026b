"""Cameras: projection against OpenCV, Jacobians, rays, the default photo camera, JSON,
the OpenGL / pyrender conversion (including an actual offscreen rendering), bad input."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.errors import CameraError
from core.geometry.camera import MIN_DEPTH, OrbitCamera, PinholeCamera, look_at


def random_camera(rng: np.random.Generator, square: bool = False) -> PinholeCamera:
    w, h = int(rng.integers(200, 2000)), int(rng.integers(200, 2000))
    fx = rng.uniform(300, 3000)
    fy = fx if square else fx * rng.uniform(0.9, 1.1)
    R = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    t = rng.normal(0, 1, 3) + [0, 0, 5]
    return PinholeCamera(w, h, fx, fy, rng.uniform(0, w), rng.uniform(0, h), R, t)


def points_in_front(cam: PinholeCamera, rng: np.random.Generator, n: int) -> np.ndarray:
    Xc = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(1, 10, n)])
    return (Xc - cam.t) @ cam.R  # world = R^T (Xc - t)


def test_project_matches_opencv():
    rng = np.random.default_rng(0)
    for _ in range(20):
        cam = random_camera(rng)
        P = points_in_front(cam, rng, 50)
        ref, _ = cv2.projectPoints(P, cam.rvec, cam.t, cam.K, None)
        np.testing.assert_allclose(cam.project(P), ref.reshape(-1, 2), rtol=0, atol=1e-8)
        # single point: (3,) -> (2,)
        np.testing.assert_allclose(cam.project(P[0]), ref[0, 0], atol=1e-8)


def test_project_convention():
    cam = PinholeCamera(640, 480, 500.0)  # identity pose: camera frame = world frame
    assert (cam.cx, cam.cy) == (319.5, 239.5)
    np.testing.assert_allclose(cam.project([0, 0, 2]), [319.5, 239.5])
    u, v = cam.project([0.2, 0.1, 2.0])
    assert u == pytest.approx(319.5 + 50) and v == pytest.approx(239.5 + 25)  # y down


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(10):
        cam = random_camera(rng)
        P = points_in_front(cam, rng, 20)
        pix, J, in_front = cam.project_with_jacobian(P)
        assert pix.shape == (20, 2) and J.shape == (20, 2, 3) and in_front.all()
        np.testing.assert_allclose(pix, cam.project(P))
        eps = 1e-6
        Jn = np.empty_like(J)
        for k in range(3):
            d = np.zeros(3)
            d[k] = eps
            Jn[:, :, k] = (cam.project(P + d) - cam.project(P - d)) / (2 * eps)
        np.testing.assert_allclose(J, Jn, rtol=1e-6, atol=1e-5)
    pix1, J1, f1 = cam.project_with_jacobian(P[3])
    assert pix1.shape == (2,) and J1.shape == (2, 3) and f1 is True
    np.testing.assert_allclose(J1, J[3])


def test_points_behind_camera_flagged_not_raised():
    cam = PinholeCamera(640, 480, 500.0)
    P = np.array([[0.1, 0.2, 3.0], [0.1, 0.2, 0.0], [0.1, -0.2, -3.0], [0, 0, MIN_DEPTH]])
    pix, J, in_front = cam.project_with_jacobian(P)
    assert in_front.tolist() == [True, False, False, False]
    assert np.all(np.isfinite(pix)) and np.all(np.isfinite(J))
    # clamped depth: the depth column of the Jacobian vanishes behind the camera
    assert np.all(J[1:, :, 2] == 0) and np.all(J[0, :, 2] != 0)
    # same side of the principal point as the point's x, y (no sign flip)
    assert pix[2, 0] > cam.cx and pix[2, 1] < cam.cy
    _, flags = cam.project(P, return_in_front=True)
    assert flags.tolist() == in_front.tolist()


def test_backproject_passes_through_point():
    rng = np.random.default_rng(2)
    for _ in range(10):
        cam = random_camera(rng)
        P = points_in_front(cam, rng, 30)
        o, d = cam.backproject(cam.project(P))
        assert o.shape == (3,) and d.shape == (30, 3)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
        np.testing.assert_allclose(o, cam.center)
        # distance of P from the ray, and P in front along it
        v = P - o
        along = (v * d).sum(axis=1)
        assert np.all(along > 0)
        np.testing.assert_allclose(np.linalg.norm(v - along[:, None] * d, axis=1), 0, atol=1e-9)
        # depth_of agrees with the ray parametrisation
        z = cam.depth_of(P)
        np.testing.assert_allclose(z, along * (d @ cam.R[2]))
    o1, d1 = cam.backproject(cam.project(P[0]))
    assert d1.shape == (3,)
    assert isinstance(cam.depth_of(P[0]), float)


def test_default_camera_for_image():
    cam = PinholeCamera.for_image(1600, 1200)
    assert cam.fx == cam.fy == 2000.0  # the diagonal
    assert cam.fov_diagonal_deg == pytest.approx(2 * math.degrees(math.atan(0.5)))  # 53.13
    corners = np.array([[-0.5, -0.5], [1599.5, 1199.5]])  # pixel edges
    o, d = cam.backproject(corners)
    assert math.degrees(math.acos(d[0] @ d[1])) == pytest.approx(53.13, abs=0.01)
    np.testing.assert_allclose(cam.project([0, 0, 0]), [799.5, 599.5])
    # Y up is image up, X is image right; looking along -Z from +Z
    assert cam.project([0, 0.5, 0])[1] < 599.5 and cam.project([0.5, 0, 0])[0] > 799.5
    assert cam.center[2] > 0 and cam.depth_of([0, 0, 0]) == pytest.approx(cam.center[2])
    # a 1.8 m figure centred on the origin spans 80% of the image height
    top, bottom = cam.project([[0, 0.9, 0], [0, -0.9, 0]])
    assert bottom[1] - top[1] == pytest.approx(0.8 * 1200)
    # portrait photo, other focal
    cam2 = PinholeCamera.for_image(600, 900, focal=1500)
    top, bottom = cam2.project([[0, 0.9, 0], [0, -0.9, 0]])
    assert cam2.fx == 1500 and bottom[1] - top[1] == pytest.approx(0.8 * 900)


def test_with_focal_copies():
    cam = PinholeCamera.for_image(640, 480)
    cam2 = cam.with_focal(1000)
    assert cam2.fx == cam2.fy == 1000 and cam.fx == 800
    np.testing.assert_array_equal(cam2.R, cam.R)
    np.testing.assert_array_equal(cam2.t, cam.t)
    cam3 = PinholeCamera(640, 480, 800, 880).with_focal(400)
    assert cam3.fy == pytest.approx(440)
    with pytest.raises(ValueError):  # arrays are read-only: copies only
        cam.R[0, 0] = 2


def test_json_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(5):
        cam = random_camera(rng)
        back = PinholeCamera.from_json(json.dumps(json.loads(cam.to_json())))
        assert back == cam
        np.testing.assert_array_equal(back.R, cam.R)
        np.testing.assert_array_equal(back.project([0.1, 0.2, 0.3]), cam.project([0.1, 0.2, 0.3]))
    orbit = OrbitCamera(33.0, -12.5, 2.5, (0.1, 0.9, -0.2), fov_y=35)
    assert OrbitCamera.from_dict(json.loads(json.dumps(orbit.to_dict()))) == orbit


def _gl_pixels(cam: PinholeCamera, P: np.ndarray, proj: np.ndarray) -> np.ndarray:
    """Pixels (OpenCV convention) of P through the GL view + projection matrices."""
    view = np.linalg.inv(cam.camera_to_world_gl())
    clip = np.column_stack([P, np.ones(len(P))]) @ (proj @ view).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert np.all(np.abs(ndc[:, 2]) <= 1)  # inside the depth range
    win_x = (ndc[:, 0] + 1) / 2 * cam.width  # GL window coords, pixel edges at integers
    win_y = (ndc[:, 1] + 1) / 2 * cam.height  # y up
    return np.column_stack([win_x - 0.5, cam.height - win_y - 0.5])


def test_gl_pose_and_projection_consistent():
    rng = np.random.default_rng(4)
    for _ in range(10):
        cam = random_camera(rng)
        M = cam.camera_to_world_gl()
        np.testing.assert_allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(M[:3, :3]) == pytest.approx(1.0)
        # GL camera looks down its -Z: the optical axis in world is -M[:3, 2]
        np.testing.assert_allclose(-M[:3, 2], cam.R[2], atol=1e-12)
        np.testing.assert_allclose(M[:3, 1], -cam.R[1], atol=1e-12)  # GL up = image up
        P = points_in_front(cam, rng, 30)
        np.testing.assert_allclose(
            _gl_pixels(cam, P, cam.gl_projection_matrix()), cam.project(P), atol=1e-6
        )


def test_pyrender_projection_matches():
    pyrender = pytest.importorskip("pyrender")
    rng = np.random.default_rng(5)
    for _ in range(5):
        cam = random_camera(rng)
        pc = pyrender.IntrinsicsCamera(**cam.gl_intrinsics())
        proj = pc.get_projection_matrix(cam.width, cam.height)
        np.testing.assert_allclose(proj, cam.gl_projection_matrix(), atol=1e-12)
        P = points_in_front(cam, rng, 10)
        np.testing.assert_allclose(_gl_pixels(cam, P, proj), cam.project(P), atol=1e-6)


def _render_coverage(cam: PinholeCamera, verts: np.ndarray, faces: np.ndarray, intr: dict):
    """Anti-aliased coverage (0..1) of a flat white mesh rendered by pyrender offscreen.

    (Colour, not the depth buffer: pyrender resolves the multisampled depth buffer by
    taking one sample, which shifts depth masks by a fraction of a pixel.)
    """
    pyrender = pytest.importorskip("pyrender")
    try:
        r = pyrender.OffscreenRenderer(cam.width, cam.height)
    except Exception as e:  # no EGL / OSMesa on this machine
        pytest.skip(f"offscreen rendering unavailable: {e}")
    try:
        scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0])
        mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0] * 4, doubleSided=True)
        prim = pyrender.Primitive(positions=verts.astype(np.float32), indices=faces, material=mat)
        scene.add(pyrender.Mesh([prim]))
        scene.add(pyrender.IntrinsicsCamera(**intr), pose=cam.camera_to_world_gl())
        color, _ = r.render(scene, flags=pyrender.RenderFlags.FLAT)
    finally:
        r.delete()
    return color[..., 0] / 255.0


def _polygon_area_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2
    c = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * area)
    return abs(area), c


def test_rendering_overlays_photo_exactly():
    # pyrender renders a quad where our camera projects it: the rendered coverage has
    # the projected polygon's area and centroid (pixel centres at integers) to ~0.01 px.
    rng = np.random.default_rng(6)
    verts = np.array([[-0.6, -0.5, 0.0], [0.7, -0.4, 0.0], [0.5, 0.6, 0.0], [-0.5, 0.45, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    rows, cols = np.mgrid[0:120, 0:160]
    for _ in range(3):
        eye = rng.normal(0, 1, 3)
        eye = 3 * eye / np.linalg.norm(eye)
        eye[2] = abs(eye[2]) + 1
        R, t = look_at(eye, rng.normal(0, 0.1, 3))
        f = rng.uniform(120, 200, 2)
        cam = PinholeCamera(160, 120, f[0], f[1], rng.uniform(60, 100), rng.uniform(45, 75), R, t)
        area, centroid = _polygon_area_centroid(cam.project(verts))
        for intr, expect in ((cam.gl_intrinsics(), 0.0), (_unshifted(cam), -0.5)):
            cov = _render_coverage(cam, verts, faces, intr)
            got = np.array([(cov * cols).sum(), (cov * rows).sum()]) / cov.sum()
            assert cov.sum() == pytest.approx(area, rel=0.01)
            # control: without the half-pixel shift the overlay is off by half a pixel
            np.testing.assert_allclose(got - centroid, [expect, expect], atol=0.05)


def _unshifted(cam: PinholeCamera) -> dict:
    return cam.gl_intrinsics() | {"cx": cam.cx, "cy": cam.cy}


def test_look_at():
    R, t = look_at([1.0, 2.0, 3.0], [0.0, 1.0, 0.0])
    cam = PinholeCamera(100, 100, 100.0, R=R, t=t)
    np.testing.assert_allclose(cam.project([0, 1, 0]), [49.5, 49.5], atol=1e-9)
    np.testing.assert_allclose(cam.center, [1, 2, 3], atol=1e-12)
    assert cam.project([0, 1.1, 0])[1] < 49.5  # up is up
    with pytest.raises(CameraError, match="up"):
        look_at([0, 5, 0], [0, 0, 0])
    with pytest.raises(CameraError, match="target"):
        look_at([1, 1, 1], [1, 1, 1])


def test_orbit_camera():
    o = OrbitCamera(azimuth=0, elevation=0, distance=4, target=(0, 1, 0))
    cam = o.camera(800, 600)
    np.testing.assert_allclose(cam.center, [0, 1, 4], atol=1e-12)
    np.testing.assert_allclose(cam.project([0, 1, 0]), [399.5, 299.5], atol=1e-9)
    assert cam.fy == pytest.approx(300 / math.tan(math.radians(20)))
    # azimuth +90: eye on +X; elevation clamps short of the pole
    np.testing.assert_allclose(o.orbit(90, 0).eye(), [4, 1, 0], atol=1e-12)
    assert o.orbit(0, 500).elevation == OrbitCamera.MAX_ELEVATION
    o.orbit(0, 500).camera(10, 10)  # no degenerate look_at at the clamp
    # dolly / zoom
    assert o.dolly(2).distance == 2 and o.zoom(2).camera(800, 600).fy == pytest.approx(2 * cam.fy)
    # pan: the old target follows the mouse
    o2 = OrbitCamera(30, 20, 3, (0.2, 0.8, 0.1))
    p2 = o2.pan(25, -40, 600)
    old = p2.camera(800, 600).project(np.array(o2.target))
    np.testing.assert_allclose(old, [399.5 + 25, 299.5 - 40], atol=1e-6)
    assert o2.eye() is not p2.eye()  # immutable helpers return new cameras


BAD_FIELDS = [
    ("width", {"width": 0}),
    ("height", {"height": -5}),
    ("width", {"width": 10.5}),
    ("fx", {"fx": 0.0}),
    ("fx", {"fx": -3.0}),
    ("fx", {"fx": float("nan")}),
    ("fy", {"fy": float("inf")}),
    ("cx", {"cx": float("nan")}),
    ("R", {"R": np.eye(3) * 2}),
    ("R", {"R": np.diag([1.0, 1.0, -1.0])}),
    ("R", {"R": np.eye(2)}),
    ("R", {"R": [[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]]}),
    ("t", {"t": [0, 0]}),
    ("t", {"t": [0, np.nan, 0]}),
    ("znear", {"znear": 0}),
    ("zfar", {"znear": 1.0, "zfar": 0.5}),
    ("fx", {"fx": "abc"}),
]


@pytest.mark.parametrize(
    "name, bad", BAD_FIELDS, ids=[f"{n}-{i}" for i, (n, _) in enumerate(BAD_FIELDS)]
)
def test_bad_inputs_name_the_field(name, bad):
    kw = {"width": 640, "height": 480, "fx": 500.0} | bad
    with pytest.raises(CameraError, match=f"'{name}'"):
        PinholeCamera(**kw)
    # the same through JSON
    d = PinholeCamera(640, 480, 500.0).to_dict()
    d.update({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in bad.items()})
    with pytest.raises(CameraError, match=f"'{name}'"):
        PinholeCamera.from_dict(d)


def test_bad_dicts():
    d = PinholeCamera(640, 480, 500.0).to_dict()
    for mutate, field in [
        (lambda d: d.pop("fx"), "fx"),
        (lambda d: d.update(focal=3), "focal"),
        (lambda d: d.update(version=99), "version"),
        (lambda d: d.update(type="fisheye"), "type"),
    ]:
        e = dict(d)
        mutate(e)
        with pytest.raises(CameraError, match=f"'{field}'"):
            PinholeCamera.from_dict(e)
    with pytest.raises(CameraError):
        PinholeCamera.from_dict([1, 2])
    with pytest.raises(CameraError, match="JSON"):
        PinholeCamera.from_json("{not json")
    with pytest.raises(CameraError, match="'distance'"):
        OrbitCamera(distance=0)
    with pytest.raises(CameraError, match="'fov_y'"):
        OrbitCamera(fov_y=180)
    with pytest.raises(CameraError, match="'foo'"):
        OrbitCamera.from_dict({"foo": 1})


def test_bad_points_shape():
    cam = PinholeCamera(640, 480, 500.0)
    with pytest.raises(CameraError, match="'points'"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(CameraError, match="'pixel'"):
        cam.backproject([1.0, 2.0, 3.0])
    with pytest.raises(CameraError, match="'pixel'"):
        cam.backproject([np.nan, 2.0])
