"""The child process of ``posetrace bench window-open``: opens a session in the window as
``posetrace open SESSION`` does (``app.main.build_window``: the window built empty, the
session opened in it, shown), offscreen, and prints JSON: how long the window took to be
built and to be first painted, its autosave after one edit, the process's peak memory.

Its source is run with ``python -c`` under the source tree being measured (this one, or
an older one given as the bench's baseline), so it uses only what both have: the
window, its session commands, its ``photos`` list and ``photo`` view.

Usage: ``python -c "$(cat open_child.py)" SESSION [SCREENSHOT.png]``.
"""

from __future__ import annotations

import json
import os
import sys
import time


def main(argv: list[str]) -> dict:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from PySide6.QtCore import QEvent, QObject
    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body.skeleton import default_character
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.util.memory import peak_rss_kb

    app_ = QApplication.instance() or QApplication(sys.argv[:1])
    painted: dict[str, float] = {}

    class PaintWatch(QObject):
        """Notes when each watched widget gets its first paint event."""

        def __init__(self, name: str) -> None:
            super().__init__()
            self.name = name

        def eventFilter(self, obj, ev) -> bool:  # noqa: N802 - Qt's name
            if ev.type() == QEvent.Paint and self.name not in painted:
                painted[self.name] = time.perf_counter()
            return False

    t0 = time.perf_counter()
    win = MainWindow(default_character(), load_prior(resource_path(DEFAULT_PRIOR)))
    win.sessions.open_session(argv[0])
    win.show()
    built = time.perf_counter()
    watches = {"photos": PaintWatch("photos"), "photo": PaintWatch("photo")}
    # the paint events are posted by show() and delivered by the event loop, after
    # this: the filters see them
    win.photos.viewport().installEventFilter(watches["photos"])
    win.photo.viewport().installEventFilter(watches["photo"])
    end = time.perf_counter() + 600
    while len(painted) < len(watches) and time.perf_counter() < end:
        app_.processEvents()
    app_.processEvents()  # the paint itself is done when the loop comes back
    shown = time.perf_counter()
    rss = peak_rss_kb() / 1024
    if len(argv) > 1:
        win.grab().save(argv[1])
    # one edit of the open photo (a click moved), then the window's autosave
    p = win.posing
    p.set_point2d("left_wrist", p.landmark_pixels()["left_wrist"] + [5.0, -4.0])
    t = time.perf_counter()
    win.sessions.autosave()
    autosave_s = time.perf_counter() - t
    auto = win.session.autosave_path(win.session.path)
    autosave_bytes = auto.stat().st_size
    auto.unlink()  # the next run opens the session without a recovery to offer
    out = {
        "photos": len(win.session.items),
        "list_rows": win.photos.model().rowCount(),
        "build_s": round(built - t0, 3),
        "first_paint_s": round(shown - t0, 3),
        "painted": sorted(painted),
        "autosave_s": round(autosave_s, 4),
        "autosave_bytes": autosave_bytes,
        "rss_mb": round(rss, 1),
    }
    win.session.mark_saved()  # nothing to ask at exit
    win.close()  # its processes stopped, its renderers freed
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])), flush=True)
