"""Shared test fixtures: headless Qt/EGL, the raw-data skip, the default character
(``ch``) and the shipped prior (``prior``), each loaded once per run.

Tests that need the raw CMU data use the ``cmu_data`` fixture (or the
``needs_data`` marker); they skip with a clear reason when the data is absent,
so a fresh clone runs everything else.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from core.resources import data_dir

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

REPO = Path(__file__).resolve().parents[1]
#: The raw CMU motion capture (core.resources.data_dir: $POSETRACE_DATA/cmu, else
#: ../shared/data/cmu next to the repository).
DATA_DIR = data_dir("cmu")

needs_data = pytest.mark.skipif(
    not DATA_DIR.is_dir(),
    reason=f"raw CMU motion-capture data not found at {DATA_DIR} (set POSETRACE_DATA to the folder holding cmu/)",
)


@pytest.fixture(scope="session")
def ch():
    from core.body.skeleton import default_character

    return default_character()


@pytest.fixture(scope="session")
def prior():
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    return load_prior(resource_path(DEFAULT_PRIOR))


@pytest.fixture(scope="session")
def cmu_data() -> Path:
    if not DATA_DIR.is_dir():
        pytest.skip(
            f"raw CMU motion-capture data not found at {DATA_DIR} (set POSETRACE_DATA to the folder holding cmu/)"
        )
    return DATA_DIR


@pytest.fixture(autouse=True)
def private_qt_settings(tmp_path_factory):
    """Preferences (QSettings) written by tests go to a temporary folder of their own,
    never to the user's and never to the next test's: the every-action test turns
    Preferences > Detect keypoints on opening photos on, and a window opened by a later
    test must not detect (its status bar then speaks of detection, not of the hover)."""
    try:
        from PySide6.QtCore import QSettings
    except ImportError:  # pragma: no cover - PySide6 is a dependency
        return
    QSettings.setDefaultFormat(QSettings.IniFormat)
    QSettings.setPath(QSettings.IniFormat, QSettings.UserScope, str(tmp_path_factory.mktemp("qt")))


@pytest.fixture(autouse=True)
def released_test_mouse():
    """After each test, no mouse button left pressed in QTest's own state: in Qt 6 a
    ``QTest.mouseDClick`` leaves the button down there, so a later test's
    ``QTest.mouseMove`` would carry it and a hover would read as a drag (the overlay's
    hover test failed after tests/test_app.py's double click, in the whole suite only)."""
    yield
    import sys

    if "PySide6.QtTest" not in sys.modules:
        return
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QApplication, QWidget

    if QApplication.instance() is None:
        return
    w = QWidget()
    for b in (Qt.LeftButton, Qt.RightButton, Qt.MiddleButton):
        QTest.mouseRelease(w, b)
    w.deleteLater()


class DialogScript:
    """The answers a test gives to the window's dialogs (``app.window.dialogs``, the one
    seam every file, input, question, message dialog and context menu goes
    through).  ``answer(kind, value, title=None)`` queues an answer (``value`` may be
    a function of the :class:`app.window.dialogs.Ask`); messages (information, warning) need
    none and are only recorded; anything else nobody answered raises, so a modal
    dialog can never wait for a person in CI."""

    def __init__(self) -> None:
        self.asked: list = []
        self._answers: list[tuple[str, str | None, object]] = []
        #: answers what no queued answer matches (a function of the Ask), if set
        self.auto = None
        #: sees every dialog (menus aside) before it is answered, if set: e.g. a check
        #: that the real dialog (``app.window.dialogs.build``) fits the screen
        self.inspect = None
        #: set while pytest-qt closes the windows a test left open: their unsaved
        #: work is discarded (the test is over; nobody is there to answer)
        self.tearing_down = False

    def answer(self, kind: str, value: object, title: str | None = None) -> None:
        self._answers.append((kind, title, value))

    def messages(self) -> list[str]:
        return [a.text for a in self.asked if a.kind in ("information", "warning")]

    def __call__(self, ask):
        from app.window.dialogs import Unanswered

        self.asked.append(ask)
        if self.inspect is not None and ask.kind != "menu":
            self.inspect(ask)
        for k, (kind, title, value) in enumerate(self._answers):
            if kind == ask.kind and (title is None or title in ask.title):
                del self._answers[k]
                return value(ask) if callable(value) else value
        if ask.kind in ("information", "warning"):
            return None
        if self.tearing_down and ask.kind == "question" and "discard" in ask.options:
            return "discard"
        if self.auto is not None:
            return self.auto(ask)
        raise Unanswered(
            f"a {ask.kind} dialog {ask.title!r} ({ask.text[:80]!r}) was not answered: "
            f"the test must answer it first, e.g. dialogs.answer({ask.kind!r}, ...)"
        )


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_teardown(item):
    script = getattr(item, "_dialog_script", None)
    if script is not None:
        script.tearing_down = True
    yield


@pytest.fixture(autouse=True)
def dialogs(request):
    """Every test runs with the window's dialogs answered by a :class:`DialogScript`."""
    try:
        from app.window import dialogs as seam
    except ImportError:  # pragma: no cover - a checkout without the application
        yield None
        return
    script = DialogScript()
    request.node._dialog_script = script
    old = seam.answer_with(script)
    try:
        yield script
    finally:
        seam.answer_with(old)
