"""The MAP solver: correctness of the minimum, bounds, caps, errors, hypotheses, CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS
from core.cli.main import main
from core.errors import ConstraintError
from core.evaluation.evaluate import TABLE1_POINTS
from core.geometry.camera import PinholeCamera
from core.geometry.metrics import mpjpe
from core.solve.constraints import ConstraintSet, Point2D, Point3D
from core.solve.options import SolveOptions
from core.solve.solver import Solver


@pytest.fixture(scope="module")
def poses(ch, prior):
    """Natural poses: samples of the shipped prior, standing upright."""
    rng = np.random.default_rng(0)
    Q = prior.sample(12, random_state=rng)[:, : ch.n_coords]
    X = np.tile(ch.neutral_pose(), (len(Q), 1))
    X[:, 6:] = np.clip(Q, ch.lower, ch.upper)
    X[:, 3:6] = rng.normal(0, 0.1, (len(Q), 3))
    return X


def cam():
    return PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))


def points3d(ch, x, names, sigma=0.003):
    cs = ConstraintSet(ch)
    pts = K.compile_points(ch, list(names))
    for n, t in zip(names, K.point_positions(ch, x, pts), strict=True):
        cs.add(Point3D(point=n, target=t, sigma=sigma))
    return cs


def points2d(ch, x, camera, names=PHOTO_JOINTS, sigma=1.0):
    cs = ConstraintSet(ch, cameras={"photo": camera})
    y = camera.project(K.point_positions(ch, x, K.compile_points(ch, list(names))))
    for n, t in zip(names, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo", sigma=sigma))
    return cs, y


def test_ik_recovers_a_pose_from_every_joint(ch, poses):
    names = [j.name for j in ch.joints if j.name not in ("lhipjoint", "rhipjoint")] + [
        "head.end",
        "ltoes.end",
        "rtoes.end",
        "lfingers.end",
        "rfingers.end",
    ]
    rng = np.random.default_rng(7)
    for x in poses[:4]:
        cs = points3d(ch, x, names, sigma=0.001)
        start = x.copy()
        start[3:] += rng.normal(0, 0.15, ch.n_pose - 3)  # near, not at, the answer
        r = Solver(ch, None).solve(cs, x0=start)
        assert r.converged
        assert mpjpe(K.joint_positions(ch, r.x), K.joint_positions(ch, x)) < 1e-3


def test_map_energy_is_the_sum_of_its_terms(ch, prior, poses):
    cs = points3d(ch, poses[0], TABLE1_POINTS)
    cs.set_prior_weight(0.8)
    s = Solver(ch, prior)
    r = s.solve(cs)
    assert r.energy == pytest.approx(sum(r.energies.values()))
    assert r.energies["prior"] == pytest.approx(0.8 * prior.energy(r.x[6:]))
    E, terms = s.energy(cs, r.x)
    assert E == pytest.approx(r.energy) and terms == pytest.approx(r.energies)


def test_warm_start_never_increases_the_energy(ch, prior, poses):
    s = Solver(ch, prior)
    for x in poses[:6]:
        cs = points3d(ch, x, TABLE1_POINTS)
        E_gt, _ = s.energy(cs, x)
        r = s.solve(cs, x0=x)
        assert r.energy <= E_gt + 1e-9


def test_cold_start_finds_at_least_the_ground_truths_energy(ch, prior, poses):
    """MAP: from the component means the solver reaches an energy no worse than the
    true pose's in (almost) every case."""
    s = Solver(ch, prior)
    wins = 0
    for x in poses:
        cs = points3d(ch, x, TABLE1_POINTS)
        wins += s.solve(cs).energy <= s.energy(cs, x)[0] + 1e-6
    assert wins >= len(poses) - 1


def test_solution_respects_joint_limits(ch, prior, poses):
    x = poses[1].copy()
    cs = points3d(ch, x, TABLE1_POINTS)
    # pull the left hand far behind the back and the left foot to the head
    P = K.joint_positions(ch, x)
    cs.add(Point3D(point="left_hand", target=P[0] + np.array([0.3, 0.0, -0.9]), sigma=0.001))
    cs.add(Point3D(point="left_ankle", target=P[ch.joint_index("head")], sigma=0.001))
    for prior_ in (None, prior):
        r = Solver(ch, prior_).solve(cs)
        assert np.all(r.x[6:] >= ch.lower - 1e-9) and np.all(r.x[6:] <= ch.upper + 1e-9)
        assert np.all(np.isfinite(r.x))


def test_contradictory_constraints_give_the_weighted_compromise(ch):
    x0 = ch.neutral_pose()
    cs = ConstraintSet(ch)
    a, b = np.array([0.0, 0.9, 0.0]), np.array([0.3, 0.9, 0.0])
    cs.add(Point3D(point="pelvis", target=a, sigma=0.01))
    cs.add(Point3D(point="pelvis", target=b, sigma=0.02))
    r = Solver(ch, None).solve(cs, x0=x0)
    w = np.array([1 / 0.01**2, 1 / 0.02**2])
    want = (w[0] * a + w[1] * b) / w.sum()
    np.testing.assert_allclose(r.x[:3], want, atol=1e-6)
    assert r.converged


def test_caps_on_time_and_iterations(ch, prior, poses):
    cs, _ = points2d(ch, poses[2], cam())
    r = Solver(ch, prior, SolveOptions(max_iterations=2, candidates=1)).solve(cs)
    assert r.iterations <= 2 and np.all(np.isfinite(r.x))
    r = Solver(ch, prior, SolveOptions(max_seconds=1e-4, candidates=1)).solve(cs)
    assert r.reason == "time limit" and np.all(np.isfinite(r.x))


def test_far_away_targets_stay_finite(ch, prior):
    cs = ConstraintSet(ch)
    cs.add(Point3D(point="left_hand", target=(1e4, -3e4, 2e4)))
    cs.add(Point3D(point="right_hand", target=(-1e4, 3e4, 2e4)))
    r = Solver(ch, prior).solve(cs)
    assert np.all(np.isfinite(r.x)) and np.isfinite(r.energy)


def test_bad_calls_raise_constraint_errors(ch, prior):
    s = Solver(ch, prior)
    with pytest.raises(ConstraintError, match="empty"):
        s.solve(ConstraintSet(ch))
    cs = points3d(ch, ch.neutral_pose(), ["head"])
    with pytest.raises(ConstraintError, match="hypotheses"):
        s.solve(cs, hypotheses=0)
    with pytest.raises(ConstraintError, match="start pose"):
        s.solve(cs, x0=np.full(ch.n_pose, np.nan))
    with pytest.raises(ConstraintError, match="start pose"):
        s.solve(cs, x0=np.zeros(3))


def test_hypotheses_are_distinct_ranked_and_all_fit_the_clicks(ch, prior, poses):
    camera = cam()
    x = poses[3]
    cs, y = points2d(ch, x, camera)
    r = Solver(ch, prior).solve(cs, hypotheses=3)
    hyps = r.hypotheses
    assert len(hyps) >= 2 and r.x is hyps[0].x
    energies = [h.energy for h in hyps]
    assert energies == sorted(energies)
    pts = K.compile_points(ch, list(PHOTO_JOINTS))
    Ps = [K.joint_positions(ch, h.x) for h in hyps]
    for i in range(len(Ps)):
        for j in range(i):
            assert mpjpe(Ps[i], Ps[j]) > 0.05
    # the best one fits the clicks closely; the others are real alternatives, not junk
    err0 = np.abs(camera.project(K.point_positions(ch, hyps[0].x, pts)) - y).max()
    assert err0 < 3.0
    for h in hyps[1:]:
        assert np.median(np.abs(camera.project(K.point_positions(ch, h.x, pts)) - y)) < 10.0


def test_subspace_priors_keep_the_pose_in_their_subspace(ch, poses):
    from core.prior.pca import PCA
    from core.prior.ppca import PPCA

    rng = np.random.default_rng(1)
    Q = np.clip(poses[:, 6:] + rng.normal(0, 0.05, (12, ch.n_coords)), ch.lower, ch.upper)
    Q = np.concatenate([Q, Q + rng.normal(0, 0.05, Q.shape)])
    for prior_ in (PCA(n_components=5).fit(Q), PPCA(n_components=5).fit(Q)):
        cs = points3d(ch, poses[4], TABLE1_POINTS)
        r = Solver(ch, prior_).solve(cs, starts=[ch.neutral_pose()])
        mean, B = prior_.subspace_
        d = r.x[6:] - mean
        assert np.linalg.norm(d - B @ (B.T @ d)) < 1e-8


def test_lpca_solves(ch, poses):
    from core.prior.lpca import LPCA

    rng = np.random.default_rng(2)
    X = np.repeat(poses, 20, axis=0)
    X[:, 6:] += rng.normal(0, 0.03, X[:, 6:].shape)
    lp = LPCA(n_neighbors=30).fit(X, ch)
    r = Solver(ch, lp).solve(points3d(ch, poses[5], TABLE1_POINTS), starts=[ch.neutral_pose()])
    assert np.isfinite(r.energy) and lp.subspace_ is not None


def test_cli_solve_writes_bvh_and_json(ch, poses, tmp_path, capsys):
    from core.mocap.bvh import read_bvh

    cs, _ = points2d(ch, poses[0], cam())
    f = tmp_path / "c.json"
    cs.save(f)
    out_bvh, out_json = tmp_path / "p.bvh", tmp_path / "p.json"
    assert (
        main(["solve", str(f), "-o", str(out_bvh), "--json", str(out_json), "--hypotheses", "2"])
        == 0
    )
    d = json.loads(out_json.read_text())
    assert len(d["pose"]) == ch.n_pose and set(d["joints"]) == set(ch.names)
    assert d["energy"] == pytest.approx(sum(d["energies"].values()))
    assert len(d["hypotheses"]) == 2
    m = read_bvh(out_bvh)
    assert m.frames.shape[0] == 2
    # JSON on stdout
    capsys.readouterr()
    assert main(["solve", str(f), "--json", "-"]) == 0
    assert "energies" in json.loads(capsys.readouterr().out)


def test_cli_solve_bad_input_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.json"
    f.write_text(
        '{"format": "posetrace-constraints", "version": 1, "constraints": '
        '[{"type": "point3d", "point": "head", "target": [0, "x", 0]}]}'
    )
    assert main(["solve", str(f)]) == 2
    err = capsys.readouterr().err
    assert "bad.json" in err and "constraints[0]" in err and "Traceback" not in err
    assert main(["solve", str(tmp_path / "missing.json")]) == 2


def test_time_cap_is_reported_not_called_converged(ch, prior, poses):
    cs = points3d(ch, poses[0], TABLE1_POINTS)
    capped = Solver(ch, prior, SolveOptions(max_seconds=1e-6)).solve(cs)
    assert capped.time_limited and not capped.converged and capped.reason == "time limit"
    assert capped.to_dict()["time_limited"] is True
    free = Solver(ch, prior).solve(cs)
    assert not free.time_limited and free.energy < capped.energy


def test_cli_solve_options(ch, tmp_path, capsys, poses):
    f = tmp_path / "c.json"
    points3d(ch, poses[1], TABLE1_POINTS).save(f)
    assert main(["solve", str(f), "--max-seconds", "0.000001"]) == 0
    assert "stopped by the time cap" in capsys.readouterr().err
    assert main(["solve", str(f), "--starts", "0"]) == 2
    assert "--starts must be >= 1" in capsys.readouterr().err


def test_a_new_set_at_a_reused_address_is_recompiled(ch):
    """id() of a freed set is reused; the solver must not run the old constraints."""
    s = Solver(ch)
    pts = K.compile_points(ch, ["head"])
    for target in [(0.0, 1.6, 0.0), (1.0, 1.6, 0.0), (-1.0, 1.5, 0.3)]:
        cs = ConstraintSet(ch)
        cs.add(Point3D(point="head", target=target, sigma=0.01))
        x = s.solve(cs).x
        np.testing.assert_allclose(K.point_positions(ch, x, pts)[0], target, atol=1e-3)
        assert s.energy(cs, x)[0] < 1e-3
        del cs


def test_cold_starts_are_checked(ch):
    cs = ConstraintSet(ch)
    cs.add(Point3D(point="head", target=(0, 1.6, 0)))
    bad = np.zeros(ch.n_coords)
    bad[0] = np.nan
    with pytest.raises(ConstraintError, match="start0: a start pose"):
        Solver(ch).solve(cs, starts=[bad, np.zeros(ch.n_coords)])
    with pytest.raises(ConstraintError, match="start1"):
        Solver(ch).solve(cs, starts=[np.zeros(ch.n_coords), np.zeros(5)])
    with pytest.raises(ConstraintError, match="starts: empty"):
        Solver(ch).solve(cs, starts=[])


def test_cli_searches_depth_flips_unless_told_not_to(ch, tmp_path, capsys, poses):
    cs, _ = points2d(ch, poses[2], cam())
    f = tmp_path / "photo.json"
    cs.save(f)
    assert main(["solve", str(f), "--json", "-"]) == 0
    flips = json.loads(capsys.readouterr().out)
    assert main(["solve", str(f), "--json", "-", "--no-flips"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert "hypotheses" not in flips and "hypotheses" not in plain  # one pose asked, one given
    # the search's answer is the consensus of its minima; the lowest of them is at least
    # as low as the plain solve's
    assert flips["start"] == "consensus" and flips["energy"] >= flips["minimum_energy"]
    assert flips["minimum_energy"] <= plain["energy"] + 1e-9
    assert main(["solve", str(f), "--json", "-", "--lowest-energy"]) == 0
    lowest = json.loads(capsys.readouterr().out)
    assert lowest["start"] != "consensus" and "minimum_energy" not in lowest
    assert lowest["energy"] == pytest.approx(flips["minimum_energy"], rel=1e-6)
    assert main(["solve", str(f), "--hypotheses", "0"]) == 2
    assert "--hypotheses must be >= 1" in capsys.readouterr().err


def test_the_search_looks_at_4_px_and_answers_for_the_users_own_clicks(ch, prior, poses):
    # 2 px clicks: the thorough search finds its minima with the clicks at 4 px
    # (SolveOptions.search_sigma_px), then each is refined on the user's own set
    from core.body.proportions import Proportions
    from core.solve.click_sigma import loosened

    cs, _ = points2d(ch, poses[3], cam(), sigma=2.0)
    before = cs.to_dict()
    loose = loosened(cs, 4.0)
    assert [c.sigma for c in loose] == [4.0] * len(cs)
    assert loosened(cs, 2.0) is None and loosened(cs, None) is None
    for fit in (False, True):
        if fit:
            cs.set_proportions(Proportions.from_preset("adult", fit=True))
        # (the minima themselves: the consensus first answer is tested below)
        solver = Solver(ch, prior, SolveOptions(candidates=10, consensus_temperature=None))
        r = solver.solve(cs, hypotheses=3)
        assert cs.to_dict() == {
            **before,
            **({"proportions": cs.proportions.to_dict()} if fit else {}),
        }
        hyps = r.hypotheses or [r]
        energies = [h.energy for h in hyps]
        assert energies == sorted(energies) and r.energy == energies[0]
        for h in hyps:  # the energies are the user's set's (2 px), not the search's
            e, _ = solver.energy(cs, h.x, h.proportions)
            assert e == pytest.approx(h.energy, rel=1e-6, abs=1e-6)
        # and each is a minimum of the user's set: a warm solve from it gains nothing
        again = solver.solve(cs if not fit else _refit(cs, r.proportions), x0=r.x)
        assert again.energy >= r.energy - 1e-3 * abs(r.energy) - 1e-3


def test_a_search_answers_first_with_the_consensus_of_its_minima(ch, prior, poses):
    # SolveOptions.consensus_temperature: the lowest-energy minimum pulled towards the
    # energy-weighted mean of the hypotheses' joints; the other hypotheses unchanged
    from core.body.proportions import Proportions

    for i, fit in ((3, False), (3, True), (11, False)):
        cs, _ = points2d(ch, poses[i], cam(), sigma=2.0)
        if fit:
            cs.set_proportions(Proportions.from_preset("adult", fit=True))
        before = cs.to_dict()
        # (a generous time cap: both searches run to the end, so they find the same minima)
        opts = SolveOptions(candidates=10, max_seconds=60.0)
        plain = Solver(ch, prior, replace(opts, consensus_temperature=None))
        solver = Solver(ch, prior, opts)
        minima = plain.solve(cs, hypotheses=3)
        r = solver.solve(cs, hypotheses=3)
        assert cs.to_dict() == before  # the pull is on a copy
        assert len(minima.hypotheses) >= 2, "the test needs a pose with several minima"
        assert r.start == "consensus"
        assert np.array_equal(r.x, r.hypotheses[0].x)
        # the minimum it comes from is the plain search's first, and it is said
        assert np.allclose(r.minimum.x, minima.x) and r.minimum_energy == minima.energy
        assert r.to_dict()["minimum_energy"] == minima.energy
        for a, b in zip(r.hypotheses[1:], minima.hypotheses[1:], strict=True):
            assert np.allclose(a.x, b.x) and a.energy == b.energy and a.minimum is None
        # its energy is the user's own set's, above the minimum's; the clicks stay met
        e, _ = solver.energy(cs, r.x, r.proportions)
        assert e == pytest.approx(r.energy, rel=1e-6, abs=1e-6)
        assert r.energy >= minima.energy - 1e-6 * abs(minima.energy)
        body = r.character(ch)
        pts = [c for c in cs if c.kind == "point2d"]
        at = K.point_positions(body, r.x, K.compile_points(body, [c.point for c in pts]))
        got = cam().project(at)
        assert np.max(np.linalg.norm(got - [c.target for c in pts], axis=1)) < 8.0
        # a move of the pose, not a jump to another one: within the distinct-minimum
        # distance of the minimum, and different from it
        P = K.joint_positions(body, r.x)
        Q = K.joint_positions(r.minimum.character(ch), r.minimum.x)
        moved = np.linalg.norm(P - Q, axis=1).mean()
        assert 1e-4 < moved < SolveOptions().distinct_mpjpe
    # one pose asked: the lowest minimum, as before
    one = solver.solve(cs, hypotheses=1)
    assert one.minimum is None and one.start != "consensus"
    # without a photo (3D points only) the pull is towards the mean itself
    cs3 = ConstraintSet(ch)
    P = K.point_positions(ch, poses[3], K.compile_points(ch, ["head", "left_wrist", "right_ankle"]))
    for n, t in zip(["head", "left_wrist", "right_ankle"], P, strict=True):
        cs3.add(Point3D(point=n, target=t, sigma=0.05))
    r3 = solver.solve(cs3, hypotheses=3)
    assert len(r3.hypotheses) >= 2  # three points leave much free: several minima
    assert r3.start == "consensus" and r3.energy >= r3.minimum_energy - 1e-6


def _refit(cs, p):
    from core.solve.figure import with_proportions

    return with_proportions(cs, p.with_fit(True))


def test_a_detectors_points_keep_their_own_sigma_in_the_search(ch, poses):
    from core.photo.detect import SOURCE
    from core.solve.click_sigma import loosened
    from core.solve.constraints import DETECT_SOURCE

    assert DETECT_SOURCE == SOURCE
    cs, _ = points2d(ch, poses[3], cam(), sigma=2.0)
    for c in list(cs)[:5]:
        cs.update(c.id, source=DETECT_SOURCE)
    loose = loosened(cs, 4.0)
    assert [c.sigma for c in loose] == [2.0] * 5 + [4.0] * (len(cs) - 5)
    for c in list(cs)[5:]:
        cs.update(c.id, source=DETECT_SOURCE)
    assert loosened(cs, 4.0) is None
    # nor with the search's share of the person's size: their sigma is their own
    cs2, _ = points2d(ch, poses[3], cam(), sigma=None)
    for c in list(cs2)[:5]:
        cs2.update(c.id, source=DETECT_SOURCE)
    loose = loosened(cs2, 4.0, {"photo": 9.0})
    assert [c.sigma for c in loose][:5] == [None] * 5
    assert [c.sigma for c in loose][5:] == [9.0] * (len(cs2) - 5)


def test_proportions_within_rounding_of_the_standard_solve_on_the_standard_figure(ch, prior, poses):
    # a fit can end with every scale within 1e-12 of 1 but not exactly 1: that figure is
    # the standard one (scaled_character gives it back), and the solver must not keep
    # making a solver for it (RecursionError in Solver.energy before)
    from core.body.proportions import Proportions

    near = Proportions("adult", {**Proportions().scales, "height": 1.0 + 8e-13}, fit=True)
    assert near.is_standard and near.key() != Proportions().key()
    cs, _ = points2d(ch, poses[3], cam(), sigma=2.0)
    cs.set_proportions(near)
    for p in (prior, None):
        solver = Solver(ch, p)
        assert solver.figure(near) is solver.figure()
        e, terms = solver.energy(cs, poses[3], near)
        assert np.isfinite(e) and "point2d" in terms
        assert np.isfinite(solver.solve(cs, x0=poses[3]).energy)


def test_clicks_without_a_sigma_are_searched_at_the_persons_misfit(ch, prior, poses):
    # core.solve.click_sigma: a cold solve of clicks that have no sigma of their own ranks
    # its minima with them at the misfit (a multiple of the lowest minimum's residuals,
    # between 4 px and 3% of the person), then pulls its answer onto them; clicks with a
    # sigma of their own (the user's 2 px) are searched as before
    rng = np.random.default_rng(4)
    auto, y = points2d(ch, poses[2], cam(), sigma=None)
    for c in auto:  # a body that is not the character: every click 6 px off
        auto.update(c.id, target=tuple(np.asarray(c.target) + rng.normal(0, 6.0, 2)))
    own = auto.copy()
    for c in own:
        own.update(c.id, sigma=2.0)
    solver = Solver(ch, prior, SolveOptions(candidates=4))
    for n in (1, 3):
        ra, ro = solver.solve(auto, hypotheses=n), solver.solve(own, hypotheses=n)
        assert ro.search_sigma_px is None and "search_sigma_px" not in ro.to_dict()
        size = np.ptp(np.array([c.target for c in auto]), axis=0).max()
        s = ra.search_sigma_px["photo"]
        assert 4.0 <= s <= 0.03 * size + 1e-9 and ra.to_dict()["search_sigma_px"] == {"photo": s}
        # the answer is pulled onto the clicks (at their own 2 px) from the minimum
        pts, T = K.compile_points(ch, list(PHOTO_JOINTS)), np.array([c.target for c in auto])
        off = [
            float(
                np.median(np.linalg.norm(cam().project(K.point_positions(ch, x, pts)) - T, axis=1))
            )
            for x in (ra.x, ra.minimum.x)
        ]
        assert ra.start == "consensus" and ra.minimum.search_sigma_px == ra.search_sigma_px
        assert off[0] < off[1] and off[0] < 8.0
        assert ra.energy == pytest.approx(solver.energy(auto, ra.x)[0])  # scored on the set
        if n > 1:  # the alternatives refined onto the clicks too
            assert len(ra.hypotheses) >= 2 and ra.hypotheses[1].search_sigma_px is None
    # without the consensus (posetrace solve --lowest-energy) the lowest minimum alone is
    # pulled onto the clicks, and the alternatives stay
    low = Solver(ch, prior, SolveOptions(candidates=4, consensus_temperature=None))
    r = low.solve(auto, hypotheses=3)
    assert r.minimum is not None and len(r.hypotheses) >= 2
    assert r.energy == pytest.approx(low.energy(auto, r.x)[0])
