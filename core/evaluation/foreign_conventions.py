"""``posetrace eval --foreign``: retargeting measured on skeletons of other conventions.

Each clip of the held-out subjects is written onto every synthetic convention of
:mod:`core.retarget.synthetic` (bones along local X, Mixamo's rest orientations and
vertical elbow hinges, Z up, metres, a ``Character1_`` prefix, CMU's names on another
skeleton, left and right swapped, a quadruped), read back as ``data build`` reads a
BVH, and compared with the proportion-free truth (the source's bone directions on the
character's bone lengths, :func:`core.retarget.synthetic.direction_truth`), joint
positions relative to the root.

The JSON (:func:`run_foreign_eval`), every length in cm:

* ``data``, ``subjects``, ``clips``, ``frames``: what was written (frames per convention).
* ``targets_cm``: ``{"mean": 1.0, "max": 3.0, "joints": ["wrist", "ankle"]}``, what an
  accepted convention must meet.
* ``conventions``: one entry per convention, in order:
  ``name``, ``note`` (what it is), ``rest_frame`` (``--rest-frame`` given, or null),
  ``expect`` (``accepted``: every clip converted within the targets, warnings allowed /
  ``warned``: every clip converted within them with a warning, or refused /
  ``refused``: every clip refused), ``result`` (``accepted``: converted, ``warned``: converted, every clip with a
  warning, ``refused``, or ``mixed``: some clips converted and some refused),
  ``clips_converted``, ``clips_refused``, ``clips_warned``,
  ``error_cm`` (``wrist``, ``ankle``, ``knee``: each ``{"mean", "max"}`` over every
  converted frame and both sides; null when nothing converted), ``within_target``
  (wrist and ankle mean and max within ``targets_cm``; null when nothing converted),
  ``refusals`` and ``warnings`` (message -> clips, the file name left out),
  ``calibration`` (what the reader said it calibrated on -> clips), ``as_expected``.
* ``summary``: ``as_expected`` and ``not_as_expected`` (convention names).
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np

from core.body.skeleton import Character
from core.data.dataset import TEST_SUBJECTS, PoseDatabase
from core.errors import DatasetError, MocapFormatError

TARGET_MEAN_CM = 1.0
TARGET_MAX_CM = 3.0
TARGET_JOINTS = ("wrist", "ankle")


def _clips(db: PoseDatabase, subjects: Sequence[str], max_frames: int | None) -> list:
    want = {str(s) for s in subjects}
    out = []
    for c in range(len(db.clip_names)):
        if str(db.clip_subjects[c]) not in want:
            continue
        idx = np.flatnonzero(db.clip == c)
        if len(idx) < 2:
            continue
        idx = idx[np.argsort(db.frame[idx], kind="stable")]
        if max_frames is not None:
            idx = idx[:max_frames]
        out.append((str(db.clip_names[c]), db.pose_vectors[idx].astype(float)))
    return out


def _message(exc_or_text, label: str) -> str:
    """A message without the clip's file name (so messages of many clips group)."""
    text = str(exc_or_text)
    if text.startswith(label + ": "):
        text = text[len(label) + 2 :]
    return re.sub(r"\bframe \d+\b", "frame N", text)


def _to_y_up(P: np.ndarray, up: str) -> np.ndarray:
    if up == "z":  # (x, y, z) -> (x, z, -y), as the reader turns a Z-up file
        return np.stack([P[..., 0], P[..., 2], -P[..., 1]], axis=-1)
    return P


def run_foreign_eval(
    db: PoseDatabase,
    ch: Character,
    *,
    subjects: Sequence[str] = TEST_SUBJECTS,
    max_frames: int | None = None,
    names: Sequence[str] | None = None,
    data_label: str = "",
    log: Callable[[str], None] | None = None,
) -> dict:
    """Every convention (or those ``names``) on every clip of ``subjects``: see the
    module docstring for the JSON."""
    from core.body.kinematics import forward_batch
    from core.mocap.bvh import bvh_world_transforms, parse_bvh
    from core.retarget.figures import figure_bvh
    from core.retarget.retarget import bvh_to_poses
    from core.retarget.synthetic import (
        CONVENTIONS,
        REPORTED_JOINTS,
        direction_truth,
        quadruped_bvh,
    )

    chosen = list(CONVENTIONS) if not names else list(names)
    unknown = [n for n in chosen if n not in CONVENTIONS]
    if unknown:
        raise DatasetError(
            f"--conventions: unknown {', '.join(unknown)} (known: {', '.join(CONVENTIONS)})"
        )
    clips = _clips(db, subjects, max_frames)
    if not clips:
        raise DatasetError(f"no clips of subjects {', '.join(subjects)} in the database")
    fps = float(db.fps or 30.0)
    rows = []
    for name in chosen:
        conv = CONVENTIONS[name]
        errs: dict[str, list[np.ndarray]] = {k: [] for k in REPORTED_JOINTS}
        refusals: Counter = Counter()
        warnings: Counter = Counter()
        calib: Counter = Counter()
        converted = refused = warned = frames = 0
        for k, (clip, X) in enumerate(clips):
            label = f"{clip.rsplit('/', 1)[-1].split('.')[0]}.bvh"
            if conv.figure is None:
                text = quadruped_bvh(len(X), fps, seed=k)
            else:
                text = figure_bvh(ch, X, conv.figure, fps=fps, seed=k)
            motion = parse_bvh(text, label)
            frames += motion.num_frames
            info: dict = {}
            try:
                Y, first = bvh_to_poses(motion, ch, rest_frame=conv.rest_frame, info=info)
            except MocapFormatError as exc:
                refused += 1
                refusals[_message(exc, label)] += 1
                continue
            converted += 1
            warned += bool(info.get("warnings"))
            for w in info.get("warnings", []):
                warnings[_message(w, label)] += 1
            calib[_message(info.get("rest", "?"), label)] += 1
            if conv.figure is None:
                continue
            P, _ = bvh_world_transforms(motion)
            truth = direction_truth(
                ch, conv.figure, _to_y_up(P, conv.figure.up), motion.skeleton.names
            )[first:]
            got = forward_batch(ch, Y)
            got = got - got[:, :1]
            for key, joints in REPORTED_JOINTS.items():
                js = [ch.joint_index(j) for j in joints]
                errs[key].append(100 * np.linalg.norm(got[:, js] - truth[:, js], axis=2).ravel())
        if log is not None:
            log(f"{name}: {converted} converted, {refused} refused")
        error = None
        within = None
        if any(len(v) for v in errs.values()):
            error = {}
            for key, v in errs.items():
                e = np.concatenate(v)
                error[key] = {"mean": round(float(e.mean()), 3), "max": round(float(e.max()), 2)}
            within = all(
                error[j]["mean"] <= TARGET_MEAN_CM and error[j]["max"] <= TARGET_MAX_CM
                for j in TARGET_JOINTS
            )
        if converted and refused:
            result = "mixed"
        elif refused:
            result = "refused"
        elif warned == converted:
            result = "warned"
        else:
            result = "accepted"
        if conv.expect == "accepted":
            ok = not refused and bool(within)
        elif conv.expect == "warned":
            ok = result == "refused" or (result == "warned" and bool(within))
        else:
            ok = result == "refused"
        rows.append(
            {
                "name": name,
                "note": conv.note,
                "rest_frame": conv.rest_frame,
                "expect": conv.expect,
                "result": result,
                "clips_converted": converted,
                "clips_refused": refused,
                "clips_warned": warned,
                "error_cm": error,
                "within_target": within,
                "refusals": dict(refusals.most_common()),
                "warnings": dict(warnings.most_common()),
                "calibration": dict(calib.most_common()),
                "as_expected": ok,
            }
        )
    return {
        "data": data_label,
        "subjects": list(subjects),
        "clips": len(clips),
        "frames": int(sum(len(X) for _, X in clips)),
        "truth": "the source's bone directions on the character's bone lengths, joint "
        "positions relative to the root",
        "targets_cm": {"mean": TARGET_MEAN_CM, "max": TARGET_MAX_CM, "joints": list(TARGET_JOINTS)},
        "conventions": rows,
        "summary": {
            "as_expected": [r["name"] for r in rows if r["as_expected"]],
            "not_as_expected": [r["name"] for r in rows if not r["as_expected"]],
        },
    }


def markdown_table(res: dict) -> str:
    """The ``eval --foreign`` table of ``docs/mocap.md``."""
    head = (
        "| convention | expected | result | clips converted / warned / refused | wrist mean / max cm "
        "| ankle mean / max cm | knee mean / max cm | as expected |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for r in res["conventions"]:
        e = r["error_cm"]

        def cell(k: str, e=e) -> str:
            return "" if e is None else f"{e[k]['mean']} / {e[k]['max']}"

        lines.append(
            f"| `{r['name']}` | {r['expect']} | {r['result']} | {r['clips_converted']} / "
            f"{r['clips_warned']} / {r['clips_refused']} | {cell('wrist')} | {cell('ankle')} | {cell('knee')} | "
            f"{'yes' if r['as_expected'] else 'no'} |"
        )
    return head + "\n".join(lines) + "\n"
