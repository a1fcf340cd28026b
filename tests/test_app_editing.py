"""The editing model through the window, as a newcomer meets it: Detect then fix the
wrong points by dragging them, a figure that keeps its size, stays upright and in view
on a few clicks, a joint dragged far outside the photo, one name per body point
everywhere, and browsing the alternatives as one undo step."""

from __future__ import annotations

import json
import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("pytestqt")
from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402

from app.window.main_window import MainWindow  # noqa: E402
from core.body import kinematics as K  # noqa: E402
from core.body.skeleton import PHOTO_JOINTS  # noqa: E402
from core.geometry.camera import PinholeCamera  # noqa: E402
from core.photo import detect as D  # noqa: E402
from core.resources import resource_path  # noqa: E402

SAMPLE = resource_path("photos/mannequin_kick.jpg")
needs_detector = pytest.mark.skipif(not D.available(), reason=D.install_hint())


@pytest.fixture
def win(qtbot, ch, prior, dialogs):
    w = MainWindow(ch, prior)
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    qtbot.waitExposed(w)
    w.actions["sample"].trigger()  # File > Open the sample photo
    yield w
    w.searches.wait()
    w.stop_processes()


def truth_pixels(ch) -> dict[str, np.ndarray]:
    """Where the sample photo's body points are (its sidecar holds the true pose)."""
    side = json.loads(SAMPLE.with_suffix(".json").read_text())
    x, cam = np.asarray(side["pose"]), PinholeCamera.from_dict(side["camera"])
    return {
        n: cam.project(K.point_positions(ch, x, K.compile_points(ch, [n]))[0]) for n in PHOTO_JOINTS
    }


def _screen(win, pixel) -> QPoint:
    return win.photo.mapFromScene(QPointF(*pixel))


def _scene(win, q: QPoint) -> np.ndarray:
    s = win.photo.mapToScene(q)
    return np.array([s.x(), s.y()])


def _drag(win, a: QPoint, b: QPoint, steps: int = 8) -> None:
    vp = win.photo.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, a)
    for k in range(1, steps + 1):
        QTest.mouseMove(vp, a + (b - a) * k / steps)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, b)


def _drag_point(win, name: str, to) -> np.ndarray:
    """Press on the figure's ``name`` handle, drag it to photo pixel ``to``; returns
    where it was dropped (photo pixels, as the screen's pixels map there)."""
    a = _screen(win, win.posing.landmark_pixels()[name])
    b = _screen(win, to)
    _drag(win, a, b)
    return _scene(win, b)


def _detect(win) -> None:
    """File > Detect keypoints, waited for (the detection, then the search)."""
    win.detect.actions["detect"].trigger()
    assert win.detect.wait(180_000)
    assert win.searches.wait(90_000)


# --- 1. an unsure detected point dragged into place moves the figure -----------------------


@needs_detector
def test_dragging_an_unsure_detected_point_into_place_moves_the_figure(win, ch):
    _detect(win)
    from core.photo import detect as D

    p = win.posing
    (found,) = win.detect.found.values()
    sure = found.person.confidence >= D.DEFAULT_MIN_CONFIDENCE
    # the sample's right arm is unsure for BlazePose (its elbow 0.27, its wrist 0.31): in
    # the solve as weak points (sigma from the confidence), drawn dashed
    unsure = {c.id: c for c in win.detect.detected_points() if not sure[D.INDEX[c.id[4:]]]}
    name = next(n for n in ("right_elbow", "right_wrist") if f"det-{n}" in unsure)
    cid = f"det-{name}"
    base = max(D.MIN_SIGMA_PX, D.SIGMA_PER_BOX * found.person.diagonal)  # a sure point's
    assert unsure[cid].enabled and unsure[cid].sigma > 1.5 * base
    # (pressed on the figure's handle: now that the unsure point pulls weakly, the handle
    # is 15 px from the detector's ring, within the pick radius; either is the same drag)
    dropped = _drag_point(win, name, truth_pixels(ch)[name])
    c = p.cset[cid]
    assert c.enabled and c.source is None and c.point == name  # the user's click, in use
    assert np.allclose(c.target, dropped)
    # the figure follows: the point lands where it was dropped
    assert np.linalg.norm(p.landmark_pixels()[name] - dropped) < 3.0


# --- 2. the user's point replaces the detector's for the same part ---------------------------


@needs_detector
def test_a_dragged_body_point_replaces_the_detectors_point_for_that_part(win, ch):
    _detect(win)
    p = win.posing
    assert "det-nose" in p.cset and p.cset["det-nose"].enabled  # the detector's head
    dropped = _drag_point(win, "head", truth_pixels(ch)["head"] + [6.0, 8.0])
    assert "det-nose" not in p.cset  # no second point pulling the head elsewhere
    head = p.cset[p.constraint_on("head")]
    assert head.source is None and np.allclose(head.target, dropped)
    assert np.linalg.norm(p.landmark_pixels()["head"] - dropped) < 3.0
    win.actions["undo"].trigger()  # the drag, the replacement with it, is one step
    assert "det-nose" in win.posing.cset and win.posing.constraint_on("head") is None


# --- 8. browsing the alternatives is one undo step -----------------------------------------


def _clicked(win, ch) -> None:
    """The sample's 14 joints clicked where they are, the search waited for."""
    for n, uv in truth_pixels(ch).items():
        win.posing.set_point2d(n, uv)
    win.searches.start()
    assert win.searches.wait(90_000)
    QTest.qWait(50)


@pytest.mark.parametrize("preset", [None, "heroic"])  # heroic: each pose its fitted figure
def test_tabbing_through_the_alternatives_is_one_undo_step(win, ch, preset):
    if preset:
        win.actions[f"preset_{preset}"].trigger()  # Proportions > Heroic (Fit proportions)
    _clicked(win, ch)
    p = win.posing
    assert len(p.hypotheses) >= 2
    before, last_edit = p.x.copy(), p.undo_label()
    win.photo.setFocus()
    QTest.keyClick(win.photo, Qt.Key_Tab)
    assert not np.allclose(p.x, before)  # another pose on screen
    QTest.keyClick(win.photo, Qt.Key_Tab)
    QTest.keyClick(win.photo, Qt.Key_Backtab)  # Shift+Tab
    QTest.keyClick(win.photo, Qt.Key_Z, Qt.ControlModifier)  # Undo: the browsing, whole
    assert np.allclose(win.posing.x, before)
    assert len(win.posing.hypotheses) >= 2  # still there to browse (not searched again)
    assert win.searches.wait(90_000)
    QTest.qWait(50)
    assert np.allclose(win.posing.x, before)  # and no search replaced the pose
    assert win.posing.undo_label() == last_edit  # next: the last real edit
    QTest.keyClick(win.photo, Qt.Key_Z, Qt.ControlModifier)
    assert len(win.posing.cset) == len(PHOTO_JOINTS) - 1  # the last click taken back
    assert win.statusBar().currentMessage() == f"undone: {last_edit}"


# --- 3. the figure keeps its size, stays upright and in view until the clicks pin it ---------


def _figure(win) -> dict:
    """What a person sees of the figure: its height over the photo's, the share of its
    body points inside the photo, and how far its pelvis is turned from standing
    upright (degrees between the pelvis's up axis and the standing pose's)."""
    p = win.posing
    uv = np.array(list(p.landmark_pixels().values()))
    cam = p.camera
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    W0 = K.world_transforms(p.character, p.x)[1][0]
    Ws = K.world_transforms(p.character, p.standing_pose())[1][0]
    tilt = np.degrees(np.arccos(np.clip(W0[:, 1] @ Ws[:, 1], -1.0, 1.0)))
    return {"height": np.ptp(uv[:, 1]) / cam.height, "inside": inside.mean(), "tilt": tilt}


@pytest.mark.parametrize("seed", [0, 2])
def test_one_to_three_clicks_keep_the_figure_plausible_and_in_view(win, seed):
    """Body points dragged to random places of the photo, one after the other (on the
    code before, three of them made the figure 10^5 times the photo's height)."""
    rng = np.random.default_rng(seed)
    cam = win.posing.camera
    standing = _figure(win)
    assert 0.6 < standing["height"] < 0.9 and standing["inside"] == 1.0
    for k, name in enumerate(rng.choice(PHOTO_JOINTS, 3, replace=False), start=1):
        _drag_point(win, name, rng.uniform([0, 0], [cam.width, cam.height]))
        assert len(win.posing.clicks()) == k
        seen = _figure(win)
        assert 0.4 < seen["height"] / standing["height"] < 1.5, (k, seen)
        assert seen["tilt"] < 3.0, (k, seen)
        assert seen["inside"] >= 0.25, (k, seen)
    # Edit > Clear constraints: the figure stands again, whole in the photo
    win.actions["clear"].trigger()
    assert len(win.posing.cset) == 0
    seen = _figure(win)
    assert seen["inside"] == 1.0 and abs(seen["height"] - standing["height"]) < 1e-6
    win.actions["undo"].trigger()  # the clicks and the pose they made come back
    assert len(win.posing.clicks()) == 3


def test_clearing_a_figure_dragged_off_the_photo_brings_it_back(win, ch):
    _clicked(win, ch)
    _drag_point(win, "pelvis", win.posing.landmark_pixels()["pelvis"] + [0.0, 2500.0])
    win.actions["clear"].trigger()
    seen = _figure(win)
    assert seen["inside"] == 1.0 and seen["tilt"] < 1e-6


# --- 4. a joint dragged far outside the photo --------------------------------------------------


def _level_of(win, but: str) -> dict[str, str]:
    """Each constraint's level in the Constraints list (ok, warn, bad), but ``but``'s."""
    return {
        c.id: win.constraints.row(c.id).data(1, Qt.UserRole) for c in win.posing.cset if c.id != but
    }


def _levels(win, but: str) -> dict[str, int]:
    """How many constraints the Constraints list shows ok, warn and bad, but ``but``."""
    out = {"ok": 0, "warn": 0, "bad": 0}
    for level in _level_of(win, but).values():
        out[level] += 1
    return out


@pytest.mark.parametrize(
    "name, far", [("right_ankle", (4000.0, 3000.0)), ("head", (480.0, -4000.0))]
)
def test_a_joint_dragged_far_outside_the_photo_leaves_the_body_natural(win, ch, name, far):
    _clicked(win, ch)
    p = win.posing
    energy, start, cid = p.energy, p.landmark_pixels()[name], p.constraint_on(name)
    before, was = _levels(win, cid), _level_of(win, cid)
    a, b = _screen(win, start), _screen(win, far)
    assert not win.photo.viewport().rect().contains(b)  # far outside the photo on screen
    said: list[str] = []
    win.statusBar().messageChanged.connect(said.append)
    _drag(win, a, b, steps=20)
    assert any("as far as its limb reaches" in m for m in said), said  # told, not silent
    assert win.searches.wait(90_000)
    p = win.posing
    seen, now = _levels(win, cid), _level_of(win, cid)
    # no click within its sigma before the drag ends beyond 3 sigma (on the code before:
    # 12 of 13 did). The search at the person's misfit leaves a click or two between 2 and
    # 3 sigma (the right elbow at 2.6), which the drag may tip over: they are not counted
    assert not [k for k, v in was.items() if v == "ok" and now[k] == "bad"], (before, seen)
    # at most about twice the energy before (which is negative for the misfit search's
    # natural consensus: 2 E + 20 would ask for a lower energy than before)
    assert p.energy < energy + abs(energy) + 20  # was 697,714 (from 22) for the ankle
    target = np.asarray(p.cset[cid].target)
    assert np.all(target > -0.3 * np.array([p.camera.width, p.camera.height]))
    assert np.linalg.norm(p.landmark_pixels()[name] - target) < 3.0  # the click is met
    if name == "right_ankle":  # the leg reached out towards the mouse
        moved = p.landmark_pixels()[name] - start
        way = np.asarray(far) - start
        assert moved @ way / np.linalg.norm(way) > 150


# --- 6. one name per body point, in words, everywhere ------------------------------------------


def _list_names(win) -> dict[str, str]:
    """Every constraint row of the Constraints list: id -> its name."""
    out = {}
    for c in win.posing.cset:
        row = win.constraints.row(c.id)
        if row is not None:
            out[c.id] = row.text(0)
    return out


@needs_detector
def test_names_stay_put_agree_and_are_words_everywhere(win, qtbot):
    said: list[str] = []
    win.statusBar().messageChanged.connect(said.append)
    _detect(win)
    names = _list_names(win)
    assert len(names) == len(win.posing.cset) >= 20
    assert len(set(names.values())) == len(names), names  # no two read the same
    assert set(win.solver_panel.shown) == set(names.values())  # the Solver dock's names
    for preset in ("chibi", "child", "heroic"):  # Proportions > the photo's figure
        win.actions[f"preset_{preset}"].trigger()
        assert win.searches.wait(90_000)
        assert _list_names(win) == names, preset  # the names do not move
        assert set(win.solver_panel.shown) == set(names.values()), preset
    # a detector's point is named by the part it is, as the user's click on it is
    assert names["det-left_elbow"] == "left elbow → detector point"
    assert names["det-nose"] == "nose → detector point"
    assert names["det-depth-left_shoulder-left_elbow"] == "left upper arm depth"
    # the status bar: hovering a point, dragging it, undoing the drag
    vp = win.photo.viewport()
    ankle = _screen(win, win.posing.landmark_pixels()["left_ankle"])
    QTest.mouseMove(vp, ankle + QPoint(30, 30))
    QTest.mouseMove(vp, ankle)
    assert win.statusBar().currentMessage().startswith("left ankle: drag it")
    _drag(win, ankle, ankle + QPoint(-20, 10))
    assert win.posing.undo_label() == "drag left ankle"
    win.actions["undo"].trigger()
    assert win.statusBar().currentMessage() == "undone: drag left ankle"
    code = [w for m in said for w in m.split() if "_" in w and "/" not in w and "." not in w]
    assert said and not code  # never a code name (a file's name may have one)
