"""The window's one dialog seam: every file, input, question and message dialog of the
application, and every context menu it pops up, goes through these functions.

Why one seam: a modal dialog waits for a person, so a headless test must answer it,
and it must be able to do so in one place.  :func:`answer_with` installs a function
that receives an :class:`Ask` and returns what the user would have answered (the
tests' fixture does; see ``tests/conftest.py``); without one, the real Qt dialogs
open.  Message dialogs (information, warning) need no answer: an answerer only sees
them. The real dialogs are made by :mod:`app.window.dialog_widgets`, each no larger
than the screen (a long message scrolls inside it); :func:`build` makes one without
showing it, for a test to measure.

Return values are plain Python: a path (``str``) or ``None`` for cancelled, a list of
paths (empty: cancelled), a number / text / item or ``None``, and for questions the
name of the button pressed (``"yes"``, ``"no"``, ``"save"``, ``"discard"``,
``"cancel"``, ``"ok"``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: the kinds of :class:`Ask`
KINDS = (
    "open_files",
    "open_file",
    "open_folder",
    "save_file",
    "text",
    "number",
    "item",
    "question",
    "information",
    "warning",
    "menu",
)

BUTTONS = ("yes", "no", "save", "discard", "cancel", "ok")

#: the file filters of the window's file dialogs
IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp)"
SESSION_FILTER = "Sessions (*.json *.ptsession)"
JSON_FILTER = "JSON (*.json)"


@dataclass
class Ask:
    """One dialog the application wants to show (what an answerer receives)."""

    kind: str
    title: str
    text: str = ""
    #: the value the dialog starts with (a suggested file name, a number, an item)
    default: Any = None
    #: a file filter (file dialogs), the items (item), the buttons (question), the
    #: menu's action texts (menu)
    options: Any = ()
    #: number dialogs: (minimum, maximum, decimals); menus: the QMenu
    extra: Any = None
    parent: Any = field(default=None, repr=False)


class Unanswered(AssertionError):
    """An answerer had no answer for a dialog (tests: a dialog nobody expected)."""


_answerer: Callable[[Ask], Any] | None = None


def answer_with(fn: Callable[[Ask], Any] | None) -> Callable[[Ask], Any] | None:
    """Route every dialog to ``fn`` (None: real dialogs again); returns the previous."""
    global _answerer
    old, _answerer = _answerer, fn
    return old


def _ask(ask: Ask, real: Callable[[], Any] | None = None) -> Any:
    """``ask`` answered by the answerer if one is installed, else by a person in the
    real dialog (:func:`app.window.dialog_widgets.run`, or ``real``)."""
    if _answerer is not None:
        return _answerer(ask)
    if real is not None:
        return real()
    from app.window.dialog_widgets import run

    return run(ask)


def build(ask: Ask) -> Any:
    """The Qt dialog a person would see for ``ask`` (made, not shown): tests show it
    to check that it fits the screen (:func:`app.window.dialog_widgets.build`)."""
    from app.window.dialog_widgets import build as make

    return make(ask)


# --- files -------------------------------------------------------------------------------


def open_files(parent: Any, title: str, file_filter: str, folder: str = "") -> list[str]:
    """Several existing files; [] when cancelled."""
    out = _ask(Ask("open_files", title, default=folder, options=file_filter, parent=parent))
    return [str(p) for p in (out or [])]


def open_file(parent: Any, title: str, file_filter: str, folder: str = "") -> str | None:
    """One existing file; None when cancelled."""
    out = _ask(Ask("open_file", title, default=folder, options=file_filter, parent=parent))
    return str(out) if out else None


def open_folder(parent: Any, title: str, folder: str = "") -> str | None:
    """An existing folder; None when cancelled."""
    out = _ask(Ask("open_folder", title, default=folder, parent=parent))
    return str(out) if out else None


def save_file(parent: Any, title: str, suggested: str, file_filter: str) -> str | None:
    """A file to write; None when cancelled.  The suggested name's suffix is added
    when the user typed a name without one (``pose`` -> ``pose.bvh``)."""
    out = _ask(Ask("save_file", title, default=suggested, options=file_filter, parent=parent))
    if not out:
        return None
    p, suffix = Path(str(out)), Path(suggested).suffix
    if suffix and not p.suffix:
        p = p.with_suffix(suffix)
    return str(p)


# --- values ------------------------------------------------------------------------------


def get_text(parent: Any, title: str, label: str, default: str = "") -> str | None:
    out = _ask(Ask("text", title, label, default=default, parent=parent))
    return None if out is None else str(out)


def get_number(
    parent: Any,
    title: str,
    label: str,
    value: float,
    minimum: float,
    maximum: float,
    decimals: int = 2,
) -> float | None:
    """A number in [minimum, maximum]; None when cancelled.  An answer outside the
    range is clamped, as the real spin box would."""
    ask = Ask("number", title, label, default=value, extra=(minimum, maximum, decimals))
    ask.parent = parent
    out = _ask(ask)
    if out is None:
        return None
    return float(min(max(float(out), minimum), maximum))


def get_item(
    parent: Any, title: str, label: str, items: Sequence[str], current: int = 0
) -> str | None:
    """One of ``items``; None when cancelled."""
    default = items[current] if items else None
    out = _ask(Ask("item", title, label, default=default, options=tuple(items), parent=parent))
    if out is not None and out not in items:
        raise ValueError(f"{title}: {out!r} is not one of {list(items)}")
    return out


# --- questions and messages ----------------------------------------------------------------


def question(
    parent: Any,
    title: str,
    text: str,
    buttons: Sequence[str] = ("yes", "no"),
    default: str | None = None,
) -> str:
    """The name of the button pressed; closing the dialog answers ``"cancel"`` when
    offered, else the last button."""
    for b in buttons:
        if b not in BUTTONS:
            raise ValueError(f"unknown button {b!r} (known: {', '.join(BUTTONS)})")
    ask = Ask("question", title, text, default=default or buttons[0], options=tuple(buttons))
    ask.parent = parent
    out = _ask(ask)
    if out not in buttons:
        raise ValueError(f"{title}: answer {out!r} is not one of {list(buttons)}")
    return out


def information(parent: Any, title: str, text: str) -> None:
    """A message (rich text allowed: an HTML table shows as a table); a long one
    scrolls inside a dialog that fits the screen."""
    _ask(Ask("information", title, text, parent=parent))


def warning(parent: Any, title: str, text: str) -> None:
    _ask(Ask("warning", title, text, parent=parent))


# --- context menus ---------------------------------------------------------------------------


def popup_menu(menu: Any, global_pos: Any) -> Any:
    """Show a context menu at ``global_pos``; returns the action chosen (already
    triggered) or None.  An answerer gets the menu as ``extra`` and its action texts
    as ``options``; to choose one it calls ``action.trigger()`` and returns it."""
    texts = tuple(a.text() for a in menu.actions() if not a.isSeparator())

    def real() -> Any:
        return menu.exec(global_pos)

    return _ask(Ask("menu", menu.title() or "context menu", options=texts, extra=menu), real)
