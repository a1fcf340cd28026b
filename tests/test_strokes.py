"""Stroke geometry: Hough segments, limb strokes (joint + bone directions), spine points.

Synthetic limb strokes imitate a mouse or pen drawing a 2-bone polyline: a rounded
corner at the joint, overshoot and small hooks at the ends, low-frequency hand wobble
plus sensor jitter of a few pixels, 30..3000 unevenly spaced samples, drawn in either
direction.  The error distribution over 200 seeded cases is printed (``pytest -s``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import SketchError
from core.solve.strokes import (
    Segment,
    arc_length,
    cumulative_arc_length,
    detect_segments,
    limb_from_stroke,
    orient_stroke,
    resample_polyline,
    spine_points,
)

N_CASES = 200


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _dense_path(nodes: list[np.ndarray], step: float = 0.5) -> np.ndarray:
    out = [nodes[0]]
    for a, b in zip(nodes[:-1], nodes[1:], strict=True):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / step)))
        t = np.linspace(0, 1, n + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.vstack([np.atleast_2d(o) for o in out])


def synth_limb_stroke(
    rng: np.random.Generator, bend_deg: tuple[float, float] = (25, 150), corner_px: float = 12.0
):
    """(stroke, truth): a noisy hand-drawn stroke of a random 2-bone polyline.

    truth has root, joint, tip (2,), unit bone directions d1, d2 and the bend (deg).
    """
    l1, l2 = rng.uniform(50, 400, size=2)
    th = rng.uniform(0, 2 * math.pi)
    bend = math.radians(rng.uniform(*bend_deg)) * rng.choice([-1, 1])
    u1, u2 = _unit(th), _unit(th + bend)
    root = rng.uniform(200, 800, size=2)
    joint = root + l1 * u1
    tip = joint + l2 * u2

    # Rounded corner: quadratic Bezier over a tangent distance of up to corner_px.
    d = rng.uniform(0, min(corner_px, 0.15 * min(l1, l2)))
    t = np.linspace(0, 1, 25)[:, None]
    a, b = joint - d * u1, joint + d * u2
    corner = (1 - t) ** 2 * a + 2 * (1 - t) * t * joint + t**2 * b

    # Overshoot along the bones at both ends, sometimes a small hook.
    start = root - rng.uniform(0, 10) * u1
    end = tip + rng.uniform(0, 10) * u2
    nodes = [start, root, *corner, tip, end]
    if rng.random() < 0.5:
        hook = rng.uniform(3, 12) * _unit(
            th + math.pi + rng.uniform(0.5, 2.0) * rng.choice([-1, 1])
        )
        nodes = [start + hook, *nodes]
    if rng.random() < 0.5:
        ang = th + bend + rng.uniform(0.5, 2.0) * rng.choice([-1, 1])
        nodes = [*nodes, end + rng.uniform(3, 12) * _unit(ang)]
    path = _dense_path(nodes)
    s = cumulative_arc_length(path)
    L = s[-1]

    # Uneven sampling: lognormal gaps, 30..3000 samples, some repeated points.
    n = int(round(math.exp(rng.uniform(math.log(30), math.log(3000)))))
    gaps = rng.lognormal(0.0, 0.8, size=n - 1)
    q = np.concatenate([[0], np.cumsum(gaps)]) / gaps.sum() * L
    pts = np.column_stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])])

    # Hand wobble: smooth random offsets on knots every 20..60 px; plus sensor jitter.
    amp = rng.uniform(0.5, 3.0)
    knot = rng.uniform(20, 60)
    kq = np.arange(0, L + knot, knot)
    wob = rng.normal(0, amp, size=(len(kq), 2))
    pts += np.column_stack([np.interp(q, kq, wob[:, 0]), np.interp(q, kq, wob[:, 1])])
    pts += rng.normal(0, rng.uniform(0, 1.0), size=pts.shape)
    dup = rng.random(n) < 0.05
    pts = np.repeat(pts, np.where(dup, 2, 1), axis=0)
    q = np.repeat(q, np.where(dup, 2, 1))

    # Arc positions of the sampled path's landmarks, for an oracle fit per bone.
    s_at = lambda p: s[np.argmin(np.hypot(*(path - p).T))]  # noqa: E731
    s_root, s_a, s_b, s_tip = s_at(root), s_at(a), s_at(b), s_at(tip)
    label = np.full(len(q), -1)
    label[(q >= s_root) & (q <= s_a)] = 0
    label[(q >= s_b) & (q <= s_tip)] = 1
    truth = {"root": root, "joint": joint, "tip": tip, "d1": u1, "d2": u2, "bend": bend}
    if rng.random() < 0.5:
        pts, q, label = pts[::-1].copy(), q[::-1], label[::-1]
    truth["label"] = label
    truth["q"] = q
    return pts, truth


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(u @ v, -1, 1))))


def _oracle_line(pts: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TLS line through the samples, weighted by their arc-length spacing."""
    o = np.argsort(q)
    P, w = pts[o], np.gradient(q[o]) + 1e-9
    c = (w[:, None] * P).sum(axis=0) / w.sum()
    _, V = np.linalg.eigh((w[:, None] * (P - c)).T @ (P - c))
    return c, V[:, 1]


def limb_errors(n_cases: int = N_CASES, seed: int = 1234, **synth):
    """Per case: joint error (px), max bone direction error (deg), straight flag, method,
    and the same two errors for an oracle that knows which samples belong to which bone
    (a TLS line per bone, intersected): the noise floor of the synthetic strokes."""
    rng = np.random.default_rng(seed)
    joint_err, dir_err, straight, methods, oracle = [], [], [], [], []
    for _ in range(n_cases):
        pts, tr = synth_limb_stroke(rng, **synth)
        hint = tr["root"] + rng.normal(0, 5, size=2)
        res = limb_from_stroke(pts, root_hint=hint)
        straight.append(res.straight)
        methods.append(res.method)
        dir_err.append(
            max(_angle(res.directions[0], tr["d1"]), _angle(res.directions[1], tr["d2"]))
        )
        joint_err.append(
            np.inf if res.joint is None else float(np.hypot(*(res.joint - tr["joint"])))
        )
        lab, q = tr["label"], tr["q"]
        (c1, u1), (c2, u2) = (_oracle_line(pts[lab == i], q[lab == i]) for i in (0, 1))
        u1, u2 = u1 * np.sign(u1 @ tr["d1"]), u2 * np.sign(u2 @ tr["d2"])
        den = u1[0] * u2[1] - u1[1] * u2[0]
        d = c2 - c1
        j = c1 + (d[0] * u2[1] - d[1] * u2[0]) / den * u1
        oracle.append(
            (np.hypot(*(j - tr["joint"])), max(_angle(u1, tr["d1"]), _angle(u2, tr["d2"])))
        )
    return np.array(joint_err), np.array(dir_err), np.array(straight), methods, np.array(oracle)


# ---------------------------------------------------------------------- basics
def test_arc_length_and_resample_even():
    P = np.array([[0, 0], [3, 4], [3, 4], [3, 14]], float)
    assert arc_length(P) == pytest.approx(15.0)
    R = resample_polyline(P, n=4)
    np.testing.assert_allclose(R, [[0, 0], [3, 4], [3, 9], [3, 14]], atol=1e-12)
    R = resample_polyline(P, spacing=2.0)
    assert len(R) == 9  # ceil(15 / 2) + 1
    steps = np.hypot(*np.diff(R, axis=0).T)
    np.testing.assert_allclose(R[[0, -1]], P[[0, -1]])
    # even in arc length (chords shorter only where the path turns)
    assert np.all(steps <= 15 / 8 + 1e-9) and np.all(steps > 1.5)


def test_resample_needs_one_of_n_or_spacing():
    P = [[0, 0], [10, 0]]
    for kw in ({}, {"n": 3, "spacing": 1.0}, {"n": 1}, {"spacing": 0.0}, {"spacing": -1.0}):
        with pytest.raises(SketchError):
            resample_polyline(P, **kw)


def test_orient_stroke():
    P = np.array([[0, 0], [10, 0], [20, 5]], float)
    Q, rev = orient_stroke(P, (21, 4))
    assert rev and np.array_equal(Q, P[::-1])
    Q, rev = orient_stroke(P, (-1, 0))
    assert not rev and np.array_equal(Q, P)
    assert orient_stroke(P, None)[1] is False
    for bad in ((np.nan, 0), (1, 2, 3), "ab"):
        with pytest.raises(SketchError, match="root_hint"):
            orient_stroke(P, bad)


# ---------------------------------------------------------------------- bad strokes
BAD_STROKES = {
    "empty": np.zeros((0, 2)),
    "empty list": [],
    "single point": [[3.0, 4.0]],
    "all equal": [[3.0, 4.0]] * 50,
    "tiny scribble": np.random.default_rng(0).uniform(0, 2, size=(40, 2)),
    "nan": [[0, 0], [np.nan, 5], [10, 10]],
    "inf": [[0, 0], [np.inf, 5], [10, 10]],
    "3 columns": np.zeros((10, 3)),
    "1d": np.arange(10.0),
    "ragged": [[0, 0], [1, 2, 3]],
    "strings": [["a", "b"], ["c", "d"]],
}


@pytest.mark.parametrize("name", sorted(BAD_STROKES))
@pytest.mark.parametrize(
    "fn",
    [
        lambda p: limb_from_stroke(p),
        lambda p: detect_segments(p),
        lambda p: spine_points(p, [1, 1, 1]),
    ],
    ids=["limb", "segments", "spine"],
)
def test_bad_strokes_raise(fn, name):
    with pytest.raises(SketchError) as e:
        fn(BAD_STROKES[name])
    assert "stroke" in str(e.value)


def test_bad_parameters_raise():
    P = [[0, 0], [50, 0], [50, 50]]
    with pytest.raises(SketchError, match="n_bones"):
        limb_from_stroke(P, n_bones=3)
    for bl in ([], [1, 0, 1], [1, np.nan], "abc"):
        with pytest.raises(SketchError, match="bone_lengths"):
            spine_points(P, bl)


# ---------------------------------------------------------------------- Hough segments
def test_detect_segments_ordered_and_oriented():
    P = _dense_path([np.array([10.0, 10.0]), np.array([210.0, 10.0]), np.array([210.0, 160.0])])
    P = P[::-1]  # drawn from (210,160) up, then left
    segs = detect_segments(P)
    assert len(segs) == 2 and all(isinstance(g, Segment) for g in segs)
    a, b = segs
    assert a.s_end <= b.s_start + 5
    np.testing.assert_allclose(a.direction, [0, -1], atol=0.02)
    np.testing.assert_allclose(b.direction, [-1, 0], atol=0.02)
    assert a.support == pytest.approx(150, abs=10) and b.support == pytest.approx(200, abs=10)
    np.testing.assert_allclose(b.end, [10, 10], atol=3)


def test_detect_segments_scale_invariant():
    base = _dense_path([np.array([0.0, 0.0]), np.array([100.0, 20.0]), np.array([130.0, 120.0])])
    dirs = []
    for scale in (0.5, 1.0, 8.0):
        segs = detect_segments(base * scale)
        assert len(segs) == 2
        dirs.append(np.array([g.direction for g in segs]))
    # Hough geometry is good to about a raster pixel: ~1-2 degrees here, at any scale.
    truth = np.array([[100, 20], [30, 100]]) / np.hypot([100, 30], [20, 100])[:, None]
    for d in dirs:
        np.testing.assert_allclose(d, truth, atol=0.04)


# ---------------------------------------------------------------------- limb strokes
def test_limb_clean_corner_exact():
    root, joint, tip = np.array([100.0, 100.0]), np.array([300.0, 150.0]), np.array([320.0, 350.0])
    P = _dense_path([root, joint, tip])
    res = limb_from_stroke(P, root_hint=root)
    assert not res.straight and not res.reversed
    np.testing.assert_allclose(res.joint, joint, atol=0.5)
    d1 = (joint - root) / np.hypot(*(joint - root))
    d2 = (tip - joint) / np.hypot(*(tip - joint))
    assert _angle(res.directions[0], d1) < 0.3 and _angle(res.directions[1], d2) < 0.3
    # Drawn the other way round: same answer, flagged reversed.
    res2 = limb_from_stroke(P[::-1], root_hint=root)
    assert res2.reversed
    np.testing.assert_allclose(res2.joint, joint, atol=0.5)
    np.testing.assert_allclose(res2.directions, res.directions, atol=1e-3)
    np.testing.assert_allclose(res2.start, root)


def test_limb_noisy_distribution():
    joint_err, dir_err, straight, methods, oracle = limb_errors()
    q = np.percentile
    print(
        f"\nlimb strokes, {N_CASES} cases (bend 25..150 deg, seed 1234): "
        f"joint px median {q(joint_err, 50):.2f} p90 {q(joint_err, 90):.2f} "
        f"max {joint_err.max():.2f}; direction deg median {q(dir_err, 50):.2f} "
        f"p90 {q(dir_err, 90):.2f} max {dir_err.max():.2f}; straight {int(straight.sum())}; "
        f"methods { {m: methods.count(m) for m in sorted(set(methods))} }\n"
        f"oracle (knows each sample's bone): joint px median {q(oracle[:, 0], 50):.2f} "
        f"p90 {q(oracle[:, 0], 90):.2f}; direction deg median {q(oracle[:, 1], 50):.2f} "
        f"p90 {q(oracle[:, 1], 90):.2f}"
    )
    assert not straight.any()
    assert q(joint_err, 50) < 3.0 and q(joint_err, 90) < 6.0 and joint_err.max() < 20
    assert q(dir_err, 50) < 1.5 and q(dir_err, 90) < 3.5 and dir_err.max() < 12
    # As good as knowing which samples belong to which bone, up to a small margin.
    assert q(joint_err, 90) < 1.25 * q(oracle[:, 0], 90) + 0.5
    assert q(dir_err, 90) < 1.25 * q(oracle[:, 1], 90) + 0.5


def test_straight_strokes_flagged():
    rng = np.random.default_rng(7)
    for _ in range(40):
        pts, tr = synth_limb_stroke(rng, bend_deg=(0, 4))
        res = limb_from_stroke(pts, root_hint=tr["root"])
        assert res.straight and res.joint is None
        along = (tr["tip"] - tr["root"]) / np.hypot(*(tr["tip"] - tr["root"]))
        for d in res.directions:
            assert _angle(d, along) < 4.0  # both bones along the line, root -> tip


def test_single_bone():
    res = limb_from_stroke([[0, 0], [30, 40], [60, 80]], n_bones=1, root_hint=(60, 80))
    assert res.straight and res.directions.shape == (1, 2)
    np.testing.assert_allclose(res.directions[0], [-0.6, -0.8], atol=1e-9)


def test_limb_picks_dominant_segments_with_hooks():
    # Long hooks at both ends (a Hough segment each) must not be taken for bones.
    root, joint, tip = np.array([0.0, 0.0]), np.array([200.0, 0.0]), np.array([200.0, 200.0])
    nodes = [np.array([-10.0, 25.0]), root, joint, tip, np.array([225.0, 210.0])]
    res = limb_from_stroke(_dense_path(nodes), root_hint=(-10, 25))
    assert not res.straight
    np.testing.assert_allclose(res.joint, joint, atol=1.5)
    assert _angle(res.directions[0], np.array([1.0, 0])) < 1.5
    assert _angle(res.directions[1], np.array([0, 1.0])) < 1.5


def test_limb_short_bone_beside_kinked_long_bone():
    # A long bone drawn with a kink gives two Hough pieces with more support than the
    # short second bone: the split must still go to the real corner.
    nodes = [np.array([0.0, 0.0]), np.array([150.0, -10.0]), np.array([300.0, 0.0])]
    joint = nodes[-1]
    tip = joint + 50 * _unit(math.radians(80))
    res = limb_from_stroke(_dense_path([*nodes, tip]), root_hint=(0, 0))
    assert not res.straight and res.method == "hough"
    # (bone 1's best line sits inside the 10 px bow, so the joint is a few px off it)
    assert np.hypot(*(res.joint - joint)) < 8
    assert _angle(res.directions[1], _unit(math.radians(80))) < 2


def test_limb_fold_back_has_joint_at_tip():
    P = _dense_path([np.array([0.0, 0.0]), np.array([200.0, 0.0]), np.array([0.0, 12.0])])
    res = limb_from_stroke(P, root_hint=(0, 0))
    assert not res.straight
    assert res.bend_deg > 170
    np.testing.assert_allclose(res.joint, [200, 0], atol=3)


# ---------------------------------------------------------------------- spine
def test_spine_exact_on_straight_line():
    a, b = np.array([100.0, 400.0]), np.array([130.0, 100.0])
    lengths = [0.1, 0.2, 0.3]
    expect = a + np.array([0, 1 / 6, 1 / 2, 1])[:, None] * (b - a)
    P = np.linspace(a, b, 7)
    np.testing.assert_allclose(spine_points(P, lengths), expect, atol=1e-9)
    # Uneven sampling: dense near the root, sparse near the neck.
    t = np.linspace(0, 1, 60) ** 3
    Q = a + t[:, None] * (b - a)
    np.testing.assert_allclose(spine_points(Q, lengths), expect, atol=1e-9)
    # Drawn neck first: reversed by the root hint.
    np.testing.assert_allclose(spine_points(Q[::-1], lengths, root_hint=a + 3), expect, atol=1e-9)
    np.testing.assert_allclose(spine_points(P, [5.0]), [a, b], atol=1e-9)


def test_spine_on_arc_uneven_sampling():
    # A circular arc: points must sit at the arc-length ratios whatever the sampling.
    ang = lambda t: math.pi * (0.25 + 0.5 * t)  # noqa: E731
    r, c = 300.0, np.array([400.0, 500.0])
    lengths = [1.0, 1.0, 2.0]
    expect = np.array([c + r * _unit(ang(t)) for t in (0, 0.25, 0.5, 1.0)])
    rng = np.random.default_rng(3)
    for n in (40, 400, 3000):
        t = np.sort(np.concatenate([[0, 1], rng.uniform(0, 1, n - 2) ** 2]))
        P = c + r * np.column_stack([np.cos(ang(t)), np.sin(ang(t))])
        P += rng.normal(0, 1.0, size=P.shape)
        got = spine_points(P, lengths)
        assert got.shape == (4, 2)
        assert np.hypot(*(got - expect).T).max() < 4.0


def test_coordinates_far_beyond_any_screen_are_refused():
    from core.solve.strokes import limb_from_stroke

    e = 1e100
    with pytest.raises(SketchError, match="not screen pixels"):
        limb_from_stroke([[0, 0], [e, 0], [e, e]])
    r = limb_from_stroke([[0, 0], [1e6, 0], [1e6, 1e6]])  # large but fine
    np.testing.assert_allclose(np.abs(r.directions[1]), [0, 1], atol=1e-6)
