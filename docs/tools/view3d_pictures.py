"""The pictures of the 3D view's features for the documentation (``docs/app.md``),
headless: the view through the photo camera, the alternatives' thumbnails and a
mirrored pose, on the sample photo (its 14 joints clicked where its sidecar's true pose
has them) and, with ``--photo``, on a real photo with the joints its annotation gives.

``QT_QPA_PLATFORM=offscreen PYOPENGL_PLATFORM=egl python -m docs.tools.view3d_pictures -o
docs/images`` (add ``--photo ../shared/data/photos/coco/000000000785.jpg --annotations
../shared/data/photos/annotations.json`` for a real photo). Prints what it wrote.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

#: annotation names -> landmarks, for the joints every dataset labels the same way
#: (shoulders, elbows, wrists, hips, knees, ankles); the head is the middle of the
#: ears (or the nose) where there is no better head point.
LIMB_JOINTS = tuple(
    f"{s}_{j}"
    for s in ("left", "right")
    for j in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
)


def annotated_clicks(record: dict) -> dict[str, tuple[float, float]]:
    """Clicks from one ``annotations.json`` record: the limb joints as labelled, the
    head from ``head`` / the ears / the nose."""
    j = record["joints"]
    out = {n: (float(j[n][0]), float(j[n][1])) for n in LIMB_JOINTS if n in j}
    if "head" in j:
        out["head"] = (float(j["head"][0]), float(j["head"][1]))
    elif "left_ear" in j and "right_ear" in j:
        out["head"] = tuple(0.5 * (np.array(j["left_ear"][:2]) + np.array(j["right_ear"][:2])))
    elif "nose" in j:
        out["head"] = (float(j["nose"][0]), float(j["nose"][1]))
    return out


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", required=True, help="folder for the pictures")
    ap.add_argument("--photo", help="a real photo (default: the sample photo only)")
    ap.add_argument("--annotations", help="annotations.json with the photo's joints")
    ap.add_argument("--person", type=int, default=0, help="which person of the photo")
    args = ap.parse_args(argv)

    from PySide6.QtWidgets import QApplication

    from app.window.main_window import MainWindow
    from core.body import kinematics as K
    from core.body.skeleton import PHOTO_JOINTS, default_character
    from core.geometry.camera import PinholeCamera
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    _app = QApplication.instance() or QApplication([])  # noqa: F841 (must stay alive)
    ch = default_character()
    prior = load_prior(resource_path(DEFAULT_PRIOR))
    win = MainWindow(ch, prior)
    win.resize(1800, 1000)
    win.show()
    written: list[str] = []

    def settle() -> None:
        win.searches.start()
        win.searches.wait()
        for _ in range(5):
            QApplication.processEvents()

    def shot(name: str) -> None:
        QApplication.processEvents()
        path = out / name
        win.grab().save(str(path))
        written.append(str(path))

    tools = win.posing_tools
    sample = resource_path("photos/mannequin_kick.jpg")
    side = json.loads(sample.with_suffix(".json").read_text())
    cases = [("sample", sample, None)]
    if args.photo:
        if not args.annotations:
            ap.error("--photo needs --annotations")
        recs = json.loads(Path(args.annotations).read_text())
        name = Path(args.photo).name
        mine = [r for r in recs if Path(r["image"]).name == name]
        if len(mine) <= args.person:
            ap.error(f"{args.annotations}: no person {args.person} on {name}")
        cases.append((Path(args.photo).stem, Path(args.photo), mine[args.person]))
    for tag, photo, record in cases:
        win.sessions.open_photos([str(photo)])
        if record is None:
            truth, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
            clicks = {
                n: cam.project(K.point_positions(ch, truth, K.compile_points(ch, [n]))[0])
                for n in PHOTO_JOINTS
            }
        else:
            clicks = annotated_clicks(record)
        for n, uv in clicks.items():
            win.posing.set_point2d(n, uv)
        settle()
        tools.set_camera_view(True)
        shot(f"camera_view_{tag}.png")
        # the renderer's own image, at the photo's size, laid over the photo
        import cv2

        rgba = tools.camera_view.render()
        img = cv2.imread(str(photo))[:, :, ::-1].astype(float)
        rgba = cv2.resize(rgba, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_LINEAR)
        a = rgba[..., 3:4].astype(float) / 255.0 * 0.55
        over = (img * (1 - a) + rgba[..., :3] * a).astype(np.uint8)
        path = out / f"camera_view_{tag}_render.png"
        cv2.imwrite(str(path), over[:, :, ::-1])
        written.append(str(path))
        tools.set_camera_view(False)
        shot(f"alternatives_{tag}.png")
        win.posing.select_joint("left_elbow")
        tools.mirror_pose()
        tools.set_camera_view(True)
        shot(f"mirrored_{tag}.png")
        tools.set_camera_view(False)
        win.actions["undo"].trigger()
        win.posing.select_joint(None)
    print(json.dumps({"written": written}))
    win.session.path = None
    win.worker.shutdown()
    return 0  # no close: it would ask whether to save the session


if __name__ == "__main__":
    raise SystemExit(main())
