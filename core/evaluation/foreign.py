"""Foreign motion capture as a test set: ``posetrace eval --test-data PATH``.

``--data`` gives the pose database the priors are trained on (its training subjects,
as always); ``--test-data`` gives the poses they are evaluated on instead of the
database's held-out subjects: a pose database, or any mocap file, folder or archive
(foreign BVH skeletons retargeted as ``data build`` does). Every pose of the test
data is a candidate, whatever its subject.

There is no foreign capture in the project's data, so :func:`write_foreign_set` makes
one from held-out CMU motion: each clip written onto a foreign figure
(:mod:`core.retarget.figures`), which reading back (:func:`core.retarget.retarget.bvh_to_poses`)
turns into character poses again, with what the figure could not hold lost on the way
(``docs/mocap.md``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path, PurePosixPath

import numpy as np

from core.body.skeleton import Character
from core.data.dataset import PoseDatabase, load_or_build
from core.errors import DatasetError


def external_test_poses(
    path: str | os.PathLike,
    ch: Character,
    *,
    fps: float = 30.0,
    joint_map=None,
    rest_frame: int | str | None = None,
    progress: bool = False,
) -> tuple[np.ndarray, dict]:
    """Every pose (N, 6+D) of a pose database or mocap path, and what it was made of."""
    poses, _, info = external_test_set(
        path, ch, fps=fps, joint_map=joint_map, rest_frame=rest_frame, progress=progress
    )
    return poses, info


def external_test_set(
    path: str | os.PathLike,
    ch: Character,
    *,
    fps: float = 30.0,
    joint_map=None,
    rest_frame: int | str | None = None,
    progress: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Every pose (N, 6+D) of a pose database or mocap path, each pose's subject (N,)
    where the source names one (else ""), and what it was made of."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"--test-data: {p}: no such file or folder")
    db = load_or_build(
        p, ch, fps=fps, progress=progress, joint_map=joint_map, rest_frame=rest_frame
    )
    if db.poses.ndim != 2 or db.poses.shape[1] != ch.n_coords:
        raise DatasetError(f"--test-data: {p}: poses are not of this character")
    if len(db) == 0:
        raise DatasetError(f"--test-data: {p}: no poses")
    skeletons: dict[str, int] = {}
    for s in db.clip_skeletons.tolist():
        skeletons[s or "unknown"] = skeletons.get(s or "unknown", 0) + 1
    info = {
        "test_data": str(path),
        "clips": int(len(db.clip_names)),
        "poses": int(len(db)),
        "fps": db.fps,
        "skeletons": dict(sorted(skeletons.items())),
    }
    return db.pose_vectors.astype(float), np.asarray(db.subjects, dtype=str), info


def write_foreign_set(
    db: PoseDatabase,
    ch: Character,
    figure,
    out: Path,
    *,
    subjects: Sequence[str] | None = None,
    max_clips: int | None = None,
    log: Callable[[str], None] | None = None,
    poses_out: Path | None = None,
) -> dict:
    """Write ``db``'s clips (of ``subjects``) onto ``figure``, one BVH each in ``out``, read
    each back, and report the round trip (cm per joint, over every frame and joint).

    ``poses_out``: also save the poses read back as a pose database, clip by clip in
    ``db``'s order, so its poses are those of ``db``'s held-out subjects in the same order:
    ``eval --test-data`` on it then draws the same poses as ``eval`` on ``db`` (a paired
    comparison)."""
    from core.body.kinematics import forward_batch
    from core.mocap.bvh import parse_bvh
    from core.retarget.figures import figure_bvh
    from core.retarget.retarget import bvh_to_poses

    clips = np.arange(len(db.clip_names))
    if subjects:
        wanted = {str(s) for s in subjects}
        present = set(db.clip_subjects.tolist())
        missing = sorted(wanted - present)
        if missing:
            raise DatasetError(
                f"--subjects: no clips of subject {', '.join(missing)} in the database"
            )
        clips = clips[np.isin(db.clip_subjects, sorted(wanted))]
    clips = [c for c in clips if np.any(db.clip == c)]
    if max_clips is not None:
        clips = clips[: max(0, max_clips)]
    if not clips:
        raise DatasetError("no clips to write")
    out.mkdir(parents=True, exist_ok=True)
    from core.util.fileio import atomic_write_text

    errs, frames, used = [], 0, set()
    kept: list[tuple[int, str, np.ndarray, np.ndarray, str]] = []
    for n, c in enumerate(clips):
        idx = np.flatnonzero(db.clip == c)
        idx = idx[np.argsort(db.frame[idx], kind="stable")]
        X = db.pose_vectors[idx].astype(float)
        stem = PurePosixPath(str(db.clip_names[c])).stem
        name = stem
        k = 2
        while name in used:
            name, k = f"{stem}-{k}", k + 1
        used.add(name)
        text = figure_bvh(ch, X, figure, fps=db.fps or 30.0, seed=n)
        target = out / f"{name}.bvh"
        atomic_write_text(target, text)
        info: dict = {}
        Y, first = bvh_to_poses(parse_bvh(text, str(target)), ch, info=info)
        Y = Y[len(Y) - len(X) :]
        d = np.linalg.norm(forward_batch(ch, X) - forward_batch(ch, Y), axis=2)
        kept.append((c, f"{name}.bvh", Y, db.frame[idx], info.get("scheme", "")))
        errs.append(d)
        frames += len(X)
        if log is not None:
            log(f"{target.name}: {len(X)} frames, read back mean {100 * d.mean():.2f} cm")
    if poses_out is not None:
        rb = PoseDatabase(
            poses=np.concatenate([Y[:, 6:] for _, _, Y, _, _ in kept]),
            root=np.concatenate([Y[:, :6] for _, _, Y, _, _ in kept]),
            clip=np.concatenate([np.full(len(Y), i) for i, (_, _, Y, _, _) in enumerate(kept)]),
            frame=np.concatenate([f for _, _, _, f, _ in kept]),
            clip_names=np.array([n for _, n, _, _, _ in kept], dtype=str),
            clip_subjects=np.array([db.clip_subjects[c] for c, *_ in kept], dtype=str),
            clip_formats=np.array(["bvh"] * len(kept), dtype=str),
            clip_source_fps=np.full(len(kept), db.fps or 30.0),
            fps=db.fps,
            coordinate_names=np.asarray(db.coordinate_names, dtype=str),
            provenance={"foreign_figure": figure.name, "written_from": "a pose database"},
            clip_skeletons=np.array([k for *_, k in kept], dtype=str),
        )
        rb.save(poses_out)
    e = 100 * np.concatenate([d.ravel() for d in errs])
    per_pose = 100 * np.concatenate([d.mean(axis=1) for d in errs])
    return {
        "figure": figure.name,
        "note": figure.note,
        "output": str(out),
        "clips": len(clips),
        "frames": int(frames),
        "roundtrip_cm": {
            "mean": round(float(e.mean()), 3),
            "median": round(float(np.median(e)), 3),
            "p95": round(float(np.percentile(e, 95)), 3),
            "max": round(float(e.max()), 2),
            "pose_mean_p95": round(float(np.percentile(per_pose, 95)), 3),
        },
    }
