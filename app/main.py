"""Start the application: ``posetrace`` (no command) or ``posetrace open FILES...``."""

from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path


def build_window(args: argparse.Namespace | None = None):
    """The window ``posetrace`` opens, on the shipped default prior (or ``--model``):
    image files are added to a new session, a ``.json`` file or a session store is opened
    as a session.
    Shown; the caller runs the event loop (:func:`run`, or a test)."""
    from PySide6.QtCore import QCoreApplication

    if QCoreApplication.instance() is None:
        # before Qt tries (and aborts the process): say what is missing, exit 2
        from app.platform_check import exit_if_cannot_start

        exit_if_cannot_start()
    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body.skeleton import default_character
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    files = list(getattr(args, "files", None) or [])
    model = getattr(args, "model", None)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("posetrace")
    app.setOrganizationName("posetrace")  # its settings: ~/.config/posetrace/posetrace.conf
    ch = default_character()
    prior = load_prior(Path(model) if model else resource_path(DEFAULT_PRIOR))
    win = MainWindow(ch, prior, remember_layout=True)  # its size and docks as left
    from core.annotate.store import is_store

    sessions = [f for f in files if f.lower().endswith(".json") or is_store(f)]
    images = [f for f in files if f not in sessions]
    if sessions:
        win.sessions.open_session(sessions[0])
    if images:
        win.sessions.open_photos(images)
    win.show()
    return win


def run(args: argparse.Namespace | None = None) -> int:
    """Open the window (:func:`build_window`) and run until it closes."""
    from PySide6.QtCore import QEvent
    from PySide6.QtWidgets import QApplication

    win = build_window(args)
    app = QApplication.instance()
    code = int(app.exec())
    # tear down now, in order, while Qt and EGL are whole: the GL contexts, the reader
    # threads (closeEvent did both; again in case the loop ended another way), then the
    # widgets, so nothing is left to finalizers at interpreter exit
    win.release_renderers()
    win.stop_processes()
    from app.workers.render_service import render_service

    render_service().shutdown()
    win.deleteLater()
    app.sendPostedEvents(None, QEvent.DeferredDelete)
    del win
    gc.collect()
    return code
