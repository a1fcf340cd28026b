"""The measurements behind the mismatch photo case (core.evaluation.mismatch).

``python -m docs.tools.mismatch_spread ANNOTATIONS.json CMU [--data poses.npz] [--n 2000]``
prints, as JSON:

* ``labels``: the spread (1.4826 x the median absolute deviation, robust to the odd label)
  of the scale-free ratios of :mod:`docs.tools.landmark_fit` (crown / torso, upper neck /
  crown, hip width / shoulder width, thigh / torso) over the real labelled people of
  ``ANNOTATIONS.json``, beside the same ratios of synthetic clicks of training poses
  (subjects neither validation nor test, random photo cameras, the honest case's 3 px
  noise, no swaps): the honest case's clicks, and the mismatch case's clicks with its
  person and annotators but without a capture system's definitions (those are what the
  labels of people cannot show; they are sized by the floor instead);
* ``asf``: across the CMU subjects' ASF skeletons, the spread (degrees, root mean square
  about the mean direction) of each bone's direction that varies (the clavicles, the
  pelvis, the spine; every limb bone has one direction), and the left / right
  correlation of the clavicles' and the pelvis' deviations (mirrored);
* ``arm_elevation_deg``: the percentiles of the humerothoracic elevation over database
  poses (the girdle's rest, ``MismatchConfig.girdle_rest_deg``).
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np


def _raw_ratios(records: list[dict]) -> dict[str, list[float]]:
    from docs.tools.landmark_fit import ratio_values

    return ratio_values(records)


def _spread(v) -> dict:
    a = np.asarray(v, dtype=float)
    mad = 1.4826 * float(np.median(np.abs(a - np.median(a))))
    return {"spread": round(mad, 3), "median": round(float(np.median(a)), 3), "n": int(a.size)}


def _records(cases) -> list[dict]:
    from core.body.skeleton import LABELLED_JOINTS

    rename = {"neck": "upper_neck"}
    return [
        {
            "joints": {
                rename.get(n, n): [float(u), float(v), 1]
                for n, (u, v) in zip(LABELLED_JOINTS, c.clicks, strict=True)
            }
        }
        for c in cases
    ]


def measure(annotations: str | Path, cmu: str | Path, data: str | Path | None, n: int) -> dict:
    from core.body.skeleton import default_character
    from core.data.dataset import load_or_build, train_test_split
    from core.data.subjects import load_subject_characters
    from core.evaluation import mismatch as MM
    from core.evaluation import photo as EP
    from core.evaluation.evaluate import VALIDATION_SUBJECTS

    ch = default_character()
    out: dict = {"labels": {}}
    real = _raw_ratios(json.loads(Path(annotations).read_text()))
    db = load_or_build(str(data or cmu), ch, fps=30.0, progress=False)
    train, _ = train_test_split(db)
    subjects = sorted(set(db.subjects[train].tolist()) - set(VALIDATION_SUBJECTS))
    sk = load_subject_characters(cmu, subjects, ch)
    idx = train[np.isin(db.subjects[train], sorted(sk))]
    idx = np.sort(np.random.default_rng(5).choice(idx, min(n, len(idx)), replace=False))
    X, subj = db.pose_vectors[idx], db.subjects[idx]
    cfg = EP.HonestConfig(swap_prob=0.0)
    person = replace(MM.MISMATCH, system_scale=0.0)
    synth = {
        "honest_clicks": _raw_ratios(_records(EP.make_cases(ch, X, subj, sk, 0, cfg))),
        "mismatch_person_clicks": _raw_ratios(
            _records(MM.make_cases(ch, X, subj, sk, 0, cfg, person))
        ),
    }
    for k, v in real.items():
        out["labels"][k] = {"real": _spread(v)} | {s: _spread(r[k]) for s, r in synth.items()}
    out["asf"] = _asf_spread(ch, cmu)
    th = [MM.arm_elevation_deg(ch, x, s) for x in X[: min(len(X), 3000)] for s in "lr"]
    out["arm_elevation_deg"] = {
        f"p{q}": round(float(np.percentile(th, q)), 1) for q in (10, 25, 50, 75, 90)
    }
    return out


def _asf_spread(ch, cmu) -> dict:
    from core.data.dataset import subject_of
    from core.data.subjects import subject_character
    from core.errors import MocapFormatError
    from core.mocap.asf import parse_asf
    from core.mocap.sources import iter_source_files

    bodies = {}
    for f in iter_source_files(cmu, suffixes=(".asf",)):
        s = subject_of(f.relpath)
        if s not in bodies:
            try:
                bodies[s] = subject_character(ch, parse_asf(f.text(), f.label), s)
            except MocapFormatError:
                continue
    B = np.array([[j.bone for j in b.joints] for b in bodies.values()])
    L = np.linalg.norm(B, axis=2)
    dirs = {}
    for j, jt in enumerate(ch.joints):
        if L[:, j].mean() < 1e-6:
            continue
        d = B[:, j] / L[:, j : j + 1]
        m = d.mean(0) / np.linalg.norm(d.mean(0))
        ang = np.degrees(np.arccos(np.clip(d @ m, -1.0, 1.0)))
        rms = float(np.sqrt(np.mean(ang**2)))
        if rms > 0.1:
            dirs[jt.name] = {
                "direction_deg": round(rms, 2),
                "length_cm": round(100 * L[:, j].mean(), 2),
            }
    corr = {}
    mirror = np.array([-1.0, 1.0, 1.0])
    for a in ("clavicle", "hipjoint"):
        ja, jb = ch.joint_index("l" + a), ch.joint_index("r" + a)
        A = B[:, ja] / L[:, ja : ja + 1]
        C = B[:, jb] * mirror / L[:, jb : jb + 1]
        A, C = A - A.mean(0), C - C.mean(0)
        corr[a] = round(float((A * C).sum() / np.sqrt((A * A).sum() * (C * C).sum())), 3)
    return {"subjects": len(bodies), "bones": dirs, "left_right_correlation": corr}


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m docs.tools.mismatch_spread")
    p.add_argument("annotations")
    p.add_argument("cmu", help="the CMU folder (its ASF skeletons)")
    p.add_argument("--data", help="the pose database (default: built from CMU)")
    p.add_argument("--n", type=int, default=2000, help="synthetic clicks (training poses)")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    print(json.dumps(measure(a.annotations, a.cmu, a.data, a.n), indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
