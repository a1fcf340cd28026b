"""The window's Proportions menu, headless: a preset per photo, Fit proportions, a fit
on demand, the session's default figure; the views draw the photo's figure."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.proportions import Proportions, sample_proportions, scaled_character  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.prior.sample import sample_poses  # noqa: E402


def _photo(tmp_path, name="toy.png"):
    p = tmp_path / name
    cv2.imwrite(str(p), np.full((1280, 960, 3), 190, np.uint8))
    return p


@pytest.fixture
def win(qtbot, ch, prior, tmp_path):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    w.sessions.open_photos([str(_photo(tmp_path))])
    yield w
    w.searches.wait()


def _menu_action(win, menu_title: str, text: str):
    """The action a person clicks: found by the menu's title and its label."""
    for top in win.menuBar().actions():
        if top.menu() is not None and top.text().replace("&", "") == menu_title:
            stack = [top.menu()]
            while stack:
                m = stack.pop()
                for a in m.actions():
                    if a.menu() is not None:
                        stack.append(a.menu())
                    elif a.text().startswith(text):
                        return a
    raise AssertionError(f"no action {text!r} in menu {menu_title!r}")


def _figurine_clicks(posing, ch, prior):
    """The 14 clicks of a chibi figurine standing where the default camera looks."""
    rng = np.random.default_rng(4)
    truth = sample_proportions(Proportions.from_preset("chibi"), rng)
    fig = scaled_character(ch, truth)
    x = sample_poses(prior, ch, 1, random_state=11).X[0].copy()
    x[:3] = posing.x[:3]
    x[1] = fig.rest_height()
    pts = K.compile_points(fig, list(PHOTO_JOINTS))
    return dict(
        zip(PHOTO_JOINTS, posing.camera.project(K.point_positions(fig, x, pts)), strict=True)
    )


def test_preset_menu_changes_the_photos_figure_and_the_views_draw_it(qtbot, win, ch, prior):
    assert win.posing.proportions.preset == "adult"
    assert _menu_action(win, "Proportions", "Adult").isChecked()
    _menu_action(win, "Proportions", "Figurine").trigger()
    p = win.posing
    assert p.proportions.preset == "chibi" and p.proportions.fit
    assert _menu_action(win, "Proportions", "Figurine").isChecked()
    assert win.actions["fit_proportions"].isChecked()
    assert p.character is scaled_character(ch, p.proportions)
    # the 3D view renders the figure, not the standard character
    win.view3d.render_image()
    if win.view3d._renderer is not None:
        assert win.view3d._renderer.ch is p.character
    # clicks of a figurine, dragged in by mouse like a user
    for name, uv in _figurine_clicks(p, ch, prior).items():
        p.set_point2d(name, uv)
    fitted = p.proportions
    assert fitted.key() != Proportions.from_preset("chibi").key()
    start = p.landmark_pixels()["left_wrist"]
    vp = win.photo.viewport()
    a = win.photo.mapFromScene(QPointF(*start))
    b = a + QPoint(12, -20)
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, 6):
        QTest.mouseMove(vp, a + (b - a) * k / 5)
        assert win.posing.proportions.key() == fitted.key()  # fixed while dragging
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)
    assert win.posing.proportions.key() != fitted.key()  # refitted on release
    win.view3d.render_image()
    if win.view3d._renderer is not None:
        assert win.view3d._renderer.ch is win.posing.character
    # the session keeps the figure with the photo
    win.sessions.store_current()
    assert win.session.item_proportions(0).key() == win.posing.proportions.key()


def test_fit_toggle_and_fit_now_are_undoable(qtbot, win, ch, prior):
    p = win.posing
    _menu_action(win, "Proportions", "Child").trigger()
    assert p.proportions.preset == "child" and p.proportions.fit
    win.actions["fit_proportions"].trigger()  # Qt passes checked=False: off
    assert not p.proportions.fit and not win.actions["fit_proportions"].isChecked()
    for name, uv in _figurine_clicks(p, ch, prior).items():
        p.set_point2d(name, uv)
    preset = Proportions.from_preset("child", fit=False)
    assert p.proportions == preset
    win.actions["fit_proportions_now"].trigger()
    assert p.proportions.key() != preset.key() and not p.proportions.fit
    win.actions["undo"].trigger()
    assert win.posing.proportions == preset
    win.actions["fit_proportions"].trigger()  # on again: solved with the pose
    assert win.posing.proportions.fit and win.posing.proportions.key() != preset.key()


def test_new_photos_get_the_sessions_default_figure(qtbot, win, tmp_path):
    _menu_action(win, "Proportions", "Heroic").trigger()  # this photo only
    _menu_action(win, "Proportions", "Figurine").trigger()  # the first match: this photo
    default = [a for a in win.proportions_menu.default_actions.values() if a.text() == "Heroic"][0]
    default.trigger()
    assert win.session.proportions == Proportions.from_preset("heroic")
    win.sessions.open_photos([str(_photo(tmp_path, "second.png"))])
    assert win.index == 1 and win.posing.proportions.preset == "heroic"
    win.sessions.select_photo(0)
    assert win.posing.proportions.preset == "chibi"
