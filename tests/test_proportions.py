"""Body proportions: presets, parsing and errors, scaled characters, FK and Jacobians
with scales, the proportion prior, the solver's scale fit, constraint JSON and CLI."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from core.body import kinematics as K
from core.body.proportions import (
    HEIGHT,
    KEYS,
    PRESETS,
    SCALE_RANGE,
    SEGMENTS,
    Proportions,
    adult_spread,
    measure_spread,
    prior_energy,
    proportion_prior,
    proportions_of,
    read_spread,
    sample_proportions,
    scale_errors,
    scale_fit,
    scaled_character,
    standard_of,
    standing_height,
)
from core.body.skeleton import LANDMARKS, PHOTO_JOINTS, default_character
from core.cli.main import main
from core.data.subjects import spread_from_data
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.geometry.metrics import pa_mpjpe
from core.resources import resource_path
from core.solve.constraints import ConstraintSet, Point2D
from core.solve.options import SolveOptions
from core.solve.solver import Solver

#: the segments 14 photo clicks measure (hands, feet: no click; the neck and head share
#: the head-neck distance)
SEEN = ("torso", "pelvis", "shoulders", "upper_arm", "forearm", "thigh", "shin")


@pytest.fixture(scope="module")
def std():
    return default_character()


def _pose(ch, seed):
    rng = np.random.default_rng(seed)
    x = ch.neutral_pose()
    x[3:6] = rng.normal(0, 0.3, 3)
    x[6:] = np.clip(rng.normal(0, 0.3, ch.n_coords), ch.lower, ch.upper)
    return x


# --- presets and parsing -----------------------------------------------------------------


def test_presets_are_the_heads_tall_they_say(std):
    heads = {n: Proportions.from_preset(n).heads_tall(std) for n in PRESETS}
    assert heads["adult"] == pytest.approx(7.5)
    assert heads["child"] == pytest.approx(6.0, abs=0.1)
    assert heads["heroic"] == pytest.approx(8.0, abs=0.1)
    assert heads["chibi"] == pytest.approx(2.5, abs=0.1)
    assert not PRESETS["adult"].fit and PRESETS["chibi"].fit
    for p in PRESETS.values():
        for s in p.segments.values():
            assert SCALE_RANGE[0] <= s <= SCALE_RANGE[1]


def test_scales_from_segments_and_halves():
    p = Proportions.from_preset("chibi", thigh=0.5, left_shin=0.3)
    assert set(p.scales) == set(KEYS)
    assert p.scales["left_thigh"] == p.scales["right_thigh"] == 0.5
    assert p.scales["left_shin"] == 0.3 and p.scales["right_shin"] == PRESETS["chibi"].scale("shin")
    assert p.scales["head"] == PRESETS["chibi"].scale("head") and p.fit
    d = p.to_dict()
    assert d["preset"] == "chibi" and d["scales"]["thigh"] == 0.5
    assert d["scales"]["left_shin"] == 0.3 and "head" not in d["scales"]
    assert Proportions.from_dict(json.loads(json.dumps(d))) == p
    assert Proportions().to_dict() == {"preset": "adult", "fit": False, "scales": {}}


@pytest.mark.parametrize(
    "bad, field",
    [
        ({"preset": "troll"}, "proportions.preset: unknown preset 'troll'"),
        ({"scales": {"head": 0}}, "proportions.scales.head: must be > 0"),
        ({"scales": {"head": -1.5}}, "proportions.scales.head: must be > 0"),
        ({"scales": {"thigh": float("nan")}}, "proportions.scales.thigh: must be finite"),
        ({"scales": {"thigh": float("inf")}}, "proportions.scales.thigh: must be finite"),
        ({"scales": {"tail": 1.0}}, "proportions.scales.tail: unknown segment"),
        ({"scales": {"left_head": 1.0}}, "proportions.scales.left_head: unknown segment"),
        ({"scales": {"head": "big"}}, "proportions.scales.head: expected a number"),
        ({"scales": {"head": True}}, "proportions.scales.head: expected a number"),
        ({"scales": {"head": 50}}, "proportions.scales.head: 50 is outside the allowed range"),
        ({"scales": [1, 2]}, "proportions.scales: expected an object"),
        ({"fit": "yes"}, "proportions.fit: expected true or false"),
        ({"tie_sides": 1}, "proportions.tie_sides: expected true or false"),
        ({"preset": "adult", "colour": "red"}, "proportions: unknown field(s) colour"),
    ],
)
def test_nonsense_is_refused_naming_the_field(bad, field):
    with pytest.raises(ConstraintError) as e:
        Proportions.from_dict(bad)
    assert field in str(e.value)


def test_constraint_json_carries_proportions(std, tmp_path):
    cs = ConstraintSet(std, {"photo": PinholeCamera.for_image(640, 480)})
    cs.add(Point2D(point="head", target=(320, 100), camera="photo"))
    cs.set_proportions(Proportions.from_preset("child", fit=True, head=0.9))
    f = tmp_path / "c.json"
    cs.save(f)
    d = json.loads(f.read_text())
    assert d["version"] == 2
    assert d["proportions"] == {"preset": "child", "fit": True, "scales": {"head": 0.9}}
    back = ConstraintSet.load(f, std)
    assert back.proportions == cs.proportions
    # version 1 files (no proportions) still load
    d1 = {k: v for k, v in d.items() if k != "proportions"} | {"version": 1}
    assert ConstraintSet.from_dict(d1, std).proportions is None
    d["proportions"]["scales"] = {"forearm": -2}
    f.write_text(json.dumps(d))
    with pytest.raises(
        ConstraintError, match=r"c\.json: proportions\.scales\.forearm: must be > 0"
    ):
        ConstraintSet.load(f, std)


# --- scaled characters, FK and Jacobians ---------------------------------------------------


def test_scaled_character_keeps_joints_and_scales_bones(std):
    p = Proportions.from_preset("chibi").with_scales({"left_forearm": 0.3, HEIGHT: 1.2})
    ch = scaled_character(std, p)
    assert ch.names == std.names and ch.coord_names == std.coord_names
    np.testing.assert_array_equal(ch.lower, std.lower)
    np.testing.assert_array_equal(ch.upper, std.upper)
    assert standard_of(ch) is std and proportions_of(ch).key() == p.key()
    assert scaled_character(std, p) is ch  # cached: one compiled model per figure
    assert scaled_character(ch, Proportions()) is std
    m = p.bone_multipliers(std)
    for j, (a, b) in enumerate(zip(std.joints, ch.joints, strict=True)):
        np.testing.assert_allclose(b.bone, a.bone * m[j])
        np.testing.assert_array_equal(b.frame, a.frame)
        if a.parent >= 0:
            np.testing.assert_allclose(b.offset, a.offset * m[a.parent])
    i = std.joint_index("lradius")
    assert np.linalg.norm(ch.joints[i].bone) == pytest.approx(
        1.2 * 0.3 * np.linalg.norm(std.joints[i].bone)
    )
    # the whole figure is smaller, the head bigger
    P = K.joint_positions(ch, ch.rest_pose())
    Q = K.joint_positions(std, std.rest_pose())
    assert np.ptp(P[:, 1]) < np.ptp(Q[:, 1])


def test_fk_and_jacobian_of_a_scaled_character_match_the_reference(std):
    ch = scaled_character(std, Proportions.from_preset("heroic", left_thigh=1.3))
    pts = K.compile_points(ch, list(LANDMARKS))
    x = _pose(ch, 1)
    P, J = K.point_jacobian(ch, x, pts)
    Pr, Jr = K.point_jacobian_reference(ch, x, pts)
    np.testing.assert_allclose(P, Pr, atol=1e-12)
    np.testing.assert_allclose(J, Jr, atol=1e-10)
    np.testing.assert_allclose(K.forward(ch, x).positions, K.joint_positions(ch, x), atol=1e-12)
    eps = 1e-6
    num = np.empty_like(J)
    for c in range(ch.n_pose):
        d = np.zeros(ch.n_pose)
        d[c] = eps
        num[:, :, c] = (K.point_positions(ch, x + d, pts) - K.point_positions(ch, x - d, pts)) / (
            2 * eps
        )
    np.testing.assert_allclose(J, num, atol=1e-7)


@pytest.mark.parametrize("tie", [True, False])
def test_scale_jacobian_matches_finite_differences(std, tie):
    p = Proportions("chibi", {"left_thigh": 0.5}, True, tie)
    ch = scaled_character(std, p)
    fit = scale_fit(ch, p)
    assert fit.n == (12 if tie else 20)
    points = list(LANDMARKS) + [("lradius", (0.0, 0.02, 0.1)), "head.end"]
    pts = K.compile_points(ch, points)
    smap = K.scale_map(ch, pts, fit.A)
    x = _pose(ch, 2)
    rng = np.random.default_rng(3)
    z = fit.z0 + rng.normal(0, 0.1, fit.n)
    P, J, Jz = K.point_scale_jacobian(ch, x, pts, fit.bone_scale(z), smap)
    # at the start the scaled FK is the character's own
    P0, J0, _ = K.point_scale_jacobian(ch, x, pts, fit.bone_scale(fit.z0), smap)
    np.testing.assert_allclose(P0, K.point_positions(ch, x, pts), atol=1e-12)
    np.testing.assert_allclose(J0, K.point_jacobian(ch, x, pts)[1], atol=1e-12)
    # and elsewhere it is the FK of the character with the proportions at z
    other = scaled_character(std, fit.proportions_at(z))
    bs = fit.bone_scale(z)
    ref_pts = [
        ("lradius", tuple(np.array([0.0, 0.02, 0.1]) * bs[ch.joint_index("lradius")]))
        if isinstance(q, tuple)
        else q
        for q in points
    ]
    np.testing.assert_allclose(
        P, K.point_positions(other, x, K.compile_points(other, ref_pts)), atol=1e-12
    )
    eps = 1e-6
    num = np.empty_like(Jz)
    for g in range(fit.n):
        d = np.zeros(fit.n)
        d[g] = eps
        hi = K.point_scale_jacobian(ch, x, pts, fit.bone_scale(z + d), smap)[0]
        lo = K.point_scale_jacobian(ch, x, pts, fit.bone_scale(z - d), smap)[0]
        num[:, :, g] = (hi - lo) / (2 * eps)
    np.testing.assert_allclose(Jz, num, atol=1e-8)
    assert np.abs(Jz).max() > 0.1


# --- the proportion prior ------------------------------------------------------------------


def test_the_prior_is_a_gaussian_on_log_scales_around_the_preset():
    spread = adult_spread()
    assert set(spread) == {HEIGHT, *SEGMENTS}
    for name in PRESETS:
        p = Proportions.from_preset(name)
        assert prior_energy(p) == pytest.approx(0.0, abs=1e-12)
        pr = proportion_prior(p)
        np.testing.assert_allclose(
            pr.sd, np.hypot([spread[KEY] for KEY in pr.names], PRESETS[name].variety)
        )
    adult = Proportions()
    one_sd = adult.with_scales({"thigh": math.exp(spread["thigh"])})
    assert prior_energy(one_sd) == pytest.approx(0.5)
    two = adult.with_scales(
        {"thigh": math.exp(2 * spread["thigh"]), HEIGHT: math.exp(-spread[HEIGHT])}
    )
    assert prior_energy(two) == pytest.approx(2.0 + 0.5)
    # a chibi's prior is wider than an adult's
    assert proportion_prior(Proportions.from_preset("chibi")).sd[0] > proportion_prior(adult).sd[0]


def test_shipped_spread_file_is_checked(tmp_path):
    d = json.loads(resource_path("proportions.json").read_text())
    assert len(d["subjects"]) >= 20
    assert not set(d["subjects"]) & {"02", "13", "17", "86", "131"}  # test subjects left out
    bad = dict(d, log_sd={**d["log_sd"], "thigh": -0.1})
    f = tmp_path / "s.json"
    f.write_text(json.dumps(bad))
    with pytest.raises(Exception, match=r"s\.json: log_sd\.thigh"):
        read_spread(f)


def _fake_asf(rng, size, thigh):
    """A stand-in ASF skeleton: the standard character's bones, scaled."""
    ch = default_character()
    bones = {}
    for jt in ch.joints[1:]:
        length = float(np.linalg.norm(jt.bone)) or 1e-3
        k = size * (thigh if jt.name.endswith("femur") else 1.0) * (1 + rng.normal(0, 1e-4))
        d = jt.bone / length if np.linalg.norm(jt.bone) > 0 else np.array([0.0, 1.0, 0.0])
        bones[jt.name] = SimpleNamespace(length=length * k, direction=d)
    return SimpleNamespace(bones=bones, metres_per_unit=1.0, name="fake")


def test_measure_spread_separates_size_from_shape():
    rng = np.random.default_rng(0)
    sizes = np.exp(rng.normal(0, 0.05, 30))
    thighs = np.exp(rng.normal(0, 0.1, 30))
    asfs = [_fake_asf(rng, s, t) for s, t in zip(sizes, thighs, strict=True)]
    d = measure_spread(asfs)
    sd = d["log_sd"]
    # shape is relative to the standing height, which the thigh is a part w of
    ch = default_character()
    w = np.linalg.norm(ch.joints[ch.joint_index("lfemur")].bone) / standing_height(ch)
    true = np.std(np.log(thighs), ddof=1)
    assert sd["thigh"] == pytest.approx((1 - w) * true, rel=0.1)
    for s in ("head", "torso", "upper_arm", "shin"):  # follow the size, less the thigh's share
        assert sd[s] == pytest.approx(w * true, rel=0.1)
    assert sd[HEIGHT] == pytest.approx(np.std(np.log(sizes * thighs**w), ddof=1), rel=0.1)
    with pytest.raises(Exception, match="at least 3"):
        measure_spread(asfs[:2])


def test_shipped_spread_is_what_the_data_measures(cmu_data):
    measured = spread_from_data(cmu_data)
    shipped = json.loads(resource_path("proportions.json").read_text())
    assert measured["subjects"] == shipped["subjects"]
    for k, v in shipped["log_sd"].items():
        assert measured["log_sd"][k] == pytest.approx(v, abs=1e-5)


# --- the solver fits the scales ------------------------------------------------------------


def _clicks(std, truth, x, cam, sigma=1.0):
    cht = scaled_character(std, truth)
    y = cam.project(K.point_positions(cht, x, K.compile_points(cht, list(PHOTO_JOINTS))))
    cs = ConstraintSet(std, {"photo": cam})
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo", sigma=sigma))
    return cs, y, cht


def _reprojection(std, res, cam, y):
    ch = res.character(std)
    P = K.point_positions(ch, res.x, K.compile_points(ch, list(PHOTO_JOINTS)))
    return float(np.linalg.norm(cam.project(P) - y, axis=1).mean())


def _chibi_case(std, prior, seed):
    rng = np.random.default_rng(seed)
    truth = sample_proportions(Proportions.from_preset("chibi"), rng)
    cht = scaled_character(std, truth)
    q = prior.sample(1, random_state=rng)[0, : std.n_coords]
    x = cht.neutral_pose()
    x[6:] = np.clip(q, std.lower, std.upper)
    cam = PinholeCamera.for_image(1280, 960, target=(0.0, 0.5, 0.0))
    cam = cam.with_focal(cam.fx * 0.6)
    return truth, x, cam


def test_fit_proportions_recovers_a_figurine(std, prior):
    rep, err, pa = {"preset": [], "fit": []}, {"preset": [], "fit": []}, {"preset": [], "fit": []}
    for seed in range(4):
        truth, x, cam = _chibi_case(std, prior, seed)
        for mode in ("preset", "fit"):
            cs, y, cht = _clicks(std, truth, x, cam)
            cs.set_proportions(Proportions.from_preset("chibi", fit=mode == "fit"))
            r = Solver(std, prior).solve(cs)
            assert r.proportions.preset == "chibi"
            rep[mode].append(_reprojection(std, r, cam, y))
            e = scale_errors(r.proportions, truth, SEEN)
            err[mode].append(np.median(list(e.values())))
            pa[mode].append(
                pa_mpjpe(K.joint_positions(r.character(std), r.x), K.joint_positions(cht, x))
            )
            if mode == "fit":
                assert "proportions" in r.energies
                assert r.energy == pytest.approx(sum(r.energies.values()))
                for v in r.proportions.scales.values():
                    assert SCALE_RANGE[0] <= v <= SCALE_RANGE[1]
            else:
                assert r.proportions.key() == Proportions.from_preset("chibi").key()
    assert np.median(rep["fit"]) < np.median(rep["preset"])
    assert np.median(rep["fit"]) < 1.0
    assert np.median(err["fit"]) < np.median(err["preset"])
    assert np.median(err["fit"]) < 10.0
    assert np.median(pa["fit"]) < np.median(pa["preset"])


def test_scales_stay_fixed_when_the_options_say_so(std, prior):
    truth, x, cam = _chibi_case(std, prior, 5)
    cs, _, _ = _clicks(std, truth, x, cam)
    start = Proportions.from_preset("chibi")
    cs.set_proportions(start)
    held = Solver(std, prior, SolveOptions(fit_proportions=False)).solve(cs)
    assert held.proportions.key() == start.key()
    free = Solver(std, prior).solve(cs, x0=held.x)
    assert free.proportions.key() != start.key()
    assert free.energy < held.energy


def test_a_fit_cannot_run_away(std, prior):
    """Clicks no human-like figure reaches (legs three times too long): every scale
    stays inside the allowed range and the solve stays finite."""
    truth = Proportions.from_preset("adult", thigh=3.9, shin=3.9)
    x = scaled_character(std, truth).neutral_pose()
    cam = PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))
    cs, y, _ = _clicks(std, truth, x, cam)
    for c in list(cs):
        if c.point in ("left_ankle", "right_ankle"):
            cs.update(c.id, target=np.asarray(c.target) + [0, 4000.0])
    cs.set_proportions(Proportions.from_preset("chibi"))
    r = Solver(std, prior).solve(cs)
    assert np.all(np.isfinite(r.x)) and math.isfinite(r.energy)
    for v in r.proportions.scales.values():
        assert SCALE_RANGE[0] - 1e-9 <= v <= SCALE_RANGE[1] + 1e-9


def test_an_adult_set_without_proportions_solves_as_before(std, prior):
    truth = Proportions()
    x = _pose(std, 4)
    cam = PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))
    cs, _, _ = _clicks(std, truth, x, cam)
    r = Solver(std, prior).solve(cs)
    assert r.proportions is None and "proportions" not in r.energies
    cs.set_proportions(Proportions())  # the adult preset, fit off: the same solve
    r2 = Solver(std, prior).solve(cs)
    np.testing.assert_allclose(r2.x, r.x)
    assert r2.energy == pytest.approx(r.energy)


# --- posetrace solve -----------------------------------------------------------------------


def test_cli_solve_fits_and_exports_the_figure(std, prior, tmp_path, capsys):
    from core.mocap.bvh import read_bvh

    truth, x, cam = _chibi_case(std, prior, 1)
    cs, _, _ = _clicks(std, truth, x, cam, sigma=2.0)
    d = cs.to_dict()
    d["proportions"] = {"preset": "chibi", "fit": True, "scales": {"head": 1.7}}
    f = tmp_path / "figurine.json"
    f.write_text(json.dumps(d))
    out, std_bvh, res = tmp_path / "f.bvh", tmp_path / "s.bvh", tmp_path / "r.json"
    assert main(["solve", str(f), "-o", str(out), "--json", str(res)]) == 0
    assert "proportions chibi fitted" in capsys.readouterr().err  # the summary: stderr
    r = json.loads(res.read_text())
    fitted = Proportions.from_dict(r["proportions"])
    figure = scaled_character(std, fitted)
    P = K.joint_positions(figure, np.array(r["pose"]))
    np.testing.assert_allclose([r["joints"][n] for n in std.names], P, atol=1e-9)
    m = read_bvh(out)
    thigh = np.linalg.norm(m.skeleton.offsets[m.skeleton.index("LeftLeg")])
    assert thigh == pytest.approx(
        100 * np.linalg.norm(figure.joints[std.joint_index("lfemur")].bone), rel=1e-6
    )
    assert main(["solve", str(f), "-o", str(std_bvh), "--proportions", "standard"]) == 0
    s = read_bvh(std_bvh)
    assert np.linalg.norm(s.skeleton.offsets[s.skeleton.index("LeftLeg")]) == pytest.approx(
        100 * np.linalg.norm(std.joints[std.joint_index("lfemur")].bone), rel=1e-6
    )
    d["proportions"]["scales"] = {"head": 0}
    f.write_text(json.dumps(d))
    capsys.readouterr()
    assert main(["solve", str(f)]) == 2
    err = capsys.readouterr().err
    assert "figurine.json: proportions.scales.head: must be > 0" in err and "Traceback" not in err


# --- the photo's model: drags keep the scales, release refits ----------------------------


def test_posing_drags_with_fixed_scales_and_refits_on_release(std, prior, tmp_path):
    from core.annotate.posing import Posing

    truth, x, cam = _chibi_case(std, prior, 2)
    cs, y, _ = _clicks(std, truth, x, cam, sigma=2.0)
    posing = Posing(std, prior, ConstraintSet(std, {"photo": cam}))
    posing.set_preset("chibi")
    assert posing.proportions.preset == "chibi" and posing.proportions.fit
    assert posing.character is scaled_character(std, Proportions.from_preset("chibi"))
    names = list(PHOTO_JOINTS)
    for n, t in zip(names[:-1], y[:-1], strict=True):
        posing.set_point2d(n, t)
    # from scratch, as the window's search does after the clicks (the warm solves of a
    # click at a time, the first three with the figure held, stop 2.0 px from them)
    posing.solve(cold=True)
    fitted = posing.proportions
    assert fitted.key() != Proportions.from_preset("chibi").key()  # fitted with the clicks
    assert posing.character is scaled_character(std, fitted)  # the views draw this body
    px = posing.landmark_pixels()
    np.testing.assert_allclose(
        px["head"],
        cam.project(
            K.point_positions(
                posing.character, posing.x, K.compile_points(posing.character, ["head"])
            )
        )[0],
    )
    posing.begin_drag(names[-1])
    start = posing.landmark_pixels()[names[-1]]
    for k in np.linspace(0, 1, 5):
        posing.drag_to(start + k * (y[-1] - start))
        assert posing.proportions.key() == fitted.key()  # fixed while dragging
    posing.end_drag()
    assert posing.proportions.key() != fitted.key()  # refitted on release
    assert posing.proportions.fit
    assert _reprojection(std, posing.result, cam, y) < 1.0
    # undo brings back the figure with its pose
    posing.undo()
    assert posing.proportions.key() == fitted.key()
    posing.redo()
    # the BVH carries the figure's own OFFSETs, or the standard's
    f, s = tmp_path / "f.bvh", tmp_path / "s.bvh"
    posing.export_bvh(f)
    posing.export_bvh(s, proportions="standard")
    j = std.joint_index("lfemur")  # (the window's BVH has the T-pose rest: offsets turned)
    thigh = 100 * np.linalg.norm(posing.character.joints[j].bone)
    assert _offset_length(f, "LeftLeg") == pytest.approx(thigh, rel=1e-6)
    thigh = 100 * np.linalg.norm(std.joints[j].bone)
    assert _offset_length(s, "LeftLeg") == pytest.approx(thigh, rel=1e-6)


def _offset_length(path, joint: str) -> float:
    from core.mocap.bvh import read_bvh

    sk = read_bvh(path).skeleton
    return float(np.linalg.norm(sk.offsets[sk.index(joint)]))


def test_posing_fit_toggle_and_fit_on_demand(std, prior):
    from core.annotate.posing import Posing

    truth, x, cam = _chibi_case(std, prior, 3)
    _, y, _ = _clicks(std, truth, x, cam, sigma=2.0)
    posing = Posing(std, prior, ConstraintSet(std, {"photo": cam}))
    posing.set_proportions(Proportions.from_preset("chibi", fit=False))
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        posing.set_point2d(n, t)
    preset = Proportions.from_preset("chibi", fit=False)
    assert posing.proportions == preset  # Fit proportions off: the preset's scales
    before = posing.energy
    posing.fit_proportions()  # once, on demand
    assert posing.proportions.key() != preset.key() and not posing.proportions.fit
    assert posing.energy < before
    posing.undo()
    assert posing.proportions == preset
    posing.set_fit_proportions(True)
    assert posing.proportions.fit and posing.proportions.key() != preset.key()


# --- sessions ------------------------------------------------------------------------------


def _photos(tmp_path, n=2, size=(640, 480)):
    import cv2

    paths = []
    for k in range(n):
        p = tmp_path / f"toy{k}.png"
        cv2.imwrite(str(p), np.full((size[1], size[0], 3), 200, np.uint8))
        paths.append(p)
    return paths


def test_session_stores_each_photos_figure_and_loads_version_1(std, prior, tmp_path):
    from core.annotate.session import Session
    from core.mocap.bvh import read_bvh

    s = Session.new()
    s.set_default_proportions(Proportions.from_preset("chibi"))
    s.add_images(_photos(tmp_path))
    assert s.item_proportions(0) == Proportions.from_preset("chibi")
    # solve photo 0 from clicks of a figurine; the pose is stored with its figure
    truth, x, _ = _chibi_case(std, prior, 1)
    cs = s.constraint_set(0)
    cam = cs.cameras["photo"]
    cht = scaled_character(std, truth)
    x[:3] = (
        cam.backproject(np.array([320.0, 240.0]))[0]
        + 2.5 * cam.backproject(np.array([320.0, 240.0]))[1]
    )
    y = cam.project(K.point_positions(cht, x, K.compile_points(cht, list(PHOTO_JOINTS))))
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo"))
    s.update_item(0, constraints=cs)
    res = Solver(std, prior).solve(s.constraint_set(0))
    s.set_result(0, res)
    assert s.item_proportions(0).key() == res.proportions.key() != truth.key()
    assert s.item_proportions(0).fit
    f = s.save(tmp_path / "s.json")
    raw = json.loads(f.read_text())
    assert raw["version"] == 2 and raw["proportions"]["preset"] == "chibi"
    back = Session.load(f)
    assert back.proportions == s.proportions
    assert back.item_proportions(0).key() == res.proportions.key()
    assert back.figure(0) is scaled_character(std, res.proportions)
    np.testing.assert_allclose(back.items[0].pose, res.x)
    # BVH per photo: the figure's offsets, or the standard's
    out = back.export_bvhs(tmp_path / "bvh", rest="cmu")
    sk = read_bvh(out[0]).skeleton
    j = std.joint_index("lhumerus")
    np.testing.assert_allclose(
        sk.offsets[sk.index("LeftForeArm")],
        100 * back.figure(0).joints[j].bone,
        rtol=1e-6,
        atol=1e-6,
    )
    out = back.export_bvhs(tmp_path / "std", proportions="standard")  # T-pose rest
    upper_arm = 100 * np.linalg.norm(std.joints[j].bone)
    assert _offset_length(out[0], "LeftForeArm") == pytest.approx(upper_arm, rel=1e-6)
    # a version 1 file (no proportions anywhere) loads as before
    v1 = json.loads(f.read_text())
    v1["version"] = 1
    del v1["proportions"]
    for it in v1["items"]:
        it["constraints"].pop("proportions", None)
        it["constraints"]["version"] = 1
    f1 = tmp_path / "v1.json"
    f1.write_text(json.dumps(v1))
    old = Session.load(f1)
    assert old.proportions is None and old.item_proportions(0) is None
    assert old.figure(0) is std
    # nonsense is refused naming the file and the field
    bad = json.loads(f.read_text())
    bad["items"][1]["constraints"]["proportions"]["scales"] = {"thigh": -0.5}
    fb = tmp_path / "bad.json"
    fb.write_text(json.dumps(bad))
    with pytest.raises(
        Exception,
        match=r"bad\.json.*items\[1\]\.constraints: proportions\.scales\.thigh: must be > 0",
    ):
        Session.load(fb)
    bad = json.loads(f.read_text())
    bad["proportions"] = {"preset": "giant"}
    fb.write_text(json.dumps(bad))
    with pytest.raises(Exception, match=r"bad\.json.*proportions\.preset: unknown preset 'giant'"):
        Session.load(fb)


def test_cli_session_with_a_preset(tmp_path, capsys):
    from core.annotate.session import Session

    photos = _photos(tmp_path, 1)
    f = tmp_path / "s.json"
    assert (
        main(["session", "new", *map(str, photos), "-o", str(f), "--preset", "child", "--no-fit"])
        == 0
    )
    s = Session.load(f)
    assert s.item_proportions(0) == Proportions.from_preset("child", fit=False)
    assert main(["session", "new", *map(str, photos), "-o", str(f), "--force", "--fit"]) == 2
    assert "--fit needs --preset" in capsys.readouterr().err


# --- a figurine's BVH, read back by the project's reader and by bvhio ------------------------


@pytest.mark.parametrize("rest", ["cmu", "tpose"])
def test_a_figurine_bvh_reads_back_with_its_scaled_offsets(std, tmp_path, rest):
    bvhio = pytest.importorskip("bvhio")
    from core.mocap.bvh import read_bvh
    from core.retarget.export import write_character_bvh

    fig = scaled_character(std, Proportions.from_preset("chibi", head=1.7, left_forearm=0.5))
    x = _pose(fig, 7)
    f = tmp_path / "figurine.bvh"
    write_character_bvh(f, fig, x[None], rest=rest)
    ours = read_bvh(f).skeleton
    theirs = bvhio.readAsBvh(str(f))

    def offsets(j, out):
        out[j.Name] = np.array(j.Offset, dtype=float)
        for c in j.Children:
            offsets(c, out)
        return out

    got = offsets(theirs.Root, {})
    for jt in fig.joints[1:]:
        length = 100 * np.linalg.norm(jt.offset)  # the figure's own, in cm
        assert np.linalg.norm(got[jt.bvh_name]) == pytest.approx(length, abs=1e-5)
        np.testing.assert_allclose(
            ours.offsets[ours.index(jt.bvh_name)], got[jt.bvh_name], atol=1e-5
        )
        if rest == "cmu":
            np.testing.assert_allclose(got[jt.bvh_name], 100 * jt.offset, atol=1e-5)
    # bvhio's forward kinematics puts every joint where the figure's is
    root = bvhio.readAsHierarchy(str(f))
    root.loadPose(0)
    world = {j.Name: np.array(j.PositionWorld, dtype=float) for j, _, _ in root.layout()}
    P = 100 * K.joint_positions(fig, x)
    for j, jt in enumerate(fig.joints):
        np.testing.assert_allclose(world[jt.bvh_name], P[j], atol=1e-3)


def test_cli_solve_preset_and_fit_flags(std, prior, tmp_path, capsys):
    truth, x, cam = _chibi_case(std, prior, 2)
    cs, _, _ = _clicks(std, truth, x, cam, sigma=2.0)
    f = tmp_path / "plain.json"
    cs.save(f)  # no proportions in the file
    out = tmp_path / "r.json"
    assert main(["solve", str(f), "--json", str(out), "--no-flips"]) == 0
    r = json.loads(out.read_text())  # photo clicks without a figure: the adult, fitted
    assert r["proportions"]["preset"] == "adult" and r["proportions"]["fit"]
    assert (
        main(["solve", str(f), "--json", str(out), "--no-flips", "--preset", "chibi", "--no-fit"])
        == 0
    )
    r = json.loads(out.read_text())
    assert r["proportions"] == {"preset": "chibi", "fit": False, "scales": {}}
    assert main(["solve", str(f), "--json", str(out), "--no-flips", "--fit"]) == 0
    r = json.loads(out.read_text())  # the adult, fitted (with and without the fit, on one file)
    assert r["proportions"]["preset"] == "adult" and r["proportions"]["fit"]
    assert r["proportions"]["scales"] and "proportions" in r["energies"]
