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
