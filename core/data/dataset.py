"""The pose database: every readable mocap clip as character poses, with subject ids.

``build_database(path)`` reads a file, folder or archive (see
:mod:`core.mocap.sources`), converts each clip to the character
(:mod:`core.retarget.retarget`), resamples it to a common frame rate and stacks the
poses into one matrix (N x D) plus root trajectories, subject ids and clip names.
Unreadable clips are reported with the reason and skipped; they still count in
the report. The result is saved as ``.npz`` (``allow_pickle=False``).

Subjects. Evaluation splits by subject (never evaluate on a subject the prior was
trained on). Subject ids come only from names that say who was captured: CMU file
names (``NN_TT.*`` is subject NN), the CMU groups of ``../shared/data/cmu``
documented in its README (``salsa_01..15`` are subject 60 and ``salsa_16..30``
subject 61, ``indian_XX`` is subject 94, the golf swing is (probably) subject 64;
for CMU's own formats only), and file names with ``subjectN``, ``actorN`` or
``performerN`` in them. Any other clip has no subject (``""``): it is never a test
subject and ``data stats`` does not count it as one (a folder's name is not a person).

Skeletons. Each clip records the skeleton it was read from (``clip_skeletons``):
``cmu-asf``, ``cmu-mb2``, ``cmu-daz``, ``posetrace``, or a naming scheme of
:mod:`core.retarget.schemes` (``mixamo``, ``unreal``, ...), ``map`` for a joint mapping
file's.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from core.body.skeleton import Character
from core.errors import DatasetError, MocapFormatError
from core.mocap.sources import SourceFile, iter_source_files
from core.util.fileio import atomic_open

FORMAT_VERSION = 1
#: Bumped whenever converting the same files gives different poses, so cached databases
#: are rebuilt (2: a subject's root path is scaled by its leg length; 3: AMC rotations are
#: read in the subject's own ASF axis frames, ASF pairing independent of archive order;
#: 4: foreign BVH skeletons are retargeted, subjects only where a name says so).
CONVERTER_VERSION = 4

#: Held-out subjects of every evaluation (never trained on). Chosen for variety:
#: 02 walk/run/jump/punch/swordplay, 13 jumps/reaching/everyday (a Daz BVH, so the
#: BVH path is evaluated too), 17 stealthy walk/boxing, 86 long mixed sequences
#: (jumps, kicks, punches, sitting), 131 hops/jumps/stylised walks. About 10% of
#: the frames.
TEST_SUBJECTS: tuple[str, ...] = ("02", "13", "17", "86", "131")

#: CMU capture rate; AMC files carry no rate.
AMC_FPS = 120.0
#: Per-file frame-rate corrections documented in the data's README: the salsa takes
#: were captured at 60 Hz although their BVH header says 1/120 s.
FPS_OVERRIDES: tuple[tuple[str, float], ...] = ((r"(^|/)salsa_\d+\.bvh$", 60.0),)

_NUMBERED = re.compile(r"^(\d+)_(\d+)$")
_NAMED_SUBJECT = re.compile(r"(?:^|[^a-z])(subject|actor|performer)[ _-]?(\d+)(?:[^0-9]|$)")
#: Clip formats of CMU's own data (their file names follow CMU's conventions).
CMU_FORMATS = ("amc", "bvh-daz", "bvh-motionbuilder")


def subject_of(relpath: str, fmt: str | None = None) -> str:
    """Subject id of a clip from its path, ``""`` when nothing names one (see the
    module docstring). ``fmt``: the clip's format; CMU's named groups (salsa, indian,
    golf, a bare number) count only for CMU's formats (or when ``fmt`` is None)."""
    p = PurePosixPath(relpath)
    stem = p.stem.lower()
    m = _NUMBERED.match(stem)
    if m:
        return f"{int(m.group(1)):02d}"
    if fmt is None or fmt in CMU_FORMATS:
        m = re.match(r"^salsa_(\d+)$", stem)
        if m:
            return "60" if int(m.group(1)) <= 15 else "61"
        if stem.startswith("indian_"):
            return "94"
        if stem.startswith("golf"):
            return "64"
        if re.fullmatch(r"\d+", stem):
            return f"{int(stem):02d}"
    m = _NAMED_SUBJECT.search(stem)
    if m:
        return f"{m.group(1)}{int(m.group(2))}"
    return ""


def fps_override(relpath: str) -> float | None:
    for pattern, fps in FPS_OVERRIDES:
        if re.search(pattern, relpath):
            return fps
    return None


# --- clip listing and statistics --------------------------------------------------------


@dataclass
class ClipInfo:
    name: str  # path relative to the opened root
    label: str  # what messages show (file or archive:member)
    subject: str
    fmt: str  # amc | bvh-motionbuilder | bvh-daz | bvh
    frames: int  # as stored in the file
    fps: float
    error: str | None = None
    skeleton: str = ""  # cmu-asf, or the BVH skeleton's naming (core.retarget.schemes)

    @property
    def seconds(self) -> float:
        return self.frames / self.fps if self.fps > 0 else 0.0


_BVH_FRAMES = re.compile(rb"Frames:\s*(\d+)")
_BVH_TIME = re.compile(rb"Frame\s+Time:\s*([0-9.eE+-]+)[^\n]*")
_FRAME_LINE = re.compile(rb"(?m)^[ \t]*[^\s]")
_CHANNELS = re.compile(rb"CHANNELS[ \t]+0*[1-9]")


def bvh_flavour(text_head: bytes | str) -> str:
    """Which CMU conversion a BVH is, from its joint names (posetrace's own exports share
    MotionBuilder's names but have no ``LeftFingerBase``: plain "bvh")."""
    head = text_head if isinstance(text_head, bytes) else text_head.encode()
    if b"LHipJoint" in head and b"LowerBack" in head and b"LeftFingerBase" in head:
        return "bvh-motionbuilder"
    if b"abdomen" in head and (b"lButtock" in head or b"lThigh" in head):
        return "bvh-daz"
    return "bvh"


_BVH_JOINT = re.compile(rb"(?m)^[ \t]*(?:ROOT|JOINT)[ \t]+([^\r\n{]+)")


def bvh_skeleton_name(head: bytes) -> str:
    """The skeleton a BVH's joint names say it is (from the first bytes of the file):
    ``cmu-mb2``, ``cmu-daz``, ``posetrace`` or a naming scheme, ``unknown``."""
    from core.body.skeleton import CHARACTER_SPEC
    from core.retarget.schemes import REQUIRED, match_skeleton

    flavour = bvh_flavour(head)
    if flavour != "bvh":
        return {"bvh-motionbuilder": "cmu-mb2", "bvh-daz": "cmu-daz"}[flavour]
    names = ["_".join(m.decode("utf-8", "replace").split()) for m in _BVH_JOINT.findall(head)]
    if names and {b for _, b, _ in CHARACTER_SPEC} <= set(names):
        return "posetrace"
    sm, _ = match_skeleton(names)
    return sm.scheme if len(sm.missing()) < len(REQUIRED) // 2 else "unknown"


def _quick_info(f: SourceFile) -> ClipInfo | None:
    """Frame count and rate without a full parse (for ``data stats``)."""
    if f.suffix == ".amc":
        text = f.data
        frames = len(re.findall(rb"(?m)^[ \t]*\d+[ \t]*\r?$", text))
        return ClipInfo(
            f.relpath, f.label, subject_of(f.relpath, "amc"), "amc", frames, AMC_FPS,
            skeleton="cmu-asf",
        )  # fmt: skip
    if f.suffix == ".bvh":
        from core import limits

        m = _BVH_FRAMES.search(f.data)
        t = _BVH_TIME.search(f.data)
        frames = int(m.group(1)) if m and len(m.group(1)) <= 12 else 0
        try:
            ft = float(t.group(1)) if t else 0.0
        except ValueError:
            ft = 0.0
        err = None if m and t else "no Frames:/Frame Time: header"
        if m and (len(m.group(1)) > 12 or frames > limits.MAX_FRAMES):
            frames, err = 0, f"frame count {m.group(1)[:20].decode()}... out of range"
        if not limits.MIN_FRAME_TIME <= ft <= limits.MAX_FRAME_TIME:
            ft = 0.0
            err = err or "Frame Time out of range"
        head = f.data[: f.data.find(b"MOTION") if b"MOTION" in f.data[:200000] else 200000]
        if t is not None and frames:  # the frames there are, not the number declared
            present = sum(1 for _ in _FRAME_LINE.finditer(f.data, t.end()))
            if not _CHANNELS.search(head):
                present = min(frames, 1)
                if frames > 1:
                    err = err or f"Frames: {frames:,} declared but no joint has a channel"
            elif present < frames:
                err = err or f"file truncated: Frames: {frames:,} but {present:,} frame lines"
            frames = min(frames, present)
        fps = fps_override(f.relpath) or (1.0 / ft if ft > 0 else 0.0)
        fmt = bvh_flavour(head)
        return ClipInfo(
            f.relpath, f.label, subject_of(f.relpath, fmt), fmt, frames, fps, err,
            skeleton=bvh_skeleton_name(head),
        )  # fmt: skip
    return None


def stats(path: str | os.PathLike, progress: bool = False) -> dict:
    """Clips, frames (as stored), subjects and seconds, overall and by format."""
    clips: list[ClipInfo] = []
    with _progress_bar(progress, "scanning") as bar:
        for f in iter_source_files(path, progress=bar):
            info = _quick_info(f)
            if info is not None:
                clips.append(info)
    if not clips:
        raise DatasetError(f"{path}: no motion clips (.amc with its .asf, or .bvh) found")
    if all(c.error for c in clips):
        raise DatasetError(f"{clips[0].label}: {clips[0].error}")
    return _summarise(clips)


def _summarise(clips: Iterable[ClipInfo]) -> dict:
    clips = list(clips)

    def block(cs: list[ClipInfo]) -> dict:
        return {
            "clips": len(cs),
            "frames": int(sum(c.frames for c in cs)),
            "subjects": len({c.subject for c in cs if c.subject}),
            "seconds": round(float(sum(c.seconds for c in cs)), 1),
        }

    out = block(clips)
    out["clips_without_subject"] = sum(1 for c in clips if not c.subject)
    out["by_format"] = {
        fmt: block([c for c in clips if c.fmt == fmt]) for fmt in sorted({c.fmt for c in clips})
    }
    out["by_skeleton"] = {
        sk: block([c for c in clips if c.skeleton == sk])
        for sk in sorted({c.skeleton for c in clips})
    }
    return out


# --- the database -----------------------------------------------------------------


@dataclass
class PoseDatabase:
    """Poses of the character stacked over clips.

    ``poses`` (N, D) joint coordinates; ``root`` (N, 6) root translation (metres)
    and orientation (rotation vector); ``clip`` (N,) index into the clip arrays;
    ``frame`` (N,) frame index in the source file (0-based, after any reference
    frame was dropped).
    """

    poses: np.ndarray
    root: np.ndarray
    clip: np.ndarray
    frame: np.ndarray
    clip_names: np.ndarray  # (C,) str
    clip_subjects: np.ndarray  # (C,) str
    clip_formats: np.ndarray  # (C,) str
    clip_source_fps: np.ndarray  # (C,) float
    fps: float
    coordinate_names: np.ndarray  # (D,) str
    provenance: dict = field(default_factory=dict)
    #: (C,) str: the skeleton each clip was read from (see the module docstring); ""
    #: for databases saved before it was recorded
    clip_skeletons: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.clip_skeletons is None:
            self.clip_skeletons = np.full(len(self.clip_names), "", dtype=str)

    def __len__(self) -> int:
        return len(self.poses)

    @property
    def subjects(self) -> np.ndarray:
        """(N,) subject id of every pose."""
        return self.clip_subjects[self.clip]

    @property
    def pose_vectors(self) -> np.ndarray:
        """(N, 6+D) full pose vectors x = (t, r, q)."""
        return np.concatenate([self.root, self.poses], axis=1)

    def subset(self, mask: np.ndarray) -> PoseDatabase:
        idx = np.flatnonzero(mask) if np.asarray(mask).dtype == bool else np.asarray(mask)
        return PoseDatabase(
            self.poses[idx],
            self.root[idx],
            self.clip[idx],
            self.frame[idx],
            self.clip_names,
            self.clip_subjects,
            self.clip_formats,
            self.clip_source_fps,
            self.fps,
            self.coordinate_names,
            dict(self.provenance),
            self.clip_skeletons,
        )

    def save(self, path: str | os.PathLike) -> None:
        import json

        arrays = {
            "format_version": np.array(FORMAT_VERSION),
            "poses": self.poses.astype(np.float32),
            "root": self.root.astype(np.float32),
            "clip": self.clip.astype(np.int32),
            "frame": self.frame.astype(np.int32),
            "clip_names": np.asarray(self.clip_names, dtype=str),
            "clip_subjects": np.asarray(self.clip_subjects, dtype=str),
            "clip_formats": np.asarray(self.clip_formats, dtype=str),
            "clip_source_fps": np.asarray(self.clip_source_fps, dtype=float),
            "fps": np.array(self.fps),
            "coordinate_names": np.asarray(self.coordinate_names, dtype=str),
            "provenance": np.array(json.dumps(self.provenance)),
            "clip_skeletons": np.asarray(self.clip_skeletons, dtype=str),
        }
        with atomic_open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PoseDatabase:
        from core.util.npzio import NpzReader

        # lazy: only the arrays below are read, each header checked first (core.util.npzio)
        data = NpzReader(path, DatasetError, "a pose database")
        need = (
            "format_version poses root clip frame clip_names clip_subjects clip_formats "
            "clip_source_fps fps coordinate_names"
        ).split()
        for k in need:
            if k not in data:
                raise DatasetError(f"{path}: missing array {k!r}")
        try:  # arrays of the wrong type or shape: a damaged or foreign file, not a crash
            return cls._from_arrays(data, path)
        except (ValueError, TypeError, IndexError) as exc:
            raise DatasetError(f"{path}: malformed pose database ({exc})") from None

    @classmethod
    def _from_arrays(cls, data: dict, path) -> PoseDatabase:

        if int(data["format_version"]) != FORMAT_VERSION:
            raise DatasetError(
                f"{path}: format_version {int(data['format_version'])}, expected {FORMAT_VERSION}"
            )
        poses = data["poses"].astype(float)
        if poses.ndim != 2:
            raise DatasetError(f"{path}: array 'poses' must be 2-D, got shape {poses.shape}")
        N = len(poses)
        C = len(data["clip_names"])
        clip = data["clip"]
        checks = [
            ("root", data["root"].shape == (N, 6)),
            (
                "clip",
                clip.shape == (N,)
                and np.issubdtype(clip.dtype, np.integer)
                and (N == 0 or (clip.min() >= 0 and clip.max() < C)),
            ),
            ("frame", data["frame"].shape == (N,)),
            ("clip_subjects", data["clip_subjects"].shape == (C,)),
            ("clip_formats", data["clip_formats"].shape == (C,)),
            ("clip_source_fps", data["clip_source_fps"].shape == (C,)),
            ("clip_skeletons", data.get("clip_skeletons", np.zeros(C)).shape == (C,)),
            ("coordinate_names", data["coordinate_names"].shape == (poses.shape[1],)),
        ]
        for k, ok in checks:
            if not ok:
                raise DatasetError(f"{path}: array {k!r} has an inconsistent shape")
        if not np.all(np.isfinite(poses)) or not np.all(np.isfinite(data["root"])):
            raise DatasetError(f"{path}: poses contain NaN or infinite values")
        from core.util.fileio import loads_json

        prov = (
            loads_json(
                str(data["provenance"]),
                DatasetError,
                f"{path}: malformed pose database: array 'provenance'",
            )
            if "provenance" in data
            else {}
        )
        if not isinstance(prov, dict):
            raise DatasetError(f"{path}: array 'provenance' must hold a JSON object")
        return cls(
            poses,
            data["root"].astype(float),
            clip.astype(int),
            data["frame"].astype(int),
            data["clip_names"],
            data["clip_subjects"],
            data["clip_formats"],
            data["clip_source_fps"].astype(float),
            float(data["fps"]),
            data["coordinate_names"],
            prov,
            data.get("clip_skeletons"),
        )


def train_test_split(
    db: PoseDatabase, test_subjects: Iterable[str] = TEST_SUBJECTS
) -> tuple[np.ndarray, np.ndarray]:
    """Indices of training and test poses, split by subject (never mixed)."""
    test = {str(s) for s in test_subjects}
    is_test = np.isin(db.subjects, sorted(test))
    return np.flatnonzero(~is_test), np.flatnonzero(is_test)


# --- conversion ------------------------------------------------------------------


@dataclass
class BuildReport:
    clips_read: int = 0
    clips_failed: list[tuple[str, str]] = field(default_factory=list)
    #: unreadable ASF skeletons: not clips (their AMCs are in clips_failed)
    skeletons_failed: list[tuple[str, str]] = field(default_factory=list)
    frames_stored: int = 0  # in the files that were read
    frames_kept: int = 0  # after resampling
    frames_implausible: int = 0  # dropped: see implausible_frames
    implausible_clips: list[tuple[str, int]] = field(default_factory=list)
    #: (clip, warning): how a clip was read that its user should know (a rest frame given
    #: that is no T-pose, sides swapped, most frames outside the joint limits)
    warnings: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    skeletons: dict[str, int] = field(default_factory=dict)  # clips read per skeleton

    def as_dict(self) -> dict:
        return {
            "clips_read": self.clips_read,
            "clips_failed": len(self.clips_failed),
            "failures": [{"clip": c, "reason": r} for c, r in self.clips_failed],
            "skeletons_failed": [{"file": c, "reason": r} for c, r in self.skeletons_failed],
            "frames_stored": self.frames_stored,
            "frames_kept": self.frames_kept,
            "frames_implausible": self.frames_implausible,
            "implausible_clips": [{"clip": c, "frames": n} for c, n in self.implausible_clips],
            "warnings": [{"clip": c, "warning": w} for c, w in self.warnings],
            "skeletons": dict(sorted(self.skeletons.items())),
            "build_seconds": round(self.seconds, 1),
        }


@dataclass
class ConvertedClip:
    name: str
    label: str
    subject: str
    fmt: str
    fps: float
    frames_stored: int
    poses: np.ndarray  # (F, 6+D) after dropping any converter reference frame
    first_frame: int  # index of poses[0] in the stored frames
    skeleton: str = ""  # what the clip's skeleton was read as (see the module docstring)
    warnings: tuple[str, ...] = ()  # how it was read, for its user (foreign BVH)


#: Largest local rotation (degrees) a joint can make in a real pose. Larger ones in
#: the data are capture or conversion glitches: salsa_06/07 turn the head ~178
#: degrees against the neck for whole takes, a few AMC takes (subject 05, 01_12)
#: flip an ankle by ~180 degrees. Such frames are dropped and counted.
PLAUSIBLE_MAX_DEG: dict[str, float] = {
    "lowerneck": 100.0,
    "upperneck": 100.0,
    "head": 100.0,
    "lfoot": 100.0,
    "rfoot": 100.0,
}


def implausible_frames(ch: Character, X: np.ndarray) -> np.ndarray:
    """(F,) True where a joint of ``PLAUSIBLE_MAX_DEG`` rotates further than allowed."""
    from scipy.spatial.transform import Rotation

    from core.body.kinematics import local_rotations_batch

    if len(X) == 0:
        return np.zeros(0, dtype=bool)
    A = local_rotations_batch(ch, X)
    bad = np.zeros(len(X), dtype=bool)
    for name, deg in PLAUSIBLE_MAX_DEG.items():
        if name in ch.index:
            ang = Rotation.from_matrix(A[:, ch.joint_index(name)]).magnitude()
            bad |= ang > np.deg2rad(deg)
    return bad


def resample_indices(n: int, source_fps: float, fps: float | None) -> np.ndarray:
    """Frames to keep when going from ``source_fps`` to ``fps`` (nearest frame, no
    interpolation: every kept pose is a real captured pose)."""
    if fps is None or fps <= 0 or fps >= source_fps or n == 0:
        return np.arange(n)
    step = source_fps / fps
    idx = np.round(np.arange(0, n - 1e-9, step)).astype(int)
    return np.unique(idx[idx < n])


def iter_converted(
    path: str | os.PathLike,
    ch: Character,
    on_error: Callable[[str, str], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    joint_map=None,
    rest_frame: int | str | None = None,
):
    """Yield :class:`ConvertedClip` for every readable clip under ``path``.

    AMC files are paired with the ASF of their folder named like the AMC's subject
    prefix (``02.asf`` for ``02_01.amc``); an AMC named otherwise takes its folder's
    only ASF once the whole source has been read (so the pairing never depends on the
    order of an archive's members; such AMCs are held in memory until then). Any left
    without an ASF are reported. ``joint_map`` and ``rest_frame`` apply to every BVH
    (see :func:`core.retarget.retarget.bvh_to_poses`).
    """
    from core.mocap.amc import bind_amc, parse_amc
    from core.mocap.asf import parse_asf
    from core.retarget.retarget import amc_to_poses

    asfs: dict[str, dict[str, object]] = {}  # folder -> stem -> AsfSkeleton | error str
    pending: dict[str, list[SourceFile]] = {}

    def report(name: str, reason: str) -> None:
        if on_error is not None:
            on_error(name, reason)

    def convert_amc(f: SourceFile, asf) -> ConvertedClip | None:
        try:
            amc = parse_amc(f.text(), f.label)
            X = amc_to_poses(asf, bind_amc(amc, asf), ch)
        except MocapFormatError as exc:
            report(f.relpath, str(exc))
            return None
        return ConvertedClip(
            f.relpath, f.label, subject_of(f.relpath, "amc"), "amc", AMC_FPS, len(X), X, 0,
            "cmu-asf",
        )  # fmt: skip

    def pick_asf(f: SourceFile, final: bool = False):
        """The ASF named like the AMC's subject prefix; only once the whole source has
        been read (``final``), the folder's single ASF for an AMC named otherwise, so
        the pairing never depends on the order of an archive's members."""
        cands = asfs.get(f.parent, {})
        prefix = f.stem.split("_")[0]
        if prefix in cands:
            return cands[prefix]
        if final and len(cands) == 1:
            return next(iter(cands.values()))
        return None

    for f in iter_source_files(path, progress=progress):
        if f.suffix == ".asf":
            try:
                asfs.setdefault(f.parent, {})[f.stem] = parse_asf(f.text(), f.label)
            except MocapFormatError as exc:
                asfs.setdefault(f.parent, {})[f.stem] = str(exc)
                report(f.relpath, str(exc))
            for g in list(pending.get(f.parent, [])):
                asf = pick_asf(g)
                if asf is not None:
                    pending[f.parent].remove(g)
                    if isinstance(asf, str):
                        report(g.relpath, f"its ASF could not be read: {asf}")
                    else:
                        clip = convert_amc(g, asf)
                        if clip is not None:
                            yield clip
        elif f.suffix == ".amc":
            asf = pick_asf(f)
            if asf is None:
                pending.setdefault(f.parent, []).append(f)
            elif isinstance(asf, str):
                report(f.relpath, f"its ASF could not be read: {asf}")
            else:
                clip = convert_amc(f, asf)
                if clip is not None:
                    yield clip
        elif f.suffix == ".bvh":
            clip = _convert_bvh(f, ch, report, joint_map, rest_frame)
            if clip is not None:
                yield clip
    for folder, files in pending.items():
        for g in files:
            asf = pick_asf(g, final=True)
            if isinstance(asf, str):
                report(g.relpath, f"its ASF could not be read: {asf}")
            elif asf is not None:
                clip = convert_amc(g, asf)
                if clip is not None:
                    yield clip
            elif len(asfs.get(folder, {})) > 1:
                names = ", ".join(f"{k}.asf" for k in sorted(asfs[folder]))
                report(
                    g.relpath,
                    f"several ASF skeletons in {folder or '.'} ({names}) and none named "
                    f"like this AMC ({g.stem.split('_')[0]})",
                )
            else:
                report(g.relpath, f"no ASF skeleton for this AMC in {folder or '.'}")


def _convert_bvh(
    f: SourceFile, ch: Character, report, joint_map=None, rest_frame=None
) -> ConvertedClip | None:
    try:
        from core.mocap.bvh import parse_bvh
        from core.retarget.retarget import bvh_to_poses
    except ImportError as exc:  # pragma: no cover - during development only
        report(f.relpath, f"BVH support unavailable ({exc})")
        return None
    try:
        motion = parse_bvh(f.text(), f.label)
        info: dict = {}
        X, first = bvh_to_poses(motion, ch, joint_map=joint_map, rest_frame=rest_frame, info=info)
    except MocapFormatError as exc:
        report(f.relpath, str(exc))
        return None
    fps = fps_override(f.relpath) or (1.0 / motion.frame_time if motion.frame_time > 0 else 0)
    if fps <= 0:
        report(f.relpath, "Frame Time must be positive")
        return None
    fmt = bvh_flavour(f.data[:20000])
    return ConvertedClip(
        f.relpath,
        f.label,
        subject_of(f.relpath, fmt),
        fmt,
        fps,
        motion.frames.shape[0],
        X,
        first,
        info.get("scheme", ""),
        tuple(info.get("warnings", ())),
    )


def build_database(
    path: str | os.PathLike,
    ch: Character,
    fps: float | None = 30.0,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    joint_map=None,
    rest_frame: int | str | None = None,
) -> tuple[PoseDatabase, BuildReport]:
    """Convert every readable clip under ``path`` (see :func:`iter_converted`)."""
    t0 = time.perf_counter()
    rep = BuildReport()
    poses, roots, clip_idx, frame_idx = [], [], [], []
    names, subjects, formats, src_fps, skeletons = [], [], [], [], []

    def on_error(name: str, reason: str) -> None:
        failed = rep.skeletons_failed if name.lower().endswith(".asf") else rep.clips_failed
        failed.append((name, reason))
        if log is not None:
            log(f"skipped {name}: {reason}")

    with _progress_bar(progress, "converting") as bar:
        for clip in iter_converted(
            path, ch, on_error=on_error, progress=bar, joint_map=joint_map, rest_frame=rest_frame
        ):
            keep = resample_indices(len(clip.poses), clip.fps, fps)
            bad = implausible_frames(ch, clip.poses[keep])
            notes = list(clip.warnings)
            if bad.any():
                rep.frames_implausible += int(bad.sum())
                rep.implausible_clips.append((clip.name, int(bad.sum())))
                if bad.mean() > 0.5:  # a skeleton read wrong, most likely
                    notes.append(
                        f"{int(bad.sum())} of {len(bad)} frames turn a joint past what a body "
                        "can (dropped): is the skeleton read right? (posetrace data inspect)"
                    )
                keep = keep[~bad]
            for w in notes:
                rep.warnings.append((clip.name, w))
                if log is not None:
                    log(f"warning: {clip.name}: {w}")
            X = clip.poses[keep]
            c = len(names)
            names.append(clip.name)
            subjects.append(clip.subject)
            formats.append(clip.fmt)
            src_fps.append(clip.fps)
            skeletons.append(clip.skeleton)
            rep.skeletons[clip.skeleton] = rep.skeletons.get(clip.skeleton, 0) + 1
            poses.append(X[:, 6:])
            roots.append(X[:, :6])
            clip_idx.append(np.full(len(X), c, dtype=np.int32))
            frame_idx.append((keep + clip.first_frame).astype(np.int32))
            rep.clips_read += 1
            rep.frames_stored += clip.frames_stored
            rep.frames_kept += len(X)
    if not names:
        raise DatasetError(f"{path}: no readable motion clips")
    D = ch.n_coords
    db = PoseDatabase(
        poses=np.concatenate(poses) if poses else np.zeros((0, D)),
        root=np.concatenate(roots) if roots else np.zeros((0, 6)),
        clip=np.concatenate(clip_idx),
        frame=np.concatenate(frame_idx),
        clip_names=np.array(names, dtype=str),
        clip_subjects=np.array(subjects, dtype=str),
        clip_formats=np.array(formats, dtype=str),
        clip_source_fps=np.array(src_fps, dtype=float),
        fps=float(fps) if fps else 0.0,
        coordinate_names=np.array(ch.coord_names, dtype=str),
        provenance={
            "source": str(path),
            "fps": fps,
            "character": ch.provenance,
            "converter_version": CONVERTER_VERSION,
            "clips_failed": len(rep.clips_failed),
            **({"joint_map": joint_map.path} if joint_map is not None else {}),
            **({"rest_frame": rest_frame} if rest_frame is not None else {}),
        },
        clip_skeletons=np.array(skeletons, dtype=str),
    )
    rep.seconds = time.perf_counter() - t0
    return db, rep


# --- cache ---------------------------------------------------------------------------


def cache_dir() -> Path:
    return Path(os.environ.get("POSETRACE_CACHE", Path.home() / ".cache" / "posetrace"))


def _cache_key(path: Path, fps: float | None, ch: Character, extra: str = "") -> str:
    h = hashlib.sha256()
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for p in files:
        st = p.stat()
        h.update(f"{p}:{st.st_size}:{st.st_mtime_ns};".encode())
    h.update(f"fps={fps};v={FORMAT_VERSION};c={CONVERTER_VERSION};{extra}".encode())
    import json

    h.update(json.dumps(ch.to_dict(), sort_keys=True).encode())
    return h.hexdigest()[:16]


def load_or_build(
    path: str | os.PathLike,
    ch: Character,
    fps: float | None = 30.0,
    progress: bool = False,
    joint_map=None,
    rest_frame: int | str | None = None,
) -> PoseDatabase:
    """A ``.npz`` pose database as is, or a mocap path converted once and cached
    (keyed by the files' sizes and times, the frame rate, the character and any joint
    mapping / rest frame)."""
    p = Path(path)
    if p.is_file() and p.suffix == ".npz":
        return PoseDatabase.load(p)
    if not p.exists():
        raise DatasetError(f"{p}: no such file or folder")
    extra = f"map={joint_map.key() if joint_map is not None else ''};rest={rest_frame};"
    target = cache_dir() / f"poses-{_cache_key(p, fps, ch, extra)}.npz"
    if target.is_file():
        try:
            return PoseDatabase.load(target)
        except DatasetError:
            pass  # a stale or broken cache entry is rebuilt
    db, _ = build_database(
        p, ch, fps=fps, progress=progress, joint_map=joint_map, rest_frame=rest_frame
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    db.save(target)
    return PoseDatabase.load(target)  # as stored (float32): the same as later cache hits


# --- progress -----------------------------------------------------------------------


class _progress_bar:
    """Byte-based tqdm bar fed by :func:`iter_source_files`' progress callback."""

    def __init__(self, enabled: bool, desc: str):
        self.enabled = enabled and sys.stderr is not None
        self.desc = desc
        self.bar = None

    def __enter__(self):
        if not self.enabled:
            return None
        from tqdm import tqdm

        # disable=None: no bar when stderr is not a terminal (logs, CI)
        self.bar = tqdm(
            total=0, unit="B", unit_scale=True, desc=self.desc, leave=False, disable=None
        )
        return self

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            if self.bar.total != total:
                self.bar.total = total
            self.bar.update(done - self.bar.n)

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()
