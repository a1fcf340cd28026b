"""``posetrace train``, ``train-grid`` and ``sample`` on a tiny synthetic pose
database (no raw data), and the shipped default prior.

Bad input exits with status 2 and one line naming the problem; Ctrl-C keeps the last
completed EM iteration and exits 130.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

import core.cli.train as train_cmd
from core.body import kinematics as K
from core.body.placement import FOOT_POINTS
from core.cli.main import main
from core.data.dataset import PoseDatabase
from core.mocap.bvh import read_bvh
from core.prior import load_prior
from core.prior.features import layout_for, pose_features
from core.prior.mfa import MFA
from core.prior.sample import sample_poses, upright_rotation
from core.resources import DEFAULT_PRIOR, resource_path
from core.training.train import portable_path, sidecar_path

#: (subject, poses) of each synthetic clip; 02 is a test subject (core.data.dataset).
CLIPS = (("01", 150), ("03", 150), ("02", 100))


def make_db(ch, rng, clips=CLIPS) -> PoseDatabase:
    """Random poses inside the joint limits around the neutral pose, standing roughly
    upright, a few clips per subject."""
    D = ch.n_coords
    n = sum(c for _, c in clips)
    q = ch.clip_to_limits(0.25 * rng.standard_normal((n, D)))
    root = np.zeros((n, 6))
    root[:, 1] = 0.9
    root[:, 3:6] = 0.1 * rng.standard_normal((n, 3))
    clip = np.concatenate([np.full(c, i) for i, (_, c) in enumerate(clips)])
    frame = np.concatenate([np.arange(c) for _, c in clips])
    return PoseDatabase(
        poses=q,
        root=root,
        clip=clip,
        frame=frame,
        clip_names=np.array([f"{s}/{s}_{i:02d}.amc" for i, (s, _) in enumerate(clips)]),
        clip_subjects=np.array([s for s, _ in clips]),
        clip_formats=np.array(["amc"] * len(clips)),
        clip_source_fps=np.full(len(clips), 120.0),
        fps=30.0,
        coordinate_names=np.array(ch.coord_names),
        provenance={"source": "synthetic"},
    )


@pytest.fixture(scope="module")
def db_path(ch, tmp_path_factory):
    p = tmp_path_factory.mktemp("db") / "poses.npz"
    make_db(ch, np.random.default_rng(5)).save(p)
    return p


@pytest.fixture(scope="module")
def tiny_model(db_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "tiny.npz"
    code = main(["train", str(db_path), "-o", str(out), "--components", "3", "--factors", "2",
                 "--iters", "4"])  # fmt: skip
    assert code == 0
    return out


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# --- train ------------------------------------------------------------------------------


def test_train_writes_model_and_sidecar(ch, db_path, tiny_model):
    m = load_prior(tiny_model)
    assert isinstance(m, MFA)
    assert (m.n_components, m.n_factors, m.n_features_in_) == (3, 2, ch.n_coords)
    info = json.loads(sidecar_path(tiny_model).read_text())
    assert info["data"]["source"] == portable_path(db_path)  # no machine's absolute folders
    assert info["data"]["frames"] == 400 and info["data"]["fps"] == 30.0
    assert info["split"] == {
        "train_poses": 300,
        "test_poses": 100,
        "train_subjects": ["01", "03"],
        "test_subjects": ["02"],
    }
    assert (info["n_components"], info["n_factors"]) == (3, 2)
    assert info["features"] == "q" and info["psi"] == "per-component"  # the default
    assert info["iterations"] == m.n_iter_ <= 4
    assert info["interrupted"] is False and isinstance(info["converged"], bool)
    # the held-out score is the model's score of the test subjects' poses
    db = PoseDatabase.load(db_path)
    test = db.poses[db.subjects == "02"]
    assert info["heldout_loglik_per_pose"] == pytest.approx(m.score(test), abs=1e-3)
    assert info["train_loglik_per_pose"] > info["heldout_loglik_per_pose"] - 50
    assert info["training_seconds"] >= 0 and info["seconds_per_iteration"] >= 0
    assert info["posetrace_version"] and info["date"]
    assert info["model_bytes"] == tiny_model.stat().st_size
    assert info["model_sha256"] == hashlib.sha256(tiny_model.read_bytes()).hexdigest()


def test_train_shared_psi_option(db_path, tmp_path, capsys):
    out = tmp_path / "shared.npz"
    code, _, err = run(capsys, "train", db_path, "-o", out, "--components", 2, "--factors", 2,
                       "--iters", 2, "--psi", "shared")  # fmt: skip
    assert code == 0, err
    assert load_prior(out).shared_psi
    assert json.loads(sidecar_path(out).read_text())["psi"] == "shared"


def test_train_up_features_and_per_component_psi(ch, db_path, tmp_path, capsys):
    out = tmp_path / "up.npz"
    code, _, err = run(capsys, "train", db_path, "-o", out, "--components", 2, "--factors", 2,
                       "--iters", 3, "--features", "q+up", "--per-component-psi",
                       "--note", "why")  # fmt: skip
    assert code == 0, err
    m = load_prior(out)
    assert m.n_features_in_ == ch.n_coords + 3 and layout_for(ch, m.n_features_in_) == "q+up"
    assert m.psi_.shape == (2, ch.n_coords + 3)
    info = json.loads(sidecar_path(out).read_text())
    assert info["features"] == "q+up" and info["psi"] == "per-component"
    assert info["n_features"] == ch.n_coords + 3 and info["note"] == "why"
    db = PoseDatabase.load(db_path)
    F = pose_features(db.pose_vectors[db.subjects == "02"], "q+up")
    assert info["heldout_loglik_per_pose"] == pytest.approx(m.score(F), abs=1e-3)


def test_train_from_mocap_folder(ch, tmp_path, capsys, monkeypatch):
    import synth

    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path / "cache"))
    rng = np.random.default_rng(7)
    for subject in ("77", "02"):
        d = tmp_path / "mocap" / subject
        d.mkdir(parents=True)
        (d / f"{subject}.asf").write_text(synth.character_asf(ch))
        X = synth.random_poses(ch, rng, 40, spread=0.3)
        (d / f"{subject}_01.amc").write_text(synth.character_amc(ch, X))
    out = tmp_path / "m.npz"
    code, _, err = run(capsys, "train", tmp_path / "mocap", "-o", out, "--fps", 120,
                       "--components", 2, "--factors", 2, "--iters", 3)  # fmt: skip
    assert code == 0, err
    info = json.loads(sidecar_path(out).read_text())
    assert info["data"]["source"] == portable_path(tmp_path / "mocap")
    assert info["data"]["fps"] == 120.0
    assert info["split"]["train_subjects"] == ["77"] and info["split"]["test_subjects"] == ["02"]
    assert info["split"]["train_poses"] + info["split"]["test_poses"] == info["data"]["frames"]
    assert list((tmp_path / "cache").glob("poses-*.npz"))  # built once, cached


def test_ctrl_c_keeps_last_completed_iteration(db_path, tmp_path, capsys, monkeypatch):
    def interrupt(bar, it, ll, seconds):
        if it == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(train_cmd, "_iteration", interrupt)
    out = tmp_path / "cut.npz"
    code, _, err = run(capsys, "train", db_path, "-o", out, "--components", 3, "--factors", 2,
                       "--iters", 50, "--seed", 1)  # fmt: skip
    assert code == 130
    assert "interrupted" in err and "(2)" in err
    m = load_prior(out)
    assert m.n_iter_ == 2 and m.interrupted_
    assert len(m.log_likelihood_history_) == 2
    info = json.loads(sidecar_path(out).read_text())
    assert info["iterations"] == 2 and info["interrupted"] is True and info["converged"] is False
    assert np.isfinite(info["heldout_loglik_per_pose"])


def test_ctrl_c_before_first_iteration_saves_nothing(db_path, tmp_path, capsys, monkeypatch):
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(MFA, "_initialise", boom)
    out = tmp_path / "none.npz"
    code, _, err = run(capsys, "train", db_path, "-o", out, "--components", 3)
    assert code == 130
    assert "nothing saved" in err
    assert not out.exists() and not sidecar_path(out).exists()


def test_missing_file_exits_2(tmp_path, capsys):
    missing = tmp_path / "nope.npz"
    code, _, err = run(capsys, "train", missing, "-o", tmp_path / "m.npz")
    assert code == 2
    assert "nope.npz" in err and "no such file" in err
    assert len(err.strip().splitlines()) == 1


def test_nan_rows_exit_2(ch, tmp_path, capsys):
    db = make_db(ch, np.random.default_rng(1))
    db.poses[17, 4] = np.nan
    p = tmp_path / "nan.npz"
    db.save(p)
    code, _, err = run(capsys, "train", p, "-o", tmp_path / "m.npz", "--components", 3)
    assert code == 2
    assert "nan.npz" in err and "NaN" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.npz").exists()


def test_fewer_poses_than_components_exits_2(db_path, tmp_path, capsys):
    code, _, err = run(capsys, "train", db_path, "-o", tmp_path / "m.npz", "--components", 301)
    assert code == 2
    assert "300 training poses" in err and "301 components" in err
    assert not (tmp_path / "m.npz").exists()


def test_only_test_subjects_exits_2(ch, tmp_path, capsys):
    p = tmp_path / "test_only.npz"
    make_db(ch, np.random.default_rng(2), clips=(("02", 50), ("13", 50))).save(p)
    code, _, err = run(capsys, "train", p, "-o", tmp_path / "m.npz", "--components", 3)
    assert code == 2 and "no training poses" in err


def test_other_character_exits_2(ch, tmp_path, capsys):
    db = make_db(ch, np.random.default_rng(3))
    db.poses = db.poses[:, :-2]
    db.coordinate_names = db.coordinate_names[:-2]
    p = tmp_path / "other.npz"
    db.save(p)
    code, _, err = run(capsys, "train", p, "-o", tmp_path / "m.npz", "--components", 3)
    assert code == 2 and f"{ch.n_coords - 2} joint coordinates" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--components", "0"], "--components must be >= 1"),
        (["--factors", "0"], "--factors must be >= 1"),
        (["--iters", "0"], "--iters must be >= 1"),
    ],
)
def test_bad_options_exit_2(db_path, tmp_path, capsys, args, message):
    code, _, err = run(capsys, "train", db_path, "-o", tmp_path / "m.npz", *args)
    assert code == 2 and message in err


def test_output_must_be_npz(db_path, tmp_path, capsys):
    code, _, err = run(capsys, "train", db_path, "-o", tmp_path / "m.bin", "--components", 3)
    assert code == 2 and "must end in .npz" in err


# --- grid -------------------------------------------------------------------------------


def test_grid_prints_table_and_reuses_models(db_path, tmp_path, capsys):
    argv = ["train-grid", db_path, "--out-dir", tmp_path / "g", "--components", 2, 3,
            "--factors", 2, "--iters", 3, "--json", tmp_path / "g.json"]  # fmt: skip
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    rows = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(rows) == 3  # header + 2 models
    assert rows[1].startswith("| 2 | 2 | q | shared |")
    assert len(list((tmp_path / "g").glob("*.npz"))) == 2
    data = json.loads((tmp_path / "g.json").read_text())
    assert [r["info"]["n_components"] for r in data] == [2, 3]
    code, out2, err = run(capsys, *argv)
    assert code == 0 and err.count("reusing") == 2
    assert out2 == out
    # a damaged sidecar (a hand edit, a cut write) is fitted again, not a KeyError later
    side = sorted((tmp_path / "g").glob("*.json"))[0]
    info = json.loads(side.read_text())
    info["recon"] = [1, 2]
    side.write_text(json.dumps(info))
    code, out3, err = run(capsys, *argv)
    assert code == 0 and "Traceback" not in err
    assert (
        f"not reusing {side.with_suffix('.npz').name}: {side}: field 'recon': expected dict" in err
    )
    assert err.count("fitting") == 1 and err.count("posetrace: reusing") == 1


# --- sample -----------------------------------------------------------------------------


def test_sample_writes_bvh_and_png(ch, tiny_model, tmp_path, capsys):
    import cv2

    bvh, png = tmp_path / "s.bvh", tmp_path / "s.png"
    code, _, err = run(capsys, "sample", "--model", tiny_model, "-n", 6, "-o", bvh, "--png", png,
                       "--seed", 3)  # fmt: skip
    assert code == 0, err
    motion = read_bvh(bvh)
    assert motion.num_frames == 6
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100


def test_sample_poses_stand_on_the_floor_within_limits(ch, tiny_model):
    prior = load_prior(tiny_model)
    s = sample_poses(prior, ch, 8, random_state=0)
    assert s.X.shape == (8, ch.n_pose) and s.layout == "q"
    q = s.X[:, 6:]
    assert np.all(q >= ch.lower - 1e-12) and np.all(q <= ch.upper + 1e-12)
    pts = K.compile_points(ch, list(FOOT_POINTS))
    for x in s.X:
        assert min(K.point_positions(ch, x, pts)[:, 1]) == pytest.approx(0.0, abs=1e-9)
        assert x[0] == 0.0 and x[2] == 0.0
    np.testing.assert_allclose(s.X[:, 3:6], 0.0)  # layout q: upright root
    again = sample_poses(prior, ch, 8, random_state=0)
    np.testing.assert_array_equal(again.X, s.X)


def test_upright_rotation_matches_up_vector():
    rng = np.random.default_rng(0)
    u = rng.standard_normal((20, 3))
    u[0] = [0, 1, 0]
    u[1] = [0, -1, 0]  # upside down: any rotation by pi about a horizontal axis
    from core.geometry.rotations import rotvec_to_matrix

    R = rotvec_to_matrix(upright_rotation(u))
    got = np.einsum("nji,j->ni", R, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(got, u / np.linalg.norm(u, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(upright_rotation(u[:1]), 0.0, atol=1e-12)


def test_sample_bad_inputs_exit_2(ch, tiny_model, tmp_path, capsys):
    code, _, err = run(capsys, "sample", "--model", tiny_model, "-n", 0, "-o", tmp_path / "s.bvh")
    assert code == 2 and "-n must be >= 1" in err
    code, _, err = run(capsys, "sample", "--model", tmp_path / "x.npz", "-o", tmp_path / "s.bvh")
    assert code == 2 and "x.npz" in err
    # a prior over another number of coordinates does not fit the character
    other = MFA(n_components=2, n_factors=2, max_iter=2, random_state=0)
    other.fit(np.random.default_rng(0).standard_normal((50, ch.n_coords + 1)))
    other.save(tmp_path / "other.npz")
    code, _, err = run(
        capsys, "sample", "--model", tmp_path / "other.npz", "-o", tmp_path / "s.bvh"
    )
    assert code == 2 and "does not fit this character" in err
    assert not (tmp_path / "s.bvh").exists()


# --- the shipped prior ------------------------------------------------------------------


def test_shipped_prior_matches_its_sidecar_and_the_character(ch):
    path = resource_path(DEFAULT_PRIOR)
    side = sidecar_path(path)
    if not path.is_file() or not side.is_file():
        pytest.fail(f"shipped prior or its sidecar missing: {path}, {side}")
    m = load_prior(path)
    info = json.loads(side.read_text())
    assert isinstance(m, MFA)
    assert (m.n_components, m.n_factors) == (info["n_components"], info["n_factors"])
    assert layout_for(ch, m.n_features_in_) == info["features"]
    assert m.shared_psi == (info["psi"] == "shared")
    assert info["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert path.stat().st_size < 1_000_000  # shipped in the package: keep it small
    assert set(info["split"]["test_subjects"]).isdisjoint(info["split"]["train_subjects"])


def test_shipped_prior_samples_within_limits(ch):
    m = load_prior(resource_path(DEFAULT_PRIOR))
    s = sample_poses(m, ch, 50, random_state=0)
    assert np.isfinite(s.energy).all()
    # most samples of a prior trained on real poses lie inside the learnt limit boxes
    assert (s.clipped == 0).mean() > 0.5


def test_grid_over_seeds_and_bad_grid_options(db_path, tmp_path, capsys):
    code, out, err = run(capsys, "train-grid", db_path, "--out-dir", tmp_path / "g",
                         "--components", 2, "--factors", 2, "--iters", 2, "--seed", 0, 1)  # fmt: skip
    assert code == 0, err
    assert "| seed |" in out.splitlines()[0]
    assert len(list((tmp_path / "g").glob("*-s[01].npz"))) == 2
    code, _, err = run(capsys, "train-grid", db_path, "--out-dir", tmp_path / "g",
                       "--psi-floor", 0)  # fmt: skip
    assert code == 2 and "--psi-floor must be" in err


# --- grid with validation subjects (model selection without the test set) ----------------

#: 05 is a training subject held out for validation; 02 is a test subject.
VAL_CLIPS = (("01", 150), ("03", 150), ("05", 80), ("05", 40), ("02", 100))


def test_grid_validation_subjects_hold_out_training_subjects_and_drop_test(
    ch, tmp_path, capsys, monkeypatch
):
    import core.evaluation.evaluate

    db = make_db(ch, np.random.default_rng(11), clips=VAL_CLIPS)
    p = tmp_path / "val.npz"
    db.save(p)
    seen: list[np.ndarray] = []

    def fake_table1(cfg, ch, X, methods, starts):  # records which poses are reconstructed
        seen.append(X[0].copy())
        return {"IK": {"mean_cm": 2.0}, "MFA": {"mean_cm": 1.0, "median_ms": 1.0}}

    monkeypatch.setattr(core.evaluation.evaluate, "table1", fake_table1)
    argv = ["train-grid", p, "--out-dir", tmp_path / "g", "--components", 2, "--factors", 2,
            "--iters", 3, "--recon", 500, "--validation-subjects", "05"]  # fmt: skip
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert "| validation LL/pose |" in out.splitlines()[0]
    (side,) = (tmp_path / "g").glob("*.json")
    info = json.loads(side.read_text())
    assert info["split"] == {
        "heldout": "validation",
        "train_poses": 300,
        "validation_poses": 120,
        "train_subjects": ["01", "03"],
        "validation_subjects": ["05"],
        "test_poses_excluded": 100,
        "test_subjects_excluded": ["02"],
    }
    m = load_prior(side.with_suffix(".npz"))
    db = PoseDatabase.load(p)  # as stored (float32)
    val = db.pose_vectors[db.subjects == "05"]
    assert info["heldout_loglik_per_pose"] == pytest.approx(
        m.score(pose_features(val, "q")), abs=1e-3
    )
    assert list(info["heldout_loglik_per_subject"]) == ["05"]
    # the reconstruction ran on every validation pose (500 asked, 120 exist), none other
    (recon,) = info["recon"].values()
    assert recon["n_test"] == 120 and len(seen) == 120
    assert {tuple(r) for r in np.array(seen)} == {tuple(r) for r in val}
    # a rerun reuses the model and the cached reconstruction; the plain grid does not
    code, out2, err = run(capsys, *argv)
    assert code == 0 and err.count("reusing") == 1 and len(seen) == 120 and out2 == out
    code, _, err = run(capsys, *argv[:-2])
    assert code == 0 and "reusing" not in err


@pytest.mark.parametrize(
    "subjects, message",
    [
        (["02"], "02 is a test subject"),
        (["05", "99"], "no poses of subject '99'"),
        (["01", "03", "05"], "no training poses left"),
    ],
)
def test_grid_bad_validation_subjects_exit_2(ch, tmp_path, capsys, subjects, message):
    p = tmp_path / "val.npz"
    make_db(ch, np.random.default_rng(12), clips=VAL_CLIPS).save(p)
    code, _, err = run(capsys, "train-grid", p, "--out-dir", tmp_path / "g", "--components", 2,
                       "--factors", 2, "--iters", 2, "--validation-subjects", *subjects)  # fmt: skip
    assert code == 2 and message in err
    assert len(err.strip().splitlines()) == 1
    assert not list((tmp_path / "g").glob("*.npz"))
