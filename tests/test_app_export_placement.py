"""File > Export in the photo camera's place: Export BVH and Export all write the pose
standing on the floor over the origin by default, and where the photo's camera sees it
with the option checked; the choice is remembered by the next window. The files are
read back with posetrace's BVH reader."""

from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.mocap.bvh import bvh_end_site_positions, bvh_world_transforms, read_bvh  # noqa: E402


def _lowest_and_root(path) -> tuple[float, np.ndarray]:
    """The file's figure as read: its lowest point (joints and end sites) and its
    root's position, in metres (the window writes centimetres)."""
    m = read_bvh(path)
    P, R = bvh_world_transforms(m)
    _, E = bvh_end_site_positions(m, P, R)
    return float(min(P[0, :, 1].min(), E[0, :, 1].min())) / 100, P[0, 0] / 100


def _window(qtbot, ch, prior) -> MainWindow:
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1200, 800)
    w.show()
    qtbot.waitExposed(w)
    return w


def _drag(w: MainWindow, name: str, dy: float) -> None:
    uv = w.posing.landmark_pixels()[name]
    vp = w.photo.viewport()
    a = w.photo.mapFromScene(QPointF(*uv))
    b = w.photo.mapFromScene(QPointF(uv[0], uv[1] + dy))
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, 7):
        QTest.mouseMove(vp, a + (b - a) * k / 6)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)


def test_exports_stand_on_the_floor_or_keep_the_photo_cameras_place(
    qtbot, ch, prior, dialogs, tmp_path
):
    photo = tmp_path / "photo.png"
    cv2.imwrite(str(photo), np.full((960, 720, 3), 160, np.uint8))
    w = _window(qtbot, ch, prior)
    dialogs.answer("open_files", [str(photo)])
    w.actions["open"].trigger()
    for name in ("head", "pelvis", "left_ankle", "right_ankle"):  # the figure lifted
        _drag(w, name, -90.0)
    w.searches.wait(60_000)
    qtbot.waitUntil(lambda: w.session.items[0].status == "posed", timeout=10_000)
    camera_only = w.actions["export_camera"]
    assert camera_only.isCheckable() and not camera_only.isChecked()  # the floor by default

    dialogs.answer("save_file", str(tmp_path / "floor.bvh"))
    w.actions["export"].trigger()
    # the dialog offers the file beside the photo (it offered the working directory)
    (ask,) = [a for a in dialogs.asked if a.kind == "save_file"]
    assert ask.default == str(tmp_path / "photo.bvh")
    low, root = _lowest_and_root(tmp_path / "floor.bvh")
    assert abs(low) < 1e-4 and np.hypot(root[0], root[2]) < 1e-6
    assert "on the floor" in w.statusBar().currentMessage()

    camera_only.trigger()  # File > Export in the photo camera's place
    assert camera_only.isChecked() and "camera" in w.statusBar().currentMessage()
    dialogs.answer("save_file", str(tmp_path / "camera.bvh"))
    w.actions["export"].trigger()
    low, root = _lowest_and_root(tmp_path / "camera.bvh")
    np.testing.assert_allclose(root, w.posing.x[:3], atol=1e-5)  # where it was solved
    assert abs(low) > 0.05  # the lifted figure is not on the floor there
    dialogs.answer("open_folder", str(tmp_path / "all"))
    w.actions["export_all"].trigger()
    (written,) = sorted((tmp_path / "all").iterdir())
    _, root = _lowest_and_root(written)
    np.testing.assert_allclose(root, w.session.items[0].pose[:3], atol=1e-5)
    w.searches.wait()
    w.stop_processes()

    # remembered: the next window exports in the camera's place until unchecked
    w2 = _window(qtbot, ch, prior)
    assert w2.actions["export_camera"].isChecked()
    dialogs.answer("open_files", [str(photo)])
    w2.actions["open"].trigger()
    _drag(w2, "pelvis", -90.0)
    dialogs.answer("save_file", str(tmp_path / "again.bvh"))
    w2.actions["export"].trigger()
    _, root = _lowest_and_root(tmp_path / "again.bvh")
    np.testing.assert_allclose(root, w2.posing.x[:3], atol=1e-5)
    w2.actions["export_camera"].trigger()
    dialogs.answer("save_file", str(tmp_path / "floor_again.bvh"))
    w2.actions["export"].trigger()
    low, root = _lowest_and_root(tmp_path / "floor_again.bvh")
    assert abs(low) < 1e-4 and np.hypot(root[0], root[2]) < 1e-6
    w2.searches.wait()
    w2.stop_processes()
