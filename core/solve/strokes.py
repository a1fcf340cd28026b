"""2D stroke geometry: turn mouse/pen polylines into limb bone directions, joints and
spine points (the geometry behind the paper's limb and spine sketches).

A stroke is an (N, 2) float array of screen points in pixels, as an input device
produces them: unevenly sampled, jittery, overshooting at the ends.  Everything here is
pure 2D geometry; constraint objects are built elsewhere.

Limb strokes follow the paper: the stroke is rasterised and OpenCV's probabilistic Hough
transform finds line segments (:func:`detect_segments`), ordered along the stroke.  For
precision, :func:`limb_from_stroke` then refines the two dominant segments by a split
point search and robust total-least-squares line fits on the evenly resampled stroke,
and intersects the two lines to place the joint (elbow or knee).  Spine strokes are
smooth curves on which :func:`spine_points` places the spinal joints by the bones'
length ratios.

Orientation: functions taking ``root_hint`` (the 2D position of the limb's or spine's
root joint, e.g. the current projection of the shoulder, hip or pelvis) first reverse
the stroke when its last point is nearer the hint than its first, so results always
run root -> tip however the user drew.  Without a hint, the drawing order is kept.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import SketchError

MIN_EXTENT_PX = 5.0
"""Strokes whose bounding-box diagonal is smaller than this are rejected as scribbles."""

RASTER_SIZE = 256
"""Longest bounding-box side of the Hough raster, in raster pixels."""

_HOUGH_SEED = 0x5EED


# ---------------------------------------------------------------------- validation & basics
#: Strokes are screen pixels; beyond this the line fits lose precision (1e100 gave wrong
#: directions, 1e154 NaN).
MAX_COORD_PX = 1e7


def check_points(points: Any, name: str = "stroke") -> np.ndarray:
    """(N, 2) float copy of screen points, as drawn: N >= 2, finite, within
    :data:`MAX_COORD_PX`; anything else raises SketchError naming the point."""
    try:
        P = np.array(points, dtype=float)
    except (TypeError, ValueError):
        raise SketchError(f"{name}: not an array of numbers of shape (N, 2)") from None
    if P.size == 0:
        raise SketchError(f"{name}: empty (no points)")
    if P.ndim != 2 or P.shape[1] != 2:
        raise SketchError(f"{name}: expected shape (N, 2), got {P.shape}")
    if len(P) == 1:
        raise SketchError(f"{name}: a single point, need a line")
    bad = ~np.all(np.isfinite(P), axis=1)
    if bad.any():
        raise SketchError(f"{name}: point {int(np.argmax(bad))} is NaN or infinite")
    far = np.any(np.abs(P) > MAX_COORD_PX, axis=1)
    if far.any():
        raise SketchError(
            f"{name}: point {int(np.argmax(far))} is {np.abs(P[far][0]).max():.3g} px from the "
            f"origin (more than {MAX_COORD_PX:g}): not screen pixels"
        )
    return P


def _as_stroke(points: Any, name: str = "stroke", min_extent: float = MIN_EXTENT_PX) -> np.ndarray:
    """Validated (N, 2) float copy of ``points`` with consecutive duplicates removed."""
    P = check_points(points, name)
    keep = np.ones(len(P), dtype=bool)
    keep[1:] = np.any(P[1:] != P[:-1], axis=1)
    P = P[keep]
    if len(P) < 2:
        raise SketchError(f"{name}: all points are equal, need a line")
    extent = float(np.hypot(*(P.max(axis=0) - P.min(axis=0))))
    if extent < min_extent:
        raise SketchError(
            f"{name}: too small ({extent:.1f} px across, need at least {min_extent:g} px)"
        )
    return P


def cumulative_arc_length(points: Any) -> np.ndarray:
    """Arc length from the first point to each point, (N,)."""
    P = np.asarray(points, dtype=float)
    s = np.zeros(len(P))
    if len(P) > 1:
        np.cumsum(np.hypot(*np.diff(P, axis=0).T), out=s[1:])
    return s


def arc_length(points: Any) -> float:
    """Total length of the polyline through ``points``."""
    P = np.asarray(points, dtype=float)
    if len(P) < 2:
        return 0.0
    return float(np.hypot(*np.diff(P, axis=0).T).sum())


def resample_polyline(
    points: Any, spacing: float | None = None, n: int | None = None
) -> np.ndarray:
    """Points evenly spaced in arc length along the polyline, both ends kept.

    Give exactly one of ``n`` (number of output points, >= 2) or ``spacing`` (an upper
    bound: the output has ``ceil(L / spacing) + 1`` points spaced ``L / (n - 1)``).
    """
    P = _as_stroke(points, min_extent=0.0)
    if (spacing is None) == (n is None):
        raise SketchError("resample_polyline: give exactly one of 'spacing' or 'n'")
    s = cumulative_arc_length(P)
    L = s[-1]
    if n is None:
        if not (spacing is not None and math.isfinite(spacing) and spacing > 0):
            raise SketchError(f"resample_polyline: 'spacing' must be positive, got {spacing!r}")
        n = int(math.ceil(L / spacing - 1e-9)) + 1
    if int(n) != n or n < 2:
        raise SketchError(f"resample_polyline: 'n' must be an integer >= 2, got {n!r}")
    q = np.linspace(0.0, L, int(n))
    return np.column_stack([np.interp(q, s, P[:, 0]), np.interp(q, s, P[:, 1])])


def orient_stroke(points: Any, root_hint: Sequence[float] | None) -> tuple[np.ndarray, bool]:
    """``(points, reversed)``: the stroke reversed when its last point is nearer
    ``root_hint`` than its first, so it starts at the root end.  No hint: unchanged."""
    P = np.asarray(points, dtype=float)
    if root_hint is None:
        return P, False
    try:
        h = np.asarray(root_hint, dtype=float)
    except (TypeError, ValueError):
        h = np.full(1, np.nan)
    if h.shape != (2,) or not np.all(np.isfinite(h)):
        raise SketchError(f"root_hint: expected a finite 2D point, got {root_hint!r}")
    if np.hypot(*(P[-1] - h)) < np.hypot(*(P[0] - h)):
        return P[::-1].copy(), True
    return P, False


def _noise_sigma(P: np.ndarray) -> float:
    """Per-sample jitter estimate from second differences (robust: median).

    For i.i.d. noise of std ``sigma`` per coordinate, ``|P[i-1] - 2 P[i] + P[i+1]|`` is
    Rayleigh with scale ``sigma * sqrt(6)`` (median 1.1774 times the scale); smooth
    parts of the drawn path add little.
    """
    if len(P) < 3:
        return 0.0
    d2 = np.hypot(*(P[:-2] - 2.0 * P[1:-1] + P[2:]).T)
    return float(np.median(d2)) / (1.1774 * math.sqrt(6.0))


def _thin(P: np.ndarray, step: float) -> np.ndarray:
    """Average consecutive samples in runs spanning ``step`` px; keep both endpoints.

    Densely sampled jitter inflates arc length where the device samples fast (the path
    zig-zags); averaging runs of about ``step`` px first makes arc length proportional
    to the distance drawn, and removes most of that jitter.
    """
    out = [P[0]]
    start = 0
    step2 = step * step
    x, y = P[:, 0], P[:, 1]
    for i in range(1, len(P)):
        if (x[i] - x[start]) ** 2 + (y[i] - y[start]) ** 2 >= step2:
            out.append(P[start:i].mean(axis=0))
            start = i
    out.append(P[start:].mean(axis=0))
    out.append(P[-1])
    return np.array(out)


def _dense(P: np.ndarray) -> np.ndarray:
    """Even resampling at about 1 px spacing (64..2048 points), after averaging the raw
    samples over runs of ``max(2 px, 1.5% of the bounding-box diagonal, 4 x estimated
    jitter)`` (capped at 5% of the diagonal): removes the bias of uneven sampling."""
    diag = float(np.hypot(*(P.max(axis=0) - P.min(axis=0))))
    step = min(max(2.0, 0.015 * diag, 4.0 * _noise_sigma(P)), 0.05 * diag)
    P = _thin(P, step)
    keep = np.ones(len(P), dtype=bool)
    keep[1:] = np.any(P[1:] != P[:-1], axis=1)
    P = P[keep]
    L = arc_length(P)
    return resample_polyline(P, n=int(np.clip(math.ceil(L), 64, 2048)))


# ---------------------------------------------------------------------- line fitting
def _fit_line(P: np.ndarray, floor: float = 1.0, iters: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Robust total-least-squares line ``(centroid, unit direction)`` through ``P``.

    Re-fits on the points within ``max(floor, 3 * 1.4826 * median residual)`` of the
    line (the median over all points, so the inlier set cannot shrink onto itself),
    which drops hooks and a rounded corner's points.
    """
    mask = np.ones(len(P), dtype=bool)
    for _ in range(iters):
        Q = P[mask]
        c = Q.mean(axis=0)
        D = Q - c
        _, V = np.linalg.eigh(D.T @ D)
        u = V[:, 1]
        r = np.abs((P - c) @ V[:, 0])
        thr = max(floor, 3.0 * 1.4826 * float(np.median(r)))
        new = r <= thr
        if new.sum() < 2 or np.array_equal(new, mask):
            break
        mask = new
    return c, u


def _split_costs(P: np.ndarray) -> np.ndarray:
    """cost[k] = TLS residual of P[:k+1] plus that of P[k:], for every k (O(N))."""
    Q = P - P.mean(axis=0)
    x, y = Q[:, 0], Q[:, 1]
    cols = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    pre = np.cumsum(cols, axis=1)  # sums over P[:k+1]
    tot = pre[:, -1:]
    suf = tot - pre + cols  # sums over P[k:]

    def tls(S: np.ndarray) -> np.ndarray:
        n, sx, sy, sxx, sxy, syy = S
        n = np.maximum(n, 1.0)
        cxx = sxx - sx * sx / n
        cyy = syy - sy * sy / n
        cxy = sxy - sx * sy / n
        half = 0.5 * (cxx + cyy)
        return np.maximum(half - np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy), 0.0)

    return tls(pre) + tls(suf)


def _intersect(c1: np.ndarray, u1: np.ndarray, c2: np.ndarray, u2: np.ndarray) -> np.ndarray | None:
    """Intersection of lines c1 + a u1 and c2 + b u2 (None when parallel)."""
    den = u1[0] * u2[1] - u1[1] * u2[0]
    if abs(den) < 1e-12:
        return None
    d = c2 - c1
    a = (d[0] * u2[1] - d[1] * u2[0]) / den
    return c1 + a * u1


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(u @ v, -1.0, 1.0))))


# ---------------------------------------------------------------------- Hough segments
@dataclass(frozen=True, eq=False)
class Segment:
    """A straight piece of a stroke, in stroke order.

    ``start``/``end`` are the merged Hough line's endpoints (stroke pixels, accurate to
    about a raster pixel), ``direction`` the unit vector start -> end (along the
    stroke), ``s_start``/``s_end`` the arc-length parameters of the stroke points closest
    to the endpoints, and ``support`` the length (px) of the line covered by Hough
    evidence.
    """

    start: np.ndarray
    end: np.ndarray
    direction: np.ndarray
    s_start: float
    s_end: float
    support: float

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.end - self.start)))


@dataclass
class _Cluster:
    pieces: list = field(default_factory=list)  # (a, b, length)
    c: np.ndarray = None  # type: ignore[assignment]
    u: np.ndarray = None  # type: ignore[assignment]

    def refit(self) -> None:
        w = np.array([p[2] for p in self.pieces])
        mids = np.array([(p[0] + p[1]) / 2 for p in self.pieces])
        self.c = (w[:, None] * mids).sum(axis=0) / w.sum()
        # Average of axial directions via doubled angles.
        ang = np.array([math.atan2(*(p[1] - p[0])[::-1]) for p in self.pieces])
        z = (w * np.exp(2j * ang)).sum()
        a = 0.5 * math.atan2(z.imag, z.real)
        self.u = np.array([math.cos(a), math.sin(a)])

    def interval(self) -> np.ndarray:
        t = np.array([[(p[0] - self.c) @ self.u, (p[1] - self.c) @ self.u] for p in self.pieces])
        return np.sort(t, axis=1)


def _union_length(iv: np.ndarray) -> float:
    iv = iv[np.argsort(iv[:, 0])]
    total, lo, hi = 0.0, iv[0, 0], iv[0, 1]
    for a, b in iv[1:]:
        if a > hi:
            total += hi - lo
            lo, hi = a, b
        else:
            hi = max(hi, b)
    return float(total + hi - lo)


def detect_segments(
    stroke: Any,
    *,
    raster_size: int = RASTER_SIZE,
    min_length_frac: float = 0.06,
    merge_angle_deg: float = 8.0,
) -> list[Segment]:
    """Straight segments of a stroke by the probabilistic Hough transform, in stroke order.

    The stroke is drawn with ``cv2.polylines`` (sub-pixel, anti-aliasing off) into a
    binary raster whose longest bounding-box side is ``raster_size`` pixels (scale
    ``k = raster_size / longest side``; margin 8 px), so every parameter below is a
    fixed fraction of the stroke's size and the result does not depend on its pixel
    size.  With ``Lr`` the stroke's arc length in raster pixels:

    * line thickness ``max(2, round(raster_size / 100))`` raster px;
    * ``rho`` = 1 raster px (= longest side / raster_size stroke px);
    * ``theta`` = 0.5 degree;
    * ``minLineLength`` = ``max(8, min_length_frac * Lr)``;
    * ``threshold`` (votes) = ``max(8, minLineLength / 2)``;
    * ``maxLineGap`` = ``max(3, 0.02 * Lr)``.

    Pieces are merged greedily (longest first) into a line when their angle differs by
    less than ``merge_angle_deg``, both endpoints lie within ``max(4, 0.03 *
    raster_size)`` raster px of it and they overlap or nearly touch along it.  Each
    merged line is mapped back onto the stroke by the arc-length parameter of the
    stroke points closest to its two endpoints, which orders segments and orients their
    directions; a line whose stroke range is mostly covered by a better-supported one
    is dropped.  HoughLinesP is randomised: OpenCV's RNG is seeded for repeatable results.
    """
    return _segments(_dense(_as_stroke(stroke)), raster_size, min_length_frac, merge_angle_deg)


def _segments(
    P: np.ndarray, raster_size: int, min_length_frac: float, merge_angle_deg: float
) -> list[Segment]:
    """:func:`detect_segments` on an already evenly resampled stroke."""
    import cv2  # lazily: a solve without strokes does not load OpenCV (0.2 s)

    s = cumulative_arc_length(P)
    lo = P.min(axis=0)
    side = float((P.max(axis=0) - lo).max())
    k = raster_size / side
    margin = 8
    thick = max(2, round(raster_size / 100))
    size = np.ceil((P.max(axis=0) - lo) * k).astype(int) + 2 * margin + 1
    img = np.zeros((size[1], size[0]), np.uint8)
    q = (P - lo) * k + margin
    cv2.polylines(img, [np.round(q * 16).astype(np.int32)], False, 255, thick, cv2.LINE_8, 4)

    Lr = s[-1] * k
    min_len = max(8.0, min_length_frac * Lr)
    max_gap = max(3.0, 0.02 * Lr)
    cv2.setRNGSeed(_HOUGH_SEED)
    lines = cv2.HoughLinesP(
        img, 1.0, math.pi / 360.0, int(max(8, min_len / 2)), None, min_len, max_gap
    )
    if lines is None:
        return []
    lines = lines.reshape(-1, 4).astype(float)
    ends = (lines.reshape(-1, 2, 2) - margin) / k + lo  # stroke pixels
    lens = np.hypot(*(ends[:, 1] - ends[:, 0]).T)

    d_tol = max(4.0, 0.03 * raster_size) / k
    gap_tol = max_gap / k
    cos_tol = math.cos(math.radians(merge_angle_deg))
    clusters: list[_Cluster] = []
    for i in np.argsort(-lens):
        a, b, ln = ends[i, 0], ends[i, 1], lens[i]
        if ln <= 0:
            continue
        u = (b - a) / ln
        for cl in clusters:
            if abs(u @ cl.u) < cos_tol:
                continue
            nrm = np.array([-cl.u[1], cl.u[0]])
            if max(abs((a - cl.c) @ nrm), abs((b - cl.c) @ nrm)) > d_tol:
                continue
            iv = cl.interval()
            ta, tb = sorted(((a - cl.c) @ cl.u, (b - cl.c) @ cl.u))
            if ta > iv[:, 1].max() + gap_tol or tb < iv[:, 0].min() - gap_tol:
                continue
            cl.pieces.append((a, b, ln))
            cl.refit()
            break
        else:
            cl = _Cluster([(a, b, ln)])
            cl.refit()
            clusters.append(cl)

    segs: list[Segment] = []
    for cl in clusters:
        iv = cl.interval()
        e0 = cl.c + iv[:, 0].min() * cl.u
        e1 = cl.c + iv[:, 1].max() * cl.u
        s0 = s[np.argmin(((P - e0) ** 2).sum(axis=1))]
        s1 = s[np.argmin(((P - e1) ** 2).sum(axis=1))]
        if s1 < s0:
            e0, e1, s0, s1 = e1, e0, s1, s0
        d = e1 - e0
        n = float(np.hypot(*d))
        if n <= 0:
            continue
        segs.append(Segment(e0, e1, d / n, float(s0), float(s1), _union_length(iv)))

    # Drop lines whose stroke range is mostly inside a better-supported line's range.
    kept: list[Segment] = []
    for sg in sorted(segs, key=lambda g: -g.support):
        span = sg.s_end - sg.s_start
        if span < 0.5 * min_len / k:
            continue
        covered = sum(max(0.0, min(sg.s_end, o.s_end) - max(sg.s_start, o.s_start)) for o in kept)
        if covered <= 0.5 * span:
            kept.append(sg)
    return sorted(kept, key=lambda g: g.s_start + g.s_end)


# ---------------------------------------------------------------------- limb strokes
@dataclass(frozen=True, eq=False)
class LimbSketch:
    """What a limb stroke says about its bones (all in stroke pixels, root -> tip).

    ``directions[i]`` is bone i's unit 2D direction, pointing from the root end to the
    tip; ``joint`` the 2D position of the joint between bone 0 and bone 1, or None when
    ``straight`` (a straight stroke constrains orientation only: both bones along the
    line).  ``start``/``end`` are the stroke's root and tip ends, ``reversed`` tells
    whether the stroke was reversed to start at the root, ``bend_deg`` the turn between
    the bones, ``method`` how the split was found ('hough', 'split' fallback, or 'line'
    for a single bone) and ``segments`` the Hough segments detected.
    """

    directions: np.ndarray
    joint: np.ndarray | None
    straight: bool
    start: np.ndarray
    end: np.ndarray
    reversed: bool
    bend_deg: float
    method: str
    segments: tuple[Segment, ...] = ()


def limb_from_stroke(
    stroke: Any,
    n_bones: int = 2,
    root_hint: Sequence[float] | None = None,
    *,
    straight_angle_deg: float = 15.0,
    min_bone_frac: float = 0.08,
) -> LimbSketch:
    """Bone directions and the joint of a limb from one stroke.

    ``n_bones`` is 1 (orientation only) or 2 (upper arm + forearm, thigh + shin).  The
    stroke is oriented by ``root_hint`` (see module doc), its samples averaged over
    runs of a few px and resampled evenly (so sampling density and sensor jitter do not
    weight it), and Hough segments are detected (:func:`detect_segments`).

    The split between the bones is the stroke point minimising the total perpendicular
    (TLS) error of two lines, searched between the midpoints of consecutive Hough
    segments that turn by at least ``straight_angle_deg`` ('hough'): taking the least
    error over all such windows picks the two dominant pieces even when a bone is
    broken into several Hough pieces or an end hook is detected.  If Hough sees only
    one line, the stroke is straight unless that line leaves at least ``max(15 px,
    min_bone_frac * length)`` of the stroke uncovered at one end, where the split is
    then searched ('split'; also the fallback when Hough finds nothing).  Each bone's
    line is refitted robustly on its side of the split (outliers such as the rounded
    corner and end hooks dropped) and the joint is the lines' intersection.

    Lines within ``straight_angle_deg`` of parallel make the stroke ``straight``: one
    robust line, both bones along it, no joint (the paper: orientation only).  A stroke
    folding back on itself (turn above 180 - ``straight_angle_deg``) keeps both
    directions and puts the joint at the fold's tip on the stroke.
    """
    if n_bones not in (1, 2):
        raise SketchError(f"limb_from_stroke: n_bones must be 1 or 2, got {n_bones!r}")
    P, rev = orient_stroke(_as_stroke(stroke), root_hint)
    D = _dense(P)
    s = cumulative_arc_length(D)
    L = s[-1]
    floor = max(1.0, 0.004 * L)
    segs = tuple(_segments(D, RASTER_SIZE, 0.06, 8.0))
    chord = D[-1] - D[0]

    def oriented(u: np.ndarray, ref: np.ndarray) -> np.ndarray:
        return -u if u @ ref < 0 else u

    def straight_result(method: str) -> LimbSketch:
        _, u = _fit_line(D, floor)
        u = oriented(u, chord if chord @ chord > 0 else D[1] - D[0])
        dirs = np.repeat(u[None], n_bones, axis=0)
        return LimbSketch(dirs, None, True, P[0].copy(), P[-1].copy(), rev, 0.0, method, segs)

    if n_bones == 1:
        return straight_result("line")

    # Candidate split windows: between the midpoints of consecutive Hough segments that
    # turn by at least the threshold (fold-backs included).  The split is the point of
    # least total two-line error within them, so a bone broken into two Hough pieces or
    # an end hook long enough to be detected cannot win over the real corner.
    min_side = max(min_bone_frac * L, 15.0)
    pad = 0.02 * L
    cost = _split_costs(D)
    mid = [0.5 * (g.s_start + g.s_end) for g in segs]
    ok = np.zeros(len(s), dtype=bool)
    for i in range(len(segs) - 1):
        if _angle_deg(segs[i].direction, segs[i + 1].direction) >= straight_angle_deg:
            ok |= (s >= mid[i]) & (s <= mid[i + 1])
    if ok.any():
        method = "hough"
    elif segs:
        # Hough sees one line (maybe in pieces): straight, unless it leaves a bone's
        # worth of stroke uncovered at one end; then split near that end.
        head, tail = segs[0].s_start, L - segs[-1].s_end
        if max(head, tail) < min_side:
            return straight_result("hough")
        if head > tail:
            ok = (s >= min_side) & (s <= segs[0].s_start + pad)
        else:
            ok = (s >= segs[-1].s_end - pad) & (s <= L - min_side)
        method = "split"
    else:
        ok = (s >= min_side) & (s <= L - min_side)
        method = "split"
    if not ok.any():
        return straight_result(method)
    ks = np.flatnonzero(ok)
    kk = int(ks[np.argmin(cost[ks])])
    sk = s[kk]

    # Refit each side robustly, away from the corner and from end hooks.
    len_a, len_b = sk, L - sk
    trim_a, trim_b = min(0.1 * len_a, 8.0), min(0.1 * len_b, 8.0)
    sel_a = s <= sk - trim_a
    sel_b = s >= sk + trim_b
    if sel_a.sum() < 3:
        sel_a = s <= sk
    if sel_b.sum() < 3:
        sel_b = s >= sk
    ca, ua = _fit_line(D[sel_a], floor)
    cb, ub = _fit_line(D[sel_b], floor)
    ua = oriented(ua, D[kk] - D[0])
    ub = oriented(ub, D[-1] - D[kk])
    turn = _angle_deg(ua, ub)
    if turn < straight_angle_deg:
        return straight_result(method)
    if turn > 180.0 - straight_angle_deg:
        # Folded back: the lines are near parallel, the joint is the fold's tip.
        joint = D[int(np.argmax((D - D[0]) @ ua))].copy()
    else:
        joint = _intersect(ca, ua, cb, ub)
        near = D[kk]
        if joint is None or np.hypot(*(joint - near)) > 0.25 * L:
            joint = near.copy()
    dirs = np.stack([ua, ub])
    return LimbSketch(dirs, joint, False, P[0].copy(), P[-1].copy(), rev, turn, method, segs)


# ---------------------------------------------------------------------- spine strokes
def _smooth_open(P: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing (sigma in samples) of an open curve; odd reflection at the ends
    keeps both endpoints fixed and straight lines exactly straight."""
    r = int(math.ceil(3.0 * sigma))
    r = min(r, len(P) - 2)
    if sigma <= 0 or r < 1:
        return P.copy()
    head = 2.0 * P[0] - P[1 : r + 1][::-1]
    tail = 2.0 * P[-1] - P[-r - 1 : -1][::-1]
    X = np.concatenate([head, P, tail])
    x = np.arange(-r, r + 1)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    w /= w.sum()
    return np.column_stack([np.convolve(X[:, j], w, mode="valid") for j in range(2)])


def spine_points(
    curve: Any,
    bone_lengths: Sequence[float],
    root_hint: Sequence[float] | None = None,
    *,
    smooth_frac: float = 0.02,
) -> np.ndarray:
    """``len(bone_lengths) + 1`` points along a spine curve, root first, (M, 2).

    The curve is oriented by ``root_hint``, resampled evenly (so uneven mouse sampling
    does not bias it), smoothed with a Gaussian of ``smooth_frac`` of its length (ends
    fixed), and the points are placed at the arc lengths where the bones' cumulative
    length ratios put them: for 3 bones (root, lower back, upper back) the pelvis,
    lower back, upper back and neck base.  This assumes the spine is about parallel to
    the image plane (paper).
    """
    try:
        lengths = np.array(bone_lengths, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SketchError("bone_lengths: not a sequence of numbers") from None
    if lengths.size == 0 or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise SketchError(f"bone_lengths: need one or more positive lengths, got {bone_lengths!r}")
    P, _ = orient_stroke(_as_stroke(curve, name="spine stroke"), root_hint)
    D = _dense(P)
    D = _smooth_open(D, smooth_frac * (len(D) - 1))
    D = resample_polyline(D, n=len(D))  # smoothing shortens wiggles unevenly
    s = cumulative_arc_length(D)
    q = s[-1] * np.concatenate([[0.0], np.cumsum(lengths)]) / lengths.sum()
    out = np.column_stack([np.interp(q, s, D[:, 0]), np.interp(q, s, D[:, 1])])
    out[0], out[-1] = D[0], D[-1]
    return out
