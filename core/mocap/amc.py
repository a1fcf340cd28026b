"""AMC reader (Acclaim motion capture: per-frame DOF values of an ASF skeleton).

Parsing happens in two steps so that archives can be streamed even when an AMC
comes before its ASF: :func:`parse_amc` needs no skeleton and returns raw
per-bone value arrays; :func:`bind_amc` checks them against the ASF (unknown
bones, DOF counts). CMU files hold ~30 lines per frame and up to ~100k frames,
so the common, regular layout is parsed with one numpy conversion per bone;
anything irregular falls back to a line-by-line scan that names the bad line.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

import numpy as np

from core.errors import MocapFormatError
from core.mocap.asf import AsfSkeleton


@dataclass
class AmcData:
    source: str
    frame_numbers: np.ndarray  # (F,) int, as written in the file
    values: dict[str, np.ndarray]  # bone -> (F, k) float64, in ASF dof order
    first_line: dict[str, int]  # bone -> line of its first occurrence (for messages)
    degrees: bool

    @property
    def n_frames(self) -> int:
        return len(self.frame_numbers)


def _is_int(s: str) -> bool:
    # ASCII only: str.isdigit() accepts "²" or "١", which int() rejects or misreads;
    # at most 18 digits so frame numbers fit int64
    return s.isascii() and s.isdigit() and len(s) <= 18


def parse_amc(text: str, source: str = "<amc>") -> AmcData:
    text = text.removeprefix("\ufeff")  # a byte order mark (some editors)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    degrees = True
    start = None
    for i, raw in enumerate(lines):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith(":"):
            if s.upper().startswith(":RADIANS"):
                degrees = False
            continue
        if _is_int(s):
            start = i
            break
        raise MocapFormatError(f"expected a frame number, got {s[:40]!r}", source, i + 1)
    if start is None:
        raise MocapFormatError("no frames", source, len(lines))
    body = lines[start:]
    while body and not body[-1].strip():
        body.pop()
    fast = _parse_regular(body, start, source, degrees)
    if fast is not None:
        return fast
    return _parse_slow(body, start, source, degrees)


def _parse_regular(body: list[str], offset: int, source: str, degrees: bool) -> AmcData | None:
    """Fast path: every frame has the same bone lines in the same order.

    Returns None when the layout is irregular or any value is bad; the slow path
    then finds and names the offending line.
    """
    period = next((i for i in range(1, min(len(body), 200)) if _is_int(body[i].strip())), None)
    if period is None:
        period = len(body)  # a single frame
    if period < 2 or len(body) % period:
        return None
    heads = body[0::period]
    if not all(_is_int(h.strip()) for h in heads):
        return None
    values: dict[str, np.ndarray] = {}
    first_line: dict[str, int] = {}
    for k in range(1, period):
        col = body[k::period]
        parts = col[0].split(None, 1)
        if not parts:
            return None
        name = parts[0]
        if name in values:
            return None
        prefix = col[0][: len(name) + 1]
        if not all(c.startswith(prefix) for c in col):
            return None
        n = len(prefix)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # empty lines etc. -> fall back
                arr = np.loadtxt(io.StringIO("\n".join([c[n:] for c in col])), ndmin=2)
        except (ValueError, UserWarning):
            return None
        if arr.shape[0] != len(heads) or not np.all(np.isfinite(arr)):
            return None
        values[name] = arr
        first_line[name] = offset + k + 1
    frame_numbers = np.array([int(h.strip()) for h in heads])
    return AmcData(source, frame_numbers, values, first_line, degrees)


def _parse_slow(body: list[str], offset: int, source: str, degrees: bool) -> AmcData:
    frames: list[int] = []
    rows: dict[str, list[list[float]]] = {}
    first_line: dict[str, int] = {}
    width: dict[str, int] = {}
    seen_in_frame: set[str] = set()
    frame_bones: list[str] | None = None
    current: list[str] = []
    for i, raw in enumerate(body):
        lineno = offset + i + 1
        s = raw.strip()
        if not s:
            continue
        if _is_int(s):
            if frames:
                _check_frame(current, frame_bones, source, lineno, frames[-1])
                if frame_bones is None:
                    frame_bones = list(current)
            frames.append(int(s))
            current = []
            seen_in_frame = set()
            continue
        if not frames:
            raise MocapFormatError("bone values before the first frame number", source, lineno)
        tok = s.split()
        name = tok[0]
        if name in seen_in_frame:
            raise MocapFormatError(f"bone {name!r} twice in frame {frames[-1]}", source, lineno)
        seen_in_frame.add(name)
        current.append(name)
        try:
            vals = [float(t) for t in tok[1:]]
        except ValueError:
            bad = next(t for t in tok[1:] if not _float_ok(t))
            raise MocapFormatError(
                f"non-numeric value {bad!r} for {name}", source, lineno
            ) from None
        if not all(np.isfinite(vals)):
            raise MocapFormatError(f"non-finite value for {name}", source, lineno)
        if name not in width:
            width[name] = len(vals)
            first_line[name] = lineno
            rows[name] = []
            if frame_bones is not None:
                raise MocapFormatError(
                    f"bone {name!r} appears in frame {frames[-1]} but not in the first frame",
                    source,
                    lineno,
                )
        elif len(vals) != width[name]:
            raise MocapFormatError(
                f"{name}: {len(vals)} values, earlier frames have {width[name]}", source, lineno
            )
        rows[name].append(vals)
    if frames:
        _check_frame(current, frame_bones, source, offset + len(body), frames[-1], last=True)
    values = {n: np.array(r, dtype=float).reshape(len(r), width[n]) for n, r in rows.items()}
    return AmcData(source, np.array(frames), values, first_line, degrees)


def _float_ok(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def _check_frame(
    current: list[str],
    expected: list[str] | None,
    source: str,
    lineno: int,
    frame: int,
    last: bool = False,
) -> None:
    if expected is None:
        if not current:
            raise MocapFormatError(f"frame {frame} has no bone lines", source, lineno)
        return
    if set(current) != set(expected):
        missing = [b for b in expected if b not in current]
        what = "truncated file: " if last else ""
        raise MocapFormatError(
            f"{what}frame {frame} lacks bone(s) {', '.join(missing[:3])}"
            f" ({len(current)} of {len(expected)} bone lines)",
            source,
            lineno,
        )


def bind_amc(amc: AmcData, asf: AsfSkeleton) -> dict[str, np.ndarray]:
    """Check AMC values against the ASF; return bone -> (F, k) values in radians/units.

    Root values keep the ASF root order (TX TY TZ RX RY RZ); translations stay in
    ASF length units. Raises :class:`MocapFormatError` for unknown bones or wrong
    value counts, naming the AMC line.
    """
    out: dict[str, np.ndarray] = {}
    to_rad = np.pi / 180.0 if (amc.degrees and asf.angle_degrees) else 1.0
    for name, arr in amc.values.items():
        line = amc.first_line.get(name)
        if name == "root":
            if arr.shape[1] != 6:
                raise MocapFormatError(
                    f"root has {arr.shape[1]} values, expected 6", amc.source, line
                )
            rot = np.array([c.startswith("R") for c in asf.root_order])
            conv = arr.copy()
            conv[:, rot] *= to_rad
            out[name] = conv
            continue
        bone = asf.bones.get(name)
        if bone is None:
            raise MocapFormatError(f"unknown bone {name!r} (not in {asf.source})", amc.source, line)
        if arr.shape[1] != len(bone.dofs):
            raise MocapFormatError(
                f"{name} has {arr.shape[1]} values, the ASF declares {len(bone.dofs)} dofs"
                f" ({' '.join(bone.dofs) or 'none'})",
                amc.source,
                line,
            )
        conv = arr.copy()
        rot = np.array([d.startswith("r") for d in bone.dofs], dtype=bool)
        if rot.any():
            conv[:, rot] *= to_rad
        out[name] = conv
    if "root" not in out:
        raise MocapFormatError("no root values", amc.source, None)
    return out
