"""The people ``posetrace eval --effort`` asks a user to pose: the labelled people of the
shared real photos and mannequin renders with known 3D truth, hard cases included.

A :class:`Target` is one person in one image with the 2D truth of the 14 photo joints
(:data:`core.body.skeleton.PHOTO_JOINTS`) in that image's own conventions, its box, where
a user clicks to pick it, and whether it is the photo's *subject* (the person a user
means when the photo shows one person of interest: the nobody-found and wrong-person
rates are counted over subjects only).

Real photos (``annotations.json`` of a photos folder): every labelled person is a target;
the only labelled person of a photo is its subject. Each dataset labels its own head
and neck: the head is the nose where labelled (COCO, OCHuman, PoseTrack), else the
crown (MPII, AI Challenger, MHP, CrowdPose's "head") or JHMDB's head centre; the neck is
MPII's upper neck, PoseTrack's head bottom or the dataset's "neck". Each is scored
against the solved figure's point of the same meaning (:data:`FIGURE_POINT`).

Renders (:func:`render_targets`): held-out test-subject poses as wooden mannequins with
a face (the renderer is passed in: core renders nothing), through cameras of these
kinds (:data:`RENDER_KINDS`), each its own random stream of the seed:

* ``plain``: ``core.evaluation.evaluate.random_camera`` (as ``eval --detect``);
* ``upside_down`` / ``horizontal``: the same camera rolled 180 / +-90 degrees about its
  axis (a handstand, a person lying or in a cartwheel, as the photo shows them);
* ``curled``: the 3% most compact test poses (3D extent), random cameras;
* ``from_above``: cameras 50-75 degrees above the person;
* ``small``: far cameras, the person 12-22% of the image height;
* ``beside``: an upright bystander 1.1-1.7 m to the side, 0-1.5 m nearer the camera
  (often larger than the subject, at the image's edge);
* ``overlap``: a bystander 0.2-0.6 m to the side and 0.8-2 m behind (partly hidden).

The head of a render is the mannequin's painted nose (what the detector sees), the
neck the character's ``neck`` landmark; the box is the truth joints' box grown by 10%
(as MPII's, which gives none).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, Character
from core.geometry.camera import PinholeCamera

#: The figure's point each label convention is scored against (a landmark name, or
#: "nose": :func:`core.photo.keypoints.nose_point` of the figure).
FIGURE_POINT = {
    "nose": "nose",
    "head_top": "head_top",
    "head": "head",
    "neck": "neck",
    **{n: n for n in PHOTO_JOINTS[2:]},
}

RENDER_KINDS = (
    "plain",
    "upside_down",
    "horizontal",
    "curled",
    "from_above",
    "small",
    "beside",
    "overlap",
)


@dataclass
class Target:
    """One person to pose in one image (see the module doc)."""

    name: str
    kind: str  # "photo:DATASET" or a render kind
    truth: dict[str, tuple[float, float]]  # PHOTO_JOINTS name -> pixel (labelled ones)
    convention: dict[str, str]  # PHOTO_JOINTS name -> key of FIGURE_POINT
    box: tuple[float, float, float, float]
    pick: tuple[float, float]  # where a user clicks on this person
    subject: bool
    others: list[tuple[float, float, float, float]] = field(default_factory=list)  # boxes
    image_key: str = ""  # targets of one image share it
    path: Path | None = None  # real photos
    x: np.ndarray | None = None  # renders: the true pose of ``ch`` ...
    camera: PinholeCamera | None = None  # ... seen through this camera
    figures: list[tuple[np.ndarray]] = field(default_factory=list)  # renders: every pose

    @property
    def is_render(self) -> bool:
        return self.x is not None


def grown_box(xy: np.ndarray, pad: float = 0.1) -> tuple[float, float, float, float]:
    lo, hi = xy.min(0), xy.max(0)
    d = pad * (hi - lo)
    lo, hi = lo - d, hi + d
    return (float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))


# --- real photos ------------------------------------------------------------------------------


def _photo_joint(rec: dict, name: str) -> tuple[str, tuple[float, float]] | None:
    """(convention, pixel) of one of the 14 joints in a labelled record, or None."""
    j = rec["joints"]
    if name == "head":
        if "nose" in j:
            return "nose", tuple(j["nose"][:2])
        if "head_top" in j:
            return "head_top", tuple(j["head_top"][:2])
        if "head" in j:  # CrowdPose's head is the crown, JHMDB's the head's centre
            return ("head" if rec["dataset"] == "jhmdb" else "head_top"), tuple(j["head"][:2])
        return None
    if name == "neck":
        for k in ("upper_neck", "head_bottom", "neck"):
            if k in j:
                return "neck", tuple(j[k][:2])
        return None
    return (name, tuple(j[name][:2])) if name in j else None


def photo_targets(photos: Path) -> list[Target]:
    """Every labelled person of ``photos/annotations.json`` (see the module doc)."""
    from core.evaluation.detect import label_box

    ann = json.loads((photos / "annotations.json").read_text())
    by_image: dict[str, list[dict]] = {}
    for r in ann:
        by_image.setdefault(r["image"], []).append(r)
    out = []
    for image, recs in by_image.items():
        boxes = [label_box(r) for r in recs]
        for k, rec in enumerate(recs):
            truth, conv = {}, {}
            for n in PHOTO_JOINTS:
                got = _photo_joint(rec, n)
                if got is not None:
                    conv[n], truth[n] = got[0], (float(got[1][0]), float(got[1][1]))
            out.append(
                Target(
                    name=f"{image}#{k}",
                    kind=f"photo:{rec['dataset']}",
                    truth=truth,
                    convention=conv,
                    box=boxes[k],
                    pick=_pick_pixel(truth, boxes[k]),
                    subject=len(recs) == 1,
                    others=[b for i, b in enumerate(boxes) if i != k],
                    image_key=image,
                    path=photos / image,
                )
            )
    return out


def _pick_pixel(truth: dict, box) -> tuple[float, float]:
    """Where a user clicks to pick a person: the middle of the labelled torso (shoulders
    and hips), else the middle of the labelled joints."""
    torso = [
        truth[n] for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip") if n in truth
    ]
    pts = np.array(torso if len(torso) >= 2 else list(truth.values()), dtype=float)
    if not len(pts):
        return (box[0] + box[2] / 2, box[1] + box[3] / 2)
    c = pts.mean(0)
    return (float(c[0]), float(c[1]))


# --- renders ------------------------------------------------------------------------------------


def nose_spec(ch: Character) -> dict:
    """The mannequin's painted nose as a body point (``app.render.sample_photo``'s face:
    the head sphere's centre plus (0, -0.01, 0.105) m in the head's frame)."""
    j = ch.joint_index("head")
    off = 0.5 * ch.joints[j].bone + np.array([0.0, -0.01, 0.105])
    return {"joint": "head", "offset": [float(v) for v in off]}


def truth_pixels(
    ch: Character, x: np.ndarray, cam: PinholeCamera
) -> dict[str, tuple[float, float]]:
    """The 14 photo joints of a render (the head: the painted nose) in pixels."""
    from core.solve.constraints import resolve_point

    specs = [nose_spec(ch) if n == "head" else n for n in PHOTO_JOINTS]
    pts = K.compile_points(
        ch, [resolve_point(ch, s, n) for s, n in zip(specs, PHOTO_JOINTS, strict=True)]
    )
    pix = cam.project(K.point_positions(ch, x, pts))
    return {n: (float(p[0]), float(p[1])) for n, p in zip(PHOTO_JOINTS, pix, strict=True)}


def _rolled(cam: PinholeCamera, degrees: float) -> PinholeCamera:
    a = math.radians(degrees)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1.0]])
    return cam.with_pose(Rz @ cam.R, Rz @ cam.t)


def _camera_at(rng, target: np.ndarray, dist: float, el_deg: float, size=None) -> PinholeCamera:
    from core.geometry.camera import look_at

    w = int(rng.choice([640, 800, 1024, 1280])) if size is None else size[0]
    h = w * 3 // 4 if size is None else size[1]
    az = rng.uniform(0, 2 * np.pi)
    el = math.radians(el_deg)
    eye = target + dist * np.array(
        [math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)]
    )
    R, t = look_at(eye, target)
    return PinholeCamera(width=w, height=h, fx=float(np.hypot(w, h)), R=R, t=t)


def _pools(ch: Character, db) -> dict[str, np.ndarray]:
    """Test-subject pose indices: all, the 3% most compact (curled), upright (bystanders)."""
    from core.data.dataset import train_test_split

    _, test = train_test_split(db)
    X = db.pose_vectors[test].copy()
    X[:, [0, 2]] = 0.0
    P = K.forward_batch(ch, X)
    extent = np.linalg.norm(P.max(1) - P.min(1), axis=1)
    up = P[:, ch.joint_index("head"), 1] - P[:, 0, 1]
    return {
        "all": test,
        "curled": test[extent <= np.percentile(extent, 3)],
        "upright": test[(up > 0.5) & (extent > np.percentile(extent, 40))],
    }


def _pose(db, i: int) -> np.ndarray:
    x = db.pose_vectors[int(i)].copy()
    x[[0, 2]] = 0.0
    return x


def render_specs(ch: Character, db, n_per_kind: int, seed: int = 0) -> Iterator[dict]:
    """The render cases (deterministic in ``seed``): kind, poses (subject first), camera."""
    from core.evaluation.evaluate import random_camera

    pools = _pools(ch, db)
    for k, kind in enumerate(RENDER_KINDS):
        rng = np.random.default_rng([seed, 23, k])
        for i in range(n_per_kind):
            pool = pools["curled"] if kind == "curled" else pools["all"]
            x = _pose(db, rng.choice(pool))
            P = K.joint_positions(ch, x)
            poses = [x]
            if kind in ("plain", "curled"):
                cam = random_camera(rng, x, ch)
            elif kind == "upside_down":
                cam = _rolled(random_camera(rng, x, ch), 180.0 + rng.uniform(-20, 20))
            elif kind == "horizontal":
                cam = _rolled(
                    random_camera(rng, x, ch), rng.choice([-90.0, 90.0]) + rng.uniform(-15, 15)
                )
            elif kind == "from_above":
                cam = _camera_at(rng, P.mean(0), rng.uniform(3.0, 5.0), rng.uniform(50, 75))
            elif kind == "small":
                w = int(rng.choice([1024, 1280]))
                h = w * 3 // 4
                height = float(P[:, 1].max() - P[:, 1].min()) + 0.25
                dist = math.hypot(w, h) * height / (rng.uniform(0.12, 0.22) * h)
                cam = _camera_at(rng, P.mean(0), dist, rng.uniform(-5, 20), (w, h))
            else:  # a second person
                cam = random_camera(rng, x, ch)
                other = _pose(db, rng.choice(pools["upright"]))
                right = cam.R[0] * np.array([1.0, 0.0, 1.0])
                right /= np.linalg.norm(right)
                back = cam.R[2] * np.array([1.0, 0.0, 1.0])
                back /= np.linalg.norm(back)
                side = rng.choice([-1.0, 1.0])
                if kind == "beside":
                    shift = side * rng.uniform(1.1, 1.7) * right - rng.uniform(0.0, 1.5) * back
                else:
                    shift = side * rng.uniform(0.2, 0.6) * right + rng.uniform(0.8, 2.0) * back
                other[0] += shift[0]
                other[2] += shift[2]
                poses.append(other)
            yield {"kind": kind, "index": i, "poses": poses, "camera": cam}


def render_targets(
    ch: Character,
    db,
    render: Callable[[list[tuple[Character, np.ndarray]], PinholeCamera], np.ndarray],
    n_per_kind: int,
    seed: int = 0,
) -> Iterator[tuple[Target, np.ndarray]]:
    """(target, image) for each render case (the subject is the first pose)."""
    for spec in render_specs(ch, db, n_per_kind, seed):
        cam = spec["camera"]
        truths = [truth_pixels(ch, x, cam) for x in spec["poses"]]
        boxes = [grown_box(np.array(list(t.values()))) for t in truths]
        truth = truths[0]
        img = render([(ch, x) for x in spec["poses"]], cam)
        yield (
            Target(
                name=f"{spec['kind']}_{spec['index']:02d}",
                kind=spec["kind"],
                truth=truth,
                convention={n: ("nose" if n == "head" else n) for n in PHOTO_JOINTS},
                box=boxes[0],
                pick=_pick_pixel(truth, boxes[0]),
                subject=True,
                others=boxes[1:],
                image_key=f"{spec['kind']}_{spec['index']:02d}",
                x=spec["poses"][0],
                camera=cam,
                figures=[(x,) for x in spec["poses"]],
            ),
            img,
        )
