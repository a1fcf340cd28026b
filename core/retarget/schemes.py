"""Which joint of a foreign BVH skeleton is which part of the body: naming schemes.

A *role* is a part of the body the retargeter (:mod:`core.retarget.retarget`) reads:
``hips``, the ``spine`` and ``neck`` chains, ``head``, and per side ``shoulder``
(clavicle), ``upperarm``, ``forearm``, ``hand``, ``thigh``, ``shin``, ``foot``,
``toe`` (``left_forearm``, ``right_thigh``...). Each :class:`Scheme` lists, for
the tools that name skeletons one way, the joint names of every role and the joints
it knows but does not use (fingers, twist and roll bones, end joints). A skeleton's
scheme is found by trying them all (:func:`match_skeleton`): the one that names the
most required roles wins. Names compare case-insensitively, after dropping a
namespace (``anything:``) and the scheme's own prefix (``mixamorig:``, ``DEF-``,
``Bip01 ``); spaces count as underscores (the BVH reader joins a name's words with
``_``).

Nothing is guessed: a joint whose name is in no table is reported as *unmapped*;
a skeleton missing a required role is refused with the missing roles and the names
the scheme expects for them (:class:`core.errors.MocapFormatError`). A joint
mapping file (:func:`load_joint_map`, ``--map M.json``) names the roles a table
does not know, or overrides it. The table and the file format are in
``docs/mocap.md``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from core.errors import MocapFormatError

SIDES = ("left", "right")
LIMB_PARTS = ("shoulder", "upperarm", "forearm", "hand", "thigh", "shin", "foot", "toe")
CHAIN_ROLES = ("spine", "neck")
ROLES: tuple[str, ...] = (
    "hips",
    "spine",
    "neck",
    "head",
    *(f"{s}_{p}" for s in SIDES for p in LIMB_PARTS),
)
#: Without these a skeleton cannot drive the character's legs, arms, torso and head.
REQUIRED: tuple[str, ...] = (
    "hips",
    "spine",
    "head",
    *(f"{s}_{p}" for s in SIDES for p in ("upperarm", "forearm", "thigh", "shin", "foot")),
)

MAP_FORMAT = "posetrace-joint-map"
MAP_VERSION = 1


def _sided(templates: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """Templates with ``{Side}`` (Left/Right), ``{side}`` (left/right), ``{S}`` (L/R),
    ``{s}`` (l/r) expanded for both sides: the left and right names of one part."""
    templates = tuple(templates)
    return {
        side: tuple(t.format(Side=Side, side=side, S=S, s=S.lower()) for t in templates)
        for side, Side, S in (("left", "Left", "L"), ("right", "Right", "R"))
    }


@dataclass(frozen=True)
class Scheme:
    """One naming scheme: role -> joint names (chains in order), known unused joints."""

    name: str
    title: str
    #: role -> names; ``{Side}``-style templates for the sided parts (see :func:`_sided`)
    names: dict[str, tuple[str, ...]]
    #: regular expressions (full match, case-insensitive) of joints known and not used
    extras: tuple[str, ...] = ()
    #: regular expression of a prefix dropped before lookup (``mixamorig\\d*:``)
    prefix: str | None = None
    #: only a skeleton whose names carry the prefix is of this scheme
    prefix_required: bool = False
    #: the extras as written, with ``{Side}``-style templates (for the documentation)
    extra_templates: tuple[str, ...] = ()
    lookup: dict[str, str] = field(init=False, repr=False, compare=False)
    order: dict[str, int] = field(init=False, repr=False, compare=False)
    extra_re: re.Pattern | None = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lookup: dict[str, str] = {}
        order: dict[str, int] = {}
        for role, names in self.names.items():
            for k, n in enumerate(names):
                key = _key(n)
                if key in lookup and lookup[key] != role:
                    raise ValueError(f"scheme {self.name}: {n!r} listed for two roles")
                lookup[key] = role
                order[key] = k
        object.__setattr__(self, "lookup", lookup)
        object.__setattr__(self, "order", order)
        pattern = "|".join(f"(?:{e})" for e in self.extras)
        object.__setattr__(
            self, "extra_re", re.compile(pattern, re.IGNORECASE) if pattern else None
        )

    def strip(self, name: str) -> tuple[str, bool]:
        """The name as the table spells it (namespaces and the scheme's prefix dropped),
        and whether the prefix was there."""
        parts = name.split(":")
        if self.prefix is not None:
            for i in range(len(parts)):
                cand = ":".join(parts[i:])
                m = re.match(self.prefix, cand, re.IGNORECASE)
                if m:
                    return cand[m.end() :], True
        return parts[-1], False


def _key(name: str) -> str:
    return name.strip().replace(" ", "_").lower()


def _scheme(name: str, title: str, single: dict, sided: dict, **kw) -> Scheme:
    names: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in single.items()}
    for part, templates in sided.items():
        if isinstance(templates, str):
            templates = (templates,)
        for side, ns in _sided(templates).items():
            names[f"{side}_{part}"] = ns
    templates = tuple(kw.pop("extras", ()))
    extras = tuple(x for t in templates for xs in _sided((t,)).values() for x in xs)
    return Scheme(name, title, names, tuple(dict.fromkeys(extras)), extra_templates=templates, **kw)


_FINGERS = "(?:Thumb|Index|Middle|Ring|Pinky)"
_END = r".*(?:_?End(?:_?Site)?|Nub|_end|Top_End|Tip)\d*"

#: The naming schemes, tried in this order (an equal score goes to the earlier one).
SCHEMES: tuple[Scheme, ...] = (
    _scheme(
        "mixamo",
        "Mixamo (Adobe), `mixamorig:` prefix",
        {
            "hips": ["Hips"],
            "spine": ["Spine", "Spine1", "Spine2"],
            "neck": ["Neck"],
            "head": ["Head"],
        },
        {
            "shoulder": "{Side}Shoulder",
            "upperarm": "{Side}Arm",
            "forearm": "{Side}ForeArm",
            "hand": "{Side}Hand",
            "thigh": "{Side}UpLeg",
            "shin": "{Side}Leg",
            "foot": "{Side}Foot",
            "toe": "{Side}ToeBase",
        },
        extras=(f"{{Side}}Hand{_FINGERS}\\d+", "{Side}Eye", "HeadTop_End", "{Side}Toe_End", _END),
        prefix=r"mixamorig\d*[:_]",
        prefix_required=True,
    ),  # fmt: skip
    _scheme(
        "motionbuilder",
        "MotionBuilder / HumanIK, its `Character1_` prefix dropped (also Mixamo without its prefix, CMU's MotionBuilder-friendly BVH, posetrace's export)",
        {
            "hips": ["Hips"],
            "spine": ["LowerBack", "Spine", *(f"Spine{i}" for i in range(1, 10))],
            "neck": ["Neck", *(f"Neck{i}" for i in range(1, 10))],
            "head": ["Head"],
        },
        {
            "shoulder": "{Side}Shoulder",
            "upperarm": "{Side}Arm",
            "forearm": "{Side}ForeArm",
            "hand": "{Side}Hand",
            "thigh": "{Side}UpLeg",
            "shin": "{Side}Leg",
            "foot": "{Side}Foot",
            "toe": "{Side}ToeBase",
        },
        extras=(
            "{Side}(?:Arm|ForeArm|UpLeg|Leg)Roll\\d*",
            f"{{Side}}Hand{_FINGERS}\\d+",
            "{Side}HandExtraFinger\\d*",
            "{Side}FingerBase",
            "{Side}InHand.*",
            f"{{Side}}Foot{_FINGERS}\\d+",
            "{S}HipJoint",
            "{S}Thumb",
            "{Side}Eye",
            "HeadTop_End",
            "{Side}Toe_End",
            "Reference",
            _END,
        ),
        prefix=r"Character\d*_",
    ),  # fmt: skip
    _scheme(
        "biovision",
        "Biovision (the original BVH naming: `Chest`, `LeftUpArm`, `LeftLowLeg`)",
        {
            "hips": ["Hips"],
            "spine": ["Chest", "Chest2", "Chest3"],
            "neck": ["Neck"],
            "head": ["Head"],
        },
        {
            "shoulder": "{Side}Collar",
            "upperarm": "{Side}UpArm",
            "forearm": "{Side}LowArm",
            "hand": "{Side}Hand",
            "thigh": "{Side}UpLeg",
            "shin": "{Side}LowLeg",
            "foot": "{Side}Foot",
            "toe": "{Side}Toe",
        },
        extras=("{Side}Finger\\d*.*", "{Side}Thumb\\d*", _END),
    ),  # fmt: skip
    _scheme(
        "biped",
        "3ds Max Biped (`Bip01 Pelvis`, `Bip01 L Thigh`, ...)",
        {
            "hips": ["Pelvis"],
            "spine": ["Spine", "Spine1", "Spine2", "Spine3", "Spine4"],
            "neck": ["Neck", "Neck1", "Neck2"],
            "head": ["Head"],
        },
        {
            "shoulder": "{S}_Clavicle",
            "upperarm": "{S}_UpperArm",
            "forearm": "{S}_Forearm",
            "hand": "{S}_Hand",
            "thigh": "{S}_Thigh",
            "shin": "{S}_Calf",
            "foot": "{S}_Foot",
            "toe": "{S}_Toe0",
        },
        extras=(
            "",
            "{S}_Finger\\d+.*",
            "{S}_Toe\\d+.*",
            "{S}_(?:UpArm|Fore|Calf|Thigh)Twist\\d*",
            "{S}_HorseLink",
            "Ponytail\\d*.*",
            _END,
        ),
        prefix=r"Bip\d+[ _]?",
        prefix_required=True,
    ),  # fmt: skip
    _scheme(
        "rigify",
        "Blender Rigify (deform bones `DEF-`; the metarig's names without it)",
        {
            "hips": ["spine"],
            "spine": ["spine.001", "spine.002", "spine.003"],
            "neck": ["spine.004", "spine.005"],
            "head": ["spine.006"],
        },
        {
            "shoulder": "shoulder.{S}",
            "upperarm": "upper_arm.{S}",
            "forearm": "forearm.{S}",
            "hand": "hand.{S}",
            "thigh": "thigh.{S}",
            "shin": "shin.{S}",
            "foot": "foot.{S}",
            "toe": "toe.{S}",
        },
        extras=(
            "(?:upper_arm|forearm|thigh|shin).{S}.\\d\\d\\d",
            "pelvis.{S}",
            "breast.{S}",
            "heel.*",
            "palm.*",
            "f_.*",
            "thumb.*",
            "(?:ORG|MCH|VIS|WGT)-.*",
            _END,
        ),
        prefix=r"DEF-",
    ),  # fmt: skip
    _scheme(
        "daz",
        "Daz / Poser figures (`hip`, `abdomen`, `lShldr`, `lThigh`; Genesis: `abdomenLower`, `lShldrBend`, `lThighBend`; also CMU's Daz-friendly BVH)",
        {
            "hips": ["hip"],
            "spine": [
                "abdomen",
                "abdomen2",
                "abdomenLower",
                "abdomenUpper",
                "chest",
                "chest2",
                "chestLower",
                "chestUpper",
            ],
            "neck": ["neck", "neck1", "neck2", "neckLower", "neckUpper"],
            "head": ["head"],
        },
        {
            "shoulder": "{s}Collar",
            "upperarm": ("{s}Shldr", "{s}ShldrBend"),
            "forearm": ("{s}ForeArm", "{s}ForearmBend"),
            "hand": "{s}Hand",
            "thigh": ("{s}Thigh", "{s}ThighBend"),
            "shin": "{s}Shin",
            "foot": "{s}Foot",
            "toe": "{s}Toe",
        },
        extras=(
            "pelvis",
            "{s}Buttock",
            "{s}(?:Shldr|Forearm|Thigh)Twist",
            "{s}Metatarsals",
            f"{{s}}{_FINGERS}\\d",
            "{s}(?:Mid|Pinky)\\d",
            "{s}Carpal\\d",
            "{side}Eye",
            "{s}Eye",
            "lowerJaw",
            "upperJaw",
            "tongue.*",
            "{s}(?:BigToe|SmallToe)\\d.*",
            _END,
        ),
    ),  # fmt: skip
    _scheme(
        "unreal",
        "Unreal Engine mannequin (UE4 / UE5: `pelvis`, `spine_01`, `thigh_l`, `calf_l`)",
        {
            "hips": ["pelvis"],
            "spine": [f"spine_0{i}" for i in range(1, 6)],
            "neck": ["neck_01", "neck_02"],
            "head": ["head"],
        },
        {
            "shoulder": "clavicle_{s}",
            "upperarm": "upperarm_{s}",
            "forearm": "lowerarm_{s}",
            "hand": "hand_{s}",
            "thigh": "thigh_{s}",
            "shin": "calf_{s}",
            "foot": "foot_{s}",
            "toe": "ball_{s}",
        },
        extras=(
            "root",
            "ik_.*",
            ".*_twist_\\d+_{s}",
            ".*_correctiveRoot.*",
            "interaction",
            "center_of_mass",
            f"{_FINGERS.lower()}_(?:\\d\\d|metacarpal)_{{s}}",
            _END,
        ),
    ),  # fmt: skip
    _scheme(
        "unity",
        "Unity humanoid (`UpperArm_L` or `LeftUpperArm`; with a `joint_Root` above the hips)",
        {
            "hips": ["Hips"],
            "spine": ["Spine", "Chest", "UpperChest"],
            "neck": ["Neck"],
            "head": ["Head"],
        },
        {
            "shoulder": ("Shoulder_{S}", "{Side}Shoulder"),
            "upperarm": ("UpperArm_{S}", "{Side}UpperArm"),
            "forearm": ("LowerArm_{S}", "{Side}LowerArm"),
            "hand": ("Hand_{S}", "{Side}Hand"),
            "thigh": ("UpperLeg_{S}", "{Side}UpperLeg"),
            "shin": ("LowerLeg_{S}", "{Side}LowerLeg"),
            "foot": ("Foot_{S}", "{Side}Foot"),
            "toe": ("Toes_{S}", "{Side}Toes"),
        },
        extras=(
            "joint_Root",
            "Root",
            "Jaw",
            "{Side}Eye",
            "Eye_{S}",
            "{Side}(?:UpperArm|LowerArm|UpperLeg|LowerLeg)Twist\\d*",
            "(?:UpperArm|LowerArm|UpperLeg|LowerLeg)Twist\\d*_{S}",
            f"(?:{{Side}}_?)?{_FINGERS}(?:Proximal|Intermediate|Distal|\\d)(?:_{{S}})?",
            _END,
        ),
    ),  # fmt: skip
    _scheme(
        "plain",
        "plain joint names (`Hips`, `Spine`, `Chest`, `Neck`, `Head`, `LeftShoulder`, `LeftElbow`, `LeftWrist`, `LeftHip`, `LeftKnee`, `LeftAnkle`)",
        {
            "hips": ["Hips", "Pelvis"],
            "spine": ["Spine", "Spine1", "Spine2", "Chest", "UpperChest"],
            "neck": ["Neck", "Neck1"],
            "head": ["Head"],
        },
        {
            "shoulder": ("{Side}Collar", "{Side}Clavicle"),
            "upperarm": "{Side}Shoulder",
            "forearm": "{Side}Elbow",
            "hand": "{Side}Wrist",
            "thigh": "{Side}Hip",
            "shin": "{Side}Knee",
            "foot": "{Side}Ankle",
            "toe": "{Side}Toe",
        },
        extras=("{Side}Hand", "{Side}Finger.*", "{Side}Thumb.*", "{Side}Eye", "Root", _END),
    ),  # fmt: skip
)

SCHEME_BY_NAME = {s.name: s for s in SCHEMES}


@dataclass
class SkeletonMap:
    """Roles of one skeleton's joints (indices into the BVH's joints).

    ``roles[role]`` lists joint indices (one for single roles; a chain in file order
    for ``spine`` and ``neck``); ``ignored`` are joints the scheme knows and does not
    use, ``unmapped`` joints it does not know (reported, never guessed).
    """

    scheme: str
    names: list[str]
    roles: dict[str, list[int]]
    ignored: list[int] = field(default_factory=list)
    unmapped: list[int] = field(default_factory=list)
    mapped_by_file: list[str] = field(default_factory=list)  # roles the --map file named

    def missing(self, required: Sequence[str] = REQUIRED) -> list[str]:
        return [r for r in required if not self.roles.get(r)]

    def joint(self, role: str) -> int | None:
        j = self.roles.get(role)
        return j[0] if j else None

    def report(self) -> dict:
        return {
            "scheme": self.scheme,
            "roles": {r: [self.names[j] for j in js] for r, js in self.roles.items() if js},
            "ignored": [self.names[j] for j in self.ignored],
            "unmapped": [self.names[j] for j in self.unmapped],
            **({"map_file_roles": list(self.mapped_by_file)} if self.mapped_by_file else {}),
        }


def _apply(scheme: Scheme, names: Sequence[str]) -> tuple[SkeletonMap, bool, list[str]]:
    roles: dict[str, list[int]] = {}
    ignored, unmapped, clashes = [], [], []
    any_prefix = False
    for j, n in enumerate(names):
        bare, had = scheme.strip(n)
        any_prefix |= had
        role = scheme.lookup.get(_key(bare))
        if role is not None:
            roles.setdefault(role, []).append(j)
        elif scheme.extra_re is not None and scheme.extra_re.fullmatch(bare.replace(" ", "_")):
            ignored.append(j)
        else:
            unmapped.append(j)
    for role, js in roles.items():
        if role not in CHAIN_ROLES and len(js) > 1:
            clashes.append(f"{role} ({', '.join(repr(names[j]) for j in js)})")
    return SkeletonMap(scheme.name, list(names), roles, ignored, unmapped), any_prefix, clashes


def match_skeleton(
    names: Sequence[str], scheme: str | None = None
) -> tuple[SkeletonMap, list[str]]:
    """The best scheme's roles for these joint names, and any role two joints claim.

    ``scheme`` forces one scheme by name. The best scheme names the most required
    roles (then the most roles); schemes whose prefix is required need it on a name.
    """
    candidates = SCHEMES if scheme is None else (SCHEME_BY_NAME[scheme],)
    best, best_score, best_clash = None, (-1, -1), []
    for s in candidates:
        sm, had_prefix, clashes = _apply(s, names)
        if s.prefix_required and not had_prefix and scheme is None:
            continue
        score = (len(REQUIRED) - len(sm.missing()), len(sm.roles))
        if score > best_score:
            best, best_score, best_clash = sm, score, clashes
    if best is None:  # only possible with a forced scheme whose prefix is absent
        best, _, best_clash = _apply(candidates[0], names)
    return best, best_clash


def expected_names(scheme: str, roles: Iterable[str]) -> str:
    """``role (Name)`` for the error message of a skeleton missing roles."""
    s = SCHEME_BY_NAME.get(scheme)
    out = []
    for r in roles:
        ns = s.names.get(r, ()) if s else ()
        out.append(f"{r} ({' or '.join(ns[:2])})" if ns else r)
    return ", ".join(out)


# --- the joint mapping file ---------------------------------------------------------


@dataclass(frozen=True)
class JointMap:
    """A user's joint mapping (``--map M.json``): role -> joint names, joints to ignore."""

    path: str
    roles: dict[str, tuple[str, ...]]
    ignore: tuple[str, ...] = ()
    scheme: str | None = None  # the table to start from; None: found as usual
    only: bool = False  # "scheme": "none": only the file's roles
    up: str | None = None  # "y" or "z"; None: from the motion
    straight_limbs: bool = False  # the rest's elbows and knees count as straight

    def key(self) -> str:
        """A stable text of the mapping (for cache keys)."""
        import json

        return json.dumps(
            {
                "roles": self.roles,
                "ignore": self.ignore,
                "scheme": self.scheme,
                "only": self.only,
                "up": self.up,
                "straight_limbs": self.straight_limbs,
            },
            sort_keys=True,
        )


def load_joint_map(path: str | os.PathLike) -> JointMap:
    """Read and validate a joint mapping file; every error names the file and the field.

    Format (``docs/mocap.md``)::

        {"format": "posetrace-joint-map", "version": 1,
         "scheme": "auto",                      # or a scheme name, or "none"
         "joints": {"hips": "pelvis_jnt", "spine": ["spine_a", "spine_b"],
                    "left_upperarm": "L_arm", ...},
         "ignore": ["prop_sword"],
         "up": "y",                             # optional: the file's up axis, y or z
         "straight_limbs": false}               # optional: the rest's elbows and knees
                                                # count as straight (Daz/Poser figures)
    """
    from core.util.fileio import check_format, read_json

    p = Path(path)

    def err(msg: str) -> MocapFormatError:
        return MocapFormatError(msg, source=str(p))

    d = read_json(p, lambda m: MocapFormatError(m), kind="a joint mapping")
    check_format(d, err, None, format=MAP_FORMAT, versions=MAP_VERSION, kind="a joint mapping")
    fields = ("format", "version", "scheme", "joints", "ignore", "up", "straight_limbs", "note")
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise err(f"unknown field {unknown[0]!r} (fields: {', '.join(fields)})")
    up = d.get("up")
    if up is not None and up not in ("y", "z"):
        raise err(f"up: must be 'y' or 'z', found {up!r}")
    straight = d.get("straight_limbs", False)
    if not isinstance(straight, bool):
        raise err(f"straight_limbs: must be true or false, found {straight!r}")
    scheme = d.get("scheme", "auto")
    if not isinstance(scheme, str) or (
        scheme not in ("auto", "none") and scheme not in SCHEME_BY_NAME
    ):
        raise err(
            f"scheme: must be 'auto', 'none' or one of {', '.join(SCHEME_BY_NAME)}, found {scheme!r}"
        )
    joints = d.get("joints", {})
    if not isinstance(joints, dict):
        raise err(f"joints: must be an object of role: joint name, not {type(joints).__name__}")
    roles: dict[str, tuple[str, ...]] = {}
    seen: dict[str, str] = {}
    for role, v in joints.items():
        where = f"joints.{role}"
        if role not in ROLES:
            raise err(f"{where}: unknown role (roles: {', '.join(ROLES)})")
        if isinstance(v, str):
            names = (v,)
        elif isinstance(v, list) and role in CHAIN_ROLES and all(isinstance(x, str) for x in v):
            names = tuple(v)
        elif isinstance(v, list) and role in CHAIN_ROLES:
            raise err(f"{where}: a list of joint names (strings)")
        else:
            kind = "a joint name or a list of names" if role in CHAIN_ROLES else "a joint name"
            raise err(f"{where}: must be {kind}, not {type(v).__name__}")
        if role in CHAIN_ROLES and not names:
            raise err(f"{where}: an empty list")
        for n in names:
            if not n.strip():
                raise err(f"{where}: an empty joint name")
            if n in seen:
                raise err(f"{where}: joint {n!r} is already {seen[n]}")
            seen[n] = where
        roles[role] = names
    ignore = d.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(x, str) for x in ignore):
        raise err("ignore: must be a list of joint names")
    for n in ignore:
        if n in seen:
            raise err(f"ignore: joint {n!r} is also {seen[n]}")
    return JointMap(
        str(p),
        roles,
        tuple(ignore),
        scheme=None if scheme in ("auto", "none") else scheme,
        only=scheme == "none",
        up=up,
        straight_limbs=straight,
    )


def map_skeleton(
    names: Sequence[str], source: str, joint_map: JointMap | None = None
) -> SkeletonMap:
    """Roles of a skeleton's joints from the tables and, when given, a mapping file.

    A mapping file none of whose joints the skeleton has is for another skeleton (a
    folder may hold several): it is not used. Raises :class:`MocapFormatError` (naming
    ``source``) when some joint of the mapping file is not in the skeleton, when two joints claim one role, or when required
    roles are missing (listing them, with the names the best scheme expects).
    """
    if joint_map is not None and not any(
        n in names for ns in joint_map.roles.values() for n in ns
    ):  # a map made for another skeleton (a folder of several): the tables alone
        joint_map = None
    if joint_map is not None and joint_map.only:
        sm = SkeletonMap("map", list(names), {}, [], list(range(len(names))))
        clashes: list[str] = []
    else:
        sm, clashes = match_skeleton(names, joint_map.scheme if joint_map else None)
    if joint_map is not None:
        index = {n: j for j, n in enumerate(names)}
        claimed = set()
        for role, ns in joint_map.roles.items():
            js = []
            for n in ns:
                if n not in index:
                    near = [m for m in names if m.lower() == n.lower()]
                    hint = f" (did you mean {near[0]!r}?)" if near else ""
                    raise MocapFormatError(
                        f"{joint_map.path}: joints.{role}: no joint {n!r} in this skeleton{hint}",
                        source,
                    )
                js.append(index[n])
            sm.roles[role] = js
            claimed.update(js)
            sm.mapped_by_file.append(role)
        # a joint the file gives a role leaves the role the table gave it
        for role in list(sm.roles):
            if role in joint_map.roles:
                continue
            sm.roles[role] = [j for j in sm.roles[role] if j not in claimed]
            if not sm.roles[role]:
                del sm.roles[role]
        ign = {index[n] for n in joint_map.ignore if n in index}
        for role in list(sm.roles):
            if role not in joint_map.roles:
                sm.roles[role] = [j for j in sm.roles[role] if j not in ign]
                if not sm.roles[role]:
                    del sm.roles[role]
        used = {j for js in sm.roles.values() for j in js}
        sm.ignored = sorted((set(sm.ignored) | ign) - used)
        sm.unmapped = sorted(set(range(len(names))) - used - set(sm.ignored))
        clashes = [c for c in clashes if c.split(" ", 1)[0] not in joint_map.roles]
    if clashes:
        raise MocapFormatError(
            f"two joints for one role in the {sm.scheme} naming: {'; '.join(clashes)}: "
            "name the right one in a joint mapping file (--map)",
            source,
        )
    missing = sm.missing()
    if missing:
        shown = [names[j] for j in sm.unmapped[:12]]
        more = f" and {len(sm.unmapped) - 12} more" if len(sm.unmapped) > 12 else ""
        raise MocapFormatError(
            f"too few joints map onto the character ({sm.scheme} naming, the closest): missing "
            f"{expected_names(sm.scheme, missing)}; joints not recognised: "
            f"{', '.join(shown) or 'none'}{more}. Name them in a joint mapping file (--map M.json, "
            "see docs/mocap.md)",
            source,
        )
    return sm


def schemes_markdown() -> str:
    """The naming-scheme table of ``docs/mocap.md`` (made from :data:`SCHEMES`, so the
    documentation says what the code does; a test keeps them equal)."""

    def names(s: Scheme, role: str, k: int = 12) -> str:
        ns = s.names.get(role, ())
        return " ".join(f"`{n}`" for n in ns[:k]) + (" ..." if len(ns) > k else "")

    rows = [
        "| scheme | prefix | hips | spine (from the hips up) | neck | head | left arm: "
        "clavicle, upper arm, forearm, hand | left leg: thigh, shin, foot, toe |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in SCHEMES:
        arm = ", ".join(
            names(s, f"left_{p}", 2) for p in ("shoulder", "upperarm", "forearm", "hand")
        )
        leg = ", ".join(names(s, f"left_{p}", 2) for p in ("thigh", "shin", "foot", "toe"))
        prefix = f"`{s.prefix}`" + (" (required)" if s.prefix_required else "") if s.prefix else ""
        rows.append(
            f"| **{s.name}** | {prefix} | {names(s, 'hips')} | {names(s, 'spine', 6)} | "
            f"{names(s, 'neck', 3)} | {names(s, 'head')} | {arm} | {leg} |"
        )
    rows.append("")
    rows.append(
        "Joints each scheme knows and does not use (regular expressions matching the whole "
        "name after the prefix, any case; `{Side}` is `Left`/`Right`, `{S}` `L`/`R`, `{s}` "
        "`l`/`r`):"
    )
    rows.append("")
    for s in SCHEMES:
        shown = ", ".join(f"`{e}`" for e in s.extra_templates if e)
        rows.append(f"- **{s.name}**, {s.title}: {shown}")
    return "\n".join(rows) + "\n"
