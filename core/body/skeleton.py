"""The one character of the project: joints, coordinates, rest offsets, limits, body points.

The character is derived from the CMU skeleton (31 bones). It keeps the CMU
hierarchy so BVH export keeps its shape, but only 16 joints carry coordinates:
10 ball joints (3 coordinates: a rotation vector relative to the joint's zero
rotation, expressed in the bone's ASF ``axis`` frame), 4 hinges (knees, elbows:
one angle about the ASF x axis) and 2 saddles (ankles: rx rz, CMU's own DOFs).
Toes, fingers, thumbs, hands, the forearm twist and the clavicles (constant in
every clip of the CMU data, so nothing a prior could learn) are rigid children.
That gives D = 38 joint coordinates (the paper used 40); the root's translation
and orientation (rotation vector) come first in the pose vector
``x = (t, r, q)``, 6 + D numbers.

Joint ``j`` sits at the *start* of CMU bone ``j`` (``lfemur`` is the hip,
``ltibia`` the knee, ``lfoot`` the ankle, ``lhumerus`` the shoulder, ``lradius``
the elbow, ``lhand`` the wrist). In the rest pose every local frame is aligned
with the world (as in ASF), so a joint's offset is its parent's bone vector, and
a local rotation is a plain world-aligned rotation ``A_j``:

    W_j = W_parent A_j,   p_j = p_parent + W_parent @ offset_j.

Rest geometry is the average over the training subjects' ASF files (lengths in
ASF units x 0.056444 m), see :func:`build_character`. Joint limits are per
coordinate boxes learned from the pose database (robust percentiles, widened),
see :func:`limits_from_poses`. The built character is stored in
``resources/character.json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import DatasetError, MocapFormatError
from core.mocap.asf import AsfSkeleton

FORMAT = "posetrace-character"
FORMAT_VERSION = 1

#: (CMU bone, BVH export name, kind override). ``None``: derived from the ASF dofs.
CHARACTER_SPEC: tuple[tuple[str, str, str | None], ...] = (
    ("root", "Hips", "free"),
    ("lhipjoint", "LHipJoint", "rigid"),
    ("lfemur", "LeftUpLeg", None),
    ("ltibia", "LeftLeg", None),
    ("lfoot", "LeftFoot", None),
    ("ltoes", "LeftToeBase", "rigid"),
    ("rhipjoint", "RHipJoint", "rigid"),
    ("rfemur", "RightUpLeg", None),
    ("rtibia", "RightLeg", None),
    ("rfoot", "RightFoot", None),
    ("rtoes", "RightToeBase", "rigid"),
    ("lowerback", "LowerBack", None),
    ("upperback", "Spine", None),
    ("thorax", "Spine1", None),
    ("lowerneck", "Neck", None),
    ("upperneck", "Neck1", None),
    ("head", "Head", None),
    ("lclavicle", "LeftShoulder", "rigid"),
    ("lhumerus", "LeftArm", None),
    ("lradius", "LeftForeArm", None),
    ("lwrist", "LeftForeArmRoll", "rigid"),
    ("lhand", "LeftHand", "rigid"),
    ("lfingers", "LeftHandIndex1", "rigid"),
    ("lthumb", "LeftHandThumb1", "rigid"),
    ("rclavicle", "RightShoulder", "rigid"),
    ("rhumerus", "RightArm", None),
    ("rradius", "RightForeArm", None),
    ("rwrist", "RightForeArmRoll", "rigid"),
    ("rhand", "RightHand", "rigid"),
    ("rfingers", "RightHandIndex1", "rigid"),
    ("rthumb", "RightHandThumb1", "rigid"),
)

#: Friendly names for body points a user clicks; value: (joint, where on its bone).
#: "where" is "joint" (the bone's start), "mid", "end", a number f (the point f x the
#: bone vector from the joint: 0.5 is "mid", 2 lies a bone's length past the end), or
#: ``(f, (dx, dy, dz))``: that point plus an offset in units of the bone's length, in
#: the bone's rest frame. Both scale with the bone, so a scaled character keeps them.
#: The landmarks people click mean what annotators label (COCO / MPII / LSP / AI
#: Challenger style), measured on real labelled photos (:mod:`docs.tools.landmark_fit`,
#: ``docs/landmarks.md``): ``head_top`` is the crown, 2.18 head bones above the head
#: joint (11.7 cm above the CMU head bone's end, ``head.end``); ``left_hip`` /
#: ``right_hip`` sit 1.1 cm outside and 0.3 cm above the mocap hip centres
#: (``left_hip_joint`` / ``right_hip_joint``, the ``lfemur`` / ``rfemur`` joints); the
#: MPII upper neck measured 0.6 cm from the ``upperneck`` joint (within its standard
#: error), so ``neck`` stays that joint. The mocap joints keep their own names.
LANDMARKS: dict[str, tuple[str, str | float | tuple[float, tuple[float, float, float]]]] = {
    "pelvis": ("root", "joint"),
    "head": ("head", "mid"),
    "head_top": ("head", 2.177),
    "neck": ("upperneck", "joint"),
    "neck_base": ("lowerneck", "joint"),
    "chest": ("thorax", "joint"),
    "left_shoulder": ("lhumerus", "joint"),
    "left_elbow": ("lradius", "joint"),
    "left_wrist": ("lhand", "joint"),
    "left_hand": ("lfingers", "joint"),
    "left_hip": ("lhipjoint", (1.0, (0.0771, 0.0238, 0.0))),
    "left_hip_joint": ("lfemur", "joint"),
    "left_knee": ("ltibia", "joint"),
    "left_ankle": ("lfoot", "joint"),
    "left_toe": ("ltoes", "end"),
    "right_shoulder": ("rhumerus", "joint"),
    "right_elbow": ("rradius", "joint"),
    "right_wrist": ("rhand", "joint"),
    "right_hand": ("rfingers", "joint"),
    "right_hip": ("rhipjoint", (1.0, (-0.0788, 0.0244, 0.0))),
    "right_hip_joint": ("rfemur", "joint"),
    "right_knee": ("rtibia", "joint"),
    "right_ankle": ("rfoot", "joint"),
    "right_toe": ("rtoes", "end"),
}

#: The 14 joints a person clicks on a photo (keypoint import, the window's tests).
PHOTO_JOINTS: tuple[str, ...] = (
    "head",
    "neck",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

#: The 14 points of LSP / MPII-style labels (head top, neck, shoulders, elbows, wrists,
#: hips, knees, ankles) as landmarks: what the honest photo case clicks.
LABELLED_JOINTS: tuple[str, ...] = ("head_top",) + PHOTO_JOINTS[1:]

#: The same 14 places as motion-capture points (head centre, upper neck, joint
#: centres): what the photo case scores against, and what the ideal photo case clicks.
MOCAP_PHOTO_POINTS: tuple[str, ...] = (
    "head.mid",
    "upperneck",
    "lhumerus",
    "rhumerus",
    "lradius",
    "rradius",
    "lhand",
    "rhand",
    "lfemur",
    "rfemur",
    "ltibia",
    "rtibia",
    "lfoot",
    "rfoot",
)

#: Limb chains for sketching and symmetric tools: (root joint, middle joint, tip joint).
LIMBS: dict[str, tuple[str, str, str]] = {
    "left_arm": ("lhumerus", "lradius", "lhand"),
    "right_arm": ("rhumerus", "rradius", "rhand"),
    "left_leg": ("lfemur", "ltibia", "lfoot"),
    "right_leg": ("rfemur", "rtibia", "rfoot"),
}

#: The spine as the paper's sketch sees it: 4 joints along 3 bones.
SPINE: tuple[str, ...] = ("root", "lowerback", "thorax", "lowerneck")

_AXES = "xyz"


def _finite(shape: tuple[int, ...]):
    def conv(v) -> np.ndarray:
        a = np.asarray(v, dtype=float).reshape(shape)
        if not np.all(np.isfinite(a)):
            raise ValueError("not finite")
        return a

    return conv


#: Fields of a joint in the character file and how each is read.
_JOINT_FIELDS = (
    ("name", str),
    ("parent", int),
    ("bvh_name", str),
    ("kind", str),
    ("axes", str),
    ("offset", _finite((3,))),
    ("bone", _finite((3,))),
    ("frame", _finite((3, 3))),
)

#: Which ``axes`` each kind of joint may have.
_KIND_AXES = {
    "free": lambda a: a == "",
    "rigid": lambda a: a == "",
    "ball": lambda a: a == "xyz",
    "hinge": lambda a: len(a) == 1 and a in _AXES,
    "saddle": lambda a: len(a) == 2 and set(a) <= set(_AXES) and a[0] != a[1],
}


@dataclass(frozen=True)
class Joint:
    """One joint of the character (the start of one CMU bone)."""

    name: str
    parent: int  # index, -1 for the root
    bvh_name: str
    kind: str  # free | ball | hinge | saddle | rigid
    offset: np.ndarray  # (3,) metres, from the parent joint in the rest pose
    bone: np.ndarray  # (3,) metres, rest vector from this joint to its bone's end
    frame: np.ndarray  # (3,3) ASF axis frame C (DOF axes are its columns)
    axes: str  # hinge/saddle: DOF axes in value order, e.g. "x", "xz"; ball: "xyz"
    #: ball joints: the local rotation at q = 0, ``A = exp(C v) Z``. The data's mean
    #: rotation of the joint, so rotation vectors stay far from the wrap-around at pi
    #: (an arm hanging down is 90 degrees from the T-pose; with a twist, near 180).
    zero: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def n_coords(self) -> int:
        return {"free": 0, "rigid": 0, "ball": 3, "hinge": 1, "saddle": 2}[self.kind]


@dataclass(frozen=True)
class BodyPoint:
    """A point fixed to a bone: ``joint`` index plus an offset in that bone's rest frame."""

    joint: int
    offset: np.ndarray  # (3,) metres


@dataclass
class Character:
    joints: list[Joint]
    lower: np.ndarray  # (D,) joint-coordinate limits (radians)
    upper: np.ndarray  # (D,)
    provenance: dict = field(default_factory=dict)
    #: a figure scaled from another character (core.body.proportions.scaled_character):
    #: the unscaled character and the proportions that scaled it; None for a standard one
    standard: Character | None = field(default=None, repr=False, compare=False)
    proportions: Any = field(default=None, repr=False, compare=False)

    # derived, filled by __post_init__
    coord_names: list[str] = field(init=False)
    coord_joint: np.ndarray = field(init=False)  # (D,) joint index of each coordinate
    coord_start: np.ndarray = field(init=False)  # (J,) first coordinate index of each joint
    index: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        names: list[str] = []
        owner: list[int] = []
        start = np.full(len(self.joints), -1, dtype=int)
        for j, jt in enumerate(self.joints):
            if jt.n_coords:
                start[j] = len(names)
            if jt.kind == "ball":
                names += [f"{jt.name}.r{a}" for a in _AXES]
            elif jt.kind in ("hinge", "saddle"):
                names += [f"{jt.name}.r{a}" for a in jt.axes]
            owner += [j] * jt.n_coords
        self.coord_names = names
        self.coord_joint = np.array(owner, dtype=int)
        self.coord_start = start
        self.index = {jt.name: j for j, jt in enumerate(self.joints)}
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        if self.lower.shape != (len(names),) or self.upper.shape != (len(names),):
            raise ValueError(f"limits must have {len(names)} entries")

    # --- sizes and layout -------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def n_coords(self) -> int:
        """D, the number of joint coordinates (root excluded)."""
        return len(self.coord_names)

    @property
    def n_pose(self) -> int:
        """Length of a full pose vector x = (t, r, q)."""
        return 6 + self.n_coords

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def parents(self) -> np.ndarray:
        return np.array([j.parent for j in self.joints], dtype=int)

    def joint_index(self, name: str) -> int:
        try:
            return self.index[name]
        except KeyError:
            raise KeyError(f"unknown joint {name!r}") from None

    def children(self, j: int) -> list[int]:
        return [k for k, jt in enumerate(self.joints) if jt.parent == j]

    def coords_of(self, name: str) -> slice:
        j = self.joint_index(name)
        s = int(self.coord_start[j])
        return slice(s, s + self.joints[j].n_coords) if s >= 0 else slice(0, 0)

    def rest_coordinates(self) -> np.ndarray:
        """q of the rest pose (every local rotation the identity: the ASF T-pose)."""
        q = np.zeros(self.n_coords)
        for j, jt in enumerate(self.joints):
            if jt.kind == "ball":
                # exp(C v) Z = I  ->  C v = rotvec(Z^T)
                from core.geometry.rotations import matrix_to_rotvec

                s = int(self.coord_start[j])
                q[s : s + 3] = jt.frame.T @ matrix_to_rotvec(jt.zero.T)
        return q

    def rest_pose(self) -> np.ndarray:
        """x for the rest pose (T-pose) standing with the pelvis at its rest height."""
        x = np.zeros(self.n_pose)
        x[6:] = self.rest_coordinates()
        x[1] = self.rest_height()
        return x

    def neutral_pose(self) -> np.ndarray:
        """x with q = 0 (every ball joint at the data's mean rotation: arms down), the
        pelvis at the rest height; the default pose a session starts from."""
        x = np.zeros(self.n_pose)
        x[1] = self.rest_height()
        return x

    def rest_height(self) -> float:
        """Pelvis height above the feet's soles in the rest pose (metres)."""
        from core.body.kinematics import joint_positions

        x = np.zeros(self.n_pose)
        x[6:] = self.rest_coordinates()
        p = joint_positions(self, x)
        return float(-p[:, 1].min())

    def clip_to_limits(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    # --- body points --------------------------------------------------------------
    def body_point(self, spec: str | tuple | BodyPoint) -> BodyPoint:
        """Resolve a body point: a landmark ("left_knee"), a joint ("ltibia"),
        "joint.mid" / "joint.end", or (joint, (x, y, z)) with a local offset in metres."""
        if isinstance(spec, BodyPoint):
            return spec
        if isinstance(spec, (tuple, list)):
            if len(spec) != 2:
                raise KeyError(f"body point must be (joint, offset), got {spec!r}")
            name, where = spec
            j = self.joint_index(str(name))
            if isinstance(where, str):
                return self._where(j, where)
            off = np.asarray(where, dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)):
                raise KeyError(f"body point offset must be 3 finite numbers, got {where!r}")
            return BodyPoint(j, off)
        name = str(spec)
        if name in LANDMARKS:
            jn, where = LANDMARKS[name]
            return self._where(self.joint_index(jn), where)
        if "." in name:
            jn, where = name.split(".", 1)
            return self._where(self.joint_index(jn), where)
        return BodyPoint(self.joint_index(name), np.zeros(3))

    def _where(self, j: int, where) -> BodyPoint:
        """A place on joint j's bone: "joint" / "mid" / "end", a fraction f of the bone
        vector, or (f, offset in units of the bone's length) (see :data:`LANDMARKS`)."""
        bone = self.joints[j].bone
        if isinstance(where, str):
            if where == "joint":
                return BodyPoint(j, np.zeros(3))
            if where == "mid":
                return BodyPoint(j, 0.5 * bone)
            if where == "end":
                return BodyPoint(j, bone.copy())
            raise KeyError(f"unknown place on a bone {where!r} (use joint, mid or end)")
        if isinstance(where, (int, float)):
            return BodyPoint(j, float(where) * bone)
        f, off = where
        return BodyPoint(j, float(f) * bone + np.linalg.norm(bone) * np.asarray(off, float))

    def named_points(self) -> dict[str, BodyPoint]:
        """Every joint, every bone's midpoint and end, and the landmarks."""
        out: dict[str, BodyPoint] = {}
        for j, jt in enumerate(self.joints):
            out[jt.name] = BodyPoint(j, np.zeros(3))
            if np.linalg.norm(jt.bone) > 0:
                out[f"{jt.name}.mid"] = BodyPoint(j, 0.5 * jt.bone)
                out[f"{jt.name}.end"] = BodyPoint(j, jt.bone.copy())
        for name in LANDMARKS:
            out[name] = self.body_point(name)
        return out

    # --- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "provenance": self.provenance,
            "joints": [
                {
                    "name": j.name,
                    "parent": j.parent,
                    "bvh_name": j.bvh_name,
                    "kind": j.kind,
                    "axes": j.axes,
                    "offset": [float(v) for v in j.offset],
                    "bone": [float(v) for v in j.bone],
                    "frame": [[float(v) for v in row] for row in j.frame],
                    **(
                        {"zero": [[float(v) for v in row] for row in j.zero]}
                        if not np.allclose(j.zero, np.eye(3), atol=0, rtol=0)
                        else {}
                    ),
                }
                for j in self.joints
            ],
            "coordinates": [
                {"name": n, "lower": float(lo), "upper": float(hi)}
                for n, lo, hi in zip(self.coord_names, self.lower, self.upper, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "<character>") -> Character:
        def fail(msg: str) -> DatasetError:
            return DatasetError(f"{source}: {msg}")

        from core.util.fileio import check_format

        check_format(
            d, DatasetError, source, format=FORMAT, versions=FORMAT_VERSION, kind="a character"
        )
        joints = []
        joints_in = d.get("joints", [])
        if not isinstance(joints_in, list):
            raise fail("joints: must be a list")
        for i, jd in enumerate(joints_in):
            if not isinstance(jd, dict):
                raise fail(f"joints[{i}]: must be an object")
            vals = {}
            for key, conv in _JOINT_FIELDS:
                if key not in jd:
                    raise fail(f"joints[{i}].{key}: missing")
                try:
                    vals[key] = conv(jd[key])
                except (TypeError, ValueError) as exc:
                    raise fail(f"joints[{i}].{key}: bad value ({exc})") from None
            if "zero" in jd:
                try:
                    vals["zero"] = np.asarray(jd["zero"], dtype=float).reshape(3, 3)
                except (TypeError, ValueError) as exc:
                    raise fail(f"joints[{i}].zero: bad value ({exc})") from None
                Z = vals["zero"]
                if (
                    not np.all(np.isfinite(Z))
                    or np.abs(Z @ Z.T - np.eye(3)).max() > 1e-6
                    or np.linalg.det(Z) <= 0
                ):
                    raise fail(f"joints[{i}].zero: not a rotation matrix")
            jt = Joint(**vals)
            if jt.kind not in _KIND_AXES:
                raise fail(f"joints[{i}].kind: unknown kind {jt.kind!r}")
            if not _KIND_AXES[jt.kind](jt.axes):
                raise fail(f"joints[{i}].axes: {jt.axes!r} does not fit a {jt.kind} joint")
            if not (-1 <= jt.parent < i) or (jt.parent == -1) != (i == 0):
                raise fail(f"joints[{i}].parent: must index an earlier joint")
            F = jt.frame
            if np.abs(F @ F.T - np.eye(3)).max() > 1e-6 or np.linalg.det(F) <= 0:
                raise fail(f"joints[{i}].frame: not a rotation matrix")
            joints.append(jt)
        if not joints:
            raise fail("no joints")
        coords = d.get("coordinates", [])
        if not isinstance(coords, list):
            raise fail("coordinates: must be a list")
        for k, c in enumerate(coords):
            if not isinstance(c, dict) or not all(key in c for key in ("name", "lower", "upper")):
                raise fail(f"coordinates[{k}]: needs 'name', 'lower' and 'upper'")
        try:
            lower = np.array([c["lower"] for c in coords], dtype=float)
            upper = np.array([c["upper"] for c in coords], dtype=float)
        except (TypeError, ValueError) as exc:
            raise fail(f"coordinates: bad limit value ({exc})") from None
        try:
            ch = cls(joints, lower, upper, dict(d.get("provenance", {})))
        except (TypeError, ValueError) as exc:
            raise fail(f"coordinates: {exc}") from None
        for k, (got, want) in enumerate(
            zip((c["name"] for c in coords), ch.coord_names, strict=True)
        ):
            if got != want:
                raise fail(f"coordinates[{k}].name: {got!r}, the joints give {want!r}")
        bad = np.flatnonzero(
            ~np.isfinite(ch.lower) | ~np.isfinite(ch.upper) | (ch.lower > ch.upper)
        )
        if bad.size:
            k = int(bad[0])
            raise fail(
                f"coordinates[{k}] ({ch.coord_names[k]}): limits must be finite with "
                f"lower <= upper (lower {ch.lower[k]:g}, upper {ch.upper[k]:g})"
            )
        return ch

    def save(self, path: str | os.PathLike) -> None:
        from core.util.fileio import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Character:
        from core.util.fileio import read_json

        d = read_json(path, DatasetError, "a character")
        return cls.from_dict(d, str(path))


_DEFAULT: Character | None = None


def default_character() -> Character:
    """The shipped character (``resources/character.json``), loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        from core.resources import resource_path

        _DEFAULT = Character.load(resource_path("character.json"))
    return _DEFAULT


# --- building the character from ASF files ---------------------------------------------


def _kind_and_axes(dofs: Sequence[str], override: str | None) -> tuple[str, str]:
    rot = [d[1] for d in dofs if d.startswith("r")]
    if override is not None:
        return override, ("xyz" if override == "ball" else "")
    if len(rot) == 3:
        return "ball", "xyz"
    if len(rot) == 1:
        return "hinge", rot[0]
    if len(rot) == 2:
        return "saddle", "".join(rot)
    return "rigid", ""


def build_character(
    asfs: Sequence[AsfSkeleton], limits: tuple[np.ndarray, np.ndarray] | None = None
) -> Character:
    """The character from the average rest geometry of several CMU subjects.

    Directions are averaged then normalised, lengths averaged in metres (each
    file's own unit, CMU: 0.45 -> 0.056444 m). Axis frames and DOFs must agree
    across files (they do in the CMU data). Limits default to +-pi until
    :func:`limits_from_poses` replaces them.
    """
    if not asfs:
        raise MocapFormatError("no ASF skeletons to build the character from")
    names = [n for n, _, _ in CHARACTER_SPEC]
    parent_of = {}
    for asf in asfs:
        for n in names[1:]:
            if n not in asf.bones:
                raise MocapFormatError(f"bone {n!r} missing", asf.source)
            parent_of.setdefault(n, asf.parents[n])
            if asf.parents[n] != parent_of[n]:
                raise MocapFormatError(f"bone {n!r} has another parent", asf.source)
    joints: list[Joint] = []
    bone_vec: dict[str, np.ndarray] = {"root": np.zeros(3)}
    ref = asfs[0]
    for n in names[1:]:
        dirs = np.array([a.bones[n].direction for a in asfs])
        lens = np.array([a.bones[n].length * a.metres_per_unit for a in asfs])
        d = dirs.mean(axis=0)
        d /= np.linalg.norm(d)
        bone_vec[n] = d * lens.mean()
        frames = np.array([a.bones[n].axis_matrix(a.angle_degrees) for a in asfs])
        if np.abs(frames - frames[0]).max() > 1e-6:
            raise MocapFormatError(f"bone {n!r}: axis frames differ between subjects")
    index = {n: i for i, n in enumerate(names)}
    for n, bvh_name, override in CHARACTER_SPEC:
        if n == "root":
            joints.append(
                Joint("root", -1, bvh_name, "free", np.zeros(3), np.zeros(3), np.eye(3), "")
            )
            continue
        b = ref.bones[n]
        kind, axes = _kind_and_axes(b.dofs, override)
        par = parent_of[n]
        joints.append(
            Joint(
                name=n,
                parent=index[par],
                bvh_name=bvh_name,
                kind=kind,
                offset=bone_vec[par].copy(),
                bone=bone_vec[n].copy(),
                frame=b.axis_matrix(ref.angle_degrees),
                axes=axes,
            )
        )
    D = sum(j.n_coords for j in joints)
    lower, upper = limits if limits is not None else (np.full(D, -np.pi), np.full(D, np.pi))
    prov = {
        "rest_geometry": "average of CMU ASF skeletons (lengths x 0.056444 m per ASF unit)",
        "subjects": sorted({Path(a.source.split(":")[-1]).stem for a in asfs}),
    }
    return Character(joints, lower, upper, prov)


def limits_from_poses(
    Q: np.ndarray,
    lo_pct: float = 0.1,
    hi_pct: float = 99.9,
    widen: float = 0.1,
    min_margin: float = np.deg2rad(3.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Per-coordinate boxes: robust percentiles of the data, widened by ``widen`` x range
    plus at least ``min_margin`` radians on each side (real poses a little beyond
    the database stay reachable; outliers from marker glitches do not set the box)."""
    Q = np.asarray(Q, dtype=float)
    lo = np.percentile(Q, lo_pct, axis=0)
    hi = np.percentile(Q, hi_pct, axis=0)
    margin = np.maximum(widen * (hi - lo), min_margin)
    return lo - margin, hi + margin
