"""``python -m app.window.keys``: the window's key table as Markdown (what docs/app.md shows),
made from the window's actions."""

from __future__ import annotations

import os


def main() -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body.skeleton import default_character
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    _app = QApplication.instance() or QApplication([])  # noqa: F841 (must stay alive)
    win = MainWindow(default_character(), load_prior(resource_path(DEFAULT_PRIOR)))
    print(win.shortcut_markdown(), end="")
    win.worker.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
