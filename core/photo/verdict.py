"""Say when Detect failed or is unsure, in words, with the next step: never a silent
crumpled pose.

:func:`verdict` reads what :func:`core.photo.find.find_person` found and, once solved,
how likely the pose is under the prior:

* **nobody found**: failed; place the figure with 4 clicks (head, pelvis, both feet);
* **the pose is unlike a person's** (its prior energy above :data:`UNLIKE`): unsure. On
  ``posetrace eval --effort``'s 142 detected people (seed 0) the 13 above it needed 9.5
  corrections on average, the others 1.8; 11 of 18 chibi-figurine renders are above it
  with ``posetrace solve``'s figure, 9 with the window's (a figurine's short limbs under
  a big head crumple an adult's figure). Next step: a proportions preset, or the 4
  clicks;
* **most points unsure** (fewer than :data:`MOST` of the 14 sure): unsure; check them
  (the next joint to check) or the 4 clicks;
* **its limbs cannot be one body** (:func:`core.photo.find.body_oddity`): unsure; two
  people merged? Pick the detected person, or check the limbs.

Otherwise the verdict is ok and says which person was taken and why.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Prior energy of the solved pose above which it is "unlike a person's" (see the doc).
UNLIKE = -30.0
#: Fewer sure points than this (of 14): "most points unsure".
MOST = 7

FOUR_CLICKS = "place the figure with 4 clicks: head, pelvis, both feet"


@dataclass(frozen=True)
class Verdict:
    """``level``: "ok", "unsure" or "failed"; ``text``: the status line; ``reasons``:
    short keys ("nobody", "unlike", "unsure_points", "odd")."""

    level: str
    text: str
    reasons: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.level == "ok"

    def to_dict(self) -> dict:
        return {"level": self.level, "text": self.text, "reasons": list(self.reasons)}


def verdict(found, prior_energy: float | None = None, width: int = 0, height: int = 0) -> Verdict:
    """The verdict on one detected photo (see the module doc). ``found``: a
    :class:`core.photo.find.Found`; ``prior_energy``: the solved pose's (None before a
    solve); ``width`` x ``height``: the photo (for the sure points inside it)."""
    from core.photo.find import body_oddity, sure_points

    if found is None or found.person is None:
        return Verdict("failed", f"Detect found nobody in this photo: {FOUR_CLICKS}", ("nobody",))
    p = found.person
    sure = sure_points(p, width or 10**9, height or 10**9)
    reasons, said = [], []
    if prior_energy is not None and prior_energy > UNLIKE:
        reasons.append("unlike")
        said.append(
            "the pose it gives is unlike a person's (a figurine, a drawing, two people?): "
            "choose the figure's proportions (a preset such as chibi or child) or " + FOUR_CLICKS
        )
    if sure < MOST:
        reasons.append("unsure_points")
        said.append(
            f"only {sure} of 14 joints are sure: check them (Next joint to check) or " + FOUR_CLICKS
        )
    if body_oddity(p) > _odd_limit():
        reasons.append("odd")
        said.append(
            "its limbs do not fit one body (two people merged?): Pick the detected person, "
            "or check the legs and arms"
        )
    if reasons:
        return Verdict("unsure", "Detect is unsure: " + "; ".join(said), tuple(reasons))
    return Verdict("ok", f"Detected {found.why}")


def _odd_limit() -> float:
    from core.photo.find import ODD

    return ODD
