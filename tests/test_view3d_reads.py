"""The pose reads in the 3D view and in the alternatives' thumbnails, whatever the
figure: a chibi figurine photographed from the side had its torso and arms hidden by
its head and its left and right limbs one behind the other, and its thumbnails were
eggs on sticks (offscreen Qt, EGL).

The measures are taken on the pictures the window makes (``View3D.render_image``, the
thumbnails' icons), against renders of single parts of the same figure from the same
camera (the renderer's mannequin with every other part collapsed to its joint):

* hidden by the head: of the torso's and arms' pixels, those where the picture shows
  the head exactly as it looks alone (an opaque head in front of them);
* a limb seen: of its pixels drawn alone, those the picture shows in its side's colour
  (red left, blue right; through a see-through head too);
* a thumbnail's limbs: the share of its figure's pixels that are limbs.
"""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import json  # noqa: E402
import math  # noqa: E402
from dataclasses import fields, replace  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")

from core.body import kinematics as K  # noqa: E402
from core.prior.sample import sample_poses  # noqa: E402
from core.resources import resource_path  # noqa: E402

BG = np.array([0.93, 0.93, 0.92]) * 255  # app.render.render3d.BACKGROUND
LIMBS = ("lhumerus", "rhumerus", "lfemur", "rfemur")
TRUNK = ("root", "lowerback", "upperback", "thorax", "lhipjoint", "rhipjoint")


@pytest.fixture(autouse=True)
def no_dialogs(monkeypatch):
    """Modal dialogs would wait for a user: closing the window asks to save."""
    from PySide6.QtWidgets import QFileDialog, QMessageBox

    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Discard)
    monkeypatch.setattr(QMessageBox, "warning", lambda *a, **k: None)

    def refuse(*a, **k):
        raise AssertionError("a test opened a modal dialog")

    for name in ("getOpenFileName", "getOpenFileNames", "getSaveFileName", "getExistingDirectory"):
        monkeypatch.setattr(QFileDialog, name, refuse)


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


# --- measures -------------------------------------------------------------------------


def _below(ch, name: str) -> list[int]:
    """The joint and every joint under it (a limb: the upper arm and all below)."""
    top = ch.index[name]
    out = []
    for j in range(ch.n_joints):
        a = j
        while a >= 0 and a != top:
            a = ch.joints[a].parent
        if a == top:
            out.append(j)
    return out


def _only(m, joints):
    """The mannequin with every vertex not of ``joints`` collapsed onto its joint."""
    keep = np.isin(m.joint, list(joints))
    kw = {"offsets": np.where(keep[:, None], m.offsets, 0.0)}
    if "offsets2" in {f.name for f in fields(m)}:  # the trunk's second binding
        kw["offsets2"] = np.where(keep[m.blend][:, None], m.offsets2, 0.0)
    return replace(m, **kw)


def _figure(img: np.ndarray, tol: float = 12.0) -> np.ndarray:
    return np.abs(img.astype(float) - BG).max(axis=2) > tol


def _side(img: np.ndarray, side: str) -> np.ndarray:
    """Pixels of a side's colour (red left, blue right), through a see-through head too."""
    f = img.astype(int)
    return (f[..., 0] - f[..., 2] > 40) if side == "l" else (f[..., 2] - f[..., 0] > 40)


def view_measures(view) -> tuple[float, float, list[float]]:
    """(share of the torso's and arms' pixels not hidden by the head, the least seen
    limb's share, each limb's share) in the 3D view as it is now."""
    full = view.render_image()
    if view._renderer is None:
        pytest.skip(f"no OpenGL context: {view._fallback}")
    r, ch = view._renderer, view.posing.character
    m = r.mannequin

    def alone(joints) -> np.ndarray:
        r.mannequin = _only(m, joints)
        try:
            return view.render_image()
        finally:
            r.mannequin = m

    head = alone([ch.index["head"]])
    torso_arms = _figure(
        alone({ch.index[n] for n in TRUNK} | set(_below(ch, "lclavicle") + _below(ch, "rclavicle")))
    )
    shown_head = np.abs(full.astype(int) - head.astype(int)).max(axis=2) < 12
    hidden = torso_arms & _figure(head) & shown_head
    seen = []
    for name in LIMBS:
        mask = _side(alone(_below(ch, name)), name[0])
        seen.append(float((mask & _side(full, name[0])).sum() / max(mask.sum(), 1)))
    return 1.0 - hidden.sum() / torso_arms.sum(), min(seen), seen


def thumbnail_limb_share(icon, size) -> float:
    """The share of a thumbnail's figure pixels that are limbs (red or blue)."""
    img = icon.pixmap(size).toImage()
    h, w = img.height(), img.width()
    a = np.array([[img.pixelColor(u, v).getRgb()[:3] for u in range(w)] for v in range(h)])
    figure = _figure(a, 40.0)
    limbs = (_side(a, "l") | _side(a, "r")) & figure
    return float(limbs.sum() / max(figure.sum(), 1))


def _yawed(x: np.ndarray, degrees: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x = x.copy()
    R = Rotation.from_euler("y", degrees, degrees=True) * Rotation.from_rotvec(x[3:6])
    x[3:6] = R.as_rotvec()
    return x


def _front(ch, x) -> float:
    """The azimuth (degrees, OrbitCamera's) the figure's hips face (its left is +X when
    it faces +Z)."""
    P = K.joint_positions(ch, x)
    lr = P[ch.index["lfemur"]] - P[ch.index["rfemur"]]
    f = np.cross(lr, (0.0, 1.0, 0.0))
    return math.degrees(math.atan2(f[0], f[2]))


def _double_click(view) -> None:
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtTest import QTest

    QTest.mouseDClick(view, Qt.LeftButton, Qt.NoModifier, QPoint(view.width() // 2, 40))


# --- the 3D view ------------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["chibi", "child", "heroic", "adult"])
def test_a_figure_photographed_from_its_side_reads_in_the_3d_view(window, prior, ch, preset):
    """Poses of the prior turned to face across the photo camera (the figure seen from
    its side, as a figurine on a shelf is), the preset chosen from the menu, the view's
    home taken by a double-click: the head hides almost none of the torso and arms
    (chibi before: 0.82 of them seen at worst), and the left and right limbs stand
    apart (the least seen limb's share, median of 10 poses: before 0.30-0.41 by
    preset, after 0.79-0.89)."""
    window.sessions.open_sample()
    window.actions[f"preset_{preset}"].trigger()
    view, posing = window.view3d, window.posing
    not_hidden, worst = [], []
    for x in sample_poses(prior, ch, 10, random_state=5).X:
        posing.x = _yawed(x, 90.0)
        posing.changed.emit("pose")
        _double_click(view)
        a, b, _ = view_measures(view)
        not_hidden.append(a)
        worst.append(b)
    assert min(not_hidden) > 0.97, (preset, np.round(not_hidden, 3))
    assert np.median(worst) > 0.65 and min(worst) > 0.4, (preset, np.round(worst, 2))


# --- after a search: the view's home and the thumbnails ---------------------------------


@pytest.fixture
def chibi_photo(tmp_path, ch):
    """A chibi figurine (the chibi preset's proportions) in the sample photo's kick,
    rendered from its side as the sample photos are rendered; its true joints' pixels."""
    import cv2

    from app.render.sample_photo import photo_camera, render_mannequin
    from core.body.proportions import Proportions, scaled_character
    from core.body.skeleton import PHOTO_JOINTS

    side = json.loads(resource_path("photos/mannequin_kick.json").read_text())
    fig = scaled_character(ch, Proportions.from_preset("chibi"))
    x = np.asarray(side["pose"], float)
    P = K.joint_positions(fig, x)
    cam = photo_camera(P, 640, 480, azimuth=_front(fig, x) + 90.0, elevation=8.0)
    try:
        img = render_mannequin(fig, x, cam)
    except RuntimeError as e:
        pytest.skip(f"no OpenGL context: {e}")
    path = tmp_path / "chibi_side.jpg"
    assert cv2.imwrite(str(path), img[:, :, ::-1])
    clicks = {
        n: cam.project(K.point_positions(fig, x, K.compile_points(fig, [n]))[0])
        for n in PHOTO_JOINTS
    }
    return path, clicks, {"x": x, "camera": cam}


def test_after_a_search_the_view_and_the_thumbnails_show_the_chibi(qtbot, window, chibi_photo):
    """The chibi photographed from its side, its 14 joints clicked, the search done: the
    head hides none of the torso and arms in the 3D view, every thumbnail shows limbs,
    not an egg (the limbs' share of its figure: 0.17-0.27 before, 0.44-0.47 after), and
    the view has turned to the figure's home direction. Orbiting by mouse keeps the
    user's direction through the next search; a double-click goes home."""
    from PySide6.QtCore import QPoint, Qt
    from PySide6.QtTest import QTest

    from app.window.alternatives import THUMB

    path, clicks, _ = chibi_photo
    window.sessions.open_photos([str(path)])
    window.actions["preset_chibi"].trigger()
    p, view, strip = window.posing, window.view3d, window.posing_tools.strip
    for n, uv in clicks.items():
        p.set_point2d(n, uv)
    window.searches.start()
    window.searches.wait()
    qtbot.wait(50)
    a, b, seen = view_measures(view)
    assert a > 0.97 and b > 0.2, (a, seen)  # before: 0.79 of the torso and arms seen
    assert len(strip.buttons) >= 2, "the search offered no alternatives"
    shares = [thumbnail_limb_share(btn.icon(), THUMB) for btn in strip.buttons]
    assert min(shares) > 0.35, np.round(shares, 2)  # before: 0.17-0.27

    from app.window.view3d import REAIM_DEG
    from core.annotate.viewpoint import home_orbit, turn_between

    # the new alternatives turned the view to the pose's home (within the hysteresis)
    home = home_orbit(p.character, p.x, view.orbit, p.camera, view._mannequin.thickness)
    assert turn_between(view.orbit, home) <= REAIM_DEG

    # the user orbits: a new search (another click) leaves the direction alone
    start = QPoint(view.width() // 2, view.height() // 2)
    QTest.mousePress(view, Qt.LeftButton, Qt.NoModifier, start)
    for k in range(1, 11):
        QTest.mouseMove(view, start + QPoint(12 * k, 0))
    QTest.mouseRelease(view, Qt.LeftButton, Qt.NoModifier, start + QPoint(120, 0))
    turned = view.orbit
    p.set_point2d("head", np.asarray(clicks["head"]) + (2.0, 0.0))
    window.searches.start()
    window.searches.wait()
    qtbot.wait(50)
    assert turn_between(view.orbit, turned) < 1e-6
    _double_click(view)
    assert turn_between(view.orbit, turned) > 5.0
    home = home_orbit(p.character, p.x, view.orbit, p.camera, view._mannequin.thickness)
    assert turn_between(view.orbit, home) < 1e-6


# --- the figure's thickness: the figurine the photo shows -------------------------------


def test_the_camera_view_of_a_chibi_is_as_thick_as_its_photo(qtbot, window, chibi_photo):
    """The chibi's photo seen through its own camera (V), its true pose and figure: the
    overlay covers the figurine the photo shows (limbs as stubby as the photo's, the
    trunk as wide): the silhouettes' intersection over union is 0.90 (0.82 before)."""
    import cv2
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    path, clicks, truth = chibi_photo
    photo = cv2.imread(str(path))[:, :, ::-1].astype(int)
    # the figurine: the wood's saturated orange, unlike the grey wall and floor
    wood = (photo[..., 0] - photo[..., 2] > 45) & (photo.max(axis=2) > 60)
    window.sessions.open_photos([str(path)])
    window.actions["preset_chibi"].trigger()
    p = window.posing
    p.cset.set_camera("photo", truth["camera"])
    p.x = truth["x"].copy()
    p.changed.emit("camera")
    window.photo.setFocus()
    QTest.keyClick(window.photo, Qt.Key_V)
    overlay = window.posing_tools.camera_view
    if overlay.failed:
        pytest.skip(f"no OpenGL: {overlay.failed}")
    img = overlay.item.pixmap().toImage().scaled(photo.shape[1], photo.shape[0])
    alpha = np.array(
        [[img.pixelColor(u, v).alpha() for u in range(img.width())] for v in range(img.height())]
    )
    drawn = alpha > 127
    iou = (drawn & wood).sum() / (drawn | wood).sum()
    assert iou > 0.87, iou  # before: 0.82 (limbs and trunk thinner than the photo's)


# --- the trunk: no seams --------------------------------------------------------------


def test_the_trunk_has_no_seams_close_up(window):
    """The sample photo's figure in its true pose, the 3D view aimed close at its trunk
    from four sides: inside the trunk's outline the shading has no steps (the 99.9th
    percentile of the brightness gradient, levels per pixel: 11.6-17.8 before, where
    three overlapping capsules per spine cut jagged seams; 2.2-2.7 after)."""
    import cv2

    window.sessions.open_sample()
    side = json.loads(resource_path("photos/mannequin_kick.json").read_text())
    view, p = window.view3d, window.posing
    p.x = np.asarray(side["pose"], float)
    p.changed.emit("pose")
    view.render_image()
    if view._renderer is None:
        pytest.skip(f"no OpenGL context: {view._fallback}")
    ch, r = p.character, view._renderer
    m = r.mannequin
    trunk = [ch.index[n] for n in TRUNK]
    P, W = K.world_transforms(ch, p.x)
    pts = m.vertices(P, W)[0][np.isin(m.joint, trunk)]
    view.follow = False
    steps = []
    for _ in range(4):
        view.orbit = view.orbit.orbit(90.0, 0.0).framing(pts, view.width(), view.height())
        r.mannequin = _only(m, trunk)
        try:
            img = view.render_image()
        finally:
            r.mannequin = m
        inside = cv2.erode(_figure(img, 30.0).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        g = img.astype(float).mean(axis=2)
        grad = np.hypot(cv2.Sobel(g, cv2.CV_64F, 1, 0), cv2.Sobel(g, cv2.CV_64F, 0, 1)) / 8.0
        assert inside.sum() > 20_000, "the trunk is not in view"
        steps.append(float(np.percentile(grad[inside], 99.9)))
    assert max(steps) < 6.0, np.round(steps, 1)
