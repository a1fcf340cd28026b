"""The solve of a detected photo repairs the detector's points instead of adding to them.

A detector's points are a constraint set like any other. What makes the solve repair
(measured on ``posetrace eval --effort``'s targets, paired, docs/detect.md):

* **Unsure points take part, weakly** (:func:`core.photo.detect.to_constraints`,
  ``unsure="weak"``: sigma from the confidence, a point of confidence c weighing c**2):
  0.34 fewer corrections per render (95% interval 0.19-0.51) and 0.8 cm less 3D error
  than dropping them, 0.13 fewer on the real photos; weighing them c**4 helped half as
  much, a Cauchy loss on them did not help. The prior fills what they leave open.
* **The depth term** (BlazePose's 3D limb directions) stays at sigma 0.05: 0.025 and
  0.1 were within 0.1 correction of it; without it 0.16 more corrections per render.
* **Left and right** (:func:`solve_detected` with ``try_swap``): the set solved again
  with the detector's left and right points exchanged (:func:`swapped`: the 2D points
  and the depth term's directions), the lower energy kept, a close call said
  (:attr:`Repair.close`). Measured: 4 of 142 people swapped, 0.14 more corrections per
  render (one close call, 0.5 apart in energy, swapped a right pose) at twice the solve
  time, and no better check-me scores with the other assignment as an alternative; so
  it is off by default (``posetrace solve --try-swap``).

Only the Solver's public API is used; the user's own clicks are never swapped.
"""

from __future__ import annotations

from dataclasses import dataclass

from core.photo.detect import DEPTH_SOURCE, SOURCE
from core.solve.constraints import ConstraintSet, Direction3D, Point2D

#: Energies within this of each other: the left/right assignment is a close call.
CLOSE = 5.0


def mirror_name(name: str) -> str:
    """``left_x`` <-> ``right_x`` (other names unchanged)."""
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def _depth_id(a: str, b: str) -> str:
    return f"det-depth-{a}-{b}"


def _depth_ends(cid: str) -> tuple[str, str] | None:
    body = cid.removeprefix("det-depth-")
    for side in ("left_", "right_"):
        k = body.find("-" + side)
        if k > 0:
            return body[:k], body[k + 1 :]
    return None


def has_detections(cset: ConstraintSet) -> bool:
    """Whether the set holds a detector's 2D points (what :func:`solve_detected` repairs)."""
    return any(c.kind == "point2d" and c.source == SOURCE for c in cset)


def swapped(cset: ConstraintSet) -> ConstraintSet:
    """A copy of the set with the detector's left and right exchanged: each ``det-left_X``
    point gets ``det-right_X``'s target, sigma and on/off state and the other way round;
    each depth direction the one of its mirrored bone (a bone across the body, e.g.
    shoulder to shoulder, turns round)."""
    out = cset.copy()
    det = {c.id: c for c in cset if c.source in (SOURCE, DEPTH_SOURCE)}
    for cid, c in det.items():
        if isinstance(c, Point2D) and cid.startswith("det-"):
            other = det.get("det-" + mirror_name(cid.removeprefix("det-")))
            if other is not None and other is not c:
                out.update(
                    cid, target=tuple(other.target), sigma=other.sigma, enabled=other.enabled
                )
        elif isinstance(c, Direction3D):
            ends = _depth_ends(cid)
            if ends is None:
                continue
            a, b = mirror_name(ends[0]), mirror_name(ends[1])
            if _depth_id(a, b) in det:
                src, sign = det[_depth_id(a, b)], 1.0
            elif _depth_id(b, a) in det:
                src, sign = det[_depth_id(b, a)], -1.0
            else:
                continue
            out.update(
                cid,
                direction=tuple(sign * float(v) for v in src.direction),
                sigma=src.sigma,
                enabled=src.enabled,
            )
    return out


@dataclass
class Repair:
    """The solve of a detected set: ``result`` (of the assignment kept), whether that is
    the detector's left and right exchanged, whether the other was close in energy,
    both lowest energies, and the other assignment's solve."""

    result: object
    swapped: bool
    close: bool
    energy: float
    other_energy: float
    other: object | None
    cset: ConstraintSet  # the set the result solves (swapped or not)


def solve_detected(
    solver,
    cset: ConstraintSet,
    hypotheses: int = 3,
    try_swap: bool = False,
    **solve_kw,
) -> Repair:
    """Solve a set of detected points, trying the left/right swap (see the module doc)."""
    res = solver.solve(cset, hypotheses=hypotheses, **solve_kw)
    if not (try_swap and has_detections(cset)):
        return Repair(res, False, False, res.minimum_energy, float("inf"), None, cset)
    other_set = swapped(cset)
    other = solver.solve(other_set, hypotheses=hypotheses, **solve_kw)
    e0, e1 = res.minimum_energy, other.minimum_energy
    close = abs(e0 - e1) < CLOSE
    if e1 < e0:
        return Repair(other, True, close, e1, e0, res, other_set)
    return Repair(res, False, close, e0, e1, other, cset)


def detected_set(ch, person, camera, **to_constraints_kw) -> ConstraintSet:
    """A person's points on a photo's camera as ``posetrace detect`` writes them, with
    the figure ``posetrace solve`` gives a set of photo points without proportions (the
    adult's, fitted with the pose)."""
    from core.body.proportions import Proportions
    from core.photo.detect import to_constraints

    cset = ConstraintSet(ch, cameras={"photo": camera})
    cset.extend(to_constraints(ch, person, "photo", **to_constraints_kw))
    cset.set_proportions(Proportions.from_preset("adult", fit=True))
    return cset


def pose_photo(det, solver, rgb, camera, person="auto", hypotheses: int = 3, try_swap: bool = True):
    """Detect and solve one photo (``camera``: its default camera) as ``posetrace
    detect`` + ``posetrace solve`` do: (what :func:`core.photo.find.find_person` found,
    the :class:`Repair` or None when nobody was found)."""
    from core.photo.find import find_person

    found = find_person(det, rgb, person)
    if found.person is None:
        return found, None
    cset = detected_set(solver.ch, found.person, camera)
    return found, solve_detected(solver, cset, hypotheses, try_swap)
