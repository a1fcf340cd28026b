"""The window on small screens: it opens within the screen, the photo and the 3D view
get the room (the docks give way, the solver's names never overlap: its dock
scrolls), and posetrace restores its size and docks as they were left (QSettings, in
a temporary folder here: tests/conftest.py)."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import json  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QSettings, QSize  # noqa: E402
from PySide6.QtGui import QFontMetrics  # noqa: E402
from PySide6.QtWidgets import QApplication, QScrollArea  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.geometry.camera import PinholeCamera  # noqa: E402
from core.resources import resource_path  # noqa: E402

SAMPLE = resource_path("photos/mannequin_kick.jpg")


def _settle(qtbot, w) -> None:
    for _ in range(5):
        QApplication.processEvents()
    qtbot.wait(50)


def _sample_with_clicks(qtbot, w: MainWindow, dialogs) -> None:
    """File > Open the sample photo, its 14 joints clicked where they are."""
    w.actions["sample"].trigger()
    side = json.loads(SAMPLE.with_suffix(".json").read_text())
    x, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    ch = w.character
    for n in PHOTO_JOINTS:
        w.posing.set_point2d(n, cam.project(K.point_positions(ch, x, K.compile_points(ch, [n]))[0]))
    _settle(qtbot, w)


def test_the_window_opens_within_the_screen(qtbot, ch, prior):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    area = w.screen().availableGeometry()
    assert w.width() <= area.width() and w.height() <= area.height(), (w.size(), area)
    assert w.statusBar().mapToGlobal(w.statusBar().rect().bottomLeft()).y() <= area.bottom()
    w.stop_processes()


@pytest.mark.parametrize("size", [QSize(1366, 740), QSize(800, 500)])
def test_the_photo_and_the_3d_view_get_the_room(qtbot, ch, prior, dialogs, size):
    """At 1366x740 (a 1366x768 screen less its panel) and at 800x500: the photo and the
    3D view side by side with most of the width, the toolbar whole at 1366, and every
    name of the solver's residual chart with a row of its own (the dock scrolls)."""
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.show()
    w.resize(size)
    qtbot.waitExposed(w)
    _sample_with_clicks(qtbot, w, dialogs)
    assert w.size() == size
    photo, view = w.photo.width(), w.view3d.width()
    assert min(photo, view) >= 200, (photo, view)  # at 800 px the photo was 70 px wide
    assert w.photo.height() >= 0.8 * w.centralWidget().height()
    if size.width() >= 1366:
        assert photo + view >= 0.6 * size.width()
        assert min(photo, view) >= 400
        bar = w.toolbar
        for a in bar.actions():  # none pushed into the toolbar's overflow menu
            if not a.isSeparator():
                widget = bar.widgetForAction(a)
                assert widget is not None and widget.isVisible(), a.text()
                assert bar.rect().contains(widget.geometry()), a.text()
    panel = w.solver_panel
    rows = len(panel.shown)
    assert rows == len(PHOTO_JOINTS)
    box = panel.residual_plot.getPlotItem().getViewBox()
    row_px = box.height() / rows
    assert row_px >= QFontMetrics(panel.residual_plot.getAxis("left").style["tickFont"]).height()
    scroll = next(s for s in w.docks["solver"].findChildren(QScrollArea))
    assert scroll.viewport().height() >= panel.height() or scroll.verticalScrollBar().maximum() > 0
    w.searches.wait()
    w.stop_processes()


def test_posetrace_restores_its_size_and_docks(qtbot, tmp_path_factory, dialogs):
    """posetrace (its start, app.main.build_window) left at 760x620 with the Solver
    dock hidden by View > Solver, quit by File > Quit, starts again that way."""
    from app.main import build_window

    assert str(tmp_path_factory.getbasetemp()) in QSettings().fileName()  # never the user's
    w = build_window(None)
    qtbot.addWidget(w)
    qtbot.waitExposed(w)
    solver = w.docks["solver"]
    assert solver.isVisible()
    w.resize(760, 620)
    solver.toggleViewAction().trigger()  # View > Solver
    assert not solver.isVisible()
    _settle(qtbot, w)
    w.actions["quit"].trigger()
    assert not w.isVisible()

    w2 = build_window(None)
    qtbot.addWidget(w2)
    qtbot.waitExposed(w2)
    assert w2.size() == QSize(760, 620)
    assert not w2.docks["solver"].isVisible() and w2.docks["constraints"].isVisible()
    assert not w2.docks["solver"].toggleViewAction().isChecked()  # View > Solver
    w2.docks["solver"].toggleViewAction().trigger()
    assert w2.docks["solver"].isVisible()
    w2.stop_processes()


def _whole_photo_in_view(view) -> bool:
    shown = view.mapFromScene(view.sceneRect()).boundingRect()
    return view.viewport().rect().contains(shown.adjusted(1, 1, -1, -1))


def test_a_photo_opened_before_the_window_shows_is_fitted_to_the_view(qtbot, ch, prior):
    """``posetrace open PHOTO`` opens the photo before the window is shown: it was fitted
    to the view's size then and stayed at that zoom, its right part cut off behind a
    scroll bar (a newcomer drive under Xvfb). It follows the view's size until the user
    zooms; Ctrl+0 fits it again."""
    from PySide6.QtCore import QPoint, QPointF, Qt
    from PySide6.QtGui import QWheelEvent

    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.sessions.open_photos([str(SAMPLE)])  # as app.main.build_window: before show()
    w.resize(1200, 800)
    w.show()
    qtbot.waitExposed(w)
    _settle(qtbot, w)
    view = w.photo
    assert _whole_photo_in_view(view)
    w.resize(900, 700)  # still fitted as the view resizes
    _settle(qtbot, w)
    assert _whole_photo_in_view(view)
    # the user's zoom stays as it is when the window resizes
    centre = view.viewport().rect().center()
    wheel = QWheelEvent(
        QPointF(centre),
        QPointF(view.viewport().mapToGlobal(centre)),
        QPoint(0, 0),
        QPoint(0, 600),
        Qt.NoButton,
        Qt.NoModifier,
        Qt.NoScrollPhase,
        False,
    )
    view.wheelEvent(wheel)
    zoom = view.transform().m11()
    w.resize(1000, 760)
    _settle(qtbot, w)
    assert view.transform().m11() == pytest.approx(zoom)
    w.actions["fit"].trigger()
    _settle(qtbot, w)
    assert _whole_photo_in_view(view)
    w.stop_processes()
