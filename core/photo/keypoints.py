"""2D keypoints from detectors (COCO, OpenPose) as point constraints on the photo.

Read formats (:func:`read_keypoints`):

* COCO results: a JSON list of ``{"image_id", "keypoints": [x, y, v] * 17, "score"}``
  (``v`` a confidence). ``image_id`` matches a photo whose stem is that string or,
  for an integer, a photo whose stem is that number (COCO names ``000000000139.jpg``).
* COCO dataset: ``{"images": [{"id", "file_name", ...}], "annotations": [...]}``;
  here ``v`` is a visibility flag: 2 (visible) -> confidence 1, 1 (labelled but
  hidden: its position is the annotator's guess) -> 0.5, 0 (not labelled) -> dropped.
  Photos are matched by ``file_name``.
* OpenPose: ``{"people": [{"pose_keypoints_2d": [...]}]}``, BODY_25 (75 numbers) or
  COCO-18 (54); OpenPose writes one ``IMAGE_keypoints.json`` per photo, matched by
  the stem (``IMAGE``). Undetected keypoints are ``0, 0, 0`` (confidence 0: dropped).

Mapping to the character (the detectors' left is the person's left, as ours):
shoulders, elbows, wrists, hips, knees and ankles map to the landmarks of the same
name; BODY_25's big toes to ``left_toe`` / ``right_toe`` (the toe tips).

* Nose: COCO's nose is the tip of the nose, 10 cm or so in front of the head's
  centre, so mapping it to ``head`` would pull the head forward or down by that
  much (about 40 px for a person filling 80% of a 960 px photo). It becomes a point
  on the head bone instead: :func:`nose_point`, 10 cm in front of ``head`` (the
  head bone's midpoint) in the character's mean pose. The character is a
  skeleton without a face, so that offset is an anthropometric guess (good to a
  few cm, not measured), hence a sigma :data:`NOSE_SIGMA_FACTOR` times larger. It
  still tells which way the head turns, which ``head`` alone cannot. Eyes and ears
  are not used.
* Neck (OpenPose): the network was trained on the midpoint of the two shoulders
  (COCO has no neck), which on this character is 3 cm below ``neck`` and 7 cm above
  ``neck_base``. It becomes the point on the lower neck bone at the shoulders'
  midpoint in the mean pose (:func:`neck_point`).
* Skipped: BODY_25's mid-hip (the hips' midpoint, 10 cm below our pelvis joint: no
  information beyond the two hips), small toes and heels (no matching point).

Hips: ``left_hip`` / ``right_hip`` are the annotator hips (a little outside the
motion-capture hip centres, measured on labelled photos: ``docs/landmarks.md``), so
detector hips, trained on such labels, land where they were meant.

Confidence -> sigma: ``sigma = sigma_px / c`` (``c`` clipped to [0, 1]; default
``sigma_px`` = 2 px, the sigma of a click), so a keypoint of confidence ``c`` weighs
``c**2`` as much as a click in the energy (``1 / sigma**2``). Keypoints below
``min_confidence`` (default 0.3) are dropped.

Which person: ``person="largest"`` (default: the widest spread of confident
keypoints, i.e. the main subject of a reference photo), ``"score"`` (the detector's
score; OpenPose has none: the mean confidence of the detected keypoints), or an
index into the file's list of people.

Imported constraints carry ``source="keypoints"``; importing again replaces them
and leaves the user's own constraints alone. Errors are :class:`SessionError`
naming the file and the field.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import SessionError
from core.limits import MAX_COORDINATE
from core.util.checks import short

SOURCE = "keypoints"
DEFAULT_MIN_CONFIDENCE = 0.3
DEFAULT_SIGMA_PX = 2.0
NOSE_SIGMA_FACTOR = 3.0
NOSE = "nose"
NECK = "neck_mid_shoulders"

COCO17 = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
OPENPOSE_COCO18 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist", "right_hip", "right_knee",
    "right_ankle", "left_hip", "left_knee", "left_ankle",
    "right_eye", "left_eye", "right_ear", "left_ear",
)  # fmt: skip
OPENPOSE_BODY25 = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist", "mid_hip", "right_hip",
    "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle",
    "right_eye", "left_eye", "right_ear", "left_ear",
    "left_big_toe", "left_small_toe", "left_heel",
    "right_big_toe", "right_small_toe", "right_heel",
)  # fmt: skip
LAYOUTS = {"coco17": COCO17, "coco18": OPENPOSE_COCO18, "body25": OPENPOSE_BODY25}

_SAME = (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
#: Detector keypoint name -> body point (a landmark, or NOSE / NECK: see the module doc).
MAPPING: dict[str, str] = {
    **{n: n for n in _SAME},
    "left_big_toe": "left_toe",
    "right_big_toe": "right_toe",
    "nose": NOSE,
    "neck": NECK,
}


@dataclass
class Person:
    """One detected person: keypoints ``(K, 3)`` (x, y, confidence in [0, 1]) in
    ``layout`` order, and the detector's score (``nan`` when it gives none)."""

    keypoints: np.ndarray
    layout: str
    score: float = math.nan

    def names(self) -> tuple[str, ...]:
        return LAYOUTS[self.layout]

    def spread(self, min_confidence: float) -> float:
        """Diagonal (pixels) of the box around the keypoints at or above the threshold."""
        ok = self.keypoints[:, 2] >= min_confidence
        if ok.sum() < 2:
            return 0.0
        xy = self.keypoints[ok, :2]
        return float(np.linalg.norm(xy.max(0) - xy.min(0)))

    def rank_score(self) -> float:
        if math.isfinite(self.score):
            return self.score
        c = self.keypoints[:, 2]
        return float(c[c > 0].mean()) if (c > 0).any() else 0.0


@dataclass
class KeypointImage:
    """The people a file gives for one photo; ``key`` identifies the photo (see
    :func:`match`): a file name, a stem, or a COCO integer id. ``size``: the image
    size the file states (COCO dataset form), else ``None``."""

    key: str | int
    people: list[Person]
    source: str  # the keypoint file, for messages
    size: tuple[int, int] | None = None


# --- character points -------------------------------------------------------------------


def _mean_pose_points(ch) -> dict[str, dict]:
    from core.body import kinematics as K

    x = ch.neutral_pose()  # q = 0: every joint at the data's mean rotation, head upright
    P, W = K.world_transforms(ch, x)
    pos = dict(zip(ch.names, P, strict=True))

    def local(joint: str, world: np.ndarray) -> dict:
        j = ch.joint_index(joint)
        off = W[j].T @ (world - P[j])
        return {"joint": joint, "offset": [round(float(v), 4) for v in off]}

    # facing direction: the toes point forward in the mean pose
    fwd = pos["ltoes"] + pos["rtoes"] - pos["lfoot"] - pos["rfoot"]
    fwd[1] = 0.0
    fwd /= np.linalg.norm(fwd)
    jh = ch.joint_index("head")
    nose = pos["head"] + W[jh] @ (0.5 * ch.joints[jh].bone) + 0.10 * fwd  # head.mid + 10 cm
    mid = 0.5 * (pos["lhumerus"] + pos["rhumerus"])
    return {NOSE: local("head", nose), NECK: local("lowerneck", mid)}


def nose_point(ch) -> dict:
    """The tip of the nose as a body point on the head bone (see the module doc)."""
    return _mean_pose_points(ch)[NOSE]


def neck_point(ch) -> dict:
    """The shoulders' midpoint (OpenPose's neck) as a point on the lower neck bone."""
    return _mean_pose_points(ch)[NECK]


def body_point(ch, keypoint: str, _points: dict | None = None) -> str | dict | None:
    """The body point a detector keypoint maps to, or ``None`` (not used)."""
    target = MAPPING.get(keypoint)
    if target in (NOSE, NECK):
        return dict((_points or _mean_pose_points(ch))[target])
    return target


# --- reading ----------------------------------------------------------------------------


def _numbers(v: Any, where: str, counts: tuple[int, ...]) -> np.ndarray:
    want = " or ".join(str(c) for c in counts)
    if not isinstance(v, list):
        raise SessionError(f"{where}: expected a list of {want} numbers, got {type(v).__name__}")
    if len(v) not in counts:
        raise SessionError(f"{where}: expected {want} numbers, got {len(v)}")
    for k, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise SessionError(f"{where}[{k}]: expected a number, got {short(x)}")
        if not _finite(x):
            raise SessionError(f"{where}[{k}]: must be finite, got {short(x)}")
    return np.array(v, dtype=float).reshape(-1, 3)


def _finite(x: int | float) -> bool:
    """Finite and within :data:`~core.limits.MAX_COORDINATE` (pixels, confidences)."""
    try:
        return math.isfinite(x) and abs(x) <= MAX_COORDINATE
    except OverflowError:  # an int too large for a float
        return False


def _score(v: Any, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not _finite(v):
        raise SessionError(f"{where}: expected a finite number, got {short(v)}")
    return float(v)


def _confidences(kp: np.ndarray) -> np.ndarray:
    kp = kp.copy()
    kp[:, 2] = np.clip(kp[:, 2], 0.0, 1.0)  # some detectors write logits > 1
    return kp


def openpose_key(path: Path) -> str:
    """``IMAGE_keypoints.json`` -> ``IMAGE`` (OpenPose's file naming)."""
    stem = path.stem
    return stem[: -len("_keypoints")] if stem.endswith("_keypoints") else stem


def read_keypoints(path: str | os.PathLike) -> list[KeypointImage]:
    """Every photo's people in a COCO (results or dataset) or OpenPose JSON file."""
    from core.util.fileio import read_json

    path = Path(path)
    d = read_json(path, SessionError)
    src = str(path)
    try:
        if isinstance(d, list):
            return _coco_results(d, src)
        if isinstance(d, Mapping) and "people" in d:
            return [_openpose(d, src, openpose_key(path))]
        if isinstance(d, Mapping) and "annotations" in d:
            return _coco_dataset(d, src)
    except SessionError as exc:
        raise SessionError(f"{src}: {exc}") from None
    raise SessionError(
        f"{src}: not a keypoint file (expected a COCO results list, a COCO dataset with "
        "'images' and 'annotations', or OpenPose's 'people')"
    )


def _openpose(d: Mapping, src: str, key: str) -> KeypointImage:
    people = d["people"]
    if not isinstance(people, list):
        raise SessionError("people: expected a list")
    out = []
    for i, p in enumerate(people):
        where = f"people[{i}]"
        if not isinstance(p, Mapping):
            raise SessionError(f"{where}: expected an object")
        if "pose_keypoints_2d" not in p:
            raise SessionError(f"{where}.pose_keypoints_2d: missing")
        kp = _numbers(p["pose_keypoints_2d"], f"{where}.pose_keypoints_2d", (75, 54))
        out.append(Person(_confidences(kp), "body25" if len(kp) == 25 else "coco18"))
    return KeypointImage(key, out, src)


def _coco_person(a: Any, where: str) -> tuple[Any, Person]:
    if not isinstance(a, Mapping):
        raise SessionError(f"{where}: expected an object")
    if "image_id" not in a:
        raise SessionError(f"{where}.image_id: missing")
    iid = a["image_id"]
    if isinstance(iid, bool) or not isinstance(iid, (int, str)):
        raise SessionError(f"{where}.image_id: expected an integer or a string, got {short(iid)}")
    if "keypoints" not in a:
        raise SessionError(f"{where}.keypoints: missing")
    kp = _numbers(a["keypoints"], f"{where}.keypoints", (51,))
    return iid, Person(kp, "coco17", _score(a.get("score"), f"{where}.score"))


def _coco_results(d: list, src: str) -> list[KeypointImage]:
    by: dict[Any, list[Person]] = {}
    for i, a in enumerate(d):
        iid, p = _coco_person(a, f"[{i}]")
        p.keypoints = _confidences(p.keypoints)
        by.setdefault(iid, []).append(p)
    return [KeypointImage(k, v, src) for k, v in by.items()]


def _coco_dataset(d: Mapping, src: str) -> list[KeypointImage]:
    images = d.get("images")
    if not isinstance(images, list):
        raise SessionError("images: expected a list of {'id', 'file_name'}")
    files: dict[Any, tuple[str, tuple[int, int] | None]] = {}
    for i, im in enumerate(images):
        if not isinstance(im, Mapping) or "id" not in im:
            raise SessionError(f"images[{i}].id: missing")
        iid = im["id"]
        if isinstance(iid, bool) or not isinstance(iid, (int, str)):
            raise SessionError(f"images[{i}].id: expected an integer or a string, got {short(iid)}")
        fn = im.get("file_name")
        if not isinstance(fn, str) or not fn:
            raise SessionError(f"images[{i}].file_name: expected a file name, got {short(fn)}")
        w, h = im.get("width"), im.get("height")
        ok = all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (w, h))
        if iid in files:  # whose keypoints would they be? (they went to the last silently)
            raise SessionError(
                f"images[{i}].id: {iid!r} is also the id of {files[iid][0]!r}: an id names "
                f"one image (here {fn!r} too)"
            )
        files[iid] = (fn, (w, h) if ok else None)
    anns = d["annotations"]
    if not isinstance(anns, list):
        raise SessionError("annotations: expected a list")
    by: dict[Any, list[Person]] = {}
    for i, a in enumerate(anns):
        iid, p = _coco_person(a, f"annotations[{i}]")
        if iid not in files:
            raise SessionError(f"annotations[{i}].image_id: {iid!r} is not in 'images'")
        v = p.keypoints[:, 2]
        if not np.all(np.isin(v, (0, 1, 2))):
            raise SessionError(f"annotations[{i}].keypoints: visibility flags must be 0, 1 or 2")
        p.keypoints[:, 2] = np.select([v == 2, v == 1], [1.0, 0.5], 0.0)
        by.setdefault(iid, []).append(p)
    return [KeypointImage(files[k][0], v, src, files[k][1]) for k, v in by.items()]


# --- to constraints -----------------------------------------------------------------------


def choose_person(people: list[Person], person: str | int, min_confidence: float) -> Person:
    """``"largest"``, ``"score"`` or an index (see the module doc)."""
    if not people:
        raise SessionError("no people detected")
    if isinstance(person, int) and not isinstance(person, bool):
        if not 0 <= person < len(people):
            raise SessionError(f"person {person}: the file has {len(people)} people")
        return people[person]
    if person == "largest":
        return max(people, key=lambda p: (p.spread(min_confidence), p.rank_score()))
    if person == "score":
        return max(people, key=lambda p: (p.rank_score(), p.spread(min_confidence)))
    raise SessionError(f"person: expected 'largest', 'score' or an index, got {person!r}")


def to_constraints(
    ch,
    p: Person,
    camera: str = "photo",
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    sigma_px: float = DEFAULT_SIGMA_PX,
) -> list:
    """Point2D constraints (``source="keypoints"``) for the person's confident keypoints."""
    from core.solve.constraints import Point2D

    if not (0.0 <= min_confidence <= 1.0):
        raise SessionError(f"min_confidence must be in [0, 1], got {min_confidence}")
    if not (math.isfinite(sigma_px) and sigma_px > 0):
        raise SessionError(f"sigma_px must be > 0, got {sigma_px}")
    out = []
    floor = max(min_confidence, 1e-3)  # a confidence-0 keypoint is never used
    pts = _mean_pose_points(ch)
    for name, (x, y, c) in zip(p.names(), p.keypoints, strict=True):
        bp = body_point(ch, name, pts)
        if bp is None or c < floor:
            continue
        s = sigma_px / c * (NOSE_SIGMA_FACTOR if MAPPING[name] == NOSE else 1.0)
        out.append(
            Point2D(
                point=bp,
                target=(float(x), float(y)),
                camera=camera,
                sigma=float(s),
                source=SOURCE,
                id=f"kp-{name}",
            )
        )
    return out


def apply_to_set(
    cset,
    constraints: list,
    sources: Sequence[str] = (SOURCE,),
    stands_for: Callable[[Any], str | None] | None = None,
) -> int:
    """Replace the set's earlier machine-made constraints (of ``sources``: imported
    keypoints unless told otherwise; :func:`core.photo.detect.apply_to_set` passes the
    detector's) with ``constraints``; returns how many were added. A body point the
    user clicked keeps the user's click: the machine's is not added (two clicks on one
    point would pull it two ways), nor one that ``stands_for`` (a constraint -> the
    landmark it stands for) maps to a landmark the user clicked."""
    return len(cset.replace_source(tuple(sources), constraints, stands_for))


# --- into a session ---------------------------------------------------------------------


def keypoint_files(path: str | os.PathLike, exclude: Path | None = None) -> list[Path]:
    """A file, or every ``*.json`` directly inside a folder (sorted), minus ``exclude``."""
    p = Path(path)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() == ".json")
        if exclude is not None:
            files = [f for f in files if os.path.abspath(f) != os.path.abspath(exclude)]
        return files
    return [p]


class PhotoIndex:
    """The session's photos by file name, stem and numeric stem, built once (each
    photo's path resolved once: a lookup per keypoint entry is a dict access)."""

    def __init__(self, session) -> None:
        self.by_name: dict[str, list[int]] = {}
        self.by_stem: dict[str, list[int]] = {}
        self.by_number: dict[int, list[int]] = {}
        for i in range(len(session)):
            p = session.resolve_image(i)
            self.by_name.setdefault(p.name, []).append(i)
            self.by_stem.setdefault(p.stem, []).append(i)
            # ASCII digits only: '²' and '①' are "digits" to str.isdigit and not to int()
            if p.stem.isascii() and p.stem.isdigit():
                self.by_number.setdefault(int(p.stem), []).append(i)

    def match(self, key: str | int) -> list[int]:
        """Photos a keypoint entry names: the same file name, else the same stem, else
        (an integer COCO id) the stem with that number."""
        if isinstance(key, int):
            return list(self.by_number.get(key, []))
        base = Path(key.replace("\\", "/")).name
        hits = self.by_name.get(base)
        if hits:
            return list(hits)
        stem = Path(base).stem
        return sorted(set(self.by_stem.get(base, [])) | set(self.by_stem.get(stem, [])))


def match(session, key: str | int) -> list[int]:
    """Session items a keypoint entry names (see :class:`PhotoIndex`; build the index
    once to match many entries)."""
    return PhotoIndex(session).match(key)


@dataclass
class ImportReport:
    imported: dict[int, int]  # item index -> constraints imported
    unmatched: list[str]  # keypoint entries with no session photo
    ambiguous: list[str]  # entries naming several photos (not imported)
    empty: list[str]  # photos where nobody was detected (their old keypoints removed)


def import_keypoints(
    session,
    path: str | os.PathLike,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    person: str | int = "largest",
    sigma_px: float = DEFAULT_SIGMA_PX,
) -> ImportReport:
    """Import a keypoint file or folder into the matching items of ``session``.

    All or nothing: every file is read and checked before any item changes, so a bad
    file raises :class:`SessionError` (naming it) and leaves the session as it was.
    """
    files = keypoint_files(path, exclude=session.path)
    if not files:
        raise SessionError(f"{path}: no .json keypoint files")
    entries = [e for f in files for e in read_keypoints(f)]
    report = ImportReport({}, [], [], [])
    plans: dict[int, tuple[Any, list]] = {}
    index = PhotoIndex(session)
    for e in entries:
        label = f"{e.source}: {e.key}"
        hits = index.match(e.key)
        if not hits:
            report.unmatched.append(label)
            continue
        if len(hits) > 1:
            report.ambiguous.append(label)
            continue
        i = hits[0]
        cset = session.constraint_set(i)
        if "photo" not in cset.cameras:
            raise SessionError(f"items[{i}]: no 'photo' camera to put the keypoints on")
        cam = cset.cameras["photo"]
        if e.size is not None and e.size != (cam.width, cam.height):
            raise SessionError(
                f"{label}: the keypoints are for a {e.size[0]}x{e.size[1]} image, "
                f"{session.items[i].image} is {cam.width}x{cam.height}"
            )
        if not e.people:
            cons = []
        else:
            try:
                p = choose_person(e.people, person, min_confidence)
            except SessionError as exc:
                raise SessionError(f"{label}: {exc}") from None
            cons = to_constraints(session.character, p, "photo", min_confidence, sigma_px)
        if not cons:
            report.empty.append(label)
        apply_to_set(cset, cons)
        plans[i] = (cset, cons)
    for i, (cset, cons) in sorted(plans.items()):
        session.update_item(i, constraints=cset)
        report.imported[i] = len(cons)
    return report
