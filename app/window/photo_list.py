"""The Photos list of the window: one row per photo of the session, from the photos'
summaries (a store-backed session reads no constraint set to list its photos).

A list of more than :data:`LARGE_SESSION` photos that shows the same photos as before
updates only the rows whose image or status changed (their files were checked when
they were listed); a smaller one is rebuilt, every file checked, as it always was. The
list's items are laid out with uniform sizes, so Qt does not measure 100,000 rows.
"""

from __future__ import annotations

import os

from PySide6.QtCore import Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QListWidget, QListWidgetItem, QStyle

#: Above this many photos the list updates only the rows that changed.
LARGE_SESSION = 10_000


class PhotoList:
    """Fills ``widget`` from a session (the window's ``photos`` list)."""

    def __init__(self, widget: QListWidget) -> None:
        self.widget = widget
        widget.setUniformItemSizes(True)
        self.shown: list[tuple[str, str]] = []  # (image, status) of each row
        self._warn = None

    def refresh(self, session, current: int | None) -> None:
        n = len(session)
        w = self.widget
        w.blockSignals(True)
        if n > LARGE_SESSION and len(self.shown) == n == w.count():
            for i in range(n):
                sm = session.items.summary(i)
                if self.shown[i] != (sm.image, sm.status):
                    self._fill(w.item(i), session, i, session.image_path(i))
        else:
            w.clear()
            self.shown = []
            paths = session.image_paths()
            for i in range(n):
                row = QListWidgetItem()
                self._fill(row, session, i, paths[i])
                w.addItem(row)
        if current is not None:
            w.setCurrentRow(current)
        w.blockSignals(False)

    def _fill(self, row: QListWidgetItem, session, i: int, path: str) -> None:
        it = session.items.summary(i)  # a store's row: no constraint set read
        name = os.path.basename(it.image.replace("\\", "/"))
        if i < len(self.shown):
            self.shown[i] = (it.image, it.status)
        else:
            self.shown.append((it.image, it.status))
        if not os.path.isfile(path):
            what = "missing" if not os.path.lexists(path) else "not a file"
            if self._warn is None:
                style = self.widget.style()
                self._warn = style.standardIcon(QStyle.StandardPixmap.SP_MessageBoxWarning)
            row.setIcon(self._warn)
            row.setText(f"{name} ({what})")
            row.setForeground(QColor(200, 60, 30))
            row.setToolTip(
                f"{what}: {path}\nits clicks and pose are kept ({it.status}); "
                "File > Locate photo… points the session at its new place"
            )
            row.setData(Qt.UserRole, "missing")
        else:
            mark = {"posed": "✓ ", "skipped": "– "}.get(it.status, "")
            row.setData(Qt.DecorationRole, None)
            row.setText(f"{mark}{name}")
            row.setData(Qt.ForegroundRole, None)
            row.setToolTip(f"{path}\n{it.status}")
            row.setData(Qt.UserRole, it.status)
