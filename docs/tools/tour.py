"""``python -m docs.tools.tour -o OUT.png``: the window driven as a newcomer drives it, headless,
and a screenshot: the sample photo opened from the File menu, its 14 joints dragged with
the mouse to where they are (the photo's sidecar holds the true pose: a perfect
clicker), the left leg sketched with key 3, a body point hovered; the constraint list
and the solver panel as they then are.

``--photo P --labels annotations.json`` does the same on any photo whose joints are
labelled in the ``annotations.json`` format of posetrace's development photos (MPII
style: head_top, upper_neck and the limb joints).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np


def _targets_from_labels(labels: Path, photo: Path) -> dict[str, np.ndarray]:
    from core.body.skeleton import PHOTO_JOINTS

    rows = json.loads(labels.read_text())
    person = next(
        r for r in rows if Path(r["image"]).name == photo.name and r.get("person", 0) == 0
    )
    J = {k: np.asarray(v[:2], float) for k, v in person["joints"].items()}
    out = {n: J[n] for n in PHOTO_JOINTS if n in J}
    out["neck"] = J["upper_neck"]
    out["head"] = 0.5 * (J["upper_neck"] + J["head_top"])
    return out


def _sample_targets(ch, photo: Path) -> dict[str, np.ndarray]:
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS
    from core.geometry.camera import PinholeCamera

    side = json.loads(photo.with_suffix(".json").read_text())
    x, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    return {
        n: cam.project(K.point_positions(ch, x, K.compile_points(ch, [n]))[0]) for n in PHOTO_JOINTS
    }


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", required=True, help="the screenshot (PNG)")
    ap.add_argument("--photo", help="another photo (default: the shipped sample)")
    ap.add_argument("--labels", help="annotations.json with the photo's joints")
    ap.add_argument("--size", default="1600x1000", help="window size, WxH")
    args = ap.parse_args(argv)

    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QApplication

    from app.main import build_window
    from app.window import dialogs
    from core.body.skeleton import PHOTO_JOINTS
    from core.cli.main import build_parser
    from core.resources import resource_path

    answers: list = []
    dialogs.answer_with(lambda ask: answers.pop(0) if answers else None)
    win = build_window(build_parser().parse_args([]))
    w, h = (int(v) for v in args.size.split("x"))
    win.resize(w, h)
    QApplication.processEvents()
    if args.photo:
        photo = Path(args.photo)
        answers.append([str(photo)])
        win.actions["open"].trigger()
        targets = _targets_from_labels(Path(args.labels), photo)
    else:
        photo = resource_path("photos/mannequin_kick.jpg")
        win.actions["sample"].trigger()
        targets = _sample_targets(win.character, photo)
    vp = win.photo.viewport()

    def screen(uv):
        return win.photo.mapFromScene(QPointF(*uv))

    for name in PHOTO_JOINTS:  # press where the point is drawn, drag it where it is
        a, b = screen(win.posing.landmark_pixels()[name]), screen(targets[name])
        QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
        for k in range(1, 13):
            QTest.mouseMove(vp, a + (b - a) * (k / 12))
            QApplication.processEvents()
        QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)
    win.searches.wait(60_000)
    QTest.keyClick(win.photo, Qt.Key_3)  # Sketch limb: the left leg
    hip, knee, ankle = (targets[n] for n in ("left_hip", "left_knee", "left_ankle"))
    stroke = [hip + (knee - hip) * t / 12 for t in range(12)]
    stroke += [knee + (ankle - knee) * t / 12 for t in range(13)]
    pts = [screen(q) for q in stroke]
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, pts[0])
    for q in pts[1:]:
        QTest.mouseMove(vp, q)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, pts[-1])
    win.searches.wait(60_000)
    tree = win.constraints
    tree.topLevelItem(tree.topLevelItemCount() - 1).setExpanded(True)
    QTest.keyClick(win.photo, Qt.Key_D)
    QTest.mouseMove(vp, screen(win.posing.landmark_pixels()["right_wrist"]))
    QApplication.processEvents()
    win.grab().save(str(args.output))
    res = win.pose_feedback.feedback.residuals(win.posing.cset, win.posing.x)
    print(
        json.dumps(
            {
                "screenshot": str(args.output),
                "constraints": len(res),
                "levels": {lv: sum(r.level == lv for r in res) for lv in ("ok", "warn", "bad")},
                "median_px": round(float(np.median([r.value for r in res if r.unit == "px"])), 2),
            }
        )
    )
    win.session._saved_revision = win.session._revision  # nothing to ask at exit
    win.worker.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
