"""The session store (SQLite, one row per photo) and batch work on it: what a save
writes, errors naming the file, photo and field, the autosave of a store, results
stored over a concurrent change, two commands on one session, SIGKILL and resume."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.annotate.session import Session
from core.body import kinematics as K
from core.body.skeleton import PHOTO_JOINTS
from core.cli.main import main
from core.errors import SessionError
from core.geometry.camera import PinholeCamera
from core.photo import keypoints as kp_format
from core.resources import resource_path
from core.solve.constraints import Point2D

ROOT = Path(__file__).resolve().parent.parent
KEYPOINTS = ("right_hip", "left_hip", "right_knee", "left_knee", "left_ankle")


def _truth():
    d = json.loads(Path(resource_path("photos/mannequin_kick.json")).read_text())
    return np.array(d["pose"]), PinholeCamera.from_dict(d["camera"])


def _session(ch, folder: Path, n: int, name: str = "s.ptsession", clicks: int = 14) -> Path:
    """``n`` photos (links of one 960x1280 image), each clicked at ``clicks`` joints of
    the mannequin photo's pose."""
    folder.mkdir(parents=True, exist_ok=True)
    src = folder / "photo.jpg"
    assert cv2.imwrite(str(src), np.full((1280, 960, 3), 128, np.uint8))
    files = []
    for i in range(n):
        f = folder / f"p{i:04d}.jpg"
        os.link(src, f)
        files.append(f)
    x, cam = _truth()
    names = list(PHOTO_JOINTS)[:clicks]
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, names)))
    s = Session.new(ch)
    s.add_images(files)
    for i in range(n):
        cs = s.constraint_set(i)
        cs.extend(
            [Point2D(point=m, target=t, camera="photo") for m, t in zip(names, y, strict=True)]
        )
        s.update_item(i, constraints=cs)
    out = s.save(folder / name)
    s.close()
    return out


def _revs(path: Path) -> list[int]:
    with sqlite3.connect(path) as con:
        return [r[0] for r in con.execute("SELECT rev FROM photos ORDER BY pos")]


def _statuses(path: Path) -> list[str]:
    with sqlite3.connect(path) as con:
        return [r[0] for r in con.execute("SELECT status FROM photos ORDER BY pos")]


def _env() -> dict:
    return dict(os.environ) | {"PYTHONPATH": str(ROOT)}


def _posetrace(*argv) -> list[str]:
    return [sys.executable, "-m", "core.cli.main", *map(str, argv)]


# ------------------------------------------------------------------- the store itself


def test_a_save_writes_only_the_changed_photo_and_json_round_trips(ch, tmp_path):
    f = _session(ch, tmp_path / "shoot", 4, clicks=6)
    assert open(f, "rb").read(16) == b"SQLite format 3\x00"
    s = Session.load(f, ch)
    assert s.store is not None and _revs(f) == [0, 0, 0, 0]
    s.update_item(2, note="looked at", pose=np.zeros(ch.n_pose), status="posed")
    s.move(0, 3)
    s.save()
    assert _revs(f) == [0, 1, 0, 1]  # photo 2 (now 1) and the moved photo 0 (now 3)
    assert [Path(s.items.image(i)).name for i in range(4)] == [
        "p0001.jpg", "p0002.jpg", "p0003.jpg", "p0000.jpg",
    ]  # fmt: skip
    t = Session.load(f, ch)
    assert t.items[1].note == "looked at" and t.progress()["posed"] == 1
    assert t.items[1].image == "p0002.jpg"  # relative to the session's folder
    # JSON stays the small, diffable format: export and import give the same document
    code = main(["session", "export-json", str(f), "-o", str(tmp_path / "shoot" / "s.json")])
    assert code == 0
    back = tmp_path / "shoot" / "back.ptsession"
    assert (
        main(["session", "import-json", str(tmp_path / "shoot" / "s.json"), "-o", str(back)]) == 0
    )
    a, b = Session.load(f, ch), Session.load(back, ch)
    assert a.to_dict(f.parent) == b.to_dict(back.parent)
    assert (
        json.loads((tmp_path / "shoot" / "s.json").read_text())["items"][1]["note"] == "looked at"
    )


def test_bad_rows_name_the_file_the_photo_and_the_field(ch, tmp_path):
    f = _session(ch, tmp_path, 3, clicks=6)
    with sqlite3.connect(f) as con:
        con.execute("UPDATE photo_data SET pose='[1, 2]' WHERE id=2")
    s = Session.load(f, ch)  # each photo is validated when it is read
    with pytest.raises(
        SessionError,
        match=r"s\.ptsession: photo 2 \(items\[1\]\)\.pose: expected 44 numbers, got 2",
    ):
        s.items[1]
    assert s.items[0].pose is None  # the others read
    with sqlite3.connect(f) as con:
        con.execute("UPDATE photos SET status='done' WHERE id=3")
    with pytest.raises(
        SessionError, match=r"s\.ptsession: photo 3 \(items\[2\]\)\.status: expected one of"
    ):
        Session.load(f, ch)
    with sqlite3.connect(f) as con:
        con.execute("PRAGMA user_version=7")
    with pytest.raises(
        SessionError, match=r"s\.ptsession: schema version 7 \(this posetrace reads 1\)"
    ):
        Session.load(f, ch)
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE t (x)")
    with pytest.raises(SessionError, match=r"other\.db: schema version 0"):
        Session.load(other, ch)
    junk = tmp_path / "junk.ptsession"
    junk.write_bytes(b"SQLite format 3\x00" + b"\xff" * 200)
    with pytest.raises(SessionError, match=r"junk\.ptsession: damaged session store"):
        Session.load(junk, ch)


def test_the_autosave_of_a_store_holds_only_the_edits(ch, tmp_path):
    f = _session(ch, tmp_path, 50, clicks=6)
    s = Session.load(f, ch)
    s.update_item(7, note="unsaved edit")
    s.remove(3)
    assert s.autosave()
    j = json.loads(Session.autosave_path(f).read_text())
    assert j["removed"] == [4] and [r["fields"] for r in j["rows"]] == [{"note": "unsaved edit"}]
    assert Session.has_recovery(f)
    r = Session.recover(f, ch)
    assert len(r) == 49 and r.items[6].note == "unsaved edit" and r.dirty
    r.save()
    assert not Session.has_recovery(f)
    t = Session.load(f, ch)
    assert len(t) == 49 and t.items[6].note == "unsaved edit"


def test_a_result_is_not_stored_over_a_change_made_meanwhile(ch, tmp_path):
    """Optimistic concurrency: a batch result carries the revision its job was read
    at; another process's change since wins, and the photo is queued again."""
    from core.annotate.batch import PhotoResult, SolveSettings, solve_photo
    from core.annotate.parallel import run_batch

    f = _session(ch, tmp_path, 2, clicks=6)
    s = Session.load(f, ch)
    calls = []

    def work(job, settings):
        calls.append(len(job.constraints["constraints"]))
        if len(calls) == 1:  # meanwhile another command imports keypoints on this photo
            other = Session.load(f, ch)
            cs = other.constraint_set(0)
            cs.add(
                Point2D(point="pelvis", target=(480.0, 700.0), camera="photo", source="keypoints")
            )
            other.update_item(0, constraints=cs)
            other.save()
            other.close()
        return solve_photo(job, settings)

    def store(session, i, res: PhotoResult) -> bool:
        return session.store_result(i, res.rev, pose=res.pose, status=res.status)

    rep = run_batch(s, [0, 1], work, SolveSettings(max_seconds=2.0, starts=1), store, workers=1)
    assert rep.done == 2 and not rep.failed and not rep.stale
    assert calls == [6, 7, 6]  # photo 0 again, with the imported keypoint
    t = Session.load(f, ch)
    assert t.progress()["posed"] == 2 and t.items.summary(0).n_keypoints == 1


# ------------------------------------------------------------------- commands at once


def _wait(pred, seconds: float, what: str) -> None:
    t = time.monotonic()
    while not pred():
        if time.monotonic() - t > seconds:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


@pytest.mark.slow
def test_add_and_import_keypoints_during_a_solve_keep_both(ch, tmp_path, capsys):
    f = _session(ch, tmp_path / "shoot", 24, clicks=6)
    solve = subprocess.Popen(
        _posetrace("session", "solve", f, "--workers", "2", "--max-seconds", "1", "--starts", "2"),
        env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        _wait(lambda: "posed" in _statuses(f), 120, "the first result")
        # a new photo, and keypoints for the last photo (not solved yet), meanwhile
        new = tmp_path / "shoot" / "late.jpg"
        assert cv2.imwrite(str(new), np.full((1280, 960, 3), 90, np.uint8))
        assert main(["session", "add", str(f), str(new)]) == 0
        flat = np.zeros((25, 3))
        for n, v in zip(
            KEYPOINTS, [(420, 640), (540, 640), (420, 900), (540, 900), (540, 1150)], strict=True
        ):
            flat[kp_format.OPENPOSE_BODY25.index(n)] = (*v, 0.9)
        kp = tmp_path / "kp"
        kp.mkdir()
        (kp / "p0023_keypoints.json").write_text(
            json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": flat.ravel().tolist()}]})
        )
        assert main(["session", "import-keypoints", str(f), str(kp)]) == 0
        running = solve.poll() is None
        out, err = solve.communicate(timeout=600)
    finally:
        if solve.poll() is None:
            solve.kill()
    assert running, "the solve ended before the other commands ran: make the session longer"
    assert solve.returncode == 0, err
    s = Session.load(f, ch)
    assert len(s) == 25 and Path(s.items.image(24)).name == "late.jpg"  # the add is kept
    assert s.items.summary(23).n_keypoints == 5  # and the import
    assert s.progress() == {"todo": 1, "posed": 24, "skipped": 0}  # and every solve
    cs = s.constraint_set(23)
    assert sum(1 for c in cs if c.source == "keypoints") == 5


@pytest.mark.slow
def test_sigkill_loses_only_the_photos_in_flight_and_resume_poses_each_once(ch, tmp_path):
    import psutil

    f = _session(ch, tmp_path, 30, clicks=6)
    cmd = _posetrace("session", "solve", f, "--workers", "2", "--max-seconds", "1", "--starts", "2")
    for _ in range(2):
        p = subprocess.Popen(
            [*cmd, "--only-todo"], env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        before = _statuses(f).count("posed")
        _wait(
            lambda b=before, p=p: _statuses(f).count("posed") >= b + 3 or p.poll() is not None,
            300,
            "results",
        )
        kids = psutil.Process(p.pid).children(recursive=True)
        p.send_signal(signal.SIGKILL)
        p.wait()
        # the workers notice their writer is gone and stop
        _wait(
            lambda k=kids: not any(c.is_running() and c.status() != "zombie" for c in k),
            30,
            "workers",
        )
        with sqlite3.connect(f) as con:
            assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n = _statuses(f).count("posed")
        assert 0 < n < 30, n
    out = subprocess.run([*cmd, "--only-todo"], env=_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert _statuses(f) == ["posed"] * 30
    assert _revs(f) == [1] * 30  # each photo's result written exactly once
    s = Session.load(f, ch)
    assert all(len(s.items[i].pose) == ch.n_pose for i in range(30))


def test_a_json_session_has_one_writer_at_a_time(ch, tmp_path, capsys):
    f = _session(ch, tmp_path, 2, name="s.json", clicks=6)
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time\nfrom core.cli.args import open_session\n"
         f"open_session({str(f)!r}, writing=True)\nprint('held', flush=True)\ntime.sleep(60)"],
        env=_env(), stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        code = main(["session", "add", str(f), str(tmp_path / "p0000.jpg")])
        err = capsys.readouterr().err
        assert code == 2 and "another posetrace command is writing this session" in err, err
        assert main(["session", "info", str(f)]) == 0  # reading is fine
    finally:
        holder.kill()
        holder.wait()
    assert main(["session", "add", str(f), str(tmp_path / "photo.jpg")]) == 0
