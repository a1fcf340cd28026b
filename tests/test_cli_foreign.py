"""Foreign BVH through the commands: data stats/build/inspect/write-foreign, convert,
train and eval --test-data, with --map and --rest-frame, and their bad inputs."""

from __future__ import annotations

import json
import tarfile

import numpy as np
import pytest
from test_foreign_bvh import custom_map, custom_skeleton, mixamo, share_chain, unreal, upright_poses

from core.body.kinematics import forward_batch
from core.cli.main import main
from core.data.dataset import PoseDatabase, stats
from core.evaluation import evaluate as E
from core.evaluation.foreign import external_test_poses
from core.mocap.bvh import read_bvh
from core.retarget.figures import figure_bvh
from core.retarget.retarget import bvh_to_poses


def run(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def foreign(ch, tmp_path_factory):
    """A folder of foreign takes: two Mixamo takes of subject 02 (CMU-style names), an
    Unreal take whose name names no subject, and one with names only a map knows."""
    d = tmp_path_factory.mktemp("foreign")
    rng = np.random.default_rng(40)
    (d / "mixamo").mkdir()
    (d / "unreal").mkdir()
    X = {}
    for name, fig, n in (("mixamo/02_01", mixamo(), 30), ("mixamo/02_02", mixamo(), 20),
                         ("unreal/jump_take3", unreal(), 25)):  # fmt: skip
        x = share_chain(ch, upright_poses(ch, rng, n, 0.4), ("lowerneck", "upperneck"))
        (d / f"{name}.bvh").write_text(figure_bvh(ch, x, fig, fps=60.0))
        X[name] = x
    (d / "custom").mkdir()
    x = upright_poses(ch, rng, 10, 0.4)
    (d / "custom" / "walk_subject7.bvh").write_text(figure_bvh(ch, x, custom_skeleton()))
    X["custom/walk_subject7"] = x
    (d / "map.json").write_text(json.dumps(custom_map()))
    return d, X


def test_stats_count_subjects_only_where_named(foreign, capsys):
    d, _ = foreign
    s = stats(d)
    assert s["clips"] == 4 and s["frames"] == 85
    assert s["subjects"] == 2  # 02 (02_01, 02_02) and subject7; not "unreal" or "jump_take3"
    assert s["clips_without_subject"] == 1
    assert {k: v["clips"] for k, v in s["by_skeleton"].items()} == {
        "mixamo": 2, "unreal": 1, "unknown": 1}  # fmt: skip
    code, out, _ = run(capsys, "data", "stats", d)
    assert code == 0 and "(1 clips name no subject)" in out and "mixamo" in out


def test_build_records_the_skeletons_and_reports_what_failed(ch, foreign, tmp_path, capsys):
    d, X = foreign
    out = tmp_path / "f.npz"
    code, stdout, err = run(capsys, "data", "build", d, "-o", out, "--fps", 30, "--json")
    assert code == 0, err
    rep = json.loads(stdout)
    assert rep["clips_read"] == 3 and rep["skeletons"] == {"mixamo": 2, "unreal": 1}
    assert rep["subjects"] == 1  # 02; the Unreal take names none
    assert rep["failures"][0]["clip"] == "custom/walk_subject7.bvh"
    assert "too few joints map onto the character" in rep["failures"][0]["reason"]
    db = PoseDatabase.load(out)
    assert sorted(db.clip_skeletons.tolist()) == ["mixamo", "mixamo", "unreal"]
    assert sorted(db.clip_subjects.tolist()) == ["", "02", "02"]
    # 60 fps takes at 30 fps: every other frame, the poses as written
    c = list(db.clip_names).index("unreal/jump_take3.bvh")
    Y = db.pose_vectors[db.clip == c]
    np.testing.assert_allclose(
        forward_batch(ch, Y), forward_batch(ch, X["unreal/jump_take3"][::2]), atol=1e-4
    )
    # with the map, the custom skeleton converts too (and the others as before)
    code, stdout, err = run(
        capsys, "data", "build", d, "-o", out, "--json", "--map", d / "map.json"
    )
    rep = json.loads(stdout)
    assert code == 0 and rep["clips_read"] == 4 and rep["skeletons"]["map"] == 1, err


def test_build_reads_an_archive_of_foreign_takes(foreign, tmp_path, capsys):
    d, _ = foreign
    arc = tmp_path / "takes.tar.xz"
    with tarfile.open(arc, "w:xz") as tf:
        tf.add(d / "mixamo", arcname="mixamo")
    code, stdout, err = run(capsys, "data", "build", arc, "-o", tmp_path / "a.npz", "--json")
    assert code == 0, err
    assert json.loads(stdout)["skeletons"] == {"mixamo": 2}


def test_convert_and_inspect_a_foreign_take(ch, foreign, tmp_path, capsys):
    d, X = foreign
    out = tmp_path / "c.bvh"
    code, stdout, err = run(capsys, "convert", d / "unreal" / "jump_take3.bvh", "-o", out)
    assert code == 0, err
    assert "skeleton: unreal; rest: the skeleton's zero pose (A-pose); up z, unit cm" in stdout
    Y, _ = bvh_to_poses(read_bvh(out), ch)
    assert np.abs(forward_batch(ch, Y) - forward_batch(ch, X["unreal/jump_take3"])).max() < 1e-4
    code, stdout, _ = run(capsys, "data", "inspect", d / "unreal" / "jump_take3.bvh", "--json")
    info = json.loads(stdout)
    assert code == 0 and info["scheme"] == "unreal" and info["frames"] == 25
    assert "upperarm_twist_01_l" in info["ignored"] and info["unmapped"] == []
    assert info["roles"]["spine"] == ["spine_01", "spine_02", "spine_03", "spine_04", "spine_05"]


def test_map_and_rest_frame_errors_are_one_line(foreign, tmp_path, capsys):
    d, _ = foreign
    src = d / "custom" / "walk_subject7.bvh"
    code, _, err = run(capsys, "convert", src, "-o", tmp_path / "x.bvh")
    assert code == 2 and "too few joints map onto the character" in err and err.count("\n") == 1
    bad = tmp_path / "bad.json"
    m = custom_map()
    m["joints"]["left_forearm"] = ["elbowL"]
    bad.write_text(json.dumps(m))
    code, _, err = run(capsys, "convert", src, "-o", tmp_path / "x.bvh", "--map", bad)
    assert code == 2 and f"{bad}: joints.left_forearm: must be a joint name, not list" in err
    code, _, err = run(
        capsys, "convert", src, "-o", tmp_path / "x.bvh", "--map", tmp_path / "no.json"
    )
    assert code == 2 and "cannot read" in err
    good = d / "map.json"
    code, _, err = run(
        capsys, "convert", src, "-o", tmp_path / "x.bvh", "--map", good, "--rest-frame", 99
    )
    assert code == 2 and "--rest-frame 99: the file has frames 0..9" in err
    with pytest.raises(SystemExit) as ei:  # argparse: a usage error, exit 2
        main(["convert", str(src), "-o", str(tmp_path / "x.bvh"), "--rest-frame", "first"])
    assert ei.value.code == 2
    assert "expected a frame number (0 = the first) or 'offsets'" in capsys.readouterr().err
    code, _, err = run(
        capsys, "convert", src, "-o", tmp_path / "x.bvh", "--map", good, "--rest-frame", "offsets"
    )
    assert code == 0, err


def test_train_on_foreign_takes(foreign, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path / "cache"))
    d, _ = foreign
    out = tmp_path / "m.npz"
    code, _, err = run(capsys, "train", d, "-o", out, "--fps", 60, "--components", 2,
                       "--factors", 2, "--iters", 2, "--map", d / "map.json")  # fmt: skip
    assert code == 0, err
    assert "training" in err and out.is_file()


def test_write_foreign_makes_a_test_set_and_reads_it_back(ch, tmp_path, capsys):
    from test_evaluate import _database

    db = _database(ch, 60)
    db.save(tmp_path / "db.npz")
    code, stdout, err = run(capsys, "data", "write-foreign", tmp_path / "db.npz", "-o", tmp_path / "fs",
                            "--figure", "mixamo-apose", "--subjects", "02", "--json",
                            "--poses", tmp_path / "paired.npz")  # fmt: skip
    assert code == 0, err
    rep = json.loads(stdout)
    assert rep["clips"] == 1 and rep["frames"] == 30 and rep["roundtrip_cm"]["mean"] < 3.0
    assert sorted(p.name for p in (tmp_path / "fs").iterdir()) == ["02_01.bvh"]
    # the poses read back, in the held-out poses' order: eval --test-data draws the same
    from core.data.dataset import train_test_split

    paired = PoseDatabase.load(tmp_path / "paired.npz")
    _, test = train_test_split(db)
    d = np.linalg.norm(
        forward_batch(ch, paired.pose_vectors) - forward_batch(ch, db.pose_vectors[test]), axis=2
    )
    assert d.mean() < 0.03 and paired.clip_skeletons.tolist() == ["mixamo"]
    assert paired.clip_subjects.tolist() == ["02"]
    code, _, err = run(capsys, "data", "write-foreign", tmp_path / "db.npz", "-o", tmp_path / "fs",
                       "--figure", "maya")  # fmt: skip
    assert code == 2 and "unknown figure 'maya'" in err and "mixamo-apose" in err
    code, _, err = run(capsys, "data", "write-foreign", tmp_path / "db.npz", "-o", tmp_path / "fs",
                       "--figure", "unreal-zup", "--subjects", "55")  # fmt: skip
    assert code == 2 and "no clips of subject 55" in err


def test_eval_on_an_external_test_set(ch, foreign, tmp_path, monkeypatch):
    """--test-data: the priors train on the database's training subjects; the test poses
    are any of the external set's (here: foreign takes read back)."""
    from test_evaluate import _database

    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path))
    d, X = foreign
    poses, info = external_test_poses(d / "mixamo", ch)
    assert info["clips"] == 2 and info["poses"] == 25  # 30 + 20 frames at 60 fps, read at 30
    assert info["skeletons"] == {"mixamo": 2}
    cfg = E.EvalConfig(n_test=4, sizes=("full",), methods=("IK", "PPCA"), photo=False)
    db = _database(ch)
    res = E.run(cfg, ch, db, test_poses=poses)
    assert res["config"]["n_test"] == 4 and res["config"]["train_poses"] == 200
    assert res["config"]["test_subjects"] == "none: an external test set (--test-data)"
    assert set(res["table1"]["full"]) == {"IK", "PPCA"}
    # the poses evaluated are the external ones (their nearest training pose is far)
    assert res["nearest_training_pose_cm"]["mean"] > 1.0
    with pytest.raises(Exception, match="no such file or folder"):
        external_test_poses(tmp_path / "missing", ch)


def test_a_test_set_in_the_held_out_order_is_evaluated_pose_for_pose(ch, tmp_path, monkeypatch):
    """--test-data on the held-out poses themselves, in their order (what ``data
    write-foreign --poses`` keeps), draws the same poses as the held-out evaluation:
    Table 1, the ideal and the honest photo case (the set names its subjects, whose
    skeletons it uses) come out the same; without subjects there is no honest case."""
    from test_evaluate import _database, _subject

    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path))
    cfg = E.EvalConfig(
        n_test=3, sizes=("full",), methods=("IK", "PPCA"), photo_hypotheses=1, max_iterations=100
    )
    db = _database(ch)
    _, test = E.split_poses(cfg, db)
    sk = {"02": _subject(ch)}
    held = E.run(cfg, ch, db, skeletons=sk)
    ext = E.run(
        cfg, ch, db, skeletons=sk, test_poses=db.pose_vectors[test], test_subjects=db.subjects[test]
    )
    for k in ("table1", "photo_ideal", "photo", "nearest_training_pose_cm", "photo_floor_cm"):
        assert ext[k] == held[k], k
    assert set(held["photo"]) == {"IK", "PPCA"} and ext["photo_config"]["subjects"] == ["02"]
    assert ext["config"]["honest_photo"] == "the test poses' subjects' own ASF skeletons"
    bare = E.run(cfg, ch, db, skeletons=sk, test_poses=db.pose_vectors[test])
    assert bare["table1"] == held["table1"] and bare["photo"] == {}
    assert bare["config"]["honest_photo"].startswith("none: no ASF skeleton")
    other = E.run(
        cfg,
        ch,
        db,
        skeletons=sk,
        test_poses=db.pose_vectors[test],
        test_subjects=["77"] * len(test),
    )
    assert other["photo"] == {} and other["photo_ideal"] == held["photo_ideal"]


def test_eval_on_foreign_data_without_held_out_subjects_says_what_to_do(
    foreign, tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path))
    d, _ = foreign
    code, _, err = run(capsys, "eval", "--data", d / "unreal", "--quick")
    assert code == 2 and "no poses of the held-out subjects" in err and "--test-data" in err
    code, _, err = run(capsys, "eval", "--data", d / "mixamo", "--quick")  # 02_01, 02_02
    assert code == 2 and "no training poses: every clip is of a held-out subject" in err


def test_eval_data_on_a_foreign_database_splits_by_its_named_subjects(ch, tmp_path, monkeypatch):
    """Foreign takes whose names say who was captured split like CMU's: the priors
    train on subject 77's takes and are tested on subject 02's."""
    from core.data.dataset import build_database

    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path))
    rng = np.random.default_rng(41)
    for name in ("77_01", "77_02", "02_01"):
        x = share_chain(ch, upright_poses(ch, rng, 60, 0.4), ("lowerneck", "upperneck"))
        (tmp_path / f"{name}.bvh").write_text(figure_bvh(ch, x, mixamo(), fps=30.0))
    db, rep = build_database(tmp_path, ch)
    assert rep.skeletons == {"mixamo": 3} and sorted(set(db.subjects.tolist())) == ["02", "77"]
    cfg = E.EvalConfig(n_test=3, sizes=("full",), methods=("IK", "PPCA"), photo=False)
    res = E.run(cfg, ch, db)
    assert res["config"]["test_subjects"] == ["02"] and res["config"]["train_poses"] == 120
    assert all(np.isfinite(v) for v in res["table1"]["full"].values())
