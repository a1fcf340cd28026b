"""The proportions picture: a chibi figurine's render, its skeleton fitted from 14
clicks drawn over it, and the fitted figure in the 3D view; beside it, what the
standard adult makes of the same clicks.

``python -m docs.tools.proportions_example --data poses.npz -o docs/images/proportions_chibi.png``
takes one rendered-truth case of ``posetrace eval --proportions`` (held-out pose,
proportions drawn from the chibi preset's prior), solves its clicks twice (the
standard adult; the chibi preset with Fit proportions), and prints the numbers shown.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from core.body import kinematics as K
from core.body.proportions import Proportions, scale_errors, standing_height
from core.body.skeleton import default_character
from core.geometry.camera import OrbitCamera
from core.geometry.metrics import pa_mpjpe


def _label(img: np.ndarray, lines: list[str]) -> None:
    import cv2

    w = max(cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)[0][0] for t in lines)
    cv2.rectangle(img, (4, 4), (16 + w, 12 + 24 * len(lines)), (255, 255, 255), -1)
    for k, text in enumerate(lines):
        cv2.putText(
            img,
            text,
            (10, 24 + 24 * k),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6,
            (30, 30, 30),
            1,
            cv2.LINE_AA,
        )


def _fit_height(img: np.ndarray, h: int) -> np.ndarray:
    import cv2

    s = h / img.shape[0]
    return cv2.resize(img, (int(round(img.shape[1] * s)), h), interpolation=cv2.INTER_AREA)


def proportions_picture(data: str, output: str, case: int = 0, preset: str = "chibi") -> dict:
    import cv2

    from app.render.render3d import SkeletonRenderer
    from app.render.sample_photo import render_mannequin
    from core.data.dataset import PoseDatabase
    from core.evaluation.proportions import SEEN, cases, clicks
    from core.photo.plot import draw_pose
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.solve.solver import Solver

    ch = default_character()
    prior = load_prior(resource_path(DEFAULT_PRIOR))
    c = cases(PoseDatabase.load(data), ch, preset, 20)[case]  # one of the eval's 20
    truth_fig = c.figure(ch)
    photo = render_mannequin(truth_fig, c.x, c.camera)[:, :, ::-1].copy()  # BGR
    solver = Solver(ch, prior)
    panels, info = [], {"preset": preset, "case": case, "pose_index": c.pose_index}
    P_true = K.joint_positions(truth_fig, c.x)
    for mode in ("adult", "fit"):
        cs, y = clicks(c, ch)
        if mode == "fit":
            cs.set_proportions(Proportions.from_preset(preset, fit=True))
        r = solver.solve(cs)
        fig = r.character(ch)
        img = photo.copy()
        for u, v in y:
            cv2.circle(img, (int(u), int(v)), 6, (60, 200, 60), -1, cv2.LINE_AA)
        draw_pose(img, fig, r.x, c.camera, 3)
        P = K.point_positions(fig, r.x, K.compile_points(fig, list(_clicked())))
        rep = float(np.linalg.norm(c.camera.project(P) - y, axis=1).mean())
        pa = 100 * pa_mpjpe(K.joint_positions(fig, r.x), P_true)
        errs = scale_errors(r.proportions or Proportions(), c.truth, list(SEEN))
        name = "standard adult" if mode == "adult" else f"{preset} + Fit proportions"
        heads = (r.proportions or Proportions()).heads_tall(ch)
        _label(
            img,
            [
                name,
                f"reprojection {rep:.1f} px, PA-MPJPE {pa:.1f} cm",
                f"scale error (median) {np.median(list(errs.values())):.1f}%, {heads:.1f} heads",
            ],
        )
        # the fitted figure in the 3D view, from the side of the photo camera
        target = K.joint_positions(fig, r.x).mean(0)
        eye = -c.camera.R.T @ c.camera.t
        d = eye - target
        az = float(np.degrees(np.arctan2(d[0], d[2]))) + 60.0
        dist = 2.6 * standing_height(fig)
        rend = SkeletonRenderer(fig, 480, photo.shape[0])
        try:
            view = rend.render(r.x, OrbitCamera(az, 12.0, dist, tuple(target)))[:, :, ::-1].copy()
        finally:
            rend.close()
        _label(view, ["3D view (60 degrees round)"])
        panels += [img, view]
        info[mode] = {
            "reproj_px": round(rep, 3),
            "pa_mpjpe_cm": round(pa, 2),
            "scale_error_pct_median": round(float(np.median(list(errs.values()))), 2),
            "heads_tall": round(heads, 2),
        }
    info["truth_heads_tall"] = round(c.truth.heads_tall(ch), 2)
    h = photo.shape[0]
    canvas = np.concatenate([_fit_height(p, h) for p in panels], axis=1)
    canvas = _fit_height(canvas, 520) if h > 520 else canvas
    if not cv2.imwrite(output, canvas):
        raise SystemExit(f"{output}: cannot write the picture")
    info["png"] = output
    return info


def _clicked():
    from core.body.skeleton import PHOTO_JOINTS

    return PHOTO_JOINTS


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="pose database .npz (posetrace data build)")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    ap.add_argument("--case", type=int, default=0, help="which rendered-truth case")
    ap.add_argument("--preset", default="chibi", choices=["child", "heroic", "chibi"])
    args = ap.parse_args(argv)
    print(json.dumps(proportions_picture(args.data, args.output, args.case, args.preset)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
