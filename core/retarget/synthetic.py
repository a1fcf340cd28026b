"""Foreign skeletons of other conventions, made from the character's poses: the test
figures of ``posetrace eval --foreign``.

The round-trip figures of :mod:`core.retarget.figures` follow the character joint for
joint, so they inherit its elbow axis and its rest twists, and reading them back cannot
show an error there. These figures keep the character's joint *positions* (the
motion a capture sees) and change what a skeleton convention changes: the joints'
local frames (bones along local X, as studios orient them, or Y, as Mixamo's FBX
does), the elbow's hinge axis (vertical in the figure's T-pose, as Mixamo's and most
rigs' are; the character's is 30 degrees from vertical), where the rest pose is (the
zero pose, a first frame, or nowhere), the up axis, the unit, the names (a
``Character1_`` prefix, CMU's own names on another lab's skeleton, left and right
swapped), and a skeleton that is not a human at all (:func:`quadruped_bvh`).

Every figure joint sits on a character joint (its ``at`` is a joint's start), so the
proportion-free truth of a converted clip (:func:`direction_truth`: the source's bone
directions on the character's bone lengths) is the character pose it was made from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from core.body.skeleton import Character
from core.retarget.figures import Figure, humanoid

#: Joints whose error ``eval --foreign`` reports: the source's hand (wrist), foot
#: (ankle) and shin (knee) joints, as character joints.
REPORTED_JOINTS: dict[str, tuple[str, str]] = {
    "wrist": ("lhand", "rhand"),
    "ankle": ("lfoot", "rfoot"),
    "knee": ("ltibia", "rtibia"),
}

_MB = {"shoulder": "{Side}Shoulder", "upperarm": "{Side}Arm", "forearm": "{Side}ForeArm",
       "hand": "{Side}Hand", "thigh": "{Side}UpLeg", "shin": "{Side}Leg",
       "foot": "{Side}Foot", "toe": "{Side}ToeBase"}  # fmt: skip


def _spine(names: tuple[str, str, str]) -> list[tuple[str, tuple[str, float], str]]:
    return [
        (n, (c, 0.0), c) for n, c in zip(names, ("lowerback", "upperback", "thorax"), strict=True)
    ]


def _neck(names: tuple[str, ...]) -> list[tuple[str, tuple[str, float], str]]:
    return [(n, (c, 0.0), c) for n, c in zip(names, ("lowerneck", "upperneck"), strict=False)]


def renamed(fig: Figure, name: str, rename) -> Figure:
    """The figure with every joint name passed through ``rename`` (``str -> str``)."""
    from dataclasses import replace

    joints = tuple(
        replace(j, name=rename(j.name), parent=None if j.parent is None else rename(j.parent))
        for j in fig.joints
    )
    return replace(fig, name=name, joints=joints)


def swap_sides(n: str) -> str:
    """A joint name with Left and Right exchanged (``LeftArm`` <-> ``RightArm``)."""
    return n.replace("Left", "\0").replace("Right", "Left").replace("\0", "Right")


@dataclass(frozen=True)
class Convention:
    """One synthetic convention: how its BVH is made and what reading it must give.

    ``expect``: ``"accepted"`` (converted, within the targets; warnings allowed),
    ``"warned"`` (converted within the targets, every clip with a warning that names
    the problem; refusing it is right too), ``"refused"`` (a
    clear error naming the reason). ``rest_frame``: the ``--rest-frame`` given.
    """

    name: str
    note: str
    expect: str
    figure: Figure | None = None  # None: the quadruped
    rest_frame: int | str | None = None


def _mixamo(name: str, **kw) -> Figure:
    return humanoid(
        name,
        hips="mixamorig:Hips",
        spine=_spine(("mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2")),
        neck=_neck(("mixamorig:Neck",)),
        head="mixamorig:Head",
        head_end="mixamorig:HeadTop_End",
        limbs={k: "mixamorig:" + v for k, v in _MB.items()}
        | {"index": "mixamorig:{Side}HandIndex1", "thumb": "mixamorig:{Side}HandThumb1",
           "toe_end": "mixamorig:{Side}Toe_End"},
        twist=0.0,
        **kw,
    )  # fmt: skip


def _motionbuilder(
    name: str, limbs: dict[str, str] | None = None, prefix: str = "", **kw
) -> Figure:
    limbs = _MB if limbs is None else limbs
    return humanoid(
        name,
        hips=prefix + "Hips",
        spine=_spine((prefix + "Spine", prefix + "Spine1", prefix + "Spine2")),
        neck=_neck((prefix + "Neck", prefix + "Neck1")),
        head=prefix + "Head",
        limbs={k: prefix + v for k, v in limbs.items()} | {"index": prefix + "{Side}HandIndex1"},
        twist=0.0,
        **kw,
    )


_UNREAL = {"shoulder": "clavicle_{s}", "upperarm": "upperarm_{s}", "forearm": "lowerarm_{s}",
           "hand": "hand_{s}", "thigh": "thigh_{s}", "shin": "calf_{s}", "foot": "foot_{s}",
           "toe": "ball_{s}"}  # fmt: skip
_PLAIN = {"shoulder": "{Side}Collar", "upperarm": "{Side}Shoulder", "forearm": "{Side}Elbow",
          "hand": "{Side}Wrist", "thigh": "{Side}Hip", "shin": "{Side}Knee",
          "foot": "{Side}Ankle", "toe": "{Side}Toe"}  # fmt: skip
_CMU = _MB | {"hipjoint": "{S}HipJoint", "index": "{Side}FingerBase"}


def _conventions() -> tuple[Convention, ...]:
    studio = _motionbuilder(
        "studio-localx", orient="x", rest_in="none", elbow_axis="vertical", order="XYZ",
        unit=100.0, legs=1.03, upper=1.02,
    )  # fmt: skip
    return (
        Convention(
            "mixamo",
            "Mixamo names, a clean T-pose in the zero pose (world-aligned joint frames), "
            "elbows flexing about the vertical (the character's hinge is 30 degrees from it), "
            "cm, ZXY, legs 4% longer, upper body 4% shorter",
            "accepted",
            _mixamo(
                "mixamo",
                rest="tpose",
                elbow_axis="vertical",
                order="ZXY",
                unit=100.0,
                legs=1.04,
                upper=0.96,
            ),
        ),  # fmt: skip
        Convention(
            "mixamo-restorient",
            "Mixamo names, its own rest orientations (every bone along its joint's local +Y, "
            "so the zero pose is a vertical line), the T-pose as frame 0 only, vertical "
            "elbow hinges, cm, XYZ",
            "accepted",
            _mixamo(
                "mixamo-restorient",
                rest="tpose",
                orient="y",
                rest_in="frame",
                elbow_axis="vertical",
                order="XYZ",
                unit=100.0,
            ),
        ),  # fmt: skip
        Convention(
            "studio-localx",
            "MotionBuilder names, every bone along its joint's local +X (the zero pose is a "
            "straight line), no T-pose in any frame, vertical elbow hinges, cm, XYZ",
            "accepted",
            studio,
        ),
        Convention(
            "studio-localx-rest0",
            "the studio-localx skeleton read with --rest-frame 0: frame 0 is motion, kept; "
            "where it is no T- or A-pose (elbows and knees bent as the clip starts) a warning "
            "says it was not calibrated on",
            "accepted",
            studio,
            rest_frame=0,
        ),
        Convention(
            "zup",
            "Unreal mannequin names, Z up, T-pose zero pose, vertical elbow hinges, cm, XYZ",
            "accepted",
            humanoid(
                "zup",
                hips="pelvis",
                spine=_spine(("spine_01", "spine_02", "spine_03")),
                neck=_neck(("neck_01", "neck_02")),
                head="head",
                limbs=_UNREAL,
                twist=0.0,
                up="z",
                elbow_axis="vertical",
                order="XYZ",
                unit=100.0,
                legs=0.97,
            ),
        ),  # fmt: skip
        Convention(
            "metres",
            "plain joint names (LeftShoulder, LeftElbow, LeftWrist, LeftHip, LeftKnee, "
            "LeftAnkle), metres, T-pose zero pose, vertical elbow hinges, YZX",
            "accepted",
            humanoid(
                "metres",
                hips="Hips",
                spine=_spine(("Spine", "Spine1", "Chest")),
                neck=_neck(("Neck", "Neck1")),
                head="Head",
                limbs=_PLAIN,
                twist=0.0,
                elbow_axis="vertical",
                order="YZX",
                unit=1.0,
                upper=1.05,
            ),
        ),  # fmt: skip
        Convention(
            "character1-prefix",
            "MotionBuilder names with its Character1_ prefix (Character1_Hips, "
            "Character1_LeftArm ...), T-pose zero pose, vertical elbow hinges, cm, ZXY",
            "accepted",
            _motionbuilder(
                "character1-prefix",
                prefix="Character1_",
                elbow_axis="vertical",
                order="ZXY",
                unit=100.0,
            ),
        ),  # fmt: skip
        Convention(
            "cmu-names",
            "another lab's skeleton with CMU's MotionBuilder-friendly joint names (Hips, "
            "LHipJoint, LowerBack, Spine1, Neck1, LeftFingerBase ...) and its own offsets: "
            "legs straight down in its T-pose zero pose, vertical elbow hinges, cm, ZYX",
            "accepted",
            humanoid(
                "cmu-names",
                hips="Hips",
                spine=_spine(("LowerBack", "Spine", "Spine1")),
                neck=_neck(("Neck", "Neck1")),
                head="Head",
                limbs=_CMU,
                twist=0.0,
                elbow_axis="vertical",
                order="ZYX",
                unit=100.0,
                legs=0.95,
                upper=1.05,
            ),
        ),  # fmt: skip
        Convention(
            "swapped-sides",
            "MotionBuilder names with Left and Right exchanged on every limb (the 'Left' "
            "limbs are on the figure's right), T-pose zero pose, vertical elbow hinges, cm",
            "warned",
            renamed(
                _motionbuilder("swapped-sides", elbow_axis="vertical", order="ZXY", unit=100.0),
                "swapped-sides",
                swap_sides,
            ),
        ),
        Convention(
            "quadruped",
            "a four-legged animal (a dog's proportions, spine level over four legs, a "
            "tail) with MotionBuilder names: front legs as arms, hind legs as legs, walking",
            "refused",
        ),
        Convention(
            "quadruped-rest0",
            "the quadruped read with --rest-frame 0",
            "refused",
            rest_frame=0,
        ),
    )


#: The conventions ``posetrace eval --foreign`` measures, by name.
CONVENTIONS: dict[str, Convention] = {c.name: c for c in _conventions()}


# --- a quadruped -------------------------------------------------------------------------

#: (name, parent, offset in metres, End Site or None): a dog-sized quadruped facing +Z,
#: Y up, standing on four legs in its zero pose, with MotionBuilder joint names.
_QUADRUPED: tuple[tuple[str, str | None, tuple[float, float, float], tuple | None], ...] = (
    ("Hips", None, (0.0, 0.0, 0.0), None),
    ("Spine", "Hips", (0.0, 0.02, 0.18), None),
    ("Spine1", "Spine", (0.0, 0.0, 0.18), None),
    ("Neck", "Spine1", (0.0, 0.08, 0.12), None),
    ("Head", "Neck", (0.0, 0.08, 0.08), (0.0, 0.0, 0.15)),
    *(
        row
        for S, x in (("Left", 1.0), ("Right", -1.0))
        for row in (
            (f"{S}Shoulder", "Spine1", (0.07 * x, -0.04, 0.10), None),
            (f"{S}Arm", f"{S}Shoulder", (0.02 * x, -0.06, 0.0), None),
            (f"{S}ForeArm", f"{S}Arm", (0.0, -0.18, 0.0), None),
            (f"{S}Hand", f"{S}ForeArm", (0.0, -0.17, 0.0), (0.0, -0.05, 0.03)),
            (f"{S}UpLeg", "Hips", (0.07 * x, -0.03, -0.06), None),
            (f"{S}Leg", f"{S}UpLeg", (0.0, -0.18, 0.06), None),
            (f"{S}Foot", f"{S}Leg", (0.0, -0.17, -0.07), None),
            (f"{S}ToeBase", f"{S}Foot", (0.0, -0.12, 0.0), (0.0, -0.03, 0.04)),
        )
    ),
    ("Tail", "Hips", (0.0, 0.02, -0.06), (0.0, 0.05, -0.3)),
)


def quadruped_bvh(frames: int = 120, fps: float = 30.0, seed: int = 0) -> str:
    """BVH text of a quadruped walking (diagonal legs in phase, the spine swaying, the
    tail wagging), cm, ZXY: a skeleton with human joint names that is no human."""
    from core.mocap.bvh import format_bvh

    rng = np.random.default_rng(seed)
    names = [r[0] for r in _QUADRUPED]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in _QUADRUPED]
    offsets = np.array([r[2] for r in _QUADRUPED])
    ends = [None if r[3] is None else np.array(r[3]) for r in _QUADRUPED]
    t = np.arange(frames) / fps
    f = 1.4 + 0.3 * rng.random()
    ph = 2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)
    A = np.broadcast_to(np.eye(3), (frames, len(names), 3, 3)).copy()

    def rot(axis: str, deg: np.ndarray) -> np.ndarray:
        return Rotation.from_euler(axis, np.asarray(deg)[:, None], degrees=True).as_matrix()

    phase = {"LeftArm": 0.0, "RightUpLeg": 0.0, "RightArm": np.pi, "LeftUpLeg": np.pi}
    for n, p0 in phase.items():
        S = n[: -len("Arm")] if n.endswith("Arm") else n[: -len("UpLeg")]
        swing = 25 * np.sin(ph + p0)
        bend = 20 + 20 * np.sin(ph + p0 + np.pi / 2)
        A[:, names.index(n)] = rot("x", swing)
        if n.endswith("Arm"):
            A[:, names.index(f"{S}ForeArm")] = rot("x", -bend)
        else:
            A[:, names.index(f"{S}Leg")] = rot("x", bend)
            A[:, names.index(f"{S}Foot")] = rot("x", -bend)
    A[:, names.index("Spine")] = rot("y", 4 * np.sin(ph))
    A[:, names.index("Neck")] = rot("x", 8 * np.sin(2 * ph))
    A[:, names.index("Tail")] = rot("y", 30 * np.sin(2 * ph))
    A[:, 0] = rot("y", 5 * np.sin(0.3 * ph))
    root = np.stack([0.02 * np.sin(ph), 0.55 + 0.01 * np.sin(2 * ph), 0.9 * t], axis=1)
    return format_bvh(names, parents, offsets, ends, root, A, 1.0 / fps, "ZXY", unit_scale=100.0)


# --- the proportion-free truth -----------------------------------------------------------


def direction_truth(
    ch: Character, fig: Figure, P: np.ndarray, names: Sequence[str] | None = None
) -> np.ndarray:
    """The source's bone directions on the character's bone lengths (F, J, 3), positions
    relative to the root, Y up; NaN at character joints no figure joint sits on.

    ``P``: the figure's world joint positions (F, S, 3), Y up, any unit, its joints in
    the order of ``names`` (a BVH's, depth-first) or else of ``fig.joints``. Each character
    joint with a figure joint on it is put at its nearest such ancestor plus the
    character's distance between the two (rigid or in line between them: a hip joint
    below the root, a wrist beyond the forearm), along the direction between the two
    figure joints."""
    from core.body.kinematics import forward
    from core.retarget.common import standard_tpose

    order = list(fig.names if names is None else names)
    on: dict[int, int] = {}
    for j in fig.joints:
        if not j.static and j.at[1] == 0.0:
            on.setdefault(ch.joint_index(j.at[0]), order.index(j.name))
    rest = forward(ch, standard_tpose(ch)).positions
    F = P.shape[0]
    out = np.full((F, ch.n_joints, 3), np.nan)
    out[:, 0] = 0.0
    for j in range(1, ch.n_joints):
        if j not in on:
            continue
        a = ch.joints[j].parent
        while a > 0 and a not in on:
            a = ch.joints[a].parent
        length = float(np.linalg.norm(rest[j] - rest[a]))
        d = P[:, on[j]] - P[:, on[a]] if a in on else P[:, on[j]] - P[:, on[0]]
        n = np.linalg.norm(d, axis=1, keepdims=True)
        u = np.where(n > 1e-12, d / np.maximum(n, 1e-12), 0.0)
        out[:, j] = out[:, a] + length * u
    return out
