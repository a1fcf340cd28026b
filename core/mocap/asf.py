"""ASF reader (Acclaim skeleton file, the CMU database's skeleton format).

An ASF gives, per bone: a rest direction and length in the world-aligned rest
pose, a fixed local frame (``axis`` Euler angles, the frame in which the bone's
DOFs are expressed) and the DOF list. The world rotation of bone b is
``M_b = M_parent C_b R_b C_b^-1`` with ``C_b`` from ``axis`` and ``R_b`` the
Euler rotation of the AMC values (R = Rz Ry Rx for ``axis ... XYZ``); the bone
then runs from its parent's end along ``M_b @ direction * length``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core import limits
from core.errors import MocapFormatError
from core.geometry.rotations import euler_to_matrix

#: CMU's conversion: ASF lengths are in 1/``length`` inches (length 0.45 -> 0.056444 m/unit).
INCH = 0.0254


@dataclass
class AsfBone:
    name: str
    direction: np.ndarray  # (3,) unit, world-aligned rest frame
    length: float  # ASF units
    axis: np.ndarray  # (3,) Euler angles in the skeleton's angle unit
    axis_order: str  # e.g. "XYZ"
    dofs: list[str]  # subset of rx ry rz tx ty tz l, in AMC value order
    limits: list[tuple[float, float]]
    line: int  # line of ``begin``, for messages

    def axis_matrix(self, degrees: bool = True) -> np.ndarray:
        """C_b: the bone's local DOF frame (axis values applied in ``axis_order``)."""
        ang = np.deg2rad(self.axis) if degrees else self.axis
        # "axis a b c XYZ" means C = Rz(c) Ry(b) Rx(a): x applied first.
        order = self.axis_order.upper()
        vals = {ax: ang[i] for i, ax in enumerate(order)}
        return euler_to_matrix(np.array([vals[a] for a in order[::-1]]), order[::-1])


@dataclass
class AsfSkeleton:
    source: str
    name: str
    length_unit: float  # the ``:units length`` value (0.45 in CMU files)
    angle_degrees: bool
    root_order: list[str]  # e.g. TX TY TZ RX RY RZ
    root_axis: str  # e.g. XYZ
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, AsfBone]
    parents: dict[str, str]  # bone -> parent ("root" for the root's children)
    children: dict[str, list[str]] = field(default_factory=dict)

    @property
    def metres_per_unit(self) -> float:
        return INCH / self.length_unit

    def dof_count(self, bone: str) -> int:
        return len(self.bones[bone].dofs)

    def topological_order(self) -> list[str]:
        """Bones from the root outwards (parents before children)."""
        out: list[str] = []
        stack = list(reversed(self.children.get("root", [])))
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(reversed(self.children.get(b, [])))
        return out


def _floats(
    tokens: list[str],
    n: int,
    source: str,
    line: int,
    what: str,
    bound: float = limits.MAX_ASF_LENGTH,
) -> np.ndarray:
    if len(tokens) < n:
        raise MocapFormatError(f"{what}: expected {n} numbers, got {len(tokens)}", source, line)
    try:
        vals = np.array([float(t) for t in tokens[:n]])
    except ValueError:
        bad = next(t for t in tokens[:n] if not _is_float(t))
        raise MocapFormatError(f"{what}: non-numeric value {bad[:24]!r}", source, line) from None
    if not np.all(np.isfinite(vals)):
        raise MocapFormatError(f"{what}: non-finite value", source, line)
    if np.abs(vals).max(initial=0.0) > bound:
        raise MocapFormatError(f"{what}: value out of range (at most {bound:g})", source, line)
    return vals


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _unit_entry(
    tok: list[str], length_unit: float, angle_degrees: bool, source: str, lineno: int
) -> tuple[float, bool]:
    """One ``name value`` of the ``:units`` section (length, angle; mass and others are
    not used)."""
    if tok[0] == "length":
        length_unit = float(_floats(tok[1:2], 1, source, lineno, "units length", math.inf)[0])
        if not limits.MIN_ASF_LENGTH_UNIT <= length_unit <= limits.MAX_ASF_LENGTH_UNIT:
            raise MocapFormatError(
                f"units length must be positive, between {limits.MIN_ASF_LENGTH_UNIT:g} and "
                f"{limits.MAX_ASF_LENGTH_UNIT:g} (CMU: 0.45), got {length_unit:g}",
                source,
                lineno,
            )
    elif tok[0] == "angle":
        if len(tok) < 2 or tok[1].lower() not in ("deg", "rad"):
            raise MocapFormatError("units angle must be 'deg' or 'rad'", source, lineno)
        angle_degrees = tok[1].lower() == "deg"
    return length_unit, angle_degrees


def parse_asf(text: str, source: str = "<asf>") -> AsfSkeleton:
    """Parse ASF text; every problem raises :class:`MocapFormatError` with the line."""
    text = text.removeprefix("\ufeff")  # a byte order mark (some editors)
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    section = None
    name = ""
    length_unit = 1.0
    angle_degrees = True
    root_order: list[str] = []
    root_axis = "XYZ"
    root_position = np.zeros(3)
    root_orientation = np.zeros(3)
    bones: dict[str, AsfBone] = {}
    parents: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    cur: dict | None = None
    in_limits = False
    seen_bonedata = seen_hierarchy = False

    def finish_bone(lineno: int) -> None:
        nonlocal cur
        assert cur is not None
        for key in ("name", "direction", "length"):
            if key not in cur:
                raise MocapFormatError(f"bone has no '{key}'", source, cur["line"])
        d = cur["direction"]
        with np.errstate(over="ignore"):
            n = np.linalg.norm(d)
        if not np.isfinite(n):
            raise MocapFormatError(f"bone {cur['name']}: direction too large", source, cur["dline"])
        if cur["length"] > 0 and n < 1e-9:
            raise MocapFormatError(f"bone {cur['name']}: zero direction", source, cur["dline"])
        dofs = cur.get("dofs", [])
        limits = cur.get("limits", [])
        if limits and len(limits) != len(dofs):
            raise MocapFormatError(
                f"bone {cur['name']}: {len(limits)} limits for {len(dofs)} dofs", source, lineno
            )
        if cur["name"] in bones or cur["name"] == "root":
            raise MocapFormatError(f"duplicate bone name {cur['name']!r}", source, cur["line"])
        bones[cur["name"]] = AsfBone(
            name=cur["name"],
            direction=d / n if n > 0 else d,
            length=float(cur["length"]),
            axis=cur.get("axis", np.zeros(3)),
            axis_order=cur.get("axis_order", "XYZ"),
            dofs=dofs,
            limits=limits,
            line=cur["line"],
        )
        cur = None

    for lineno, raw in enumerate(lines, start=1):
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        tok = s.split()
        if s.startswith(":"):
            if cur is not None:
                raise MocapFormatError(
                    "section starts inside a bone (missing 'end')", source, lineno
                )
            key = tok[0][1:].lower()
            section = key
            if key == "name":
                name = " ".join(tok[1:])
            elif key == "bonedata":
                seen_bonedata = True
            elif key == "hierarchy":
                seen_hierarchy = True
            elif key == "units" and len(tok) > 1:
                # single-line form ":units length 0.45 angle deg"; the usual form lists
                # them on the lines below (handled there)
                rest = tok[1:]
                if len(rest) % 2:
                    raise MocapFormatError(
                        "units: expected name value pairs (length 0.45 angle deg)",
                        source,
                        lineno,
                    )
                for k in range(0, len(rest), 2):
                    length_unit, angle_degrees = _unit_entry(
                        rest[k : k + 2], length_unit, angle_degrees, source, lineno
                    )
            continue
        if section == "units":
            length_unit, angle_degrees = _unit_entry(
                tok, length_unit, angle_degrees, source, lineno
            )
            continue
        if section == "root":
            key = tok[0].lower()
            if key == "order":
                root_order = [t.upper() for t in tok[1:]]
                # a permutation of the six channels (a repeated one leaves another unset)
                if sorted(root_order) != ["RX", "RY", "RZ", "TX", "TY", "TZ"]:
                    raise MocapFormatError(f"bad root order {' '.join(tok[1:])!r}", source, lineno)
            elif key == "axis":
                root_axis = tok[1].upper() if len(tok) > 1 else "XYZ"
            elif key == "position":
                root_position = _floats(tok[1:], 3, source, lineno, "root position")
            elif key == "orientation":
                root_orientation = _floats(tok[1:], 3, source, lineno, "root orientation")
            continue
        if section == "bonedata":
            key = tok[0].lower()
            if key == "begin":
                if cur is not None:
                    raise MocapFormatError("'begin' inside a bone (missing 'end')", source, lineno)
                if len(bones) >= limits.MAX_JOINTS:
                    raise MocapFormatError(f"more than {limits.MAX_JOINTS:,} bones", source, lineno)
                cur = {"line": lineno}
                in_limits = False
                continue
            if cur is None:
                raise MocapFormatError(f"unexpected {tok[0]!r} outside begin/end", source, lineno)
            if key == "end":
                finish_bone(lineno)
                in_limits = False
                continue
            if key == "name":
                if len(tok) < 2:
                    raise MocapFormatError("bone name missing", source, lineno)
                cur["name"] = tok[1]
            elif key == "id":
                pass
            elif key == "direction":
                cur["direction"] = _floats(tok[1:], 3, source, lineno, "direction")
                cur["dline"] = lineno
            elif key == "length":
                cur["length"] = float(_floats(tok[1:], 1, source, lineno, "length")[0])
                if cur["length"] < 0:
                    raise MocapFormatError("negative bone length", source, lineno)
            elif key == "axis":
                cur["axis"] = _floats(tok[1:], 3, source, lineno, "axis")
                order = tok[4].upper() if len(tok) > 4 else "XYZ"
                if sorted(order) != ["X", "Y", "Z"]:
                    raise MocapFormatError(f"bad axis order {order!r}", source, lineno)
                cur["axis_order"] = order
            elif key == "dof":
                dofs = [t.lower() for t in tok[1:]]
                bad = [t for t in dofs if t not in ("rx", "ry", "rz", "tx", "ty", "tz", "l")]
                if bad:
                    raise MocapFormatError(f"unknown dof {bad[0]!r}", source, lineno)
                if len(set(dofs)) != len(dofs):
                    raise MocapFormatError(
                        f"dof listed twice in {' '.join(dofs)!r}", source, lineno
                    )
                cur["dofs"] = dofs
            elif key == "limits" or (in_limits and s.startswith("(")):
                body = s[len("limits") :] if key == "limits" else s
                in_limits = True
                body = body.replace("(", " ").replace(")", " ").replace("inf", "inf")
                vals = body.split()
                if len(vals) != 2:
                    raise MocapFormatError("limits line must hold '(lo hi)'", source, lineno)
                try:
                    lo, hi = float(vals[0]), float(vals[1])
                except ValueError:
                    raise MocapFormatError("non-numeric limit", source, lineno) from None
                if math.isnan(lo) or math.isnan(hi):
                    raise MocapFormatError("limit is not a number", source, lineno)
                cur.setdefault("limits", []).append((lo, hi))
            elif key in ("bodymass", "cofmass"):
                pass
            else:
                raise MocapFormatError(f"unknown bone field {tok[0]!r}", source, lineno)
            continue
        if section == "hierarchy":
            key = tok[0].lower()
            if key in ("begin", "end"):
                continue
            parent = tok[0]
            if parent != "root" and parent not in bones:
                raise MocapFormatError(f"hierarchy names unknown bone {parent!r}", source, lineno)
            for child in tok[1:]:
                if child not in bones:
                    raise MocapFormatError(
                        f"hierarchy names unknown bone {child!r}", source, lineno
                    )
                if child in parents:
                    raise MocapFormatError(f"bone {child!r} has two parents", source, lineno)
                parents[child] = parent
                children.setdefault(parent, []).append(child)
            continue
        # header sections we ignore (:version, :documentation text, ...)
    if cur is not None:
        raise MocapFormatError("file ends inside a bone (missing 'end')", source, len(lines))
    if not seen_bonedata or not bones:
        raise MocapFormatError("no :bonedata section", source, None)
    if not seen_hierarchy:
        raise MocapFormatError("no :hierarchy section", source, None)
    orphans = [b for b in bones if b not in parents]
    if orphans:
        raise MocapFormatError(f"bone {orphans[0]!r} is not in the hierarchy", source, None)
    skel = AsfSkeleton(
        source=source,
        name=name,
        length_unit=length_unit,
        angle_degrees=angle_degrees,
        root_order=root_order or ["TX", "TY", "TZ", "RX", "RY", "RZ"],
        root_axis=root_axis,
        root_position=root_position,
        root_orientation=root_orientation,
        bones=bones,
        parents=parents,
        children=children,
    )
    if len(skel.topological_order()) != len(bones):
        raise MocapFormatError("hierarchy has a cycle or is not rooted at 'root'", source, None)
    return skel
