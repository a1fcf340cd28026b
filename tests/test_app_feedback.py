"""The window's feedback: the constraint list (words, residuals coloured by sigma, a
sketch's constraints under their sketch), a refused direction, the pyqtgraph panel."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.constraints_panel import LEVEL_COLOURS, RESIDUAL  # noqa: E402
from app.window.main_window import MainWindow  # noqa: E402
from app.window.solver_panel import RATIO_CAP  # noqa: E402
from core.resources import resource_path  # noqa: E402

SAMPLE = resource_path("photos/mannequin_kick.jpg")


@pytest.fixture
def win(qtbot, ch, prior, dialogs):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    w.actions["sample"].trigger()
    yield w
    w.stop_processes()


def _screen(win, name):
    return win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()[name]))


def _drag(win, a, b, steps=8):
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, steps + 1):
        QTest.mouseMove(vp, a + (b - a) * k / steps)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)


def _stroke(win, names, n=10):
    px = win.posing.landmark_pixels()
    pts = [_screen(win, m) for m in names]
    out = []
    for a, b in zip(pts, pts[1:], strict=False):
        out += [a + (b - a) * t / n for t in range(n)]
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, out[0])
    for q in out[1:] + [pts[-1]]:
        QTest.mouseMove(vp, q)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, pts[-1])
    return px


def test_the_list_names_residuals_and_groups_a_sketch(win):
    _drag(win, _screen(win, "left_wrist"), _screen(win, "left_wrist") + QPoint(0, -60))
    QTest.keyClick(win.photo, Qt.Key_L)  # Sketch limb
    QTest.keyClick(win.photo, Qt.Key_2)  # ...the right arm
    _stroke(win, ("right_shoulder", "right_elbow", "right_wrist"))
    tree = win.constraints
    tops = [tree.topLevelItem(k).text(0) for k in range(tree.topLevelItemCount())]
    assert tops == ["left wrist → photo point", "sketch: right arm"]
    sketch = tree.topLevelItem(1)
    kids = sorted(sketch.child(k).text(0) for k in range(sketch.childCount()))
    assert "right forearm direction" in kids and "right shoulder → stroke end" in kids
    assert len(kids) == len([c for c in win.posing.cset if c.source])
    worst = max(
        (
            r
            for r in win.pose_feedback.feedback.residuals(win.posing.cset, win.posing.x)
            if r.sketch
        ),
        key=lambda r: r.ratio,
    )
    assert sketch.text(RESIDUAL) == worst.text  # a sketch shows its worst constraint
    row = tree.topLevelItem(0)
    res = {r.name: r for r in win.pose_feedback.feedback.residuals(win.posing.cset, win.posing.x)}
    r = res["left wrist → photo point"]
    assert row.text(RESIDUAL) == r.text and r.text.endswith(" px")
    assert row.foreground(RESIDUAL).color() == LEVEL_COLOURS[r.level]
    assert "σ" in tree.tooltip(row, RESIDUAL)
    # the panel draws one bar per constraint, coloured by the same level
    panel = win.solver_panel
    assert set(panel.shown) == set(res)
    assert all(panel.shown[n] == (pytest.approx(res[n].ratio), res[n].level) for n in res)
    widths = panel._bars.opts["width"]
    assert np.allclose(widths, [min(x.ratio, RATIO_CAP) for x in res.values()])
    assert "prior" in panel.shown_terms and "point2d" in panel.shown_terms


def test_a_click_far_off_turns_red_and_a_tick_disables_it(win):
    px = win.posing.landmark_pixels()
    cid = win.posing.set_point2d("head", px["head"] + [0.0, 1.0])
    for n in ("left_ankle", "right_ankle", "left_shoulder"):  # the figure held in place
        win.posing.set_point2d(n, px[n])
    win.posing.add_distance3d("left_wrist", "right_wrist", 5.0)  # arms span 1.7 m
    levels = {
        r.name: r.level for r in win.pose_feedback.feedback.residuals(win.posing.cset, win.posing.x)
    }
    assert levels["3D distance: left wrist – right wrist"] == "bad"
    row = win.constraints.topLevelItem(4)
    assert row.foreground(RESIDUAL).color() == LEVEL_COLOURS["bad"]
    row = win.constraints.row(cid)
    win.constraints.setCurrentItem(row)
    win.constraints.setFocus()
    QTest.keyClick(win.constraints.viewport(), Qt.Key_Space)  # untick
    for _ in range(3):
        QTest.qWait(1)
    assert not win.posing.cset[cid].enabled
    assert win.constraints.row(cid).data(RESIDUAL, Qt.UserRole) == "off"


def test_a_direction_on_the_hand_is_refused_when_made(win):
    QTest.keyClick(win.photo, Qt.Key_O)  # Direction
    a = _screen(win, "left_wrist")
    _drag(win, a, a + QPoint(40, 10))
    assert len(win.posing.cset) == 0
    msg = win.statusBar().currentMessage()
    assert "left hand cannot turn on its own" in msg and "elbow" in msg
    a = _screen(win, "left_elbow")  # the forearm can: accepted, named in words
    _drag(win, a, a + QPoint(40, 10))
    assert [win.constraints.topLevelItem(0).text(0)] == ["left forearm direction"]
