"""The 3D view's renderer (app.render.render3d): pixels against the camera, pose changes,
ghosts / highlights / targets, resizing, closing and bad input.

Needs an OpenGL context (EGL; Mesa's software renderer is enough); skips with the
reason when none can be made.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.render.render3d import BACKGROUND, COLOURS, SkeletonRenderer  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.geometry.camera import OrbitCamera  # noqa: E402

W, H = 480, 360
FRONT = OrbitCamera(azimuth=0.0, elevation=0.0, distance=3.5, target=(0.0, 0.9, 0.0))
BG = np.array(BACKGROUND) * 255.0


@pytest.fixture(scope="module")
def renderer(ch):
    r = SkeletonRenderer(ch, W, H)
    try:
        r.render(ch.rest_pose(), FRONT)
    except RuntimeError as e:
        pytest.skip(f"no OpenGL context for pyrender: {e}")
    yield r
    r.close()


def figure_mask(img: np.ndarray) -> np.ndarray:
    """Pixels clearly unlike the background (the grid is light grey, thin)."""
    return np.abs(img.astype(float) - BG).max(axis=2) > 60


def saturated(img: np.ndarray) -> np.ndarray:
    """Coloured pixels: the left / right limbs, highlights, targets (not greys)."""
    f = img.astype(int)
    return (f.max(axis=2) - f.min(axis=2)) > 60


def colour_mask(img: np.ndarray, name: str, tol: float = 0.3) -> np.ndarray:
    """Pixels whose chromaticity matches COLOURS[name] (lighting scales brightness)."""
    ref = np.array(COLOURS[name][:3])
    ref = ref / ref.sum()
    f = img.astype(float) + 1e-6
    chroma = f / f.sum(axis=2, keepdims=True)
    return (np.abs(chroma - ref).sum(axis=2) < tol * 0.5) & (f.max(axis=2) > 80) & saturated(img)


def centroid(mask: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    assert len(u) > 0, "no pixels of that colour"
    return np.array([u.mean(), v.mean()])


def disc_centre(mask: np.ndarray) -> np.ndarray:
    """The centre of a drawn ball: its smallest enclosing circle, which a limb passing
    in front of part of the ball does not move (a centroid would)."""
    v, u = np.nonzero(mask)
    assert len(u) > 0, "no pixels of that colour"
    (cu, cv), _ = cv2.minEnclosingCircle(np.stack([u, v], 1).astype(np.float32))
    return np.array([cu, cv])  # pixel indices are pixel centres, as in core.geometry.camera


def test_image_shape_dtype_and_not_blank(renderer, ch):
    img = renderer.render(ch.rest_pose(), FRONT)
    assert img.shape == (H, W, 3) and img.dtype == np.uint8
    assert figure_mask(img).sum() > 2000
    # the corner is background
    assert np.abs(img[2, 2].astype(float) - BG).max() < 3


def test_left_and_right_sides_have_their_colours(renderer, ch):
    """Front view: the character faces +Z (the camera), so its left is image right."""
    img = renderer.render(ch.rest_pose(), FRONT)
    left, right = colour_mask(img, "left"), colour_mask(img, "right")
    assert left.sum() > 300 and right.sum() > 300
    assert centroid(left)[0] > W / 2 > centroid(right)[0]


@pytest.mark.parametrize(
    "orbit, size",
    [
        (OrbitCamera(azimuth=35.0, elevation=20.0, distance=3.0, target=(0.1, 1.0, 0.0)), (W, H)),
        (OrbitCamera(azimuth=-120.0, elevation=-10.0, distance=2.5, fov_y=55.0), (300, 420)),
    ],
)
def test_joint_lands_where_the_camera_projects_it(renderer, ch, orbit, size):
    x = ch.rest_pose()
    x[0] = 0.2
    renderer.resize(*size)
    try:
        img = renderer.render(x, orbit, highlight=["lradius"])
    finally:
        renderer.resize(W, H)
    cam = orbit.camera(*size)
    P = K.joint_positions(ch, x)[ch.joint_index("lradius")]
    found = disc_centre(colour_mask(img, "highlight"))
    expected = cam.project(P)
    assert np.linalg.norm(found - expected) < 2.0, (found, expected)
    # the check can tell cameras apart: a 5 degree turn is many pixels off
    other = orbit.orbit(15.0, 0.0).camera(*size).project(P)
    assert np.linalg.norm(found - other) > 8.0


def test_target_marker_lands_on_its_projection(renderer, ch):
    orbit = OrbitCamera(azimuth=60.0, elevation=15.0, distance=3.0, target=(0.0, 0.9, 0.0))
    target = np.array([[0.6, 1.7, 0.4]])
    img = renderer.render(ch.rest_pose(), orbit, targets3d=target)
    found = centroid(colour_mask(img, "target"))
    assert np.linalg.norm(found - orbit.camera(W, H).project(target[0])) < 2.0
    assert not colour_mask(renderer.render(ch.rest_pose(), orbit), "target").any()


def test_raising_an_arm_changes_the_arm_region(renderer, ch):
    down = ch.neutral_pose()  # arms hanging
    up = down.copy()
    up[6:][ch.coords_of("lhumerus")] = ch.rest_coordinates()[ch.coords_of("lhumerus")]  # T
    a, b = renderer.render(down, FRONT), renderer.render(up, FRONT)
    changed = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 30
    assert changed.sum() > 300
    cam = FRONT.camera(W, H)
    arm = [ch.joint_index(n) for n in ("lhumerus", "lradius", "lwrist", "lfingers")]
    uv = np.vstack([cam.project(K.joint_positions(ch, p)[arm]) for p in (down, up)])
    (u0, v0), (u1, v1) = uv.min(0) - 25, uv.max(0) + 25
    box = np.zeros_like(changed)
    box[int(max(v0, 0)) : int(v1), int(max(u0, 0)) : int(u1)] = True
    assert changed[box].sum() > 0.95 * changed.sum()


def test_orbiting_90_degrees_changes_the_silhouette_width(renderer, ch):
    x = ch.rest_pose()  # T-pose: arms span ~1.6 m, the body is ~0.3 m deep

    def width(orbit):
        cols = np.flatnonzero(saturated(renderer.render(x, orbit)).any(axis=0))
        return cols.max() - cols.min()

    front, side = width(FRONT), width(FRONT.orbit(90.0, 0.0))
    assert front > 2.5 * side, (front, side)


def test_ghosts_render_muted_and_where_they_are(renderer, ch):
    x = ch.neutral_pose()  # arms down: the figure is narrow
    ghost = x.copy()
    ghost[0] += 1.1  # beside the figure, to the image right
    cam = FRONT.camera(W, H)
    u_main = cam.project(K.joint_positions(ch, x))[:, 0]
    u_ghost = cam.project(K.joint_positions(ch, ghost))[:, 0]
    assert u_main.max() + 20 < u_ghost.min()
    plain = renderer.render(x, FRONT)
    with_ghost = renderer.render(x, FRONT, ghosts=[ghost])
    diff = np.abs(plain.astype(int) - with_ghost.astype(int)).max(axis=2) > 15
    assert diff.sum() > 500
    assert np.nonzero(diff)[1].min() > u_main.max()  # the change is where the ghost is
    # muted: the ghost's pixels are neither the left nor the right colour
    region = with_ghost[:, int(u_main.max()) + 10 :]
    assert not colour_mask(region, "left").any() and not colour_mask(region, "right").any()
    # two ghosts draw two figures
    other = ghost.copy()
    other[0] = -1.1
    two = renderer.render(x, FRONT, ghosts=[ghost, other])
    assert (np.abs(two.astype(int) - plain.astype(int)).max(axis=2) > 15).sum() > 1.6 * diff.sum()


def test_highlights_follow_the_names_given(renderer, ch):
    x = ch.rest_pose()
    assert not colour_mask(renderer.render(x, FRONT), "highlight").any()
    for names in (["lradius"], ["lradius", "rradius", "ltibia"], ["left_knee"]):
        mask = colour_mask(renderer.render(x, FRONT, highlight=names), "highlight")
        n, _ = cv2.connectedComponents(mask.astype(np.uint8))
        assert n - 1 == len(names), names
    with pytest.raises(ValueError, match="nosuchjoint"):
        renderer.render(x, FRONT, highlight=["nosuchjoint"])


def test_floor_follows_the_lowest_point(renderer, ch):
    """Lifting the pose and the camera together changes nothing (the grid moves along);
    with a fixed floor height it does."""
    x = ch.rest_pose()
    lifted = x.copy()
    lifted[1] += 0.5
    orbit = OrbitCamera(azimuth=20.0, elevation=25.0, distance=3.5, target=(0.0, 0.9, 0.0))
    orbit_lifted = OrbitCamera(azimuth=20.0, elevation=25.0, distance=3.5, target=(0.0, 1.4, 0.0))
    a = renderer.render(x, orbit)
    b = renderer.render(lifted, orbit_lifted)
    assert (np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 30).mean() < 1e-3
    c = renderer.render(lifted, orbit_lifted, floor=0.0)
    assert (np.abs(a.astype(int) - c.astype(int)).max(axis=2) > 30).sum() > 200


def test_antialias_switch(renderer, ch):
    x = ch.rest_pose()
    smooth = renderer.render(x, FRONT)
    renderer.antialias = False
    try:
        jagged = renderer.render(x, FRONT)
    finally:
        renderer.antialias = True
    assert jagged.shape == smooth.shape and not np.array_equal(jagged, smooth)
    assert np.array_equal(renderer.render(x, FRONT), smooth)


def test_resize(renderer, ch):
    renderer.resize(200, 150)
    try:
        img = renderer.render(ch.rest_pose(), FRONT)
        assert img.shape == (150, 200, 3)
        assert figure_mask(img).sum() > 300
    finally:
        renderer.resize(W, H)
    assert renderer.render(ch.rest_pose(), FRONT).shape == (H, W, 3)
    with pytest.raises(ValueError, match="image size"):
        renderer.resize(0, 10)


def test_close_twice_is_safe_and_a_later_render_reopens(ch):
    r = SkeletonRenderer(ch, 64, 48)
    r.close()  # before any render: nothing to release
    try:
        first = r.render(ch.rest_pose(), FRONT)
    except RuntimeError as e:
        pytest.skip(f"no OpenGL context for pyrender: {e}")
    r.close()
    r.close()
    again = r.render(ch.rest_pose(), FRONT)
    r.close()
    assert np.array_equal(first, again)


def test_closing_one_renderer_leaves_the_others_working(renderer, ch):
    before = renderer.render(ch.rest_pose(), FRONT)
    r = SkeletonRenderer(ch, 64, 48)
    r.render(ch.rest_pose(), FRONT)
    r.close()
    assert np.array_equal(renderer.render(ch.rest_pose(), FRONT), before)


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda x: x[:-1], r"pose x: .*\(44,\).*\(43,\)"),
        (lambda x: np.r_[x, 0.0], r"pose x: .*\(45,\)"),
        (lambda x: np.where(np.arange(len(x)) == 10, np.nan, x), "pose x: contains NaN.*index 10"),
        (lambda x: np.where(np.arange(len(x)) == 0, np.inf, x), "pose x: contains NaN or infinity"),
        (lambda x: x.reshape(4, 11), r"pose x: .*\(4, 11\)"),
    ],
)
def test_bad_pose_raises_value_error(renderer, ch, bad, match):
    assert ch.n_pose == 44
    with pytest.raises(ValueError, match=match):
        renderer.render(bad(ch.rest_pose()), FRONT)


def test_bad_ghost_targets_and_floor_raise_value_error(renderer, ch):
    x = ch.rest_pose()
    with pytest.raises(ValueError, match=r"ghosts\[1\]: contains NaN"):
        renderer.render(x, FRONT, ghosts=[x, np.full_like(x, np.nan)])
    with pytest.raises(ValueError, match=r"ghosts\[0\]: pose vector"):
        renderer.render(x, FRONT, ghosts=[x[:10]])
    with pytest.raises(ValueError, match=r"targets3d: expected shape \(N, 3\)"):
        renderer.render(x, FRONT, targets3d=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="targets3d: contains NaN"):
        renderer.render(x, FRONT, targets3d=np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(ValueError, match="floor"):
        renderer.render(x, FRONT, floor=float("nan"))
    for bad in (1.5, -0.1, float("nan"), "0.3"):
        with pytest.raises(ValueError, match="head_alpha"):
            renderer.render(x, FRONT, head_alpha=bad)
    # a failed call leaves the renderer usable
    assert figure_mask(renderer.render(x, FRONT)).sum() > 2000


def test_a_see_through_head_shows_what_is_behind_it(renderer, ch):
    """A marker just behind the head: hidden by a solid head, seen through a see-through
    one (the 3D view's); nothing but the head changes."""
    x = ch.rest_pose()
    head = K.point_positions(ch, x, K.compile_points(ch, ["head.mid"]))[0]
    near = OrbitCamera(azimuth=0.0, elevation=0.0, distance=1.2, target=tuple(head))
    behind = np.array([head + (0.045, 0.02, -0.14)])  # the head's back is ~0.105 behind
    solid = renderer.render(x, near, targets3d=behind)
    seen = renderer.render(x, near, targets3d=behind, head_alpha=0.3)
    assert colour_mask(solid, "target", tol=0.5).sum() == 0
    assert colour_mask(seen, "target", tol=0.5).sum() > 100  # blended with the head
    changed = np.abs(solid.astype(int) - seen.astype(int)).max(axis=2) > 8
    P, Wr = K.world_transforms(ch, x)
    m = renderer.mannequin
    uv = near.camera(W, H).project(m.vertices(P, Wr)[0][m.head])
    v, u = np.nonzero(changed)
    lo, hi = uv.min(axis=0) - 2, uv.max(axis=0) + 2
    assert ((u >= lo[0]) & (u <= hi[0]) & (v >= lo[1]) & (v <= hi[1])).all()
    # drawn in one layer over the body: the head's faces are the mesh's last, its own
    assert m.head_faces.stop == len(m.faces) and m.head.stop == len(m.offsets)
    assert np.isin(m.faces[m.head_faces], np.arange(len(m.offsets))[m.head]).all()


def test_bad_size_raises_value_error(ch):
    with pytest.raises(ValueError, match="image size"):
        SkeletonRenderer(ch, 0, 480)
    with pytest.raises(ValueError, match="image size"):
        SkeletonRenderer(ch, 640.5, 480)


def test_no_context_is_a_clear_runtime_error(ch, monkeypatch):
    pyrender = pytest.importorskip("pyrender")

    def fail(*a, **k):
        raise OSError("eglGetDisplay failed")

    monkeypatch.setattr(pyrender, "OffscreenRenderer", fail)
    r = SkeletonRenderer(ch, 64, 48)
    with pytest.raises(RuntimeError, match="could not create an offscreen OpenGL context.*egl"):
        r.render(ch.rest_pose(), FRONT)
    r.close()


# ---------------------------------------------------------------- pyrender's internals
# app.render.pyrender_adapter is the one place that reaches into pyrender's private
# state. Each of its functions is exercised here on a scene of pyrender's own (not
# through SkeletonRenderer), against the installed pyrender: an upgrade that moves what
# they touch fails here, by name, instead of somewhere in the window.


def _quad(pyrender, x0: float, colour=(1.0, 1.0, 1.0, 1.0), poses=None):
    """A square 0.5 wide at x0..x0+0.5, facing the camera, as a pyrender Primitive
    with positions, normals and vertex colours (the figure's layout)."""
    v = np.array([[0, -0.25, 0], [0.5, -0.25, 0], [0.5, 0.25, 0], [0, 0.25, 0]], float)
    v[:, 0] += x0
    return pyrender.Primitive(
        positions=v,
        normals=np.tile([0.0, 0.0, 1.0], (4, 1)),
        color_0=np.tile(colour, (4, 1)),
        indices=np.array([[0, 1, 2], [0, 2, 3]]),
        poses=poses,
    )


def _scene(pyrender, prim):
    scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 1.0), ambient_light=(1.0, 1.0, 1.0))
    scene.add(pyrender.Mesh([prim]))
    cam = pyrender.OrthographicCamera(xmag=1.0, ymag=0.75)
    scene.add(cam, pose=np.r_[np.c_[np.eye(3), [0.0, 0.0, 2.0]], [[0, 0, 0, 1]]])
    return scene


def _lit_centre_x(img: np.ndarray) -> float:
    """Mean column of the lit pixels, as a fraction of the width."""
    lit = img[:, :, :3].max(axis=2) > 60
    assert lit.sum() > 50, "nothing drawn"
    return float(np.nonzero(lit)[1].mean()) / img.shape[1]


@pytest.fixture
def gl():
    pyrender = pytest.importorskip("pyrender")
    try:
        r = pyrender.OffscreenRenderer(W // 4, H // 4)
        r.render(_scene(pyrender, _quad(pyrender, 0.0)))
    except Exception as e:
        pytest.skip(f"no OpenGL context for pyrender: {e}")
    yield pyrender, r
    if getattr(r, "_platform", None) is not None:
        r.delete()


def test_the_pyrender_adapter_was_read_from_the_installed_pyrender():
    from importlib.metadata import version

    from app.render.pyrender_adapter import PYRENDER_VERSION

    pytest.importorskip("pyrender")
    assert version("pyrender") == PYRENDER_VERSION, (
        f"pyrender {version('pyrender')} is installed; app/render/pyrender_adapter.py was "
        f"read from {PYRENDER_VERSION}: check each of its functions against the new "
        "release (these tests), then update PYRENDER_VERSION"
    )


def test_upload_vertices_moves_an_uploaded_mesh_in_place(gl):
    from app.render.pyrender_adapter import upload_vertices

    pyrender, r = gl
    prim = _quad(pyrender, -0.75)
    scene = _scene(pyrender, prim)
    left = _lit_centre_x(r.render(scene)[0])
    assert left < 0.4
    moved = np.hstack([prim.positions + [1.0, 0.0, 0.0], prim.normals, prim.color_0])
    prim.positions = moved[:, 0:3]  # control: pyrender does not re-upload by itself
    assert _lit_centre_x(r.render(scene)[0]) == pytest.approx(left)
    upload_vertices(r, prim, moved.astype(np.float32))
    assert _lit_centre_x(r.render(scene)[0]) > 0.6
    # a primitive not yet in a context takes the data with it on its first render
    fresh = _quad(pyrender, -0.75)
    upload_vertices(None, fresh, moved.astype(np.float32))
    assert _lit_centre_x(r.render(_scene(pyrender, fresh))[0]) > 0.6


def test_upload_instances_rewrites_the_instance_matrices(gl):
    from app.render.pyrender_adapter import upload_instances

    pyrender, r = gl
    at = np.eye(4)[None].repeat(1, 0)
    prim = _quad(pyrender, -0.75, poses=at)
    scene = _scene(pyrender, prim)
    left = _lit_centre_x(r.render(scene)[0])
    two = np.eye(4)[None].repeat(2, 0)
    two[0, 0, 3], two[1, 0, 3] = 1.0, 0.5  # two instances, both right of the first place
    prim.poses = two
    assert _lit_centre_x(r.render(scene)[0]) == pytest.approx(left)  # control, as above
    upload_instances(r, prim)
    img = r.render(scene)[0]
    assert _lit_centre_x(img) > 0.55
    assert (img[:, :, :3].max(axis=2) > 60).sum() > 1.4 * (
        r.render(_scene(pyrender, _quad(pyrender, -0.75)))[0][:, :, :3].max(axis=2) > 60
    ).sum()  # two quads drawn, not one


def test_render_with_samples_and_reset_framebuffers_switch_multisampling(gl):
    from app.render.pyrender_adapter import render_with_samples, reset_framebuffers

    pyrender, r = gl
    prim = _quad(pyrender, -0.25)
    scene = _scene(pyrender, prim)
    turn = np.eye(4)
    turn[:2, :2] = [[np.cos(0.4), -np.sin(0.4)], [np.sin(0.4), np.cos(0.4)]]
    scene.set_pose(next(iter(scene.mesh_nodes)), turn)  # slanted edges: smoothed or not
    flags = pyrender.RenderFlags.NONE

    def partial(img):  # edge pixels between the background and the quad
        g = img[:, :, :3].max(axis=2)
        return int(((g > 20) & (g < 235)).sum())

    smooth = render_with_samples(r, scene, 4, flags)[0]
    kept = render_with_samples(r, scene, 0, flags)[0]  # the 4x framebuffers stay
    assert np.array_equal(kept, smooth)
    reset_framebuffers(r)
    jagged = render_with_samples(r, scene, 0, flags)[0]
    assert partial(smooth) > 10 and partial(jagged) < partial(smooth) / 4
    reset_framebuffers(r)
    assert np.array_equal(render_with_samples(r, scene, 4, flags)[0], smooth)
    # the swap lasts one call: pyrender's own renders ask for 4x again
    import pyrender.renderer as pr
    from OpenGL.GL import glRenderbufferStorageMultisample

    assert pr.glRenderbufferStorageMultisample is glRenderbufferStorageMultisample


def _egl(r) -> bool:
    return type(getattr(r, "_platform", None)).__name__ == "EGLPlatform"


def _current_context() -> int:
    """This thread's current EGL context as an address (0: none)."""
    import ctypes

    from OpenGL.EGL import eglGetCurrentContext

    return ctypes.cast(eglGetCurrentContext(), ctypes.c_void_p).value or 0


def test_release_current_lets_another_thread_render(gl):
    import threading

    from app.render.pyrender_adapter import release_current

    pyrender, r = gl
    if not _egl(r):
        pytest.skip("release_current acts on EGL contexts only")
    scene = _scene(pyrender, _quad(pyrender, -0.25))
    here = r.render(scene)[0]
    assert _current_context() != 0
    release_current(r)
    assert _current_context() == 0
    got = []

    def other():
        try:
            got.append(r.render(scene)[0])
        except Exception as e:  # EGL_BAD_ACCESS when the context is still ours
            got.append(e)
        finally:
            release_current(r)

    t = threading.Thread(target=other)
    t.start()
    t.join(60)
    assert got and isinstance(got[0], np.ndarray), got
    assert np.array_equal(got[0], here)


def test_delete_offscreen_leaves_the_other_renderers_working(gl):
    from app.render.pyrender_adapter import delete_offscreen

    pyrender, r = gl
    scene = _scene(pyrender, _quad(pyrender, -0.25))
    before = r.render(scene)[0]
    other = pyrender.OffscreenRenderer(32, 24)
    other.render(_scene(pyrender, _quad(pyrender, -0.25)))
    delete_offscreen(other)
    assert np.array_equal(r.render(scene)[0], before)
    if _egl(r):  # r's context is current again, not the deleted one's
        import ctypes

        assert _current_context() == ctypes.cast(r._platform._egl_context, ctypes.c_void_p).value
    delete_offscreen(r)  # the last one too, with the fixture's teardown a no-op
