"""A screenshot of the window at work, for the README: the sample photo with its 14
joints clicked where they are (taken from the photo's sidecar, i.e. a perfect
clicker), solved, the background search done.

``QT_QPA_PLATFORM=offscreen PYOPENGL_PLATFORM=egl python -m docs.tools.screenshot -o
docs/images/app_screenshot.png`` also prints the reconstruction error against the
photo's true pose (PA-MPJPE, the eval's photo metric).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photo", default=None, help="photo with a sample_photo sidecar")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--tool", default="drag")
    args = ap.parse_args(argv)

    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.geometry.camera import PinholeCamera
    from core.geometry.metrics import pa_mpjpe
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    photo = Path(args.photo) if args.photo else resource_path("photos/mannequin_kick.jpg")
    side = json.loads(photo.with_suffix(".json").read_text())
    _app = QApplication.instance() or QApplication([])  # noqa: F841 (must stay alive)
    ch = default_character()
    prior = load_prior(resource_path(DEFAULT_PRIOR))
    win = MainWindow(ch, prior)
    win.resize(1500, 900)
    win.show()
    win.sessions.open_photos([str(photo)])
    truth = np.asarray(side["pose"])
    cam = PinholeCamera.from_dict(side["camera"])
    for name in PHOTO_JOINTS:
        pts = K.compile_points(ch, [name])
        win.posing.set_point2d(name, cam.project(K.point_positions(ch, truth, pts)[0]))
    win.searches.start()
    win.searches.wait()
    win.set_tool(args.tool)
    win.view3d.frame()
    QApplication.processEvents()
    win.grab().save(str(args.output))
    P, T = K.joint_positions(ch, win.posing.x), K.joint_positions(ch, truth)
    px = win.posing.landmark_pixels()
    reproj = np.mean(
        [
            np.linalg.norm(
                px[n] - cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
            )
            for n in PHOTO_JOINTS
        ]
    )
    print(
        json.dumps(
            {
                "screenshot": str(args.output),
                "pa_mpjpe_cm": round(100 * pa_mpjpe(P, T), 2),
                "reprojection_px": round(float(reproj), 2),
                "hypotheses": len(win.posing.hypotheses),
                "hypotheses_pa_mpjpe_cm": [
                    round(100 * pa_mpjpe(K.joint_positions(ch, h.x), T), 2)
                    for h in win.posing.hypotheses
                ],
                "hypotheses_energy": [round(h.energy, 3) for h in win.posing.hypotheses],
                "energy": win.posing.energy,
            }
        )
    )
    return 0  # no close: it would ask whether to save the session


if __name__ == "__main__":
    raise SystemExit(main())
