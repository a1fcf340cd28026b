"""The window's search scheduling (app.window.search_scheduler), without Qt: on a list
for a queue, with real Posings and a real session of photos."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.window.search_scheduler import (
    BATCH_HYPOTHESES,
    BATCH_SECONDS,
    BATCH_STARTS,
    NO_OWNER,
    NO_VERSION,
    RequestKind,
    SearchScheduler,
    SearchTag,
    batch_request,
    plan_batch,
)
from core.annotate.posing import Posing
from core.annotate.workspace import Workspace
from core.body.skeleton import PHOTO_JOINTS


class ListQueue:
    """The search process's queue as a list (what SearchWorker keeps): ``finish()``
    answers the first request as the process would."""

    def __init__(self) -> None:
        self.queue: list[tuple[SearchTag, object]] = []
        self.waited = 0

    def submit(self, tag, request, first=False):
        self.queue.insert(0, (tag, request)) if first else self.queue.append((tag, request))

    def cancel(self, match):
        keep = [(t, r) for t, r in self.queue if not match(t)]
        n = len(self.queue) - len(keep)
        self.queue = keep
        return n

    def pending(self, match):
        return sum(1 for t, _ in self.queue if match(t))

    def wait(self, timeout):
        self.waited += 1
        return not self.queue

    def tags(self):
        return [t for t, _ in self.queue]


def clicked(ch, prior, n: int = 6) -> Posing:
    """A Posing with ``n`` of the photo joints clicked where the standing figure has
    them (enough, from 4 on, for a search)."""
    p = Posing.for_image(ch, prior, 960, 1280)
    px = p.landmark_pixels()
    for name in PHOTO_JOINTS[:n]:
        p.set_point2d(name, px[name] + 3.0)
    return p


@pytest.fixture
def photos(tmp_path):
    out = []
    for k in range(3):
        path = tmp_path / f"p{k}.png"
        cv2.imwrite(str(path), np.full((1280, 960, 3), 100 + 40 * k, np.uint8))
        out.append(str(path))
    return out


def test_an_edit_search_replaces_the_photos_older_one_and_goes_ahead(ch, prior):
    a, b = clicked(ch, prior), clicked(ch, prior)
    open_posing = [a]
    q = ListQueue()
    s = SearchScheduler(q, lambda: open_posing[0])
    q.submit(SearchTag.batch(0, 0), batch_request({}, np.zeros(3)))
    assert s.start()
    open_posing[0] = b
    assert s.start()  # another photo's: a's stays queued
    open_posing[0] = a
    a.set_point2d(PHOTO_JOINTS[0], a.landmark_pixels()[PHOTO_JOINTS[0]] + 5.0)
    assert s.start()  # a's older edit is dropped: the latest wins, first in the queue
    assert q.tags() == [SearchTag.edit(a.token), SearchTag.edit(b.token), SearchTag.batch(0, 0)]
    assert q.queue[0][1].version == a.edits
    assert s.edit_pending(a.token) and s.edit_pending(b.token)
    assert not s.edit_pending(clicked(ch, prior, 4).token)


def test_no_search_with_too_few_clicks(ch, prior):
    q = ListQueue()
    s = SearchScheduler(q, lambda: clicked(ch, prior, 2))
    assert not s.start()
    assert q.queue == []


def test_answers_go_where_they_were_asked_for_and_old_sessions_answers_are_dropped(ch, prior):
    q = ListQueue()
    s = SearchScheduler(q, lambda: None)
    got = []
    s.on_edit = lambda req, out: got.append(("edit", req, out))
    s.on_batch = lambda i, req, out: got.append(("batch", i, req, out))
    s.solve([(2, "r2"), (5, "r5")])
    assert q.tags() == [SearchTag.batch(2, 0), SearchTag.batch(5, 0)]
    old = q.queue[1][0]
    s.answer(*q.queue.pop(0), "result 2")
    s.new_generation()  # another session opened (or a photo removed) meanwhile
    s.answer(old, "r5", "late result 5")
    s.answer(SearchTag.edit(7), "e", "edit result")
    assert got == [("batch", 2, "r2", "result 2"), ("edit", "e", "edit result")]
    s.solve([(5, "r5 again")])
    assert q.tags()[-1] == SearchTag.batch(5, 1)
    s.answer(*q.queue.pop(), "result 5")
    assert got[-1] == ("batch", 5, "r5 again", "result 5")


def test_stopping_solve_all_drops_only_its_queued_photos(ch, prior):
    p = clicked(ch, prior)
    q = ListQueue()
    s = SearchScheduler(q, lambda: p)
    s.solve([(0, "a"), (1, "b")])
    s.start()
    assert s.batch_pending() == 2 and s.batch_running()
    assert s.stop_batch() == 2
    assert not s.batch_running() and q.tags() == [SearchTag.edit(p.token)]
    assert s.stop_batch() == 0


def test_wait_flushes_after_the_queue(ch, prior):
    q = ListQueue()
    flushed = []
    s = SearchScheduler(q, lambda: None, lambda: flushed.append(q.waited))
    assert s.wait()
    assert flushed == [1]


def test_solve_all_plan(ch, prior, photos):
    ws = Workspace(ch, prior)
    ws.session.add_images(photos)
    ws.open(0)
    px = ws.posing.landmark_pixels()
    for n in PHOTO_JOINTS[:6]:
        ws.posing.set_point2d(n, px[n])
    ws.store_current()
    ws.session.update_item(1, constraints=ws.session.items[0].constraints)  # clicks, no pose
    ws.session.update_item(2, constraints=ws.session.items[0].constraints, status="skipped")
    plan = plan_batch(ws)
    assert [i for i, _ in plan] == [0, 1]  # the skipped photo is not solved
    mine, other = plan[0][1], plan[1][1]
    # the open photo: its Posing's request (its answer is offered to it like an edit's)
    assert (mine.owner, mine.version) == (ws.posing.token, ws.posing.edits)
    # the others: the session's constraints from the standing pose, as session solve
    assert (other.owner, other.version) == (NO_OWNER, NO_VERSION)
    assert other.constraints == ws.session.items[1].constraints
    assert np.array_equal(other.x, ws.posing.standing_pose())
    assert (other.hypotheses, other.starts, other.max_seconds) == (
        BATCH_HYPOTHESES,
        BATCH_STARTS,
        BATCH_SECONDS,
    )
    assert [i for i, _ in plan_batch(ws, only=[1, 2])] == [1]
    # a photo's own stored pose is its start
    ws.session.update_item(1, pose=list(ws.posing.x + 0.01))
    assert np.allclose(plan_batch(ws, only=[1])[0][1].x, ws.posing.x + 0.01)


def test_a_batch_request_is_no_posings(ch, prior):
    """Solve all's request for a photo that is not open carries no Posing's token: no
    Posing takes its answer (it goes to the session)."""
    p = clicked(ch, prior)
    req = batch_request(p.cset.to_dict(), p.x)
    assert req.owner == NO_OWNER and NO_OWNER < p.token
    assert not p.offer(req, None)
    assert SearchTag.batch(1, 2).kind is RequestKind.BATCH
    assert SearchTag.edit(3) == SearchTag(RequestKind.EDIT, owner=3)


def test_the_policy_needs_no_qt():
    import subprocess
    import sys

    code = (
        "import sys, app.window.search_scheduler; "
        "print([m for m in sys.modules if m.split('.')[0] in ('PySide6', 'shiboken6')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
