"""The photo overlay reads on any photo: every grabbable point drawn (and nothing
grabbable that is not), clicked points in their side's colour with a ring, handles
sized for the screen, the name on hover, dark and light edges under the lines; and
File > Save picture… writes it as a PNG beside the 3D view."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPointF, Qt  # noqa: E402
from PySide6.QtGui import QColor  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from app.window.photo_view import LEFT, RIGHT, side_colour  # noqa: E402
from core.body.skeleton import LANDMARKS  # noqa: E402


def _window(qtbot, ch, prior, dialogs, tmp_path, bgr=(128, 128, 128)):
    photo = tmp_path / "plain.png"
    cv2.imwrite(str(photo), np.full((1280, 960, 3), bgr, np.uint8))
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 1000)
    w.show()
    qtbot.waitExposed(w)
    dialogs.answer("open_files", [str(photo)])
    w.actions["open"].trigger()
    return w


def _grab(win) -> np.ndarray:
    """The photo view as the screen shows it (RGB)."""
    from PySide6.QtWidgets import QApplication

    QApplication.processEvents()
    img = (
        win.photo.viewport()
        .grab()
        .toImage()
        .convertToFormat(win.photo.viewport().grab().toImage().Format.Format_RGB888)
    )
    w, h = img.width(), img.height()
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(h, img.bytesPerLine())[:, : 3 * w]
    return arr.reshape(h, w, 3).copy()


def _at(win, uv) -> tuple[int, int]:
    q = win.photo.mapFromScene(QPointF(*uv))
    return q.x(), q.y()


def _rgb(c: QColor) -> np.ndarray:
    return np.array([c.red(), c.green(), c.blue()])


def test_every_grabbable_point_is_drawn_in_its_colour(qtbot, ch, prior, dialogs, tmp_path):
    win = _window(qtbot, ch, prior, dialogs, tmp_path)
    p = win.posing
    assert set(win.photo.handles()) == set(LANDMARKS)  # every landmark has a handle
    img = _grab(win)
    px = p.landmark_pixels()
    r = win.photo.ui_scale()
    for name in LANDMARKS:  # drawn where it is, in its side's colour...
        x, y = _at(win, px[name])
        patch = img[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).astype(int)
        d = np.abs(patch - _rgb(side_colour(name))).sum(1).min()
        assert d < 60, (name, patch.tolist())
        # ...and grabbed there
        assert p.pick(px[name], 2.0 * r) == name
    gone = set(LANDMARKS) - set(win.photo.handles())
    assert not gone
    win.stop_processes()


def test_a_clicked_point_keeps_its_colour_with_a_ring(qtbot, ch, prior, dialogs, tmp_path):
    win = _window(qtbot, ch, prior, dialogs, tmp_path)
    vp = win.photo.viewport()
    a = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()["right_wrist"]))
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    QTest.mouseMove(vp, a + (a - a) + type(a)(0, -40))
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, a + type(a)(0, -40))
    QTest.mouseMove(vp, a + type(a)(200, 200))  # hover elsewhere
    img = _grab(win)
    x, y = _at(win, win.posing.landmark_pixels()["right_wrist"])
    centre = img[y, x].astype(int)
    assert np.abs(centre - _rgb(RIGHT)).sum() < 60  # its side's colour, not one red
    ring = win.photo.handle_radius("right_wrist") + 3.0 * win.photo.ui_scale()
    around = [
        img[int(round(y + ring * np.sin(t))), int(round(x + ring * np.cos(t)))]
        for t in np.linspace(0, 2 * np.pi, 24, endpoint=False)
    ]
    hits = sum(np.abs(np.asarray(c, int) - _rgb(RIGHT)).sum() < 90 for c in around)
    assert hits >= 12, "a ring in the point's colour marks it clicked"
    win.stop_processes()


def test_handles_scale_with_the_screen(qtbot, ch, prior, dialogs, tmp_path):
    win = _window(qtbot, ch, prior, dialogs, tmp_path)
    view = win.photo
    r1, pick1 = view.handle_radius("left_knee"), view.scene_radius()
    view._ui_scale = 2.0  # a screen at 192 logical dpi
    assert view.handle_radius("left_knee") == pytest.approx(2 * r1)
    assert view.scene_radius() == pytest.approx(2 * pick1)
    assert view.handle_radius("left_toe") < view.handle_radius("left_knee")
    win.stop_processes()


def test_hovering_a_point_names_it(qtbot, ch, prior, dialogs, tmp_path):
    from PySide6.QtWidgets import QApplication

    win = _window(qtbot, ch, prior, dialogs, tmp_path)
    # QTest.mouseMove moves the cursor, and the platform sends the move to the window
    # under it: a window an earlier test left open (its close refused over unsaved
    # work, as tests/test_app.py's do) must not be there
    for other in QApplication.topLevelWidgets():
        if other is not win and other.isVisible():
            other.hide()
    before = _grab(win)
    x, y = _at(win, win.posing.landmark_pixels()["left_knee"])
    Point = type(win.photo.mapFromScene(QPointF(0, 0)))
    QTest.mouseMove(win.photo.viewport(), Point(x + 60, y + 60))  # from elsewhere...
    QTest.mouseMove(win.photo.viewport(), Point(x, y))  # ...onto the knee
    assert win.photo._hover == "left_knee"
    assert win.statusBar().currentMessage().startswith("left knee: ")
    after = _grab(win)
    label = np.abs(after.astype(int) - before.astype(int)).sum(2)[y - 40 : y, x + 8 : x + 120]
    assert (label > 60).sum() > 100  # the name's box is drawn beside the point
    win.stop_processes()


def test_lines_show_on_a_photo_of_their_own_colour(qtbot, ch, prior, dialogs, tmp_path):
    """A blue bone on a blue costume: the dark edge under it still shows."""
    blue = _rgb(RIGHT)
    win = _window(qtbot, ch, prior, dialogs, tmp_path, bgr=tuple(int(v) for v in blue[::-1]))
    img = _grab(win).astype(int)
    px = win.posing.landmark_pixels()
    (x0, y0), (x1, y1) = _at(win, px["right_knee"]), _at(win, px["right_ankle"])
    dark = 0
    for t in np.linspace(0.3, 0.7, 9):  # across the shin, away from the handles
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        row = img[int(y), int(x) - 8 : int(x) + 9]
        dark += int((row.sum(1) < 200).any())
    assert dark >= 8
    win.stop_processes()


def test_save_picture_writes_the_photo_with_the_overlay_and_the_3d_view(
    qtbot, ch, prior, dialogs, tmp_path
):
    win = _window(qtbot, ch, prior, dialogs, tmp_path)
    out = tmp_path / "shot"  # no suffix typed: .png is added
    dialogs.answer("save_file", str(out))
    win.actions["picture"].trigger()
    png = tmp_path / "shot.png"
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] == 1280 and img.shape[1] > 960 + 200
    x, y = (int(round(v)) for v in win.posing.landmark_pixels()["left_knee"])
    assert np.abs(img[y, x, ::-1].astype(int) - _rgb(LEFT)).sum() < 60  # the overlay
    right = img[:, 960:]
    assert right.std() > 5  # the 3D view, not blank
    assert "shot.png" in win.statusBar().currentMessage()
    win.stop_processes()


DPR_PROBE = r"""
import os, sys, json
import numpy as np
from PySide6.QtWidgets import QApplication
from PySide6.QtCore import QPointF
app = QApplication([])
from app.window.photo_view import PhotoView, side_colour
from core.annotate.posing import Posing
from core.prior import load_prior
from core.resources import DEFAULT_PRIOR, resource_path
from core.body.skeleton import default_character
ch = default_character()
p = Posing.for_image(ch, load_prior(resource_path(DEFAULT_PRIOR)), 960, 1280)
v = PhotoView(p)
v.resize(500, 700)
v.show()
v.set_photo(None)
app.processEvents()
img = v.viewport().grab().toImage()
dpr = img.devicePixelRatio()
c = side_colour("left_knee")
q = v.mapFromScene(QPointF(*p.landmark_pixels()["left_knee"]))
x0, y0 = int(q.x() * dpr), int(q.y() * dpr)
def fill(x, y=y0):
    k = img.pixelColor(x, y)
    return abs(k.red() - c.red()) + abs(k.green() - c.green()) + abs(k.blue() - c.blue()) < 60
# the handle's filled width across the (near vertical) leg: a run through its centre
left = right = x0
while fill(left - 1):
    left -= 1
while fill(right + 1):
    right += 1
# the side-coloured area in a disk of 12 screen pixels around the knee (its handle and
# the bones' ends): whole areas, so a half-pixel shift of the centre changes little
r = int(12 * dpr)
area = sum(
    fill(x, y)
    for y in range(y0 - r, y0 + r + 1)
    for x in range(x0 - r, x0 + r + 1)
    if (x - x0) ** 2 + (y - y0) ** 2 <= r * r
)
print(json.dumps({"dpr": dpr, "pixels": right - left + 1, "area": area}))
"""


def test_handles_keep_their_size_on_a_high_dpi_screen():
    """At device pixel ratio 2 (QT_SCALE_FACTOR=2) a handle is twice as many device
    pixels wide as at 1: the same size to the eye."""
    import json
    import subprocess
    import sys

    got = {}
    for factor in ("1", "2"):
        env = dict(os.environ, QT_SCALE_FACTOR=factor, QT_QPA_PLATFORM="offscreen")
        out = subprocess.run(
            [sys.executable, "-c", DPR_PROBE], env=env, capture_output=True, text=True, timeout=300
        )
        assert out.returncode == 0, out.stderr[-2000:]
        got[factor] = json.loads(out.stdout.strip().splitlines()[-1])
        assert got[factor]["dpr"] == float(factor)
    # HANDLE_PX = 4.5: a fill about 7 device pixels wide at ratio 1 (inside its rings)
    assert 5 <= got["1"]["pixels"] <= 10, got
    # twice the size to the eye: four times the area (a run across is +-1 pixel of
    # where the centre falls)
    assert 1.7 < (got["2"]["area"] / got["1"]["area"]) ** 0.5 < 2.3, got
