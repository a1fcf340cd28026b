"""The pose database (core.data.dataset) and the character file (core.body.skeleton).

A small synthetic mocap folder (synthesised ASF + AMC clips, a posetrace BVH, a
Daz-like "salsa" BVH and a few broken files) is read as a folder, a zip and tar
archives: the results must be identical, and every broken clip reported.
"""

from __future__ import annotations

import io
import json
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import synth

import core.data.dataset as dataset
from core.body.skeleton import Character, default_character
from core.data.dataset import (
    PoseDatabase,
    build_database,
    load_or_build,
    resample_indices,
    stats,
    subject_of,
    train_test_split,
)
from core.errors import DatasetError
from core.retarget.export import write_character_bvh

# --------------------------------------------------------------------------- the folder

GOOD = {"77/77_01.amc", "77/77_02.amc", "78/78_01.bvh", "salsa/salsa_03.bvh"}
BAD = {"77/77_03.amc", "79/79_01.amc", "80/80_01.bvh"}


def make_files(ch, tmp: Path) -> dict[str, bytes]:
    rng = np.random.default_rng(11)
    files: dict[str, bytes] = {"77/77.asf": synth.character_asf(ch).encode()}
    files["77/77_01.amc"] = synth.character_amc(ch, synth.random_poses(ch, rng, 20)).encode()
    files["77/77_02.amc"] = synth.character_amc(
        ch, synth.random_poses(ch, rng, 16), newline="\r\n", first_frame=5
    ).encode()
    cut = synth.character_amc(ch, synth.random_poses(ch, rng, 5)).split("\n")
    files["77/77_03.amc"] = ("\n".join(cut[:-12]) + "\n").encode()  # last frame partial
    files["79/79_01.amc"] = synth.character_amc(ch, synth.random_poses(ch, rng, 6)).encode()
    X = synth.random_poses(ch, rng, 12)
    files["78/78_01.bvh"] = write_character_bvh(tmp / "78_01.bvh", ch, X, fps=60).read_bytes()
    files["salsa/salsa_03.bvh"] = synth.daz_bvh(
        ch, synth.random_poses(ch, rng, 9, 0.4), rng
    ).encode()
    files["80/80_01.bvh"] = b"HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 x\n"
    files["notes.txt"] = b"not mocap"
    return files


@pytest.fixture(scope="module")
def files(ch, tmp_path_factory):
    return make_files(ch, tmp_path_factory.mktemp("export"))


@pytest.fixture(scope="module")
def variants(files, tmp_path_factory):
    """The same content as a folder, a zip, and .tar / .tar.gz / .tar.xz archives whose
    AMC members come before their ASF (streamed pairing)."""
    base = tmp_path_factory.mktemp("mocap")
    folder = base / "folder"
    for rel, data in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    out = {"folder": folder}
    zpath = base / "mocap.zip"
    with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
        for rel in sorted(files):
            zf.writestr(rel, files[rel])
    out["zip"] = zpath
    asf_last = sorted(files, key=lambda r: (r.endswith(".asf"), r))
    for suffix, mode in ((".tar", "w"), (".tar.gz", "w:gz"), (".tar.xz", "w:xz")):
        tpath = base / f"mocap{suffix}"
        with tarfile.open(tpath, mode) as tf:
            for rel in asf_last:
                info = tarfile.TarInfo(rel)
                info.size = len(files[rel])
                tf.addfile(info, io.BytesIO(files[rel]))
        out[suffix] = tpath
    return out


def test_stats_of_the_synthetic_folder(variants):
    s = stats(variants["folder"])
    assert s["clips"] == 7  # broken clips are listed too: stats reads no motion
    assert s["by_format"]["amc"] == {
        "clips": 4,
        "frames": 20 + 16 + 5 + 6,
        "subjects": 2,
        "seconds": 0.4,
    }
    assert s["by_format"]["bvh-daz"]["frames"] == 10  # 9 poses + the reference frame
    assert s["by_format"]["bvh"]["clips"] == 2  # posetrace's own export is not a CMU conversion
    assert s["subjects"] == 5  # 77, 78, 79, 80, 60 (salsa_03)
    assert set(s) == {
        "clips", "frames", "subjects", "seconds", "clips_without_subject", "by_format",
        "by_skeleton",
    }  # fmt: skip
    assert s["clips_without_subject"] == 0
    assert s["by_skeleton"]["cmu-asf"]["clips"] == 4 and s["by_skeleton"]["cmu-daz"]["clips"] == 1
    assert s["by_skeleton"]["posetrace"]["clips"] == 1  # 80_01.bvh is cut short: "unknown"
    assert s["by_skeleton"]["unknown"]["clips"] == 1


@pytest.mark.parametrize("kind", ["zip", ".tar", ".tar.gz", ".tar.xz"])
def test_stats_identical_for_archives(variants, kind):
    assert stats(variants[kind]) == stats(variants["folder"])


def per_clip(db: PoseDatabase) -> dict[str, tuple]:
    out = {}
    for c, name in enumerate(db.clip_names):
        m = db.clip == c
        out[str(name)] = (
            db.poses[m],
            db.root[m],
            db.frame[m],
            str(db.clip_subjects[c]),
            str(db.clip_formats[c]),
            float(db.clip_source_fps[c]),
        )
    return out


@pytest.fixture(scope="module")
def built(variants, ch):
    return {k: build_database(p, ch, fps=30) for k, p in variants.items()}


def test_build_database_reads_good_clips_and_reports_every_bad_one(built, ch):
    db, rep = built["folder"]
    assert set(db.clip_names) == GOOD
    assert rep.clips_read == 4
    failed = dict(rep.clips_failed)
    assert set(failed) == BAD  # never silently dropped
    assert rep.as_dict()["clips_failed"] == 3 == db.provenance["clips_failed"]
    assert "truncated" in failed["77/77_03.amc"] and "77_03.amc" in failed["77/77_03.amc"]
    assert "no ASF" in failed["79/79_01.amc"]
    assert "80_01.bvh:4" in failed["80/80_01.bvh"]  # file and line
    clips = per_clip(db)
    # 120 Hz AMC -> 30 fps: every 4th frame; 60 fps BVH: every 2nd; salsa: 60 Hz override
    np.testing.assert_array_equal(clips["77/77_01.amc"][2], [0, 4, 8, 12, 16])
    np.testing.assert_array_equal(clips["77/77_02.amc"][2], [0, 4, 8, 12])
    np.testing.assert_array_equal(clips["78/78_01.bvh"][2], [0, 2, 4, 6, 8, 10])
    np.testing.assert_array_equal(clips["salsa/salsa_03.bvh"][2], [1, 3, 5, 7, 9])  # after ref
    assert clips["salsa/salsa_03.bvh"][3:] == ("60", "bvh-daz", 60.0)
    assert clips["77/77_01.amc"][3:] == ("77", "amc", 120.0)
    assert clips["78/78_01.bvh"][3:5] == ("78", "bvh")
    assert clips["78/78_01.bvh"][5] == pytest.approx(60.0)
    assert rep.frames_kept == len(db) == 5 + 4 + 6 + 5
    assert rep.frames_stored == 20 + 16 + 12 + 10
    assert db.poses.shape == (20, ch.n_coords) and db.root.shape == (20, 6)
    assert list(db.coordinate_names) == ch.coord_names


def test_build_database_poses_are_the_clips_poses(files, variants, ch, built):
    """The database holds what the readers give (no reordering or mixing of clips)."""
    from core.mocap.amc import bind_amc, parse_amc
    from core.mocap.asf import parse_asf
    from core.retarget.retarget import amc_to_poses

    db, _ = built["folder"]
    asf = parse_asf(files["77/77.asf"].decode(), "77.asf")
    X = amc_to_poses(asf, bind_amc(parse_amc(files["77/77_02.amc"].decode(), "a"), asf), ch)
    poses, root, *_ = per_clip(db)["77/77_02.amc"]
    np.testing.assert_allclose(poses, X[::4, 6:])
    np.testing.assert_allclose(root, X[::4, :6])


@pytest.mark.parametrize("kind", ["zip", ".tar", ".tar.gz", ".tar.xz"])
def test_build_database_identical_for_archives(built, kind):
    ref_db, ref_rep = built["folder"]
    db, rep = built[kind]
    a, b = per_clip(ref_db), per_clip(db)
    assert set(a) == set(b)
    for name in a:
        for x, y in zip(a[name], b[name], strict=True):
            if isinstance(x, np.ndarray):
                np.testing.assert_array_equal(x, y, err_msg=name)
            else:
                assert x == y, name
    assert dict(rep.clips_failed).keys() == dict(ref_rep.clips_failed).keys()
    assert rep.clips_read == ref_rep.clips_read and rep.frames_kept == ref_rep.frames_kept


def test_build_without_readable_clips(tmp_path, ch):
    (tmp_path / "a.amc").write_text("1\nroot 1 2 3 4 5 6\n")
    with pytest.raises(DatasetError, match="no readable motion clips"):
        build_database(tmp_path, ch)


def test_unreadable_asf_fails_its_clips_with_the_reason(tmp_path, files, ch):
    (tmp_path / "77").mkdir()
    (tmp_path / "77" / "77.asf").write_bytes(
        files["77/77.asf"].replace(b"dof rx\n", b"dof rw\n", 1)
    )
    (tmp_path / "77" / "77_01.amc").write_bytes(files["77/77_01.amc"])
    (tmp_path / "78").mkdir()
    (tmp_path / "78" / "78_01.bvh").write_bytes(files["78/78_01.bvh"])
    db, rep = build_database(tmp_path, ch)
    failed = dict(rep.clips_failed)
    assert "unknown dof 'rw'" in failed["77/77_01.amc"] and "77.asf" in failed["77/77_01.amc"]
    assert list(db.clip_names) == ["78/78_01.bvh"]
    # the ASF is not a clip: one clip failed, and the skeleton is listed on its own
    assert rep.as_dict()["clips_failed"] == 1 == db.provenance["clips_failed"]
    assert [f for f, _ in rep.skeletons_failed] == ["77/77.asf"]
    assert rep.as_dict()["skeletons_failed"][0]["file"] == "77/77.asf"


def test_amc_picks_the_asf_of_its_subject(tmp_path, files, ch):
    """Two ASF files in one folder: 77_01.amc takes 77.asf, not the other one."""
    (tmp_path / "77.asf").write_bytes(files["77/77.asf"])
    other = files["77/77.asf"].replace(b"name lradius", b"name lforearm")
    other = other.replace(b" lradius", b" lforearm").replace(b"lradius ", b"lforearm ")
    (tmp_path / "66.asf").write_bytes(other)
    (tmp_path / "77_01.amc").write_bytes(files["77/77_01.amc"])
    db, rep = build_database(tmp_path, ch)
    assert list(db.clip_names) == ["77_01.amc"] and not rep.clips_failed


@pytest.mark.parametrize("asf_first", ["matching", "other"])
def test_asf_pairing_does_not_depend_on_archive_order(tmp_path, files, ch, asf_first):
    """An AMC takes the ASF named like it even when another ASF of its folder comes
    first in the archive (the other one reads the root channels in another order)."""
    other = files["77/77.asf"].replace(b"order TX TY TZ RX RY RZ", b"order RX RY RZ TX TY TZ")
    assert other != files["77/77.asf"]
    members = [
        ("s/66.asf", other),
        ("s/77_01.amc", files["77/77_01.amc"]),
        ("s/77.asf", files["77/77.asf"]),
    ]
    if asf_first == "matching":
        members = [members[2], members[1], members[0]]
    tar = tmp_path / "p.tar"
    with tarfile.open(tar, "w") as tf:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    db, rep = build_database(tar, ch)
    ref, _ = build_database(_folder(tmp_path, files), ch)
    assert not rep.clips_failed
    np.testing.assert_allclose(db.root, ref.root, atol=1e-12)
    np.testing.assert_allclose(db.poses, ref.poses, atol=1e-12)


def _folder(tmp_path, files):
    d = tmp_path / "ref" / "77"
    d.mkdir(parents=True)
    (d / "77.asf").write_bytes(files["77/77.asf"])
    (d / "77_01.amc").write_bytes(files["77/77_01.amc"])
    return d


def test_amc_named_otherwise_takes_the_folders_only_asf(tmp_path, files, ch):
    (tmp_path / "take_01.amc").write_bytes(files["77/77_01.amc"])
    (tmp_path / "skeleton.asf").write_bytes(files["77/77.asf"])
    db, rep = build_database(tmp_path, ch)
    assert list(db.clip_names) == ["take_01.amc"] and not rep.clips_failed
    (tmp_path / "second.asf").write_bytes(files["77/77.asf"])
    errors = []
    clips = list(dataset.iter_converted(tmp_path, ch, on_error=lambda n, r: errors.append((n, r))))
    assert clips == []
    assert errors == [
        (
            "take_01.amc",
            "several ASF skeletons in . (second.asf, skeleton.asf) and none named like this "
            "AMC (take)",
        )
    ]


# --------------------------------------------------------------------------- subjects, rates


@pytest.mark.parametrize(
    "path,subject",
    [
        ("asfamc/subjects/07/07_01.amc", "07"),
        ("7_3.amc", "07"),
        ("asfamc/subjects/131/131_04.amc", "131"),
        ("asfamc/subjects/07/07.asf", "07"),
        ("bvh_mb2/06/06_13.bvh", "06"),
        ("bvh_daz/salsa_subjects_60_61/salsa_01.bvh", "60"),
        ("bvh_daz/salsa_subjects_60_61/salsa_15.bvh", "60"),
        ("bvh_daz/salsa_subjects_60_61/salsa_16.bvh", "61"),
        ("bvh_daz/salsa_subjects_60_61/salsa_30.bvh", "61"),
        ("bvh_daz/indian_dance_subject_94/indian_04.bvh", "94"),
        ("asfamc/unnumbered/golf/golf_01.amc", "64"),
        ("asfamc/unnumbered/golf/golf.asf", "64"),
        ("Salsa_02.BVH", "60"),
        ("misc/take.bvh", ""),  # a folder's name is not a person (was "misc")
        ("take.bvh", ""),
        ("lafan/walk1_subject5.bvh", "subject5"),
        ("takes/Actor_02_jump.bvh", "actor2"),
        ("subject12_run.bvh", "subject12"),
        ("subjective.bvh", ""),
    ],
)
def test_subject_of(path, subject):
    assert subject_of(path) == subject


@pytest.mark.parametrize(
    "path,fmt,subject",
    [
        ("foreign/salsa_01.bvh", "bvh", ""),  # CMU's salsa group is CMU's only
        ("foreign/golf_swing.bvh", "bvh", ""),
        ("foreign/12.bvh", "bvh", ""),
        ("bvh_daz/salsa_subjects_60_61/salsa_01.bvh", "bvh-daz", "60"),
        ("foreign/02_01.bvh", "bvh", "02"),  # CMU's NN_TT naming names a subject anywhere
        ("asfamc/unnumbered/golf/golf_01.amc", "amc", "64"),
    ],
)
def test_subject_of_foreign_clips(path, fmt, subject):
    assert subject_of(path, fmt) == subject


def test_resample_indices():
    np.testing.assert_array_equal(resample_indices(12, 120, 30), [0, 4, 8])
    np.testing.assert_array_equal(resample_indices(7, 60, 30), [0, 2, 4, 6])
    for fps in (None, 0, 120, 240):  # no resampling up or without a rate
        np.testing.assert_array_equal(resample_indices(5, 120, fps), np.arange(5))
    assert len(resample_indices(0, 120, 30)) == 0
    idx = resample_indices(1000, 120, 50)  # non-integer ratio: nearest frames
    assert idx[0] == 0 and idx[-1] < 1000 and np.all(np.diff(idx) >= 2)
    assert len(idx) == 417  # ceil(1000 / 2.4)
    np.testing.assert_array_equal(idx[:6], [0, 2, 5, 7, 10, 12])


# --------------------------------------------------------------------------- save / load


def test_database_save_load_round_trip(built, tmp_path):
    db, _ = built["folder"]
    path = tmp_path / "db.npz"
    db.save(path)
    back = PoseDatabase.load(path)
    np.testing.assert_array_equal(back.poses, db.poses.astype(np.float32))  # stored as float32
    np.testing.assert_array_equal(back.root, db.root.astype(np.float32))
    for name in (
        "clip",
        "frame",
        "clip_names",
        "clip_subjects",
        "clip_formats",
        "clip_source_fps",
        "coordinate_names",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(db, name), err_msg=name)
    assert back.fps == 30.0 and back.provenance == json.loads(json.dumps(db.provenance))
    np.testing.assert_array_equal(back.subjects, db.subjects)
    again = tmp_path / "again.npz"
    back.save(again)
    np.testing.assert_array_equal(PoseDatabase.load(again).poses, back.poses)
    with np.load(path, allow_pickle=False) as z:  # no object arrays: loads without pickle
        assert all(z[k].dtype != object for k in z.files)


@pytest.fixture
def saved(built, tmp_path):
    db, _ = built["folder"]
    path = tmp_path / "db.npz"
    db.save(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return path, arrays


def write_npz(path: Path, arrays: dict) -> Path:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


@pytest.mark.parametrize(
    "change,words",
    [
        ({"root": None}, "missing array 'root'"),
        ({"format_version": np.array(2)}, "format_version 2"),
        ({"format_version": np.array("one")}, "malformed"),
        ({"poses": "nan"}, "NaN"),
        ({"root": "inf"}, "NaN"),
        ({"clip": "big"}, "'clip'"),
        ({"clip": "neg"}, "'clip'"),
        ({"poses": np.zeros(20)}, "2-D"),
        ({"coordinate_names": np.array(["a"])}, "'coordinate_names'"),
        ({"fps": np.array([30.0, 60.0])}, "malformed"),
        ({"provenance": np.array("{not json")}, "malformed"),
        ({"clip_source_fps": np.array(["x"] * 4)}, "malformed"),
    ],
)
def test_bad_database_files(saved, tmp_path, change, words):
    path, arrays = saved
    arrays = dict(arrays)
    for k, v in change.items():
        if v is None:
            del arrays[k]
        elif isinstance(v, str):
            a = arrays[k].copy()
            if v in ("nan", "inf"):
                a = a.astype(float)
                a[3, 1] = np.nan if v == "nan" else np.inf
            elif v == "big":
                a[0] = 99
            else:
                a[0] = -1
            arrays[k] = a
        else:
            arrays[k] = v
    bad = write_npz(tmp_path / "bad.npz", arrays)
    with pytest.raises(DatasetError, match=words) as ei:
        PoseDatabase.load(bad)
    assert str(bad) in str(ei.value)


def test_truncated_or_damaged_database_files(saved, tmp_path):
    path, _ = saved
    raw = path.read_bytes()
    cases = [raw[:10], raw[: len(raw) // 2], raw[:-30], b"", b"not a zip at all"]
    # damaged compressed data of one member (zlib errors must not escape)
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("poses.npy")
    name_len, extra_len = np.frombuffer(
        raw[info.header_offset + 26 : info.header_offset + 30], "<u2"
    )
    start = info.header_offset + 30 + int(name_len) + int(extra_len)  # the deflate stream
    for k in range(start + 10, start + info.compress_size - 8, max(1, info.compress_size // 7)):
        b = bytearray(raw)
        b[k : k + 6] = b"\xff" * 6
        cases.append(bytes(b))
    for i, data in enumerate(cases):
        bad = tmp_path / f"bad{i}.npz"
        bad.write_bytes(data)
        with pytest.raises(DatasetError) as ei:
            PoseDatabase.load(bad)
        assert str(bad) in str(ei.value)
    with pytest.raises(DatasetError, match="missing.npz"):
        PoseDatabase.load(tmp_path / "missing.npz")


def test_train_test_split_never_mixes_subjects(built):
    db, _ = built["folder"]
    for test_subjects in (("77",), ("60", "78"), ()):
        train, test = train_test_split(db, test_subjects)
        assert len(train) + len(test) == len(db)
        assert not set(train) & set(test)
        assert set(db.subjects[test]) == set(test_subjects) & set(db.subjects)
        assert not set(db.subjects[train]) & set(test_subjects)
    train, test = train_test_split(db)  # default held-out subjects are not in this folder
    assert len(test) == 0


def test_load_or_build_caches_and_rebuilds_when_a_file_changes(
    variants, ch, tmp_path, monkeypatch, files
):
    monkeypatch.setenv("POSETRACE_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "data"
    for rel in ("77/77.asf", "77/77_01.amc", "78/78_01.bvh"):
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(files[rel])
    calls = []
    real = dataset.build_database

    def counting(*a, **kw):
        calls.append(a[0])
        return real(*a, **kw)

    monkeypatch.setattr(dataset, "build_database", counting)
    db1 = load_or_build(folder, ch, fps=30)
    assert len(calls) == 1 and len(list((tmp_path / "cache").glob("poses-*.npz"))) == 1

    def fail(*a, **kw):
        raise AssertionError("cache miss: rebuilt")

    monkeypatch.setattr(dataset, "build_database", fail)
    db2 = load_or_build(folder, ch, fps=30)  # a hit: build_database is not called
    np.testing.assert_array_equal(db2.poses, db1.poses)

    monkeypatch.setattr(dataset, "build_database", counting)
    load_or_build(folder, ch, fps=15)  # another rate is another database
    assert len(calls) == 2
    amc = folder / "77" / "77_01.amc"
    amc.write_bytes(files["77/77_01.amc"] + b"\n")  # same poses, another size
    db3 = load_or_build(folder, ch, fps=30)
    assert len(calls) == 3 and len(db3) == len(db1)
    # a broken cache entry is rebuilt, not returned
    for p in (tmp_path / "cache").glob("poses-*.npz"):
        p.write_bytes(b"broken")
    load_or_build(folder, ch, fps=30)
    assert len(calls) == 4
    # an .npz is loaded as is
    db1.save(tmp_path / "given.npz")
    assert len(load_or_build(tmp_path / "given.npz", ch)) == len(db1) and len(calls) == 4
    with pytest.raises(DatasetError, match="no such file"):
        load_or_build(tmp_path / "nothing", ch)


@pytest.mark.slow
def test_real_data_stats(cmu_data):
    s = stats(cmu_data)
    assert (s["clips"], s["frames"], s["subjects"]) == (384, 488486, 30)  # docs/mocap.md: 488,486
    assert s["by_format"]["amc"]["clips"] == 323 and s["by_format"]["amc"]["frames"] == 395406
    assert s["by_format"]["bvh-motionbuilder"] == {
        "clips": 15,
        "frames": 13338,
        "subjects": 2,
        "seconds": 111.1,
    }
    assert s["by_format"]["bvh-daz"]["clips"] == 46 and s["by_format"]["bvh-daz"]["frames"] == 79742
    assert s["by_format"]["bvh-daz"]["subjects"] == 5  # 12, 13, 60, 61, 94


# --------------------------------------------------------------------------- character JSON


def test_shipped_character_loads():
    ch = default_character()
    assert ch.n_joints == 31 and ch.n_coords == 38 and ch.n_pose == 44
    assert ch.joints[0].name == "root" and ch.joints[0].kind == "free"
    assert np.all(ch.lower < ch.upper)
    for jt in ch.joints:
        np.testing.assert_allclose(jt.frame @ jt.frame.T, np.eye(3), atol=1e-9)


def test_character_dict_round_trip(tmp_path):
    ch = default_character()
    d = ch.to_dict()
    back = Character.from_dict(json.loads(json.dumps(d)))
    assert back.to_dict() == d
    path = tmp_path / "c.json"
    ch.save(path)
    again = Character.load(path)
    assert again.coord_names == ch.coord_names
    np.testing.assert_array_equal(again.lower, ch.lower)
    for a, b in zip(again.joints, ch.joints, strict=True):
        np.testing.assert_array_equal(a.frame, b.frame)
        np.testing.assert_array_equal(a.offset, b.offset)


def _bad(d: dict, path: str, value) -> dict:
    d = json.loads(json.dumps(d))
    *keys, last = path
    obj = d
    for k in keys:
        obj = obj[k]
    if value is KeyError:
        del obj[last]
    else:
        obj[last] = value
    return d


@pytest.mark.parametrize(
    "path,value,words",
    [
        (("version",), 2, ["version"]),
        (("format",), "something", ["format"]),
        (("joints", 3, "offset"), KeyError, ["joints[3]", "offset"]),
        (("joints", 3, "frame"), [[1, 0], [0, 1]], ["joints[3]", "frame"]),
        (("joints", 5, "parent"), 7, ["joints[5].parent"]),
        (("joints", 5, "parent"), -1, ["joints[5].parent"]),
        (("joints", 4, "kind"), "spring", ["joints[4].kind"]),
        (("joints", 3, "axes"), "w", ["joints[3].axes"]),
        (("joints", 2, "axes"), "xy", ["joints[2].axes"]),
        (("joints", 3, "frame"), [[2, 0, 0], [0, 1, 0], [0, 0, 1]], ["joints[3].frame"]),
        (("joints", 3, "offset"), [0, "nan", 0], ["joints[3].offset"]),
        (("joints",), 7, ["joints"]),
        (("coordinates", 3, "lower"), 10.0, ["coordinates[3]", "ltibia.rx", "lower"]),
        (("coordinates", 5, "upper"), "inf", ["coordinates[5]"]),
        (("coordinates", 6, "name"), "lfoot.ry", ["coordinates[6]", "lfoot.ry"]),
        (("coordinates", 6), KeyError, ["coordinates"]),
        (("coordinates", 2), [1, 2], ["coordinates[2]"]),
    ],
)
def test_bad_character_fields_name_the_field(path, value, words):
    d = default_character().to_dict()
    if path[-1] == 6 and value is KeyError:
        d = json.loads(json.dumps(d))
        del d["coordinates"][6]
    else:
        d = _bad(d, path, value)
    with pytest.raises(DatasetError) as ei:
        Character.from_dict(d, "bad.json")
    msg = str(ei.value)
    assert msg.startswith("bad.json: ")
    for w in words:
        assert w in msg, msg


def test_character_file_that_is_not_json(tmp_path):
    p = tmp_path / "c.json"
    p.write_text("{")
    with pytest.raises(DatasetError, match="c.json"):
        Character.load(p)
    with pytest.raises(DatasetError, match="nope.json"):
        Character.load(tmp_path / "nope.json")
