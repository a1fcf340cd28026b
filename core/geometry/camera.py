"""Pinhole cameras: the photo's camera, the 3D view's orbit camera, GL conversion.

Conventions (shared with the rest of ``core``):

* World: metres, Y up, right-handed.
* Camera frame: OpenCV style, x right, y down, z forward (into the scene), so pixel
  ``v`` grows downwards like an image row.  ``x_cam = R @ x_world + t``.
* Pixels: ``(u, v) = (fx * x / z + cx, fy * y / z + cy)``, integer coordinates are pixel
  *centres* (OpenCV), so the centre of a ``w x h`` image is ``((w - 1) / 2, (h - 1) / 2)``.
* OpenGL / pyrender: camera looks down -Z with +Y up, pixel *edges* at integers; the
  conversions below (:meth:`PinholeCamera.camera_to_world_gl`,
  :meth:`PinholeCamera.gl_intrinsics`, :meth:`PinholeCamera.gl_projection_matrix`)
  account for both the axis flip and the half-pixel shift, so a pyrender rendering
  overlays the photo exactly.

Points at or behind the camera (``z <= MIN_DEPTH``) never raise in the projection hot
path: their depth is clamped to ``MIN_DEPTH`` (pixels finite but far off-screen, the
Jacobian is the exact derivative of the clamped map, i.e. its depth column is zero) and
``in_front`` is ``False`` for them, so a caller can drop or down-weight them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.errors import CameraError
from core.limits import MAX_IMAGE_PIXELS
from core.util import checks
from core.util.fileio import check_format

MIN_DEPTH = 1e-6
"""Depth (m) at or below which a point counts as behind the camera."""

MAX_SIDE = 1_000_000
"""Widest or tallest camera image (pixels); the area is bounded by
:data:`core.limits.MAX_IMAGE_PIXELS` (a camera is a photo's: the photo view draws a
blank image of its size when the photo is missing)."""

_ORTHO_TOL = 1e-6
_CAMERA_SCHEMA = 1
_ORBIT_SCHEMA = 1

# OpenCV camera axes -> OpenGL camera axes (flip y and z).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0])


def _field(name: str) -> str:
    return f"camera field {name!r}"


def _float(name: str, value: Any, what: str = "a number") -> float:
    return checks.number(value, _field(name), CameraError, strings=False, what=what)


def _positive(name: str, value: Any) -> float:
    return checks.positive(value, _field(name), CameraError, strings=False)


#: A focal length under this fraction of the image's longer side is a field of view of
#: 179.9 degrees or more, which no pinhole camera has (``fx=5e-324`` passed as positive
#: and blamed every 2D click instead of the camera).
MIN_FOCAL_FRACTION = 1e-3


def _focal(name: str, value: Any, width: int, height: int) -> float:
    v = _positive(name, value)
    low = MIN_FOCAL_FRACTION * max(width, height)
    if v < low:
        raise CameraError(
            f"camera field {name!r}: a focal length of {v:.3g} px is no camera's: at least "
            f"{low:.3g} px for a {width}x{height} image (a field of view under 180 degrees)"
        )
    return v


def _finite(name: str, value: Any) -> float:
    return checks.finite(value, _field(name), CameraError, strings=False)


def _check_schema(d: Any, kind: str, version: int) -> None:
    """The ``type`` and ``version`` fields of a camera (both may be left out)."""
    check_format(
        d, CameraError, "camera", format=kind, versions=version, kind=f"a {kind} camera",
        format_field="type", implied=True,
    )  # fmt: skip


def _size(name: str, value: Any) -> int:
    v = _float(name, value, "an integer")
    if not math.isfinite(v) or v != int(v) or v < 1:
        raise CameraError(f"camera field {name!r}: must be a positive integer, got {value!r}")
    if v > MAX_SIDE:
        raise CameraError(f"camera field {name!r}: at most {MAX_SIDE:,} pixels, got {value!r}")
    return int(v)


def _array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    if isinstance(value, (str, bytes)):
        raise CameraError(f"camera field {name!r}: expected numbers of shape {shape}")
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise CameraError(f"camera field {name!r}: expected numbers of shape {shape}") from None
    if a.shape != shape:
        raise CameraError(f"camera field {name!r}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CameraError(f"camera field {name!r}: contains NaN or infinity")
    return a


def _rotation(name: str, value: Any) -> np.ndarray:
    R = _array(name, value, (3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=_ORTHO_TOL, rtol=0.0):
        raise CameraError(f"camera field {name!r}: not orthonormal (R R^T != I)")
    if np.linalg.det(R) < 0.0:
        raise CameraError(f"camera field {name!r}: a reflection (det R = -1), not a rotation")
    return R


def look_at(
    eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 1.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """World->camera ``(R, t)`` (OpenCV axes) of a camera at ``eye`` looking at ``target``.

    ``up`` (world) maps to image up (camera -y).  Raises :class:`CameraError` when eye
    and target coincide or the viewing direction is parallel to ``up``.
    """
    eye = _array("eye", eye, (3,))
    z = _array("target", target, (3,)) - eye
    up = _array("up", up, (3,))
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise CameraError("camera field 'target': coincides with 'eye'")
    z /= nz
    x = np.cross(z, up)
    nx = np.linalg.norm(x)
    if nx < 1e-9 * max(np.linalg.norm(up), 1e-300):
        raise CameraError("camera field 'up': parallel to the viewing direction")
    x /= nx
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A pinhole camera with square or rectangular pixels and no distortion.

    Immutable: ``with_focal`` / ``with_pose`` return modified copies.  ``fy`` defaults
    to ``fx`` (square pixels); ``cx, cy`` default to the image centre.
    """

    width: int
    height: int
    fx: float
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    znear: float = 0.05
    zfar: float = 100.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "width", _size("width", self.width))
        s(self, "height", _size("height", self.height))
        if self.width * self.height > MAX_IMAGE_PIXELS:
            raise CameraError(
                f"camera fields 'width', 'height': {self.width}x{self.height} is more than "
                f"{MAX_IMAGE_PIXELS:,} pixels"
            )
        s(self, "fx", _focal("fx", self.fx, self.width, self.height))
        s(
            self,
            "fy",
            self.fx if self.fy is None else _focal("fy", self.fy, self.width, self.height),
        )
        s(self, "cx", (self.width - 1) / 2.0 if self.cx is None else _finite("cx", self.cx))
        s(self, "cy", (self.height - 1) / 2.0 if self.cy is None else _finite("cy", self.cy))
        R = _rotation("R", self.R)
        t = _array("t", self.t, (3,))
        R.flags.writeable = False
        t.flags.writeable = False
        s(self, "R", R)
        s(self, "t", t)
        # Hot-path copies for project_with_jacobian (not fields).
        s(self, "_RT", np.ascontiguousarray(R.T))
        s(self, "_R01", R[:2].copy())
        s(self, "_R2", R[2].copy())
        f, c = np.array([self.fx, self.fy]), np.array([self.cx, self.cy])
        f.flags.writeable = False
        c.flags.writeable = False
        s(self, "_f", f)
        s(self, "_c", c)
        s(self, "znear", _positive("znear", self.znear))
        s(self, "zfar", _positive("zfar", self.zfar))
        if self.zfar <= self.znear:
            raise CameraError(
                f"camera field 'zfar': must exceed znear ({self.znear}), got {self.zfar}"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_image(
        cls,
        width: int,
        height: int,
        focal: float | None = None,
        *,
        person_height: float = 1.8,
        fill: float = 0.8,
        target: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> PinholeCamera:
        """The default camera of a ``width x height`` photo.

        Focal length = image diagonal in pixels (a 2*atan(1/2) = 53.13 degree diagonal
        field of view, a "normal" lens) unless ``focal`` is given; principal point at
        the image centre.  The camera sits on the +Z side of ``target`` looking along -Z
        (world X -> image right, world Y up -> image up) at the distance where a
        ``person_height`` tall figure centred on ``target`` and parallel to the image
        plane spans ``fill`` of the image height: ``d = fy * person_height / (fill *
        height)``.
        """
        width = _size("width", width)
        height = _size("height", height)
        f = math.hypot(width, height) if focal is None else _positive("focal", focal)
        fill = _positive("fill", fill)
        distance = f * _positive("person_height", person_height) / (fill * height)
        target = _array("target", target, (3,))
        R = _CV_TO_GL.copy()  # x_cam = X, y_cam = -Y, z_cam = -Z
        eye = target + np.array([0.0, 0.0, distance])
        return cls(width, height, f, R=R, t=-R @ eye, zfar=max(100.0, 10.0 * distance))

    def with_focal(self, focal: float) -> PinholeCamera:
        """A copy with focal length ``focal`` (fy scaled alike, keeping the aspect ratio)."""
        focal = _positive("focal", focal)
        return replace(self, fx=focal, fy=focal * self.fy / self.fx)

    def with_pose(self, R: Any, t: Any) -> PinholeCamera:
        """A copy with new extrinsics (world->camera ``R``, ``t``)."""
        return replace(self, R=R, t=t)

    def scaled(self, width: int, height: int) -> PinholeCamera:
        """The same camera for the image resized to ``width x height`` (e.g. a render at
        reduced size): pixel *edges* scale, so a centre ``c`` becomes ``(c + 0.5) s -
        0.5``; the resized image laid over the photo, pixel edge on pixel edge, shows
        every point where the full-size camera projects it."""
        width, height = _size("width", width), _size("height", height)
        sx, sy = width / self.width, height / self.height
        return replace(
            self,
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )

    # ------------------------------------------------------------------ properties
    @property
    def focal(self) -> float:
        """Focal length in pixels (``fx``; equal to ``fy`` for square pixels)."""
        return self.fx

    @property
    def focal_xy(self) -> np.ndarray:
        """(fx, fy), read-only (the compiled projection kernels take it as it is)."""
        return self._f

    @property
    def principal_point(self) -> np.ndarray:
        """(cx, cy), read-only."""
        return self._c

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix (OpenCV)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def rvec(self) -> np.ndarray:
        """World->camera rotation as a rotation vector (OpenCV ``rvec``)."""
        from scipy.spatial.transform import Rotation  # lazily: scipy.spatial costs ~0.4 s

        return Rotation.from_matrix(self.R).as_rotvec()

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def fov_diagonal_deg(self) -> float:
        """Diagonal field of view (degrees) for a centred principal point."""
        d = math.hypot(self.width / self.fx, self.height / self.fy)
        return math.degrees(2.0 * math.atan(d / 2.0))

    # ------------------------------------------------------------------ projection
    def depth_of(self, P: Any) -> np.ndarray | float:
        """Camera-frame depth z of world point(s) ``P`` ((3,) -> float, (N,3) -> (N,))."""
        P = np.asarray(P, dtype=float)
        z = P @ self.R[2] + self.t[2]
        return float(z) if z.ndim == 0 else z

    def project(self, P: Any, return_in_front: bool = False):
        """Pixels of world point(s) ``P``: (3,) -> (2,), (N,3) -> (N,2).

        With ``return_in_front`` also returns the boolean ``in_front`` (see module doc
        for points behind the camera).
        """
        pix, _, in_front = self._project(P, jacobian=False)
        return (pix, in_front) if return_in_front else pix

    def project_with_jacobian(self, P: Any):
        """``(pixels, J, in_front)``: pixels (N,2), ``J[i] = d pixel_i / d P_i`` (N,2,3).

        For a single point (3,) the shapes are (2,), (2,3) and a bool.
        """
        return self._project(P, jacobian=True)

    def _project(self, P: Any, jacobian: bool):
        P = np.asarray(P, dtype=float)
        single = P.ndim == 1
        if single:
            P = P[None]
        if P.ndim != 2 or P.shape[1] != 3:
            raise CameraError(
                f"camera field 'points': expected shape (3,) or (N, 3), got {P.shape}"
            )
        Xc = P @ self._RT
        Xc += self.t
        z = Xc[:, 2:3]
        in_front = z[:, 0] > MIN_DEPTH
        iz = 1.0 / np.maximum(z, MIN_DEPTH)
        xy = Xc[:, :2] * iz
        pix = xy * self._f
        pix += self._c
        J = None
        if jacobian:
            # d(x/z)/dXc = (1/z) [1, 0, -x/z]; the depth column vanishes where z is clamped.
            xy *= in_front[:, None]
            J = self._R01 - xy[:, :, None] * self._R2
            J *= (self._f * iz)[:, :, None]
        if single:
            return pix[0], (None if J is None else J[0]), bool(in_front[0])
        return pix, J, in_front

    def backproject(self, pixel: Any) -> tuple[np.ndarray, np.ndarray]:
        """World ray ``(origin, unit direction)`` through ``pixel`` (2,) or pixels (N,2).

        ``origin`` is the camera centre (3,); ``direction`` is (3,) or (N,3), pointing
        into the scene; ``origin + depth / (direction . optical axis) * direction`` lies
        at camera depth ``depth``.
        """
        uv = np.asarray(pixel, dtype=float)
        if uv.shape[-1:] != (2,) or uv.ndim > 2:
            raise CameraError(
                f"camera field 'pixel': expected shape (2,) or (N, 2), got {uv.shape}"
            )
        if not np.all(np.isfinite(uv)):
            raise CameraError("camera field 'pixel': contains NaN or infinity")
        d = np.stack(
            [
                (uv[..., 0] - self.cx) / self.fx,
                (uv[..., 1] - self.cy) / self.fy,
                np.ones(uv.shape[:-1]),
            ],
            axis=-1,
        )
        d = d @ self.R  # camera -> world: R^T d
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return self.center, d

    # ------------------------------------------------------------------ OpenGL / pyrender
    def camera_to_world_gl(self) -> np.ndarray:
        """4x4 camera pose in OpenGL convention (camera looks down -Z, +Y up): the
        ``pose`` of a pyrender camera node."""
        M = np.eye(4)
        M[:3, :3] = self.R.T @ _CV_TO_GL
        M[:3, 3] = self.center
        return M

    def gl_intrinsics(self) -> dict[str, float]:
        """Keyword arguments for ``pyrender.IntrinsicsCamera`` (fx, fy, cx, cy, znear, zfar).

        ``cx, cy`` are shifted by +0.5: OpenGL puts pixel edges at integers, OpenCV pixel
        centres.  Render at ``(width, height)``.
        """
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx + 0.5,
            "cy": self.cy + 0.5,
            "znear": self.znear,
            "zfar": self.zfar,
        }

    def gl_projection_matrix(self) -> np.ndarray:
        """4x4 OpenGL projection matrix (same as pyrender's IntrinsicsCamera computes from
        :meth:`gl_intrinsics` for this image size); window y points up."""
        g = self.gl_intrinsics()
        w, h, n, f = float(self.width), float(self.height), self.znear, self.zfar
        P = np.zeros((4, 4))
        P[0, 0] = 2.0 * g["fx"] / w
        P[1, 1] = 2.0 * g["fy"] / h
        P[0, 2] = 1.0 - 2.0 * g["cx"] / w
        P[1, 2] = 2.0 * g["cy"] / h - 1.0
        P[2, 2] = (f + n) / (n - f)
        P[2, 3] = 2.0 * f * n / (n - f)
        P[3, 2] = -1.0
        return P

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (floats round-trip exactly through ``json``)."""
        return {
            "type": "pinhole",
            "version": _CAMERA_SCHEMA,
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "R": self.R.tolist(),
            "t": self.t.tolist(),
            "znear": self.znear,
            "zfar": self.zfar,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PinholeCamera:
        """Inverse of :meth:`to_dict`; raises :class:`CameraError` naming the bad field."""
        _check_schema(d, "pinhole", _CAMERA_SCHEMA)
        known = {f for f in cls.__dataclass_fields__} | {"type", "version"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise CameraError(f"camera field {unknown[0]!r}: unknown field")
        for key in ("width", "height", "fx"):
            if key not in d:
                raise CameraError(f"camera field {key!r}: missing")
        kw = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        return cls(**kw)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> PinholeCamera:
        from core.util.fileio import loads_json

        return cls.from_dict(loads_json(text, CameraError, "camera"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PinholeCamera):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __repr__(self) -> str:
        c = self.center
        return (
            f"PinholeCamera({self.width}x{self.height}, fx={self.fx:.1f}, fy={self.fy:.1f}, "
            f"c=({self.cx:.1f}, {self.cy:.1f}), center=({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}))"
        )


@dataclass(frozen=True)
class OrbitCamera:
    """The 3D view's camera: orbits ``target`` at ``distance`` (m).

    The eye sits at ``target + distance * (cos(el) sin(az), sin(el), cos(el) cos(az))``
    (angles in degrees): azimuth 0, elevation 0 looks along -Z like the default photo
    camera; positive elevation looks down from above.  World Y stays image up (no
    roll); elevation is clamped to +-``MAX_ELEVATION``.  ``fov_y`` is the vertical field
    of view in degrees.  Immutable: the helpers return new cameras.
    """

    azimuth: float = 0.0
    elevation: float = 10.0
    distance: float = 4.0
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fov_y: float = 40.0
    znear: float = 0.05
    zfar: float = 100.0

    MAX_ELEVATION = 89.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "azimuth", _finite("azimuth", self.azimuth))
        el = _finite("elevation", self.elevation)
        s(self, "elevation", min(max(el, -self.MAX_ELEVATION), self.MAX_ELEVATION))
        s(self, "distance", _positive("distance", self.distance))
        s(self, "target", tuple(float(v) for v in _array("target", self.target, (3,))))
        fov = _positive("fov_y", self.fov_y)
        if fov >= 179.0:
            raise CameraError(f"camera field 'fov_y': must be below 179 degrees, got {fov}")
        s(self, "fov_y", fov)
        s(self, "znear", _positive("znear", self.znear))
        s(self, "zfar", _positive("zfar", self.zfar))
        if self.zfar <= self.znear:
            raise CameraError(f"camera field 'zfar': must exceed znear ({self.znear})")

    def eye(self) -> np.ndarray:
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        offset = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
        return np.asarray(self.target) + self.distance * offset

    def focal_for(self, height: int) -> float:
        """Focal length in pixels for a viewport ``height`` pixels tall."""
        return (height / 2.0) / math.tan(math.radians(self.fov_y) / 2.0)

    def camera(self, width: int, height: int) -> PinholeCamera:
        """The :class:`PinholeCamera` of this view for a ``width x height`` viewport."""
        R, t = look_at(self.eye(), self.target)
        f = self.focal_for(_size("height", height))
        return PinholeCamera(width, height, f, R=R, t=t, znear=self.znear, zfar=self.zfar)

    def orbit(self, d_azimuth: float, d_elevation: float) -> OrbitCamera:
        """Rotate about the target by the given angles (degrees)."""
        return replace(
            self, azimuth=self.azimuth + d_azimuth, elevation=self.elevation + d_elevation
        )

    def pan(self, dx: float, dy: float, viewport_height: int) -> OrbitCamera:
        """Move the target so the scene at the target's depth follows a mouse drag of
        ``(dx, dy)`` pixels (image axes, y down)."""
        R, _ = look_at(self.eye(), self.target)
        scale = self.distance / self.focal_for(_size("viewport_height", viewport_height))
        shift = (float(dx) * R[0] + float(dy) * R[1]) * scale
        return replace(self, target=tuple(np.asarray(self.target) - shift))

    def framing(self, points: Any, width: int, height: int, margin: float = 0.06) -> OrbitCamera:
        """The same viewing direction, aimed and distanced so that every point of
        ``points`` (N,3) is inside a ``width x height`` view with ``margin`` (a fraction
        of each half-size) to spare: the figure framed whole, whatever its pose or its
        proportions (a child, a chibi figurine or a giant get the same fit).

        Exact for the given points under perspective: the target is the centre of the
        points' extent across the view (and in depth), the distance the smallest that
        keeps each point inside both half-angles."""
        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
            raise CameraError(
                f"camera field 'points': expected shape (N, 3) with N >= 1, got {P.shape}"
            )
        if not np.all(np.isfinite(P)):
            raise CameraError("camera field 'points': contains NaN or infinity")
        width, height = _size("width", width), _size("height", height)
        if not 0.0 <= margin < 0.5:
            raise CameraError(f"camera field 'margin': must be in [0, 0.5), got {margin!r}")
        R, _ = look_at(self.eye(), self.target)
        A = P @ R.T  # camera axes: x right, y down, z forward
        lo, hi = A.min(0), A.max(0)
        c = 0.5 * (lo + hi)
        ty = math.tan(math.radians(self.fov_y) / 2.0) * (1.0 - 2.0 * margin)
        tx = ty * width / height
        X, Y, dz = A[:, 0] - c[0], A[:, 1] - c[1], A[:, 2] - c[2]
        # a point at depth distance + dz must satisfy |X| <= tx (distance + dz), same for Y
        need = np.maximum(np.abs(X) / tx, np.abs(Y) / ty) - dz
        distance = max(float(need.max()), float((c[2] - lo[2]) + 2.0 * self.znear), 1e-3)
        target = R.T @ c
        return replace(self, target=tuple(float(v) for v in target), distance=distance)

    def dolly(self, factor: float) -> OrbitCamera:
        """Move the eye towards the target: ``distance / factor`` (factor > 1 moves in)."""
        return replace(self, distance=self.distance / _positive("factor", factor))

    def zoom(self, factor: float) -> OrbitCamera:
        """Change the lens: focal length times ``factor`` (factor > 1 narrows the view)."""
        half = math.atan(math.tan(math.radians(self.fov_y) / 2.0) / _positive("factor", factor))
        return replace(self, fov_y=math.degrees(2.0 * half))

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "orbit",
            "version": _ORBIT_SCHEMA,
            "azimuth": self.azimuth,
            "elevation": self.elevation,
            "distance": self.distance,
            "target": list(self.target),
            "fov_y": self.fov_y,
            "znear": self.znear,
            "zfar": self.zfar,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> OrbitCamera:
        _check_schema(d, "orbit", _ORBIT_SCHEMA)
        known = set(cls.__dataclass_fields__) | {"type", "version"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise CameraError(f"camera field {unknown[0]!r}: unknown field")
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})
