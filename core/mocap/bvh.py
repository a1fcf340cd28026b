"""Generic BVH: reader, forward kinematics and writer.

Any hierarchy is read (ROOT/JOINT/End Site, any channel count and order,
position channels on any joint) into two plain containers, :class:`BvhSkeleton`
and :class:`BvhMotion`; nothing here knows about a particular character.

Semantics (the ones Blender's importer and ``bvhio`` implement):

* A joint's rotation channels compose as *intrinsic* rotations in the listed
  order: ``Zrotation Yrotation Xrotation`` means ``R = Rz @ Ry @ Rx`` (degrees).
  Translation is always applied before rotation, wherever the position channels
  are listed.
* Position channels *replace* the OFFSET on the axes they name (the OFFSET is the
  rest position; the channels give the animated one). Blender's importer keys
  ``channel - rest_head`` on top of the rest pose, and ``bvhio`` overwrites the
  offset per axis: both give ``world_root = channel values``. (An axis without a
  channel keeps its OFFSET component, as in bvhio; Blender would use 0 there.)
  Some other readers
  add the two; :func:`bvh_world_transforms` offers ``position_mode="add"`` for
  files made for those. The CMU conversions have a zero root OFFSET, so both
  conventions agree on them, and :func:`write_bvh` writes a zero root OFFSET by
  default for the same reason.
* ``world_R_j = world_R_parent @ R_j`` and
  ``p_j = p_parent + world_R_parent @ t_j`` with ``t_j`` the (possibly replaced)
  offset.

Frame count: fewer frame lines than ``Frames:`` declares is a truncated file
(error). More lines than declared is an error by default as well (the file is
inconsistent and tools disagree on which to trust); ``extra_frames="drop"``
honours the header (as ``bvhio`` does), ``"keep"`` reads every line (as Blender
does).

CMU conversions prepend a reference pose (T-pose) as frame 1; see
:func:`cmu_conversion_kind` to detect them and ``skip_reference_frame`` /
:meth:`BvhMotion.drop_first_frame` to remove it. Whether to drop it is the
caller's decision.

Speed: the MOTION block is parsed with one ``np.array(tokens, float64)`` after a
per-line token count; a line-by-line scan runs only to name a bad line. Reading
``bvh_daz/indian_dance_subject_94/indian_04.bvh`` (4.0 MB, 3144 x 132) takes about
75 ms, a 14,718-frame (11 MB) file about 210 ms (``read_bvh`` best of 5 with
``time.perf_counter``, this machine).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from core import limits
from core.errors import MocapFormatError
from core.mocap.sources import iter_source_files

__all__ = [
    "BvhSkeleton",
    "BvhMotion",
    "parse_bvh",
    "read_bvh",
    "read_bvh_any",
    "cmu_conversion_kind",
    "cmu_reference_frame_likely",
    "bvh_local_transforms",
    "bvh_world_transforms",
    "bvh_end_site_positions",
    "format_bvh",
    "write_bvh",
]

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_UPPER = {c.upper(): c for c in CHANNEL_NAMES}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INTEGER = re.compile(r"[+-]?[0-9]+")
# Bytes allowed in the MOTION block after line endings are normalised to "\n".
_MOTION_BYTES = b"0123456789+-.eE \t\n"
ExtraFrames = Literal["error", "drop", "keep"]


# --------------------------------------------------------------------------- data model


@dataclass
class BvhSkeleton:
    """A BVH hierarchy, joints in file (depth-first) order.

    ``parents[j] < j`` for every joint but the root (``-1``). ``channels[j]`` are
    canonical names (``"Xposition"`` ... ``"Zrotation"``) in file order; a frame's
    columns are all joints' channels concatenated. ``end_sites[j]`` is the End
    Site offset of joint ``j`` or None.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    end_sites: list[np.ndarray | None]

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def channel_starts(self) -> np.ndarray:
        """Column of each joint's first channel in a frame row."""
        counts = np.array([len(c) for c in self.channels], dtype=np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)

    @property
    def num_channels(self) -> int:
        return int(sum(len(c) for c in self.channels))

    def index(self, name: str) -> int:
        """Index of joint ``name`` (KeyError naming it when absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}") from None

    def children(self, j: int) -> list[int]:
        return [int(k) for k in np.flatnonzero(self.parents == j)]


@dataclass
class BvhMotion:
    """A skeleton plus its frames: ``frames`` is (F, num_channels) float64, as in the file.

    ``source`` is the label used in messages (path or ``archive:member``);
    ``relpath`` the path relative to what was opened (see ``core.mocap.sources``).
    """

    skeleton: BvhSkeleton
    frames: np.ndarray
    frame_time: float
    source: str = "<string>"
    relpath: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def channel(self, joint: str | int, channel: str) -> np.ndarray:
        """The (F,) column of one channel of one joint (KeyError if it has none)."""
        sk = self.skeleton
        j = sk.index(joint) if isinstance(joint, str) else int(joint)
        try:
            k = sk.channels[j].index(channel)
        except ValueError:
            raise KeyError(f"joint {sk.names[j]!r} has no channel {channel!r}") from None
        return self.frames[:, int(sk.channel_starts[j]) + k]

    def drop_first_frame(self) -> BvhMotion:
        """A copy without frame 1 (the reference pose CMU's converters prepend).

        Raises ValueError if there is no frame to drop.
        """
        if self.num_frames == 0:
            raise ValueError(f"{self.source}: no frame to drop")
        return BvhMotion(
            self.skeleton,
            self.frames[1:].copy(),
            self.frame_time,
            self.source,
            self.relpath,
        )


# --------------------------------------------------------------------------- CMU hints

_MB2_NAMES = frozenset(
    {"Hips", "LHipJoint", "RHipJoint", "LowerBack", "Spine1", "Neck1", "LeftFingerBase"}
)
_DAZ_NAMES = frozenset({"hip", "abdomen", "chest", "lButtock", "rButtock", "lCollar", "rCollar"})


def cmu_conversion_kind(skeleton: BvhSkeleton) -> Literal["mb2", "daz"] | None:
    """Which CMU BVH conversion (B. Hahne) a skeleton looks like, by joint names.

    ``"mb2"``: MotionBuilder-friendly (``Hips``, ``LHipJoint``, ``LowerBack``,
    ``Spine1``, ``Neck1``, ``LeftFingerBase`` ...); ``"daz"``: Daz/Poser-friendly
    (``hip``, ``abdomen``, ``chest``, ``lButtock``, ``rCollar`` ...). Both put a
    reference pose in frame 1. The Daz names are the standard Poser/Daz figure's,
    so non-CMU Daz exports match too: combine with
    :func:`cmu_reference_frame_likely` before dropping a frame.
    """
    names = set(skeleton.names)
    if _MB2_NAMES <= names:
        return "mb2"
    if _DAZ_NAMES <= names:
        return "daz"
    return None


def cmu_reference_frame_likely(motion: BvhMotion) -> bool:
    """True when the motion looks like a CMU conversion whose frame 1 is a reference pose.

    The joint names match a CMU conversion and frame 1 has the root's rotation
    channels exactly zero, as the converters write it (true of all 61 files in
    ``../shared/data/cmu``). Note: ``bvh_mb2/07/07_12`` has a second, all-zero
    frame after the T-pose; only frame 1 is the converter's reference.
    """
    if cmu_conversion_kind(motion.skeleton) is None or motion.num_frames < 1:
        return False
    sk = motion.skeleton
    start = int(sk.channel_starts[0])
    cols = [start + k for k, c in enumerate(sk.channels[0]) if c.endswith("rotation")]
    if not cols:
        return False
    return bool(np.all(motion.frames[0, cols] == 0.0))


# --------------------------------------------------------------------------- reader


class _Cursor:
    """Whitespace tokens of the hierarchy part, pulled line by line (keeps line numbers)."""

    def __init__(self, data: bytes, source: str):
        self.data = data
        self.source = source
        self.pos = 0  # byte offset of the next unread line
        self.lineno = 0  # 1-based number of the current line
        self.toks: list[str] = []
        self.i = 0

    def error(self, message: str, line: int | None = None) -> MocapFormatError:
        return MocapFormatError(message, source=self.source, line=line or max(self.lineno, 1))

    def _fill(self) -> bool:
        while self.i >= len(self.toks):
            if self.pos >= len(self.data):
                return False
            nl = self.data.find(b"\n", self.pos)
            end = len(self.data) if nl < 0 else nl
            raw = self.data[self.pos : end]
            self.pos = end + 1
            self.lineno += 1
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                text = raw.decode("latin-1")
            self.toks = text.split()
            self.i = 0
        return True

    def peek(self) -> str | None:
        return self.toks[self.i] if self._fill() else None

    def take(self, expected: str) -> str:
        if not self._fill():
            raise self.error(f"unexpected end of file: expected {expected}")
        tok = self.toks[self.i]
        self.i += 1
        return tok

    def rest_of_line(self) -> list[str]:
        rest = self.toks[self.i :]
        self.i = len(self.toks)
        return rest

    def number(self, what: str) -> float:
        tok = self.take(what)
        if not _NUMBER.fullmatch(tok):
            raise self.error(f"expected a number for {what}, found {_cut(tok)!r}")
        value = float(tok)
        if not math.isfinite(value):
            raise self.error(f"{what} is not finite: {_cut(tok)!r}")
        if abs(value) > limits.MAX_BVH_VALUE:
            raise self.error(f"{what} out of range: {_cut(tok)} (at most {limits.MAX_BVH_VALUE:g})")
        return value

    def expect(self, keyword: str, context: str) -> None:
        tok = self.take(f"{keyword!r} {context}")
        if tok.upper() != keyword.upper():
            raise self.error(f"expected {keyword!r} {context}, found {tok!r}")


def _cut(tok: str, n: int = 24) -> str:
    return tok if len(tok) <= n else f"{tok[:20]}... ({len(tok)} characters)"


def _read_name(cur: _Cursor, keyword: str) -> tuple[str, bool]:
    """Joint name = rest of the line (spaces joined with '_', as Blender does).

    Returns (name, brace_seen): a '{' on the same line opens the block.
    """
    line, start = cur.lineno, cur.i
    rest = cur.rest_of_line()
    brace = False
    if "{" in rest:
        k = rest.index("{")
        cur.i = start + k + 1  # tokens after '{' are read next
        rest, brace = rest[:k], True
    if not rest:
        raise cur.error(f"{keyword} without a name", line)
    return "_".join(rest), brace


def _parse_hierarchy(cur: _Cursor) -> BvhSkeleton:
    tok = cur.peek()
    if tok is None:
        raise cur.error("empty file: expected 'HIERARCHY'")
    cur.expect("HIERARCHY", "at the start of a BVH file")
    tok = cur.take("'ROOT'")
    if tok.upper() != "ROOT":
        raise cur.error(f"expected 'ROOT', found {tok!r}")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[tuple[float, float, float] | None] = []
    channels: list[tuple[str, ...]] = []
    end_sites: list[np.ndarray | None] = []
    seen: dict[str, int] = {}

    def open_joint(keyword: str, parent: int) -> int:
        line = cur.lineno
        if len(names) >= limits.MAX_JOINTS:
            raise cur.error(f"more than {limits.MAX_JOINTS:,} joints", line)
        name, brace = _read_name(cur, keyword)
        if name in seen:
            raise cur.error(
                f"duplicate joint name {name!r} (first defined on line {seen[name]})", line
            )
        seen[name] = line
        names.append(name)
        parents.append(parent)
        offsets.append(None)
        channels.append(())
        end_sites.append(None)
        has_channels.append(False)
        if not brace:
            cur.expect("{", f"after {keyword} {name}")
        return len(names) - 1

    has_channels: list[bool] = []
    stack = [open_joint("ROOT", -1)]
    while stack:
        j = stack[-1]
        name = names[j]
        tok = cur.take(f"OFFSET, CHANNELS, JOINT, End Site or '}}' in joint {name!r}")
        key = tok.upper()
        if key == "OFFSET":
            if offsets[j] is not None:
                raise cur.error(f"second OFFSET in joint {name!r}")
            offsets[j] = tuple(cur.number(f"OFFSET of {name!r}") for _ in range(3))
        elif key == "CHANNELS":
            if has_channels[j]:
                raise cur.error(f"second CHANNELS in joint {name!r}")
            has_channels[j] = True
            ntok = cur.take(f"channel count of {name!r}")
            if not _INTEGER.fullmatch(ntok):
                raise cur.error(f"expected a channel count for {name!r}, found {_cut(ntok)!r}")
            n = int(ntok) if len(ntok) <= 3 else 999
            if n < 0 or n > 6:
                raise cur.error(f"channel count of {name!r} must be 0..6, found {n}")
            chans: list[str] = []
            for _ in range(n):
                ctok = cur.take(f"a channel name of {name!r} ({n} declared)")
                canon = _CHANNEL_BY_UPPER.get(ctok.upper())
                if canon is None:
                    raise cur.error(
                        f"unknown channel {ctok!r} in joint {name!r} "
                        f"(CHANNELS {n} declared; known: {', '.join(CHANNEL_NAMES)})"
                    )
                if canon in chans:
                    raise cur.error(f"channel {canon} listed twice in joint {name!r}")
                chans.append(canon)
            channels[j] = tuple(chans)
        elif key == "JOINT":
            stack.append(open_joint("JOINT", j))
        elif key == "END":
            site = cur.take("'Site' after 'End'")
            if site.upper() != "SITE":
                raise cur.error(f"expected 'End Site', found 'End {site}'")
            if end_sites[j] is not None:
                raise cur.error(f"second End Site in joint {name!r}")
            start = cur.i
            rest = cur.rest_of_line()  # a name after End Site is ignored (as Blender does)
            if "{" in rest:
                cur.i = start + rest.index("{") + 1
            else:
                cur.expect("{", f"after End Site of {name!r}")
            cur.expect("OFFSET", f"in End Site of {name!r}")
            end_sites[j] = np.array(
                [cur.number(f"End Site OFFSET of {name!r}") for _ in range(3)], dtype=np.float64
            )
            cur.expect("}", f"closing End Site of {name!r}")
        elif key == "}":
            if offsets[j] is None:
                raise cur.error(f"joint {name!r} has no OFFSET")
            stack.pop()
        elif key in ("ROOT", "MOTION"):
            raise cur.error(f"{tok} inside joint {name!r}: missing '}}'")
        else:
            raise cur.error(f"unknown keyword {tok!r} in joint {name!r}")

    return BvhSkeleton(
        names=names,
        parents=np.array(parents, dtype=np.int64),
        offsets=np.array(offsets, dtype=np.float64).reshape(len(names), 3),
        channels=channels,
        end_sites=end_sites,
    )


def _parse_motion_header(cur: _Cursor) -> tuple[int, float]:
    tok = cur.peek()
    if tok is None:
        raise cur.error("missing MOTION section after the hierarchy")
    tok = cur.take("MOTION")
    if tok.upper() == "ROOT":
        raise cur.error("more than one ROOT is not supported")
    if tok.upper() != "MOTION":
        raise cur.error(f"expected 'MOTION' after the hierarchy, found {tok!r}")
    cur.expect("Frames:", "after MOTION")
    ftok = cur.take("the frame count")
    if not _INTEGER.fullmatch(ftok):
        raise cur.error(f"expected a frame count, found {_cut(ftok)!r}")
    if ftok.startswith("-"):
        raise cur.error(f"negative frame count {_cut(ftok)}")
    n_frames = int(ftok) if len(ftok) <= 12 else limits.MAX_FRAMES + 1
    if n_frames > limits.MAX_FRAMES:
        raise cur.error(
            f"frame count {_cut(ftok)} is more than the {limits.MAX_FRAMES:,} frames this reads"
        )
    cur.expect("Frame", "(Frame Time:) after the frame count")
    cur.expect("Time:", "after 'Frame'")
    frame_time = cur.number("Frame Time")
    if not limits.MIN_FRAME_TIME <= frame_time <= limits.MAX_FRAME_TIME:
        raise cur.error(
            f"Frame Time must be positive, between {limits.MIN_FRAME_TIME:g} and "
            f"{limits.MAX_FRAME_TIME:g} s, found {frame_time:g}"
        )
    if cur.i < len(cur.toks):
        raise cur.error(f"unexpected {cur.toks[cur.i]!r} after Frame Time")
    return n_frames, frame_time


def _parse_frames(
    block: bytes,
    first_line: int,
    n_frames: int,
    n_channels: int,
    source: str,
    extra_frames: ExtraFrames,
) -> np.ndarray:
    """Frame lines -> (F, C) array; fast path with numpy, exact line on any error."""

    def err(message: str, k: int) -> MocapFormatError:
        return MocapFormatError(message, source=source, line=first_line + k)

    lines = block.split(b"\n")
    counts = np.fromiter(map(len, map(bytes.split, lines)), np.int64, len(lines))
    nonblank = np.flatnonzero(counts)
    if n_channels == 0:
        if nonblank.size:
            raise err("frame values found but the hierarchy declares no channels", nonblank[0])
        if n_frames > 1:  # frames that hold nothing: their number is a declaration only
            raise err(
                f"Frames: {n_frames:,} declared but no joint has a channel: the frames hold "
                "nothing (a skeleton without motion has Frames: 1 or 0)",
                -2,  # the Frames: line
            )
        return np.zeros((n_frames, 0))

    declared = n_frames
    if extra_frames == "keep":
        n_frames = int(nonblank.size)
    used = nonblank[:n_frames]
    wrong = used[counts[used] != n_channels]
    if wrong.size:
        k = int(wrong[0])
        hint = ""
        if nonblank.size < declared and k == nonblank[-1]:
            hint = f" (file truncated? Frames: {declared}, {nonblank.size} frame lines)"
        raise err(f"expected {n_channels} values (channels), found {counts[k]}{hint}", k)
    if used.size < n_frames:
        last = int(nonblank[-1]) if nonblank.size else -1
        raise err(
            f"file truncated: Frames: {declared} but only {used.size} frame lines",
            last + 1,  # the line where the next frame was expected
        )
    if nonblank.size > n_frames and extra_frames == "error":
        raise err(
            f"more frame lines than Frames: {declared} declares "
            f"({nonblank.size}; pass extra_frames='drop' or 'keep' to accept)",
            int(nonblank[n_frames]),
        )

    if n_frames == 0:
        return np.zeros((0, n_channels))
    if used.size == nonblank.size:  # every value in the block belongs to a frame
        body = block
    else:  # extra lines dropped: parse only the kept ones
        body = b"\n".join(lines[int(k)] for k in used)

    if body.translate(None, _MOTION_BYTES):
        for k in used:
            bad = lines[int(k)].translate(None, _MOTION_BYTES)
            if bad:
                raise err(f"unexpected character {bad[:1].decode('latin-1')!r} in frame data", k)
    try:
        values = np.array(body.split(), dtype=np.float64)
    except ValueError:
        values = None
    if values is None:
        for k in used:
            for tok in lines[int(k)].split():
                if not _NUMBER.fullmatch(tok.decode("latin-1")):
                    raise err(f"not a number: {tok.decode('latin-1')!r}", k)
        raise err("unparseable frame data", int(used[0]))  # pragma: no cover - defensive
    frames = values.reshape(n_frames, n_channels)
    ok = np.abs(frames) <= limits.MAX_BVH_VALUE  # False for NaN too
    if not ok.all():
        row = int(np.flatnonzero(~ok.all(axis=1))[0])
        raise err(
            f"value out of range (not finite or beyond {limits.MAX_BVH_VALUE:g})", int(used[row])
        )
    return frames


def parse_bvh(
    data: bytes | str,
    source: str = "<string>",
    *,
    skip_reference_frame: bool = False,
    extra_frames: ExtraFrames = "error",
    relpath: str = "",
) -> BvhMotion:
    """Parse BVH text or bytes; every problem raises :class:`MocapFormatError` with a line.

    ``skip_reference_frame`` drops frame 1 (see :func:`cmu_conversion_kind`);
    ``extra_frames`` says what to do with frame lines beyond ``Frames:``
    (``"error"``, ``"drop"`` them, or ``"keep"`` them). Line endings may be LF,
    CRLF or CR, mixed.
    """
    if extra_frames not in ("error", "drop", "keep"):
        raise ValueError(f"extra_frames must be 'error', 'drop' or 'keep', not {extra_frames!r}")
    if isinstance(data, str):
        data = data.encode("utf-8")
    data = data.removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte order mark (some editors)
    data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    cur = _Cursor(data, source)
    skeleton = _parse_hierarchy(cur)
    n_frames, frame_time = _parse_motion_header(cur)
    frames = _parse_frames(
        data[cur.pos :],
        cur.lineno + 1,
        n_frames,
        skeleton.num_channels,
        source,
        extra_frames,
    )
    motion = BvhMotion(skeleton, frames, frame_time, source, relpath)
    if skip_reference_frame:
        if motion.num_frames == 0:
            raise MocapFormatError("no reference frame to skip: the file has no frames", source)
        motion = motion.drop_first_frame()
    return motion


def read_bvh(
    path: str | os.PathLike,
    *,
    skip_reference_frame: bool = False,
    extra_frames: ExtraFrames = "error",
) -> BvhMotion:
    """Read one BVH file (see :func:`parse_bvh`)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MocapFormatError(f"cannot read: {exc.strerror or exc}", source=str(p)) from exc
    return parse_bvh(
        data,
        str(p),
        skip_reference_frame=skip_reference_frame,
        extra_frames=extra_frames,
        relpath=p.name,
    )


def read_bvh_any(
    path: str | os.PathLike,
    *,
    skip_reference_frame: bool = False,
    extra_frames: ExtraFrames = "error",
) -> Iterator[BvhMotion]:
    """Yield every ``.bvh`` in a file, a folder (recursive) or an archive, in place."""
    for sf in iter_source_files(path, suffixes=(".bvh",)):
        yield parse_bvh(
            sf.data,
            sf.label,
            skip_reference_frame=skip_reference_frame,
            extra_frames=extra_frames,
            relpath=sf.relpath,
        )


# --------------------------------------------------------------------------- kinematics


def bvh_local_transforms(motion: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local translations (F, J, 3) and rotations (F, J, 3, 3) of every joint.

    Translations are the OFFSET with the axes that have position channels replaced
    by the channel values (see the module docstring); rotations compose the rotation
    channels intrinsically in listed order.
    """
    sk = motion.skeleton
    frames = motion.frames
    F, J = frames.shape[0], sk.num_joints
    trans = np.broadcast_to(sk.offsets, (F, J, 3)).copy()
    rots = np.broadcast_to(np.eye(3), (F, J, 3, 3)).copy()
    for j, (start, chans) in enumerate(zip(sk.channel_starts, sk.channels, strict=True)):
        seq, cols = "", []
        for k, c in enumerate(chans):
            col = int(start) + k
            if c.endswith("position"):
                trans[:, j, _AXIS[c[0]]] = frames[:, col]
            else:
                seq += c[0]
                cols.append(col)
        if seq and F:
            rots[:, j] = _intrinsic_matrices(seq, frames[:, cols])
    return trans, rots


def _intrinsic_matrices(seq: str, degrees: np.ndarray) -> np.ndarray:
    """(F, k) angles -> (F, 3, 3) = R_seq[0] @ R_seq[1] @ ... (scipy's uppercase order).

    Plain numpy: an order of magnitude faster than ``Rotation.from_euler`` here.
    """
    rad = np.deg2rad(degrees)
    c, s = np.cos(rad), np.sin(rad)
    out = None
    for k, axis in enumerate(seq):
        a = _AXIS[axis]
        b, d = (a + 1) % 3, (a + 2) % 3
        m = np.zeros((rad.shape[0], 3, 3))
        m[:, a, a] = 1.0
        m[:, b, b] = c[:, k]
        m[:, d, d] = c[:, k]
        m[:, b, d] = -s[:, k]
        m[:, d, b] = s[:, k]
        out = m if out is None else out @ m
    return out


def bvh_world_transforms(
    motion: BvhMotion, position_mode: Literal["replace", "add"] = "replace"
) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions (F, J, 3) and rotations (F, J, 3, 3), in file units.

    ``position_mode="replace"`` (default; Blender, bvhio): position channels replace
    the OFFSET on their axes. ``"add"``: they are added to it.
    """
    sk = motion.skeleton
    trans, rots = bvh_local_transforms(motion)
    if position_mode == "add":
        for j, chans in enumerate(sk.channels):
            for c in chans:
                if c.endswith("position"):
                    trans[:, j, _AXIS[c[0]]] += sk.offsets[j, _AXIS[c[0]]]
    elif position_mode != "replace":
        raise ValueError(f"position_mode must be 'replace' or 'add', not {position_mode!r}")
    pos = np.empty_like(trans)
    wrot = np.empty_like(rots)
    for j, p in enumerate(sk.parents):
        if p < 0:
            pos[:, j] = trans[:, j]
            wrot[:, j] = rots[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", wrot[:, p], trans[:, j])
            wrot[:, j] = wrot[:, p] @ rots[:, j]
    return pos, wrot


def bvh_end_site_positions(
    motion: BvhMotion,
    positions: np.ndarray | None = None,
    rotations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World End Site positions: (joint indices (E,), positions (F, E, 3)).

    Pass the output of :func:`bvh_world_transforms` to avoid recomputing it.
    """
    if positions is None or rotations is None:
        positions, rotations = bvh_world_transforms(motion)
    sk = motion.skeleton
    idx = np.array([j for j, e in enumerate(sk.end_sites) if e is not None], dtype=np.int64)
    if idx.size == 0:
        return idx, np.zeros((positions.shape[0], 0, 3))
    ends = np.stack([sk.end_sites[j] for j in idx])  # (E, 3)
    world = positions[:, idx] + np.einsum("feab,eb->fea", rotations[:, idx], ends)
    return idx, world


# --------------------------------------------------------------------------- writer

_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def _validate_names(names: Sequence[str]) -> list[str]:
    out, seen = [], set()
    for j, n in enumerate(names):
        if not isinstance(n, str) or not n:
            raise ValueError(f"joint {j}: name must be a non-empty string, got {n!r}")
        if any(ch.isspace() for ch in n) or "{" in n or "}" in n:
            raise ValueError(f"joint {j} {n!r}: name must not contain whitespace or braces")
        if n in seen:
            raise ValueError(f"joint {j} {n!r}: duplicate joint name")
        seen.add(n)
        out.append(n)
    return out


def _depth_first(parents: np.ndarray) -> list[int]:
    children: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    return order


def _euler_degrees(rot: np.ndarray, order: str, names: Sequence[str]) -> np.ndarray:
    """(F, J, 3, 3) rotations -> (F, J, 3) intrinsic angles in ``order``, unwrapped in time."""
    F, J = rot.shape[:2]
    flat = rot.reshape(-1, 3, 3)
    if not np.all(np.isfinite(flat)):
        f, j = np.unravel_index(np.flatnonzero(~np.isfinite(flat).all(axis=(1, 2)))[0], (F, J))
        raise ValueError(f"joint {names[j]!r}, frame {f}: rotation is not finite")
    gram = np.einsum("nki,nkj->nij", flat, flat) - np.eye(3)
    bad = (np.abs(gram).max(axis=(1, 2)) > 1e-5) | (np.linalg.det(flat) <= 0)
    if bad.any():
        f, j = np.unravel_index(int(np.flatnonzero(bad)[0]), (F, J))
        raise ValueError(f"joint {names[j]!r}, frame {f}: not a rotation matrix")
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial costs ~0.4 s

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock: result is still exact
        ang = Rotation.from_matrix(flat).as_euler(order, degrees=True).reshape(F, J, 3)
    return _continuous_euler(ang)


def _continuous_euler(ang: np.ndarray) -> np.ndarray:
    """Make (F, J, 3) Euler angles continuous in time without changing any rotation.

    Each frame takes, of the two equivalent Tait-Bryan solutions ``(a, b, c)`` and
    ``(a + 180, 180 - b, c + 180)``, each shifted by multiples of 360, the one
    nearest the previous frame: curves interpolated by animation tools then do not
    spin. Frame 0 keeps scipy's canonical solution.
    """
    out = ang.copy()
    if ang.shape[0] < 2:
        return out
    alt = ang + np.array([180.0, 0.0, 180.0])
    alt[..., 1] = 180.0 - ang[..., 1]
    prev = out[0]
    for f in range(1, ang.shape[0]):
        c1 = ang[f] + 360.0 * np.round((prev - ang[f]) / 360.0)
        c2 = alt[f] + 360.0 * np.round((prev - alt[f]) / 360.0)
        use2 = np.abs(c2 - prev).sum(axis=-1) < np.abs(c1 - prev).sum(axis=-1)
        prev = np.where(use2[:, None], c2, c1)
        out[f] = prev
    return out


def format_bvh(
    names: Sequence[str],
    parents: Sequence[int] | np.ndarray,
    offsets: np.ndarray,
    end_sites: Sequence[np.ndarray | None] | None,
    root_positions: np.ndarray,
    local_rotations: np.ndarray,
    frame_time: float,
    rotation_order: str = "ZYX",
    unit_scale: float = 1.0,
    channels: str = "all-three-rotations",
    *,
    zero_root_offset: bool = True,
) -> str:
    """BVH text: root with 3 position + 3 rotation channels, every other joint 3 rotations.

    ``offsets`` (J, 3) and ``root_positions`` (F, 3) are in the caller's unit (metres
    in ``core``) and multiplied by ``unit_scale`` (100 for centimetres). Rotations are
    local (``world_R_j = world_R_parent @ R_j``), written as intrinsic Euler angles in
    ``rotation_order`` (``"ZYX"`` -> ``Zrotation Yrotation Xrotation``), continuous in
    time. Joints are written depth-first (children in input order), which is the order
    a reader returns. A leaf without an End Site gets ``End Site { OFFSET 0 0 0 }``
    (some tools need one). With ``zero_root_offset`` (default) the root OFFSET is
    ``0 0 0``, so readers that add the root position channels to the OFFSET and readers
    that replace it agree; otherwise ``offsets[0]`` is written. Y up is assumed (the
    ``core`` convention); nothing is converted. Raises ValueError naming the joint.
    """
    if channels != "all-three-rotations":
        raise ValueError(f"channels must be 'all-three-rotations', not {channels!r}")
    order = str(rotation_order).upper()
    if order not in _ORDERS:
        raise ValueError(f"rotation_order must be one of {', '.join(_ORDERS)}, not {order!r}")
    names = _validate_names(names)
    J = len(names)
    if J == 0:
        raise ValueError("a BVH needs at least one joint")
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    if par.shape != (J,):
        raise ValueError(f"parents has {par.size} entries for {J} joints")
    if par[0] != -1:
        raise ValueError(f"joint {names[0]!r}: the first joint must be the root (parent -1)")
    for j in range(1, J):
        if not 0 <= par[j] < j:
            raise ValueError(f"joint {names[j]!r}: parent {par[j]} must be an earlier joint")
    off = np.asarray(offsets, dtype=np.float64)
    if off.shape != (J, 3) or not np.all(np.isfinite(off)):
        raise ValueError(f"offsets must be a finite ({J}, 3) array, got shape {off.shape}")
    ends = [None] * J if end_sites is None else list(end_sites)
    if len(ends) != J:
        raise ValueError(f"end_sites has {len(ends)} entries for {J} joints")
    for j, e in enumerate(ends):
        if e is not None:
            e = np.asarray(e, dtype=np.float64)
            if e.shape != (3,) or not np.all(np.isfinite(e)):
                raise ValueError(f"joint {names[j]!r}: end site must be 3 finite numbers")
            ends[j] = e
    rp = np.asarray(root_positions, dtype=np.float64)
    if rp.ndim != 2 or rp.shape[1] != 3 or not np.all(np.isfinite(rp)):
        raise ValueError(f"root_positions must be a finite (F, 3) array, got shape {rp.shape}")
    F = rp.shape[0]
    rot = np.asarray(local_rotations, dtype=np.float64)
    if rot.shape != (F, J, 3, 3):
        raise ValueError(f"local_rotations must be ({F}, {J}, 3, 3), got {rot.shape}")
    ft = float(frame_time)
    if not (math.isfinite(ft) and ft > 0):
        raise ValueError(f"frame_time must be positive, got {frame_time!r}")
    scale = float(unit_scale)
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"unit_scale must be positive, got {unit_scale!r}")

    dfs = _depth_first(par)
    children: list[list[int]] = [[] for _ in range(J)]
    for j in range(1, J):
        children[par[j]].append(j)
    rot_channels = " ".join(f"{a}rotation" for a in order)

    def vec(v: np.ndarray) -> str:
        return " ".join(_fmt(x) for x in v * scale)

    out = ["HIERARCHY"]
    root_off = np.zeros(3) if zero_root_offset else off[0]
    # Iterative depth-first emission: (joint, depth, closing?) entries.
    stack: list[tuple[int, int, bool]] = [(0, 0, False)]
    while stack:
        j, depth, closing = stack.pop()
        tab = "\t" * depth
        if closing:
            out.append(f"{tab}}}")
            continue
        out.append(f"{tab}{'ROOT' if j == 0 else 'JOINT'} {names[j]}")
        out.append(f"{tab}{{")
        out.append(f"{tab}\tOFFSET {vec(root_off if j == 0 else off[j])}")
        if j == 0:
            out.append(f"{tab}\tCHANNELS 6 Xposition Yposition Zposition {rot_channels}")
        else:
            out.append(f"{tab}\tCHANNELS 3 {rot_channels}")
        if ends[j] is not None or not children[j]:
            e = ends[j] if ends[j] is not None else np.zeros(3)
            out.append(f"{tab}\tEnd Site")
            out.append(f"{tab}\t{{")
            out.append(f"{tab}\t\tOFFSET {vec(e)}")
            out.append(f"{tab}\t}}")
        stack.append((j, depth, True))
        for c in reversed(children[j]):
            stack.append((c, depth + 1, False))
    out.append("MOTION")
    out.append(f"Frames: {F}")
    out.append(f"Frame Time: {ft:.9g}")

    if F:
        ang = _euler_degrees(rot[:, dfs], order, [names[j] for j in dfs])  # (F, J, 3)
        pos = np.round(rp * scale, 8) + 0.0  # "+ 0.0": no "-0.000000" in the file
        ang = np.round(ang.reshape(F, -1), 6) + 0.0
        table = np.concatenate([pos, ang], axis=1)
        row = " ".join(["%.8f"] * 3 + ["%.6f"] * (3 * J))
        out.extend(row % tuple(r) for r in table)
    return "\n".join(out) + "\n"


def _fmt(x: float) -> str:
    s = f"{round(float(x), 8) + 0.0:.8f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def write_bvh(
    path: str | os.PathLike,
    names: Sequence[str],
    parents: Sequence[int] | np.ndarray,
    offsets: np.ndarray,
    end_sites: Sequence[np.ndarray | None] | None,
    root_positions: np.ndarray,
    local_rotations: np.ndarray,
    frame_time: float,
    rotation_order: str = "ZYX",
    unit_scale: float = 1.0,
    channels: str = "all-three-rotations",
    *,
    zero_root_offset: bool = True,
) -> Path:
    """Write :func:`format_bvh` output atomically (tmp in the same folder, fsync, rename)."""
    text = format_bvh(
        names,
        parents,
        offsets,
        end_sites,
        root_positions,
        local_rotations,
        frame_time,
        rotation_order,
        unit_scale,
        channels,
        zero_root_offset=zero_root_offset,
    )
    from core.util.fileio import atomic_write_text

    # core.util.fileio: tmp in the same folder, fsync, rename, and the usual permissions
    # (a bare mkstemp file is 0600: exports would be unreadable to other users and tools);
    # the name as given, so that one ending in '/' is refused, not written without it
    atomic_write_text(path, text)
    return Path(path)
