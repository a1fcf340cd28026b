"""The child process of ``posetrace bench window-open``: opens a session in the window as
``posetrace open SESSION`` does (:func:`app.main.build_window`), offscreen, and prints
JSON: how long the window took to be built and to be first painted, and the process's
peak memory.

Its source is run with ``python -c`` under the source tree being measured (this one, or
an older one given as the bench's baseline), so it uses only what both have:
``app.main.build_window``, the window's ``photos`` list and ``photo`` view.

Usage: ``python -c "$(cat open_child.py)" SESSION [SCREENSHOT.png]``.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time


def main(argv: list[str]) -> dict:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from argparse import Namespace

    from PySide6.QtCore import QEvent, QObject
    from PySide6.QtWidgets import QApplication

    import app.main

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
    win = app.main.build_window(Namespace(files=[argv[0]], model=None))
    built = time.perf_counter()
    watches = {"photos": PaintWatch("photos"), "photo": PaintWatch("photo")}
    # the paint events are posted by show() and delivered by the event loop, after
    # build_window returned: the filters see them
    win.photos.viewport().installEventFilter(watches["photos"])
    win.photo.viewport().installEventFilter(watches["photo"])
    end = time.perf_counter() + 600
    while len(painted) < len(watches) and time.perf_counter() < end:
        app_.processEvents()
    app_.processEvents()  # the paint itself is done when the loop comes back
    shown = time.perf_counter()
    model = win.photos.model()
    out = {
        "photos": len(win.session.items),
        "list_rows": model.rowCount(),
        "build_s": round(built - t0, 3),
        "first_paint_s": round(shown - t0, 3),
        "painted": sorted(painted),
        "rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    if len(argv) > 1:
        win.grab().save(argv[1])
    win.session.mark_saved()  # nothing to ask at exit
    win.stop_processes()
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])), flush=True)
    os._exit(0)  # the window's processes are told to stop; no teardown timed or waited for
