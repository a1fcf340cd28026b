"""Every JSON reader refuses bad input cleanly (constraint sets, sessions, keypoints).

One bounded reading path (:func:`core.util.fileio.loads_json`): depth, number size, NaN;
then each file's own checks, which name the field. Fuzzed: only the area's error or
success ever comes out, and what loads also saves, solves and exports.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from fuzzing import fuzz_settings, mutated_json
from hypothesis import given

from core import limits
from core.annotate.posing import default_camera
from core.annotate.session import Session
from core.body.skeleton import default_character
from core.errors import ConstraintError, PosetraceError, SessionError
from core.photo.keypoints import read_keypoints
from core.solve.constraints import (
    ConstraintSet,
    Distance2D,
    Distance3D,
    Fixed,
    Orientation2D,
    Point2D,
    Point3D,
)
from core.solve.problem import Problem
from core.util.fileio import loads_json, read_json

CH = default_character()


def _cset() -> ConstraintSet:
    from core.solve.sketch import add_limb_sketch

    cs = ConstraintSet(CH, cameras={"photo": default_camera(CH, 1280, 960)})
    cs.extend(
        [
            Point2D(point="head", target=(640.0, 200.0), camera="photo"),
            Point2D(
                point={"joint": "lradius", "offset": [0.0, 0.02, 0.1]},
                target=(700.0, 400.0),
                camera="photo",
                sigma=3.0,
            ),
            Point3D(point="pelvis", target=(0.0, 0.9, 0.0)),
            Fixed(point="left_ankle", target=(0.1, 0.05, 0.0)),
            Distance3D(a="left_wrist", b="right_wrist", distance=0.5),
            Distance2D(a="left_knee", b="right_knee", distance=80.0, camera="photo"),
            Orientation2D(a="rfemur", b="rfemur.end", direction=(0.0, 1.0), camera="photo"),
        ]
    )
    add_limb_sketch(cs, [(600, 300), (650, 400), (700, 500)], limb="left_arm")
    return cs


CSET = _cset().to_dict()
POSE = [float(v) for v in CH.neutral_pose()]
SESSION = {
    "format": "posetrace-session",
    "version": 1,
    "current": 1,
    "items": [
        {"image": "a.jpg", "status": "posed", "note": "n", "pose": POSE, "constraints": CSET},
        {"image": "sub/b.png", "constraints": {"format": "posetrace-constraints", "version": 1}},
    ],
}
COCO = [
    {"image_id": 1, "keypoints": [float(10 * k + 5) for k in range(51)], "score": 0.9},
    {"image_id": "a", "keypoints": [1.0, 2.0, 0.8] * 17},
]
COCO_DATASET = {
    "images": [{"id": 1, "file_name": "a.jpg", "width": 1280, "height": 960}],
    "annotations": [{"image_id": 1, "keypoints": [100.0, 200.0, 2] * 17}],
}
OPENPOSE = {"people": [{"pose_keypoints_2d": [100.0, 200.0, 0.7] * 25}]}


# --- the bounded JSON path -----------------------------------------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        ("[" * 100_000 + "]" * 100_000, r"x.json:1: nested more than 100 levels deep"),
        ('{"a":\n' + "[" * 101 + "]" * 101 + "}", r"x.json:2: nested more than 100"),
        ("1" * 5000, r"x.json:1: number out of range: 1{20}\.\.\. \(5000 chars\)"),
        ('{"sigma":\n 1e400}', r"x.json:2: number out of range: 1e400"),
        ("[1, 2,\n\n -1e16]", r"x.json:3: number out of range: -1e16"),
        ("[10000000000000000]", r"number out of range: 10000000000000000"),
        ('{"a": NaN}', r"x.json:1: NaN is not a JSON number"),
        ("[\n-Infinity]", r"x.json:2: -Infinity is not a JSON number"),
        ("[1,]", r"x.json:1: not valid JSON"),
    ],
)
def test_the_json_path_bounds_depth_and_numbers(text, message):
    with pytest.raises(ConstraintError, match=message):
        loads_json(text, ConstraintError, "x.json")


def test_numbers_at_the_limits_and_deep_strings_are_fine():
    d = loads_json(
        '[1e15, -1e15, 999999999999999, 5e-324, "[[[[[[' + "[" * 500 + '"]', SessionError
    )
    assert d[:4] == [1e15, -1e15, 999999999999999, 5e-324]
    deep = "[" * limits.MAX_JSON_DEPTH + "]" * limits.MAX_JSON_DEPTH
    assert loads_json(deep, SessionError) == json.loads(deep)


def test_a_fifo_or_a_folder_is_refused_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "c.json"
    os.mkfifo(fifo)
    with pytest.raises(ConstraintError, match="not a regular file"):
        ConstraintSet.load(fifo, CH)
    with pytest.raises(SessionError, match="is a folder"):
        Session.load(tmp_path)


# --- type mismatches name the field (the bad-inputs cases) -----------------------------


def _load_cset(tmp_path, d):
    p = tmp_path / "c.json"
    p.write_text(json.dumps(d))
    return ConstraintSet.load(p, CH)


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda c: c.update(type=[]),
            r"constraints\[0\]: field 'type': unknown constraint type \[\]",
        ),
        (lambda c: c.update(camera={}), r"field 'camera': expected a camera name, got \{\}"),
        (lambda c: c.update(point={"joint": "lradius", "offset": [[0, 0.02, 0.1]]}), r"'offset'"),
        (lambda c: c.update(point={"joint": ["x"]}), r"field 'point': 'joint': expected a joint"),
        (lambda c: c.update(point=["lradius", [0, 0, 0]]), r"field 'point': expected a body"),
        (lambda c: c.update(point={"joint": "lradius", "offset": [0, 11, 0]}), r"within \+-10"),
        (lambda c: c.update(target=[[1, 2]]), r"field 'target': expected 2 numbers, got 1"),
        (lambda c: c.update(target=[1, True]), r"field 'target': expected 2 numbers"),
        (lambda c: c.update(target=[1, 2e6]), r"field 'target': must be within \+-1e\+06"),
        (lambda c: c.update(sigma=[1]), r"field 'sigma': expected a number, got \[1\]"),
        (lambda c: c.update(sigma=True), r"field 'sigma': expected a number"),
        (lambda c: c.update(sigma=1e-12), r"field 'sigma': 1e-12 is below the minimum 0.002"),
        (lambda c: c.update(id=[1]), r"field 'id': expected a non-empty string"),
    ],
)
def test_every_type_mismatch_names_the_field(tmp_path, edit, message):
    d = json.loads(json.dumps(CSET))
    edit(d["constraints"][0])
    with pytest.raises(ConstraintError, match=message) as e:
        _load_cset(tmp_path, d)
    assert str(e.value).startswith(f"{tmp_path / 'c.json'}: constraints[0]")


def test_the_sigma_minimum_is_per_type_and_documented(tmp_path):
    from core.solve.constraints import DEFAULT_SIGMA, min_sigma

    for kind, s in DEFAULT_SIGMA.items():
        assert min_sigma(kind) == pytest.approx(s * limits.MIN_SIGMA_FRACTION)
    d = json.loads(json.dumps(CSET))
    d["constraints"][2]["sigma"] = min_sigma("point3d")  # at the minimum: accepted
    assert _load_cset(tmp_path, d)
    text = (Path(__file__).parents[1] / "docs" / "limits.md").read_text()
    assert "sigma" in text and "0.002 px" in text


def test_camera_fields_are_checked_for_type_and_size(tmp_path):
    for field, value, message in [
        ("width", [1280], "expected an integer"),
        ("fx", {"a": 1}, "expected a number"),
        ("width", 10**6 + 1, "at most 1,000,000 pixels"),
        ("R", "eye", "expected numbers of shape"),
    ]:
        d = json.loads(json.dumps(CSET))
        d["cameras"]["photo"][field] = value
        with pytest.raises(ConstraintError, match=message):
            _load_cset(tmp_path, d)
    d = json.loads(json.dumps(CSET))
    d["cameras"]["photo"].update(width=100_000, height=100_000)
    with pytest.raises(ConstraintError, match="more than 100,000,000 pixels"):
        _load_cset(tmp_path, d)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["items"][0].update(pose=[1e308] + POSE[1:]), r"number out of range: 1e\+308"),
        (
            lambda d: d["items"][0].update(pose=[2e4] + POSE[1:]),
            r"items\[0\].pose\[0\]: must be within",
        ),
        (lambda d: d["items"][0].update(image="x" * 300 + ".jpg"), r"items\[0\].image: file name"),
        (lambda d: d["items"][0].update(image="a/" * 2100), r"items\[0\].image: 4,200 characters"),
        (lambda d: d["items"][0].update(image="a\0.jpg"), r"items\[0\].image: .*NUL"),
        (lambda d: d["items"][0].update(status=["todo"]), r"items\[0\].status: expected one of"),
        (
            lambda d: d["items"][0]["constraints"]["constraints"][1].update(
                point={"joint": "lradius", "offset": [[0, 0.02, 0.1]]}
            ),
            r"items\[0\].constraints: constraints\[1\]: .*'offset': expected 3 numbers",
        ),
    ],
)
def test_a_session_refuses_on_load_what_would_fail_later(tmp_path, edit, message):
    d = json.loads(json.dumps(SESSION))
    edit(d)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SessionError, match=message):
        Session.load(p, CH)


def test_keypoint_ids_and_numbers_of_the_wrong_type(tmp_path):
    p = tmp_path / "kp.json"
    for doc, message in [
        ({"images": [{"id": [1], "file_name": "a.jpg"}], "annotations": []}, r"images\[0\].id"),
        ([{"image_id": {"a": 1}, "keypoints": [1.0] * 51}], r"\[0\].image_id: expected"),
        ([{"image_id": 1, "keypoints": [10**20] + [1.0] * 50}], r"number out of range"),
        ([{"image_id": 1, "keypoints": [2e6] + [1.0] * 50}], r"\[0\].keypoints\[0\]: must be"),
    ]:
        p.write_text(json.dumps(doc))
        with pytest.raises(SessionError, match=message):
            read_keypoints(p)


def test_a_long_image_name_still_exports(tmp_path):
    d = json.loads(json.dumps(SESSION))
    d["items"][0]["image"] = "x" * 250 + ".jpg"
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    s = Session.load(p, CH)
    assert s.missing_images() == [0, 1]
    (out,) = s.export_bvhs(tmp_path / "exp")
    assert out.is_file() and len(out.name) <= limits.MAX_NAME_BYTES


def test_a_session_with_100000_items_is_refused_quickly(tmp_path):
    item = '{"image": "a.jpg", "constraints": {}}'
    p = tmp_path / "s.json"
    p.write_text(
        '{"format": "posetrace-session", "version": 1, "items": ['
        + ", ".join([item] * 100_000)
        + "]}"
    )
    t0 = time.perf_counter()
    with pytest.raises(SessionError, match=r"field 'items': 100,000 photos, more than the 10,000"):
        Session.load(p, CH)
    assert time.perf_counter() - t0 < 10.0  # seconds on a loaded machine; was over 180 s


# --- fuzz ------------------------------------------------------------------------------


def _write(tmp_path_factory, text: str, name: str):
    p = tmp_path_factory.mktemp("fuzz") / name
    p.write_text(text, encoding="utf-8", errors="surrogatepass")
    return p


@fuzz_settings(60)
@given(text=mutated_json(CSET))
def test_fuzz_constraint_json(tmp_path_factory, text):
    p = _write(tmp_path_factory, text, "c.json")
    try:
        cs = ConstraintSet.load(p, CH)
    except ConstraintError as exc:
        assert str(exc).startswith(str(p))
        return
    # accepted on load: saves, loads back the same, and its energy terms are finite
    again = tmp_path_factory.mktemp("again") / "c.json"
    cs.save(again)
    json.loads(again.read_text(), parse_constant=lambda s: pytest.fail(f"{s} written"))
    assert ConstraintSet.load(again, CH).to_dict() == cs.to_dict()
    if cs.enabled():
        pb = Problem.compile(CH, cs.enabled(), cs.cameras)
        r, J = pb.residuals(CH.neutral_pose())
        assert np.all(np.isfinite(r)) and np.all(np.isfinite(J))


@fuzz_settings(40)
@given(text=mutated_json(SESSION))
def test_fuzz_session_json(tmp_path_factory, text):
    p = _write(tmp_path_factory, text, "s.json")
    try:
        s = Session.load(p, CH)
    except SessionError as exc:
        assert str(exc).startswith(str(p))
        return
    s.missing_images()
    s.progress()
    for i in range(len(s)):
        s.constraint_set(i)
    s.save(p.with_name("saved.json"))
    assert Session.load(p.with_name("saved.json"), CH).to_dict() == s.to_dict()
    s.export_bvhs(p.parent / "exp")


@fuzz_settings(60)
@given(
    text=mutated_json(COCO) | mutated_json(COCO_DATASET) | mutated_json(OPENPOSE),
)
def test_fuzz_keypoint_json(tmp_path_factory, text):
    from core.photo.keypoints import choose_person, to_constraints

    p = _write(tmp_path_factory, text, "kp.json")
    try:
        entries = read_keypoints(p)
    except SessionError as exc:
        assert str(exc).startswith(str(p))
        return
    for e in entries:
        if e.people:
            person = choose_person(e.people, "largest", 0.3)
            for c in to_constraints(CH, person):
                assert np.all(np.isfinite(c.target))


def test_read_json_names_the_file_for_every_error(tmp_path):
    p = tmp_path / "k.json"
    p.write_bytes(b"\xff\xfe not utf-8")
    with pytest.raises(PosetraceError, match=r"k.json: not UTF-8"):
        read_json(p, SessionError)


# --- saves: a full disk names the file, killed saves leave nothing behind -----------------


def test_a_full_disk_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    import errno
    import os

    from core.util import fileio

    target = tmp_path / "s.json"
    target.write_text("old")
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fileio.os, "fsync", full)
    with pytest.raises(OSError, match="No space left on device") as e:
        fileio.atomic_write_text(target, "new")
    assert e.value.filename == str(target) and e.value.errno == errno.ENOSPC
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temporary left
    monkeypatch.setattr(fileio.os, "fsync", real_fsync)

    class FullFile:  # a write that fails half-way, as a full disk does
        def __init__(self, fh):
            self.fh = fh

        def write(self, _):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    s = Session.new(CH)
    with pytest.raises(OSError) as e:
        with fileio.atomic_open(target, "w") as fh:
            FullFile(fh).write("x")
    assert e.value.filename == str(target)
    s.save(target)  # the disk has room again: the save works
    assert json.loads(target.read_text())["format"] == "posetrace-session"


def test_the_cli_prints_the_file_on_a_full_disk(tmp_path, monkeypatch, capsys):
    import errno

    from core.cli import main as cli
    from core.util import fileio

    c = tmp_path / "c.json"
    _cset().save(c)
    monkeypatch.setattr(
        fileio.os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left"))
    )
    out = tmp_path / "pose.bvh"
    assert cli.main(["solve", str(c), "-o", str(out), "--max-seconds", "1", "--no-flips"]) == 2
    err = capsys.readouterr().err
    assert f"posetrace: error: {out}: cannot write (No space left)" in err
    assert not out.exists()


def test_killed_saves_temporaries_are_removed_by_the_next_save(tmp_path):
    import os
    import subprocess
    import sys

    from core.util import fileio

    target = tmp_path / "s.json"
    # a save killed mid-write: another process made a temporary and died
    code = (
        "import os, sys, tempfile; sys.path.insert(0, sys.argv[2]);"
        "from core.util.fileio import _tmp_prefix; from pathlib import Path;"
        "t = Path(sys.argv[1]);"
        "fd, p = tempfile.mkstemp(prefix=f'{_tmp_prefix(t)}{os.getpid()}-', suffix='.tmp',"
        " dir=t.parent); os.write(fd, b'half'); os.kill(os.getpid(), 9)"
    )
    for _ in range(3):
        subprocess.run([sys.executable, "-c", code, str(target), str(Path(__file__).parents[1])])
    legacy = tmp_path / ".s.json.abcd1234.tmp"  # an older posetrace's, an hour old
    legacy.write_text("half")
    os.utime(legacy, (time.time() - 3600, time.time() - 3600))
    fresh_legacy = tmp_path / ".s.json.zzzz9999.tmp"  # maybe a save running right now
    fresh_legacy.write_text("half")
    live = tmp_path / f".s.json.{os.getppid()}-running.tmp"  # a live process's save
    live.write_text("half")
    other = tmp_path / ".s.json.autosave.1-x.tmp"  # another file's temporary
    other.write_text("half")
    stale = sorted(p.name for p in tmp_path.glob(".s.json.*.tmp"))
    assert len(stale) == 7
    fileio.atomic_write_text(target, "{}")
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([".s.json.autosave.1-x.tmp", fresh_legacy.name, live.name, "s.json"])


def _schema_readers():
    """(name, a valid file's dict, the reader, its error type, format field, version
    field) for every reader of a posetrace JSON file with a format and a version."""
    from core.body.proportions import read_spread
    from core.body.skeleton import Character
    from core.errors import DatasetError, MocapFormatError, ModelFormatError
    from core.resources import DEFAULT_PRIOR, resource_path
    from core.retarget.schemes import load_joint_map
    from core.training.train import read_sidecar, sidecar_path

    def shipped(name):
        return json.loads(resource_path(name).read_text())

    joint_map = {"format": "posetrace-joint-map", "version": 1, "scheme": "none",
                 "joints": {"hips": "pelvis_jnt"}}  # fmt: skip
    session = {"format": "posetrace-session", "version": 2, "items": []}
    return [
        ("constraint set", _cset().to_dict(), lambda p: ConstraintSet.load(p, CH),
         ConstraintError, "format", "version"),
        ("session", session, Session.load, SessionError, "format", "version"),
        ("character", shipped("character.json"), Character.load, DatasetError, "format",
         "version"),
        ("spread", shipped("proportions.json"), read_spread, DatasetError, "format", "version"),
        ("joint map", joint_map, load_joint_map, MocapFormatError, "format", "version"),
        ("sidecar", json.loads(sidecar_path(resource_path(DEFAULT_PRIOR)).read_text()),
         read_sidecar, ModelFormatError, None, "sidecar_version"),
    ]  # fmt: skip


@pytest.mark.parametrize("case", _schema_readers(), ids=lambda c: c[0])
def test_every_reader_checks_format_and_version_the_same_way(tmp_path, case):
    """One check (core.util.fileio.check_format) behind every schema-versioned file: a
    wrong or missing format or version, or not an object, is one error of the area's
    type that names the file and the field."""
    _name, good, read, error, fmt, ver = case
    p = tmp_path / "f.json"
    p.write_text(json.dumps(good))
    read(p)  # the valid file loads
    edits = [
        (lambda d: d.update({ver: 99}), rf"field '{ver}': unsupported 99 \(this posetrace reads"),
        (lambda d: d.update({ver: True}), rf"field '{ver}': unsupported True"),
        (lambda d: d.pop(ver), rf"field '{ver}' is missing"),
    ]
    if fmt is not None:
        edits += [
            (lambda d: d.update({fmt: "other"}), rf"field '{fmt}': expected '{good[fmt]}', got 'other'"),
            (lambda d: d.pop(fmt), rf"field '{fmt}' is missing \(expected '{good[fmt]}'"),
        ]  # fmt: skip
    for edit, message in edits:
        d = json.loads(json.dumps(good))
        edit(d)
        p.write_text(json.dumps(d))
        with pytest.raises(error, match=message) as info:
            read(p)
        assert str(info.value).startswith(str(p)), str(info.value)
    p.write_text("[1, 2]")
    with pytest.raises(error, match=r"is a JSON object, got list") as info:
        read(p)
    assert str(info.value).startswith(str(p))


def test_a_set_of_too_many_constraints_is_refused_before_any_work(tmp_path):
    """380,000 point2d constraints (54 MB, under the JSON limit) took one LM iteration of
    66 s against --max-seconds 5: a set past MAX_CONSTRAINTS is refused on load, naming
    the file and the field, and adding past it is refused too."""
    from core.cli.main import main

    cs = _cset()
    d = cs.to_dict()
    one = next(c for c in d["constraints"] if c["type"] == "point2d")
    d["constraints"] = [dict(one, id=f"c{i}") for i in range(limits.MAX_CONSTRAINTS + 1)]
    f = tmp_path / "many.json"
    f.write_text(json.dumps(d))
    with pytest.raises(ConstraintError, match=r"many\.json: field 'constraints': 5001 constraints"):
        ConstraintSet.load(f, default_character())
    assert main(["solve", str(f), "--max-seconds", "1"]) == 2
    full = ConstraintSet.from_dict(
        dict(d, constraints=d["constraints"][: limits.MAX_CONSTRAINTS]), default_character()
    )
    with pytest.raises(ConstraintError, match="5000 a set may hold"):
        full.add(Point2D(point="head", target=(1.0, 2.0), camera=one["camera"]))
    with pytest.raises(ConstraintError, match="5000 a set may hold"):
        full.extend([Point2D(point="head", target=(1.0, 2.0), camera=one["camera"])])
