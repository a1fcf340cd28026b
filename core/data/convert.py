"""One clip converted onto the character and written as its BVH: ``posetrace convert``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.body.skeleton import Character
from core.errors import MocapFormatError
from core.retarget.export import write_character_bvh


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
    ``joint_map`` and ``rest_frame``: see :func:`core.retarget.retarget.bvh_to_poses`;
    ``rest``: the rest pose written (:func:`write_character_bvh`)."""
    from core.body.skeleton import default_character
    from core.data.dataset import AMC_FPS, fps_override, resample_indices
    from core.mocap.amc import bind_amc, parse_amc
    from core.mocap.asf import parse_asf
    from core.mocap.bvh import read_bvh
    from core.retarget.retarget import amc_to_poses, bvh_to_poses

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
        src_fps, n_src = fps_override(src.name) or motion.fps, motion.frames.shape[0]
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
