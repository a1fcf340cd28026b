"""Sketch limb: the limb is chosen before drawing (the toolbar's limb box, keys 1-4),
strokes go from either end, and a fresh photo no longer refuses a leg drawn where the
person's leg is (the figure is elsewhere until the first clicks)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.annotate.posing import Posing  # noqa: E402
from core.errors import SketchError  # noqa: E402
from core.resources import data_dir  # noqa: E402

PHOTOS = data_dir("photos")
LIMB_JOINTS = {
    "left_leg": ("left_hip", "left_knee", "left_ankle"),
    "right_leg": ("right_hip", "right_knee", "right_ankle"),
    "left_arm": ("left_shoulder", "left_elbow", "left_wrist"),
    "right_arm": ("right_shoulder", "right_elbow", "right_wrist"),
}


def polyline(points, n=20) -> list[tuple[float, float]]:
    pts = [np.asarray(p, float) for p in points]
    out = []
    for a, b in zip(pts, pts[1:], strict=False):
        out += [tuple(a + (b - a) * t / n) for t in range(n)]
    return out + [tuple(pts[-1])]


# a leg where a person stands on the left of a 1280x720 frame: the default figure
# stands in the middle, far from it
LEG = [(300.0, 330.0), (318.0, 470.0), (306.0, 610.0)]  # hip, knee, ankle


def test_a_fresh_photo_refused_a_leg_drawn_where_the_leg_is(ch, prior):
    """The reproduction: the limb guessed from the figure, which is elsewhere."""
    p = Posing.for_image(ch, prior, 1280, 720)
    with pytest.raises(SketchError, match="far from every limb"):
        p.sketch_limb(polyline(LEG))  # what the window did before: refused
    assert p.guess_limb(polyline(LEG)) is None  # the window now asks instead


@pytest.mark.parametrize("reverse", [False, True])
def test_a_chosen_leg_is_taken_from_either_end(ch, prior, reverse):
    p = Posing.for_image(ch, prior, 1280, 720)
    stroke = polyline(LEG)[::-1] if reverse else polyline(LEG)
    sid = p.sketch_limb(stroke, "left_leg")
    rec = next(r for r in p.cset.sketches if r["id"] == sid)
    root, tip = (np.asarray(p.cset[f"{sid}.{k}"].target) for k in ("root", "tip"))
    # the ends are projected onto the fitted bone lines: a few pixels off the stroke
    assert np.linalg.norm(root - LEG[0]) < 10 and np.linalg.norm(tip - LEG[-1]) < 10
    assert rec["limb"] == "left_leg" and not rec["limb_inferred"]
    px = p.landmark_pixels()  # the figure went there
    assert np.linalg.norm(px["left_hip"] - LEG[0]) < 15
    assert np.linalg.norm(px["left_ankle"] - LEG[-1]) < 15


def test_real_photos_take_every_limb_drawn_where_it_is(ch, prior):
    """Every labelled limb of the 56 people in ../shared/data/photos, drawn on a
    fresh photo with its limb chosen: accepted, legs from either end pin the hip at the
    hip, arms (drawn from the shoulder, as the tool says) the shoulder."""
    if not (PHOTOS / "annotations.json").is_file():
        pytest.skip(f"real photos not found at {PHOTOS}")
    people = json.loads((PHOTOS / "annotations.json").read_text())
    n = 0
    for person in people:
        J = person["joints"]
        for limb, names in LIMB_JOINTS.items():
            if not all(k in J for k in names):
                continue
            pts = [J[k][:2] for k in names]
            if np.linalg.norm(np.subtract(pts[0], pts[-1])) < 12:
                continue  # a limb seen end-on is a dot, not a stroke
            for reverse in (False, True) if limb.endswith("leg") else (False,):
                p = Posing.for_image(ch, prior, person["width"], person["height"])
                stroke = polyline(pts)[::-1] if reverse else polyline(pts)
                sid = p.sketch_limb(stroke, limb)
                root = np.asarray(p.cset[f"{sid}.root"].target)
                upper = min(pts[0], pts[-1], key=lambda q: q[1])
                expect = pts[0] if not limb.endswith("leg") else upper
                assert (
                    np.linalg.norm(root - expect)
                    < 0.2 * np.linalg.norm(np.subtract(pts[0], pts[-1])) + 6
                ), (person["image"], limb, reverse)
                n += 1
    assert n > 150


pytest.importorskip("pytestqt")


@pytest.fixture
def win(qtbot, ch, prior, tmp_path, dialogs):
    from app.window.main_window import MainWindow

    photo = tmp_path / "wide.jpg"
    cv2.imwrite(str(photo), np.full((720, 1280, 3), 170, np.uint8))
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    dialogs.answer("open_files", [str(photo)])
    w.actions["open"].trigger()
    w.activateWindow()
    w.photo.setFocus()
    yield w
    w.stop_processes()


def _draw(win, stroke):
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    vp = win.photo.viewport()
    pts = [win.photo.mapFromScene(QPointF(*q)) for q in stroke]
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, pts[0])
    for q in pts[1:]:
        QTest.mouseMove(vp, q)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, pts[-1])


def test_keys_choose_the_limb_before_drawing(win):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    QTest.keyClick(win.photo, Qt.Key_3)  # left leg: also selects the Sketch limb tool
    assert win.photo.tool == "limb" and win.limb_choice == "left_leg"
    assert win.limb_box.currentData() == "left_leg"
    _draw(win, polyline(LEG)[::-1])  # from the ankle up
    (rec,) = win.posing.cset.sketches
    assert rec["limb"] == "left_leg"
    assert win.constraints.topLevelItem(0).text(0) == "sketch: left leg"
    QTest.keyClick(win.photo, Qt.Key_2)
    assert win.limb_choice == "right_arm" and win.limb_box.currentData() == "right_arm"


def test_the_toolbar_box_chooses_the_limb(win):
    box = win.limb_box
    box.setCurrentIndex(box.findData("right_leg"))  # what picking it in the box does
    assert win.limb_choice == "right_leg" and win.photo.tool == "limb"
    _draw(win, polyline([(x + 600, y) for x, y in LEG]))
    assert [r["limb"] for r in win.posing.cset.sketches] == ["right_leg"]


def test_a_guessed_stroke_far_from_the_figure_asks_which_limb(win, dialogs):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    QTest.keyClick(win.photo, Qt.Key_L)  # Sketch limb, guessed
    assert win.limb_choice is None
    dialogs.answer("item", "right leg", title="Which limb")
    _draw(win, polyline(LEG))
    assert [r["limb"] for r in win.posing.cset.sketches] == ["right_leg"]
    assert win.limb_choice == "right_leg"  # the next strokes too
    ask = dialogs.asked[-1]
    assert ask.kind == "item" and "right leg" in ask.options
