"""The Photos list of the window: a virtual list over the session's photos.

:class:`PhotoListModel` is a Qt model whose rows are the session's photos, read from
their summaries (a store-backed session reads no constraint set to list its photos) when
a row is shown, never all at once. It follows the session's ``changed`` signal: a photo
added, removed or updated is one row inserted, removed or redrawn, whatever the
session's size.

The view is a one-column ``QTableView`` without headers or grid (it looks like a
list): its rows all have one fixed height, so it places them without visiting them. A
``QListView`` lays out every row, uniform item sizes or not, and again after every
row inserted or removed: shown offscreen over one 100,000-row model, the list view
made 200,218 calls into it and took 0.85 to 1.2 s, the table 26 calls and 0.01 s
(load 8).

Whether a photo's file is there is checked when its row is first shown, and remembered
(:class:`FileCheck`); the open photo's is checked again each time it is opened. After
a session is shown, the rest are checked in the background, in slices of
:data:`CHECK_SLICE_MS` while the window is idle, and the window is told how many are
missing (:attr:`PhotoList.files_checked`). With the MediaPipe import gone from the
window's start, the first paint of a 100,000-photo store took 12.5 s instead of 20.3 s
(``posetrace bench window-open``, docs/sessions.md).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

from PySide6.QtCore import QAbstractListModel, QModelIndex, QObject, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QIcon
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QStyle, QTableView

from core.util.events import switch_model

#: The background check of the photos' files works this long at a time (ms), then
#: lets the window handle its events.
CHECK_SLICE_MS = 8
#: It starts this long after a session is shown (ms): the first paint and the open
#: photo come first.
CHECK_DELAY_MS = 300
#: A missing photo's row colour.
MISSING_COLOR = QColor(200, 60, 30)
#: What a row's status adds before its name.
STATUS_MARKS = {"posed": "✓ ", "skipped": "– "}


class FileCheck:
    """Whether photo files are there, each file asked once and remembered (a path's
    state: ``""`` there, ``"missing"``, or ``"not a file"``, e.g. a folder or a FIFO)."""

    def __init__(self) -> None:
        self.states: dict[str, str] = {}

    def state(self, path: str) -> str:
        s = self.states.get(path)
        if s is None:
            s = self.states[path] = _file_state(path)
        return s

    def forget(self, path: str) -> None:
        """Ask again next time (the file may have come back or gone)."""
        self.states.pop(path, None)


def _file_state(path: str) -> str:
    try:
        if os.path.isfile(path):
            return ""
        return "not a file" if os.path.lexists(path) else "missing"
    except (OSError, ValueError):  # e.g. a name too long for this file system
        return "missing"


class PhotoListModel(QAbstractListModel):
    """One row per photo of :attr:`session` (``Qt.UserRole``: ``"missing"`` or the
    photo's status)."""

    def __init__(self, warn_icon: Callable[[], QIcon], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.session: Any = None
        self.files = FileCheck()
        self._rows = 0  # the rows the view was told about (changes go through begin/end)
        self._warn_icon = warn_icon

    # --- what the view asks ----------------------------------------------------------
    def rowCount(self, parent: QModelIndex = QModelIndex()) -> int:  # noqa: B008, N802
        return 0 if parent.isValid() else self._rows

    def data(self, index: QModelIndex, role: int = Qt.DisplayRole) -> Any:
        i = index.row()
        s = self.session
        if s is None or not 0 <= i < min(self._rows, len(s.items)):
            return None
        if role not in (Qt.DisplayRole, Qt.DecorationRole, Qt.ForegroundRole,
                        Qt.ToolTipRole, Qt.UserRole):  # fmt: skip
            return None
        sm = s.items.summary(i)  # a store's row: no constraint set read
        path = s.image_path(i)
        what = self.files.state(path)
        if role == Qt.UserRole:
            return "missing" if what else sm.status
        if role == Qt.DecorationRole:
            return self._warn_icon() if what else None
        if role == Qt.ForegroundRole:
            return MISSING_COLOR if what else None
        if role == Qt.ToolTipRole:
            if what:
                return (
                    f"{what}: {path}\nits clicks and pose are kept ({sm.status}); "
                    "File > Locate photo… points the session at its new place"
                )
            return f"{path}\n{sm.status}"
        name = os.path.basename(sm.image.replace("\\", "/"))
        return f"{name} ({what})" if what else f"{STATUS_MARKS.get(sm.status, '')}{name}"

    # --- the session's changes -------------------------------------------------------
    def set_session(self, session) -> None:
        """Show ``session`` (every file asked afresh)."""
        self.beginResetModel()
        self.session = session
        self.files = FileCheck()
        self._rows = len(session.items)
        self.endResetModel()

    def session_changed(self, kind: str, index: Any) -> None:
        """The session's ``changed(kind, index)``, on this model's rows."""
        n = len(self.session.items)
        if kind == "added" and isinstance(index, int) and n == self._rows + 1:
            self.beginInsertRows(QModelIndex(), index, index)
            self._rows = n
            self.endInsertRows()
        elif kind == "removed" and isinstance(index, int) and n == self._rows - 1:
            self.beginRemoveRows(QModelIndex(), index, index)
            self._rows = n
            self.endRemoveRows()
        elif kind == "updated" and isinstance(index, int) and 0 <= index < n == self._rows:
            self.dataChanged.emit(self.index(index), self.index(index))
        elif n != self._rows:  # a change the rows cannot follow one by one
            self.set_session(self.session)
        elif kind in ("moved", "saved") and n:  # rows in new places, paths rewritten
            self.dataChanged.emit(self.index(0), self.index(n - 1))

    def recheck(self, i: int) -> None:
        """Row ``i`` drawn again, its file asked again."""
        if 0 <= i < self._rows:
            self.files.forget(self.session.image_path(i))
            self.dataChanged.emit(self.index(i), self.index(i))


class ListTable(QTableView):
    """A table whose Home and End go to the first and last row, as a list's do (a
    table's go to the first and last column)."""

    def moveCursor(self, action, modifiers):  # noqa: N802 - Qt's name
        if action in (QAbstractItemView.MoveHome, QAbstractItemView.MoveEnd):
            modifiers |= Qt.ControlModifier
        return super().moveCursor(action, modifiers)


def list_view() -> QTableView:
    """A one-column table that looks and behaves as a list (the module docstring says
    why not a ``QListView``): one row current and selected, rows of one fixed height,
    names cut with an ellipsis."""
    view = ListTable()
    view.horizontalHeader().hide()
    view.horizontalHeader().setStretchLastSection(True)
    rows = view.verticalHeader()
    rows.hide()
    rows.setSectionResizeMode(QHeaderView.Fixed)  # no row measured
    icon = view.style().pixelMetric(QStyle.PixelMetric.PM_SmallIconSize)
    rows.setDefaultSectionSize(max(view.fontMetrics().height(), icon) + 4)
    view.setShowGrid(False)
    view.setWordWrap(False)
    view.setTextElideMode(Qt.ElideRight)
    view.setSelectionBehavior(QAbstractItemView.SelectRows)
    view.setSelectionMode(QAbstractItemView.SingleSelection)
    view.setEditTriggers(QAbstractItemView.NoEditTriggers)
    view.setTabKeyNavigation(False)  # Tab leaves the list, as it leaves other lists
    view.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
    return view


class PhotoList(QObject):
    """The window's Photos list: :attr:`view` (:func:`list_view`) showing a
    :class:`PhotoListModel`. ``row_chosen(row)``: a person moved the list's current row
    (a click, the arrow keys); ``files_checked(missing, photos)``: the background check
    of a session's files is done."""

    row_chosen = Signal(int)
    files_checked = Signal(int, int)

    def __init__(self) -> None:
        view = list_view()
        super().__init__(view)
        self.view = view
        self._warn: QIcon | None = None
        self.model = PhotoListModel(self._warn_icon, self)
        view.setModel(self.model)
        view.selectionModel().currentRowChanged.connect(self._current_changed)
        self._quiet = 0
        self._sweep = QTimer(self)
        self._sweep.setSingleShot(True)
        self._sweep.timeout.connect(self._check_some)
        self._next = 0  # the background check's next row
        self._missing = 0

    def _warn_icon(self) -> QIcon:
        if self._warn is None:
            self._warn = self.view.style().standardIcon(QStyle.StandardPixmap.SP_MessageBoxWarning)
        return self._warn

    @contextmanager
    def _quietly(self):
        """The current row moved by the program (or by a row's removal), not by a
        person: not a choice of photo."""
        self._quiet += 1
        try:
            yield
        finally:
            self._quiet -= 1

    def _current_changed(self, current: QModelIndex, previous: QModelIndex) -> None:
        if not self._quiet and current.isValid():
            self.row_chosen.emit(current.row())

    # --- what the window asks --------------------------------------------------------
    def refresh(self, session, current: int | None) -> None:
        """Show ``session`` (its changes followed from now on) with photo ``current``
        the list's current row (its file asked again: it is the photo being opened)."""
        with self._quietly():
            if session is not self.model.session or len(session.items) != self.model.rowCount():
                switch_model(self.model.session, session, self._session_changed)
                self.model.set_session(session)
                self._start_check()
            if current is not None:
                self.set_current(current)

    def set_current(self, i: int) -> None:
        """Make row ``i``, the photo being opened, the list's current row (shown; not
        a choice of photo); its file is asked about again."""
        with self._quietly():
            self.model.recheck(i)
            self.view.setCurrentIndex(self.model.index(i))

    def current_row(self) -> int:
        return self.view.currentIndex().row()

    def row_at(self, pos) -> int | None:
        """The row under ``pos`` (the view's viewport coordinates), if any."""
        ix = self.view.indexAt(pos)
        return ix.row() if ix.isValid() else None

    def text(self, i: int) -> str:
        return self.model.data(self.model.index(i), Qt.DisplayRole) or ""

    def _session_changed(self, kind: str, index: Any) -> None:
        with self._quietly():
            rows = self.model.rowCount()
            self.model.session_changed(kind, index)
            if self.model.rowCount() != rows:  # rows renumbered: count the missing again
                self._start_check()

    # --- the background check of the files -------------------------------------------
    def _start_check(self) -> None:
        self._next, self._missing = 0, 0
        self._sweep.start(CHECK_DELAY_MS)

    def _check_some(self) -> None:
        s = self.model.session
        n = len(s.items)
        end = time.perf_counter() + CHECK_SLICE_MS / 1e3
        state = self.model.files.state
        while self._next < n:
            if state(s.image_path(self._next)):
                self._missing += 1
            self._next += 1
            if not self._next % 64 and time.perf_counter() > end:
                self._sweep.start(0)
                return
        self.files_checked.emit(self._missing, n)
