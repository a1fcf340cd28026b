"""Stick-figure pictures of poses (OpenCV, no GL): for reports, notes and tests.

The application renders with pyrender; these PNGs are for looking at results
from the command line (``posetrace sample --png``, hypotheses, sketches) on any
machine, headless.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from core.body import kinematics as K
from core.body.skeleton import Character
from core.geometry.camera import PinholeCamera, look_at

LEFT = (60, 90, 230)  # BGR: red-ish for the left side, blue-ish for the right
RIGHT = (220, 120, 40)
CENTRE = (60, 60, 60)


def _side(name: str) -> tuple[int, int, int]:
    if name.startswith("l") and not name.startswith("lower"):
        return LEFT
    if name.startswith("r") and name != "root":
        return RIGHT
    return CENTRE


def _label(img: np.ndarray, text: str) -> None:
    """A tile's caption, top left."""
    import cv2

    cv2.putText(img, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)


def view_camera(
    P: np.ndarray, width: int, height: int, azimuth_deg: float = 25.0, elevation_deg: float = 10.0
) -> PinholeCamera:
    """A camera looking at the joints P (J,3) from the given direction, framing them."""
    centre = 0.5 * (P.min(0) + P.max(0))
    extent = float(np.linalg.norm(P.max(0) - P.min(0))) + 0.2
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    f = float(np.hypot(width, height))
    dist = f * extent / (0.9 * min(width, height))
    eye = centre + dist * np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
    R, t = look_at(eye, centre)
    return PinholeCamera(width=width, height=height, fx=f, R=R, t=t)


def head_radius(ch: Character, standard: float = 0.09) -> float:
    """The radius a head is drawn with (metres): ``standard`` for the standard
    character, scaled with the head bone for a figure of other proportions."""
    from core.body.proportions import standard_of

    if "head" not in ch.index:
        return standard
    j = ch.joint_index("head")
    ref = float(np.linalg.norm(standard_of(ch).joints[j].bone))
    return standard * float(np.linalg.norm(ch.joints[j].bone)) / max(ref, 1e-9)


def draw_pose(
    img: np.ndarray,
    ch: Character,
    x: np.ndarray,
    cam: PinholeCamera,
    thickness: int = 2,
    colour: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """Draw the skeleton of pose x into img (BGR, modified in place) through cam."""
    import cv2

    P = K.joint_positions(ch, x)
    uv = cam.project(P)
    for j, jt in enumerate(ch.joints):
        if jt.parent < 0:
            continue
        a, b = uv[jt.parent], uv[j]
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            continue
        c = colour or _side(jt.name)
        cv2.line(img, tuple(int(v) for v in a), tuple(int(v) for v in b), c, thickness, cv2.LINE_AA)
    head = K.point_positions(ch, x, K.compile_points(ch, ["head.mid"]))
    h = cam.project(head)[0]
    r = max(3, int(head_radius(ch) * cam.fx / max(cam.depth_of(head)[0], 1e-3)))
    cv2.circle(img, (int(h[0]), int(h[1])), r, colour or CENTRE, thickness, cv2.LINE_AA)
    return img


def draw_ground(img: np.ndarray, cam: PinholeCamera, y: float, centre: np.ndarray) -> None:
    import cv2

    for k in range(-4, 5):
        for a, b in (((k * 0.5, -2.0), (k * 0.5, 2.0)), ((-2.0, k * 0.5), (2.0, k * 0.5))):
            p = np.array(
                [[centre[0] + a[0], y, centre[2] + a[1]], [centre[0] + b[0], y, centre[2] + b[1]]]
            )
            uv, _, ok = cam.project_with_jacobian(p)
            if ok.all():
                cv2.line(
                    img,
                    tuple(int(v) for v in uv[0]),
                    tuple(int(v) for v in uv[1]),
                    (215, 215, 215),
                    1,
                    cv2.LINE_AA,
                )


def pose_grid_png(
    path: str | os.PathLike,
    ch: Character,
    X: Sequence[np.ndarray],
    labels: Sequence[str] | None = None,
    cols: int = 4,
    cell: tuple[int, int] = (300, 360),
    azimuth_deg: float = 25.0,
    centre_root: bool = True,
) -> None:
    """A grid of poses, each framed on its own, with a floor grid under the feet."""

    X = [np.asarray(x, dtype=float) for x in X]
    rows = (len(X) + cols - 1) // cols
    w, h = cell
    canvas = np.full((rows * h, cols * w, 3), 255, np.uint8)
    for i, x in enumerate(X):
        x = x.copy()
        if centre_root:
            x[0] = x[2] = 0.0
        P = K.joint_positions(ch, x)
        cam = view_camera(P, w, h, azimuth_deg)
        tile = np.full((h, w, 3), 255, np.uint8)
        draw_ground(tile, cam, float(P[:, 1].min()), P.mean(0))
        draw_pose(tile, ch, x, cam)
        if labels is not None:
            _label(tile, str(labels[i]))
        r, c = divmod(i, cols)
        canvas[r * h : (r + 1) * h, c * w : (c + 1) * w] = tile
    write_png(path, canvas)


IMAGE_TYPES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def write_png(path: str | os.PathLike, img: np.ndarray) -> None:
    """Write ``img`` (BGR) atomically, encoded as the file name says (PNG unless the
    name ends in another image type OpenCV writes; anything else is an error)."""
    import cv2

    from core.errors import PosetraceError
    from core.util.fileio import atomic_write_bytes

    ext = os.path.splitext(str(path))[1].lower()
    if ext not in IMAGE_TYPES:
        raise PosetraceError(
            f"{path}: unknown image type {ext or '(none)'!r}: use one of {', '.join(IMAGE_TYPES)}"
        )
    ok, buf = cv2.imencode(ext, img)
    if not ok:
        raise OSError(f"{path}: could not encode the image")
    atomic_write_bytes(path, buf.tobytes())


def photo_crop(ch, poses, cam: PinholeCamera, targets, w: int, h: int):
    """A camera for the cell that shows the part of the photo holding every pose and
    target (12% margin, aspect kept), and the pixel map (scale, offset) it applies."""
    pts = [cam.project(K.joint_positions(ch, np.asarray(x, dtype=float))) for x in poses]
    if targets is not None and len(targets):
        pts.append(np.asarray(targets, dtype=float))
    Q = np.vstack(pts)
    Q = Q[np.all(np.isfinite(Q), axis=1)]
    if not len(Q):
        Q = np.array([[0.0, 0.0], [cam.width, cam.height]])
    lo, hi = Q.min(0), Q.max(0)
    size = max(float((hi - lo).max()), 1.0)
    lo, hi = lo - 0.12 * size, hi + 0.12 * size
    top = 26  # room for the label
    s = min(w / (hi[0] - lo[0]), (h - top) / (hi[1] - lo[1]))
    off = np.array([w, h - top]) / 2 + [0, top] - (lo + hi) / 2 * s
    small = PinholeCamera(
        width=w,
        height=h,
        fx=cam.fx * s,
        fy=cam.fy * s,
        cx=cam.cx * s + off[0],
        cy=cam.cy * s + off[1],
        R=cam.R,
        t=cam.t,
    )
    return small, (s, off)


def solutions_png(
    path: str | os.PathLike,
    ch: Character,
    poses: Sequence[np.ndarray],
    cam: PinholeCamera | None = None,
    targets: np.ndarray | None = None,
    labels: Sequence[str] | None = None,
    cell: tuple[int, int] = (360, 420),
    photo: np.ndarray | None = None,
) -> None:
    """Each pose in a column: top, seen through the photo camera (with the clicked 2D
    targets as green dots, over ``photo`` (BGR, the camera's image size) when given);
    bottom, from the side (90 degrees round the body), where depth differences show."""
    import cv2

    w, h = cell
    n = len(poses)
    canvas = np.full((2 * h, n * w, 3), 255, np.uint8)
    crop = photo_crop(ch, poses, cam, targets, w, h) if cam is not None else None
    for i, x in enumerate(poses):
        x = np.asarray(x, dtype=float)
        P = K.joint_positions(ch, x)
        top = np.full((h, w, 3), 255, np.uint8)
        if cam is not None:
            small, (s, off) = crop
            if photo is not None:
                M = np.array([[s, 0.0, off[0]], [0.0, s, off[1]]])
                top = cv2.warpAffine(
                    photo, M, (w, h), flags=cv2.INTER_AREA, borderValue=(255, 255, 255)
                )
                top = (0.55 * top + 0.45 * 255).astype(np.uint8)  # faded: the figure shows
            draw_pose(top, ch, x, small)
            # the photo's frame, where it falls inside the crop
            corners = np.array([[0.0, 0.0], [cam.width, cam.height]]) * s + off
            (a, b), (c, d) = corners.round().astype(int)
            cv2.rectangle(top, (a, b), (c, d), (200, 200, 200), 1, cv2.LINE_AA)
            if targets is not None:
                for u, v in np.asarray(targets) * s + off:
                    cv2.circle(top, (int(u), int(v)), 4, (40, 170, 40), -1, cv2.LINE_AA)
        else:
            draw_pose(top, ch, x, view_camera(P, w, h, 0.0))
        # side view: the photo camera's viewing direction seen from 90 degrees
        if cam is not None:
            fwd = cam.R[2]
            az = float(np.degrees(np.arctan2(fwd[0], fwd[2]))) + 90.0 + 180.0
        else:
            az = 90.0
        side = np.full((h, w, 3), 255, np.uint8)
        scam = view_camera(P, w, h, az, 5.0)
        draw_ground(side, scam, float(P[:, 1].min()), P.mean(0))
        draw_pose(side, ch, x, scam)
        if labels is not None:
            _label(top, str(labels[i]))
        cv2.putText(
            side, "side view", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (90, 90, 90), 1, cv2.LINE_AA
        )
        for k, (text, colour) in enumerate((("left", LEFT), ("right", RIGHT))):
            cv2.putText(
                side, text, (w - 90 + 42 * k, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
                cv2.LINE_AA,
            )  # fmt: skip
        canvas[:h, i * w : (i + 1) * w] = top
        canvas[h:, i * w : (i + 1) * w] = side
    write_png(path, canvas)
