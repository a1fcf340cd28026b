"""Body proportions: per-segment length scales of the character, presets, their prior.

A photo of a child, a heroic statue or a big-headed figurine has proportions the
averaged adult CMU character cannot reach. Proportions are length scales of body
*segments* (groups of CMU bones, :data:`SEGMENTS`), relative to the standard
character (``resources/character.json``), left and right tied by default, times an
overall ``height``. Bone ``b`` is scaled by ``height * s[segment(b)]``: its rest
vector and its children's offsets (which start at its end) are multiplied, joint
names, coordinates, frames and limits stay, so forward kinematics, Jacobians,
drawing and BVH export work unchanged on :func:`scaled_character`.

Presets (:data:`PRESETS`) are documented scale sets (adult, child, heroic, chibi
figurine). The proportion prior is a Gaussian on log-scales around the preset: the
spread of each segment is the spread of human adults measured from the CMU subjects'
ASF files (:func:`measure_spread`, shipped in ``resources/proportions.json``, rebuilt
by ``posetrace data proportions``), plus, for a stylised preset, its own variety
(added in quadrature: a child, a hero or a figurine varies more than an adult does).
Segment spreads are of the *shape* (each subject's segment length over its overall
size), the height spread is of the overall size. Every scale is kept inside
:data:`SCALE_RANGE` (the fit cannot run away).

The pose prior stays on joint angles: a figurine's pose is judged as a human pose.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.body.skeleton import Character
from core.errors import ConstraintError, DatasetError

HEIGHT = "height"

#: Segment -> side -> CMU bones. A sided segment has a left and a right half, tied
#: by default (one scale for both).
SEGMENTS: dict[str, dict[str, tuple[str, ...]]] = {
    "head": {"": ("head",)},
    "neck": {"": ("lowerneck", "upperneck")},
    "torso": {"": ("lowerback", "upperback", "thorax")},
    "pelvis": {"left": ("lhipjoint",), "right": ("rhipjoint",)},
    "shoulders": {"left": ("lclavicle",), "right": ("rclavicle",)},
    "upper_arm": {"left": ("lhumerus",), "right": ("rhumerus",)},
    "forearm": {"left": ("lradius", "lwrist"), "right": ("rradius", "rwrist")},
    "hand": {"left": ("lhand", "lfingers", "lthumb"), "right": ("rhand", "rfingers", "rthumb")},
    "thigh": {"left": ("lfemur",), "right": ("rfemur",)},
    "shin": {"left": ("ltibia",), "right": ("rtibia",)},
    "foot": {"left": ("lfoot", "ltoes"), "right": ("rfoot", "rtoes")},
}

#: What each segment is, for the docs and the window.
SEGMENT_HELP: dict[str, str] = {
    "head": "head size (skull base to crown)",
    "neck": "neck (chest top to skull base)",
    "torso": "torso (pelvis to chest top: lower back, upper back, thorax)",
    "pelvis": "pelvis width (hip joints)",
    "shoulders": "shoulder width (clavicles)",
    "upper_arm": "upper arm (shoulder to elbow)",
    "forearm": "forearm (elbow to wrist)",
    "hand": "hand",
    "thigh": "thigh (hip to knee)",
    "shin": "shin (knee to ankle)",
    "foot": "foot (ankle to toe tip)",
}


def _key(segment: str, side: str) -> str:
    return f"{side}_{segment}" if side else segment


#: Every scale a :class:`Proportions` holds: the height, then one per segment half.
KEYS: tuple[str, ...] = (HEIGHT,) + tuple(
    _key(s, side) for s, sides in SEGMENTS.items() for side in sides
)

#: Scale key of each CMU bone.
BONE_KEY: dict[str, str] = {
    b: _key(s, side)
    for s, sides in SEGMENTS.items()
    for side, bones in sides.items()
    for b in bones
}

#: Segment of each scale key (the height is its own).
KEY_SEGMENT: dict[str, str] = {HEIGHT: HEIGHT} | {
    _key(s, side): s for s, sides in SEGMENTS.items() for side in sides
}

#: Every scale (height and segments, relative to the standard adult) stays in this
#: box: a fit cannot run away, a typo (0.001, 1000) is refused.
SCALE_RANGE: tuple[float, float] = (0.2, 4.0)

#: Heads tall of the standard adult in the figure-drawing canon; a figure's count is
#: this times (its standing height / the adult's) / (its head scale / the adult's).
ADULT_HEADS = 7.5


@dataclass(frozen=True)
class Preset:
    """A documented set of segment scales (relative to the standard adult)."""

    name: str
    description: str
    segments: Mapping[str, float]
    #: log-scale standard deviation added (in quadrature) to the measured adult spread
    #: of every segment and the height: how much figures of this kind vary beyond people
    variety: float
    #: Fit proportions by default
    fit: bool

    def scale(self, segment: str) -> float:
        return float(self.segments.get(segment, 1.0))


def _preset(name, description, variety, fit, **segments) -> Preset:
    unknown = set(segments) - set(SEGMENTS)
    assert not unknown, unknown
    return Preset(name, description, dict(segments), variety, fit)


#: The presets a user picks per photo. Scales were chosen to give the heads-tall
#: count of each (``heads_tall``: adult 7.5 by definition, child 6.0, heroic 8.0,
#: chibi 2.5) with the proportions of each kind of figure: a child's short legs and
#: narrow shoulders, a hero's broad shoulders and long legs, a figurine's big head,
#: short neck and stubby limbs.
PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        _preset("adult", "the standard adult (the CMU subjects' average)", 0.0, False),
        _preset(
            "child",
            "a child of about six, 6 heads tall",
            0.06,
            True,
            head=0.885,
            neck=0.66,
            torso=0.76,
            pelvis=0.66,
            shoulders=0.64,
            upper_arm=0.68,
            forearm=0.66,
            hand=0.66,
            thigh=0.68,
            shin=0.68,
            foot=0.68,
        ),
        _preset(
            "heroic",
            "a heroic figure (comics, statues), 8 heads tall, broad shoulders",
            0.06,
            True,
            head=0.96,
            neck=1.0,
            torso=1.02,
            pelvis=0.98,
            shoulders=1.22,
            upper_arm=1.04,
            forearm=1.04,
            hand=1.0,
            thigh=1.06,
            shin=1.06,
            foot=1.02,
        ),
        _preset(
            "chibi",
            "a stylised figurine (chibi), 2.5 heads tall: big head, short neck and limbs",
            0.15,
            True,
            head=1.6,
            neck=0.4,
            torso=0.55,
            pelvis=0.75,
            shoulders=0.6,
            upper_arm=0.45,
            forearm=0.45,
            hand=0.8,
            thigh=0.4,
            shin=0.4,
            foot=0.7,
        ),
    )
}


def _fail(where: str, msg: str) -> ConstraintError:
    return ConstraintError(f"{where}: {msg}")


def _scale_value(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise _fail(where, f"expected a number, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise _fail(where, f"must be finite, got {v!r}")
    if f <= 0:
        raise _fail(where, f"must be > 0, got {v!r}")
    lo, hi = SCALE_RANGE
    if not lo <= f <= hi:
        raise _fail(where, f"{f:g} is outside the allowed range [{lo:g}, {hi:g}]")
    return f


def expand_scales(scales: Mapping[str, Any], where: str = "scales") -> dict[str, float]:
    """Scale keys from what a user writes: ``height``, a segment (``thigh``: both
    sides) or one half (``left_thigh``); every value checked."""
    if not isinstance(scales, Mapping):
        raise _fail(where, f"expected an object of scales, got {type(scales).__name__}")
    out: dict[str, float] = {}
    # segments first, halves after: {"thigh": 1, "left_thigh": 1.1} means what it says
    order = sorted(scales, key=lambda k: str(k) not in SEGMENTS and str(k) != HEIGHT)
    for name in order:
        v = _scale_value(scales[name], f"{where}.{name}")
        if name == HEIGHT or name in KEYS:
            out[str(name)] = v
        elif name in SEGMENTS:
            for side in SEGMENTS[name]:
                out[_key(name, side)] = v
        else:
            raise _fail(
                f"{where}.{name}",
                f"unknown segment (known: {', '.join((HEIGHT, *SEGMENTS))}, or left_/right_ "
                "+ a sided segment)",
            )
    return out


@dataclass(frozen=True)
class Proportions:
    """One figure's proportions: a preset, its scales (every key of :data:`KEYS`),
    whether to fit them with the pose, and whether left and right stay tied."""

    preset: str = "adult"
    scales: Mapping[str, float] = field(default_factory=dict)
    fit: bool = False
    tie_sides: bool = True

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise _fail(
                "proportions.preset",
                f"unknown preset {self.preset!r} (known: {', '.join(PRESETS)})",
            )
        full = preset_scales(self.preset)
        full.update(expand_scales(self.scales, "proportions.scales"))
        object.__setattr__(self, "scales", full)
        if not isinstance(self.fit, bool):
            raise _fail("proportions.fit", f"expected true or false, got {self.fit!r}")
        if not isinstance(self.tie_sides, bool):
            raise _fail("proportions.tie_sides", f"expected true or false, got {self.tie_sides!r}")
        # computed once: the solver asks for it at every drag step (it was 6% of one)
        key = tuple(round(float(full[k]), 12) for k in KEYS)
        object.__setattr__(self, "_key", key)

    # --- construction -----------------------------------------------------------------
    @classmethod
    def from_preset(
        cls, name: str = "adult", fit: bool | None = None, **scales: float
    ) -> Proportions:
        """A preset's proportions, its default Fit proportions unless ``fit`` is given."""
        if name not in PRESETS:
            raise _fail(
                "proportions.preset", f"unknown preset {name!r} (known: {', '.join(PRESETS)})"
            )
        return cls(name, scales, PRESETS[name].fit if fit is None else fit)

    def with_scales(self, scales: Mapping[str, float]) -> Proportions:
        new = expand_scales(scales, "proportions.scales")
        return Proportions(self.preset, {**self.scales, **new}, self.fit, self.tie_sides)

    def with_fit(self, fit: bool) -> Proportions:
        return Proportions(self.preset, self.scales, bool(fit), self.tie_sides)

    @classmethod
    def from_dict(cls, d: Any, where: str = "proportions") -> Proportions:
        if not isinstance(d, Mapping):
            raise _fail(where, f"expected an object, got {type(d).__name__}")
        unknown = set(d) - {"preset", "fit", "scales", "tie_sides"}
        if unknown:
            raise _fail(where, f"unknown field(s) {', '.join(sorted(map(str, unknown)))}")
        preset = d.get("preset", "adult")
        if not isinstance(preset, str) or preset not in PRESETS:
            raise _fail(
                f"{where}.preset", f"unknown preset {preset!r} (known: {', '.join(PRESETS)})"
            )
        fit = d.get("fit", PRESETS[preset].fit)
        if not isinstance(fit, bool):
            raise _fail(f"{where}.fit", f"expected true or false, got {fit!r}")
        tie = d.get("tie_sides", True)
        if not isinstance(tie, bool):
            raise _fail(f"{where}.tie_sides", f"expected true or false, got {tie!r}")
        scales = expand_scales(d.get("scales", {}), f"{where}.scales")
        return cls(preset, scales, fit, tie)

    def to_dict(self) -> dict:
        """``{"preset", "fit", "scales"}``: the scales that differ from the preset (exact
        floats: a file gives back the same figure), a sided segment under its own name
        when both halves agree."""
        base = preset_scales(self.preset)
        out: dict[str, float] = {}
        for seg, sides in SEGMENTS.items():
            keys = [_key(seg, s) for s in sides]
            vals = [self.scales[k] for k in keys]
            if all(v == base[k] for v, k in zip(vals, keys, strict=True)):
                continue
            if len(keys) == 1 or vals[0] == vals[1]:
                out[seg] = float(vals[0])
            else:
                out.update({k: float(v) for k, v in zip(keys, vals, strict=True)})
        if self.scales[HEIGHT] != base[HEIGHT]:
            out = {HEIGHT: float(self.scales[HEIGHT]), **out}
        d: dict[str, Any] = {"preset": self.preset, "fit": self.fit, "scales": out}
        if not self.tie_sides:
            d["tie_sides"] = False
        return d

    # --- queries ----------------------------------------------------------------------
    def segment(self, name: str) -> float:
        """A segment's scale (geometric mean of its halves) or the height."""
        if name == HEIGHT:
            return float(self.scales[HEIGHT])
        keys = [_key(name, s) for s in SEGMENTS[name]]
        return float(np.exp(np.mean([np.log(self.scales[k]) for k in keys])))

    @property
    def is_standard(self) -> bool:
        """All scales 1: the standard character itself."""
        return all(abs(v - 1.0) < 1e-12 for v in self.scales.values())

    def key(self) -> tuple[float, ...]:
        """The scales as a tuple (what the geometry depends on)."""
        return self._key

    def bone_multipliers(self, ch: Character) -> np.ndarray:
        """(J,) length multiplier of each bone of ``ch`` (the standard character's
        layout): height times its segment's scale."""
        h = float(self.scales[HEIGHT])
        return np.array(
            [h * float(self.scales.get(BONE_KEY.get(j.name, ""), 1.0)) for j in ch.joints]
        )

    def heads_tall(self, ch: Character | None = None) -> float:
        """Heads tall as the figure-drawing canon counts them (adult: 7.5)."""
        std = standard_character() if ch is None else standard_of(ch)
        return (
            ADULT_HEADS
            * (standing_height(std, self) / standing_height(std, Proportions()))
            / (self.scales[HEIGHT] * self.segment("head"))
        )


def preset_scales(name: str) -> dict[str, float]:
    """Every scale key of a preset."""
    p = PRESETS[name]
    return {k: (1.0 if k == HEIGHT else p.scale(KEY_SEGMENT[k])) for k in KEYS}


def standing_height(ch: Character, p: Proportions | None = None) -> float:
    """Soles to crown of the figure standing straight (metres): the hip joints' drop,
    thigh, shin, the ankle's height, torso, neck and head, end to end. ``ch``'s own
    proportions unless ``p`` is given (``ch``'s standard character scaled by ``p``)."""
    std = standard_of(ch)
    m = (proportions_of(ch) if p is None else p).bone_multipliers(std)

    def length(b: str, vertical: bool = False) -> float:
        j = std.joint_index(b)
        v = std.joints[j].bone
        return float(m[j] * (abs(v[1]) if vertical else np.linalg.norm(v)))

    legs = 0.5 * sum(
        length(f"{s}hipjoint", True)
        + length(f"{s}femur")
        + length(f"{s}tibia")
        + length(f"{s}foot", True)
        for s in "lr"
    )
    spine = sum(
        length(b) for b in ("lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head")
    )
    return legs + spine


# --- scaled characters ------------------------------------------------------------------

_CACHE: list[tuple[Character, tuple, Character]] = []


def standard_character() -> Character:
    from core.body.skeleton import default_character

    return default_character()


def standard_of(ch: Character) -> Character:
    """The unscaled character a scaled one was made from (``ch`` itself if unscaled)."""
    return ch.standard or ch


def proportions_of(ch: Character) -> Proportions:
    """The proportions ``ch`` was scaled by (the standard adult for an unscaled one):
    its scales; preset and flags are those it was first made with (a character is its
    geometry, shared by every proportions of the same scales)."""
    return ch.proportions or _standard()


@functools.cache
def _standard() -> Proportions:
    return Proportions()


def scaled_character(ch: Character, p: Proportions | None) -> Character:
    """The character with proportions ``p``: same joints, names, coordinates, frames,
    zero rotations and limits; bones and offsets scaled (bone ``b`` by its multiplier,
    a joint's offset by its parent's). ``ch`` may itself be scaled: its standard
    character is the base. Cached (the same proportions give the same object, so the
    kinematic model compiled on it is reused)."""
    base = standard_of(ch)
    if p is None or p.is_standard:
        return base
    key = p.key()
    for b, k, out in _CACHE:
        if b is base and k == key:  # the same geometry (whatever the preset's name or flags)
            return out
    out = _build(base, p)
    _CACHE.append((base, key, out))
    del _CACHE[:-16]
    return out


def _build(base: Character, p: Proportions) -> Character:
    from dataclasses import replace

    m = p.bone_multipliers(base)
    joints = [
        replace(
            jt,
            offset=jt.offset * (m[jt.parent] if jt.parent >= 0 else 1.0),
            bone=jt.bone * m[j],
        )
        for j, jt in enumerate(base.joints)
    ]
    prov = dict(base.provenance)
    prov["proportions"] = p.to_dict()
    return Character(
        joints, base.lower.copy(), base.upper.copy(), prov, standard=base, proportions=p
    )


# --- the proportion prior ------------------------------------------------------------------

SPREAD_FORMAT = "posetrace-proportion-spread"
SPREAD_VERSION = 1
SPREAD_FILE = "proportions.json"

_SPREAD: dict[str, float] | None = None


def adult_spread() -> dict[str, float]:
    """Standard deviation of the log-scale of every segment and of the height among
    human adults (``resources/proportions.json``, measured by :func:`measure_spread`)."""
    global _SPREAD
    if _SPREAD is None:
        from core.resources import resource_path

        _SPREAD = read_spread(resource_path(SPREAD_FILE))
    return dict(_SPREAD)


def read_spread(path: str | os.PathLike) -> dict[str, float]:
    from core.util.fileio import check_format, read_json

    d = read_json(path, DatasetError, "a proportion spread file")
    check_format(
        d, DatasetError, str(path), format=SPREAD_FORMAT, versions=SPREAD_VERSION,
        kind="a proportion spread file",
    )  # fmt: skip
    sd = d.get("log_sd")
    if not isinstance(sd, dict):
        raise DatasetError(f"{path}: field 'log_sd' must be an object")
    out = {}
    for name in (HEIGHT, *SEGMENTS):
        v = sd.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < 1):
            raise DatasetError(f"{path}: log_sd.{name}: expected a number in (0, 1), got {v!r}")
        out[name] = float(v)
    return out


def _asf_length(asf, bone: str) -> float:
    return float(asf.bones[bone].length * asf.metres_per_unit)


def _asf_standing_height(asf) -> float:
    def L(b, vertical=False):
        v = asf.bones[b].direction * _asf_length(asf, b)
        return float(abs(v[1]) if vertical else np.linalg.norm(v))

    legs = 0.5 * sum(
        L(f"{s}hipjoint", True) + L(f"{s}femur") + L(f"{s}tibia") + L(f"{s}foot", True)
        for s in "lr"
    )
    return legs + sum(
        L(b) for b in ("lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head")
    )


def measure_spread(asfs: Sequence, names: Sequence[str] | None = None) -> dict:
    """The spread of proportions among the subjects of ASF skeletons.

    Per subject: its size ``h`` (standing height over the subjects' mean) and, per
    segment, its length (both halves) over the mean length, divided by ``h`` (the
    shape). The spread is the sample standard deviation of the logs over subjects.
    """
    if len(asfs) < 3:
        raise DatasetError(f"need at least 3 ASF skeletons to measure a spread, got {len(asfs)}")
    H = np.array([_asf_standing_height(a) for a in asfs])
    seg_len = {
        s: np.array(
            [sum(_asf_length(a, b) for bones in sides.values() for b in bones) for a in asfs]
        )
        for s, sides in SEGMENTS.items()
    }
    log_h = np.log(H / H.mean())
    sd = {HEIGHT: float(np.std(log_h, ddof=1))}
    per_subject: dict[str, dict[str, float]] = {}
    for s, L in seg_len.items():
        shape = np.log(L / L.mean()) - log_h
        sd[s] = float(np.std(shape, ddof=1))
    labels = list(names) if names is not None else [a.name for a in asfs]
    for i, n in enumerate(labels):
        per_subject[str(n)] = {HEIGHT: round(float(np.exp(log_h[i])), 4)} | {
            s: round(float(np.exp(np.log(L[i] / L.mean()) - log_h[i])), 4)
            for s, L in seg_len.items()
        }
    return {
        "format": SPREAD_FORMAT,
        "version": SPREAD_VERSION,
        "log_sd": {k: round(v, 5) for k, v in sd.items()},
        "subjects": labels,
        "mean_standing_height_m": round(float(H.mean()), 4),
        "per_subject": per_subject,
        "how": "sample standard deviation over subjects of log(segment length / mean) - "
        "log(standing height / mean); height: of log(standing height / mean)",
    }


@dataclass
class ProportionPrior:
    """The Gaussian on log-scales of the fit's variables (one per group of scale keys)."""

    groups: list[tuple[str, ...]]  # scale keys moved together by each variable
    names: list[str]  # a name per variable (a segment, a half, or the height)
    mean: np.ndarray  # (G,) log-scale of the preset
    sd: np.ndarray  # (G,)

    def energy(self, z: np.ndarray) -> float:
        """-log p up to a constant: 0.5 sum ((z - mean) / sd)^2."""
        d = (np.asarray(z) - self.mean) / self.sd
        return 0.5 * float(d @ d)


def proportion_prior(p: Proportions) -> ProportionPrior:
    """Variables and prior of a fit of ``p``: the height and one per segment (tied
    sides) or per half (``tie_sides`` false). Shared: read it, do not change it."""
    return _proportion_prior(p.preset, p.tie_sides)


@functools.lru_cache(maxsize=32)
def _proportion_prior(preset_name: str, tie_sides: bool) -> ProportionPrior:
    preset = PRESETS[preset_name]
    spread = adult_spread()
    groups: list[tuple[str, ...]] = [(HEIGHT,)]
    names = [HEIGHT]
    for seg, sides in SEGMENTS.items():
        keys = tuple(_key(seg, s) for s in sides)
        if tie_sides or len(keys) == 1:
            groups.append(keys)
            names.append(seg)
        else:
            groups += [(k,) for k in keys]
            names += list(keys)
    mean = np.array(
        [
            math.log(1.0 if n == HEIGHT else preset.scale(KEY_SEGMENT[g[0]]))
            for n, g in zip(names, groups, strict=True)
        ]
    )
    sd = np.array([math.hypot(spread[KEY_SEGMENT[g[0]]], preset.variety) for g in groups])
    return ProportionPrior(groups, names, mean, sd)


def prior_energy(p: Proportions) -> float:
    """The proportion prior's energy of ``p``'s scales under its own preset's prior."""
    cached = p.__dict__.get("_prior_energy")  # once per proportions: every drag step asks
    if cached is None:
        pr = proportion_prior(p)
        cached = pr.energy(_group_logs(p, pr))
        object.__setattr__(p, "_prior_energy", cached)
    return cached


def _group_logs(p: Proportions, pr: ProportionPrior) -> np.ndarray:
    return np.array([np.mean([math.log(p.scales[k]) for k in g]) for g in pr.groups])


@dataclass
class ScaleFit:
    """The fit's block of variables z (log-scales of :class:`ProportionPrior`'s groups)
    for a character ``ch`` (scaled or not): bone ``b``'s log multiplier (relative to
    the standard) is ``A[b] @ z + r[b]``; ``r`` keeps the ratio of two halves that
    start unequal but are fitted tied."""

    proportions: Proportions  # where the fit starts (``ch``'s)
    prior: ProportionPrior
    A: np.ndarray  # (J, G)
    r: np.ndarray  # (J,)
    z0: np.ndarray  # (G,)
    lower: np.ndarray  # (G,) bounds on z keeping every scale inside SCALE_RANGE
    upper: np.ndarray
    key_offset: dict[str, float]  # log scale of a key minus its group's variable
    log_m_ch: np.ndarray  # (J,) log multipliers of ``ch``

    @property
    def n(self) -> int:
        return len(self.z0)

    def bone_scale(self, z: np.ndarray) -> np.ndarray:
        """(J,) multipliers relative to ``ch`` (1 at z0)."""
        return np.exp(self.A @ z + self.r - self.log_m_ch)

    def residuals(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows whose squares sum to the prior energy, and their (diagonal) Jacobian."""
        w = 1.0 / (self.prior.sd * math.sqrt(2.0))
        return (z - self.prior.mean) * w, np.diag(w)

    def proportions_at(self, z: np.ndarray) -> Proportions:
        scales = {}
        for gi, g in enumerate(self.prior.groups):
            for k in g:
                scales[k] = float(np.exp(z[gi] + self.key_offset[k]))
        p = self.proportions
        return Proportions(p.preset, scales, p.fit, p.tie_sides)


def scale_fit(ch: Character, p: Proportions | None = None) -> ScaleFit:
    """The fit block of ``ch`` (its own proportions unless ``p`` gives the preset and
    flags; ``p``'s scales are then the start)."""
    p = proportions_of(ch) if p is None else p
    pr = proportion_prior(p)
    std = standard_of(ch)
    z0 = _group_logs(p, pr)
    key_offset = {}
    lo_log, hi_log = math.log(SCALE_RANGE[0]), math.log(SCALE_RANGE[1])
    lower, upper = np.empty(len(z0)), np.empty(len(z0))
    for gi, g in enumerate(pr.groups):
        offs = [math.log(p.scales[k]) - z0[gi] for k in g]
        key_offset.update(dict(zip(g, offs, strict=True)))
        lower[gi] = lo_log - min(offs)
        upper[gi] = hi_log - max(offs)
    group_of = {k: gi for gi, g in enumerate(pr.groups) for k in g}
    J, G = std.n_joints, len(z0)
    A = np.zeros((J, G))
    r = np.zeros(J)
    h = group_of[HEIGHT]
    for j, jt in enumerate(std.joints):
        A[j, h] = 1.0
        k = BONE_KEY.get(jt.name)
        if k is not None:
            A[j, group_of[k]] = 1.0
            r[j] = key_offset[k]
    log_m_ch = np.log(proportions_of(ch).bone_multipliers(std))
    return ScaleFit(p, pr, A, r, np.clip(z0, lower, upper), lower, upper, key_offset, log_m_ch)


def scale_errors(
    fitted: Proportions, truth: Proportions, segments: Sequence[str] | None = None
) -> dict[str, float]:
    """Per segment, |fitted / truth - 1| in percent, up to the overall size (a single
    photo cannot tell a figure's size from its distance): both sets are compared as
    bone multipliers (height x segment), after the common factor that best matches
    them (the geometric mean of the ratios over ``segments``)."""
    segs = list(SEGMENTS if segments is None else segments)
    ratio = {
        s: (fitted.scales[HEIGHT] * fitted.segment(s)) / (truth.scales[HEIGHT] * truth.segment(s))
        for s in segs
    }
    c = float(np.exp(np.mean([np.log(v) for v in ratio.values()])))
    return {s: round(100.0 * abs(v / c - 1.0), 3) for s, v in ratio.items()}


def sample_proportions(p: Proportions, rng: np.random.Generator) -> Proportions:
    """A figure drawn from ``p``'s prior (for rendered truth): every variable around
    the preset with the prior's spread, clipped to the allowed range."""
    pr = proportion_prior(p)
    z = rng.normal(pr.mean, pr.sd)
    lo, hi = math.log(SCALE_RANGE[0]), math.log(SCALE_RANGE[1])
    scales = {k: float(np.exp(np.clip(z[gi], lo, hi))) for gi, g in enumerate(pr.groups) for k in g}
    return Proportions(p.preset, scales, p.fit, p.tie_sides)


def write_spread(path: str | os.PathLike, spread: dict) -> None:
    from core.util.fileio import atomic_write_text

    atomic_write_text(path, json.dumps(spread, indent=1) + "\n")


def presets_table(ch: Character | None = None) -> list[dict]:
    """Each preset's scales, heads tall and standing height (for the docs)."""
    std = standard_character() if ch is None else standard_of(ch)
    rows = []
    for name, pre in PRESETS.items():
        p = Proportions.from_preset(name)
        rows.append(
            {
                "preset": name,
                "heads_tall": round(p.heads_tall(std), 2),
                "standing_height_m": round(standing_height(std, p), 3),
                "fit_by_default": pre.fit,
                "variety_log_sd": pre.variety,
                **{s: pre.scale(s) for s in SEGMENTS},
            }
        )
    return rows
