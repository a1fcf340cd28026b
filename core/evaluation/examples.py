"""Reproducible example pictures: ``posetrace example hypotheses -o out.png``.

The depth-ambiguity example: held-out poses are seen by random photo cameras, the
14 joints a person would click become 2D constraints, and the solver returns its
three best distinct minima; the picture shows the case (among ``n_candidates``)
whose first two hypotheses differ most in 3D while both fit the clicks within 2 px.
"""

from __future__ import annotations

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, Character
from core.data.dataset import PoseDatabase, train_test_split
from core.evaluation.evaluate import random_camera
from core.geometry.metrics import mpjpe
from core.photo.plot import solutions_png
from core.solve.constraints import ConstraintSet, Point2D
from core.solve.solver import Solver


def hypotheses_example(
    path: str, ch: Character, db: PoseDatabase, prior, seed: int = 5, n_candidates: int = 40
) -> dict:
    _, test = train_test_split(db)
    rng = np.random.default_rng(seed)
    idx = rng.choice(test, min(n_candidates, len(test)), replace=False)
    pts = K.compile_points(ch, list(PHOTO_JOINTS))
    solver = Solver(ch, prior)
    best = None
    for i in idx:
        x = db.pose_vectors[i]
        cam = random_camera(rng, x, ch)
        y = cam.project(K.point_positions(ch, x, pts))
        cs = ConstraintSet(ch, cameras={"photo": cam})
        for n, t in zip(PHOTO_JOINTS, y, strict=True):
            cs.add(Point2D(point=n, target=t, camera="photo", sigma=1.0))
        hyps = solver.solve(cs, hypotheses=3).hypotheses
        if len(hyps) < 2:
            continue
        rep = [float(np.abs(cam.project(K.point_positions(ch, h.x, pts)) - y).max()) for h in hyps]
        if rep[0] < 2 and rep[1] < 2:
            d = mpjpe(K.joint_positions(ch, hyps[0].x), K.joint_positions(ch, hyps[1].x))
            if best is None or d > best[0]:
                best = (d, int(i), cam, y, hyps, x, rep)
    if best is None:
        raise RuntimeError("no candidate pose had two hypotheses fitting the clicks")
    d, i, cam, y, hyps, x, rep = best
    labels = ["ground truth (held out)"] + [
        f"#{k + 1} E={h.energy:.1f} reproj {rep[k]:.1f}px" for k, h in enumerate(hyps)
    ]
    solutions_png(path, ch, [x] + [h.x for h in hyps], cam, y, labels)
    G = K.joint_positions(ch, x)
    return {
        "clip": str(db.clip_names[db.clip[i]]),
        "first_two_differ_cm": round(100 * d, 1),
        "reprojection_max_px": [round(v, 2) for v in rep],
        "energies": [round(h.energy, 2) for h in hyps],
        "starts": [h.start for h in hyps],
        "error_vs_truth_cm": [round(100 * mpjpe(K.joint_positions(ch, h.x), G), 1) for h in hyps],
        "png": str(path),
    }


def honest_example(
    path: str,
    ch: Character,
    db: PoseDatabase,
    prior,
    skeletons: dict[str, Character],
    seed: int = 3,
    n_candidates: int = 9,
) -> dict:
    """Three poses of the honest photo case (:mod:`core.evaluation.photo`: held-out subjects
    on their own skeletons, annotator clicks with noise, the photo's default camera),
    solved as ``posetrace solve`` does (10 starts, depth flips, adult proportions
    fitted): the best, the median and the worst of ``n_candidates`` by the first
    hypothesis' PA-MPJPE, each as the photo (clicks green, truth grey) over a side view
    (the truth aligned onto the pose)."""
    from dataclasses import replace

    from core.evaluation import photo as EP
    from core.evaluation.evaluate import EvalConfig, honest_poses, split_poses, thorough_options
    from core.photo.plot import write_png

    if not skeletons:
        raise RuntimeError("the honest example needs the test subjects' ASF skeletons (--asf)")
    cfg = EvalConfig(n_test=n_candidates, seed=seed)
    _, test = split_poses(cfg, db)
    X, subj = honest_poses(cfg, db, test, skeletons)
    cases = EP.make_cases(ch, X, subj, skeletons, seed, cfg.honest)
    hc = replace(cfg.honest, fit_proportions=cfg.honest.solve_fit_proportions)
    solver = Solver(ch, prior, thorough_options(cfg))
    rows = []
    for case in cases:
        r = solver.solve(EP.clicks(ch, case, hc), hypotheses=3)
        best = (r.hypotheses or [r])[0]
        fig = best.character(ch)
        rows.append((EP.score_cm(fig, best.x, case), case, best, fig))
    rows.sort(key=lambda t: t[0])
    picked = [rows[0], rows[len(rows) // 2], rows[-1]]
    images, out = [], []
    for what, (err, case, res, fig) in zip(("best", "median", "worst"), picked, strict=True):
        floor = EP.floor_cm(ch, case, fit=True)
        label = f"{what}: subject {case.subject}, {err:.1f} cm (floor {floor:.1f})"
        images.append(
            EP.case_image(ch, case, [res.x], [label], skeletons[case.subject], figures=[fig])
        )
        out.append(
            {
                "which": what,
                "subject": case.subject,
                "pa_mpjpe_cm": round(err, 2),
                "floor_cm": round(floor, 2),
                "swapped": [list(p) for p in case.swapped],
                "image": [case.true_camera.width, case.true_camera.height],
            }
        )
    write_png(path, np.hstack(images))
    return {
        "cases": out,
        "candidates_pa_mpjpe_cm": [round(t[0], 2) for t in rows],
        "png": str(path),
    }
