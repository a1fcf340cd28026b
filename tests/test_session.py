"""Batch sessions: the document (add, edit, validate, save/load, relative paths, autosave
and recovery) and ``posetrace session ...`` end to end, solving keypoints projected from
a natural pose and exporting BVH."""

from __future__ import annotations

import json
import math
import os
import shutil

import cv2
import numpy as np
import pytest

from core.annotate.session import Session
from core.body import kinematics as K
from core.cli.main import main
from core.errors import SessionError
from core.mocap.bvh import read_bvh
from core.photo import keypoints as kp
from core.solve.constraints import Point2D


def _image(path, w=640, h=480):
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), np.full((h, w, 3), 120, np.uint8))
    return path


@pytest.fixture
def photos(tmp_path):
    return [_image(tmp_path / "photos" / "a.png"), _image(tmp_path / "photos" / "b.jpg", 480, 640)]


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(code, err, *names):
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().split("\n")
    assert len(lines) == 1 and lines[0].startswith("posetrace: error: "), err
    for n in names:
        assert str(n) in lines[0], lines[0]


# ------------------------------------------------------------------- the document


def test_add_images_default_cameras_and_duplicates(ch, photos, tmp_path):
    s = Session.new(ch)
    events = []
    s.changed.connect(lambda kind, i: events.append((kind, i)))
    assert s.add_images(photos) == [0, 1]
    assert events == [("added", 0), ("added", 1)] and s.dirty
    cams = [s.constraint_set(i).cameras["photo"] for i in range(2)]
    assert (cams[0].width, cams[0].height, cams[0].fx) == (640, 480, 800.0)  # focal = diagonal
    assert (cams[1].width, cams[1].height) == (480, 640)
    # the same files again (one spelled differently, one a folder): skipped, not added
    again = [tmp_path / "photos" / ".." / "photos" / "a.png", tmp_path / "photos"]
    assert s.add_images(again) == [] and len(s) == 2
    assert s.progress() == {"todo": 2, "posed": 0, "skipped": 0}


def test_unreadable_image_is_refused_and_nothing_added(ch, photos, tmp_path):
    s = Session.new(ch)
    bad = tmp_path / "photos" / "broken.png"
    bad.write_text("not a png")
    with pytest.raises(SessionError, match=r"broken.png: not an image"):
        s.add_images([photos[0], bad])
    with pytest.raises(SessionError, match=r"gone.jpg: cannot read"):
        s.add_images([tmp_path / "gone.jpg"])
    assert len(s) == 0 and not s.dirty


def test_round_trip_relative_paths_and_edits(ch, photos, tmp_path):
    outside = _image(tmp_path.parent / f"{tmp_path.name}-outside.png", 100, 80)
    s = Session.new(ch)
    s.add_images([*photos, outside])
    cs = s.constraint_set(0)
    cs.add(Point2D(point="left_wrist", target=(10.0, 20.0), camera="photo", id="w"))
    pose = ch.neutral_pose()
    pose[7] = 0.25
    s.update_item(0, constraints=cs, pose=pose, status="posed", note="nice")
    s.update_item(2, status="skipped")
    s.select(1)
    assert s.dirty
    f = s.save(tmp_path / "s.json")
    assert not s.dirty
    raw = json.loads(f.read_text())
    assert raw["format"] == "posetrace-session" and raw["version"] == 2
    assert [it["image"] for it in raw["items"][:2]] == ["photos/a.png", "photos/b.jpg"]
    assert os.path.isabs(raw["items"][2]["image"])  # outside the session folder
    t = Session.load(f, ch)
    assert t.current == 1 and not t.dirty and t.missing_images() == []
    assert t.to_dict() == s.to_dict()
    assert t.items[0].pose == pytest.approx(list(pose)) and t.items[0].note == "nice"
    assert t.constraint_set(0)["w"].target.tolist() == [10.0, 20.0]
    assert t.progress() == {"todo": 1, "posed": 1, "skipped": 1}
    # the session folder moved whole: photos still found through the relative paths
    moved = tmp_path.parent / f"{tmp_path.name}-moved"
    os.rename(tmp_path, moved)
    try:
        m = Session.load(moved / "s.json", ch)
        assert m.resolve_image(0) == moved / "photos" / "a.png" and m.missing_images() == []
        # save as elsewhere: the paths are rewritten for the new folder
        m.save(moved / "photos" / "inner.json")
        assert json.loads((moved / "photos" / "inner.json").read_text())["items"][0]["image"] == (
            "a.png"
        )
    finally:
        os.rename(moved, tmp_path)


def test_missing_image_is_reported_not_an_error(ch, photos, tmp_path):
    s = Session.new(ch)
    s.add_images(photos)
    s.update_item(1, note="keep me")
    s.save(tmp_path / "s.json")
    photos[1].unlink()
    t = Session.load(tmp_path / "s.json", ch)
    assert t.missing_images() == [1] and t.items[1].note == "keep me"


def test_update_item_validates_and_keeps_the_item(ch, photos):
    s = Session.new(ch)
    s.add_images(photos)
    before = s.items[0].to_dict()
    bad = [
        ({"pose": [0.0] * 12}, rf"items\[0\].pose: expected {ch.n_pose} numbers, got 12"),
        ({"pose": [math.nan] * ch.n_pose}, r"items\[0\].pose\[0\]: must be finite"),
        ({"status": "done"}, r"items\[0\].status: expected one of todo, posed, skipped"),
        ({"status": "posed"}, r"'posed' needs a pose"),
        ({"note": 3}, r"items\[0\].note: expected a string"),
        ({"image": "x.png"}, r"cannot set field\(s\) image"),
    ]
    for fields, msg in bad:
        with pytest.raises(SessionError, match=msg):
            s.update_item(0, **fields)
    d = s.items[0].constraints | {"constraints": [{"type": "point2d", "point": "elbow"}]}
    with pytest.raises(SessionError, match=r"items\[0\].constraints: constraints\[0\]"):
        s.update_item(0, constraints=d)
    with pytest.raises(SessionError, match="no item 5"):
        s.update_item(5, note="x")
    assert s.items[0].to_dict() == before


def test_remove_move_select(ch, photos, tmp_path):
    s = Session.new(ch)
    s.add_images([*photos, _image(tmp_path / "c.png")])
    s.select(2)
    s.move(2, 0)
    assert s.current == 0 and s.items[0].image.endswith("c.png")
    s.remove(1)
    assert [p.name for p in map(s.resolve_image, range(2))] == ["c.png", "b.jpg"]
    assert s.current == 0 and s.next_todo() == 1
    s.remove(0)
    assert s.current == 0 and len(s) == 1


def _saved(ch, photos, tmp_path):
    s = Session.new(ch)
    s.add_images(photos)
    s.update_item(0, note="first")
    s.update_item(1, note="second")
    return s, s.save(tmp_path / "s.json")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(format="something-else"), "field 'format': expected 'posetrace-session'"),
        (lambda d: d.update(version=3), "field 'version': unsupported 3"),
        (lambda d: d.update(extra=1), r"unknown field\(s\) extra"),
        (lambda d: d.update(current=7), "field 'current': 7 is not an item"),
        (lambda d: d["items"][1].update(pose=[0.0] * 12), r"items\[1\].pose: expected 44 numbers, got 12"),
        (lambda d: d["items"][1].update(pose=[1.0] * 43 + [True]), r"items\[1\].pose\[43\]: expected a number"),
        (lambda d: d["items"][0].update(status="finished"), r"items\[0\].status: expected one of"),
        (lambda d: d["items"][0].update(image=""), r"items\[0\].image: expected a file path"),
        (lambda d: d["items"][1].pop("constraints"), r"items\[1\].constraints: missing"),
        (lambda d: d["items"][1]["constraints"]["constraints"].append(
            {"type": "point2d", "point": "left_knee", "target": [1, 2], "camera": "side"}),
         r"items\[1\].constraints: constraints\[0\].*unknown camera 'side'"),
    ],
)  # fmt: skip
def test_bad_session_files_name_file_and_field(ch, photos, tmp_path, edit, message):
    _, f = _saved(ch, photos, tmp_path)
    d = json.loads(f.read_text())
    edit(d)
    f.write_text(json.dumps(d))
    with pytest.raises(SessionError, match=message) as e:
        Session.load(f, ch)
    assert str(e.value).startswith(f"{f}: ")


def test_nan_pose_and_malformed_json_in_the_file(ch, photos, tmp_path):
    _, f = _saved(ch, photos, tmp_path)
    d = json.loads(f.read_text())
    d["items"][0]["pose"] = [0.0] * 43 + [float("nan")]
    f.write_text(json.dumps(d))  # Python writes (and reads) NaN: it must not get in
    with pytest.raises(SessionError, match=r"s.json:1: NaN is not a JSON number"):
        Session.load(f, ch)
    s, _ = _saved(ch, photos, tmp_path)  # and through the API: the field is named
    with pytest.raises(SessionError, match=r"items\[0\].pose\[43\]: must be finite"):
        s.update_item(0, pose=[0.0] * 43 + [float("nan")])
    f.write_text('{\n "format": "posetrace-session",\n "version": 1,\n "items": [,]\n}\n')
    with pytest.raises(SessionError, match=r"s.json:4: not valid JSON"):
        Session.load(f, ch)


def test_autosave_and_recovery(ch, photos, tmp_path):
    s, f = _saved(ch, photos, tmp_path)
    auto = Session.autosave_path(f)
    assert auto.name == "s.json.autosave"
    assert not s.autosave() and not auto.exists()  # nothing to save
    assert not Session.has_recovery(f)
    s.update_item(0, note="unsaved edit")
    assert s.autosave() and auto.exists()
    assert not s.autosave()  # no edit since
    assert json.loads(f.read_text())["items"][0]["note"] == "first"  # the file untouched
    assert Session.has_recovery(f)
    # "crash": a new process sees the autosave
    r = Session.recover(f, ch)
    assert r.items[0].note == "unsaved edit" and r.dirty and r.path == f
    r.save()
    assert not auto.exists() and not Session.has_recovery(f)
    assert Session.load(f, ch).items[0].note == "unsaved edit"
    # an autosave older than the file (saved since) is not offered
    s.update_item(1, note="x")
    s.autosave()
    os.utime(auto, ns=(1, 1))
    assert not Session.has_recovery(f)


def test_a_json_sessions_autosave_holds_only_its_edits_and_recovers_them(ch, tmp_path):
    """The autosave of a JSON session is its edits against the file (photos named by
    their place in it), not the session: recovered, it gives the edited session."""
    folder = tmp_path / "photos"
    paths = [_image(folder / f"p{i:02d}.png", 64, 48) for i in range(30)]
    s = Session.new(ch)
    s.add_images(paths[:25])
    pose = [0.0] * ch.n_pose
    for i in range(25):
        s.update_item(i, pose=pose, status="posed", note=f"photo {i}")
    f = s.save(tmp_path / "s.json")
    whole = f.stat().st_size
    auto = Session.autosave_path(f)
    s.update_item(3, note="unsaved edit")
    s.update_item(7, pose=[0.01] * ch.n_pose)
    s.remove(10)
    s.add_images(paths[25:27])
    moved = tmp_path / "elsewhere" / "p05.png"
    moved.parent.mkdir()
    shutil.copy(paths[5], moved)
    s.relocate(5, moved)
    s.select(20)
    assert s.autosave()
    j = json.loads(auto.read_text())
    assert j["format"] == "posetrace-session-journal" and j["removed"] == [10]
    assert [r.get("key") for r in j["rows"]] == [3, 5, 7, None, None]
    assert j["rows"][0]["fields"] == {"note": "unsaved edit"}
    assert j["rows"][1]["fields"] == {"image": str(moved)}
    assert auto.stat().st_size < whole / 3  # the edits, not the session
    r = Session.recover(f, ch)
    assert r.to_dict(tmp_path) == s.to_dict(tmp_path) and r.dirty and r.current == 20
    # recovered and edited again: its autosave is still against the same file
    r.update_item(0, note="after recovery")
    assert r.autosave()
    t = Session.recover(f, ch)
    assert t.items[0].note == "after recovery" and t.to_dict(tmp_path) == r.to_dict(tmp_path)
    t.save()
    assert not auto.exists()
    assert Session.load(f, ch).to_dict(tmp_path) == r.to_dict(tmp_path)


def test_a_json_autosave_is_whole_after_a_move_and_refused_for_a_changed_file(ch, photos, tmp_path):
    s, f = _saved(ch, photos, tmp_path)
    auto = Session.autosave_path(f)
    s.move(1, 0)  # not said by the photos' places in the file: the whole session
    assert s.autosave()
    assert json.loads(auto.read_text())["format"] == "posetrace-session"
    r = Session.recover(f, ch)
    assert [it.note for it in r.items] == ["second", "first"]
    r.update_item(0, note="edited")  # recovered from a whole autosave: whole again
    assert r.autosave() and json.loads(auto.read_text())["format"] == "posetrace-session"
    # edits for the file as it was: refused once the file was written by someone else
    s, f = _saved(ch, photos, tmp_path)
    s.update_item(0, note="unsaved edit")
    assert s.autosave()
    other = Session.load(f, ch)
    other.update_item(1, note="another process's")
    other.save()
    os.utime(auto)  # still newer than the file: offered
    assert Session.has_recovery(f)
    with pytest.raises(SessionError, match=r"s\.json\.autosave: its edits are for s\.json as it"):
        Session.recover(f, ch)
    assert auto.exists()  # kept: nothing lost
    f.unlink()
    with pytest.raises(SessionError, match=r"s\.json\.autosave: .* s\.json, which is gone"):
        Session.recover(f, ch)


def test_cli_refuses_to_overwrite_unsaved_work(ch, photos, tmp_path, capsys):
    s, f = _saved(ch, photos, tmp_path)
    s.update_item(0, note="in the application")
    s.autosave()
    code, _, err = _run(capsys, "session", "solve", f)
    _one_line_error(code, err, "s.json.autosave is newer")
    code, out, _ = _run(capsys, "session", "info", f, "--json")
    assert code == 0 and json.loads(out)["recovery"] is True


# --------------------------------------------------------------- the command line


def _natural_pose(ch):
    """A natural pose: a sample of the shipped prior, standing, turned a little, centred
    on the default photo camera's target (the origin)."""
    from core.prior import load_prior
    from core.prior.sample import sample_poses
    from core.resources import DEFAULT_PRIOR, resource_path

    prior = load_prior(resource_path(DEFAULT_PRIOR))
    x = sample_poses(prior, ch, 1, random_state=np.random.default_rng(3)).X[0]
    x[1] -= 0.9  # the pelvis near the camera's target
    x[3:6] = [0.05, 0.4, 0.0]
    return x


#: The BODY_25 keypoints a detector gives, as body points of the character.
def _detector_points(ch):
    return {n: kp.body_point(ch, n) for n in kp.OPENPOSE_BODY25 if kp.body_point(ch, n)}


def _openpose_file(path, ch, x, cam):
    pts = _detector_points(ch)
    spec = [(p["joint"], p["offset"]) if isinstance(p, dict) else p for p in pts.values()]
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, spec)))
    flat = np.zeros((25, 3))
    for n, px in zip(pts, y, strict=True):
        flat[kp.OPENPOSE_BODY25.index(n)] = [px[0], px[1], 0.9]
    other = np.zeros((25, 3))  # a small bystander with high confidence
    other[:, :2] = np.array([30.0, 40.0]) + np.random.default_rng(1).uniform(0, 60, (25, 2))
    other[:, 2] = 0.95
    people = [
        {"pose_keypoints_2d": other.ravel().tolist()},
        {"pose_keypoints_2d": flat.ravel().tolist()},
    ]
    path.write_text(json.dumps({"version": 1.3, "people": people}))
    return dict(zip(pts, y, strict=True))


def test_cli_new_import_solve_export(ch, tmp_path, capsys):
    folder = tmp_path / "shoot"
    _image(folder / "pose.jpg", 1280, 960)
    _image(folder / "other.png", 640, 480)
    _image(folder / "sub" / "pose.png", 640, 480)  # not in the folder itself
    f = tmp_path / "s.json"
    code, out, err = _run(capsys, "session", "new", folder, folder / "sub" / "pose.png", "-o", f)
    assert code == 0, err
    s = Session.load(f, ch)
    assert [s.resolve_image(i).name for i in range(len(s))] == ["other.png", "pose.jpg", "pose.png"]
    code, _, err = _run(capsys, "session", "new", folder, "-o", f)
    _one_line_error(code, err, "exists")

    # keypoints of a natural pose, projected through the photo's own camera; the
    # stem "pose" names two photos (pose.jpg, sub/pose.png): make the name unique
    cam = s.constraint_set(1).cameras["photo"]
    x_true = _natural_pose(ch)
    kdir = tmp_path / "openpose"
    kdir.mkdir()
    targets = _openpose_file(kdir / "pose.jpg_keypoints.json", ch, x_true, cam)
    code, out, err = _run(capsys, "session", "import-keypoints", f, kdir)
    assert code == 0, err
    s = Session.load(f, ch)
    got = [c for c in s.constraint_set(1) if c.source == "keypoints"]
    assert len(got) == len(targets) == 16  # the big person, not the bystander

    code, out, err = _run(capsys, "session", "solve", f)
    assert code == 0, err
    s = Session.load(f, ch)
    assert s.progress() == {"todo": 2, "posed": 1, "skipped": 0}  # the others have no constraints
    x = np.array(s.items[1].pose)
    pts = _detector_points(ch)
    spec = [(p["joint"], p["offset"]) if isinstance(p, dict) else p for p in pts.values()]
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, spec)))
    err_px = np.linalg.norm(y - np.array(list(targets.values())), axis=1)
    nose = list(targets).index("nose")  # its sigma is 3x larger: fitted more loosely
    assert np.median(err_px) < 2.0 and np.delete(err_px, nose).max() < 4.0, err_px
    assert err_px[nose] < 10.0, err_px

    code, out, err = _run(capsys, "session", "info", f, "--json")
    info = json.loads(out)
    assert info["progress"]["posed"] == 1 and info["photos"][1]["keypoints"] == 16

    # export: one BVH per posed item, read back
    s.update_item(2, pose=x, status="posed")  # sub/pose.png: the same stem as pose.jpg
    s.save()
    out_dir = tmp_path / "bvh"
    code, out, err = _run(
        capsys, "session", "export", f, "-o", out_dir, "--unit", "m", "--placement", "camera"
    )
    assert code == 0, err
    files = sorted(p.name for p in out_dir.iterdir())
    assert files == ["pose-2.bvh", "pose.bvh"]
    m = read_bvh(out_dir / "pose.bvh")
    assert m.num_frames == 1 and m.skeleton.num_joints == len(ch.joints)
    root = m.skeleton.names[0]
    assert m.channel(root, "Yposition")[0] == pytest.approx(x[1], abs=1e-4)  # metres, as solved
    # by default on the floor over the origin (tests/test_export_placement.py reads it back)
    code, out, err = _run(capsys, "session", "export", f, "-o", tmp_path / "floor", "--unit", "m")
    assert code == 0, err
    m = read_bvh(tmp_path / "floor" / "pose.bvh")
    assert m.channel(root, "Xposition")[0] == pytest.approx(0.0, abs=1e-6)
    assert m.channel(root, "Zposition")[0] == pytest.approx(0.0, abs=1e-6)


def _posable_session(ch, tmp_path, n=3):
    s = Session.new(ch)
    s.add_images([_image(tmp_path / f"p{i}.png", 1280, 960) for i in range(n)])
    x = _natural_pose(ch)
    for i in range(n):
        cs = s.constraint_set(i)
        cam = cs.cameras["photo"]
        names = ["head", "left_wrist", "right_wrist", "left_ankle", "right_ankle", "pelvis"]
        y = cam.project(K.point_positions(ch, x, K.compile_points(ch, names)))
        for nm, t in zip(names, y, strict=True):
            cs.add(Point2D(point=nm, target=t, camera="photo"))
        s.update_item(i, constraints=cs)
    return s, s.save(tmp_path / "s.json")


def test_cli_solve_continues_after_a_failure_and_saves_each_item(ch, tmp_path, capsys, monkeypatch):
    from core.errors import ConstraintError
    from core.solve.solver import Solver

    _, f = _posable_session(ch, tmp_path)
    real, calls = Solver.solve, []

    def flaky(self, cset, *a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise ConstraintError("the second photo cannot be solved")
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(self, cset, *a, **kw)

    monkeypatch.setattr(Solver, "solve", flaky)  # in this process: one worker, this one
    code, out, err = _run(capsys, "session", "solve", f, "--workers", "1")
    assert code == 1 and "items[1]" in err and "cannot be solved" in err, (err, calls)
    s = Session.load(f, ch)
    assert [it.status for it in s.items] == ["posed", "todo", "posed"]
    # --only-todo: only the failed one; Ctrl-C there keeps what was saved
    code, _, err = _run(capsys, "session", "solve", f, "--only-todo", "--workers", "1")
    assert code == 130 and len(calls) == 4
    assert [it.status for it in Session.load(f, ch).items] == ["posed", "todo", "posed"]
    code, _, _ = _run(capsys, "session", "solve", f, "--only-todo", "--workers", "1")
    assert code == 0 and len(calls) == 5
    assert Session.load(f, ch).progress()["posed"] == 3


def test_cli_bad_files_are_one_line_errors(ch, photos, tmp_path, capsys):
    _, f = _saved(ch, photos, tmp_path)
    d = json.loads(f.read_text())
    d["items"][1]["pose"] = [0.0] * 12
    f.write_text(json.dumps(d))
    for cmd in ("info", "solve"):
        code, _, err = _run(capsys, "session", cmd, f)
        _one_line_error(code, err, "s.json", "items[1].pose: expected 44 numbers, got 12")
    code, _, err = _run(
        capsys, "session", "new", tmp_path / "nothing-here", "-o", tmp_path / "n.json"
    )
    _one_line_error(code, err, "nothing-here")
    bad = tmp_path / "k.json"
    bad.write_text(json.dumps({"people": [{"pose_keypoints_2d": [1] * 10}]}))
    _saved(ch, photos, tmp_path)
    code, _, err = _run(capsys, "session", "import-keypoints", f, bad)
    _one_line_error(
        code, err, "k.json: people[0].pose_keypoints_2d: expected 75 or 54 numbers, got 10"
    )


def test_phone_photos_are_measured_upright(tmp_path):
    """A JPEG stored landscape with EXIF orientation 6 is seen (and detected) portrait."""
    PIL = pytest.importorskip("PIL.Image")
    from core.annotate.session import image_size

    img = PIL.new("RGB", (640, 480), (120, 80, 40))
    exif = img.getexif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise to view
    p = tmp_path / "phone.jpg"
    img.save(p, exif=exif)
    assert image_size(p) == (480, 640)


def test_discarded_work_takes_only_its_own_autosave(ch, photos, tmp_path):
    s, f = _saved(ch, photos, tmp_path)
    auto = Session.autosave_path(f)
    other = Session.load(f, ch)  # another process on the same file, with no autosave
    s.update_item(0, note="unsaved edit")
    assert s.autosave()
    other.update_item(1, note="its own edit")
    assert not other.discard_autosave() and auto.exists()  # not its file to drop
    assert s.discard_autosave() and not auto.exists() and not Session.has_recovery(f)
    assert not s.discard_autosave()  # nothing left
    assert s.autosave() and auto.exists()  # kept open after all: autosaved again
    # "No" to recovering it: dropped, not offered again; a file already gone is fine
    assert Session.drop_recovery(f) and not Session.has_recovery(f)
    assert not Session.drop_recovery(f)
    s.update_item(0, note="again")
    s.autosave()
    r = Session.recover(f, ch)  # recovered work is the recovering object's to drop
    assert r.discard_autosave() and not auto.exists()
