"""Mistakes a user makes on the command line and in constraint files: each one is a
single clear error line (exit 2) naming the file and field, never a traceback, and a
few silent misreadings that used to be accepted."""

from __future__ import annotations

import json

import numpy as np
import pytest
import synth

from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS, default_character
from core.cli.main import main
from core.errors import ConstraintError
from core.geometry.camera import PinholeCamera
from core.solve.constraints import DEFAULT_SIGMA, ConstraintSet, Fixed, Point2D
from core.util.fileio import atomic_write_text


def _photo_set(ch) -> dict:
    """14 clicks of the neutral pose standing in front of the default photo camera."""
    cam = PinholeCamera.for_image(1280, 960, target=(0.0, 0.9, 0.0))
    x = ch.neutral_pose()
    cs = ConstraintSet(ch, cameras={"photo": cam})
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, list(PHOTO_JOINTS))))
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo", sigma=2.0))
    return cs.to_dict()


def _write(tmp_path, d, name="c.json"):
    f = tmp_path / name
    f.write_text(json.dumps(d))
    return f


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- constraint files


def test_zero_sigma_is_an_error_and_a_missing_one_the_default(ch, tmp_path, capsys):
    d = _photo_set(ch)
    d["constraints"][2]["sigma"] = 0
    assert main(["solve", str(_write(tmp_path, d))]) == 2
    err = _err(capsys)
    assert "constraints[2]" in err and "field 'sigma'" in err and "positive" in err
    del d["constraints"][2]["sigma"]
    cs = ConstraintSet.from_dict(d, ch)
    assert list(cs)[2].default_sigma and list(cs)[2].sigma_value == DEFAULT_SIGMA["point2d"]
    with pytest.raises(ConstraintError, match="field 'sigma'"):
        ConstraintSet(ch).add(Fixed(point="head", target=(0, 1.6, 0), sigma=0.0))


@pytest.mark.parametrize("value", ["no", 0, 1, None])
def test_enabled_must_be_true_or_false(ch, value):
    d = _photo_set(ch)
    d["constraints"][0]["enabled"] = value
    with pytest.raises(ConstraintError, match=r"constraints\[0\].*field 'enabled'"):
        ConstraintSet.from_dict(d, ch, "c.json")


def test_a_bad_bone_is_named_as_the_field_the_user_wrote(ch):
    d = _photo_set(ch)
    d["constraints"].append(
        {"type": "orientation2d", "bone": "lradiuss", "direction": [1, 0], "camera": "photo"}
    )
    with pytest.raises(ConstraintError, match=r"constraints\[14\].*field 'bone'.*lradiuss"):
        ConstraintSet.from_dict(d, ch, "c.json")
    d["constraints"][-1] = {"type": "orientation2d", "bone": "lradius", "a": "head"}
    with pytest.raises(ConstraintError, match="either 'bone' or 'a' and 'b'"):
        ConstraintSet.from_dict(d, ch, "c.json")


def test_a_file_that_is_not_text(ch, tmp_path, capsys):
    f = tmp_path / "photo.json"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    assert main(["solve", str(f)]) == 2
    err = _err(capsys)
    assert "photo.json" in err and "not UTF-8" in err


def test_sketch_records_are_checked_on_load(ch, tmp_path, capsys):
    d = _photo_set(ch)
    d["sketches"] = [{"points": "garbage"}]
    assert main(["solve", str(_write(tmp_path, d))]) == 2
    err = _err(capsys)
    assert "c.json" in err and "sketches[0]" in err and "missing field" in err
    d["sketches"] = [
        {"id": "s", "kind": "spine", "camera": "photo", "stroke": [[1, 2], [3, 40]], "sigma_px": 4},
        {"id": "s", "kind": "spine", "camera": "photo", "stroke": [[1, 2], [3, 40]], "sigma_px": 4},
    ]
    with pytest.raises(ConstraintError, match=r"sketches\[1\].*used twice"):
        ConstraintSet.from_dict(d, ch, "c.json")
    d["sketches"] = [
        {"id": "s", "kind": "limb", "limb": "left_arm", "sigma_dir": 0.004, "camera": "nope",
         "stroke": [[1, 2], [3, 40]], "sigma_px": 4}
    ]  # fmt: skip
    with pytest.raises(ConstraintError, match=r"sketches\[0\].*nope"):
        ConstraintSet.from_dict(d, ch, "c.json")


def test_a_hand_written_sketch_is_derived_by_solve(ch, tmp_path, capsys):
    """A record with only the raw stroke (no derived constraints yet) is not ignored."""
    d = _photo_set(ch)
    cam = PinholeCamera.from_dict(d["cameras"]["photo"])
    x = ch.neutral_pose()
    names = ["lhumerus", "lradius", "lwrist"]
    uv = cam.project(K.joint_positions(ch, x)[[ch.joint_index(n) for n in names]])
    stroke = np.vstack([np.linspace(uv[0], uv[1], 20), np.linspace(uv[1], uv[2], 20)[1:]])
    d["sketches"] = [
        {"id": "arm", "kind": "limb", "limb": "left_arm", "camera": "photo",
         "stroke": stroke.tolist(), "sigma_px": 4.0, "sigma_dir": 0.004}
    ]  # fmt: skip
    out = tmp_path / "out.json"
    assert main(["solve", str(_write(tmp_path, d)), "--json", str(out)]) == 0
    energies = json.loads(out.read_text())["energies"]
    assert "orientation2d" in energies  # the sketch's bone directions took part


def test_no_enabled_constraint_names_the_file(ch, tmp_path, capsys):
    d = _photo_set(ch)
    for c in d["constraints"]:
        c["enabled"] = False
    assert main(["solve", str(_write(tmp_path, d, "off.json"))]) == 2
    assert "off.json: no enabled constraints" in _err(capsys)


def test_image_output_type_follows_the_name(ch, tmp_path, capsys):
    f = _write(tmp_path, _photo_set(ch))
    assert main(["solve", str(f), "--png", str(tmp_path / "p.jpg")]) == 0
    assert (tmp_path / "p.jpg").read_bytes()[:2] == b"\xff\xd8"  # JPEG, as named
    assert main(["solve", str(f), "--png", str(tmp_path / "p.txt")]) == 2
    assert "p.txt: unknown image type '.txt'" in _err(capsys)
    assert not (tmp_path / "p.txt").exists()


# ---------------------------------------------------------------- convert, data


@pytest.fixture
def amc_folder(ch, tmp_path):
    X = np.tile(ch.neutral_pose(), (8, 1))
    (tmp_path / "77.asf").write_text(synth.character_asf(ch))
    (tmp_path / "77_01.amc").write_text(synth.character_amc(ch, X))
    return tmp_path


@pytest.mark.parametrize("fps", ["-5", "0", "nan", "fast"])
def test_convert_rejects_a_bad_frame_rate(amc_folder, capsys, fps):
    with pytest.raises(SystemExit) as exc:
        main(["convert", str(amc_folder / "77_01.amc"), "-o", "x.bvh", "--fps", fps])
    assert exc.value.code == 2
    err = _err(capsys)
    assert "--fps" in err and ("> 0" in err or "expected a number" in err)


def test_convert_into_a_folder_names_the_folder(amc_folder, capsys):
    (amc_folder / "out").mkdir()
    assert main(["convert", str(amc_folder / "77_01.amc"), "-o", str(amc_folder / "out")]) == 2
    err = _err(capsys)
    assert f"{amc_folder / 'out'}: is a folder" in err and ".tmp" not in err


def test_convert_says_where_frames_went(amc_folder, capsys):
    assert main(["convert", str(amc_folder / "77_01.amc"), "-o", str(amc_folder / "o.bvh")]) == 0
    out = capsys.readouterr().out
    assert "wrote 8 frames at 120 fps" in out and "source: 8 frames at 120 fps" in out
    args = ["convert", str(amc_folder / "77_01.amc"), "-o", str(amc_folder / "o.bvh")]
    assert main([*args, "--fps", "240"]) == 0
    assert "above the source rate" in capsys.readouterr().out


def test_data_stats_of_something_without_clips(tmp_path, capsys):
    f = tmp_path / "c.json"
    f.write_text("{}")
    assert main(["data", "stats", str(f)]) == 2
    assert "no motion clips" in _err(capsys)


def test_atomic_write_onto_a_folder(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(IsADirectoryError) as exc:
        atomic_write_text(tmp_path / "d", "x")
    assert exc.value.filename == str(tmp_path / "d")
    assert [p.name for p in tmp_path.iterdir()] == ["d"]  # no temporary left behind


def test_a_pose_database_or_json_given_as_the_model(tmp_path, capsys):
    from core.data.dataset import PoseDatabase

    ch = default_character()
    x = np.tile(ch.neutral_pose(), (3, 1))
    db = PoseDatabase(
        poses=x[:, 6:], root=x[:, :6], clip=np.zeros(3, int), frame=np.arange(3),
        clip_names=np.array(["a"]), clip_subjects=np.array(["01"]),
        clip_formats=np.array(["amc"]), clip_source_fps=np.array([120.0]), fps=30.0,
        coordinate_names=np.array(ch.coord_names, dtype=str),
    )  # fmt: skip
    db.save(tmp_path / "poses.npz")
    assert main(["sample", "--model", str(tmp_path / "poses.npz"), "-o", "s.bvh"]) == 2
    assert "is a pose database, not a prior" in _err(capsys)
    (tmp_path / "m.json").write_text("{}")
    assert main(["sample", "--model", str(tmp_path / "m.json"), "-o", "s.bvh"]) == 2
    err = _err(capsys)
    assert "m.json: not an .npz model file" in err and "pickle" not in err
