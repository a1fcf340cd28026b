"""Find the person in a photo: every region source until a person is accepted, the photo
turned where nobody upright is found or the result is unsure, skeletons that cannot be
one body flagged, and the person an annotator means chosen (and said why).

:func:`find_person` drives :class:`core.photo.detect.BlazePose` source by source
(:meth:`~core.photo.detect.BlazePose.region_sources`: the whole photo, the tiles, HOG's
people, the faces), runs the landmark model on each new region and stops at the first
source that gives an *accepted* person: its 14 mapped points at least
:data:`ACCEPT` visible on average and its limbs those of one body
(:func:`body_oddity`). ``every=True`` runs every source (the window's detection, which
keeps all people for Pick the detected person).

Turned photos: BlazePose's person detector finds people by their face and turns its
region with the body, so upside-down and lying people are mostly found upright (the
renders of ``eval --effort``). When nobody is accepted (:data:`SURE`) the photo is
also searched turned by 90, 270 and 180 degrees; the landmarks are turned back, and a
turned person counts when :data:`TURN_MARGIN` more visible than any upright one.

Which person (``person="auto"``): the one an annotator means, by :func:`annotator_score`:
how many of its 14 points are sure and inside the photo, how central and how large it
is (a bystander close to the camera at the photo's edge is larger than the athlete in
the middle). The status (:attr:`Found.why`) says which and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core.photo.detect import (
    INDEX,
    MAPPING,
    BlazePose,
    DetectedPerson,
    choose,
    partial_view,
    quality,
    same_person,
)

#: Mean visibility of the 14 mapped points above which a result is a person found.
ACCEPT = 0.5
#: Below this mean visibility (no person accepted) the photo is searched turned too.
#: Measured on ``eval --effort``'s targets (seed 0: the 30 real-photo people paired
#: and 95 renders) with the searches cached: turning also where the best upright
#: person was under 0.7 / 0.8 / 0.9 visible (a turned result kept when more visible)
#: made the detected points need 0.42 / 0.29 / 0.63 more corrections per person on
#: the real photos and 0.11 / 0.36 / 0.44 fewer on the renders (0.17 more and 0.10
#: more / 0.01 more at 0.7 / 0.8 when 0.1 more visible); BlazePose's own regions turn
#: with the body. So: only when nobody upright is accepted.
SURE = ACCEPT
#: A person found in a turned photo counts only when this much more visible than the
#: best upright one (a turned photo of an upright person gives confident nonsense).
TURN_MARGIN = 0.1
#: Turns of the photo tried, in this order (degrees counter-clockwise).
TURNS = (90, 270, 180)
_MAPPED = [INDEX[n] for n in MAPPING]


@dataclass
class Found:
    """What :func:`find_person` found: the chosen ``person`` (None: nobody), every
    person found, the status text, the turn of the photo it was found in (degrees),
    the region sources tried, and its doubts."""

    person: DetectedPerson | None
    people: list[DetectedPerson]
    why: str
    turned: int = 0
    sources: list[str] = field(default_factory=list)
    unsure: bool = False
    odd: bool = False  # its limbs cannot be one body (two people merged, a drawing)


# --- turning the photo -------------------------------------------------------------------------


def turn(rgb: np.ndarray, degrees: int) -> np.ndarray:
    """The photo turned counter-clockwise by a multiple of 90 degrees."""
    return np.ascontiguousarray(np.rot90(rgb, (degrees // 90) % 4))


def turned_back(p: DetectedPerson, degrees: int, width: int, height: int) -> DetectedPerson:
    """A person found in the photo turned by ``degrees``, in the photo's own pixels and
    camera axes (``width`` x ``height``: the photo's size, not the turned one's)."""
    k = (degrees // 90) % 4
    (u, v), (X, Y, Z) = p.keypoints.T, p.world.T
    if k == 1:
        kp, wl = np.column_stack([width - v, u]), np.column_stack([-Y, X, Z])
    elif k == 2:
        kp, wl = np.column_stack([width - u, height - v]), np.column_stack([-X, -Y, Z])
    elif k == 3:
        kp, wl = np.column_stack([v, height - u]), np.column_stack([Y, -X, Z])
    else:
        kp, wl = p.keypoints.copy(), p.world.copy()
    return DetectedPerson(kp, p.confidence.copy(), wl, _box(kp, width, height), p.score)


def _box(kp: np.ndarray, w: int, h: int) -> tuple[float, float, float, float]:
    lo = np.clip(kp.min(0), 0, [w, h])
    hi = np.clip(kp.max(0), 0, [w, h])
    return (float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))


# --- one body? ----------------------------------------------------------------------------------

#: Bones compared between the 2D points and BlazePose's own 3D guess of the body.
_BONES = (
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
)  # fmt: skip


def joint_oddity(p: DetectedPerson) -> np.ndarray:
    """Per BlazePose landmark (33), how far its 2D point lies from BlazePose's own 3D
    body (the world landmarks) projected onto the photo by the scaled rotation that
    fits the 14 mapped points best (robustly: the median scale), over the box's
    diagonal. One body seen by one camera projects close to its own 3D guess (about a
    perspective's worth); two people merged, or a figure of other proportions, do not."""
    w = p.world[_MAPPED, :2]
    k = p.keypoints[_MAPPED]
    wc, kc = np.median(w, 0), np.median(k, 0)
    a, b = w - wc, k - kc
    # 2D similarity (rotation + scale) by least squares on the centred points
    num = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    crs = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    den = max(float(np.sum(a * a)), 1e-12)
    c, s = num / den, crs / den
    proj = (p.world[:, :2] - wc) @ np.array([[c, s], [-s, c]]) + kc
    return np.linalg.norm(proj - p.keypoints, axis=1) / max(p.diagonal, 1.0)


def body_oddity(p: DetectedPerson) -> float:
    """The mapped points' median :func:`joint_oddity` (see there)."""
    return float(np.median(joint_oddity(p)[_MAPPED]))


#: A body whose points' median oddity is above this is flagged (not one body).
ODD = 0.12


# --- which person -------------------------------------------------------------------------------


def sure_points(p: DetectedPerson, width: int, height: int, min_confidence: float = 0.5) -> int:
    """How many of the 14 mapped points are sure and inside the photo."""
    kp = p.keypoints[_MAPPED]
    inside = (kp[:, 0] >= 0) & (kp[:, 0] < width) & (kp[:, 1] >= 0) & (kp[:, 1] < height)
    return int(np.sum(inside & (p.confidence[_MAPPED] >= min_confidence)))


#: Weights of :func:`annotator_score`: (complete, central, large). Chosen on the
#: validation renders (``eval --effort``'s kinds, seed 1: 16 with a bystander) among
#: 72 weightings with the mean visibility as a fourth term: the bystander was taken in
#: 0 of 16 (4 of 16 by the largest alone, 1 with the visibility's weight at 1).
CHOICE_WEIGHTS = (0.5, 2.0, 0.5)


def annotator_score(
    p: DetectedPerson, people: list[DetectedPerson], width: int, height: int
) -> float:
    """How much a person is the one an annotator means: complete (its sure points
    inside the photo, out of 14), central (1 at the photo's centre, 0 at a corner) and
    large (the square root of its area over the largest's), by :data:`CHOICE_WEIGHTS`."""
    complete = sure_points(p, width, height) / len(_MAPPED)
    bx, by, bw, bh = p.box
    off = math.hypot(bx + bw / 2 - width / 2, by + bh / 2 - height / 2)
    central = 1.0 - off / math.hypot(width / 2, height / 2)
    big = max(q.area for q in people)
    size = math.sqrt(p.area / big) if big > 0 else 0.0
    wc, wm, ws = CHOICE_WEIGHTS
    return wc * complete + wm * central + ws * size


def _why(p: DetectedPerson, people: list[DetectedPerson], width: int, height: int) -> str:
    n = sure_points(p, width, height)
    if len(people) == 1:
        return f"one person found, {n} of 14 joints sure"
    largest = max(people, key=lambda q: q.area)
    scores = sorted(annotator_score(q, people, width, height) for q in people)
    lead = "the most complete and central" if p is not largest else "the largest and most complete"
    out = f"{lead} of {len(people)} people ({n} of 14 joints sure"
    if p is not largest:
        m = sure_points(largest, width, height)
        out += f"; the largest has {m} sure"
    out += ")"
    if len(scores) > 1 and scores[-1] - scores[-2] < 0.15:
        out += ", a close call: Pick the detected person… for another"
    return out


# --- the search -----------------------------------------------------------------------------


def _merge(found: list[DetectedPerson], p: DetectedPerson) -> None:
    """Add ``p`` unless it is a person already found (then the more visible stays)."""
    for i, q in enumerate(found):
        if same_person(p, q):
            if quality(p) > quality(q):
                found[i] = p
            return
    found.append(p)


def _accepted(p: DetectedPerson) -> bool:
    return quality(p) >= ACCEPT and body_oddity(p) <= ODD


#: Once a person is accepted, look for another with the people found painted over
#: (:func:`_look_around`): BlazePose's detector on the whole photo gives one person
#: where there are two, often the bystander nearer the camera, and an annotator's
#: choice needs both.
LOOK_AROUND = True
#: Region sources searched in a turned photo (the finest tiles and the faces' fallback
#: cost the most and find upright people).
TURNED_SOURCES = ("the whole photo", "tiles of 1/2", "HOG people")


def _search(det: BlazePose, rgb: np.ndarray, degrees: int, every: bool, tried: list[str]):
    h, w = rgb.shape[:2]
    img = turn(rgb, degrees) if degrees else rgb
    found: list[DetectedPerson] = []
    for name, regions in det.region_sources(img):
        if degrees and name not in TURNED_SOURCES:
            continue
        tried.append(name if not degrees else f"{name}, turned {degrees}")
        for score, roi in regions:
            p = det.landmarks(img, score, roi)
            if p is not None:
                _merge(found, turned_back(p, degrees, w, h) if degrees else p)
        if not every and any(_accepted(p) for p in found):
            if LOOK_AROUND and not degrees:
                _look_around(det, img, found)
            break
    return [p for p in found if not any(partial_view(p, q) for q in found if q is not p)]


def _look_around(det: BlazePose, rgb: np.ndarray, found: list[DetectedPerson]) -> None:
    """The person detector once more on the photo with the people found covered by
    its mean colour; the landmarks of what it finds are read on the photo itself."""
    hidden = rgb.copy()
    mean = rgb.reshape(-1, 3).mean(0).astype(np.uint8)
    h, w = rgb.shape[:2]
    for p in found:
        x, y, bw, bh = p.box
        x0, y0 = max(int(x - 0.1 * bw), 0), max(int(y - 0.1 * bh), 0)
        x1, y1 = min(int(x + 1.1 * bw) + 1, w), min(int(y + 1.1 * bh) + 1, h)
        hidden[y0:y1, x0:x1] = mean
    for score, roi in det.photo_regions(hidden):
        p = det.landmarks(rgb, score, roi)
        if p is not None:
            _merge(found, p)


def _best(people: list[DetectedPerson]) -> float:
    return max((quality(p) for p in people if body_oddity(p) <= ODD), default=0.0)


#: A person is at a click when the click is this many torso lengths (the shoulders'
#: midpoint to the hips') from its torso's centre, at most.
AT_CLICK = 0.6
#: Sides of the regions the landmark model reads around a click, as fractions of the
#: photo's shorter side (with the sizes of the people found: a crowd's are alike).
CLICK_SIDES = (0.3, 0.5, 0.8)
_TORSO = [INDEX[n] for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]


def torso_distance(p: DetectedPerson, x: float, y: float) -> float:
    """How far the pixel is from the person's torso centre, in torso lengths."""
    k = p.keypoints[_TORSO]
    centre = k.mean(0)
    length = float(np.linalg.norm(k[:2].mean(0) - k[2:].mean(0)))
    return float(np.linalg.norm(centre - (x, y))) / max(length, 1.0)


def person_at(
    det: BlazePose,
    rgb: np.ndarray,
    pixel: tuple[float, float],
    people: list[DetectedPerson],
    current: DetectedPerson | None = None,
) -> DetectedPerson | None:
    """The person a click on a torso means. Of the people found (but ``current``, the
    person a pick replaces: the user picks because it is not the one they mean, and
    in a crowd two torsos lie at one click), the one whose torso is nearest the click
    when it is at it (:data:`AT_CLICK`); else the landmark model on
    regions centred on the click (:data:`CLICK_SIDES` and the people's own sizes), the
    result whose torso is nearest, when at it: the people every region source missed
    (a crowd, a person behind another; not ``current`` again). Else ``current`` when
    its torso is at the click, else, as before, the person whose box holds the click
    (:func:`core.photo.detect.choose`); None when nobody was found at all.

    In a crowd the person detector gives one region for people standing close, and a
    click on one torso lies in several boxes: the most visible of them was often
    another person (``eval --effort``, docs/detect.md)."""
    x, y = (float(v) for v in pixel)
    near = known_person_at(people, (x, y), current)
    if near is not None:
        return near
    h, w = rgb.shape[:2]
    sides = [f * min(w, h) for f in CLICK_SIDES]
    if people:
        sides.append(1.3 * float(np.median([max(p.box[2], p.box[3]) for p in people])))
    found = []
    with det.lock:
        for side in sorted(sides):
            p = det.landmarks(rgb, 0.0, (x, y, side, 0.0))
            if p is not None and not _is(p, current):
                found.append(p)
    near = _nearest_at(found, x, y)
    if near is not None:
        return near
    if current is not None and torso_distance(current, x, y) <= AT_CLICK:
        return current
    return choose(people, (x, y)) if people else None


def known_person_at(
    people: list[DetectedPerson], pixel: tuple[float, float], current: DetectedPerson | None = None
) -> DetectedPerson | None:
    """The first step of :func:`person_at`, which needs no detector: of the people found
    (other than ``current``, the person the photo has, whom a pick means to replace),
    the one whose torso is nearest the click, when at it; None otherwise."""
    x, y = (float(v) for v in pixel)
    return _nearest_at([p for p in people if not _is(p, current)], x, y)


def _is(p: DetectedPerson, current: DetectedPerson | None) -> bool:
    return current is not None and (p is current or same_person(p, current))


def _nearest_at(people: list[DetectedPerson], x: float, y: float) -> DetectedPerson | None:
    """Of the people whose torso is at (x, y), the nearest; None if nobody's is. Not
    the most visible: a click on a half-hidden torso means that person, not the one
    in front, and their boxes overlap as much as two views of one person's do
    (``eval --effort``'s picks on the shared photos: the nearest 3.45 corrections a
    person after the solve, the most visible of the views whose torsos coincide
    3.46, whose boxes overlap 3.61; docs/detect.md)."""
    at = [p for p in people if torso_distance(p, x, y) <= AT_CLICK]
    return min(at, key=lambda p: torso_distance(p, x, y)) if at else None


def find_person(
    det: BlazePose,
    rgb: np.ndarray,
    person: str | int | tuple[float, float] = "auto",
    every: bool = False,
    turns: tuple[int, ...] = TURNS,
) -> Found:
    """The person of a photo (see the module doc). ``person``: "auto" (the annotator's
    choice), "largest", an index into the people (largest first) or a pixel."""
    h, w = rgb.shape[:2]
    tried: list[str] = []
    pixel = not isinstance(person, (str, int, np.integer))
    with det.lock:
        upright = _search(det, rgb, 0, every or pixel, tried)
        found = decide(
            upright,
            lambda deg: _search(det, rgb, deg, False, tried),
            w, h, "auto" if pixel else person, tried, turns,
        )  # fmt: skip
    return at_pixel(det, rgb, person, found) if pixel else found


def at_pixel(
    det: BlazePose, rgb: np.ndarray, pixel, found: Found, current: DetectedPerson | None = None
) -> Found:
    """``found`` with the person at the clicked ``pixel`` chosen (:func:`person_at`;
    ``current``: the person a pick replaces), added to its people when the search had
    missed them."""
    p = person_at(det, rgb, pixel, found.people, current)
    if p is None:
        return Found(None, found.people, "nobody found at the click", 0, found.sources)
    known = any(q is p for q in found.people)
    people = found.people if known else sorted([*found.people, p], key=lambda q: -q.area)
    why = "the person at the click" + ("" if known else ", found around it")
    deg = found.turned if p is found.person else 0
    return Found(p, people, why, deg, found.sources, quality(p) < ACCEPT, body_oddity(p) > ODD)


def decide(
    upright: list[DetectedPerson],
    search_turned,
    width: int,
    height: int,
    person: str | int | tuple[float, float] = "auto",
    tried: list[str] | None = None,
    turns: tuple[int, ...] = TURNS,
) -> Found:
    """The choice of :func:`find_person` from the people found upright, asking
    ``search_turned(degrees)`` for the people of a turned photo when the upright ones
    are not sure enough (:data:`SURE`); a turned person replaces an upright one only
    when :data:`TURN_MARGIN` more visible."""
    pool = [(p, 0) for p in upright]
    best = _best(upright)
    for deg in turns if best < SURE else ():
        more = [p for p in search_turned(deg) if quality(p) >= best + TURN_MARGIN]
        pool += [(p, deg) for p in more]
        best = max(best, _best(more))
        if best >= SURE:
            break
    pool.sort(key=lambda f: -quality(f[0]))
    kept: list[tuple[DetectedPerson, int]] = []
    for p, deg in pool:  # one result per person, the most visible (of any turn)
        if not any(same_person(p, q) for q, _ in kept):
            kept.append((p, deg))
    turned = {id(p): deg for p, deg in kept}
    people = sorted((p for p, _ in kept), key=lambda p: -p.area)
    tried = tried if tried is not None else []
    if not people:
        return Found(None, [], "nobody found", 0, tried)
    if person == "auto":
        ok = [p for p in people if _accepted(p)] or people
        chosen = max(ok, key=lambda p: annotator_score(p, people, width, height))
        why = _why(chosen, people, width, height)
    else:
        chosen = choose(people, person)
        why = "the person picked" if not isinstance(person, str) else "the largest person"
    deg = turned[id(chosen)]
    if deg:
        why += f", found with the photo turned {deg} degrees"
    return Found(
        chosen, people, why, deg, tried, quality(chosen) < ACCEPT, body_oddity(chosen) > ODD
    )


# --- proportions ----------------------------------------------------------------------------

_LIMB_BONES = {
    "leg": (("hip", "knee"), ("knee", "ankle")),
    "arm": (("shoulder", "elbow"), ("elbow", "wrist")),
    "torso": (("hip", "shoulder"),),
}


def limb_ratios(p: DetectedPerson) -> dict[str, float]:
    """The legs' and the arms' 2D length per metre of BlazePose's 3D guess of them,
    over the torso's: about 1 for a grown-up's build (BlazePose guesses a grown-up's 3D
    body whatever it sees), under 1 for short limbs on a long body (a figurine, a
    cartoon, a small child). Bones seen mostly end-on are left out; a group with no
    bone left is missing."""
    per: dict[str, list[float]] = {}
    for group, bones in _LIMB_BONES.items():
        for side in ("left_", "right_"):
            for a, b in bones:
                i, j = INDEX[side + a], INDEX[side + b]
                w = p.world[j] - p.world[i]
                shown = float(np.hypot(w[0], w[1]))
                if shown < 0.5 * float(np.linalg.norm(w)) or shown < 1e-6:
                    continue
                per.setdefault(group, []).append(
                    float(np.linalg.norm(p.keypoints[j] - p.keypoints[i])) / shown
                )
    if "torso" not in per:
        return {}
    torso = float(np.median(per["torso"]))
    return {g: float(np.median(v)) / torso for g, v in per.items() if g != "torso"}
