"""Error paths that keep the good work: a mixed selection opens its good photos and
lists the others with the reason; a photo that moved is drawn as missing and found
again with File > Locate photo… (clicks and pose kept)."""

from __future__ import annotations

import json
import os
import shutil

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtGui import QColor  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.annotate.session import Session  # noqa: E402
from core.errors import SessionError  # noqa: E402
from core.resources import resource_path  # noqa: E402

SAMPLE = resource_path("photos/mannequin_kick.jpg")


@pytest.fixture
def win(qtbot, ch, prior):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.stop_processes()


def _photos(tmp_path, n=2):
    out = []
    for k in range(n):
        p = tmp_path / f"good{k}.jpg"
        cv2.imwrite(str(p), np.full((480, 640, 3), 60 + 40 * k, np.uint8))
        out.append(p)
    return out


def test_core_adds_the_readable_photos_and_lists_the_rest(tmp_path, ch):
    good = _photos(tmp_path)
    bad = tmp_path / "notes.jpg"
    bad.write_text("not a photo")
    s = Session.new(ch)
    with pytest.raises(SessionError, match="notes.jpg"):  # all or nothing by default
        s.add_images([good[0], bad])
    assert not s.items
    skipped = []
    assert s.add_images([good[0], bad, good[1]], skipped=skipped) == [0, 1]
    reasons = [(p.name, why.split(" (")[0]) for p, why in skipped]  # the header is checked first
    assert reasons == [("notes.jpg", "not an image posetrace reads")]


def test_a_mixed_selection_opens_the_good_photos_and_lists_the_others(tmp_path, win, dialogs):
    good = _photos(tmp_path)
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    dialogs.answer("open_files", [str(good[0]), str(bad), str(empty), str(good[1])])
    win.actions["open"].trigger()
    assert [os.path.basename(it.image) for it in win.session.items] == ["good0.jpg", "good1.jpg"]
    assert win.index == 0
    (msg,) = dialogs.messages()  # one dialog lists every skipped file with its reason
    assert "Opened 2 photo(s)" in msg and "broken.png: " in msg and "empty.jpg: " in msg
    assert "skipped 2 unreadable" in win.statusBar().currentMessage()


def test_a_folder_with_a_truncated_jpeg(tmp_path, win, dialogs):
    folder = tmp_path / "shoot"
    folder.mkdir()
    for p in _photos(tmp_path, 3):
        shutil.move(p, folder / p.name)
    data = SAMPLE.read_bytes()
    (folder / "cut.jpg").write_bytes(data[: len(data) // 2])  # the card was pulled out
    dialogs.answer("open_folder", str(folder))
    win.actions["open_folder"].trigger()
    assert sorted(os.path.basename(it.image) for it in win.session.items) == [
        "good0.jpg",
        "good1.jpg",
        "good2.jpg",
    ]
    (msg,) = dialogs.messages()
    assert "cut.jpg: " in msg


def test_a_moved_photo_is_drawn_missing_and_located_again(tmp_path, qtbot, ch, prior, dialogs):
    photo = tmp_path / "kick.jpg"
    shutil.copy(SAMPLE, photo)
    s = Session.new(ch)
    s.add_images([photo])
    from core.annotate.posing import Posing

    p = Posing(ch, prior, s.constraint_set(0, ch))
    for name in ("head", "left_wrist", "right_ankle", "left_knee", "pelvis"):
        p.set_point2d(name, p.landmark_pixels()[name] + [5.0, -4.0])
    s.update_item(0, constraints=p.cset.to_dict(), pose=list(p.x), status="posed")
    path = tmp_path / "s.json"
    s.save(path)
    moved = tmp_path / "elsewhere" / "kick.jpg"
    moved.parent.mkdir()
    shutil.move(photo, moved)

    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    dialogs.answer("open_file", str(path))
    w.actions["open_session"].trigger()
    row = w.photos.model().index(0)
    assert "missing" in row.data() and "✓" not in row.data()  # posed, but not ticked
    assert not row.data(Qt.DecorationRole).isNull() and "Locate photo" in row.data(Qt.ToolTipRole)
    assert QColor(row.data(Qt.ForegroundRole)).red() > 150
    # the files are counted in the background once the session is shown
    qtbot.waitUntil(lambda: "1 of 1 photo(s) missing" in w.statusBar().currentMessage())
    clicks = json.dumps(w.posing.cset.to_dict(), sort_keys=True)
    pose = w.posing.x.copy()

    wrong = tmp_path / "other.jpg"  # another size: the clicks would not fit it
    cv2.imwrite(str(wrong), np.zeros((100, 100, 3), np.uint8))
    dialogs.answer("open_file", str(wrong))
    w.actions["locate"].trigger()
    assert "100x100" in w.statusBar().currentMessage()
    assert "missing" in w.photos.model().index(0).data()

    dialogs.answer("open_file", str(moved))
    w.actions["locate"].trigger()
    assert w.session.resolve_image(0) == moved
    row = w.photos.model().index(0)
    assert row.data().startswith("✓ ") and "missing" not in row.data()
    assert row.data(Qt.DecorationRole) is None and row.data(Qt.ForegroundRole) is None
    assert json.dumps(w.posing.cset.to_dict(), sort_keys=True) == clicks
    assert np.array_equal(w.posing.x, pose)
    assert w.session.dirty
    dialogs.answer("question", "save", title="Unsaved")
    w.actions["quit"].trigger()
    assert not w.isVisible()
    assert Session.load(path, ch).resolve_image(0) == moved  # saved on the way out
    w.stop_processes()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_session_photo_that_is_a_fifo_does_not_hang_the_window(tmp_path, qtbot, ch, prior):
    photo = tmp_path / "kick.jpg"
    shutil.copy(SAMPLE, photo)
    s = Session.new(ch)
    s.add_images([photo])
    path = tmp_path / "s.json"
    s.save(path)
    photo.unlink()
    os.mkfifo(photo)  # a reader that opened it would wait for a writer forever
    w = MainWindow(ch, prior, Session.load(path, ch))
    qtbot.addWidget(w)
    assert w.index == 0 and "unreadable" in w.statusBar().currentMessage()
    assert w.photos.model().index(0).data(Qt.UserRole) == "missing"
    w.stop_processes()
