"""BVH export of character poses (Blender, Maya, MotionBuilder) and clip conversion.

Every joint of the character is written, with three rotation channels (rigid
joints carry zeros), the root with three position channels, Y up, in centimetres
by default. Joint names are MotionBuilder-style (``Hips``, ``LeftUpLeg``...), the
naming HumanIK and Blender's importers map automatically.

Two rest poses (the skeleton's zero pose, what a tool shows before any frame):

* ``rest="cmu"``: the character's own rest, CMU's ASF rest (legs splayed about 20
  degrees, the root at the origin so the feet are about 90 cm below the floor at
  rest); the rotation channels are the character's local rotations.
* ``rest="tpose"``: the standard T-pose retargeting tools expect
  (:func:`core.mocap.retarget.standard_tpose`: legs straight down, arms level, facing
  +Z, Y up) with the root's OFFSET at hip height over the floor. Every offset is the
  character's turned into the T-pose, and every rotation the character's world
  rotation since the T-pose, so each frame's joint positions are the same as with
  ``"cmu"``. The root's position channels hold world positions (they *replace* the
  OFFSET, as Blender, bvhio and MotionBuilder read them; a reader that adds them would
  see the figure one hip height too high).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from core.errors import MocapFormatError
from core.kinematics import local_rotations_batch
from core.skeleton import Character

UNITS = {"cm": 100.0, "m": 1.0}
RESTS = ("cmu", "tpose")


#: ``proportions`` of :func:`write_character_bvh`: the figure's own skeleton (its
#: scaled OFFSETs: Blender shows a figurine as a figurine) or the standard adult's
#: (the same joint rotations, for retargeting onto other characters).
PROPORTIONS = ("figure", "standard")


def write_character_bvh(
    path: str | os.PathLike,
    ch: Character,
    X: np.ndarray,
    fps: float = 30.0,
    unit: str = "cm",
    rest: str = "cmu",
    proportions: str = "figure",
) -> Path:
    """Write poses X (F, 6+D) or one pose (6+D,) as a BVH of the character (atomic);
    ``rest``: ``"cmu"`` or ``"tpose"`` (see the module docstring).

    ``ch`` may be a scaled character (:func:`core.proportions.scaled_character`): its
    OFFSETs are written. ``proportions="standard"`` writes the standard character with
    the same joint rotations instead, the root positions scaled by the ratio of the
    pelvis heights (a figure standing on y = 0 still stands on it)."""
    from core.mocap.bvh import write_bvh
    from core.proportions import standard_of

    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != ch.n_pose:
        raise ValueError(f"poses must have {ch.n_pose} numbers, got {X.shape[1]}")
    if not np.all(np.isfinite(X)):
        raise ValueError("poses contain NaN or infinite values")
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {sorted(UNITS)}, got {unit!r}")
    if proportions not in PROPORTIONS:
        raise ValueError(f"proportions must be one of {PROPORTIONS}, got {proportions!r}")
    if proportions == "standard" and standard_of(ch) is not ch:
        std = standard_of(ch)
        X = X.copy()
        X[:, :3] *= std.rest_height() / ch.rest_height()
        ch = std
    if rest not in RESTS:
        raise ValueError(f"rest must be one of {', '.join(RESTS)}, got {rest!r}")
    offsets = np.array([jt.offset for jt in ch.joints])
    bones = [jt.bone.copy() if not ch.children(j) else None for j, jt in enumerate(ch.joints)]
    if rest == "cmu":
        A = local_rotations_batch(ch, X)
        root_offset = None
    else:
        offsets, bones, A, root_offset = tpose_rest(ch, X, offsets, bones)
    if root_offset is not None:
        offsets = offsets.copy()
        offsets[0] = root_offset
    return write_bvh(
        path,
        names=[jt.bvh_name for jt in ch.joints],
        parents=ch.parents,
        offsets=offsets,
        end_sites=bones,
        root_positions=X[:, :3],
        local_rotations=A,
        frame_time=1.0 / fps,
        rotation_order="ZYX",
        unit_scale=UNITS[unit],
        zero_root_offset=root_offset is None,
    )


def tpose_rest(
    ch: Character, X: np.ndarray, offsets: np.ndarray, ends: list
) -> tuple[np.ndarray, list, np.ndarray, np.ndarray]:
    """Offsets, End Sites, local rotations (F, J, 3, 3) and root OFFSET of poses X on a
    skeleton whose zero pose is the standard T-pose.

    With W_T the character's world rotations in the T-pose: offset'_j = W_T(parent) offset_j,
    end'_j = W_T(j) end_j, world'_j(f) = W_j(f) W_T(j)^T, local' = world'(parent)^T world'_j.
    FK then gives p'_j = p'_parent + world'_parent offset'_j = p_parent + W_parent offset_j:
    the same positions. Only rotations come from the T-pose, so ``offsets`` and ``ends``
    may be any bone lengths (a scaled character's)."""
    from core.kinematics import forward, forward_batch_with_rotations
    from core.mocap.retarget import standard_tpose

    xt = standard_tpose(ch)
    fk = forward(ch, xt)
    WT = fk.rotations
    par = ch.parents
    off = np.array(
        [offsets[j] if par[j] < 0 else WT[par[j]] @ offsets[j] for j in range(ch.n_joints)]
    )
    new_ends = [None if e is None else WT[j] @ e for j, e in enumerate(ends)]
    _, W = forward_batch_with_rotations(ch, X)
    Wp = np.einsum("fjab,jcb->fjac", W, WT)  # W_j(f) W_T(j)^T
    A = np.empty_like(Wp)
    A[:, 0] = Wp[:, 0]
    for j in range(1, ch.n_joints):
        A[:, j] = np.einsum("fba,fbc->fac", Wp[:, par[j]], Wp[:, j])
    return off, new_ends, A, fk.positions[0].copy()


def convert_clip(
    src: Path,
    dst: Path,
    asf: str | None = None,
    fps: float | None = None,
    unit: str = "cm",
    ch: Character | None = None,
    report: dict | None = None,
    rest: str = "cmu",
    joint_map=None,
    rest_frame: int | str | None = None,
) -> int:
    """Convert one AMC (with its ASF) or BVH clip to the character's BVH; frames written.

    ``report`` (a dict) receives the source frame count and rate, the reference frames
    skipped at the start (a CMU converter's T-pose and blank frames) and the rate
    written, for the user to see where frames went, and for a BVH what its skeleton
    was recognised as (``"skeleton"``: scheme, roles, unmapped joints, rest, unit).
    ``joint_map`` and ``rest_frame``: see :func:`core.mocap.retarget.bvh_to_poses`;
    ``rest``: the rest pose written (:func:`write_character_bvh`)."""
    from core.dataset import AMC_FPS, _fps_override, resample_indices
    from core.mocap.amc import bind_amc, parse_amc
    from core.mocap.asf import parse_asf
    from core.mocap.bvh import read_bvh
    from core.mocap.retarget import amc_to_poses, bvh_to_poses
    from core.skeleton import default_character

    ch = ch or default_character()
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps}")
    if not src.is_file():
        raise MocapFormatError("no such file", str(src))
    suffix = src.suffix.lower()
    if suffix == ".amc":
        asf_path = Path(asf) if asf else _find_asf(src)
        skel = parse_asf(asf_path.read_text(errors="replace"), str(asf_path))
        amc = parse_amc(src.read_text(errors="replace"), str(src))
        X = amc_to_poses(skel, bind_amc(amc, skel), ch)
        src_fps, n_src, skipped = AMC_FPS, len(X), 0
    elif suffix == ".bvh":
        motion = read_bvh(src)
        skel: dict = {}
        X, skipped = bvh_to_poses(motion, ch, joint_map=joint_map, rest_frame=rest_frame, info=skel)
        src_fps, n_src = _fps_override(src.name) or motion.fps, motion.frames.shape[0]
    else:
        raise MocapFormatError("expected an .amc or .bvh file", str(src))
    keep = resample_indices(len(X), src_fps, fps)
    out_fps = fps if fps and fps < src_fps else src_fps
    write_character_bvh(dst, ch, X[keep], fps=out_fps, unit=unit, rest=rest)
    if report is not None:
        if suffix == ".bvh":
            report["skeleton"] = skel
        report.update(
            source_frames=int(n_src),
            source_fps=float(src_fps),
            reference_frames_skipped=int(skipped),
            frames=len(keep),
            fps=float(out_fps),
        )
    return len(keep)


def _find_asf(amc: Path) -> Path:
    cands = sorted(amc.parent.glob("*.asf")) + sorted(amc.parent.glob("*.ASF"))
    prefix = amc.stem.split("_")[0]
    for c in cands:
        if c.stem == prefix:
            return c
    if len(cands) == 1:
        return cands[0]
    raise MocapFormatError(
        "no ASF skeleton found next to this AMC (pass --asf)"
        if not cands
        else f"several ASF files next to this AMC ({', '.join(c.name for c in cands)}): pass --asf",
        str(amc),
    )
