"""The 3D view's home direction (core.annotate.viewpoint): the figure's facing, the
candidates on the photo's side, the limbs' visibility estimate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.annotate.viewpoint import (
    HOME_ELEVATION,
    HOME_TURNS,
    facing_azimuth,
    home_orbit,
    limbs_seen,
    turn_between,
)
from core.geometry.camera import OrbitCamera, PinholeCamera, look_at


def _turned(ch, x, yaw):
    x = x.copy()
    x[3:6] = (
        Rotation.from_euler("y", yaw, degrees=True) * Rotation.from_rotvec(x[3:6])
    ).as_rotvec()
    return x


def _off(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("yaw", [0.0, 90.0, -135.0, 180.0])
def test_facing_follows_the_figure(ch, yaw):
    """The rest pose faces +Z (azimuth 0); turned about the vertical, its facing turns."""
    x = _turned(ch, ch.neutral_pose(), yaw)
    assert _off(facing_azimuth(ch, x), yaw) < 3.0


def test_a_figure_lying_on_its_side_still_has_a_facing(ch):
    x = ch.neutral_pose()
    x[3:6] = (
        Rotation.from_euler("z", 90, degrees=True)
    ).as_rotvec()  # the left-right line is vertical
    assert np.isfinite(facing_azimuth(ch, x))


@pytest.mark.parametrize("yaw", [0.0, 90.0, 180.0, -60.0])
def test_home_is_three_quarters_off_the_front_or_back_on_the_photos_side(ch, yaw):
    x = _turned(ch, ch.neutral_pose(), yaw)
    R, t = look_at((0.0, 1.0, 4.0), (0.0, 1.0, 0.0))  # the photo from +Z
    photo = PinholeCamera(640, 480, 800.0, R=R, t=t)
    orbit = OrbitCamera(azimuth=123.0, elevation=-20.0, distance=3.0)
    home = home_orbit(ch, x, orbit, photo)
    assert home.elevation == HOME_ELEVATION and home.distance == orbit.distance
    off = min(_off(home.azimuth, yaw), _off(home.azimuth, yaw + 180.0))
    assert min(HOME_TURNS) - 1e-6 <= off <= max(HOME_TURNS) + 1e-6
    # on the photo's side: never looking from behind where the photo sees the front
    if yaw == 0.0:
        assert _off(home.azimuth, 0.0) < 90.0
    if yaw == 180.0:
        assert _off(home.azimuth, 0.0) < 90.0  # its back, as the photo shows it
    # re-aimed from there it stays (no spin by whole turns)
    again = home_orbit(ch, x, home, photo)
    assert turn_between(again, home) < 1e-9 and abs(again.azimuth - home.azimuth) < 1e-9


def test_from_the_side_a_far_arm_hangs_behind_the_trunk(ch):
    """Arms down, seen exactly from the left: the right arm is behind the trunk; from
    the front every limb is seen."""
    from core.annotate.posing import standing_pose
    from core.prior import load_prior
    from core.resources import DEFAULT_PRIOR, resource_path

    x = standing_pose(ch, load_prior(resource_path(DEFAULT_PRIOR)))
    front = limbs_seen(ch, x, 0.0, 0.0)
    side = limbs_seen(ch, x, 90.0, 0.0)  # the eye at +X: the figure's left
    assert front.min() > 0.9
    assert side[1] < 0.5 < side[0]  # right arm hidden, left arm seen
