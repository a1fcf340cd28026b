"""The window's layout on a given screen, measured: the window's first size, and at each
window size asked the photo's, the 3D view's and the docks' sizes, and the size of
every kind of dialog the window opens (F1's among them), as JSON; with ``-o`` a
screenshot of each (looked at by a person, not kept in the repository).

``PYOPENGL_PLATFORM=egl python -m docs.tools.window_layout --screen 1366x768 --sizes
1366x740 800x500 -o /tmp/layout`` (the offscreen platform with a screen of that size;
the sample photo with its 14 joints clicked where they are, the search done).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path


def _size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def _offscreen_screen(width: int, height: int) -> None:
    """Qt's offscreen platform with one screen of that size (its JSON configuration)."""
    screen = {"name": f"screen{width}x{height}", "x": 0, "y": 0}
    screen.update(width=width, height=height, logicalDpi=96, logicalBaseDpi=96, dpr=1)
    conf = {"screens": [screen]}
    path = Path(tempfile.mkdtemp()) / "screen.json"
    path.write_text(json.dumps(conf))
    os.environ["QT_QPA_PLATFORM"] = f"offscreen:configfile={path}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--screen", type=_size, default=(1366, 768), help="WxH")
    ap.add_argument("--sizes", type=_size, nargs="+", default=[(1366, 740), (800, 500)])
    ap.add_argument("-o", "--output", default=None, help="folder for the screenshots")
    args = ap.parse_args(argv)
    _offscreen_screen(*args.screen)
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

    import numpy as np
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication, QDockWidget

    from app.window import dialogs
    from app.window.main_window import MainWindow
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.geometry.camera import PinholeCamera
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    app = QApplication.instance() or QApplication([])
    out = Path(args.output) if args.output else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    ch = default_character()
    win = MainWindow(ch, load_prior(resource_path(DEFAULT_PRIOR)))
    win.show()
    report: dict = {
        "screen": list(args.screen),
        "first_size": [win.width(), win.height()],
        "sizes": {},
        "dialogs": {},
    }
    photo = resource_path("photos/mannequin_kick.jpg")
    win.sessions.open_photos([str(photo)])
    side = json.loads(photo.with_suffix(".json").read_text())
    truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    for n in PHOTO_JOINTS:
        uv = cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
        win.posing.set_point2d(n, uv)
    win.searches.start()
    win.searches.wait(60_000)

    def settle() -> None:
        for _ in range(20):
            app.processEvents()

    def wh(widget) -> list[int]:
        return [widget.width(), widget.height()]

    for w, h in args.sizes:
        win.resize(w, h)
        settle()
        report["sizes"][f"{w}x{h}"] = {
            "photo": wh(win.photo),
            "view3d": wh(win.view3d),
            "docks": {d.objectName(): wh(d) for d in win.findChildren(QDockWidget)},
        }
        if out is not None:
            win.grab().save(str(out / f"window_{w}x{h}.png"))
    asks = {
        "help_F1": lambda: win.show_shortcuts(),
        "about": lambda: win.show_about(),
        "open_photos": lambda: dialogs.open_files(win, "Open photos", dialogs.IMAGE_FILTER),
        "save_file": lambda: dialogs.save_file(win, "Export BVH", "pose.bvh", "BVH (*.bvh)"),
        "number": lambda: win.edits.ask_focal(),
        "question": lambda: dialogs.question(
            win,
            "Unsaved changes",
            "s.json has unsaved changes. Save them first?",
            ("save", "discard", "cancel"),
        ),
        "warning_80_lines": lambda: dialogs.warning(
            win,
            "Some photos were not opened",
            "Skipped 80 that cannot be read:\n"
            + "\n".join(f"photo_{i:03d}.jpg: not an image" for i in range(80)),
        ),
    }
    for name, open_it in asks.items():

        def measure(name=name) -> None:
            d = QApplication.activeModalWidget()
            if d is None:
                return
            g, area = d.frameGeometry(), d.screen().availableGeometry()
            report["dialogs"][name] = {
                "size": [g.width(), g.height()],
                "within_screen": area.contains(g),
            }
            if out is not None:
                d.grab().save(str(out / f"dialog_{name}.png"))
            d.reject()

        QTimer.singleShot(500, measure)
        open_it()
    win.session.mark_saved()
    win.stop_processes()
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
