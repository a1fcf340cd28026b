"""Help > Keyboard shortcuts (made from the actions), File > Quit, the toolbar's icons
and tooltips, and the documents' key tables agreeing with the menus."""

from __future__ import annotations

import os
import re
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtGui import QKeySequence  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QWidgetAction  # noqa: E402

from app.window.main_window import MainWindow, menu_actions  # noqa: E402

TOP = Path(__file__).resolve().parents[1]


@pytest.fixture
def win(qtbot, ch, prior):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.stop_processes()


def _keys(a) -> list[str]:
    return [k.toString(QKeySequence.NativeText) for k in a.shortcuts()]


def test_the_shortcuts_table_lists_every_key_of_every_menu(win, dialogs):
    win.actions["shortcuts"].trigger()
    (ask,) = [a for a in dialogs.asked if a.kind == "information"]
    html = ask.text
    rows = 0
    for _, a in menu_actions(win.menuBar()):
        for k in _keys(a):
            rows += 1
            assert k in html, (a.text(), k)
        if a.shortcuts():
            assert a.text().replace("&", "") in html
    assert rows >= 28
    for tool in win.tool_actions.values():  # every tool, with its key
        assert tool.text() in html and _keys(tool)[0] in html
    assert "right-click" in html and "wheel" in html  # the mouse too


def test_quit_asks_to_save_unsaved_work(win, dialogs, tmp_path):
    import cv2
    import numpy as np

    from core.annotate.posing import Posing

    photo = tmp_path / "p.png"
    cv2.imwrite(str(photo), np.full((640, 480, 3), 128, np.uint8))
    dialogs.answer("open_files", [str(photo)])
    win.actions["open"].trigger()
    assert isinstance(win.posing, Posing)
    dialogs.answer("question", "cancel", title="Unsaved")
    win.activateWindow()
    win.photo.setFocus()
    QTest.keySequence(win.photo, QKeySequence("Ctrl+Q"))
    assert win.isVisible() and dialogs.asked[-1].options == ("save", "discard", "cancel")
    session = tmp_path / "s.json"
    dialogs.answer("question", "save", title="Unsaved")
    dialogs.answer("save_file", str(session))
    win.actions["quit"].trigger()
    assert not win.isVisible() and session.is_file()


def test_the_toolbar_has_icons_and_tooltips(win):
    bar = win.toolbar
    for a in bar.actions():
        if a.isSeparator() or isinstance(a, QWidgetAction):
            continue
        assert not a.icon().isNull(), f"{a.text()} has no icon"
        assert a.toolTip(), f"{a.text()} has no tooltip"
        for k in _keys(a)[:1]:
            assert k in a.toolTip(), (a.text(), a.toolTip())
    assert "1-4" in win.limb_box.toolTip()


def _table_rows(text: str) -> list[tuple[list[str], str]]:
    """The rows of the first table headed ``| key | action |``: (keys, action)."""
    out = []
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| key | action |"))
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        m = re.match(r"\|\s*((?:`[^`]+`(?:\s*or\s*)?)+)\s*\|\s*([^|]+?)\s*\|", line)
        if m:
            out.append((re.findall(r"`([^`]+)`", m.group(1)), m.group(2)))
    return out


def test_the_readme_key_table_is_what_the_menus_show(win):
    """Each key the README names (the redo key among them) is the one its action shows
    in the menu; docs/app.md lists every key of every menu, made by python -m app.window.keys."""
    by_text = {}
    for _, a in menu_actions(win.menuBar()):
        by_text.setdefault(a.text().replace("&", "").rstrip("…"), a)
    readme = (TOP / "README.md").read_text()
    section = readme.split("## The application", 1)[1].split("\n## ", 1)[0]
    rows = _table_rows(section)
    assert len(rows) >= 8 and "Redo" in [t for _, t in rows]
    for keys, text in rows:
        a = by_text.get(text)
        assert a is not None, f"README names an action {text!r} that no menu has"
        assert keys == _keys(a), f"README: {text} is {keys}, the menu shows {_keys(a)}"
    doc = (TOP / "docs" / "app.md").read_text()
    assert win.shortcut_markdown() in doc, (
        "docs/app.md's key table is not what the menus show: paste the output of "
        "`python -m app.window.keys` into it"
    )


def test_every_menu_key_is_unique_and_shown_in_its_tooltip(win):
    seen = {}
    for _, a in menu_actions(win.menuBar()):
        for k in _keys(a):
            assert k not in seen, f"{k}: {seen.get(k)} and {a.text()}"
            seen[k] = a.text()
        if a.shortcuts() and a.toolTip():
            assert _keys(a)[0] in a.toolTip(), (a.text(), a.toolTip())


def _run_real_dialog(qtbot, trigger, look, answers=None) -> dict:
    """``trigger`` opens a real dialog (the ones ``answers`` gives no answer for are
    the real Qt dialogs); ``look(dialog, seen)`` measures it while it waits for a
    person, then it is closed. Returns ``seen``."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from app.window import dialog_widgets
    from app.window import dialogs as seam

    seen: dict = {}

    def attempt(left=40):
        d = QApplication.activeModalWidget()
        if d is None:  # not up yet
            if left:
                QTimer.singleShot(100, lambda: attempt(left - 1))
            return
        try:
            look(d, seen)
        finally:
            if d.isVisible():
                d.reject()

    def answer(ask):
        given = answers(ask) if answers is not None else None
        return given if given is not None else dialog_widgets.run(ask)

    old = seam.answer_with(answer)
    try:
        QTimer.singleShot(100, attempt)
        trigger()
    finally:
        seam.answer_with(old)
    return seen


def test_f1_fits_the_screen_and_starts_with_orbiting(win, qtbot):
    """F1 as a person meets it: the real dialog within the screen's work area (a
    768 px high one at most; offscreen's is 800x600), its OK button on the screen and
    pressed by the mouse, and the 3D view's orbit drag told in the part shown without
    scrolling (F1 was 500x1438 px, the orbit line near its bottom)."""
    from PySide6.QtCore import Qt
    from PySide6.QtWidgets import QAbstractButton, QTextBrowser

    def look(d, seen):
        area = d.screen().availableGeometry()
        seen["fits"] = area.contains(d.frameGeometry()) and d.frameGeometry().height() <= 768
        seen["size"] = (d.frameGeometry(), area)
        (ok,) = [b for b in d.findChildren(QAbstractButton) if b.text().replace("&", "") == "OK"]
        seen["ok_on_screen"] = area.contains(ok.mapToGlobal(ok.rect().center()))
        text = d.findChildren(QTextBrowser)
        if text:
            cursor = text[0].document().find("orbit")
            rect = text[0].cursorRect(cursor)
            seen["orbit_shown"] = not cursor.isNull() and text[0].viewport().rect().contains(rect)
        QTest.mouseClick(ok, Qt.LeftButton)
        seen["closed_by_ok"] = not d.isVisible()

    seen = _run_real_dialog(qtbot, win.actions["shortcuts"].trigger, look)
    assert seen["fits"], seen["size"]
    assert seen["ok_on_screen"] and seen["closed_by_ok"]
    assert seen.get("orbit_shown"), "F1 does not show how to orbit the 3D view on opening"


def test_the_help_tells_how_to_orbit_the_3d_view(win, dialogs):
    win.actions["shortcuts"].trigger()
    (ask,) = [a for a in dialogs.asked if a.kind == "information"]
    keys_at = ask.text.index("<h3>Keys")
    assert "orbit" in ask.text[:keys_at] and "drag" in ask.text[: ask.text.index("orbit")]
    assert "orbit" in win.view3d.toolTip() and "drag" in win.view3d.toolTip()


def test_a_long_message_scrolls_inside_a_dialog_that_fits(win, qtbot, tmp_path, dialogs):
    """Opening 80 unreadable photos lists them all in a warning that fits the screen,
    scrolled, its OK button on the screen."""
    from PySide6.QtCore import Qt
    from PySide6.QtWidgets import QAbstractButton, QTextBrowser

    bad = []
    for i in range(80):
        p = tmp_path / f"broken_{i:02d}.png"
        p.write_bytes(b"not an image")
        bad.append(str(p))

    def look(d, seen):
        area = d.screen().availableGeometry()
        seen["fits"] = area.contains(d.frameGeometry())
        (text,) = d.findChildren(QTextBrowser)
        seen["all_listed"] = all(Path(p).name in text.toPlainText() for p in bad)
        seen["scrolls"] = text.verticalScrollBar().maximum() > 0
        (ok,) = [b for b in d.findChildren(QAbstractButton) if b.text().replace("&", "") == "OK"]
        seen["ok_on_screen"] = area.contains(ok.mapToGlobal(ok.rect().center()))
        QTest.mouseClick(ok, Qt.LeftButton)

    answers = {"open_files": bad}.get
    seen = _run_real_dialog(qtbot, win.actions["open"].trigger, look, lambda a: answers(a.kind))
    assert seen == {"fits": True, "all_listed": True, "scrolls": True, "ok_on_screen": True}
