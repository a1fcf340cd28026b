"""The Qt dialogs behind :mod:`app.window.dialogs`: each :class:`~app.window.dialogs.Ask`
made into the dialog a person sees (:func:`build`), run, and its answer read back.

Every dialog fits the screen: none is larger than :func:`size_limit` (the screen's
work area less a margin, and never over :data:`MAX_SIZE`, which a 1366x768 screen's
work area holds with the window frame), and a message longer than that scrolls inside
its dialog with its OK button in view. F1's table of keys was a message box 500x1438
px, its OK button below the bottom of a 1080 px screen.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import QRect, QSize, Qt
from PySide6.QtGui import QGuiApplication, QTextDocument
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QFrame,
    QHBoxLayout,
    QInputDialog,
    QLabel,
    QMessageBox,
    QStyle,
    QTextBrowser,
    QVBoxLayout,
    QWidget,
)

#: no dialog is larger than this: a 1366x768 screen's work area (a 30 px panel) holds
#: it with the window frame's title bar
MAX_SIZE = QSize(1000, 680)
#: the room a window manager's frame and panels take around a dialog
SCREEN_MARGIN = QSize(32, 64)
#: plain-text messages wrap at this width, rich text (F1's tables) at the other
PLAIN_WIDTH = 560
RICH_WIDTH = 720

_BUTTONS = {
    "yes": QMessageBox.Yes,
    "no": QMessageBox.No,
    "save": QMessageBox.Save,
    "discard": QMessageBox.Discard,
    "cancel": QMessageBox.Cancel,
    "ok": QMessageBox.Ok,
}


def screen_area(parent: Any = None) -> QRect:
    """The work area (less panels) of the screen ``parent`` is on, or the primary's."""
    screen = parent.screen() if isinstance(parent, QWidget) else None
    screen = screen or QGuiApplication.primaryScreen()
    return screen.availableGeometry()


def size_limit(area: QRect) -> QSize:
    """The largest a dialog may be on a screen of work area ``area``."""
    return QSize(
        min(MAX_SIZE.width(), area.width() - SCREEN_MARGIN.width()),
        min(MAX_SIZE.height(), area.height() - SCREEN_MARGIN.height()),
    )


class _FittedText(QTextBrowser):
    """A message's text: as large as it needs up to its dialog's limit, scrolled
    beyond that."""

    def __init__(self, text: str, limit: QSize) -> None:
        super().__init__()
        self._limit = limit
        self.setFrameShape(QFrame.NoFrame)
        self.setOpenExternalLinks(True)
        self.viewport().setAutoFillBackground(False)  # the dialog's own background
        self.setStyleSheet("QTextBrowser { background: transparent; }")
        self.setFocusPolicy(Qt.ClickFocus)  # Enter reaches OK; the text can be selected
        if text.lstrip().startswith("<"):
            self.setHtml(text)
            self._wrap = min(RICH_WIDTH, limit.width())
        else:
            self.setPlainText(text)
            self._wrap = PLAIN_WIDTH

    def sizeHint(self) -> QSize:
        doc: QTextDocument = self.document().clone(self)
        doc.setTextWidth(-1)
        width = min(int(doc.idealWidth()) + 24, self._wrap)
        doc.setTextWidth(width)
        height = int(doc.size().height()) + 8
        doc.deleteLater()
        bar = self.verticalScrollBar().sizeHint().width()
        return QSize(width + bar, min(height, self._limit.height()))


class MessageDialog(QDialog):
    """Information or a warning: an icon, the text (rich text shows tables), OK."""

    def __init__(self, parent: Any, title: str, text: str, warning: bool = False) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        limit = size_limit(screen_area(parent))
        icon = QStyle.SP_MessageBoxWarning if warning else QStyle.SP_MessageBoxInformation
        picture = QLabel()
        picture.setPixmap(self.style().standardIcon(icon).pixmap(40, 40))
        picture.setAlignment(Qt.AlignTop)
        self.text = _FittedText(text, limit)
        row = QHBoxLayout()
        row.addWidget(picture)
        row.addWidget(self.text, 1)
        self.buttons = QDialogButtonBox(QDialogButtonBox.Ok)
        self.buttons.accepted.connect(self.accept)
        lay = QVBoxLayout(self)
        lay.addLayout(row, 1)
        lay.addWidget(self.buttons)
        self.setMaximumSize(limit)
        self.buttons.button(QDialogButtonBox.Ok).setDefault(True)
        self.buttons.button(QDialogButtonBox.Ok).setFocus()
        self.resize(self.sizeHint().boundedTo(limit))


def build(ask: Any) -> QDialog:
    """The dialog a person sees for ``ask`` (made, not shown; no larger than
    :func:`size_limit`); :func:`run` shows it and reads the answer."""
    parent, kind = ask.parent if isinstance(ask.parent, QWidget) else None, ask.kind
    if kind in ("information", "warning"):
        return MessageDialog(parent, ask.title, ask.text, warning=kind == "warning")
    if kind in ("open_files", "open_file", "open_folder", "save_file"):
        d = QFileDialog(parent, ask.title, str(ask.default or ""), str(ask.options or ""))
        d.setFileMode(
            {
                "open_files": QFileDialog.ExistingFiles,
                "open_file": QFileDialog.ExistingFile,
                "open_folder": QFileDialog.Directory,
                "save_file": QFileDialog.AnyFile,
            }[kind]
        )
        if kind == "open_folder":
            d.setOption(QFileDialog.ShowDirsOnly, True)
        if kind == "save_file":
            d.setAcceptMode(QFileDialog.AcceptSave)
    elif kind in ("text", "number", "item"):
        d = QInputDialog(parent)
        d.setWindowTitle(ask.title)
        d.setLabelText(ask.text)
        if kind == "number":
            lo, hi, decimals = ask.extra
            d.setInputMode(QInputDialog.DoubleInput)
            d.setDoubleDecimals(int(decimals))
            d.setDoubleRange(float(lo), float(hi))
            d.setDoubleValue(float(ask.default))
        elif kind == "item":
            d.setComboBoxItems(list(ask.options))
            d.setComboBoxEditable(False)
            if ask.default is not None:
                d.setTextValue(str(ask.default))
        else:
            d.setTextValue(str(ask.default or ""))
    elif kind == "question":
        flags = QMessageBox.NoButton
        for b in ask.options:
            flags |= _BUTTONS[b]
        d = QMessageBox(QMessageBox.Question, ask.title, ask.text, flags, parent)
        d.setDefaultButton(_BUTTONS[ask.default or ask.options[0]])
    else:
        raise ValueError(f"no dialog is made for a {kind!r}")
    d.setMaximumSize(size_limit(screen_area(parent)))
    return d


def answer(ask: Any, d: QDialog, code: int) -> Any:
    """What the person answered ``d`` (run by ``exec``, which returned ``code``), in
    :mod:`app.window.dialogs`' plain values."""
    kind = ask.kind
    if kind == "question":
        pressed = d.standardButton(d.clickedButton()) if d.clickedButton() else None
        for name in ask.options:
            if pressed == _BUTTONS[name]:
                return name
        return "cancel" if "cancel" in ask.options else ask.options[-1]
    if code != QDialog.Accepted:
        return [] if kind == "open_files" else None
    if kind == "open_files":
        return list(d.selectedFiles())
    if kind in ("open_file", "open_folder", "save_file"):
        files = d.selectedFiles()
        return files[0] if files else None
    if kind == "number":
        return d.doubleValue()
    if kind in ("text", "item"):
        return d.textValue()
    return None


def run(ask: Any) -> Any:
    """Show ``ask``'s dialog, wait for the person, return their answer."""
    d = build(ask)
    try:
        return answer(ask, d, d.exec())
    finally:
        d.deleteLater()
