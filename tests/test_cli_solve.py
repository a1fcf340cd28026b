"""``posetrace solve`` as a script uses it: cameras without a pose, the summary line,
the JSON's clicks and landmarks, and the picture over the photo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.annotate.posing import default_camera
from core.body import kinematics as K
from core.body.skeleton import LANDMARKS, PHOTO_JOINTS
from core.cli.main import main
from core.prior import load_prior
from core.prior.sample import sample_poses
from core.resources import DEFAULT_PRIOR, resource_path
from core.solve.constraints import DEFAULT_SIGMA, ConstraintSet, Point2D


@pytest.fixture(scope="module")
def photo_set(ch):
    """A natural pose's 14 clicks in a photo's default camera, as a dict."""
    x = sample_poses(load_prior(resource_path(DEFAULT_PRIOR)), ch, 1, random_state=3).X[0]
    cam = default_camera(ch, 800, 600)
    x[:3] = [0.0, ch.rest_height(), 0.0]
    y = cam.project(K.point_positions(ch, x, K.compile_points(ch, list(PHOTO_JOINTS))))
    cs = ConstraintSet(ch, cameras={"photo": cam})
    for n, t in zip(PHOTO_JOINTS, y, strict=True):
        cs.add(Point2D(point=n, target=t, camera="photo"))
    return cs.to_dict(), x


def _write(tmp_path, d, name="c.json"):
    f = tmp_path / name
    f.write_text(json.dumps(d))
    return f


def test_a_camera_without_R_gets_the_photo_default_and_a_warning(ch, tmp_path, capsys, photo_set):
    d, x = photo_set
    bare = json.loads(json.dumps(d))
    for k in ("R", "t"):
        bare["cameras"]["photo"].pop(k)
    out = tmp_path / "o.json"
    assert main(["solve", str(_write(tmp_path, bare)), "--json", str(out), "--no-flips"]) == 0
    err = capsys.readouterr().err
    assert "camera 'photo' has no 'R' and no 't'" in err and "world Y up" in err
    got = json.loads(out.read_text())
    # the same default camera as the clicks were made in: the pose stands, head up
    P = np.array(list(got["joints"].values()))
    names = list(got["joints"])
    assert P[names.index("head"), 1] > P[names.index("lfoot"), 1] + 1.0
    # a camera with R is used as given, without a warning
    assert main(["solve", str(_write(tmp_path, d, "full.json")), "--no-flips"]) == 0
    assert "has no 'R'" not in capsys.readouterr().err


def test_the_summary_line_is_always_on_stderr(tmp_path, capsys, photo_set):
    f = _write(tmp_path, photo_set[0])
    for extra in ([], ["-o", str(tmp_path / "p.bvh")], ["--json", "-"]):
        assert main(["solve", str(f), "--no-flips", *extra]) == 0
        cap = capsys.readouterr()
        assert "energy " in cap.err and "iterations" in cap.err, extra
        assert "energy " not in cap.out or cap.out.startswith("{"), extra
    json.loads(cap.out)  # stdout holds nothing but the JSON


def test_json_has_each_clicks_solved_pixel_and_the_landmarks(ch, tmp_path, capsys, photo_set):
    f = _write(tmp_path, photo_set[0])
    assert main(["solve", str(f), "--json", "-", "--hypotheses", "2"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["landmarks"]) == set(LANDMARKS)
    assert len(d["clicks"]) == 14
    for c in d["clicks"]:
        r = np.linalg.norm(np.subtract(c["solved"], c["target"]))
        assert c["residual_px"] == pytest.approx(r) and c["residual_px"] < 10
        assert c["point"] in PHOTO_JOINTS and c["camera"] == "photo"
        assert c["sigma"] == DEFAULT_SIGMA["point2d"]
    # the landmark and the click of the same point agree
    cam = default_camera(ch, 800, 600)
    wrist = next(c for c in d["clicks"] if c["point"] == "left_wrist")
    np.testing.assert_allclose(cam.project(np.array(d["landmarks"]["left_wrist"])), wrist["solved"])
    for h in d["hypotheses"]:
        assert set(h["landmarks"]) == set(LANDMARKS) and len(h["clicks"]) == 14


def test_png_over_the_photo(ch, tmp_path, capsys, photo_set):
    import cv2

    f = _write(tmp_path, photo_set[0])
    photo = np.zeros((600, 800, 3), np.uint8)
    photo[:, :400] = (0, 0, 255)  # left half red
    pf = tmp_path / "photo.png"
    cv2.imwrite(str(pf), photo)
    plain, over = tmp_path / "plain.png", tmp_path / "over.png"
    assert main(["solve", str(f), "--no-flips", "--png", str(plain)]) == 0
    assert main(["solve", str(f), "--no-flips", "--png", str(over), "--photo", str(pf)]) == 0
    a, b = cv2.imread(str(plain)), cv2.imread(str(over))
    assert a.shape == b.shape
    top = b[: b.shape[0] // 2]
    reddish = (top[..., 2] > 200) & (top[..., 0] < 160)
    assert reddish.mean() > 0.1 and not ((a[: a.shape[0] // 2, ..., 2] > 200) & (
        a[: a.shape[0] // 2, ..., 0] < 160)).mean() > 0.1  # fmt: skip
    # a downscaled copy is fine; another aspect ratio, a missing file or no --png are not
    cv2.imwrite(str(tmp_path / "half.png"), photo[::2, ::2])
    assert main(["solve", str(f), "--no-flips", "--png", str(over), "--photo",
                 str(tmp_path / "half.png")]) == 0  # fmt: skip
    cv2.imwrite(str(tmp_path / "square.png"), photo[:, :600])
    capsys.readouterr()
    for bad, msg in (
        (["--png", str(over), "--photo", str(tmp_path / "square.png")], "another aspect ratio"),
        (["--png", str(over), "--photo", str(tmp_path / "none.png")], "no such file"),
        (["--photo", str(pf)], "give --png too"),
    ):
        assert main(["solve", str(f), "--no-flips", *bad]) == 2
        assert msg in capsys.readouterr().err


def test_photo_clicks_fit_adult_proportions_unless_told_otherwise(tmp_path, capsys, photo_set):
    """A set of photo clicks that names no figure is solved with the adult's proportions
    fitted (the honest photo case, docs/evaluation.md); --no-fit and a set's own
    proportions are kept."""
    d = json.loads(json.dumps(photo_set[0]))
    d.pop("proportions", None)
    f = _write(tmp_path, d)
    assert main(["solve", str(f), "--no-flips", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert "proportions adult fitted" in cap.err
    assert json.loads(cap.out)["proportions"]["fit"] is True
    assert main(["solve", str(f), "--no-flips", "--no-fit", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert "fitted" not in cap.err and json.loads(cap.out)["proportions"]["fit"] is False
    own = dict(d, proportions={"preset": "adult", "fit": False})
    assert main(["solve", str(_write(tmp_path, own, "own.json")), "--no-flips"]) == 0
    assert "fitted" not in capsys.readouterr().err
