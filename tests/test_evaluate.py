"""The evaluation protocols (core.evaluation.evaluate) on a small synthetic database: the error
measures, the Table-1 and photo protocols end to end, and the markdown report."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.body import kinematics as K
from core.data.dataset import PoseDatabase
from core.evaluation import evaluate as E
from core.prior import load_prior
from core.prior.sample import sample_poses
from core.resources import DEFAULT_PRIOR, resource_path


def test_pa_mpjpe_ignores_a_similarity_transform(ch):
    rng = np.random.default_rng(0)
    x = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, 2, random_state=1).X
    P, Q = K.joint_positions(ch, x[0]), K.joint_positions(ch, x[1])
    R = Rotation.random(random_state=3).as_matrix()
    moved = 1.7 * P @ R.T + rng.normal(size=3)
    assert E.pa_mpjpe(moved, P) < 1e-9
    assert E.mpjpe(moved, P) > 0.1  # the plain error sees the transform
    assert E.pa_mpjpe(Q, P) > 0.01  # and a different pose stays different
    assert E.mpjpe(P, P) == 0.0


def _database(ch, n: int = 400) -> PoseDatabase:
    """Prior samples split into a training subject and test subject 02."""
    s = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, n, random_state=0)
    half = n // 2
    return PoseDatabase(
        poses=s.X[:, 6:],
        root=s.X[:, :6],
        clip=np.r_[np.zeros(half, int), np.ones(n - half, int)],
        frame=np.r_[np.arange(half), np.arange(n - half)],
        clip_names=np.array(["99_01", "02_01"]),
        clip_subjects=np.array(["99", "02"]),
        clip_formats=np.array(["amc", "amc"]),
        clip_source_fps=np.array([120.0, 120.0]),
        fps=30.0,
        coordinate_names=np.array(ch.coord_names, dtype=str),
    )


def _subject(ch):
    """Subject 02's own skeleton for the honest case: the character with shorter legs."""
    from dataclasses import replace

    joints = [
        replace(jt, bone=jt.bone * (0.92 if jt.name[1:] in ("femur", "tibia") else 1.0))
        for jt in ch.joints
    ]
    by = {jt.name: jt for jt in joints}
    joints = [
        replace(jt, offset=by[ch.joints[jt.parent].name].bone.copy()) if jt.parent >= 0 else jt
        for jt in joints
    ]
    return type(ch)(joints, ch.lower, ch.upper, {})


def test_run_reports_every_method_and_protocol(ch, tmp_path, monkeypatch):
    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path))
    cfg = E.EvalConfig(
        n_test=3,
        sizes=("full",),
        methods=("IK", "PPCA", "MFA"),
        mfa_components=3,
        mfa_factors=2,
        max_iterations=200,
    )
    res = E.run(cfg, ch, _database(ch), skeletons={"02": _subject(ch)})
    for protocol in ("photo", "photo_ideal"):
        assert set(res[protocol]) == {"IK", "PPCA", "MFA"}
    assert set(res["table1"]["full"]) == {"IK", "PPCA", "MFA"}
    for m, v in res["details"]["table1"]["full"].items():
        assert v["n"] == 3 and np.isfinite(v["mean_cm"]) and v["mean_cm"] >= 0, m
        assert 0.0 <= v["limit_violations"] <= 1.0 and 0.0 <= v["time_limited"] <= 1.0
        assert 0.0 <= v["converged"] <= 1.0
    for m, v in res["details"]["photo_ideal"].items():
        # 14 exact clicks at 1 px sigma: every method reprojects within a few pixels
        assert v["reprojection_px"] < 5.0, m
    # the honest case: the subject's skeleton, noisy clicks, the default camera
    for m, v in res["details"]["photo"].items():
        assert v["n"] == 3 and v["mean_cm"] > 0 and set(v["by_subject_cm"]) == {"02"}, m
        assert 0 <= v["converged"] <= 1 and v["iterations_max"] <= 200
    assert 0 < res["photo_floor_cm"] < min(res["photo"].values()) + 1e-9
    ph = res["photo_hypotheses"]
    assert {"first_cm", "best_of_3_cm"} <= set(ph) and ph["starts"] == 10
    assert ph["best_of_3_cm"] <= ph["first_cm"] + 1e-9  # the best is never worse
    # the first answer is the consensus of the minima; the lowest-energy one beside it
    assert ph["lowest_energy_cm"] > 0 and len(ph["lowest_energy_errors_cm"]) == 3
    # every method with the same starts and the depth flips, and its MFA / IK
    ds = res["photo_depth_search"]
    assert set(ds) == {"IK", "PPCA", "MFA"}
    assert all(v["first_cm"] > 0 and v["lowest_energy_cm"] > 0 for v in ds.values())
    assert res["photo_depth_search_mfa_ik_ratio"]["mean_cm"] == pytest.approx(
        ds["MFA"]["first_cm"] / ds["IK"]["first_cm"], abs=1e-3
    )
    assert res["details"]["photo_depth_search"]["MFA"]["n"] == 3
    # posetrace solve's search fits the proportions: its floor (the shorter legs fitted)
    # is below the standard figure's
    assert ph["fit_proportions"] is True and 0 < ph["floor_cm"] < res["photo_floor_cm"]
    assert res["photo_config"]["subjects"] == ["02"] and res["photo_config"]["n_test"] == 3
    assert res["config"]["test_subjects"] == ["02"] and res["config"]["starts_refined"] == 3
    assert len(res["details"]["table1"]["full"]["MFA"]["per_joint_cm"]) == len(ch.joints)
    assert res["nearest_training_pose_cm"]["mean"] > 0
    ph = res["photo_ideal_hypotheses"]["MFA"]
    assert ph["n"] == 3 and 1 <= ph["mean_hypotheses_found"] <= 3
    assert ph["best_of_n_mean_cm"] <= ph["first_mean_cm"] + 1e-9
    assert 0 <= ph["first_is_best"] <= 1
    assert res["config"]["train_poses"] == 200
    assert res["mfa_ik_ratio_full"] == pytest.approx(
        res["table1"]["full"]["MFA"] / res["table1"]["full"]["IK"], abs=1e-3
    )
    # the mismatch case: the same poses of a person who is not the character
    mis = res["photo_mismatch"]
    assert set(mis) == {"IK", "PPCA", "MFA"} and res["details"]["photo_mismatch"]["MFA"]["n"] == 3
    assert res["photo_mismatch_floor_cm"] > res["photo_floor_cm"]
    tp = res["photo_mismatch_true_pose"]
    assert tp["floor_cm"] == res["photo_mismatch_floor_cm"] and tp["reprojection_px"] > 0
    assert tp["reprojection_exact_px"] > res["photo_true_pose"]["reprojection_exact_px"]
    assert {"first_cm", "best_of_3_cm"} <= set(res["photo_mismatch_hypotheses"])
    assert res["photo_mismatch_config"]["mismatch"]["system_scale"] == 1.6
    md = E.markdown(res).splitlines()
    assert md[0].startswith("| method |") and len(md) == 2 + 3 + 1 + 2 + 3 + 3 + 1 + 6
    table1, honest, cases = md[: 2 + 3], md[6:15], md[16:]
    assert all(row.count("|") == table1[0].count("|") for row in table1)
    assert all(row.count("|") == honest[0].count("|") for row in honest)
    assert [row.split("|")[1].strip() for row in cases[2:]] == ["ideal", "honest", "mismatch"]
    # without skeletons only the ideal case runs; the fitted priors are cached: a second
    # run refits nothing and gives the same numbers
    again = E.run(cfg, ch, _database(ch))
    assert again["table1"] == res["table1"] and again["photo"] == {}
    assert again["photo_ideal"] == res["photo_ideal"]


def test_validation_mode_holds_out_the_validation_subjects(ch, tmp_path, monkeypatch):
    db = _database(ch)
    db.clip_subjects = np.array(["16", "02"])
    train, test = E.split_poses(E.EvalConfig(validation=True), db)
    assert set(db.subjects[test]) == {"16"} and len(train) == 0  # 02 is a test subject
    train, test = E.split_poses(E.EvalConfig(), db)
    assert set(db.subjects[test]) == {"02"} and set(db.subjects[train]) == {"16"}


def test_eval_cli_rejects_a_bad_test_count_and_a_missing_database(tmp_path, capsys):
    from core.cli.main import main

    assert main(["eval", "--quick", "--n-test", "0"]) == 2
    assert "--n-test must be >= 1" in capsys.readouterr().err
    assert main(["eval", "--quick", "--starts", "0"]) == 2
    assert "--starts must be >= 1" in capsys.readouterr().err
    assert main(["eval", "--quick", "--data", str(tmp_path / "nope.npz")]) == 2
    assert "nope.npz: no such file or folder" in capsys.readouterr().err


def test_nearest_training_pose_matches_brute_force(ch):
    s = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, 60, random_state=4).X
    train, test = s[:50, 6:], s[50:, 6:]

    def joints(Q):
        X = np.zeros((len(Q), ch.n_pose))
        X[:, 6:] = Q
        return K.forward_batch(ch, X)

    Jt, Jq = joints(train), joints(test)
    # the nearest training pose by summed squared joint distance, then its mean distance
    brute = []
    for q in Jq:
        i = int(np.argmin(((Jt - q) ** 2).sum(axis=(1, 2))))
        brute.append(100 * np.linalg.norm(Jt[i] - q, axis=1).mean())
    got = E.nearest_training_pose_cm(ch, train, test, chunk=7)  # several chunks
    np.testing.assert_allclose(got, brute, rtol=1e-9)
    assert np.all(got > 0)
    np.testing.assert_allclose(E.nearest_training_pose_cm(ch, train, train[:5]), 0, atol=1e-9)


def test_the_honest_example_draws_the_best_median_and_worst_case(ch, tmp_path):
    import cv2

    from core.evaluation.examples import honest_example

    prior = load_prior(resource_path(DEFAULT_PRIOR))
    f = tmp_path / "honest.png"
    out = honest_example(str(f), ch, _database(ch), prior, {"02": _subject(ch)}, n_candidates=3)
    assert [c["which"] for c in out["cases"]] == ["best", "median", "worst"]
    errs = [c["pa_mpjpe_cm"] for c in out["cases"]]
    assert errs == sorted(errs) and errs[0] > 0 and out["candidates_pa_mpjpe_cm"][0] == errs[0]
    assert all(0 <= c["floor_cm"] < 5 for c in out["cases"])
    img = cv2.imread(str(f))
    assert img.shape == (2 * 420, 3 * 360, 3)
    for col in range(3):  # each column has a drawn photo view and side view
        for row in range(2):
            cell = img[row * 420 : (row + 1) * 420, col * 360 : (col + 1) * 360]
            assert (cell.min(axis=2) < 200).mean() > 0.01, (row, col)


def test_the_honest_case_variants_of_the_command_line():
    from argparse import Namespace

    from core.cli.solve import _honest_variant
    from core.errors import DatasetError

    base = E.EvalConfig()
    # the window's clicks: no sigma of their own (the answer's 2 px, the search's misfit)
    assert base.honest.sigma_px is None and not base.honest.fit_proportions
    assert base.honest.solve_fit_proportions and base.upright is None
    a = Namespace(
        click_sigma=6.0,
        fit_proportions=False,
        click_loss="cauchy",
        loss_scale=5.0,
        upright=True,
        ground=False,
        solver_camera="focal",
        photo_hypotheses=1,
    )
    cfg = _honest_variant(base, a)
    h = cfg.honest
    assert (h.sigma_px, h.loss, h.loss_scale, h.camera) == (6.0, "cauchy", 5.0, "focal")
    assert not h.fit_proportions and not h.solve_fit_proportions
    assert cfg.upright is not None and cfg.ground is None and cfg.photo_hypotheses == 1
    assert E._scene(cfg, E._options(cfg)).upright is cfg.upright
    assert cfg.solver == {} and _honest_variant(base, Namespace(mismatch=False)).mismatch is False
    fixed = _honest_variant(base, Namespace(search_sigma="fixed"))
    assert (
        fixed.solver == E.FIXED_SEARCH_SIGMA and E.thorough_options(fixed).search_answer == "refine"
    )
    assert E._options(fixed).search_sigma_misfit is None and E._options(cfg).search_sigma_misfit
    with pytest.raises(DatasetError, match="--photo-hypotheses"):
        _honest_variant(base, Namespace(photo_hypotheses=0))
