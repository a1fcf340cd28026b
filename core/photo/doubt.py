"""Point at what is left: a "check me" score for every photo joint of a detected photo.

After Detect and the solve, the user should look first where the figure is most likely
wrong. :func:`check_scores` rates each of the 14 photo joints
(:data:`core.body.skeleton.PHOTO_JOINTS`) from what the constraint set and the solved
poses hold, so the window, ``posetrace session review`` and ``posetrace eval --effort``
compute the same thing from a session as from a fresh detection:

* **confidence**: the detector's visibility of the joint's point, read back from its
  sigma (``sigma = s0 / c`` per person, :func:`core.photo.detect.sigma_px`; the
  person's surest point gives ``s0``);
* **residual**: how far the solved figure left the detector's point, over the person's
  size (the solve disagreed with the detector there);
* **disagreement**: how far the joint moves between the solve and its alternatives
  (the other depth hypotheses, the other left/right assignment), over the person's size;
* **limb-length oddity**: how far the 2D bones ending at the joint are from the lengths
  the detector's own 3D guess gives them (the depth term's directions and the
  figure's bone lengths, one scale per person): a point on the wrong body part makes
  its bones too long or too short.

The score is :data:`WEIGHTS` applied to the four (each near 0 for a sure, agreeing,
well-proportioned joint and near 1 or more for a doubtful one); joints without a
detector point (the neck) are scored by their neighbours. Worst first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, Character
from core.photo.detect import DEPTH_SOURCE, SOURCE
from core.solve.constraints import ConstraintSet, Direction3D, Point2D, resolve_point

#: (confidence, residual, disagreement, limb-length oddity) weights, chosen among 255 on
#: the validation renders of ``posetrace eval --effort`` (seed 1, 64 renders): the top 3
#: hold 75% of the joints still wrong after the solve (of at most 3 a person); the
#: confidence alone 71%, the residual 66%, the disagreement 65%, the oddity 45%.
WEIGHTS = (1.0, 2.0, 2.0, 0.5)
#: A joint is drawn as doubtful (and stepped through) above this score: 3.4 joints a
#: person on the validation renders, 43% of them wrong, 64% of the wrong ones among them.
DOUBTFUL = 0.5

#: The detector point each photo joint is read from (the neck: none of its own).
_POINT_OF = {"head": "nose", **{n: n for n in PHOTO_JOINTS[2:]}}
_NECK_FROM = ("left_shoulder", "right_shoulder", "head")


@dataclass
class Check:
    """One joint's check-me score and its parts (see the module doc)."""

    joint: str
    score: float
    confidence: float
    residual: float
    disagreement: float
    oddity: float

    def reason(self) -> str:
        parts = {
            "unsure": 1.0 - self.confidence,
            "the solve moved it": WEIGHTS[1] * self.residual,
            "the alternatives disagree": WEIGHTS[2] * self.disagreement,
            "its limb's length is odd": WEIGHTS[3] * self.oddity,
        }
        return max(parts, key=parts.get)

    def to_dict(self) -> dict:
        return {
            "joint": self.joint,
            "score": round(self.score, 3),
            "why": self.reason(),
            "confidence": round(self.confidence, 3),
            "residual": round(self.residual, 3),
            "disagreement": round(self.disagreement, 3),
            "oddity": round(self.oddity, 3),
        }


def _detector_points(cset: ConstraintSet) -> dict[str, Point2D]:
    return {
        c.id.removeprefix("det-"): c
        for c in cset
        if isinstance(c, Point2D) and c.source == SOURCE and c.id.startswith("det-")
    }


def _pixels(ch: Character, x: np.ndarray, cam, specs: list) -> np.ndarray:
    pts = K.compile_points(ch, [resolve_point(ch, s, "check") for s in specs])
    return cam.project(K.point_positions(ch, x, pts))


def _oddity(ch: Character, cset: ConstraintSet, det: dict[str, Point2D]) -> dict[str, float]:
    """Per detector point name: how far its bones' 2D vectors are from what the depth
    term's 3D directions predict (the figure's bone lengths, one scale per person): the
    worst over its bones of |log(length ratio)| plus the angle (radians) between the 2D
    bone and the 3D direction's projection."""
    x0 = ch.neutral_pose()
    rows = []
    for c in cset:
        if not (isinstance(c, Direction3D) and c.source == DEPTH_SOURCE):
            continue
        ends = _bone_ends(c.id, det)
        if ends is None:
            continue
        a, b = ends
        pts = K.compile_points(ch, [resolve_point(ch, det[n].point, n) for n in (a, b)])
        P = K.point_positions(ch, x0, pts)
        length = float(np.linalg.norm(P[1] - P[0]))
        shown = np.asarray(c.direction[:2], dtype=float)
        along = float(np.linalg.norm(shown))  # how much of the bone shows
        if along < 0.5 or length < 1e-6:
            continue  # a bone seen end-on: its 2D length and direction say little
        v = np.subtract(det[b].target, det[a].target)
        l2d = float(np.linalg.norm(v))
        cos = float(v @ shown) / max(l2d * along, 1e-9)
        rows.append((a, b, l2d / (along * length), math.acos(max(-1.0, min(1.0, cos)))))
    if not rows:
        return {}
    scale = float(np.median([r for _, _, r, _ in rows]))
    out: dict[str, float] = {}
    for a, b, r, angle in rows:
        v = abs(math.log(max(r, 1e-6) / max(scale, 1e-6))) + angle
        out[a] = max(out.get(a, 0.0), v)
        out[b] = max(out.get(b, 0.0), v)
    return out


def _bone_ends(cid: str, det: dict) -> tuple[str, str] | None:
    """The two detector point names of a depth term id ``det-depth-A-B``."""
    body = cid.removeprefix("det-depth-")
    for a in det:
        if body.startswith(a + "-") and body[len(a) + 1 :] in det:
            return a, body[len(a) + 1 :]
    return None


def check_parts(
    ch: Character,
    cset: ConstraintSet,
    x: np.ndarray,
    alternatives: list[np.ndarray] = (),
    camera: str = "photo",
) -> dict[str, tuple[float, float, float, float]]:
    """Per photo joint with a detector point: (1 - confidence, residual, disagreement,
    limb-length oddity), see the module doc."""
    cam = cset.cameras[camera]
    det = _detector_points(cset)
    if not det:
        return {}
    targets = np.array([c.target for c in det.values()], dtype=float)
    size = max(float(np.linalg.norm(targets.max(0) - targets.min(0))), 1.0)
    s0 = min(c.sigma_value for n, c in det.items() if n != "nose")
    specs = [det[_POINT_OF[j]].point if _POINT_OF.get(j) in det else j for j in PHOTO_JOINTS]
    shown = _pixels(ch, x, cam, specs)
    alts = [_pixels(ch, a, cam, specs) for a in alternatives]
    odd = _oddity(ch, cset, det)

    def moved(k: int) -> float:
        return max((float(np.linalg.norm(a[k] - shown[k])) for a in alts), default=0.0) / size

    out: dict[str, tuple[float, float, float, float]] = {}
    for k, j in enumerate(PHOTO_JOINTS):
        name = _POINT_OF.get(j)
        c = det.get(name) if name else None
        if c is None:
            continue
        factor = 3.0 if name == "nose" else 1.0  # the nose's sigma is 3x (its mapping)
        conf = min(1.0, s0 * factor / c.sigma_value) if c.enabled else 0.0
        resid = float(np.linalg.norm(shown[k] - np.asarray(c.target))) / size
        out[j] = (1.0 - conf, resid, moved(k), odd.get(name, 0.0))
    near = [out[n] for n in _NECK_FROM if n in out]
    if near:  # the neck: its neighbours' doubts, its own disagreement
        m = np.mean(near, axis=0)
        out["neck"] = (float(m[0]), float(m[1]), moved(PHOTO_JOINTS.index("neck")), float(m[3]))
    return out


def check_scores(
    ch: Character,
    cset: ConstraintSet,
    x: np.ndarray,
    alternatives: list[np.ndarray] = (),
    camera: str = "photo",
) -> list[Check]:
    """The photo joints' check-me scores, worst first (see the module doc). ``ch``: the
    figure the poses are of; ``x``: the pose shown; ``alternatives``: the other
    hypotheses' and the other left/right assignment's poses."""
    out = []
    for j, (u, r, d, o) in check_parts(ch, cset, x, alternatives, camera).items():
        score = WEIGHTS[0] * u + WEIGHTS[1] * r + WEIGHTS[2] * d + WEIGHTS[3] * o
        out.append(Check(j, score, 1.0 - u, r, d, o))
    return sorted(out, key=lambda c: -c.score)


def doubtful(checks: list[Check], threshold: float = DOUBTFUL) -> list[Check]:
    """The joints worth a look, worst first."""
    return [c for c in checks if c.score > threshold]
