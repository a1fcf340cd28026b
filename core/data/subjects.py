"""Each motion-capture subject's own skeleton, as a :class:`~core.body.skeleton.Character`.

The shipped character has the *average* proportions of the training subjects, and
every pose of the database is stored as joint coordinates on it. A person in a
photo has their own proportions. The CMU data records each subject on the
skeleton of that subject's ASF file, so :func:`subject_character` rebuilds that
skeleton with the character's joints, coordinates, frames, zero rotations and
limits: the same joint coordinates then give the pose *as the mocap recorded it*
(bone directions and lengths of the subject's ASF, in metres). The honest photo
case of ``posetrace eval`` (:mod:`core.evaluation.photo`) draws its test poses on these.

Subjects without an ASF file (the BVH conversions: 12, 13, 60, 61, 94) have no
skeleton of their own here; :func:`load_subject_characters` says which were found.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.body.skeleton import Character
from core.errors import DatasetError, MocapFormatError
from core.mocap.asf import AsfSkeleton, parse_asf

CACHE_VERSION = 1


def subject_character(ch: Character, asf: AsfSkeleton, subject: str = "") -> Character:
    """``ch`` with the bones of ``asf`` (direction x length, metres): same joints, names,
    coordinates, DOF frames, zero rotations and limits, so a pose vector means the same
    local rotations on both. Raises :class:`MocapFormatError` when a bone is missing or
    its DOF frame differs from the character's (the coordinates would mean other
    rotations)."""
    bone: dict[str, np.ndarray] = {}
    for jt in ch.joints:
        if jt.parent < 0:
            bone[jt.name] = np.zeros(3)
            continue
        b = asf.bones.get(jt.name)
        if b is None:
            raise MocapFormatError(f"bone {jt.name!r} missing", asf.source)
        if np.abs(b.axis_matrix(asf.angle_degrees) - jt.frame).max() > 1e-6:
            raise MocapFormatError(f"bone {jt.name!r}: axis frame differs", asf.source)
        bone[jt.name] = np.asarray(b.direction, float) * b.length * asf.metres_per_unit
    joints = [
        replace(
            jt,
            offset=bone[ch.joints[jt.parent].name].copy() if jt.parent >= 0 else np.zeros(3),
            bone=bone[jt.name].copy(),
        )
        for jt in ch.joints
    ]
    prov = {"rest_geometry": f"subject {subject or asf.name}'s ASF ({asf.source})"}
    return Character(joints, ch.lower.copy(), ch.upper.copy(), prov)


def _cache_key(path: Path, subjects: tuple[str, ...], ch: Character) -> str:
    h = hashlib.sha256()
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    for f in files:
        if f.is_file():
            st = f.stat()
            h.update(f"{f}:{st.st_size}:{st.st_mtime_ns}".encode())
    h.update(",".join(subjects).encode())
    h.update(json.dumps(ch.to_dict(), sort_keys=True).encode())
    h.update(str(CACHE_VERSION).encode())
    return h.hexdigest()[:16]


def load_subject_characters(
    path: str | os.PathLike, subjects: Iterable[str], ch: Character
) -> dict[str, Character]:
    """The own skeleton of every subject in ``subjects`` that has an ASF file under
    ``path`` (a file, folder or archive, as :mod:`core.mocap.sources` reads). Cached
    (``core.data.dataset.cache_dir()/subjects``): reading the archive takes a while."""
    from core.data.dataset import cache_dir, subject_of
    from core.mocap.sources import iter_source_files

    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{path}: no such file or folder (the CMU ASF skeletons)")
    want = tuple(sorted({str(s) for s in subjects}))
    cache = cache_dir() / "subjects" / f"{_cache_key(p, want, ch)}.json"
    if cache.is_file():
        try:
            d = json.loads(cache.read_text())
            return {s: Character.from_dict(v, str(cache)) for s, v in d.items()}
        except (OSError, ValueError, DatasetError):
            pass  # a broken cache entry is rebuilt
    out: dict[str, Character] = {}
    for f in iter_source_files(p, suffixes=(".asf",)):
        s = subject_of(f.relpath)
        if s not in want or s in out:
            continue
        try:
            out[s] = subject_character(ch, parse_asf(f.text(), f.label), s)
        except MocapFormatError:
            continue
    from core.util.fileio import atomic_write_text

    cache.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(cache, json.dumps({s: c.to_dict() for s, c in out.items()}))
    return out


def default_asf_source(db_provenance: dict | None = None) -> Path | None:
    """Where the CMU ASF skeletons are: the pose database's recorded source if it
    exists (relative to the working directory or to the repository, where
    ``posetrace data build`` records it from), else :func:`core.resources.data_dir`'s
    ``cmu``."""
    from core.resources import data_dir

    cands = []
    src = (db_provenance or {}).get("source")
    if src:
        cands += [Path(src), Path(__file__).resolve().parents[2] / src]
    cands.append(data_dir("cmu"))
    return next((c for c in cands if c.exists()), None)


__all__ = ["default_asf_source", "load_subject_characters", "subject_character"]


def spread_from_data(path: str | os.PathLike, test_subjects: Iterable[str] | None = None) -> dict:
    """:func:`measure_spread` over the training subjects' ASF files of a CMU folder or
    archive (the test subjects are left out, as everywhere)."""
    from core.body.proportions import measure_spread
    from core.data.dataset import TEST_SUBJECTS, subject_of
    from core.mocap.sources import iter_source_files

    test = set(TEST_SUBJECTS if test_subjects is None else test_subjects)
    asfs, names = [], []
    for f in iter_source_files(path, suffixes=(".asf",)):
        subj = subject_of(f.relpath)
        if subj in test:
            continue
        try:
            asfs.append(parse_asf(f.text(), f.label))
        except MocapFormatError:
            continue
        names.append(subj)
    order = np.argsort(names)
    return measure_spread([asfs[i] for i in order], [names[i] for i in order])
