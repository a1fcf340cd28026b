"""The 3D view as a working view: the window split equally, the figure framed whole
for any pose and proportions, the mannequin drawn (offscreen Qt, EGL)."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from dataclasses import replace  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")

from app.render.render3d import BACKGROUND  # noqa: E402
from core.annotate.changes import Change  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.skeleton import Character  # noqa: E402
from core.errors import CameraError  # noqa: E402
from core.geometry.camera import OrbitCamera  # noqa: E402
from core.prior.sample import sample_poses  # noqa: E402
from core.resources import resource_path  # noqa: E402


def scaled_character(ch: Character, limbs: float, head: float, name: str = "") -> Character:
    """A figure of other proportions (same joints and coordinates): limbs and trunk
    scaled by ``limbs``, the head by ``head`` (a chibi figurine: 0.55 and 1.9)."""
    joints = []
    for jt in ch.joints:
        k = head if jt.name == "head" else limbs
        kp = head if ch.joints[jt.parent].name == "head" else limbs
        joints.append(replace(jt, bone=jt.bone * k, offset=jt.offset * kp))
    return Character(joints, ch.lower.copy(), ch.upper.copy(), {"test": name})


def figure_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the figure: saturated (the limbs) or much darker than the background
    (the trunk and head; the grid lines are light and thin)."""
    f = img.astype(int)
    sat = (f.max(axis=2) - f.min(axis=2)) > 50
    dark = (np.array(BACKGROUND) * 255 - f).min(axis=2) > 40
    return sat | dark


def test_framing_keeps_every_point_inside_and_is_tight():
    rng = np.random.default_rng(0)
    for k in range(20):
        pts = rng.normal(size=(50, 3)) * rng.uniform(0.1, 2.0, size=3) + rng.normal(size=3)
        orbit = OrbitCamera(
            azimuth=rng.uniform(-180, 180), elevation=rng.uniform(-60, 60), fov_y=40.0
        )
        w, h = int(rng.integers(100, 900)), int(rng.integers(100, 900))
        framed = orbit.framing(pts, w, h, margin=0.05)
        uv = framed.camera(w, h).project(pts)
        inside_u = (uv[:, 0] >= 0.05 * w - 1) & (uv[:, 0] <= 0.95 * w)
        inside_v = (uv[:, 1] >= 0.05 * h - 1) & (uv[:, 1] <= 0.95 * h)
        assert inside_u.all() and inside_v.all(), k
        # tight: some point touches the margin in one of the two directions
        gap = min(
            uv[:, 0].min() - 0.05 * w,
            0.95 * w - uv[:, 0].max(),
            uv[:, 1].min() - 0.05 * h,
            0.95 * h - uv[:, 1].max(),
        )
        assert gap < 2.0, (k, gap)
        # the viewing direction is kept
        assert (framed.azimuth, framed.elevation) == (orbit.azimuth, orbit.elevation)
    with pytest.raises(CameraError, match="points"):
        OrbitCamera().framing(np.zeros((0, 3)), 100, 100)
    with pytest.raises(CameraError, match="NaN"):
        OrbitCamera().framing(np.full((2, 3), np.nan), 100, 100)


@pytest.fixture(autouse=True)
def no_dialogs(monkeypatch):
    """Modal dialogs would wait for a user: closing the window asks to save."""
    from PySide6.QtWidgets import QFileDialog, QInputDialog, QMessageBox

    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Discard)
    monkeypatch.setattr(QMessageBox, "warning", lambda *a, **k: None)

    def refuse(*a, **k):
        raise AssertionError("a test opened a modal dialog")

    for name in ("getOpenFileName", "getOpenFileNames", "getSaveFileName", "getExistingDirectory"):
        monkeypatch.setattr(QFileDialog, name, refuse)
    for name in ("getDouble", "getText", "getInt", "getItem"):
        monkeypatch.setattr(QInputDialog, name, refuse)


@pytest.fixture
def window(qtbot, ch, prior):
    from app.window.main_window import MainWindow

    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.session.path = None
    w.stop_processes()


def test_photo_and_3d_view_share_the_window_equally(qtbot, window):
    split = window.centralWidget()
    a, b = split.sizes()
    assert abs(a - b) <= 0.02 * (a + b), (a, b)
    window.resize(1800, 900)
    qtbot.wait(50)
    a, b = split.sizes()
    assert abs(a - b) <= 0.02 * (a + b), (a, b)


def _check_framed(view, what: str) -> None:
    view.render_image()  # the view's own render (the renderer made, sized)
    if view._renderer is None:
        pytest.skip(f"no OpenGL context: {view._fallback}")
    img = view._renderer.render(view.posing.x, view.orbit, show_floor=False)
    m = figure_mask(img)
    h, w = m.shape
    assert m.sum() > 500, what
    border = np.concatenate([m[:2].ravel(), m[-2:].ravel(), m[:, :2].ravel(), m[:, -2:].ravel()])
    assert not border.any(), f"{what}: the figure is cut by the view's edge"
    rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
    fill = max((rows.max() - rows.min()) / h, (cols.max() - cols.min()) / w)
    assert fill > 0.6, f"{what}: the figure fills only {fill:.0%} of the view"


def test_the_figure_stays_framed_whole_as_the_pose_changes(window, ch, prior):
    """Kicks, raised arms, a lying pose, and figures of other proportions (a chibi
    figurine, a giant): each fills the view and nothing of it is cut off."""
    view, posing = window.view3d, window.posing
    X = sample_poses(prior, ch, 40, random_state=3).X
    P = K.forward_batch(ch, X)
    head, feet = ch.joint_index("head"), [ch.joint_index("lfoot"), ch.joint_index("rfoot")]
    kick = int(np.argmax(np.abs(P[:, feet[0], 1] - P[:, feet[1], 1])))
    arms_up = int(np.argmax(P[:, ch.joint_index("lhand"), 1] - P[:, head, 1]))
    lying = X[0].copy()
    lying[3:6] = [np.pi / 2, 0.0, 0.0]  # rotated onto its back
    for what, x in (("kick", X[kick]), ("arms up", X[arms_up]), ("lying", lying)):
        posing.x = x.copy()
        posing.changed.emit(Change.POSE)
        _check_framed(view, what)
    view.orbit = view.orbit.orbit(70.0, 25.0)  # another direction: framed again
    view.frame()
    _check_framed(view, "kick, from the side")

    from core.annotate.posing import Posing

    for what, other in (
        ("chibi", scaled_character(ch, 0.55, 1.9, "chibi")),
        ("giant", scaled_character(ch, 2.5, 2.5, "giant")),
    ):
        p = Posing.for_image(other, None, 960, 1280)
        view.set_posing(p)
        _check_framed(view, what)
    view.set_posing(posing)


# --- the view through the photo camera ------------------------------------------------


@pytest.fixture(scope="module")
def renderer(ch):
    from app.render.render3d import SkeletonRenderer

    r = SkeletonRenderer(ch, 64, 64)
    try:
        r.render(ch.rest_pose(), OrbitCamera())
    except RuntimeError as e:
        pytest.skip(f"no OpenGL context for pyrender: {e}")
    yield r
    r.close()


def _disc_centre(mask: np.ndarray) -> np.ndarray:
    import cv2

    v, u = np.nonzero(mask)
    assert len(u) > 20, "the highlighted ball is not in the picture"
    (cu, cv), _ = cv2.minEnclosingCircle(np.stack([u, v], 1).astype(np.float32))
    return np.array([cu, cv])


def _highlight(img: np.ndarray) -> np.ndarray:
    from app.render.render3d import COLOURS

    f = img[..., :3].astype(float)
    ref = np.array(COLOURS["highlight"][:3]) * 255
    return (np.abs(f / np.maximum(f.max(2, keepdims=True), 1) - ref / ref.max()).max(2) < 0.2) & (
        f.max(2) > 120
    )


@pytest.mark.parametrize("scale", [1.0, 0.5, 0.37])
def test_the_camera_view_lies_on_the_photos_pixels(ch, prior, renderer, scale):
    """Through a photo camera with a non-square image, an off-centre principal point and
    unequal fx, fy, at full size and reduced: the highlighted joints are where
    PinholeCamera.project puts them, and the figure's outline is where its projected
    surface is, within a pixel or two (in the photo's pixels)."""
    from core.geometry.camera import PinholeCamera, look_at

    x = sample_poses(prior, ch, 1, random_state=7).X[0].copy()
    x[:3] = (0.1, 0.95, -0.2)
    R, t = look_at((1.2, 1.4, 3.6), (0.1, 0.9, -0.2))
    cam = PinholeCamera(720, 460, fx=690.0, fy=640.0, cx=402.3, cy=201.7, R=R, t=t)
    w, h = int(round(cam.width * scale)), int(round(cam.height * scale))
    renderer.resize(w, h)
    names = ["lradius", "rtibia", "rhumerus", "lfoot"]
    for name in names:
        img = renderer.render(x, cam, highlight=[name], show_floor=False, rgba=True)
        assert img.shape == (h, w, 4)
        # render pixel (centre) u' is photo pixel (u' + 0.5) / s - 0.5
        found = (_disc_centre(_highlight(img)) + 0.5) / [w / cam.width, h / cam.height] - 0.5
        want = cam.project(K.joint_positions(ch, x)[ch.joint_index(name)])
        assert np.linalg.norm(found - want) < 1.0 + 1.0 / scale, (name, found, want)
    img = renderer.render(x, cam, show_floor=False, rgba=True)
    alpha = img[..., 3] > 127
    assert not alpha[0].any() and not alpha[:, 0].any()  # transparent around the figure
    P, W = K.world_transforms(ch, x)
    uv = cam.project(renderer.mannequin.vertices(P, W)[0])
    v, u = np.nonzero(alpha)
    got = (np.array([u.min(), v.min(), u.max(), v.max()]) + 0.5) / np.tile(
        [w / cam.width, h / cam.height], 2
    ) - 0.5
    want = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    assert np.abs(got - want).max() < 1.0 + 1.0 / scale, (got, want)


@pytest.fixture
def sample(window):
    """The sample photo opened, its 14 joints clicked where its sidecar's true pose has
    them, the background search done."""
    import json

    from core.body.skeleton import PHOTO_JOINTS
    from core.geometry.camera import PinholeCamera

    photo = resource_path("photos/mannequin_kick.jpg")
    side = json.loads(photo.with_suffix(".json").read_text())
    window.sessions.open_photos([str(photo)])
    ch = window.character
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    for n in PHOTO_JOINTS:
        window.posing.set_point2d(
            n, cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        )
    window.searches.start()
    window.searches.wait()
    return window


def test_v_shows_the_character_through_the_photo_camera(qtbot, sample):
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    win = sample
    tools = win.posing_tools
    overlay = tools.camera_view
    assert not overlay.item.isVisible()
    win.photo.setFocus()
    QTest.keyClick(win.photo, Qt.Key_V)
    assert tools.actions["camera_view"].isChecked()
    if overlay.failed:
        pytest.skip(f"no OpenGL: {overlay.failed}")
    assert overlay.item.isVisible() and 0 < overlay.item.opacity() < 1
    # the overlay covers the photo exactly, and the figure is where the joints project
    rect = overlay.item.sceneBoundingRect()
    cam = win.posing.camera
    assert (rect.width(), rect.height()) == pytest.approx((cam.width, cam.height), abs=0.5)
    img = overlay.item.pixmap().toImage()
    sx, sy = img.width() / cam.width, img.height() / cam.height
    for n, uv in win.posing.landmark_pixels().items():
        if n in ("pelvis", "chest", "left_knee", "right_knee", "head"):
            c = img.pixelColor(int((uv[0] + 0.5) * sx), int((uv[1] + 0.5) * sy))
            assert c.alpha() > 200, n  # the body is drawn there
    assert img.pixelColor(1, 1).alpha() == 0
    # it follows a drag, at reduced size while dragging (and paced: a frame may wait
    # for the mouse), full size after
    n0 = len(overlay.frame_ms)
    start = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["left_wrist"]))
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    for k in range(1, 6):
        QTest.mouseMove(vp, start + type(start)(4 * k, -3 * k))
    qtbot.waitUntil(lambda: overlay.item.pixmap().width() < img.width(), timeout=3000)
    assert len(overlay.frame_ms) > n0
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, start + type(start)(20, -15))
    assert overlay.item.pixmap().width() == img.width()
    QTest.keyClick(win.photo, Qt.Key_V)
    assert not overlay.item.isVisible() and not tools.actions["camera_view"].isChecked()


# --- the alternatives' thumbnails ----------------------------------------------------


def test_alternatives_are_thumbnails_to_pick_from(qtbot, sample):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    win = sample
    p, strip = win.posing, win.posing_tools.strip
    if len(p.hypotheses) < 2:
        pytest.skip("the search found a single pose")
    assert len(strip.buttons) == len(p.hypotheses)
    assert [b.isChecked() for b in strip.buttons] == [
        i == p.hypothesis_index for i in range(len(p.hypotheses))
    ]
    assert all(not b.icon().isNull() for b in strip.buttons)
    # not as ghosts on the pose: the 3D view draws one figure
    assert win.view3d._renderer is None or not win.view3d._renderer._meshes["bone.ghost"].is_visible
    other = (p.hypothesis_index + 1) % len(p.hypotheses)
    QTest.mouseClick(strip.buttons[other], Qt.LeftButton)
    assert p.hypothesis_index == other and np.allclose(p.x, p.hypotheses[other].x)
    assert strip.buttons[other].isChecked()
    win.photo.setFocus()
    QTest.keyClick(win.photo, Qt.Key_Tab)
    nxt = (other + 1) % len(p.hypotheses)
    assert p.hypothesis_index == nxt and strip.buttons[nxt].isChecked()
    # an edit clears them; the strip keeps its place (the view above does not jump)
    h = win.view3d.height()
    p.set_point2d("head", p.landmark_pixels()["head"] + [3.0, 0.0])
    assert strip.buttons == [] and strip.isVisible() and win.view3d.height() == h


# --- direct posing in the window -------------------------------------------------------


def _screen_of_joint(view, name):
    from PySide6.QtCore import QPoint

    ch = view.posing.character
    uv = view.camera().project(K.joint_positions(ch, view.posing.x)[ch.joint_index(name)])
    return QPoint(int(round(uv[0])), int(round(uv[1])))


def test_click_a_joint_in_the_3d_view_and_turn_it_with_the_keys(qtbot, window):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    win = window
    win.sessions.open_sample()
    view, p = win.view3d, win.posing
    turns = win.posing_tools.actions
    turns["turn_left"].trigger()  # nothing selected yet: said, nothing done
    assert "select a joint first" in win.statusBar().currentMessage() and len(p.cset) == 0
    QTest.mouseClick(view, Qt.LeftButton, Qt.NoModifier, _screen_of_joint(view, "lhumerus"))
    assert p.selected == "lhumerus"
    before = K.world_transforms(p.character, p.x)[1][p.character.joint_index("lhumerus")]
    view.setFocus()
    for _ in range(3):
        QTest.keyClick(view, Qt.Key_Right)
    cons = [c for c in p.cset if c.kind == "orientation3d"]
    assert len(cons) == 1 and cons[0].joint == "lhumerus"
    after = K.world_transforms(p.character, p.x)[1][p.character.joint_index("lhumerus")]
    turned = np.degrees(np.arccos(np.clip((np.trace(before.T @ after) - 1) / 2, -1, 1)))
    assert turned == pytest.approx(15.0, abs=2.0)
    assert p.undo_label() == "turn left shoulder"  # three presses, one undo step
    # the axis is the view's vertical: the turned frame's change is about it
    from core.geometry.rotations import matrix_to_rotvec

    rv = matrix_to_rotvec(after @ before.T)
    up = view.turn_axes()["up"]
    assert abs(rv @ up) / np.linalg.norm(rv) > 0.95
    # Ctrl+drag turns it too; Esc lets go
    a = _screen_of_joint(view, "lhumerus")
    QTest.mousePress(view, Qt.LeftButton, Qt.ControlModifier, a)
    for k in range(1, 5):
        QTest.mouseMove(view, a + type(a)(0, 8 * k))
    QTest.mouseRelease(view, Qt.LeftButton, Qt.ControlModifier, a + type(a)(0, 32))
    cur = K.world_transforms(p.character, p.x)[1][p.character.joint_index("lhumerus")]
    assert np.degrees(np.arccos(np.clip((np.trace(after.T @ cur) - 1) / 2, -1, 1))) > 5.0
    # the keys are the views': in the photo list the arrows move through the photos
    win.photos.setFocus()
    x = p.x.copy()
    QTest.keyClick(win.photos, Qt.Key_Down)
    assert np.array_equal(p.x, x)
    view.setFocus()  # as a click in it does
    QTest.keyClick(view, Qt.Key_Escape)
    assert p.selected is None
    # a rigid joint: refused, said, nothing changed
    p.select_joint("left_wrist")
    n = len(p.cset)
    turns["turn_up"].trigger()
    assert len(p.cset) == n and "rigid" in win.statusBar().currentMessage()


def test_ctrl_click_on_the_photo_selects_without_a_click(qtbot, window):
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    win = window
    win.sessions.open_sample()
    p = win.posing
    pos = win.photo.mapFromScene(QPointF(*p.landmark_pixels()["right_knee"]))
    QTest.mouseClick(win.photo.viewport(), Qt.LeftButton, Qt.ControlModifier, pos)
    assert p.selected == "rtibia" and len(p.cset) == 0
    ring = win.photo.selection_ring()
    assert ring is not None
    assert np.allclose(ring, p.landmark_pixels()["right_knee"], atol=0.5)
    # a plain press drags the point as before, and selects it
    pos = win.photo.mapFromScene(QPointF(*p.landmark_pixels()["left_elbow"]))
    QTest.mousePress(win.photo.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
    QTest.mouseMove(win.photo.viewport(), pos + type(pos)(10, 5))
    QTest.mouseRelease(win.photo.viewport(), Qt.LeftButton, Qt.NoModifier, pos + type(pos)(10, 5))
    assert p.selected == "lradius" and [c.point for c in p.clicks()] == ["left_elbow"]


def test_a_press_on_the_consensus_in_the_photo_keeps_the_pose(qtbot, sample):
    # the search's consensus on screen: a press and release of the mouse on the left
    # wrist without moving (through Qt, as a user clicks) leaves the figure where it is;
    # before its anchor, the release's solve settled it 4.5 cm away
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    from core.annotate.posing import pose_distance

    win, p = sample, sample.posing
    assert p.hypotheses and p.hypotheses[0].start == "consensus"
    assert np.array_equal(p.x, p.hypotheses[0].x)
    consensus = p.x.copy()
    pos = win.photo.mapFromScene(QPointF(*p.landmark_pixels()["left_wrist"]))
    QTest.mousePress(win.photo.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
    QTest.mouseRelease(win.photo.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
    assert p.dragging is None
    assert pose_distance(p.character, p.x, consensus) < 0.01


def test_turning_a_joint_of_the_consensus_with_the_keys_keeps_the_rest(qtbot, sample):
    # Ctrl+click the left elbow on the photo, then the Left arrow three times: the forearm
    # turns, the other limbs stay where the consensus put them (its anchor)
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    from core.annotate.joints import below

    win, p = sample, sample.posing
    assert p.hypotheses and p.hypotheses[0].start == "consensus"
    ch, before = p.character, p.x.copy()
    pos = win.photo.mapFromScene(QPointF(*p.landmark_pixels()["left_elbow"]))
    QTest.mouseClick(win.photo.viewport(), Qt.LeftButton, Qt.ControlModifier, pos)
    assert p.selected == "lradius"
    for _ in range(3):
        QTest.keyClick(win.photo, Qt.Key_Left)
    assert "turned the left elbow" in win.statusBar().currentMessage()

    def moved(joint: str) -> float:
        j = ch.joint_index(joint)
        ks = [k for k in range(len(ch.joints)) if k == j or below(ch, k, j)]
        return float(
            np.mean(
                np.linalg.norm(
                    K.joint_positions(ch, p.x)[ks] - K.joint_positions(ch, before)[ks], axis=1
                )
            )
        )

    def turned_deg(joint: str) -> float:
        j = ch.joint_index(joint)
        A, B = K.world_transforms(ch, before)[1][j], K.world_transforms(ch, p.x)[1][j]
        return float(np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1))))

    # the forearm turned, the other limbs stayed. Three 5 degree steps against the 14
    # clicks, the wrist's among them, that hold the arm: 4.5 degrees are kept (with the
    # search at the person's misfit and before it alike; how far the bones move with them,
    # 0.9 or 2.4 cm, depends on how the turn's axis lies to the consensus' forearm)
    assert turned_deg("lradius") > 3.0, turned_deg("lradius")
    assert moved("rhipjoint") < 0.01 and moved("rclavicle") < 0.01


def test_mirror_actions_from_the_edit_menu(qtbot, sample):
    from core.body import mirror

    win = sample
    p, acts = win.posing, win.posing_tools.actions
    # the search's first answer on screen is the consensus of its minima, not itself a
    # minimum: an edit's warm solve settles it (docs/app.md, "Alternatives"); the lowest
    # minimum behind it (one Tab away) first, so that the mirror is compared with a
    # minimum's mirror
    assert p.hypotheses and p.hypotheses[0].start == "consensus"
    p.choose_hypothesis(next(i for i, h in enumerate(p.hypotheses) if h is p.hypotheses[0].minimum))
    x = p.x.copy()
    acts["mirror_pose"].trigger()
    msg = win.statusBar().currentMessage()
    assert "mirrored" in msg
    # the constraints move with the figure and stay on (the message said "switched off")
    n = len(p.cset)
    assert (f"its {n} constraint(s) moved with the figure" in msg) == (n > 0), msg
    assert all(c.enabled for c in p.cset)
    P, Pm = (
        K.joint_positions(p.character, mirror.mirror_pose(p.character, x)),
        K.joint_positions(p.character, p.x),
    )
    assert np.linalg.norm(P - Pm, axis=1).mean() < 0.02
    win.actions["undo"].trigger()
    assert np.allclose(p.x, x)
    p.select_joint(None)
    acts["mirror_limb"].trigger()
    assert "select a joint of an arm or a leg" in win.statusBar().currentMessage()
    p.select_joint("right_knee")
    acts["mirror_limb"].trigger()
    assert "left leg" in win.statusBar().currentMessage()
    assert sorted(c.joint for c in p.cset if c.kind == "orientation3d") == [
        "lfemur",
        "lfoot",
        "ltibia",
    ]
    acts["swap_sides"].trigger()
    assert "other side" in win.statusBar().currentMessage()
    assert p.undo_label() == "swap left and right"
