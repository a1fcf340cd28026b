"""User constraints on the pose: one class per type, each a residual with its Jacobian.

Every term of the MAP energy is ``sum(residual**2)`` with residuals already divided
by the constraint's own sigma (user-adjustable, live), so a constraint's energy is
``|f(x) - target|^2 / sigma^2`` exactly as in DESIGN. Types:

* :class:`Point2D`   ``|P(F(x;p)) - y|^2 / s^2``           (pixels in a camera; or a
  robust ``rho`` of it, see :data:`LOSSES`)
* :class:`Point3D`   ``|F(x;p) - z|^2 / s^2``              (metres)
* :class:`Distance3D` ``(|F(x;a) - F(x;b)| - D)^2 / s^2``
* :class:`Distance2D` ``(|P(F(x;a)) - P(F(x;b))| - d)^2 / s^2``
* :class:`Orientation2D` ``(1 - u(x).a)^2 / s^2``, u the unit projected bone direction
* :class:`Fixed`     ``|F(x;p) - F(x0;p)|^2 / s^2``        (keep a point where it was)
* :class:`Orientation3D` ``|W_j(x) - R|_F^2 / (2 s^2)``      (a joint turned by hand:
  its frame's world rotation; about ``(angle / s)^2`` for small angles, s in radians)

Body points are any point on a bone: a landmark name (``"left_knee"``), a joint
(``"ltibia"``), ``"joint.mid"`` / ``"joint.end"``, or ``{"joint": ..., "offset": [x,
y, z]}`` (metres in the bone's rest frame). A :class:`ConstraintSet` holds the
constraints and the cameras they refer to, emits a signal on every change, and
serialises to schema-versioned JSON (documented in the README).
"""

from __future__ import annotations

import copy
import json
import os
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from core import limits
from core.body.proportions import Proportions
from core.body.skeleton import BodyPoint, Character
from core.errors import CameraError, ConstraintError
from core.geometry.camera import PinholeCamera
from core.util.checks import is_number, nonnegative, positive, short
from core.util.events import Signal
from core.util.fileio import check_format

FORMAT = "posetrace-constraints"
FORMAT_VERSION = 2
#: Versions this posetrace reads (2 added the optional ``proportions``).
READ_VERSIONS = (1, 2)

#: Default sigmas: pixels for screen-space terms, metres for 3D terms, unitless for
#: orientation (1 - cos). Chosen so that a satisfied constraint dominates the prior
#: (see ``posetrace eval`` for how they were picked). A click's 2 px: 4 px is 1.15 cm
#: better on the honest photo case (docs/evaluation.md) but leaves the window's figure
#: visibly off the clicks on real photos, so the window keeps 2 px. A 2D point given no
#: sigma keeps ``None`` ("the default", :attr:`Constraint.default_sigma`): the answer
#: meets it at these 2 px, while a cold solve's search takes it as uncertain as a real
#: body's mismatch with the character (:mod:`core.solve.click_sigma`).
DEFAULT_SIGMA = {
    "point2d": 2.0,
    "point3d": 0.01,
    "distance3d": 0.01,
    "distance2d": 2.0,
    "orientation2d": 0.002,
    "fixed": 0.01,
    "orientation3d": 0.02,
    "direction3d": 0.15,
}


def _new_id(kind: str) -> str:
    """A fresh id: random, so constraints made after loading a saved set (whose ids
    came from another process) never collide with the loaded ones."""
    return f"{kind}-{uuid.uuid4().hex[:10]}"


# --- body points in JSON --------------------------------------------------------------


def _point_key(p: str | Mapping | tuple) -> str:
    """A body point as one comparable string (a name, or its joint and offset)."""
    return json.dumps(point_to_json(p), sort_keys=True)


def point_to_json(p: str | Mapping | tuple) -> str | dict:
    if isinstance(p, str):
        return p
    if isinstance(p, Mapping):
        offset = p.get("offset", (0.0, 0.0, 0.0))
        return {"joint": str(p["joint"]), "offset": [float(v) for v in offset]}
    if isinstance(p, tuple):
        return {"joint": str(p[0]), "offset": [float(v) for v in p[1]]}
    raise TypeError(f"body point must be a name or (joint, offset), got {p!r}")


def resolve_point(ch: Character, p: str | Mapping | tuple, where: str) -> BodyPoint:
    """The body point ``p`` names; :class:`ConstraintError` naming ``where`` when it is
    not a name, a ``{"joint", "offset"}`` object or a ``(joint, offset)`` tuple with an
    offset of 3 numbers within :data:`core.limits.MAX_OFFSET` metres."""
    try:
        if isinstance(p, Mapping):
            if set(p) - {"joint", "offset"} or "joint" not in p:
                raise KeyError(f"expected {{'joint': ..., 'offset': [x, y, z]}}, got {short(p)}")
            joint, offset = p["joint"], p.get("offset", (0.0, 0.0, 0.0))
        elif isinstance(p, tuple) and len(p) == 2 and not isinstance(p[1], str):
            joint, offset = p
        elif isinstance(p, (str, BodyPoint, tuple)):
            return ch.body_point(p)
        else:
            raise KeyError(
                "expected a body point name or {'joint': ..., 'offset': [x, y, z]}, "
                f"got {short(p)}"
            )
        if not isinstance(joint, str):
            raise KeyError(f"'joint': expected a joint name, got {short(joint)}")
        off = _vec(offset, 3, "'offset'", limits.MAX_OFFSET, "metres")
        return ch.body_point((joint, off))
    except (KeyError, TypeError, ValueError, ConstraintError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        raise ConstraintError(f"{where}: {msg}") from None


def _vec(
    value: Any, n: int, where: str, bound: float = limits.MAX_COORDINATE, unit: str = ""
) -> np.ndarray:
    """``n`` finite numbers within +-``bound`` (a flat list or tuple; arrays of any
    shape with ``n`` entries)."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConstraintError(f"{where}: expected {n} numbers, got {len(value)}")
        bad = next((v for v in value if not is_number(v)), None)
        if bad is not None or not value and n:
            raise ConstraintError(f"{where}: expected {n} numbers, got {short(value)}")
    try:
        v = np.array(value, dtype=float).reshape(-1)  # a copy: never the caller's array
    except (TypeError, ValueError, OverflowError):
        raise ConstraintError(f"{where}: expected {n} numbers, got {short(value)}") from None
    if v.shape != (n,):
        raise ConstraintError(f"{where}: expected {n} numbers, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ConstraintError(f"{where}: must be finite, got {short(v.tolist())}")
    if np.abs(v).max(initial=0.0) > bound:
        unit = f" {unit}" if unit else ""
        raise ConstraintError(f"{where}: must be within +-{bound:g}{unit}, got {short(v.tolist())}")
    return v


def min_sigma(kind: str) -> float:
    """The smallest sigma a constraint of ``kind`` takes (see :mod:`core.limits`)."""
    return DEFAULT_SIGMA[kind] * limits.MIN_SIGMA_FRACTION


# --- constraint types -----------------------------------------------------------------


@dataclass
class Constraint:
    """Base: an id, a sigma, an enabled flag and an optional ``source`` (the sketch that
    produced it). Subclasses list their body points and fields."""

    kind: ClassVar[str] = ""
    screen: ClassVar[bool] = False  # needs a camera
    point_fields: ClassVar[tuple[str, ...]] = ()
    #: a sigma left unset stays None (the solve decides, see DEFAULT_SIGMA); else it
    #: becomes the type's DEFAULT_SIGMA
    keeps_default: ClassVar[bool] = False

    sigma: float | None = None  # None: DEFAULT_SIGMA of the type
    id: str = ""
    enabled: bool = True
    source: str | None = None
    camera: str | None = None

    def __post_init__(self) -> None:
        if not self.id:
            self.id = _new_id(self.kind)
        if self.sigma is None and not self.keeps_default:
            self.sigma = DEFAULT_SIGMA[self.kind]

    @property
    def default_sigma(self) -> bool:
        """No sigma was given: the type's default (:data:`DEFAULT_SIGMA`) applies."""
        return self.sigma is None

    @property
    def sigma_value(self) -> float:
        """The sigma in the constraint's unit: its own, or the type's default."""
        return DEFAULT_SIGMA[self.kind] if self.sigma is None else float(self.sigma)

    @property
    def label(self) -> str:
        return f"{self.kind} {self.id}"

    def points(self) -> list:
        return [getattr(self, f) for f in self.point_fields]

    def validate(self, ch: Character, cameras: Mapping[str, PinholeCamera]) -> None:
        """Raise :class:`ConstraintError` naming this constraint and the bad field."""
        where = self.label
        if not isinstance(self.id, str) or not self.id:
            raise ConstraintError(f"{where}: field 'id': expected a non-empty string")
        if not isinstance(self.enabled, bool):
            raise ConstraintError(
                f"{where}: field 'enabled': expected true or false, got {self.enabled!r}"
            )
        if self.source is not None and not isinstance(self.source, str):
            raise ConstraintError(f"{where}: field 'source': expected a sketch id or null")
        if self.sigma is not None or not self.keeps_default:
            sigma = positive(self.sigma, f"{where}: field 'sigma'", ConstraintError)
            if sigma < min_sigma(self.kind):
                raise ConstraintError(
                    f"{where}: field 'sigma': {sigma:g} is below the minimum "
                    f"{min_sigma(self.kind):g} for {self.kind} (a tighter sigma makes the "
                    "solve numerically singular)"
                )
            self.sigma = sigma
        for f in self.point_fields:
            resolve_point(ch, getattr(self, f), f"{where}: field '{self._json_field(f)}'")
        if self.screen:
            if not isinstance(self.camera, str):
                raise ConstraintError(
                    f"{where}: field 'camera': expected a camera name, got {short(self.camera)}"
                )
            if self.camera not in cameras:
                raise ConstraintError(
                    f"{where}: field 'camera': unknown camera {self.camera!r}"
                    f" (known: {', '.join(sorted(cameras)) or 'none'})"
                )

    def _json_field(self, f: str) -> str:
        """The JSON field a dataclass field came from (for error messages)."""
        return f

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"type": self.kind, "id": self.id}
        if self.sigma is not None:  # (absent: the default, DEFAULT_SIGMA)
            d["sigma"] = self.sigma
        if not self.enabled:
            d["enabled"] = False
        if self.source is not None:
            d["source"] = self.source
        if self.screen:
            d["camera"] = self.camera
        for f in self.point_fields:
            d[f] = point_to_json(getattr(self, f))
        d.update(self._fields_to_dict())
        return d

    def _fields_to_dict(self) -> dict:
        return {}


#: Robust losses of a 2D point (:class:`Point2D` field ``loss``): the energy of a click
#: with whitened squared residual ``s = |P(F(x;p)) - y|^2 / sigma^2`` is ``rho(s)``, with
#: ``c`` = ``loss_scale`` (in sigmas) and ``u = s / c^2``: "l2" ``s``; "cauchy"
#: ``c^2 log(1 + u)``; "geman-mcclure" ``s / (1 + u)`` (SMPLify's). Both robust ones
#: equal ``s`` for small residuals and grow slowly (Cauchy) or not at all (Geman-McClure,
#: at most ``c^2``) for large ones, so one wrong click cannot drag the whole body.
LOSSES = ("l2", "cauchy", "geman-mcclure")


@dataclass
class Point2D(Constraint):
    kind: ClassVar[str] = "point2d"
    screen: ClassVar[bool] = True
    point_fields: ClassVar[tuple[str, ...]] = ("point",)
    keeps_default: ClassVar[bool] = True  # a click without a sigma: see DEFAULT_SIGMA
    point: Any = "pelvis"
    target: Any = (0.0, 0.0)
    loss: str = "l2"  # see LOSSES
    loss_scale: float = 3.0  # c, in units of sigma: where a robust loss starts to flatten

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        self.target = _vec(self.target, 2, f"{self.label}: field 'target'")
        if self.loss not in LOSSES:
            raise ConstraintError(
                f"{self.label}: field 'loss': {self.loss!r} is not one of {', '.join(LOSSES)}"
            )
        if isinstance(self.loss_scale, bool):
            raise ConstraintError(f"{self.label}: field 'loss_scale': expected a number")
        where = f"{self.label}: field 'loss_scale'"
        self.loss_scale = positive(self.loss_scale, where, ConstraintError)
        if not limits.MIN_LOSS_SCALE <= self.loss_scale <= limits.MAX_LOSS_SCALE:
            raise ConstraintError(
                f"{where}: {short(self.loss_scale)} sigmas is outside "
                f"{limits.MIN_LOSS_SCALE:g} .. {limits.MAX_LOSS_SCALE:g} (where the robust loss "
                "starts to flatten; the default is 3)"
            )

    def _fields_to_dict(self) -> dict:
        d: dict = {"target": [float(v) for v in self.target]}
        if self.loss != "l2":
            d["loss"] = self.loss
            d["loss_scale"] = float(self.loss_scale)
        return d


@dataclass
class Point3D(Constraint):
    kind: ClassVar[str] = "point3d"
    point_fields: ClassVar[tuple[str, ...]] = ("point",)
    point: Any = "pelvis"
    target: Any = (0.0, 0.0, 0.0)

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        self.target = _vec(self.target, 3, f"{self.label}: field 'target'")

    def _fields_to_dict(self) -> dict:
        return {"target": [float(v) for v in self.target]}


@dataclass
class Fixed(Point3D):
    """Keep a body point where it is: the target is captured from the pose at creation
    (:meth:`ConstraintSet.add_fixed`) and stored, so a saved set is reproducible."""

    kind: ClassVar[str] = "fixed"


@dataclass
class Distance3D(Constraint):
    kind: ClassVar[str] = "distance3d"
    point_fields: ClassVar[tuple[str, ...]] = ("a", "b")
    a: Any = "left_wrist"
    b: Any = "right_wrist"
    distance: float = 0.0

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        self.distance = nonnegative(
            self.distance, f"{self.label}: field 'distance'", ConstraintError, limits.MAX_COORDINATE
        )

    def _fields_to_dict(self) -> dict:
        return {"distance": float(self.distance)}


@dataclass
class Distance2D(Distance3D):
    kind: ClassVar[str] = "distance2d"
    screen: ClassVar[bool] = True


@dataclass
class Orientation2D(Constraint):
    """The projected bone from ``a`` to ``b`` should point along ``direction`` (pixels,
    y down). ``bone="lradius"`` is shorthand for a = the joint, b = its bone's end."""

    kind: ClassVar[str] = "orientation2d"
    screen: ClassVar[bool] = True
    point_fields: ClassVar[tuple[str, ...]] = ("a", "b")
    a: Any = "lradius"
    b: Any = "lradius.end"
    direction: Any = (1.0, 0.0)
    _from_bone: bool = field(default=False, repr=False, compare=False)

    def _json_field(self, f: str) -> str:
        return "bone" if self._from_bone and f in ("a", "b") else f

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        d = _vec(self.direction, 2, f"{self.label}: field 'direction'")
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            raise ConstraintError(f"{self.label}: field 'direction': must not be zero")
        self.direction = d / n if abs(n - 1.0) > 1e-12 else d  # idempotent: JSON round trips

    def _fields_to_dict(self) -> dict:
        return {"direction": [float(v) for v in self.direction]}


@dataclass
class Orientation3D(Constraint):
    """Joint ``joint``'s frame should have the world rotation ``rotation`` (3x3, from
    the joint's rest frame, which is the world's, to the world): a joint the user
    turned by hand, kept while the solver moves the rest. The residual is
    ``(W_j(x) - R) / (sqrt(2) sigma)`` (9 numbers), so a turn of ``a`` radians away
    costs about ``(a / sigma)^2``; sigma in radians. ``joint``: a joint that rotates
    (ball, hinge, saddle or the root) or a landmark at one (``"left_elbow"``)."""

    kind: ClassVar[str] = "orientation3d"
    point_fields: ClassVar[tuple[str, ...]] = ("joint",)
    joint: Any = "root"
    rotation: Any = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        where = f"{self.label}: field 'joint'"
        if not isinstance(self.joint, str):
            raise ConstraintError(f"{where}: expected a joint name, got {self.joint!r}")
        j = resolve_point(ch, self.joint, where).joint
        if ch.joints[j].kind == "rigid":
            raise ConstraintError(
                f"{where}: {ch.joints[j].name!r} is rigid in this character (it only "
                "moves with its parent), so nothing could turn it; give the joint above it"
            )
        rot, field_ = self.rotation, f"{self.label}: field 'rotation'"
        if (
            isinstance(rot, (list, tuple))
            and rot
            and all(isinstance(r, (list, tuple)) for r in rot)
        ):
            if len(rot) != 3 or any(len(r) != 3 for r in rot):
                raise ConstraintError(f"{field_}: expected 3 rows of 3 numbers")
            rot = [v for r in rot for v in r]  # JSON's rows
        R = _vec(rot, 9, field_).reshape(3, 3)
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-4 or np.linalg.det(R) <= 0:
            raise ConstraintError(
                f"{self.label}: field 'rotation': not a rotation matrix (R R^T = I, det R = 1)"
            )
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-12:  # e.g. rounded in a JSON file
            U, _, Vt = np.linalg.svd(R)
            R = U @ Vt
        self.rotation = R

    def joint_index(self, ch: Character) -> int:
        return resolve_point(ch, self.joint, self.label).joint

    def _fields_to_dict(self) -> dict:
        return {"rotation": [[float(v) for v in row] for row in np.asarray(self.rotation)]}


@dataclass
class Direction3D(Constraint):
    """The bone from ``a`` to ``b`` should point along the unit 3D ``direction``, given
    in the axes of ``camera`` (OpenCV: x right, y down, z away from the camera); sigma
    on ``1 - cos(angle)``. A weak depth guess (e.g. from a detector's 3D landmarks):
    it tells which way a limb leans in depth, which 2D clicks leave open."""

    kind: ClassVar[str] = "direction3d"
    screen: ClassVar[bool] = True
    point_fields: ClassVar[tuple[str, ...]] = ("a", "b")
    a: Any = "left_shoulder"
    b: Any = "left_elbow"
    direction: Any = (0.0, 1.0, 0.0)

    def validate(self, ch, cameras) -> None:
        super().validate(ch, cameras)
        d = _vec(self.direction, 3, f"{self.label}: field 'direction'")
        n = float(np.linalg.norm(d))
        if n < 1e-12:
            raise ConstraintError(f"{self.label}: field 'direction': must not be zero")
        self.direction = d / n if abs(n - 1.0) > 1e-12 else d

    def _fields_to_dict(self) -> dict:
        return {"direction": [float(v) for v in self.direction]}


TYPES: dict[str, type[Constraint]] = {
    c.kind: c
    for c in (
        Point2D,
        Point3D,
        Fixed,
        Distance3D,
        Distance2D,
        Orientation2D,
        Orientation3D,
        Direction3D,
    )
}


def constraint_from_dict(d: Mapping, where: str = "constraint") -> Constraint:
    if not isinstance(d, Mapping):
        raise ConstraintError(f"{where}: expected an object, got {type(d).__name__}")
    kind = d.get("type")
    cls = TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ConstraintError(
            f"{where}: field 'type': unknown constraint type {short(kind)}"
            f" (known: {', '.join(sorted(TYPES))})"
        )
    args = dict(d)
    args.pop("type")
    from_bone = "bone" in args and cls is Orientation2D
    if from_bone:
        if "a" in args or "b" in args:
            raise ConstraintError(f"{where} ({kind}): give either 'bone' or 'a' and 'b', not both")
        bone = args.pop("bone")
        if not isinstance(bone, str):
            raise ConstraintError(f"{where} ({kind}): field 'bone': expected a joint name")
        args["a"], args["b"] = bone, f"{bone}.end"
    allowed = {f for f in cls.__dataclass_fields__ if not f.startswith("_")}
    unknown = set(args) - allowed
    if unknown:
        cid = args.get("id", "?")
        raise ConstraintError(
            f"{where} ({kind} {cid}): unknown field(s) {', '.join(sorted(unknown))}"
        )
    try:
        c = cls(**args)
    except (TypeError, ValueError) as exc:
        raise ConstraintError(f"{where} ({kind}): {exc}") from None
    if from_bone:
        c._from_bone = True
    return c


# --- the set ------------------------------------------------------------------------


#: the ``source`` of a detector's points (:mod:`core.photo.detect`): the solver's search
#: leaves their sigmas, which come from the detector's confidence, as they are
DETECT_SOURCE = "detect"


@dataclass
class ConstraintSet:
    """Constraints plus the cameras they refer to and the prior weight.

    A plain model: every change goes through a method that validates it and emits
    ``changed(event, constraint_id)`` (events: added, removed, updated, cleared,
    camera, weight). The solver recompiles only when ``version`` changes.
    """

    character: Character
    cameras: dict[str, PinholeCamera] = field(default_factory=dict)
    prior_weight: float = 1.0
    sketches: list[dict] = field(default_factory=list)
    _items: dict[str, Constraint] = field(default_factory=dict)
    _derived: set[str] = field(default_factory=set)  # ids added by extend(derived=True)
    version: int = 0
    #: the figure's proportions (:mod:`core.body.proportions`); None: the solver's character
    proportions: Proportions | None = None

    def __post_init__(self) -> None:
        self.changed = Signal()

    # container protocol
    def __iter__(self) -> Iterator[Constraint]:
        return iter(list(self._items.values()))

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, cid: str) -> Constraint:
        try:
            return self._items[cid]
        except KeyError:
            raise ConstraintError(f"no constraint with id {cid!r}") from None

    def __contains__(self, cid: object) -> bool:
        return cid in self._items

    def enabled(self) -> list[Constraint]:
        return [c for c in self._items.values() if c.enabled]

    def _bump(self, event: str, cid: str | None) -> None:
        self.version += 1
        self.changed.emit(event, cid)

    # edits
    def _room(self, n: int) -> None:
        if len(self._items) + n > limits.MAX_CONSTRAINTS:
            raise ConstraintError(
                f"the constraint set holds {len(self._items)} constraints: {n} more would "
                f"pass the {limits.MAX_CONSTRAINTS} a set may hold"
            )

    def add(self, c: Constraint) -> str:
        if c.id in self._items:
            raise ConstraintError(f"{c.label}: id already used")
        self._room(1)
        c.validate(self.character, self.cameras)
        self._items[c.id] = c
        self._bump("added", c.id)
        return c.id

    def extend(self, cs: Iterable[Constraint], *, derived: bool = False) -> list[str]:
        """Add several constraints atomically: all validated first, one signal each.

        ``derived``: constraints the program made from its own solved poses (the search's
        consensus pulls), not user input: not held to the input limits (a legal far
        target can put the solved joints beyond them), only their ids checked."""
        cs = list(cs)
        if not derived:
            self._room(len(cs))
        seen = set(self._items)
        for c in cs:
            if c.id in seen:
                raise ConstraintError(f"{c.label}: id already used")
            seen.add(c.id)
            if not derived:
                c.validate(self.character, self.cameras)
        ids = []
        for c in cs:
            self._items[c.id] = c
            if derived:
                self._derived.add(c.id)
            self._bump("added", c.id)
            ids.append(c.id)
        return ids

    def remove(self, cid: str) -> Constraint:
        c = self[cid]
        del self._items[cid]
        self._derived.discard(cid)
        self._bump("removed", cid)
        return c

    def remove_source(self, source: str) -> list[Constraint]:
        """Remove every constraint a sketch (or other source) produced."""
        gone = [c for c in self._items.values() if c.source == source]
        for c in gone:
            self.remove(c.id)
        return gone

    def replace_source(
        self,
        sources: Sequence[str],
        constraints: Sequence[Constraint],
        stands_for: Callable[[Constraint], str | None] | None = None,
    ) -> list[Constraint]:
        """Replace every constraint of ``sources`` (a detector's, imported keypoints)
        with ``constraints``; returns those added.  The user's clicks always win: a new
        2D point on a body point the user clicked is not added (two clicks on one point
        would pull it two ways), nor one whose ``stands_for`` names a point the user
        clicked (a detector's nose for the head).  Ids taken by the user's constraints
        get a ``'``."""
        for source in sources:
            self.remove_source(source)
        user = [c for c in self._items.values() if c.source is None and c.kind == "point2d"]
        clicked = {_point_key(c.point) for c in user}
        names = {c.point for c in user if isinstance(c.point, str)}
        kept = [
            c
            for c in constraints
            if c.kind != "point2d"
            or not (
                _point_key(c.point) in clicked
                or (stands_for is not None and stands_for(c) in names)
            )
        ]
        taken = set(self._items)
        for c in kept:
            while c.id in taken:
                c.id += "'"
            taken.add(c.id)
        self.extend(kept)
        return kept

    @property
    def derived_ids(self) -> frozenset[str]:
        """Ids of the constraints the program made itself (``extend(derived=True)``)."""
        return frozenset(self._derived)

    def update(self, cid: str, **fields: Any) -> Constraint:
        """Change fields of one constraint (e.g. its target while dragging, its sigma).
        Validated on a copy first: a bad value leaves the constraint as it was."""
        c = self[cid]
        trial = copy.copy(c)
        for k, v in fields.items():
            if k in ("id", "kind") or k not in c.__dataclass_fields__:
                raise ConstraintError(f"{c.label}: cannot set field {k!r}")
            setattr(trial, k, v)
        trial.validate(self.character, self.cameras)
        self._items[cid] = trial
        self._bump("updated", cid)
        return trial

    def clear(self) -> None:
        self._items.clear()
        self._derived.clear()
        self.sketches.clear()
        self._bump("cleared", None)

    def set_camera(self, name: str, cam: PinholeCamera) -> None:
        if not isinstance(cam, PinholeCamera):
            raise ConstraintError(f"camera {name!r}: expected a PinholeCamera")
        self.cameras[name] = cam
        self._bump("camera", name)

    def set_prior_weight(self, w: float) -> None:
        self.prior_weight = nonnegative(w, "field 'prior_weight'", ConstraintError)
        self._bump("weight", None)

    @property
    def figure(self) -> Character:
        """The character scaled by :attr:`proportions` (the body the poses are of)."""
        if self.proportions is None:
            return self.character
        from core.body.proportions import scaled_character

        return scaled_character(self.character, self.proportions)

    def copy(self) -> ConstraintSet:
        """An independent copy (its own constraints, cameras and sketches, no listeners):
        for a solve on a variant of the set (held joints, other sigmas or proportions)
        without re-validating what was validated when it was added."""
        out = ConstraintSet(
            self.character,
            dict(self.cameras),
            self.prior_weight,
            copy.deepcopy(self.sketches),
            proportions=self.proportions,
        )
        out._items = {k: copy.deepcopy(c) for k, c in self._items.items()}
        out._derived = set(self._derived)
        return out

    def set_proportions(self, p: Proportions | None) -> None:
        """The figure's proportions (preset, scales, Fit proportions), or None."""
        if p is not None and not isinstance(p, Proportions):
            raise ConstraintError("field 'proportions': expected Proportions or None")
        self.proportions = p
        self._bump("proportions", None)

    def add_fixed(self, point: Any, x: np.ndarray, sigma: float | None = None, **kw) -> str:
        """Pin a body point where it is in pose ``x``."""
        from core.body.kinematics import compile_points, point_positions

        ch = self.figure
        bp = resolve_point(ch, point, "fixed: field 'point'")
        pos = point_positions(ch, x, compile_points(ch, [bp]))[0]
        return self.add(Fixed(point=point, target=pos, sigma=sigma, **kw))

    # serialisation
    def to_dict(self) -> dict:
        d = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "prior_weight": self.prior_weight,
            "cameras": {k: v.to_dict() for k, v in self.cameras.items()},
            "constraints": [c.to_dict() for c in self._items.values()],
            "sketches": copy.deepcopy(self.sketches),
        }
        if self.proportions is not None:
            d["proportions"] = self.proportions.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Any, ch: Character, source: str = "constraints") -> ConstraintSet:
        check_format(
            d, ConstraintError, source, format=FORMAT, versions=READ_VERSIONS,
            kind="a constraint set",
        )  # fmt: skip
        unknown = set(d) - {
            "format",
            "version",
            "prior_weight",
            "cameras",
            "constraints",
            "sketches",
            "proportions",
        }
        if unknown:
            raise ConstraintError(f"{source}: unknown field(s) {', '.join(sorted(unknown))}")
        cams = {}
        raw_cams = d.get("cameras", {})
        if not isinstance(raw_cams, Mapping):
            raise ConstraintError(f"{source}: field 'cameras' must be an object")
        for name, cd in raw_cams.items():
            try:
                cams[str(name)] = PinholeCamera.from_dict(cd)
            except CameraError as exc:
                raise ConstraintError(f"{source}: cameras.{name}: {exc}") from None
        cs = cls(
            ch,
            cams,
            nonnegative(
                d.get("prior_weight", 1.0), f"{source}: field 'prior_weight'", ConstraintError
            ),
        )
        if d.get("proportions") is not None:
            cs.proportions = Proportions.from_dict(d["proportions"], f"{source}: proportions")
        raw = d.get("constraints", [])
        if not isinstance(raw, list):
            raise ConstraintError(f"{source}: field 'constraints' must be a list")
        if len(raw) > limits.MAX_CONSTRAINTS:
            raise ConstraintError(
                f"{source}: field 'constraints': {len(raw)} constraints, more than the "
                f"{limits.MAX_CONSTRAINTS} a set may hold"
            )
        items = [constraint_from_dict(c, f"{source}: constraints[{i}]") for i, c in enumerate(raw)]
        for i, c in enumerate(items):
            try:
                c.validate(ch, cs.cameras)
            except ConstraintError as exc:
                raise ConstraintError(f"{source}: constraints[{i}]: {exc}") from None
        cs.extend(items)
        sk = d.get("sketches", [])
        if not isinstance(sk, list):
            raise ConstraintError(f"{source}: field 'sketches' must be a list")
        from core.errors import SketchError
        from core.solve.sketch import checked_records

        try:
            cs.sketches = checked_records(sk, cs)
        except SketchError as exc:
            raise ConstraintError(f"{source}: {exc}") from None
        return cs

    def save(self, path: str | os.PathLike) -> None:
        from core.util.fileio import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike, ch: Character) -> ConstraintSet:
        from core.util.fileio import read_json

        d = read_json(path, ConstraintError, "a constraint set")
        return cls.from_dict(d, ch, str(path))
