"""Before any photo is open the photo view shows no figure, only how to open a photo;
nothing on the empty canvas can be grabbed (offscreen Qt). A photo whose image is
missing still shows its pose and clicks (the user's work stays in view)."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest  # noqa: E402

pytest.importorskip("pytestqt")


@pytest.fixture
def window(qtbot, ch, prior, monkeypatch):
    from PySide6.QtWidgets import QMessageBox

    from app.window.main_window import MainWindow

    monkeypatch.setattr(QMessageBox, "question", lambda *a, **k: QMessageBox.Discard)
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1200, 800)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.session.path = None
    w.stop_processes()


def _figure_pixels(view) -> int:
    """Coloured pixels in the photo view's viewport: the overlay's red and blue bones and
    handles (the canvas and the invitation are grey)."""
    img = view.viewport().grab().toImage()
    n = 0
    for v in range(0, img.height(), 2):
        for u in range(0, img.width(), 2):
            r, g, b, _ = img.pixelColor(u, v).getRgb()
            n += max(r, g, b) - min(r, g, b) > 60
    return n


def test_no_figure_on_the_empty_canvas_until_a_photo_is_open(qtbot, window):
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest

    view, p = window.photo, window.posing
    view.viewport().repaint()
    assert view.overlay_paints == 0  # the skeleton, handles and clicks were never drawn
    assert _figure_pixels(view) == 0
    assert not view.photo_open
    # where the standing figure's head would be, a press grabs nothing
    head = view.mapFromScene(QPointF(*p.landmark_pixels()["head"]))
    QTest.mousePress(view.viewport(), Qt.LeftButton, Qt.NoModifier, head)
    QTest.mouseMove(view.viewport(), head + type(head)(30, 20))
    QTest.mouseRelease(view.viewport(), Qt.LeftButton, Qt.NoModifier, head + type(head)(30, 20))
    assert p.dragging is None and len(p.cset) == 0
    from app.window.photo_view import NO_PHOTO

    assert window.statusBar().currentMessage() == NO_PHOTO
    # the camera view (V) draws no figure on it either
    view.setFocus()
    QTest.keyClick(view, Qt.Key_V)
    assert window.posing_tools.actions["camera_view"].isChecked()
    assert not window.posing_tools.camera_view.item.isVisible()

    window.sessions.open_sample()  # a photo: its figure is drawn, the camera view shows
    view.viewport().repaint()
    assert view.photo_open and view.overlay_paints > 0 and _figure_pixels(view) > 50
    overlay = window.posing_tools.camera_view
    if not overlay.failed:
        assert overlay.item.isVisible()


def test_a_photo_whose_image_is_missing_keeps_its_pose_in_view(qtbot, window, tmp_path, dialogs):
    """A saved session's photo moved away: reopened, a blank canvas with its figure and
    clicks drawn on it (the user's work in view, File > Locate photo finds the image)."""
    import shutil

    from core.annotate.posing import Posing
    from core.annotate.session import Session
    from core.resources import resource_path

    photo = tmp_path / "kick.jpg"
    shutil.copy(resource_path("photos/mannequin_kick.jpg"), photo)
    s = Session.new(window.character)
    s.add_images([photo])
    p = Posing(window.character, window.prior, s.constraint_set(0, window.character))
    p.set_point2d("head", p.landmark_pixels()["head"] + [5.0, -4.0])
    s.update_item(0, constraints=p.cset.to_dict(), pose=list(p.x), status="posed")
    s.save(tmp_path / "s.json")
    photo.unlink()
    dialogs.answer("open_file", str(tmp_path / "s.json"))
    window.actions["open_session"].trigger()
    assert "missing" in window.photos.model().index(0).data()
    view = window.photo
    view.viewport().repaint()
    assert view.photo_open and view.overlay_paints > 0 and _figure_pixels(view) > 50
