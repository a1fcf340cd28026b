"""core.annotate.workspace: the open photo, each photo's Posing, and when the open
photo's work reaches the session (the window's session model, without Qt)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from core.annotate.background import search
from core.annotate.workspace import BLANK_SIZE, Workspace
from core.body.skeleton import PHOTO_JOINTS
from core.errors import PosetraceError


@pytest.fixture
def ws(ch, prior, tmp_path):
    w = Workspace(ch, prior)
    paths = []
    for k in range(3):
        p = tmp_path / f"p{k}.png"
        cv2.imwrite(str(p), np.full((1280, 960, 3), 100 + 40 * k, np.uint8))
        paths.append(str(p))
    w.session.add_images(paths)
    w.session.mark_saved()
    return w


def click(ws, n: int = 6, shift: float = 3.0) -> None:
    px = ws.posing.landmark_pixels()
    for name in PHOTO_JOINTS[:n]:
        ws.posing.set_point2d(name, px[name] + shift)


def test_no_photo_open_is_a_blank_canvas(ch, prior):
    w = Workspace(ch, prior)
    assert w.index is None and not w.store_current()
    assert (w.posing.camera.width, w.posing.camera.height) == BLANK_SIZE
    with pytest.raises(PosetraceError, match="no photo open"):
        w.toggle_skip()


def test_browsing_is_not_an_edit(ws):
    ws.open(0)
    ws.open(1)
    assert not ws.store_current() and not ws.session.dirty
    assert ws.session.current == 1
    click(ws, 2)
    assert ws.store_current() and ws.session.dirty
    assert not ws.store_current()  # nothing changed since the copy
    stored = ws.session.items[1]
    assert [c["point"] for c in stored.constraints["constraints"]] == list(PHOTO_JOINTS[:2])
    assert np.allclose(stored.pose, ws.posing.x) and stored.status == "todo"
    click(ws, 6)
    ws.store_current()
    assert ws.session.items[1].status == "posed"  # pinned down by the clicks


def test_a_photos_posing_and_its_history_are_kept_until_the_session_changes_it(ws):
    first = ws.open(0)
    click(ws, 3)
    ws.store_current()
    ws.open(1)
    assert ws.open(0) is first and first.can_undo()  # its undo history is kept
    ws.open(1)
    ws.session.update_item(0, constraints=ws.session.items[2].constraints)  # e.g. detection
    rebuilt = ws.open(0)
    assert rebuilt is not first and not rebuilt.can_undo() and len(rebuilt.cset) == 0
    ws.open(1)
    ws.forget(0)
    assert ws.kept(0) is None and ws.open(0) is not rebuilt


def test_removing_a_photo_renumbers_the_kept_posings(ws):
    p0, p1, p2 = ws.open(0), ws.open(1), ws.open(2)
    ws.remove(1)
    assert ws.index is None and len(ws.session.items) == 2
    assert ws.kept(0) is p0 and ws.kept(1) is p2 and p1 not in (ws.kept(0), ws.kept(1))


def test_a_photo_that_cannot_be_posed_is_refused_naming_it(ws):
    ws.open(0)
    ws.session.items[1].constraints = {**ws.session.items[1].constraints, "cameras": {}}
    with pytest.raises(PosetraceError, match=r"p1\.png"):
        ws.open(1)
    assert ws.index == 0  # the open photo stays


def test_skip_and_back(ws):
    ws.open(0)
    assert ws.toggle_skip() == "skipped"
    assert ws.status_of(0, ws.posing) == "skipped"
    assert ws.toggle_skip() == "todo"
    click(ws, 6)
    ws.store_current()
    ws.toggle_skip()
    assert ws.toggle_skip() == "posed"


def test_search_answers_reach_the_photo_they_were_asked_for(ch, prior, ws):
    left = ws.open(0)
    click(ws, 14)
    req = left.search_request(starts=2, max_seconds=5.0)
    out = search(ch, prior, req)
    ws.store_current()
    ws.open(1)  # the user left photo 0 while its search ran
    assert not ws.posing.offer(req, out)  # not the open photo's
    assert ws.offer_elsewhere(req, out) == 0
    assert left.hypotheses and np.allclose(ws.session.items[0].pose, left.x)
    left.set_point2d("head", left.landmark_pixels()["head"] + 4.0)  # edited since: stale
    assert ws.offer_elsewhere(req, out) is None


def test_solve_all_answers_land_unless_the_photo_changed(ch, prior, ws):
    ws.open(0)
    click(ws, 14)
    ws.store_current()
    kept = ws.posing
    req = ws.posing.search_request(starts=2)
    req.x = ws.posing.standing_pose()
    out = search(ch, prior, req)
    ws.open(1)
    ws.session.update_item(0, constraints=ws.session.items[2].constraints)  # edited since
    assert not ws.take_batch_result(0, req, out)
    ws.session.update_item(0, constraints=req.constraints)
    assert ws.take_batch_result(0, req, out)
    assert ws.session.items[0].status == "posed" and np.allclose(ws.session.items[0].pose, out.x)
    assert ws.kept(0) is None and ws.open(0) is not kept  # rebuilt from the stored pose
    assert np.allclose(ws.posing.x, out.x)
    assert not ws.take_batch_result(7, req, out)  # a photo removed since
