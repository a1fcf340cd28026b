"""The window's Photos list on a large store (app/window/photo_list.py): a virtual list
(one model, no item per photo), opening the session asks the file system about the
photos on screen only, the background check then asks about every other photo once and
says how many are missing, and the rows follow the session's changes (a person's
keys, Skip, Remove) on a 20,000-photo store, through the window's actions."""

from __future__ import annotations

import os
import shutil
from collections import Counter
from pathlib import Path

import pytest

pytest.importorskip("pytestqt")
from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication, QListWidget, QTableWidget  # noqa: E402

from app.window import photo_list  # noqa: E402
from app.window.main_window import MainWindow  # noqa: E402
from core.annotate.posing import default_camera  # noqa: E402
from core.annotate.session import image_size  # noqa: E402
from core.annotate.store import SessionStore  # noqa: E402
from core.resources import resource_path  # noqa: E402
from core.solve.constraints import ConstraintSet  # noqa: E402

N = 20_000
MISSING = (1, 5, 15_000)  # rows whose photo file is gone
SKIPPED = 2


@pytest.fixture(scope="module")
def big_store(tmp_path_factory, ch):
    """A store of N photos (hard links of the sample photo), photos MISSING without a
    file, photo SKIPPED skipped."""
    folder = tmp_path_factory.mktemp("big")
    photos = folder / "photos"
    photos.mkdir()
    src = photos / "source.jpg"
    shutil.copy(resource_path("photos/mannequin_kick.jpg"), src)
    cs = ConstraintSet(ch, cameras={"photo": default_camera(ch, *image_size(src))})
    item = {"status": "todo", "note": "", "pose": None, "constraints": cs.to_dict()}
    for i in range(N):
        if i not in MISSING:
            os.link(src, photos / f"p{i:05d}.jpg")
    path = folder / "big.ptsession"
    with SessionStore.create(path) as st:
        st.insert_raw(
            dict(item, image=f"photos/p{i:05d}.jpg", status="skipped" if i == SKIPPED else "todo")
            for i in range(N)
        )
    return path, photos


class ModelCalls:
    """Qt's calls into the Photos list's model (``rowCount`` and ``data``)."""

    def __init__(self, monkeypatch) -> None:
        self.calls = 0
        cls = photo_list.PhotoListModel
        for name in ("rowCount", "data"):
            real = getattr(cls, name)

            def counted(model, *a, _real=real, **kw):
                self.calls += 1
                return _real(model, *a, **kw)

            monkeypatch.setattr(cls, name, counted)


class PhotoStats:
    """Every ``os.stat`` / ``os.lstat`` of a file in ``folder`` (``os.path.isfile``,
    ``exists``, ``Path.is_file``, ``realpath`` all go through them): its photo number."""

    def __init__(self, monkeypatch, folder: Path) -> None:
        self.calls: list[int] = []
        prefix = str(folder) + os.sep
        for name in ("stat", "lstat"):
            real = getattr(os, name)

            def counted(p, *a, _real=real, **kw):
                if isinstance(p, (str, os.PathLike)):
                    s = os.fspath(p)
                    if s.startswith(prefix) and os.path.basename(s).startswith("p"):
                        self.calls.append(int(os.path.basename(s)[1:6]))
                return _real(p, *a, **kw)

            monkeypatch.setattr(os, name, counted)

    @property
    def photos(self) -> set[int]:
        return set(self.calls)


def _open(qtbot, ch, prior, dialogs, path) -> MainWindow:
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 860)
    w.show()
    qtbot.waitExposed(w)
    dialogs.answer("open_file", str(path))
    w.actions["open_session"].trigger()
    QApplication.processEvents()  # the list laid out (Qt does it once idle) and drawn
    w.photos.viewport().repaint()
    return w


def _row(w: MainWindow, i: int):
    return w.photos.model().index(i)


def test_a_large_store_opens_asking_only_about_the_photos_on_screen(
    big_store, qtbot, ch, prior, dialogs, monkeypatch
):
    path, photos = big_store
    monkeypatch.setattr(photo_list, "CHECK_DELAY_MS", 3_600_000)  # no background check
    stats = PhotoStats(monkeypatch, photos)
    asked = ModelCalls(monkeypatch)
    w = _open(qtbot, ch, prior, dialogs, path)
    view, model = w.photos, w.photos.model()
    # one model over the session, no list item per photo
    assert isinstance(model, photo_list.PhotoListModel)
    assert not isinstance(view, (QListWidget, QTableWidget))
    assert model.rowCount() == N == len(w.session.items)
    assert w.index == 0 and view.currentIndex().row() == 0
    shown = view.viewport().height() // view.rowHeight(0) + 1
    assert 10 < shown < 200
    # Qt asked the model about the rows on screen, not about every row (a QListView
    # lays out all of them: two calls a row), and the files of those rows were asked
    # about, no others
    assert asked.calls < 40 * shown
    assert set(range(shown - 5)) <= stats.photos <= set(range(shown + 1))
    assert len(stats.calls) < 3 * shown + 10
    assert _row(w, 0).data() == "p00000.jpg"
    assert _row(w, 1).data() == "p00001.jpg (missing)"
    assert _row(w, 1).data(Qt.UserRole) == "missing"
    assert _row(w, SKIPPED).data() == "– p00002.jpg"
    assert _row(w, SKIPPED).data(Qt.UserRole) == "skipped"

    # End in the list (a person's key) opens the last photo; its rows asked when shown
    view.setFocus()
    QTest.keyClick(view, Qt.Key_End)
    QApplication.processEvents()
    view.viewport().repaint()
    assert w.index == N - 1 and view.currentIndex().row() == N - 1
    assert N - 1 in stats.photos and not any(1000 < p < N - 1000 for p in stats.photos)
    assert asked.calls < 100 * shown
    assert len(stats.photos) < 2 * shown + 10

    # Skip marks its row; Remove takes it out, the rows after it are renumbered
    w.actions["skip"].trigger()
    assert _row(w, N - 1).data() == "– p19999.jpg"
    QTest.keyClick(view, Qt.Key_Up)
    assert w.index == N - 2
    dialogs.answer("question", "yes", title="Remove photo")
    w.actions["remove_photo"].trigger()
    assert model.rowCount() == N - 1 == len(w.session.items)
    assert w.index == N - 2 and view.currentIndex().row() == N - 2
    assert _row(w, N - 2).data() == "– p19999.jpg"
    assert len(stats.photos) < 2 * shown + 10
    w.session.mark_saved()  # nothing to ask at the end
    w.stop_processes()


def test_the_background_check_asks_about_each_photo_once_and_counts_the_missing(
    big_store, qtbot, ch, prior, dialogs, monkeypatch
):
    path, photos = big_store
    stats = PhotoStats(monkeypatch, photos)
    w = _open(qtbot, ch, prior, dialogs, path)
    bar = w.statusBar()
    qtbot.waitUntil(lambda: "photo(s) missing" in bar.currentMessage(), timeout=120_000)
    assert f"{len(MISSING)} of {N:,} photo(s) missing" in bar.currentMessage()
    assert stats.photos == set(range(N))  # every photo's file, once the window was idle
    asked = Counter(stats.calls)
    asked.pop(0)  # the open photo's: also read to be shown
    # once each (a missing one: stat, then lstat to tell "missing" from "not a file")
    assert max(asked[i] for i in range(1, N) if i not in MISSING) == 1
    assert max(asked[i] for i in MISSING) == 2
    # the rows far down come from what the check found
    view = w.photos
    view.scrollTo(_row(w, 15_000))
    QApplication.processEvents()
    view.viewport().repaint()
    assert _row(w, 15_000).data() == "p15000.jpg (missing)"
    assert Counter(stats.calls)[15_000] == 2
    w.session.mark_saved()
    w.stop_processes()
