"""Build the shipped character (``resources/character.json``) from CMU data.

1. Rest geometry: average of the *training* subjects' ASF skeletons
   (:func:`core.body.skeleton.build_character`); test subjects never shape it.
2. Joint limits: convert all data onto that geometry, take the training poses and
   learn per-coordinate boxes (:func:`core.body.skeleton.limits_from_poses`).
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from core.body.kinematics import local_rotations_batch
from core.body.skeleton import Character, build_character, limits_from_poses
from core.data.dataset import TEST_SUBJECTS, build_database, subject_of, train_test_split
from core.errors import DatasetError, MocapFormatError
from core.geometry.rotations import nearest_rotation
from core.mocap.asf import parse_asf
from core.mocap.sources import iter_source_files
from core.retarget.retarget import project_local_rotations

LIMIT_PERCENTILES = (0.1, 99.9)
LIMIT_WIDEN = 0.1


def build_default_character(
    path: str | os.PathLike, fps: float = 30.0, progress: bool = False
) -> tuple[Character, dict]:
    asfs = []
    for f in iter_source_files(path, suffixes=(".asf",)):
        if subject_of(f.relpath) in TEST_SUBJECTS:
            continue
        try:
            asfs.append(parse_asf(f.text(), f.label))
        except MocapFormatError:
            continue
    if not asfs:
        raise DatasetError(f"{path}: no readable ASF skeletons of training subjects")
    ch0 = build_character(asfs)
    db, rep = build_database(path, ch0, fps=fps, progress=progress)
    train, _ = train_test_split(db)
    if len(train) == 0:
        raise DatasetError(f"{path}: no training poses")
    # zero rotation of each ball joint: the training data's mean local rotation
    A = local_rotations_batch(ch0, db.pose_vectors[train])
    joints = []
    for j, jt in enumerate(ch0.joints):
        if jt.kind == "ball":
            jt = replace(jt, zero=nearest_rotation(A[:, j].mean(axis=0)))
        joints.append(jt)
    centred = Character(joints, ch0.lower, ch0.upper, dict(ch0.provenance))
    Q = project_local_rotations(centred, A)
    lo, hi = limits_from_poses(Q, *LIMIT_PERCENTILES, widen=LIMIT_WIDEN)
    ch = Character(joints, lo, hi, dict(ch0.provenance))
    ch.provenance.update(
        {
            "limits": f"percentiles {LIMIT_PERCENTILES} of {len(train)} training poses at "
            f"{fps:g} fps, widened by {LIMIT_WIDEN:g} x range (at least 3 degrees)",
            "test_subjects": list(TEST_SUBJECTS),
            "asf_files": len(asfs),
            "zero_rotations": "ball joints: mean local rotation of the training poses",
            "frames_implausible_dropped": rep.frames_implausible,
        }
    )
    summary = {
        "asf_files": len(asfs),
        "joints": ch.n_joints,
        "coordinates": ch.n_coords,
        "training_poses": int(len(train)),
        "clips_failed": len(rep.clips_failed),
        "frames_implausible_dropped": rep.frames_implausible,
        "rest_height_m": round(ch.rest_height(), 4),
        "limit_range_deg_median": round(float(np.degrees(np.median(hi - lo))), 1),
    }
    return ch, summary
