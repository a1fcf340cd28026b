"""Detector keypoints (COCO results / dataset, OpenPose BODY_25 / COCO-18) into a session:
the mapping, the confidence threshold and sigma, the choice of person, replacing earlier
imports, matching files to photos, and bad files named with the field."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from core.annotate.session import Session
from core.body.skeleton import default_character
from core.errors import SessionError
from core.photo import keypoints as kp
from core.solve.constraints import Point2D


def _image(path, w=640, h=480):
    assert cv2.imwrite(str(path), np.full((h, w, 3), 90, np.uint8))
    return path


@pytest.fixture
def session(ch, tmp_path):
    s = Session.new(ch)
    s.add_images([_image(tmp_path / "000000000139.png"), _image(tmp_path / "walk.jpg")])
    s.save(tmp_path / "s.json")
    return s


def _person(layout, scale=1.0, shift=(0.0, 0.0), conf=0.9):
    """Keypoints of one made-up person: keypoint k at a distinct pixel, all confident."""
    names = kp.LAYOUTS[layout]
    out = []
    for k, _ in enumerate(names):
        out += [shift[0] + scale * (100 + 7 * k), shift[1] + scale * (50 + 11 * k), conf]
    return out


def _kp_constraints(s, i):
    return {c.id: c for c in s.constraint_set(i) if c.source == kp.SOURCE}


def test_openpose_body25_maps_and_drops_low_confidence(ch, session, tmp_path):
    pts = _person("body25")
    names = kp.OPENPOSE_BODY25
    pts[3 * names.index("left_wrist") + 2] = 0.2  # below the default 0.3: dropped
    pts[3 * names.index("right_knee") + 2] = 0.5  # kept with sigma 2 / 0.5
    f = tmp_path / "walk_keypoints.json"
    f.write_text(json.dumps({"version": 1.3, "people": [{"pose_keypoints_2d": pts}]}))
    rep = kp.import_keypoints(session, f)
    assert rep.imported == {1: 15} and not rep.unmatched
    got = _kp_constraints(session, 1)
    points = {c.point if isinstance(c.point, str) else c.point["joint"]: c for c in got.values()}
    assert "left_wrist" not in points and "right_wrist" in points
    assert {"left_toe", "right_toe", "head", "lowerneck"} <= set(points)  # nose, neck
    assert not any(n in points for n in ("mid_hip", "left_heel", "pelvis"))
    assert points["right_knee"].sigma == pytest.approx(2.0 / 0.5)
    assert points["left_knee"].sigma == pytest.approx(2.0 / 0.9)
    assert points["head"].sigma == pytest.approx(kp.NOSE_SIGMA_FACTOR * 2.0 / 0.9)
    k = names.index("right_knee")
    np.testing.assert_allclose(points["right_knee"].target, pts[3 * k : 3 * k + 2])
    assert all(isinstance(c, Point2D) and c.camera == "photo" for c in got.values())
    assert session.items[0].constraints["constraints"] == []  # the other photo untouched
    # the nose point is in front of the head (the character faces +z in the mean pose)
    assert kp.nose_point(ch)["joint"] == "head" and kp.nose_point(ch)["offset"][2] > 0.05


def test_reimport_replaces_keypoints_keeps_user_constraints(session, tmp_path):
    cs = session.constraint_set(1)
    cs.add(Point2D(point="pelvis", target=(300, 200), camera="photo", id="mine"))
    session.update_item(1, constraints=cs)
    f = tmp_path / "walk_keypoints.json"
    f.write_text(json.dumps({"people": [{"pose_keypoints_2d": _person("coco18")}]}))
    kp.import_keypoints(session, f)
    first = len(_kp_constraints(session, 1))
    assert first == 14  # 12 limb keypoints, neck and nose (COCO-18 has no toes)
    kp.import_keypoints(session, f, min_confidence=0.95)  # everything below: all removed
    ids = [c.id for c in session.constraint_set(1)]
    assert ids == ["mine"]


def test_several_people_largest_score_index(session, tmp_path):
    big, small = _person("coco17", 2.0), _person("coco17", 0.5, (400, 300))
    res = [
        {"image_id": 139, "category_id": 1, "keypoints": small, "score": 0.99},
        {"image_id": 139, "category_id": 1, "keypoints": big, "score": 0.6},
    ]
    f = tmp_path / "results.json"
    f.write_text(json.dumps(res))

    def shoulder():
        c = next(c for c in session.constraint_set(0) if c.point == "left_shoulder")
        return list(c.target)

    i = kp.COCO17.index("left_shoulder")
    kp.import_keypoints(session, f)  # largest
    assert shoulder() == big[3 * i : 3 * i + 2]
    kp.import_keypoints(session, f, person="score")
    assert shoulder() == small[3 * i : 3 * i + 2]
    kp.import_keypoints(session, f, person=1)
    assert shoulder() == big[3 * i : 3 * i + 2]
    with pytest.raises(SessionError, match="person 5: the file has 2 people"):
        kp.import_keypoints(session, f, person=5)


def test_coco_dataset_form_visibility_and_file_name(session, tmp_path):
    pts = _person("coco17")
    for k in range(0, len(pts), 3):
        pts[k + 2] = 2
    names = kp.COCO17
    pts[3 * names.index("left_ankle") + 2] = 0  # not labelled
    pts[3 * names.index("right_ankle") + 2] = 1  # labelled, hidden: confidence 0.5
    d = {
        "images": [{"id": 7, "file_name": "val/walk.jpg", "width": 640, "height": 480}],
        "annotations": [{"image_id": 7, "keypoints": pts, "num_keypoints": 16}],
        "categories": [{"id": 1, "name": "person"}],
    }
    f = tmp_path / "person_keypoints.json"
    f.write_text(json.dumps(d))
    rep = kp.import_keypoints(session, f)
    assert rep.imported == {1: 12}  # 13 used keypoints, one unlabelled
    got = {c.point: c for c in session.constraint_set(1) if isinstance(c.point, str)}
    assert "left_ankle" not in got and got["right_ankle"].sigma == pytest.approx(4.0)
    d["images"][0]["width"] = 1280  # keypoints made on another size of the photo
    f.write_text(json.dumps(d))
    with pytest.raises(SessionError, match="1280x480 image"):
        kp.import_keypoints(session, f)


def test_folder_import_matches_stems_and_reports_unmatched(session, tmp_path):
    d = tmp_path / "op"
    d.mkdir()
    (d / "walk_keypoints.json").write_text(
        json.dumps({"people": [{"pose_keypoints_2d": _person("body25")}]})
    )
    (d / "elsewhere_keypoints.json").write_text(json.dumps({"people": []}))
    rep = kp.import_keypoints(session, d)
    assert list(rep.imported) == [1]
    assert len(rep.unmatched) == 1 and "elsewhere" in rep.unmatched[0]


@pytest.mark.parametrize(
    "content, message",
    [
        ({"people": [{"pose_keypoints_2d": [1.0] * 10}]}, r"people\[0\].pose_keypoints_2d: "
         "expected 75 or 54 numbers, got 10"),
        ({"people": [{"face_keypoints_2d": []}]}, r"people\[0\].pose_keypoints_2d: missing"),
        ({"people": [{"pose_keypoints_2d": ["a"] * 75}]}, r"pose_keypoints_2d\[0\]: expected a number"),
        ([{"image_id": 1, "keypoints": [0] * 50}], r"\[0\].keypoints: expected 51 numbers, got 50"),
        ([{"keypoints": [0] * 51}], r"\[0\].image_id: missing"),
        ({"images": [], "annotations": [{"image_id": 3, "keypoints": [0] * 51}]},
         r"annotations\[0\].image_id: 3 is not in 'images'"),
        ({"hello": 1}, "not a keypoint file"),
    ],
)  # fmt: skip
def test_bad_keypoint_files_name_file_and_field(session, tmp_path, content, message):
    before = json.dumps(session.to_dict())
    f = tmp_path / "walk_keypoints.json"
    f.write_text(json.dumps(content))
    with pytest.raises(SessionError, match=message) as e:
        kp.import_keypoints(session, f)
    assert str(e.value).startswith(str(f))
    assert json.dumps(session.to_dict()) == before  # nothing changed


def test_malformed_keypoint_json_names_the_line(session, tmp_path):
    f = tmp_path / "walk_keypoints.json"
    f.write_text('{"people": [\n  {"pose_keypoints_2d": [1, 2,]}\n]}')
    with pytest.raises(SessionError, match=r"walk_keypoints.json:2: not valid JSON"):
        kp.import_keypoints(session, f)


@pytest.mark.parametrize(
    "layout, n, where",
    [  # indices from the COCO and OpenPose documentation, written out independently
        ("coco17", 51, {0: "head", 5: "left_shoulder", 8: "right_elbow", 9: "left_wrist",
                        10: "right_wrist", 11: "left_hip", 12: "right_hip", 13: "left_knee",
                        16: "right_ankle"}),
        ("coco18", 54, {1: "lowerneck", 4: "right_wrist", 5: "left_shoulder", 11: "left_hip",
                        10: "right_ankle", 9: "right_knee", 7: "left_wrist"}),
        ("body25", 75, {0: "head", 1: "lowerneck", 4: "right_wrist", 12: "left_hip",
                        14: "left_ankle", 19: "left_toe", 22: "right_toe"}),
    ],
)  # fmt: skip
def test_keypoint_orders(ch, layout, n, where):
    flat = [float(v) for k in range(n // 3) for v in (10.0 * k, 5.0 * k + 1, 1.0)]
    p = kp.Person(np.array(flat).reshape(-1, 3), layout)
    got = {}
    for c in kp.to_constraints(ch, p):
        got[c.point if isinstance(c.point, str) else c.point["joint"]] = c.target
    for k, name in where.items():
        np.testing.assert_allclose(got[name], [10.0 * k, 5.0 * k + 1], err_msg=name)
    assert len(got) == {"coco17": 13, "coco18": 14, "body25": 16}[layout]


def test_the_users_clicks_win_over_imported_keypoints():
    from core.geometry.camera import PinholeCamera
    from core.photo.keypoints import apply_to_set
    from core.solve.constraints import ConstraintSet, Point2D

    ch = default_character()
    cset = ConstraintSet(ch, {"photo": PinholeCamera.for_image(640, 480)})
    cset.add(Point2D(point="left_knee", target=(100.0, 200.0), camera="photo"))
    kp = [
        Point2D(point="left_knee", target=(150.0, 260.0), camera="photo", source="keypoints"),
        Point2D(point="right_knee", target=(300.0, 260.0), camera="photo", source="keypoints"),
    ]
    apply_to_set(cset, kp)
    knees = sorted((c.point, c.source) for c in cset)
    assert knees == [("left_knee", None), ("right_knee", "keypoints")]
