"""``posetrace session review``: what is left to check on each detected photo of a session.

For every item with a detector's points (``posetrace session detect`` or the window's
Detect), from what the session holds (its constraint set and solved pose, no new
detection): the photo joints' check-me scores worst first (:mod:`core.photo.doubt`; the
alternatives are not stored, so their disagreement counts as none: on the validation
renders the top 3 held as many of the wrong joints without it), the ones above
:data:`core.photo.doubt.DOUBTFUL`, and whether the solved pose is unlike a person's
(:mod:`core.photo.verdict`).
"""

from __future__ import annotations

from core.photo.doubt import DOUBTFUL, check_scores
from core.photo.repair import has_detections
from core.photo.verdict import FOUR_CLICKS, MOST, UNLIKE


def review_item(session, i: int, solver) -> dict:
    """One item's review: ``{"item", "image", "status", "detected", "posed", "checks",
    "to_check", "verdict"}`` (``solver``: for the prior energy of the pose)."""
    import numpy as np

    it = session.items[i]
    out: dict = {"item": i, "image": it.image, "status": it.status}
    cset = session.constraint_set(i)
    out["detected"] = has_detections(cset)
    out["posed"] = it.pose is not None
    if not out["detected"]:
        out["verdict"] = {"level": "none", "text": "no detected points (posetrace session detect)"}
        return out
    if it.pose is None:
        out["verdict"] = {"level": "none", "text": "not solved yet (posetrace session solve)"}
        return out
    x = np.asarray(it.pose, dtype=float)
    checks = check_scores(session.figure(i), cset, x)
    out["checks"] = [c.to_dict() for c in checks]
    out["to_check"] = [c.joint for c in checks if c.score > DOUBTFUL]
    reasons = []
    energy = float(solver.prior_energy(x))
    if energy > UNLIKE:
        reasons.append(
            f"the pose is unlike a person's (prior energy {energy:.1f}): its proportions "
            f"(a preset) or {FOUR_CLICKS}"
        )
    sure = sum(c.confidence >= 0.5 for c in checks if c.joint != "neck")
    if sure < MOST:
        reasons.append(f"only {sure} of 14 joints are sure")
    out["verdict"] = (
        {"level": "unsure", "text": "Detect is unsure: " + "; ".join(reasons)}
        if reasons
        else {"level": "ok", "text": f"{len(out['to_check'])} joints to check"}
    )
    return out


def review(session, solver, items: list[int] | None = None) -> list[dict]:
    return [review_item(session, i, solver) for i in (items or range(len(session)))]
