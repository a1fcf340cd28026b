"""An exported photo pose stands on the floor over the origin by default (what Blender
and retargeting tools expect), read back by bvhio as well as by posetrace; the photo
camera's placement stays available."""

from __future__ import annotations

import numpy as np
import pytest

from core.annotate.posing import Posing
from core.annotate.session import Session
from core.body import kinematics as K
from core.body.placement import FOOT_POINTS
from core.body.proportions import Proportions, scaled_character
from core.cli.main import main
from core.mocap.bvh import bvh_end_site_positions, bvh_world_transforms, read_bvh
from core.prior import load_prior
from core.resources import DEFAULT_PRIOR, resource_path
from core.retarget.export import write_character_bvh
from core.retarget.retarget import bvh_to_poses


@pytest.fixture(scope="module")
def prior():
    return load_prior(resource_path(DEFAULT_PRIOR))


def _lowest_and_root(path) -> tuple[float, np.ndarray]:
    """The file's own figure, as read: its lowest point (joints and end sites) and its
    root's position, in metres (the file is in centimetres)."""
    m = read_bvh(path)
    P, R = bvh_world_transforms(m)
    _, E = bvh_end_site_positions(m, P, R)
    return float(min(P[0, :, 1].min(), E[0, :, 1].min())) / 100, P[0, 0] / 100


def _floating(p: Posing) -> np.ndarray:
    """The posing's pose put where a photo's solve leaves it: away from the origin, the
    feet 43 cm above the floor (the figurine of the issue)."""
    x = p.x.copy()
    x[:3] += [1.7, 0.43, -1.4]
    return x


def test_a_photo_pose_is_exported_standing_on_the_floor(ch, prior, tmp_path):
    p = Posing.for_image(ch, prior, 640, 480)
    p.x = _floating(p)
    p.export_bvh(tmp_path / "floor.bvh")
    low, root = _lowest_and_root(tmp_path / "floor.bvh")
    assert abs(low) < 1e-5 and abs(root[0]) < 1e-6 and abs(root[2]) < 1e-6
    # the photo camera's placement on request: the pose where it was solved
    p.export_bvh(tmp_path / "camera.bvh", placement="camera")
    low, root = _lowest_and_root(tmp_path / "camera.bvh")
    pts = K.compile_points(ch, list(FOOT_POINTS) + list(ch.names))
    was = float(K.point_positions(ch, p.x, pts)[:, 1].min())
    assert was > 0.3 and low == pytest.approx(was, abs=1e-5)
    np.testing.assert_allclose(root, p.x[:3], atol=1e-6)


def test_bvhio_sees_nothing_below_the_floor(ch, prior, tmp_path):
    bvhio = pytest.importorskip("bvhio")
    p = Posing.for_image(ch, prior, 640, 480)
    p.x = _floating(p)
    p.x[3:6] = [0.4, 0.3, 0.2]  # leaning: the lowest point is not under the root
    p.export_bvh(tmp_path / "lean.bvh")
    root = bvhio.readAsHierarchy(str(tmp_path / "lean.bvh"))
    root.loadPose(0)
    ys = [float(j.PositionWorld[1]) for j, _, _ in root.layout()]
    assert min(ys) > -1e-3  # cm: nothing under the floor


def test_a_handstand_rests_on_its_hands(ch, tmp_path):
    x = np.zeros(ch.n_pose)
    x[6:] = ch.rest_coordinates()
    x[3:6] = [np.pi, 0.0, 0.0]  # upside down
    write_character_bvh(tmp_path / "hand.bvh", ch, x, placement="floor")
    low, _ = _lowest_and_root(tmp_path / "hand.bvh")
    assert abs(low) < 1e-5  # its lowest point (a hand or the head) is on the floor
    y = bvh_to_poses(read_bvh(tmp_path / "hand.bvh"), ch)[0][0]
    feet = K.point_positions(ch, y, K.compile_points(ch, list(FOOT_POINTS)))[:, 1]
    assert feet.min() > 1.0  # the feet are up in the air, not put on the floor


def test_a_figurine_stands_on_the_floor_on_its_own_skeleton(ch, prior, tmp_path):
    fig = scaled_character(ch, Proportions.from_preset("chibi"))
    x = np.zeros(ch.n_pose)
    x[6:] = ch.rest_coordinates()
    x[:3] = [2.2, 0.43 + fig.rest_height(), 0.3]
    write_character_bvh(tmp_path / "fig.bvh", fig, x, rest="tpose", placement="floor")
    low, root = _lowest_and_root(tmp_path / "fig.bvh")
    assert abs(low) < 1e-5 and np.hypot(root[0], root[2]) < 1e-6


def test_the_commands_place_on_the_floor_unless_told(ch, prior, tmp_path, capsys):
    p = Posing.for_image(ch, prior, 640, 480)
    px = p.landmark_pixels(_floating(p))
    for n in ("head", "pelvis", "left_ankle", "right_ankle", "left_wrist", "right_wrist"):
        p.set_point2d(n, px[n])
    p.save_constraints(tmp_path / "c.json")
    for placement in ("floor", "camera"):
        out = tmp_path / f"{placement}.bvh"
        args = ["solve", str(tmp_path / "c.json"), "-o", str(out), "--no-flips"]
        args += ["--max-seconds", "5"] + ([] if placement == "floor" else ["--placement", "camera"])
        assert main(args) == 0
    capsys.readouterr()
    low_floor, root_floor = _lowest_and_root(tmp_path / "floor.bvh")
    low_cam, root_cam = _lowest_and_root(tmp_path / "camera.bvh")
    assert abs(low_floor) < 1e-5 and abs(root_floor[0]) < 1e-6
    assert np.hypot(root_cam[0], root_cam[2]) > 0.5  # where the photo's camera sees it
    # a session's export, the same default
    s = Session.new()
    s.add_images([str(resource_path("photos/mannequin_kick.jpg"))])
    s.update_item(0, pose=_floating(p), status="posed")
    (written,) = s.export_bvhs(tmp_path / "out")
    low, root = _lowest_and_root(written)
    assert abs(low) < 1e-5 and abs(root[2]) < 1e-6


def test_a_bad_placement_is_refused(ch, tmp_path):
    with pytest.raises(ValueError, match="placement"):
        write_character_bvh(tmp_path / "x.bvh", ch, np.zeros(ch.n_pose), placement="sky")
