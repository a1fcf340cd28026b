"""The newcomer's path, through the UI only: start posetrace (the window its entry
function builds), File > Open photos with two real photos, drag 14 joints to where
the photos' labels put them, Tab, undo and redo with the keys the menu shows, Solve
all, Save session, Quit; start again, Open session, Export all, Export BVH; the files
exist and read back (posetrace's BVH reader and bvhio).

Needs ``../shared/data/photos`` (real photos with labelled joints); skips without.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.resources import data_dir  # noqa: E402

PHOTOS = data_dir("photos")
#: a man standing by a truck, a man seated on a dark stage (MPII labels: head_top,
#: upper_neck, thorax, pelvis and the limbs)
CHOSEN = ("mpii/060754485.jpg", "mpii/052475643.jpg")


def landmark_targets(person: dict) -> dict[str, np.ndarray]:
    """The 14 joints a person clicks, where an MPII-style annotation puts them: its
    limb joints by name; posetrace's neck (mid-neck) at the upper neck; the head (the
    middle of the skull) halfway from the upper neck to the head top."""
    J = {k: np.asarray(v[:2], float) for k, v in person["joints"].items()}
    out = {n: J[n] for n in PHOTO_JOINTS if n in J}
    out["neck"] = J["upper_neck"]
    out["head"] = 0.5 * (J["upper_neck"] + J["head_top"])
    assert set(out) == set(PHOTO_JOINTS)
    return out


def people() -> dict[str, dict]:
    if not (PHOTOS / "annotations.json").is_file():
        pytest.skip(f"real photos with labels not found at {PHOTOS}")
    rows = json.loads((PHOTOS / "annotations.json").read_text())
    return {r["image"]: r for r in rows if r["image"] in CHOSEN and r["person"] == 0}


def start_posetrace(qtbot):
    """The window as ``posetrace`` (no command) builds it."""
    from app.main import build_window
    from core.cli.main import build_parser

    win = build_window(build_parser().parse_args([]))
    qtbot.addWidget(win)
    win.resize(1600, 1000)
    qtbot.waitExposed(win)
    win.activateWindow()
    return win


def press_keys(qtbot, win, action_name: str) -> None:
    """The key the menu shows for an action, pressed on the photo (the window active,
    as under a person's hands); the action must have fired."""
    action = win.actions[action_name]
    seq = action.shortcut()
    assert not seq.isEmpty(), f"{action_name} has no key"
    win.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=5000)
    win.photo.setFocus()
    with qtbot.waitSignal(action.triggered, timeout=5000):
        QTest.keySequence(win.photo, seq)
    QApplication.processEvents()


def drag_joint(win, name: str, target) -> None:
    """Press on the body point where it is drawn and drag it to ``target`` (photo
    pixels), in mouse moves."""
    vp = win.photo.viewport()
    a = win.photo.mapFromScene(QPointF(*win.posing.landmark_pixels()[name]))
    b = win.photo.mapFromScene(QPointF(*target))
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    assert win.posing.dragging is not None, f"pressing {name} grabbed nothing"
    for k in range(1, 13):
        QTest.mouseMove(vp, a + (b - a) * (k / 12))
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)
    c = win.posing.cset[win.posing.constraint_on(name)]
    assert np.linalg.norm(np.asarray(c.target) - target) < 2.0  # one screen pixel or two


def click_row(widget, row: int) -> None:
    rect = widget.visualRect(widget.model().index(row))
    QTest.mouseClick(widget.viewport(), Qt.LeftButton, Qt.NoModifier, rect.center())


def test_a_newcomer_poses_two_real_photos_and_exports_them(qtbot, tmp_path, dialogs):
    import bvhio

    from core.annotate.session import Session
    from core.mocap.bvh import read_bvh

    labelled = people()
    photos = [PHOTOS / name for name in CHOSEN]
    win = start_posetrace(qtbot)
    # File > Open photos…, two real photos
    dialogs.answer("open_files", [str(p) for p in photos])
    win.actions["open"].trigger()
    assert [Path(it.image).name for it in win.session.items] == [p.name for p in photos]
    for row, name in enumerate(CHOSEN):
        if row:
            click_row(win.photos, row)
        assert win.index == row
        targets = landmark_targets(labelled[name])
        for joint in PHOTO_JOINTS:
            drag_joint(win, joint, targets[joint])
        assert len(win.posing.clicks()) == 14
        px = win.posing.landmark_pixels()
        err = np.median([np.linalg.norm(px[j] - targets[j]) for j in PHOTO_JOINTS])
        assert err < 8.0, f"{name}: the figure is {err:.1f} px from the clicks (median)"
    # Tab: the next alternative once the background search has found them
    qtbot.waitUntil(lambda: len(win.posing.hypotheses) >= 1, timeout=60_000)
    before = win.posing.x.copy()
    i = win.posing.hypothesis_index
    win.photo.setFocus()
    QTest.keyClick(win.photo, Qt.Key_Tab)
    if len(win.posing.hypotheses) > 1:
        assert win.posing.hypothesis_index == (i + 1) % len(win.posing.hypotheses)
        after = win.posing.x.copy()
        assert not np.allclose(after, before)
        press_keys(qtbot, win, "undo")  # the keys the Edit menu shows
        assert np.allclose(win.posing.x, before)
        press_keys(qtbot, win, "redo")
        assert np.allclose(win.posing.x, after)
    else:  # one pose only: undo and redo the last drag instead
        press_keys(qtbot, win, "undo")
        assert not np.allclose(win.posing.x, before)
        press_keys(qtbot, win, "redo")
        assert np.allclose(win.posing.x, before, atol=1e-9)
    assert "redone" in win.statusBar().currentMessage()
    # Pose > Solve all photos
    win.actions["solve_all"].trigger()
    qtbot.waitUntil(lambda: not win.searches.batch_running(), timeout=120_000)
    assert [it.status for it in win.session.items] == ["posed", "posed"]
    # File > Save session (Ctrl+S), then quit
    session = tmp_path / "newcomer.json"
    dialogs.answer("save_file", str(session))
    press_keys(qtbot, win, "save")
    assert session.is_file() and not win.session.dirty
    win.searches.wait()
    win.actions["quit"].trigger()
    assert not win.isVisible()
    # start again, File > Open session…
    win2 = start_posetrace(qtbot)
    dialogs.answer("open_file", str(session))
    win2.actions["open_session"].trigger()
    assert len(win2.session.items) == 2
    assert all(len(win2.session.constraint_set(i).enabled()) == 14 for i in (0, 1))
    # File > Export all posed photos…, File > Export BVH…
    out = tmp_path / "bvh"
    out.mkdir()
    dialogs.answer("open_folder", str(out))
    win2.actions["export_all"].trigger()
    one = tmp_path / "this_pose.bvh"
    dialogs.answer("save_file", str(one))
    press_keys(qtbot, win2, "export")
    files = sorted(out.glob("*.bvh")) + [one]
    assert [f.name for f in files[:2]] == sorted(Path(n).stem + ".bvh" for n in CHOSEN)
    for f in files:
        m = read_bvh(f)
        assert m.num_frames == 1 and np.all(np.isfinite(m.frames))
        root = bvhio.readAsHierarchy(str(f))
        names = [j.Name for j, _, _ in root.layout()]
        assert names == m.skeleton.names
    # the session file says the same
    s = Session.load(session)
    assert [it.status for it in s.items] == ["posed", "posed"]
    win2.searches.wait()
